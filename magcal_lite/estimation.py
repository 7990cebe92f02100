r"""One estimation trial of the thesis's Tables 5.2-5.3: its set-up, its simulation, the
attitudes of its three methods, eq. 5.4 on them, and the Cramér-Rao bounds.

Defined in the chapter "The comparison, rerun" (``book/comparison.md``), whose harness
(:mod:`magcal_lite.comparison`) runs the tables from these pieces; every name here is importable
from ``magcal_lite.comparison`` as well.

The attitude of eq. 5.1 is simulated for ``n_steps`` steps of 2.5 s from the thesis's initial
state; its six states are measured with white noise (the thesis's 0.0289 and 0.0069, read in
``sigma_unit``: degrees by default, as the thesis's EKF2 column requires); Table 5.3 adds a
further "gyro error" of ``gyro_noise_deg`` (deg) to the measured Euler angles; the magnetometer
reads :math:`\mathbf m_k = A(\mathbf x_k)\mathbf M_k + \mathbf b + \mathbf v_k` with
:math:`\mathbf v_k \sim \mathcal N(0, \sigma_m^2 I)` and the dipole field of eq. 2.1 along the
orbit as :math:`\mathbf M_k`; :math:`\sigma_m` is estimated per table from the spread of the
thesis's own trials (:func:`thesis_noise_estimate`). Every method of a trial sees the same random
numbers (common random numbers): the same state measurements, the same gyro errors, the same
magnetometer noise.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite import _kernels, attitude, ekf, lsq, significance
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
    "EstimationData",
    "simulate_estimation",
    "simulate_tables",
    "body_field",
    "rotate_field",
    "ls_bias",
    "method_attitudes",
    "crlb_sd",
    "attitude_jacobian",
    "crlb_measured_sd",
]


#: The thesis's three estimation methods: where the attitude fed to eq. 5.4 comes from.
METHODS: tuple[str, ...] = ("GYRO+LS", "EKF1+LS", "EKF2+LS")
#: Tables that the harness reruns.
TABLES: tuple[str, ...] = ("5.1", "5.2", "5.3")
#: Which states each filter measures (EKF1: all six; EKF2: the three rates).
_MEASURED: dict[str, tuple[int, ...]] = {"EKF1+LS": (0, 1, 2, 3, 4, 5), "EKF2+LS": (3, 4, 5)}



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


def thesis_noise_estimate(
    table: str, methods: Sequence[str] = NOISE_METHODS, level: float = 0.95
) -> NoiseEstimate:
    """Estimate sigma_m (G) from the printed per-trial estimates of Table ``"5.2"``
    or ``"5.3"``.

    The rows of ``methods`` are pooled about their own means
    (:func:`magcal_lite.significance.pooled_sd`) and scaled by the square root of the
    steps per trial. The default rows, GYRO+LS and EKF1+LS, use an attitude whose
    error moves eq. 5.4 by well under a tenth of sigma_m/sqrt(600) in either reading;
    EKF2+LS is left out, so that its rows can test the reading
    (``book/ekf_thesis_filters.md``). The interval assumes independent, normal
    trials: the thesis's methods drew separate noise (``book/comparison.md``) and the
    axes are independent.
    """
    check_choice(table, "table", ("5.2", "5.3"))
    rows = C.thesis_tables()[f"table_5_{table[-1]}"]
    names = tuple(methods)
    for m in names:
        check_choice(m, "methods", METHODS)
    pooled = significance.pooled_sd(
        [rows[m][c]["per_trial"] for m in names for c in ("bx", "by", "bz")], level
    )
    root = np.sqrt(C.STEPS_PER_TRIAL)
    return NoiseEstimate(
        table,
        float(pooled.sd * root),
        (float(pooled.interval[0] * root), float(pooled.interval[1] * root)),
        pooled.dof,
        pooled.level,
        names,
    )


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
        Magnetometer noise sigma_m per axis, G. The thesis says only "randn"; the
        spread of its trials implies about a tenth of a gauss: default Table 5.2's
        estimate (:data:`TABLE_NOISE_G`; :meth:`table` takes each table's own).
    sigma_unit : {"deg", "rad"}
        How to read the printed 0.0289 and 0.0069: degrees (default), as the thesis's
        EKF2 column requires (``book/ekf_thesis_filters.md``), or radians, the
        alternative.
    gyro_noise_deg : float
        Extra white error added to the measured Euler angles, deg (Table 5.3: 0.0289;
        Table 5.2: 0).
    u0_deg : float
        Argument of latitude at the first step, deg (the true bias is 10 % of the
        field at 1 deg).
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
        object.__setattr__(
            self, "n_steps", as_count(self.n_steps, "n_steps", minimum=2)
        )
        object.__setattr__(
            self,
            "magnetometer_std_G",
            as_scalar(self.magnetometer_std_G, "magnetometer_std_G", positive=True),
        )
        check_choice(self.sigma_unit, "sigma_unit", ("deg", "rad"))
        g = as_scalar(self.gyro_noise_deg, "gyro_noise_deg")
        if g < 0:
            raise ValueError(
                f"gyro_noise_deg must be >= 0 (a standard deviation, deg); got {g}"
            )
        object.__setattr__(self, "gyro_noise_deg", g)
        object.__setattr__(self, "u0_deg", as_scalar(self.u0_deg, "u0_deg"))
        b = as_float_array(self.true_bias_G, "true_bias_G")
        if b.shape != (3,):
            raise ValueError(
                f"true_bias_G must have three components (G); got shape {b.shape}"
            )
        object.__setattr__(self, "true_bias_G", tuple(float(v) for v in b))
        if not isinstance(self.params, attitude.AttitudeParams):
            raise TypeError(
                f"params must be an AttitudeParams; got {type(self.params).__name__}"
            )

    @classmethod
    def table(cls, name: str, **changes: Any) -> EstimationSetup:
        """The setup of Table ``"5.2"`` or ``"5.3"`` (gyro error 0.0289 deg), at that
        table's sigma_m, with ``changes``."""
        check_choice(name, "name", ("5.2", "5.3"))
        gyro = C.TABLE_5_3_ATTITUDE_NOISE_DEG if name == "5.3" else 0.0
        base = cls(gyro_noise_deg=gyro, magnetometer_std_G=TABLE_NOISE_G[name])
        return replace(base, **changes)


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


def simulate_estimation(setup: EstimationSetup, n_trials: int,
                        rng: np.random.Generator, *,
                        true_field_G: ArrayLike | None = None) -> EstimationData:
    """Simulate ``n_trials`` trials of the experiment of Tables 5.2-5.3.

    The random numbers are drawn in a fixed order (state noise, gyro error,
    magnetometer noise), the gyro error even when its standard deviation is 0, so
    that Tables 5.2 and 5.3 run from the same seed share their state and
    magnetometer noise.

    Parameters
    ----------
    setup : EstimationSetup
    n_trials : int
    rng : numpy.random.Generator
        The only source of randomness.
    true_field_G : array_like, shape (n_steps + 1, 3), optional
        The field the magnetometer sees (orbit frame, G), if not the reference dipole
        (e.g. IGRF-14, :func:`magcal_lite.comparison.igrf_reference_field`).
    """
    if not isinstance(setup, EstimationSetup):
        kind = type(setup).__name__
        raise TypeError(f"setup must be an EstimationSetup; got {kind}")
    return simulate_tables([setup], n_trials, rng, true_field_G=true_field_G)[0]


def simulate_tables(setups: Sequence[EstimationSetup], n_trials: int,
                    rng: np.random.Generator, *,
                    true_field_G: ArrayLike | None = None) -> list[EstimationData]:
    """:func:`simulate_estimation` for several setups from one set of random numbers.

    The setups may differ in ``gyro_noise_deg``, ``magnetometer_std_G`` and
    ``true_bias_G`` only (Tables 5.2 and 5.3). Each result equals
    ``simulate_estimation(setup, n_trials, r)`` with ``r`` a generator in ``rng``'s
    present state, number for number: the same draws, in the same order, scaled by
    each setup's own noise. The draws are those of
    :func:`magcal_lite.attitude.simulate` (the measurement noise of the six states),
    then the gyro error, then the magnetometer noise; they and the truth are made
    once, and the truth, which has no process noise and so is the same in every
    trial, is stepped for one trial.
    """
    setups = list(setups)
    if not setups or not all(isinstance(s, EstimationSetup) for s in setups):
        raise TypeError("setups must be a non-empty sequence of EstimationSetup")
    first = setups[0]
    same = ("n_steps", "sigma_unit", "u0_deg", "params")
    if any(getattr(s, a) != getattr(first, a) for s in setups for a in same):
        raise ValueError(f"setups must agree in {', '.join(same)}")
    n = as_count(n_trials, "n_trials")
    check_rng(rng)
    one = attitude.simulate(first.n_steps, first.params,                # the truth,
                            rng=np.random.default_rng(0),               # one trial
                            measurement_std=np.zeros(6))
    states = np.broadcast_to(one.states, (n,) + one.states.shape).copy()
    sigma = attitude.thesis_measurement_std(first.sigma_unit)
    base = states + sigma * rng.standard_normal(states.shape)  # as attitude.simulate
    z_gyro = rng.standard_normal((n, first.n_steps + 1, 3))
    z_mag = rng.standard_normal((n, first.n_steps + 1, 3))
    u_deg = fieldmod.argument_of_latitude_deg(one.t_s, u0_deg=first.u0_deg)
    reference = fieldmod.dipole_field(u_deg)
    if true_field_G is None:
        truth = reference
    else:
        truth = as_float_array(true_field_G, "true_field_G")
        if truth.shape != reference.shape:
            raise ValueError(f"true_field_G must have shape {reference.shape} "
                             f"(orbit frame, G); got {truth.shape}")
    body = rotate_field(states[:1, :, :3], truth,                     # A(x_k) M_k
                        first.params.dcm_form)
    body = np.broadcast_to(body, (n,) + body.shape[1:])
    out = []
    for setup in setups:
        measured = base.copy()
        measured[..., :3] += z_gyro * np.radians(setup.gyro_noise_deg)
        mag = body + np.array(setup.true_bias_G) + setup.magnetometer_std_G * z_mag
        out.append(EstimationData(setup, one.t_s, states, measured, reference, truth,
                                  mag))
    return out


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


def body_field(data: EstimationData, angles_rad: ArrayLike, name: str,
               reference_field_G: NDArray[np.float64] | None = None, *,
               backend: str = "auto") -> NDArray[np.float64]:
    """A(angles_k) M_k for every trial over steps 1 ... n_steps, (N, n_steps, 3), G.

    ``angles_rad`` (N, n_steps + 1, 3) are roll, pitch, yaw in rad, checked under ``name``; M is
    ``reference_field_G`` (default ``data.reference_field_G``); ``backend`` as for
    :func:`rotate_field`.
    """
    d = _check_data(data)
    ang = _trial_angles(angles_rad, name, d)
    M = d.reference_field_G if reference_field_G is None else reference_field_G
    return rotate_field(ang[:, 1:], M[1:], d.setup.params.dcm_form, backend=backend)


#: The components an elementary frame rotation R_axis mixes: (i, j) with, for the angle a,
#: R v = v but v_i' = cos a v_i + sin a v_j and v_j' = cos a v_j - sin a v_i
#: (``rotations.rotation``: R3 = [[c, s, 0], [-s, c, 0], [0, 0, 1]]).
_MIXED = {1: (1, 2), 2: (2, 0), 3: (0, 1)}


def rotate_field(angles_rad: NDArray[np.float64], M: NDArray[np.float64], form: str, *,
                 backend: str = "auto") -> NDArray[np.float64]:
    """A(angles) M, (..., K, 3), for roll, pitch, yaw ``angles_rad`` (..., K, 3), rad, and M (K, 3).

    The same as ``einsum("...kij,kj->...ki", attitude.dcm(roll, pitch, yaw, form), M)`` to
    rounding, without building the matrices: the rotations of ``DCM_FORMS[form]`` turn M one
    after another, last first, two components each. ``backend`` as for
    :func:`magcal_lite.ekf.run_filter`: "auto" runs a compiled kernel for (N, K, 3) angles where
    numba is installed (equal to this code to rounding), "numpy" the code below.
    """
    _kernels.check_backend(backend)
    if backend != "numpy" and angles_rad.ndim == 3:
        compiled = _kernels.body_field(angles_rad, M, form, backend=backend)
        if compiled is not None:
            return compiled
    v = [np.broadcast_to(M[:, c], angles_rad.shape[:-1]) for c in range(3)]
    for axis, index in reversed(attitude.DCM_FORMS[form]):
        i, j = _MIXED[axis]
        a = angles_rad[..., index]
        c, s = np.cos(a), np.sin(a)
        v[i], v[j] = c * v[i] + s * v[j], c * v[j] - s * v[i]
    return np.stack(v, axis=-1)


def ls_bias(data: EstimationData, angles_rad: ArrayLike, reference_field_G: ArrayLike | None = None, *,
            backend: str = "auto") -> NDArray[np.float64]:
    """Eq. 5.4 for every trial, with the attitude from some source, over steps 1 ... n_steps.

    Parameters
    ----------
    data : EstimationData
    angles_rad : array_like, shape (N, n_steps + 1, 3)
        Roll, pitch, yaw used to build A_k, rad.
    reference_field_G : array_like, shape (n_steps + 1, 3), optional
        The reference field M_k (default ``data.reference_field_G``).
    backend : {"auto", "numba", "numpy"}
        "auto": the field and the mean in one compiled pass where numba is installed (equal to
        the NumPy code to rounding); "numpy": the code below.

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        Bias estimates, G.
    """
    d = _check_data(data)
    M = d.reference_field_G if reference_field_G is None else as_float_array(reference_field_G, "reference_field_G")
    if M.shape != d.reference_field_G.shape:
        raise ValueError(f"reference_field_G must have shape {d.reference_field_G.shape}; got {M.shape}")
    if _kernels.check_backend(backend) != "numpy":
        ang = _trial_angles(angles_rad, "angles_rad", d)
        compiled = _kernels.body_field(ang[:, 1:], M[1:], d.setup.params.dcm_form, d.magnetometer_G[:, 1:],
                                        backend)
        if compiled is not None:
            return compiled
    residual = d.magnetometer_G[:, 1:] - body_field(d, angles_rad, "angles_rad", M, backend="numpy")
    # Eq. 5.4 is the mean residual: lsq.estimate_bias with A = I and M = 0 on the residuals.
    n = residual.shape[1]
    eye = np.broadcast_to(np.eye(3), (n, 3, 3))
    return lsq.estimate_bias(residual, eye, np.zeros((n, 3))).bias


def method_attitudes(data: EstimationData, method: str) -> NDArray[np.float64]:
    """The attitude (N, n_steps + 1, 3) that ``method`` feeds to eq. 5.4, rad.

    ``GYRO+LS``: the measured angles; ``EKF1+LS``/``EKF2+LS``: the thesis's filter
    (§5.2.2, batched over the trials) on all six / the three rate measurements;
    ``truth``: the true attitude (the reference for the Cramér-Rao bound).
    """
    d = _check_data(data)
    check_choice(method, "method", METHODS + ("truth",))
    if method == "truth":
        return d.states[..., :3]
    if method == "GYRO+LS":
        return d.measured_states[..., :3]
    idx = _MEASURED[method]
    kf = ekf.thesis_filter(
        d.setup.params,
        measured_states=idx,
        sigma_unit=d.setup.sigma_unit,
        n_trials=d.n_trials,
    )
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
