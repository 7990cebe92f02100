r"""The thesis's experiments (Tables 5.1-5.3) rerun in one harness, with their significance and
their extensions.

Defined in the chapter "The comparison, rerun" (``book/comparison.md``).

One estimation trial (its set-up, simulation and estimators: :mod:`magcal_lite.estimation`, whose
names are importable from here too) is run for every method of Tables 5.2-5.3 over many trials,
with common random numbers; Table 5.1 reruns the ANN calibration. The command line's plumbing
(:func:`~magcal_lite.cli.compare`, :func:`~magcal_lite.cli.to_json`, :func:`~magcal_lite.cli.dumps`, :func:`~magcal_lite.cli.total_work`, :func:`~magcal_lite.cli.memory_estimate`,
:func:`~magcal_lite.cli.setup_record`) lives in :mod:`magcal_lite.cli` and is importable from here as well.
"""

from __future__ import annotations

import datetime as _dt
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite import ann_calibration, attitude, ekf, lsq, realtime_calibration
from magcal_lite import constants as C
from magcal_lite import field as fieldmod
from magcal_lite._validation import as_count, as_float_array, check_choice, check_rng
from magcal_lite.estimation import (  # noqa: F401 (re-exported: the harness's names)
    METHODS,
    NOISE_METHODS,
    TABLE_NOISE_G,
    TABLES,
    EstimationData,
    EstimationSetup,
    NoiseEstimate,
    _check_data,
    body_field,
    attitude_jacobian,
    crlb_measured_sd,
    crlb_sd,
    ls_bias,
    method_attitudes,
    rotate_field,
    simulate_estimation,
    simulate_tables,
    thesis_noise_estimate,
)

__all__ = [
    "MethodSummary",
    "PairedDifference",
    "TableResult",
    "AnnTableResult",
    "run_estimation_table",
    "summarise",
    "paired_difference",
    "run_ann_table",
    "augmented_ekf_bias",
    "attitude_independent_bias",
    "full_calibration_bias",
    "ann_ekf_bias",
    "realtime_bias",
    "igrf_reference_field",
]

Progress = Callable[[int], Any]

#: The command line's names, defined in :mod:`magcal_lite.cli` and re-exported here.
_CLI_NAMES = frozenset({"setup_record", "to_json", "ComparisonRun", "compare", "total_work", "memory_estimate", "dumps"})


def __getattr__(name: str) -> Any:
    """The command line's names (:data:`_CLI_NAMES`), imported from ``magcal_lite.cli`` when first used."""
    if name in _CLI_NAMES:
        from magcal_lite import cli

        return getattr(cli, name)
    raise AttributeError(f"module 'magcal_lite.comparison' has no attribute {name!r}")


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


def paired_difference(
    a: ArrayLike, b: ArrayLike, true_bias_G: ArrayLike
) -> PairedDifference:
    """Compare two methods' estimates (N, 3) from the same trials, paired trial by
    trial."""
    ea, eb = as_float_array(a, "a"), as_float_array(b, "b")
    if ea.ndim != 2 or ea.shape[1] != 3 or ea.shape[0] < 2 or ea.shape != eb.shape:
        raise ValueError(
            "a and b must have the same shape (N, 3), N >= 2; "
            f"got {ea.shape} and {eb.shape}"
        )
    t = as_float_array(true_bias_G, "true_bias_G")
    if t.shape != (3,):
        raise ValueError(f"true_bias_G must have shape (3,); got {t.shape}")
    n = ea.shape[0]
    d = (ea - t) ** 2 - (eb - t) ** 2
    se = d.std(axis=0, ddof=1) / np.sqrt(n)
    diff = ea - eb
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(se > 0, d.mean(axis=0) / np.where(se > 0, se, 1.0), 0.0)
    from scipy import stats  # only here: the command line does not need it

    p = np.where(se > 0, 2 * stats.t.sf(np.abs(z), n - 1), 1.0)
    diff_se = diff.std(axis=0, ddof=1) / np.sqrt(n)
    return PairedDifference(d.mean(axis=0), se, z, p, diff.mean(axis=0), diff_se)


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


def ann_ekf_bias(
    data: EstimationData, attitude_rad: ArrayLike
) -> NDArray[np.float64]:
    r"""The thesis's first future-work idea made concrete: the ANN calibrates, the
    EKF supplies the targets.

    The thesis's network is linear (2-5-2, linear activations), so whatever it learns
    is an affine map; trained to convergence it is the least-squares affine map
    (``book/ann.md``). Here its 3-D version maps each reading m_k to the reference
    field turned into the body frame by the filter's attitude, :math:`A(\hat{\mathbf
    x}_k)\mathbf M_k \approx W^\mathsf{T} \mathbf m_k + \mathbf c`, fitted in closed
    form (``ann_calibration.affine_lstsq``), and the bias is the reading that maps to
    zero: :math:`\hat{\mathbf b} = -W^{-\mathsf{T}}\mathbf c`.

    Parameters
    ----------
    data : EstimationData
    attitude_rad : array_like, shape (N, n_steps + 1, 3)
        The filter's roll, pitch, yaw (e.g. ``method_attitudes(data, "EKF1+LS")``),
        rad.

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        Bias estimates, G.
    """
    d = _check_data(data)
    targets = body_field(d, attitude_rad, "attitude_rad")
    W, c = ann_calibration.affine_lstsq(d.magnetometer_G[:, 1:], targets)
    return -np.linalg.solve(np.swapaxes(W, -1, -2), c[..., None])[..., 0]


def realtime_bias(
    data: EstimationData,
    *,
    method: str = "ukf",
    parameters: str = "bias",
    n_trials: int | None = None,
    **options: Any,
) -> realtime_calibration.RealtimeCalibrationRun:
    r"""The real-time calibration without attitude
    (``realtime_calibration.calibrate_realtime``) on these trials.

    Each of the first ``n_trials`` trials (default all) is filtered sample by sample
    over steps 1 ... n_steps from its magnetometer readings, the reference magnitudes
    :math:`|\mathbf M_k|` and the setup's sigma_m, by ``method`` ("ukf" or "ekf"),
    estimating ``parameters`` ("bias", or "full": the bias and D). The NEES is taken
    against the true bias, and D = 0 (the harness's sensor has no scale-factor or
    misalignment error). Units: G. ``options`` (x0, P0, Q, alpha, beta, kappa) go to
    ``calibrate_realtime``; ``run.bias`` holds the estimates (n, 3).
    """
    d = _check_data(data)
    check_choice(parameters, "parameters", tuple(realtime_calibration.PARAMETERS))
    unknown = sorted(set(options) - {"x0", "P0", "Q", "alpha", "beta", "kappa"})
    if unknown:
        raise TypeError(
            "realtime_bias takes the filter options x0, P0, Q, alpha, beta, kappa; "
            f"got {', '.join(unknown)} (the readings, the reference magnitudes, "
            "sigma_m and the truth come from data)"
        )
    n = (
        d.n_trials
        if n_trials is None
        else as_count(n_trials, "n_trials", maximum=d.n_trials)
    )
    b = np.array(d.setup.true_bias_G)
    truth = b if parameters == "bias" else np.concatenate([b, np.zeros(6)])
    H = np.linalg.norm(d.reference_field_G[1:], axis=1)
    return realtime_calibration.calibrate_realtime(
        d.magnetometer_G[:n, 1:],
        H,
        d.setup.magnetometer_std_G,
        method=method,
        parameters=parameters,
        truth=truth,
        **options,
    )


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
