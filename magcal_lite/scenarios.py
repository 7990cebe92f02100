"""The set-ups that several pages of the book start from, as functions.

A page of the book never reads another page's variables: where two pages work on the same
simulated data (the thesis's attitude trials, the filters run on them, the magnetometer that
flies with them), both call the function here, with the same seed, and get the same numbers.
Each function is built from the package's own pieces (:func:`magcal_lite.attitude.simulate`,
:func:`magcal_lite.ekf.thesis_filter`, :func:`magcal_lite.sensors.measure`, ...); no number is
typed here that the package already names.

Defined in the book's chapters on least squares (the nadir run of the bias estimate, on every
page past the line fit) and on the extended Kalman filter (the thesis's trials and filters, the
stress case, on its pages on the filters, on the least-squares bias fed by them and on the bias
filter); the printed Table 5.1 is read by both of the neural-network chapter's pages on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from magcal_lite import attitude, ekf, field, lsq, sensors
from magcal_lite import constants as C
from magcal_lite._validation import as_count, as_float_array, as_scalar, check_choice, check_rng

__all__ = [
    "TRIAL_SEEDS", "STRESS_SEED", "FilterRuns", "BiasReadings",
    "random_attitude_states", "thesis_trials", "thesis_filter_runs", "orbit_reference_field",
    "magnetometer_readings", "bias_from_attitude", "StressCase", "STRESS_NOISE_G", "stress_case",
    "BiasBounds", "bias_bounds",
    "NADIR_SEED", "NadirRun", "nadir_run", "whole_orbit_times_s", "ThesisTable51", "thesis_table_5_1",
]

TRIAL_SEEDS = {"deg": (2026, 5, 1), "rad": (2026, 5, 2)}
"""The seeds of the chapter's attitude trials, one per reading of the printed sigmas."""

STRESS_SEED = (2026, 5, 3)
"""The seed of the stress case's magnetometer noise."""

STRESS_NOISE_G = 0.005
"""The stress case's magnetometer noise, G (500 nT: quiet beside the thesis's tables)."""


def random_attitude_states(n_states: int = 2000, *, rng: np.random.Generator) -> NDArray[np.float64]:
    """Random states of eq. 5.1, shape ``(n_states, 6)``, for checking a model function.

    Angles of about 0.5 rad (the yaw 3 rad), the roll uniform in (-1.2, 1.2) rad, away from the
    +/-90 deg singularity of the kinematics, and rates of 2e-3 rad/s (2e-2 about z): the states
    on which the chapter checks the DCM forms and the Jacobian of eq. 5.1.
    """
    n = as_count(n_states, "n_states")
    check_rng(rng)
    states = rng.normal(size=(n, 6)) * [0.5, 0.5, 3.0, 2e-3, 2e-3, 2e-2]       # rad, rad/s
    states[:, 0] = rng.uniform(-1.2, 1.2, size=n)
    return states


def thesis_trials(sigma_unit: str = "deg", n_trials: int = 150, *,
                  params: attitude.AttitudeParams | None = None,
                  rng: np.random.Generator | None = None) -> attitude.Trajectory:
    """The thesis's attitude trials: ``n_trials`` runs of eq. 5.1 over 600 steps, every state measured.

    Parameters
    ----------
    sigma_unit : {"deg", "rad"}
        How the printed 0.0289 and 0.0069 are read (:func:`~magcal_lite.attitude.thesis_measurement_std`).
    n_trials : int
        Trials, simulated at once (the chapter's Monte Carlo: 150).
    params : AttitudeParams, optional
        The model (default: eq. 5.1 as printed).
    rng : numpy.random.Generator, optional
        Default: a generator seeded with ``TRIAL_SEEDS[sigma_unit]``, so that every page that asks
        for these trials gets the same ones.
    """
    check_choice(sigma_unit, "sigma_unit", ("deg", "rad"))
    if rng is None:
        rng = np.random.default_rng(TRIAL_SEEDS[sigma_unit])
    return attitude.simulate(C.STEPS_PER_TRIAL, params or attitude.AttitudeParams(), rng,
                             sigma=attitude.thesis_measurement_std(sigma_unit),
                             n_trials=as_count(n_trials, "n_trials"))


@dataclass(frozen=True)
class FilterRuns:
    """The thesis's two filters run over a set of trials.

    Attributes
    ----------
    trials : attitude.Trajectory
        The trials (truth and measurements).
    ekf1, ekf2 : ekf.FilterHistory
        EKF1 (all six states measured) and EKF2 (the rates only), with the NEES against the truth.
    ekf1_final_P, ekf2_final_P : numpy.ndarray, shape (N, 6, 6)
        Each filter's covariance after the last step.
    """

    trials: attitude.Trajectory
    ekf1: ekf.FilterHistory
    ekf2: ekf.FilterHistory
    ekf1_final_P: NDArray[np.float64]
    ekf2_final_P: NDArray[np.float64]


EKF_MEASURED_STATES = {"EKF1": (0, 1, 2, 3, 4, 5), "EKF2": (3, 4, 5)}
"""The states each of the thesis's filters measures."""


def thesis_filter_runs(trials: attitude.Trajectory, sigma_unit: str = "deg", *,
                       params: attitude.AttitudeParams | None = None) -> FilterRuns:
    """Run EKF1 and EKF2 with the thesis's tuning (:func:`~magcal_lite.ekf.thesis_filter`) over every trial.

    ``sigma_unit`` must be the reading the trials were drawn with (the filters' R).
    """
    if not isinstance(trials, attitude.Trajectory) or trials.states.ndim != 3:
        raise TypeError("trials must be an attitude.Trajectory of several trials (thesis_trials)")
    check_choice(sigma_unit, "sigma_unit", ("deg", "rad"))
    n_trials = trials.states.shape[0]
    out = {}
    for name, idx in EKF_MEASURED_STATES.items():
        kf = ekf.thesis_filter(params, measured_states=idx, sigma_unit=sigma_unit, n_trials=n_trials)
        history = ekf.run_filter(kf, trials.measurements[:, 1:, list(idx)], truth=trials.states)
        out[name] = (history, kf.P)
    return FilterRuns(trials, out["EKF1"][0], out["EKF2"][0], out["EKF1"][1], out["EKF2"][1])


def orbit_reference_field(t_s: NDArray[np.float64], u0_deg: float = 1.0, *, unit: str = "G") -> NDArray[np.float64]:
    """The reference field M_k of eq. 5.2 at times ``t_s``: the dipole of eq. 2.1 along the orbit.

    ``t_s`` is a 1-D sequence of times, s. The argument of latitude advances at the orbital rate
    from ``u0_deg`` (the thesis's trials: 1 deg); returns shape ``(len(t_s), 3)``, orbit frame,
    in ``unit`` ("G" or "nT").
    """
    t = as_float_array(t_s, "t_s")
    if t.ndim != 1:
        raise ValueError(f"t_s must be a 1-D sequence of times (n,), s; got shape {t.shape}")
    u = field.argument_of_latitude_deg(t, u0_deg=u0_deg)
    return field.dipole_field(u, unit=unit)


@dataclass(frozen=True)
class BiasReadings:
    """A magnetometer flown along a set of attitude trials (eq. 5.2: m_k = A(x_k) M_k + b + v_k).

    Attributes
    ----------
    reference_field_G : numpy.ndarray, shape (n_steps + 1, 3)
        M_k, orbit frame, G.
    true_dcm : numpy.ndarray, shape (N, n_steps + 1, 3, 3)
        A(x_k) of the true attitude.
    magnetometer : sensors.SensorModel
        The sensor (the thesis's true bias, white noise).
    readings_G : numpy.ndarray, shape (N, n_steps + 1, 3)
        What it reads, G.
    """

    reference_field_G: NDArray[np.float64]
    true_dcm: NDArray[np.float64]
    magnetometer: sensors.SensorModel
    readings_G: NDArray[np.float64]


def magnetometer_readings(trials: attitude.Trajectory, noise_std_G: float, *, rng: np.random.Generator,
                          form: str = "printed") -> BiasReadings:
    """What a magnetometer with the thesis's true bias and noise ``noise_std_G`` (G) reads on ``trials``.

    The field is :func:`orbit_reference_field` at the trials' times, rotated into the body by the
    true attitude's DCM of ``form`` (:func:`~magcal_lite.attitude.dcm`).
    """
    if not isinstance(trials, attitude.Trajectory):
        raise TypeError(f"trials must be an attitude.Trajectory (thesis_trials); got {type(trials).__name__}")
    check_rng(rng)
    M = orbit_reference_field(trials.t_s)
    A = attitude.dcm(*np.moveaxis(trials.states[..., :3], -1, 0), form=form)
    model = sensors.SensorModel(bias=C.TRUE_BIAS_G, noise_std=noise_std_G)
    return BiasReadings(M, A, model, sensors.measure(np.einsum("...kij,kj->...ki", A, M), model, rng))


def bias_from_attitude(angles_rad: NDArray[np.float64], readings_G: NDArray[np.float64],
                       reference_field_G: NDArray[np.float64], form: str = "printed") -> NDArray[np.float64]:
    """Eq. 5.4 for every trial, with the attitude from some source; steps 1 ... n_steps.

    Parameters
    ----------
    angles_rad : array_like, shape (N, n_steps + 1, 3)
        Roll, pitch, yaw used to build A_k (the truth, the measured states or a filter's estimate).
    readings_G : array_like, shape (N, n_steps + 1, 3)
    reference_field_G : array_like, shape (n_steps + 1, 3)

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        The least-squares bias of each trial, G.
    """
    ang = as_float_array(angles_rad, "angles_rad")
    m = as_float_array(readings_G, "readings_G")
    M = as_float_array(reference_field_G, "reference_field_G")
    if ang.ndim != 3 or ang.shape[-1] != 3 or m.shape != ang.shape or M.shape != ang.shape[1:]:
        raise ValueError("angles_rad and readings_G must have shape (N, n_steps + 1, 3) and "
                         f"reference_field_G (n_steps + 1, 3); got {ang.shape}, {m.shape}, {M.shape}")
    A = attitude.dcm(*np.moveaxis(ang[:, 1:], -1, 0), form=form)
    return np.array([lsq.estimate_bias(m[j, 1:], A[j], M[1:]).bias for j in range(len(A))])


@dataclass(frozen=True)
class StressCase:
    """The chapter's stress case: a poor attitude and a quiet magnetometer.

    Attributes
    ----------
    runs : FilterRuns
        The radian-reading trials (attitude noise 0.0289 rad) and EKF1, EKF2 on them.
    readings : BiasReadings
        The magnetometer (noise :data:`STRESS_NOISE_G`) on those trials.
    """

    runs: FilterRuns
    readings: BiasReadings

    @property
    def magnetometer_noise_G(self) -> float:
        """The magnetometer's noise sigma_m, G."""
        return float(self.readings.magnetometer.noise_std)


def stress_case(n_trials: int = 150) -> StressCase:
    """The stress case of the chapter on the EKF, the same for every page that asks for it.

    The thesis's figures read as radians (:func:`thesis_trials` with ``"rad"``), the thesis's
    filters on them, and a magnetometer of noise :data:`STRESS_NOISE_G` seeded with
    :data:`STRESS_SEED`.
    """
    runs = thesis_filter_runs(thesis_trials("rad", n_trials), "rad")
    readings = magnetometer_readings(runs.trials, STRESS_NOISE_G, rng=np.random.default_rng(STRESS_SEED))
    return StressCase(runs, readings)


@dataclass(frozen=True)
class BiasBounds:
    """The yardsticks of the least-squares bias on a set of trials, G per axis.

    Attributes
    ----------
    attitude_known : float
        The Cramér-Rao bound with the attitude known, sigma_m / sqrt(n) (:func:`~magcal_lite.lsq.crlb_bias`).
    attitude_measured : numpy.ndarray, shape (3,)
        The bound with the attitude measured with the trials' noise
        (:func:`~magcal_lite.lsq.crlb_bias_attitude_measured`, along the trials' true trajectory).
    """

    attitude_known: float
    attitude_measured: NDArray[np.float64]


def bias_bounds(case: StressCase) -> BiasBounds:
    """The attitude-known and attitude-measured bounds of the bias in ``case`` (every trial flies one attitude)."""
    if not isinstance(case, StressCase):
        raise TypeError(f"case must be a StressCase (stress_case()); got {type(case).__name__}")
    trials, M = case.runs.trials, case.readings.reference_field_G
    sigma_m = case.magnetometer_noise_G
    x_true = trials.states[0, 1:]
    partials = attitude.dcm_partials(x_true[:, 0], x_true[:, 1], x_true[:, 2])
    J = np.swapaxes(np.einsum("kaij,kj->kai", partials, M[1:]), -1, -2)     # d(A M_k)/d(angles)
    n = x_true.shape[0]
    known = float(np.sqrt(lsq.crlb_bias(sigma_m, n_samples=n)[0, 0]))
    measured = np.sqrt(np.diag(lsq.crlb_bias_attitude_measured(sigma_m, J, trials.sigma[0])))
    return BiasBounds(known, measured)


NADIR_SEED = (2027, 3)
"""The seed of the nadir run's attitude wander (:func:`nadir_run`)."""


@dataclass(frozen=True)
class NadirRun:
    """The geometry of the thesis's bias runs, as the least-squares pages build it.

    Attributes
    ----------
    t_s : numpy.ndarray, shape (n,)
        Times, s (steps of 2.5 s).
    u_deg : numpy.ndarray, shape (n,)
        Argument of latitude, deg, advancing at the orbital rate from 1 deg.
    reference_field_G : numpy.ndarray, shape (n, 3)
        M_k, the dipole of eq. 2.1 in the orbit frame, G.
    angles_rad : numpy.ndarray, shape (n, 3)
        Roll, pitch, yaw of the body, rad: small white wander about nadir pointing.
    dcm : numpy.ndarray, shape (n, 3, 3)
        A_k, the 3-2-1 matrices of those angles (:func:`~magcal_lite.lsq.euler_321_dcm`).
    body_field_G : numpy.ndarray, shape (n, 3)
        B_k = A_k M_k, the true field in the body frame, G.
    """

    t_s: NDArray[np.float64]
    u_deg: NDArray[np.float64]
    reference_field_G: NDArray[np.float64]
    angles_rad: NDArray[np.float64]
    dcm: NDArray[np.float64]
    body_field_G: NDArray[np.float64]


def nadir_run(n_steps: int = C.STEPS_PER_TRIAL, *, angle_std_rad: float = 0.02,
              rng: np.random.Generator | None = None) -> NadirRun:
    """The quarter orbit of the thesis's bias runs with a nadir-pointing body that
    wanders slightly.

    ``n_steps`` steps of 2.5 s from u = 1 deg, the dipole field of eq. 2.1, and roll,
    pitch and yaw drawn white with standard deviation ``angle_std_rad`` (>= 0), a
    stand-in for the attitude that eq. 5.1 produces. ``rng`` defaults to a generator
    seeded with :data:`NADIR_SEED`, so that every page that asks for the run gets the
    same one.
    """
    n = as_count(n_steps, "n_steps")
    std = as_scalar(angle_std_rad, "angle_std_rad", nonnegative=True)
    rng = np.random.default_rng(NADIR_SEED) if rng is None else check_rng(rng)
    t = C.TIME_STEP_S * np.arange(n)
    u = field.argument_of_latitude_deg(t, u0_deg=1.0)
    M = orbit_reference_field(t)
    angles = rng.normal(0.0, std, size=(n, 3))
    A = lsq.euler_321_dcm(*angles.T)
    return NadirRun(t, u, M, angles, A, np.einsum("kij,kj->ki", A, M))


def whole_orbit_times_s() -> NDArray[np.float64]:
    """Times of one whole orbit in steps of 2.5 s, s (the pages' whole-orbit geometries)."""
    return C.TIME_STEP_S * np.arange(int(field.orbital_period_s() / C.TIME_STEP_S))


@dataclass(frozen=True)
class ThesisTable51:
    """The thesis's Table 5.1 as printed, per trial (the neural-network pages hold their reruns against it).

    Attributes
    ----------
    rows : list of dict
        The printed rows (:func:`~magcal_lite.constants.thesis_tables`), parameters and errors.
    mean_error_deg, rms_error_deg : numpy.ndarray, shape (10,)
        The printed mean and RMS heading errors of the ten trials, deg.
    """

    rows: list
    mean_error_deg: NDArray[np.float64]
    rms_error_deg: NDArray[np.float64]


def thesis_table_5_1() -> ThesisTable51:
    """The thesis's Table 5.1, its ten trials' printed errors as arrays."""
    rows = C.thesis_tables()["table_5_1"]["rows"]
    return ThesisTable51(rows, np.array([r["mean_error_deg"] for r in rows]),
                         np.array([r["rms_error_deg"] for r in rows]))
