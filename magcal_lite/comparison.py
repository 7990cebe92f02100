r"""The thesis's experiments (Tables 5.1-5.3) rerun in one harness, with their significance and
their extensions.

Defined in the chapter "The comparison, rerun" (``book/comparison.md``).

One estimation trial (Tables 5.2-5.3): the attitude of eq. 5.1 is simulated for ``n_steps``
steps of 2.5 s from the thesis's initial state; its six states are measured with white noise
(the thesis's 0.0289 and 0.0069, read in ``sigma_unit``: degrees by default, as the thesis's EKF2
column requires); Table 5.3 adds a further "gyro error" of ``gyro_noise_deg`` (deg) to the
measured Euler angles; the magnetometer reads
:math:`\mathbf m_k = A(\mathbf x_k)\mathbf M_k + \mathbf b + \mathbf v_k` with
:math:`\mathbf v_k \sim \mathcal N(0, \sigma_m^2 I)` and the dipole field of eq. 2.1 along the
orbit as :math:`\mathbf M_k`; :math:`\sigma_m` is estimated per table from the spread of the
thesis's own trials (:func:`thesis_noise_estimate`). Every method of a trial sees the same random numbers (common random
numbers): the same state measurements, the same gyro errors, the same magnetometer noise.
"""

from __future__ import annotations

import datetime as _dt
import json
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats

from magcal_lite import __version__, ann_calibration, attitude, ekf, lsq, realtime_calibration, significance
from magcal_lite import constants as C
from magcal_lite import field as fieldmod
from magcal_lite._validation import as_count, as_float_array, as_scalar, check_choice, check_rng

__all__ = [
    "METHODS",
    "TABLES",
    "NoiseEstimate",
    "NOISE_METHODS",
    "thesis_noise_estimate",
    "TABLE_NOISE_G",
    "EstimationSetup",
    "setup_record",
    "EstimationData",
    "MethodSummary",
    "PairedDifference",
    "TableResult",
    "AnnTableResult",
    "simulate_estimation",
    "ls_bias",
    "method_attitudes",
    "run_estimation_table",
    "summarise",
    "paired_difference",
    "crlb_sd",
    "attitude_jacobian",
    "crlb_measured_sd",
    "run_ann_table",
    "augmented_ekf_bias",
    "attitude_independent_bias",
    "full_calibration_bias",
    "ann_ekf_bias",
    "realtime_bias",
    "igrf_reference_field",
    "to_json",
    "ComparisonRun",
    "compare",
    "total_work",
    "memory_estimate",
    "dumps",
]

#: The thesis's three estimation methods: where the attitude fed to eq. 5.4 comes from.
METHODS: tuple[str, ...] = ("GYRO+LS", "EKF1+LS", "EKF2+LS")
#: Tables that the harness reruns.
TABLES: tuple[str, ...] = ("5.1", "5.2", "5.3")
#: Which states each filter measures (EKF1: all six; EKF2: the three rates).
_MEASURED: dict[str, tuple[int, ...]] = {"EKF1+LS": (0, 1, 2, 3, 4, 5), "EKF2+LS": (3, 4, 5)}

Progress = Callable[[int], Any]


@dataclass(frozen=True)
class NoiseEstimate:
    r"""The magnetometer noise sigma_m implied by the spread of one of the thesis's tables.

    Attributes
    ----------
    table : str
        ``"5.2"`` or ``"5.3"``.
    sigma_G : float
        :math:`\hat\sigma_m = \sqrt{n}\,s_p`, G: eq. 5.4 averages n = 600 readings, so its spread
        over trials is :math:`\sigma_m/\sqrt n` while the attitude's share is negligible.
    interval_G : tuple of float
        Confidence interval of sigma_m, G (chi-square on ``dof`` degrees of freedom).
    dof : int
        Degrees of freedom: 9 per printed row of 10 trials.
    level : float
    methods : tuple of str
        The rows pooled.
    """

    table: str
    sigma_G: float
    interval_G: tuple[float, float]
    dof: int
    level: float
    methods: tuple[str, ...]


#: The rows whose spread the magnetometer alone sets, under either reading of the sigmas.
NOISE_METHODS: tuple[str, ...] = ("GYRO+LS", "EKF1+LS")


def thesis_noise_estimate(table: str, methods: Sequence[str] = NOISE_METHODS, level: float = 0.95) -> NoiseEstimate:
    """Estimate sigma_m (G) from the printed per-trial estimates of Table ``"5.2"`` or ``"5.3"``.

    The rows of ``methods`` are pooled about their own means (:func:`magcal_lite.significance.pooled_sd`) and
    scaled by the square root of the steps per trial. The default rows, GYRO+LS and EKF1+LS, use an
    attitude whose error moves eq. 5.4 by well under a tenth of sigma_m/sqrt(600) in either
    reading; EKF2+LS is left out, so that its rows can test the reading (``book/ekf.md``). The
    interval assumes independent, normal trials: the thesis's methods drew separate noise
    (``book/comparison.md``) and the axes are independent.
    """
    check_choice(table, "table", ("5.2", "5.3"))
    rows = C.thesis_tables()[f"table_5_{table[-1]}"]
    names = tuple(methods)
    for m in names:
        check_choice(m, "methods", METHODS)
    pooled = significance.pooled_sd([rows[m][c]["per_trial"] for m in names for c in ("bx", "by", "bz")], level)
    root = np.sqrt(C.STEPS_PER_TRIAL)
    return NoiseEstimate(table, float(pooled.sd * root), (float(pooled.interval[0] * root), float(pooled.interval[1] * root)),
                         pooled.dof, pooled.level, names)


#: sigma_m per table, G: the estimates that :meth:`EstimationSetup.table` uses.
TABLE_NOISE_G: dict[str, float] = {t: thesis_noise_estimate(t).sigma_G for t in ("5.2", "5.3")}


@dataclass(frozen=True)
class EstimationSetup:
    """The assumptions of one estimation experiment (Table 5.2 by default).

    Parameters
    ----------
    n_steps : int
        Steps of eq. 5.1 per trial (thesis: 600).
    magnetometer_std_G : float
        Magnetometer noise sigma_m per axis, G. The thesis says only "randn"; the spread of its
        trials implies about a tenth of a gauss: default Table 5.2's estimate
        (:data:`TABLE_NOISE_G`; :meth:`table` takes each table's own).
    sigma_unit : {"deg", "rad"}
        How to read the printed 0.0289 and 0.0069: degrees (default), as the thesis's EKF2 column
        requires (``book/ekf.md``), or radians, the alternative.
    gyro_noise_deg : float
        Extra white error added to the measured Euler angles, deg (Table 5.3: 0.0289; Table 5.2: 0).
    u0_deg : float
        Argument of latitude at the first step, deg (the true bias is 10 % of the field at 1 deg).
    true_bias_G : tuple of float
        The bias to be estimated, G (Tables 5.2-5.3's "true" row).
    params : AttitudeParams
        The attitude model (eq. 5.1 as printed by default).
    """

    n_steps: int = C.STEPS_PER_TRIAL
    magnetometer_std_G: float = TABLE_NOISE_G["5.2"]
    sigma_unit: str = "deg"
    gyro_noise_deg: float = 0.0
    u0_deg: float = 1.0
    true_bias_G: tuple[float, float, float] = tuple(float(v) for v in C.TRUE_BIAS_G)
    params: attitude.AttitudeParams = field(default_factory=attitude.AttitudeParams)

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_steps", as_count(self.n_steps, "n_steps", minimum=2))
        object.__setattr__(self, "magnetometer_std_G", as_scalar(self.magnetometer_std_G, "magnetometer_std_G", positive=True))
        check_choice(self.sigma_unit, "sigma_unit", ("deg", "rad"))
        g = as_scalar(self.gyro_noise_deg, "gyro_noise_deg")
        if g < 0:
            raise ValueError(f"gyro_noise_deg must be >= 0 (a standard deviation, deg); got {g}")
        object.__setattr__(self, "gyro_noise_deg", g)
        object.__setattr__(self, "u0_deg", as_scalar(self.u0_deg, "u0_deg"))
        b = as_float_array(self.true_bias_G, "true_bias_G")
        if b.shape != (3,):
            raise ValueError(f"true_bias_G must have three components (G); got shape {b.shape}")
        object.__setattr__(self, "true_bias_G", tuple(float(v) for v in b))
        if not isinstance(self.params, attitude.AttitudeParams):
            raise TypeError(f"params must be an AttitudeParams; got {type(self.params).__name__}")

    @classmethod
    def table(cls, name: str, **changes: Any) -> EstimationSetup:
        """The setup of Table ``"5.2"`` or ``"5.3"`` (gyro error 0.0289 deg), at that table's sigma_m, with ``changes``."""
        check_choice(name, "name", ("5.2", "5.3"))
        gyro = C.TABLE_5_3_ATTITUDE_NOISE_DEG if name == "5.3" else 0.0
        return replace(cls(gyro_noise_deg=gyro, magnetometer_std_G=TABLE_NOISE_G[name]), **changes)


def setup_record(setup: EstimationSetup) -> dict[str, Any]:
    """Every assumption ``setup`` runs under, as a JSON-ready dict (the ``setup`` entry of the CLI's JSON)."""
    if not isinstance(setup, EstimationSetup):
        raise TypeError(f"setup must be an EstimationSetup; got {type(setup).__name__}")
    source = next((f"estimated from Table {t}'s {' and '.join(NOISE_METHODS)} trials" for t, v in TABLE_NOISE_G.items()
                   if v == setup.magnetometer_std_G), "given")
    p = setup.params
    return {
        "package_version": __version__,
        "sigma_unit": setup.sigma_unit,
        "state_sigma": attitude.thesis_measurement_std(setup.sigma_unit).tolist(),
        "magnetometer_std_G": setup.magnetometer_std_G,
        "magnetometer_std_source": source,
        "gyro_noise_deg": setup.gyro_noise_deg,
        "n_steps": setup.n_steps,
        "time_step_s": p.time_step_s,
        "wheel_momentum_nms": p.wheel_momentum_nms,
        "orbit_rate_rad_s": p.orbit_rate_rad_s,
        "inertia_kg_m2": list(p.inertia_kg_m2),
        "u0_deg": setup.u0_deg,
        "true_bias_G": list(setup.true_bias_G),
        "reference_field": "tilted dipole, eq. 2.1",
        "wheel": p.wheel,
        "dcm_form": p.dcm_form,
        "gravity_gradient": p.gravity_gradient,
        "torque_nm": list(p.torque_nm),
        "initial_state": list(p.initial_state),
        "ekf": {"P0": C.EKF_P0_SCALE, "Q": C.EKF_Q_SCALE, "R_sigma": "state_sigma of the measured states",
                "measured_states": {m: list(idx) for m, idx in _MEASURED.items()}},
        "common_random_numbers": True,
    }


@dataclass(frozen=True)
class EstimationData:
    """The simulated data of ``n_trials`` estimation trials (all methods use these).

    Attributes
    ----------
    setup : EstimationSetup
    t_s : numpy.ndarray, shape (n_steps + 1,)
        Times, s.
    states : numpy.ndarray, shape (N, n_steps + 1, 6)
        True states (rad, rad/s).
    measured_states : numpy.ndarray, shape (N, n_steps + 1, 6)
        State measurements, gyro error included on the angles.
    reference_field_G : numpy.ndarray, shape (n_steps + 1, 3)
        The reference field M_k in the orbit frame, G (the dipole of eq. 2.1 unless replaced).
    true_field_G : numpy.ndarray, shape (n_steps + 1, 3)
        The field the magnetometer really sees, orbit frame, G (the same as the reference
        unless the truth is another model).
    magnetometer_G : numpy.ndarray, shape (N, n_steps + 1, 3)
        Readings m_k = A(x_k) M_k(true) + b + v_k, body frame, G.
    """

    setup: EstimationSetup
    t_s: NDArray[np.float64] = field(repr=False)
    states: NDArray[np.float64] = field(repr=False)
    measured_states: NDArray[np.float64] = field(repr=False)
    reference_field_G: NDArray[np.float64] = field(repr=False)
    true_field_G: NDArray[np.float64] = field(repr=False)
    magnetometer_G: NDArray[np.float64] = field(repr=False)

    @property
    def n_trials(self) -> int:
        """The number of trials N."""
        return int(self.states.shape[0])


def simulate_estimation(setup: EstimationSetup, n_trials: int, rng: np.random.Generator, *,
                        true_field_G: ArrayLike | None = None) -> EstimationData:
    """Simulate ``n_trials`` trials of the experiment of Tables 5.2-5.3.

    The random numbers are drawn in a fixed order (state noise, gyro error, magnetometer noise),
    the gyro error even when its standard deviation is 0, so that Tables 5.2 and 5.3 run from the
    same seed share their state and magnetometer noise.

    Parameters
    ----------
    setup : EstimationSetup
    n_trials : int
    rng : numpy.random.Generator
        The only source of randomness.
    true_field_G : array_like, shape (n_steps + 1, 3), optional
        The field the magnetometer sees (orbit frame, G), if not the reference dipole (e.g.
        IGRF-14, :func:`igrf_reference_field`).
    """
    if not isinstance(setup, EstimationSetup):
        raise TypeError(f"setup must be an EstimationSetup; got {type(setup).__name__}")
    n = as_count(n_trials, "n_trials")
    check_rng(rng)
    traj = attitude.simulate(setup.n_steps, setup.params, rng, sigma=attitude.thesis_measurement_std(setup.sigma_unit),
                             n_trials=n)
    gyro = rng.standard_normal((n, setup.n_steps + 1, 3)) * np.radians(setup.gyro_noise_deg)
    measured = traj.measurements.copy()
    measured[..., :3] += gyro
    u_deg = fieldmod.argument_of_latitude_deg(traj.t_s, u0_deg=setup.u0_deg)
    reference = fieldmod.dipole_field(u_deg)
    if true_field_G is None:
        truth = reference
    else:
        truth = as_float_array(true_field_G, "true_field_G")
        if truth.shape != reference.shape:
            raise ValueError(f"true_field_G must have shape {reference.shape} (orbit frame, G); got {truth.shape}")
    A = attitude.dcm(traj.states[..., 0], traj.states[..., 1], traj.states[..., 2], setup.params.dcm_form)
    body = np.einsum("nkij,kj->nki", A, truth)
    mag = body + np.array(setup.true_bias_G) + setup.magnetometer_std_G * rng.standard_normal(body.shape)
    return EstimationData(setup, traj.t_s, traj.states, measured, reference, truth, mag)


def _trial_angles(value: ArrayLike, name: str, data: "EstimationData") -> NDArray[np.float64]:
    """Roll, pitch, yaw per trial and step, shape (N, n_steps + 1, 3), or a ValueError naming ``name``."""
    ang = as_float_array(value, name)
    want = data.states.shape[:2] + (3,)
    if ang.shape != want:
        raise ValueError(f"{name} must have shape {want}; got {ang.shape}")
    return ang


def _check_data(data: object) -> EstimationData:
    if not isinstance(data, EstimationData):
        raise TypeError(f"data must be EstimationData (from simulate_estimation); got {type(data).__name__}")
    return data


def ls_bias(data: EstimationData, angles_rad: ArrayLike, reference_field_G: ArrayLike | None = None) -> NDArray[np.float64]:
    """Eq. 5.4 for every trial, with the attitude from some source, over steps 1 ... n_steps.

    Parameters
    ----------
    data : EstimationData
    angles_rad : array_like, shape (N, n_steps + 1, 3)
        Roll, pitch, yaw used to build A_k, rad.
    reference_field_G : array_like, shape (n_steps + 1, 3), optional
        The reference field M_k (default ``data.reference_field_G``).

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        Bias estimates, G.
    """
    d = _check_data(data)
    ang = _trial_angles(angles_rad, "angles_rad", d)
    M = d.reference_field_G if reference_field_G is None else as_float_array(reference_field_G, "reference_field_G")
    if M.shape != d.reference_field_G.shape:
        raise ValueError(f"reference_field_G must have shape {d.reference_field_G.shape}; got {M.shape}")
    A = attitude.dcm(ang[:, 1:, 0], ang[:, 1:, 1], ang[:, 1:, 2], d.setup.params.dcm_form)
    residual = d.magnetometer_G[:, 1:] - np.einsum("nkij,kj->nki", A, M[1:])
    # Eq. 5.4 is the mean residual: lsq.estimate_bias with A = I and M = 0 on the residuals.
    n = residual.shape[1]
    eye = np.broadcast_to(np.eye(3), (n, 3, 3))
    return lsq.estimate_bias(residual, eye, np.zeros((n, 3))).bias


def method_attitudes(data: EstimationData, method: str) -> NDArray[np.float64]:
    """The attitude (N, n_steps + 1, 3) that ``method`` feeds to eq. 5.4, rad.

    ``GYRO+LS``: the measured angles; ``EKF1+LS``/``EKF2+LS``: the thesis's filter (§5.2.2,
    batched over the trials) on all six / the three rate measurements; ``truth``: the true
    attitude (the reference for the Cramér-Rao bound).
    """
    d = _check_data(data)
    check_choice(method, "method", METHODS + ("truth",))
    if method == "truth":
        return d.states[..., :3]
    if method == "GYRO+LS":
        return d.measured_states[..., :3]
    idx = _MEASURED[method]
    kf = ekf.thesis_filter(d.setup.params, measured_states=idx, sigma_unit=d.setup.sigma_unit, n_trials=d.n_trials)
    hist = ekf.run_filter(kf, d.measured_states[:, 1:, list(idx)])
    return hist.x[..., :3]


def crlb_sd(setup: EstimationSetup) -> NDArray[np.float64]:
    """The Cramér-Rao bound on the bias's standard deviation with the attitude known, G, shape (3,)."""
    if not isinstance(setup, EstimationSetup):
        raise TypeError(f"setup must be an EstimationSetup; got {type(setup).__name__}")
    return np.sqrt(np.diag(lsq.crlb_bias(setup.magnetometer_std_G, n_samples=setup.n_steps)))


def attitude_jacobian(data: EstimationData) -> NDArray[np.float64]:
    """J_k = d(A M_k)/d(phi, theta, psi) along the true attitude of the first trial, steps 1 ... n, (n, 3, 3), G/rad.

    The simulated truth has no process noise, so every trial flies the same attitude.
    """
    d = _check_data(data)
    x = d.states[0, 1:]
    dA = attitude.dcm_partials(x[:, 0], x[:, 1], x[:, 2], d.setup.params.dcm_form)    # (n, angle, 3, 3)
    return np.swapaxes(np.einsum("kaij,kj->kai", dA, d.reference_field_G[1:]), -1, -2)


def crlb_measured_sd(data: EstimationData) -> NDArray[np.float64]:
    """The Cramér-Rao bound on the bias's sd with the attitude *measured* as GYRO+LS measures it, G, (3,).

    ``lsq.crlb_bias_attitude_measured`` with the angles' error the state noise (in the setup's
    reading) and the gyro error together; it lies between :func:`crlb_sd` (attitude known) and
    the attitude-independent bound.
    """
    d = _check_data(data)
    s = d.setup
    angle_sd = np.hypot(attitude.thesis_measurement_std(s.sigma_unit)[:3], np.radians(s.gyro_noise_deg))
    return np.sqrt(np.diag(lsq.crlb_bias_attitude_measured(s.magnetometer_std_G, attitude_jacobian(d), angle_sd)))


@dataclass(frozen=True)
class MethodSummary:
    """One method's bias estimates over the trials, G.

    Attributes
    ----------
    per_trial : numpy.ndarray, shape (N, 3)
    mean, sd, se : numpy.ndarray, shape (3,)
        Mean, sample standard deviation (ddof 1) and standard error sd/sqrt(N) per component.
    error : numpy.ndarray, shape (3,)
        true - mean, as the thesis's tables print it.
    rmse : numpy.ndarray, shape (3,)
        Root mean square error about the true bias.
    """

    per_trial: NDArray[np.float64] = field(repr=False)
    mean: NDArray[np.float64]
    sd: NDArray[np.float64]
    se: NDArray[np.float64]
    error: NDArray[np.float64]
    rmse: NDArray[np.float64]


def summarise(estimates: ArrayLike, true_bias_G: ArrayLike) -> MethodSummary:
    """Mean, sd, standard error, error and RMSE per component of estimates (N, 3), N >= 2."""
    e = as_float_array(estimates, "estimates")
    if e.ndim != 2 or e.shape[1] != 3 or e.shape[0] < 2:
        raise ValueError(f"estimates must have shape (N, 3) with N >= 2 trials; got {e.shape}")
    b = as_float_array(true_bias_G, "true_bias_G")
    if b.shape != (3,):
        raise ValueError(f"true_bias_G must have shape (3,); got {b.shape}")
    sd = e.std(axis=0, ddof=1)
    return MethodSummary(e, e.mean(axis=0), sd, sd / np.sqrt(e.shape[0]), b - e.mean(axis=0),
                         np.sqrt(np.mean((e - b) ** 2, axis=0)))


@dataclass(frozen=True)
class PairedDifference:
    """Method A against method B over the same trials (common random numbers).

    Attributes
    ----------
    mean_sq_error_diff : numpy.ndarray, shape (3,)
        Mean over trials of (e_A^2 - e_B^2) per component, G^2 (negative: A is more accurate).
    se : numpy.ndarray, shape (3,)
        Its standard error, G^2.
    z : numpy.ndarray, shape (3,)
        mean / se.
    p : numpy.ndarray, shape (3,)
        Two-sided p-value of z on N - 1 degrees of freedom (a paired t test; 1 where se = 0).
    estimate_diff_mean, estimate_diff_se : numpy.ndarray, shape (3,)
        Mean and standard error of the paired difference of the estimates themselves, G.
    """

    mean_sq_error_diff: NDArray[np.float64]
    se: NDArray[np.float64]
    z: NDArray[np.float64]
    p: NDArray[np.float64]
    estimate_diff_mean: NDArray[np.float64]
    estimate_diff_se: NDArray[np.float64]


def paired_difference(a: ArrayLike, b: ArrayLike, true_bias_G: ArrayLike) -> PairedDifference:
    """Compare two methods' estimates (N, 3) from the same trials, paired trial by trial."""
    ea, eb = as_float_array(a, "a"), as_float_array(b, "b")
    if ea.ndim != 2 or ea.shape[1] != 3 or ea.shape[0] < 2 or ea.shape != eb.shape:
        raise ValueError(f"a and b must have the same shape (N, 3), N >= 2; got {ea.shape} and {eb.shape}")
    t = as_float_array(true_bias_G, "true_bias_G")
    if t.shape != (3,):
        raise ValueError(f"true_bias_G must have shape (3,); got {t.shape}")
    n = ea.shape[0]
    d = (ea - t) ** 2 - (eb - t) ** 2
    se = d.std(axis=0, ddof=1) / np.sqrt(n)
    diff = ea - eb
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(se > 0, d.mean(axis=0) / np.where(se > 0, se, 1.0), 0.0)
    p = np.where(se > 0, 2 * stats.t.sf(np.abs(z), n - 1), 1.0)
    return PairedDifference(d.mean(axis=0), se, z, p, diff.mean(axis=0), diff.std(axis=0, ddof=1) / np.sqrt(n))


@dataclass(frozen=True)
class TableResult:
    """A rerun of Table 5.2 or 5.3.

    Attributes
    ----------
    setup : EstimationSetup
    n_trials : int
    methods : dict of str to MethodSummary
        GYRO+LS, EKF1+LS, EKF2+LS and ``truth`` (attitude known).
    crlb_sd : numpy.ndarray, shape (3,)
        The bound for the noise used, attitude known, G.
    crlb_measured_sd : numpy.ndarray, shape (3,)
        The bound with the attitude measured as GYRO+LS measures it (:func:`crlb_measured_sd`), G.
    seconds : dict of str to float
        Wall-clock time of each method over all trials, s (filtering and eq. 5.4; eq. 5.4 alone
        for EKF2+LS when its attitude was reused from another table's run).
    ekf2_attitude : numpy.ndarray, shape (N, n_steps + 1, 3)
        EKF2's attitude estimates, rad, kept so that a run on the same rate measurements can
        reuse them (``run_estimation_table(..., reuse=...)``).
    """

    setup: EstimationSetup
    n_trials: int
    methods: dict[str, MethodSummary]
    crlb_sd: NDArray[np.float64]
    crlb_measured_sd: NDArray[np.float64]
    seconds: dict[str, float]
    ekf2_attitude: NDArray[np.float64] | None = field(default=None, repr=False)
    ekf2_key: str = field(default="", repr=False)


def run_estimation_table(setup: EstimationSetup, n_trials: int, rng: np.random.Generator, *,
                         chunk: int | None = None, progress: Progress | None = None,
                         data: EstimationData | None = None, reuse: TableResult | None = None) -> TableResult:
    """Rerun Table 5.2 or 5.3 (as ``setup`` says) over ``n_trials`` trials, all methods batched.

    Parameters
    ----------
    setup : EstimationSetup
    n_trials : int
    rng : numpy.random.Generator
    chunk : int, optional
        Run the filters on blocks of this many trials (same results; for a progress bar).
    progress : callable, optional
        Called with the number of trials finished in each block.
    data : EstimationData, optional
        Use these simulated trials instead of drawing new ones (``rng`` is then unused).
    reuse : TableResult, optional
        A run whose EKF2 saw the same rate measurements with the same filter (Tables 5.2 and 5.3
        from one seed: the gyro error touches only the angles): its EKF2 attitude is reused
        instead of running the filter again. Anything else is recomputed; the results are the same.
    """
    if reuse is not None and not isinstance(reuse, TableResult):
        raise TypeError(f"reuse must be a TableResult; got {type(reuse).__name__}")
    if data is None:
        data = simulate_estimation(setup, n_trials, rng)
    else:
        _check_data(data)
        if data.setup != setup or data.n_trials != as_count(n_trials, "n_trials"):
            raise ValueError("data must have been simulated with this setup and n_trials")
    N = data.n_trials
    size = N if chunk is None else as_count(chunk, "chunk")
    if progress is not None and not callable(progress):
        raise TypeError("progress must be a function of the number of trials done")
    estimates: dict[str, list[NDArray[np.float64]]] = {m: [] for m in METHODS + ("truth",)}
    seconds = dict.fromkeys(METHODS + ("truth",), 0.0)
    key = _rates_key(data)
    shared = reuse is not None and reuse.ekf2_key == key and reuse.ekf2_attitude is not None
    ekf2 = []
    for start in range(0, N, size):
        sl = slice(start, min(start + size, N))
        block = _trials(data, sl)
        for m in METHODS + ("truth",):
            t0 = time.perf_counter()
            att = reuse.ekf2_attitude[sl] if (shared and m == "EKF2+LS") else method_attitudes(block, m)
            estimates[m].append(ls_bias(block, att))
            seconds[m] += time.perf_counter() - t0
            if m == "EKF2+LS":
                ekf2.append(att)
        if progress is not None:
            progress(block.n_trials)
    b = np.array(setup.true_bias_G)
    if N < 2:
        raise ValueError("n_trials must be at least 2 for a standard deviation")
    methods = {m: summarise(np.concatenate(v), b) for m, v in estimates.items()}
    return TableResult(setup, N, methods, crlb_sd(setup), crlb_measured_sd(data), seconds,
                       np.concatenate(ekf2), key)


def _rates_key(data: EstimationData) -> str:
    """A fingerprint of what EKF2 sees: the model, the reading of the sigmas and the measured rates."""
    import hashlib

    h = hashlib.sha1(repr((data.setup.params, data.setup.sigma_unit)).encode())
    h.update(np.ascontiguousarray(data.measured_states[..., 3:]).tobytes())
    return h.hexdigest()


def _trials(data: EstimationData, sl: slice) -> EstimationData:
    return replace(data, states=data.states[sl], measured_states=data.measured_states[sl],
                   magnetometer_G=data.magnetometer_G[sl])


@dataclass(frozen=True)
class AnnTableResult:
    """A rerun of Table 5.1: per-trial mean and RMS heading error after the ANN, deg.

    Attributes
    ----------
    mean_deg, rms_deg : float
        Mean of the trials' mean errors and of their RMS errors (the table's bottom row).
    per_trial_mean_deg, per_trial_rms_deg : numpy.ndarray, shape (N,)
    seconds : float
        Wall-clock time of training and scoring all trials, s.
    """

    mean_deg: float
    rms_deg: float
    per_trial_mean_deg: NDArray[np.float64] = field(repr=False)
    per_trial_rms_deg: NDArray[np.float64] = field(repr=False)
    seconds: float


def run_ann_table(params: ann_calibration.TrialParameters, rng: np.random.Generator, *,
                  progress: Progress | None = None, **options: Any) -> AnnTableResult:
    """Table 5.1's experiment (``ann_calibration.run_trials``, method "ann") for each trial row.

    Parameters
    ----------
    params : TrialParameters
        ``ann_calibration.table_5_1_parameters()`` or ``draw_parameters(N, rng)``.
    rng : numpy.random.Generator
    progress : callable, optional
        Called with 1 after each trial.
    **options
        Passed to ``run_trials`` (``noise_model``, ``evaluation``, ``epochs`` ...).
    """
    if not isinstance(params, ann_calibration.TrialParameters):
        raise TypeError(f"params must be TrialParameters; got {type(params).__name__}")
    check_rng(rng)
    if progress is not None and not callable(progress):
        raise TypeError("progress must be a function of the number of trials done")
    means, rms = [], []
    t0 = time.perf_counter()
    for k in range(len(params)):
        r = ann_calibration.run_trials(params.trial(k), rng, method="ann", **options)
        means.append(r.mean_error_deg[0])
        rms.append(r.rms_error_deg[0])
        if progress is not None:
            progress(1)
    m, r = np.array(means), np.array(rms)
    return AnnTableResult(float(m.mean()), float(r.mean()), m, r, time.perf_counter() - t0)


# --- beyond the thesis ------------------------------------------------------------------------


def augmented_ekf_bias(data: EstimationData, *, measured_states: Sequence[int] = (0, 1, 2, 3, 4, 5),
                       p0_diag: ArrayLike | None = None, q_bias: float = 0.0) -> NDArray[np.float64]:
    """The bias from the nine-state EKF (``ekf.BiasEKFModel``: bias in the state), shape (N, 3), G.

    The filter of ``ekf.bias_filter``: Q = 0.001 on the six attitude states (the thesis's) and
    ``q_bias`` on the constant bias; R = the thesis's sigmas on the measured states (in the
    setup's ``sigma_unit``) and sigma_m^2 on the magnetometer; P0 = ``p0_diag`` (default: 10 on
    the attitude states, as the thesis, and (0.05 G)^2 on the bias). The estimate is the
    filter's bias after the last step.
    """
    d = _check_data(data)
    model = ekf.BiasEKFModel(d.setup.params, d.reference_field_G, measured_states=tuple(measured_states))
    kf = ekf.bias_filter(model, d.setup.magnetometer_std_G, d.n_trials, sigma_unit=d.setup.sigma_unit,
                         p0_diag=p0_diag, q_bias=q_bias)
    z = np.concatenate([d.measured_states[:, 1:, list(model.measured_states)], d.magnetometer_G[:, 1:]], axis=-1)
    return ekf.run_filter(kf, z, measurement_model=model.measurement_model).x[:, -1, 6:]


def attitude_independent_bias(data: EstimationData) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """The bias from field magnitudes alone (``lsq.estimate_bias_attitude_independent``).

    Returns
    -------
    (bias, crlb_sd, converged)
        Estimates (N, 3), G; the attitude-unknown Cramér-Rao bound on their standard deviation
        along this run's body-frame field (3,), G; and which trials converged (N,).
    """
    d = _check_data(data)
    s = d.setup.magnetometer_std_G
    H = np.linalg.norm(d.reference_field_G[1:], axis=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)       # reported through ``converged``
        r = lsq.estimate_bias_attitude_independent(d.magnetometer_G[:, 1:], H, s)
    A = attitude.dcm(*np.moveaxis(d.states[0, 1:, :3], -1, 0), d.setup.params.dcm_form)
    body = np.einsum("kij,kj->ki", A, d.true_field_G[1:])
    bound = np.sqrt(np.diag(lsq.crlb_bias(s, field_body=body)))
    return r.bias, bound, np.asarray(r.converged)


def full_calibration_bias(data: EstimationData, n_trials: int | None = None) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """The bias of the nine-parameter calibration (``lsq.estimate_full_calibration``), trial by trial.

    Returns
    -------
    (bias, bound_sd, converged)
        Estimates (n, 3), G; the median over the trials of the square root of the bias block of
        each fit's inverse Fisher information (3,), G; and which fits converged (n,). Fits that
        raise (the data cannot fix nine parameters) count as not converged and give NaN.
    """
    d = _check_data(data)
    n = d.n_trials if n_trials is None else as_count(n_trials, "n_trials", maximum=d.n_trials)
    s = d.setup.magnetometer_std_G
    H = np.linalg.norm(d.reference_field_G[1:], axis=1)
    bias = np.full((n, 3), np.nan)
    sd = np.full((n, 3), np.nan)
    ok = np.zeros(n, dtype=bool)
    for j in range(n):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")                  # weak directions: reported through ``converged``
            try:
                fit = lsq.estimate_full_calibration(d.magnetometer_G[j, 1:], H, s)
            except (ValueError, np.linalg.LinAlgError):
                continue
        bias[j], ok[j] = fit.bias, fit.converged
        sd[j] = np.sqrt(np.abs(np.diag(fit.covariance)[:3]))
    bound = np.nanmedian(sd, axis=0) if np.any(np.isfinite(sd[:, 0])) else np.full(3, np.nan)
    return bias, bound, ok


def ann_ekf_bias(data: EstimationData, attitude_rad: ArrayLike) -> NDArray[np.float64]:
    r"""The thesis's first future-work idea made concrete: the ANN calibrates, the EKF supplies the targets.

    The thesis's network is linear (2-5-2, linear activations), so whatever it learns is an
    affine map; trained to convergence it is the least-squares affine map (``book/ann.md``).
    Here its 3-D version maps each reading m_k to the reference field turned into the body
    frame by the filter's attitude, :math:`A(\hat{\mathbf x}_k)\mathbf M_k \approx W^\mathsf{T}
    \mathbf m_k + \mathbf c`, fitted in closed form (``ann_calibration.affine_lstsq``), and the
    bias is the reading that maps to zero: :math:`\hat{\mathbf b} = -W^{-\mathsf{T}}\mathbf c`.

    Parameters
    ----------
    data : EstimationData
    attitude_rad : array_like, shape (N, n_steps + 1, 3)
        The filter's roll, pitch, yaw (e.g. ``method_attitudes(data, "EKF1+LS")``), rad.

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        Bias estimates, G.
    """
    d = _check_data(data)
    ang = _trial_angles(attitude_rad, "attitude_rad", d)
    A = attitude.dcm(ang[:, 1:, 0], ang[:, 1:, 1], ang[:, 1:, 2], d.setup.params.dcm_form)
    targets = np.einsum("nkij,kj->nki", A, d.reference_field_G[1:])
    W, c = ann_calibration.affine_lstsq(d.magnetometer_G[:, 1:], targets)
    return -np.linalg.solve(np.swapaxes(W, -1, -2), c[..., None])[..., 0]


def realtime_bias(data: EstimationData, *, method: str = "ukf", parameters: str = "bias", n_trials: int | None = None,
                  **options: Any) -> realtime_calibration.RealtimeCalibrationRun:
    r"""The real-time calibration without attitude (``realtime_calibration.calibrate_realtime``) on these trials.

    Each of the first ``n_trials`` trials (default all) is filtered sample by sample over steps
    1 ... n_steps from its magnetometer readings, the reference magnitudes :math:`|\mathbf M_k|`
    and the setup's sigma_m, by ``method`` ("ukf" or "ekf"), estimating ``parameters`` ("bias",
    or "full": the bias and D). The NEES is taken against the true bias, and D = 0 (the harness's
    sensor has no scale-factor or misalignment error). Units: G. ``options`` (x0, P0, Q, alpha,
    beta, kappa) go to ``calibrate_realtime``; ``run.bias`` holds the estimates (n, 3).
    """
    d = _check_data(data)
    check_choice(parameters, "parameters", tuple(realtime_calibration.PARAMETERS))
    unknown = sorted(set(options) - {"x0", "P0", "Q", "alpha", "beta", "kappa"})
    if unknown:
        raise TypeError(f"realtime_bias takes the filter options x0, P0, Q, alpha, beta, kappa; got {', '.join(unknown)}"
                        " (the readings, the reference magnitudes, sigma_m and the truth come from data)")
    n = d.n_trials if n_trials is None else as_count(n_trials, "n_trials", maximum=d.n_trials)
    b = np.array(d.setup.true_bias_G)
    truth = b if parameters == "bias" else np.concatenate([b, np.zeros(6)])
    H = np.linalg.norm(d.reference_field_G[1:], axis=1)
    return realtime_calibration.calibrate_realtime(d.magnetometer_G[:n, 1:], H, d.setup.magnetometer_std_G, method=method,
                                                   parameters=parameters, truth=truth, **options)


def igrf_reference_field(setup: EstimationSetup, date: _dt.datetime = _dt.datetime(2025, 1, 1)) -> NDArray[np.float64]:
    """IGRF-14 along the thesis's orbit, placed against IGRF's own dipole, orbit frame, G (n_steps + 1, 3)."""
    if not isinstance(setup, EstimationSetup):
        raise TypeError(f"setup must be an EstimationSetup; got {type(setup).__name__}")
    if not isinstance(date, _dt.datetime):
        raise TypeError(f"date must be a datetime.datetime; got {type(date).__name__}")
    t = setup.params.time_step_s * np.arange(setup.n_steps + 1)
    u = fieldmod.argument_of_latitude_deg(t, u0_deg=setup.u0_deg)
    orbit = fieldmod.orbit_facing_dipole(fieldmod.igrf_dipole(date).north_pole_longitude_deg, C.LAMBDA_STAR_DEG)
    return fieldmod.convert_field(fieldmod.igrf_along_orbit(orbit, u, date), "nT", "G")


# --- the command line's output ----------------------------------------------------------------


def _list(a: ArrayLike) -> list:
    return np.asarray(a, dtype=float).tolist()


def to_json(seed: int, trials: int, *, table_5_1: AnnTableResult | None = None,
            table_5_1_random: AnnTableResult | None = None, table_5_2: TableResult | None = None,
            table_5_3: TableResult | None = None) -> dict:
    """The results as a JSON-ready dict in the shape the command line writes.

    Keys: ``package_version`` (of magcal_lite), ``seed``, ``trials``; ``table_5_1`` and ``table_5_1_random`` ({"mean_deg", "rms_deg",
    "per_trial": [{"mean_deg", "rms_deg"}, ...], "seconds"}); ``table_5_2`` and ``table_5_3``
    ({method: {"mean": [3], "sd": [3], "se": [3], "per_trial": [[3], ...]}} for the three
    methods, plus "attitude known", "seconds", "setup" (every assumption of the run,
    :func:`setup_record`), "crlb_sd" and "crlb_measured_sd" (G, attitude known and measured));
    ``true_bias`` (G) and ``noise_estimates`` (sigma_m per table with its interval, G) whenever
    Table 5.2 or 5.3 ran. Tables not run are left out.
    """
    as_count(trials, "trials")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be an integer; got {type(seed).__name__}")
    out: dict[str, Any] = {"package_version": __version__, "seed": int(seed), "trials": int(trials)}
    for key, res in (("table_5_1", table_5_1), ("table_5_1_random", table_5_1_random)):
        if res is None:
            continue
        if not isinstance(res, AnnTableResult):
            raise TypeError(f"{key} must be an AnnTableResult; got {type(res).__name__}")
        out[key] = {"mean_deg": res.mean_deg, "rms_deg": res.rms_deg, "seconds": res.seconds,
                    "per_trial": [{"mean_deg": float(m), "rms_deg": float(r)}
                                  for m, r in zip(res.per_trial_mean_deg, res.per_trial_rms_deg)]}
    for key, res in (("table_5_2", table_5_2), ("table_5_3", table_5_3)):
        if res is None:
            continue
        if not isinstance(res, TableResult):
            raise TypeError(f"{key} must be a TableResult; got {type(res).__name__}")
        out["true_bias"] = list(res.setup.true_bias_G)
        out["noise_estimates"] = {f"table_{t.replace('.', '_')}": {"sigma_G": e.sigma_G, "interval_G": list(e.interval_G),
                                                                 "level": e.level, "dof": e.dof, "rows": list(e.methods)}
                                  for t, e in ((t, thesis_noise_estimate(t)) for t in ("5.2", "5.3"))}
        block: dict[str, Any] = {"setup": setup_record(res.setup), "crlb_sd": _list(res.crlb_sd),
                                 "crlb_measured_sd": _list(res.crlb_measured_sd)}
        for m, s in res.methods.items():
            block["attitude known" if m == "truth" else m] = {"mean": _list(s.mean), "sd": _list(s.sd), "se": _list(s.se),
                                                             "per_trial": _list(s.per_trial)}
        block["seconds"] = {("attitude known" if m == "truth" else m): float(v) for m, v in res.seconds.items()}
        out[key] = block
    return out


@dataclass(frozen=True)
class ComparisonRun:
    """What :func:`compare` ran: the results of each table (None if not run) and the JSON dict."""

    table_5_1: AnnTableResult | None
    table_5_1_random: AnnTableResult | None
    table_5_2: TableResult | None
    table_5_3: TableResult | None
    json: dict


def compare(trials: int, seed: int, table: str = "all", *, progress: Progress | None = None,
            chunk: int = 100) -> ComparisonRun:
    """Run the tables the command line asks for, from one seed.

    Each table draws from its own generator, ``numpy.random.default_rng([seed, k])`` with k = 1
    (5.1), 2 (5.1 random), 3 (5.2 and 5.3: the same generator state for both, so that their
    trials share the state noise and the magnetometer's standard normals; Table 5.3 then reuses
    Table 5.2's EKF2, whose rate measurements are the same).
    """
    n = as_count(trials, "trials", minimum=2)
    check_choice(table, "table", TABLES + ("all",))
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer; got {seed!r}")
    run = (lambda t: table in (t, "all"))
    t51 = t51r = t52 = t53 = None
    if run("5.1"):
        t51 = run_ann_table(ann_calibration.table_5_1_parameters(), np.random.default_rng([seed, 1]), progress=progress)
        rng = np.random.default_rng([seed, 2])
        t51r = run_ann_table(ann_calibration.draw_parameters(n, rng), rng, progress=progress)
    if run("5.2"):
        t52 = run_estimation_table(EstimationSetup.table("5.2"), n, np.random.default_rng([seed, 3]), chunk=chunk, progress=progress)
    if run("5.3"):
        t53 = run_estimation_table(EstimationSetup.table("5.3"), n, np.random.default_rng([seed, 3]), chunk=chunk,
                                   progress=progress, reuse=t52)
    return ComparisonRun(t51, t51r, t52, t53, to_json(seed, n, table_5_1=t51, table_5_1_random=t51r,
                                                        table_5_2=t52, table_5_3=t53))


def total_work(trials: int, table: str) -> int:
    """How many progress units :func:`compare` reports for ``trials`` and ``table``."""
    n = as_count(trials, "trials", minimum=2)
    check_choice(table, "table", TABLES + ("all",))
    work = 0
    if table in ("5.1", "all"):
        work += C.TRIALS_PER_TABLE + n
    work += n * sum(table in (t, "all") for t in ("5.2", "5.3"))
    return work


#: What a run holds per trial at its peak, bytes, measured with tracemalloc on 600-step runs: the
#: simulated states and their measurements, the readings and the direction cosine matrices of every
#: trial at once (Tables 5.2-5.3; the filters run in blocks of ``chunk`` trials), and what Table
#: 5.1's fresh draws keep. Beside them, the interpreter and its libraries (about 100 MB resident).
_BYTES_PER_TRIAL = {"estimation": 270_000, "ann": 35_000}
_BASE_BYTES = 120_000_000


def memory_estimate(trials: int, table: str = "all") -> int:
    """The memory :func:`compare` needs at its peak for ``trials`` trials of ``table``, bytes (about).

    Linear in the trials: the simulation of Tables 5.2-5.3 draws every trial at once, about
    270 kB each for 600 steps, so that a run's random numbers do not depend on how it is
    blocked; the command line refuses a run that does not fit before it starts.
    """
    n = as_count(trials, "trials", minimum=0)
    check_choice(table, "table", TABLES + ("all",))
    kind = "ann" if table == "5.1" else "estimation"
    return _BASE_BYTES + _BYTES_PER_TRIAL[kind] * n


def dumps(result: Mapping[str, Any]) -> str:
    """The JSON text of :func:`to_json`'s dict."""
    return json.dumps(result, indent=1)
