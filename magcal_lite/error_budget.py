r"""The error budget of magnetometer attitude: from residual nT to degrees along the orbit.

Defined in the chapter "What a calibrated magnetometer is for: attitude, and the error budget"
(``book/attitude_determination.md``).

The attitude is solved sample by sample by TRIAD (:func:`magcal_lite.attitude_determination.triad`)
with the sun sensor first and the magnetometer second, along the thesis's circular orbit. A
calibrated magnetometer reads

.. math:: \mathbf m = (I + E)\,\mathbf B + \delta\mathbf b,

with a residual matrix error :math:`E` (scale factor and misalignment) and a residual bias
:math:`\delta\mathbf b` (nT); the reference field may differ from the truth too. Everything here is
in nT and the orbit frame of eq. 2.1 (x along track, y orbit normal, z radial up).

:func:`course_residuals` obtains the residual errors of the calibrations the course builds by
calling their own functions (``comparison.simulate_estimation``, ``comparison.ls_bias``,
``comparison.method_attitudes``, ``comparison.attitude_independent_bias``,
``ann_calibration.make_heading_data`` and ``ann_calibration.train_calibration_net``), so the budget
follows any change in those modules.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite import ann, ann_calibration, attitude, comparison, ekf
from magcal_lite import attitude_determination as ad
from magcal_lite import constants as C
from magcal_lite import field as fieldmod
from magcal_lite._validation import as_count, as_float_array, as_scalar, as_vectors, check_rng

__all__ = [
    "sun_direction",
    "in_eclipse",
    "OrbitGeometry",
    "orbit_geometry",
    "ResidualCalibration",
    "random_residuals",
    "ann_residual",
    "course_residuals",
    "attitude_errors_deg",
    "triad_error_gradient",
    "noise_attitude_sd_deg",
    "spacecraft_dipole_nT",
    "distance_for_field_m",
    "magnetometer_filter",
    "euler_attitude_error_deg",
]

_NT_PER_G = 1e5


def sun_direction(u_deg: ArrayLike, beta_deg: float = C.BUDGET_SUN_BETA_DEG,
                  sun_u_deg: float = C.BUDGET_SUN_U_DEG) -> NDArray[np.float64]:
    r"""The unit vector to the Sun in the orbit frame at arguments of latitude ``u_deg``, (..., 3).

    The Sun lies ``beta_deg`` out of the orbit plane (the beta angle) and, projected on the plane,
    at argument of latitude ``sun_u_deg``; over one orbit it is fixed in inertial space, so
    :math:`\hat{\mathbf s} = [\cos\beta\sin(u_s - u),\ \sin\beta,\ \cos\beta\cos(u - u_s)]`.
    """
    u = np.radians(as_float_array(u_deg, "u_deg"))
    beta = np.radians(as_scalar(beta_deg, "beta_deg"))
    us = np.radians(as_scalar(sun_u_deg, "sun_u_deg"))
    if not abs(beta) <= np.pi / 2:
        raise ValueError(f"beta_deg must lie in [-90, 90]; got {beta_deg}")
    return np.stack([np.cos(beta) * np.sin(us - u), np.full_like(u, np.sin(beta)), np.cos(beta) * np.cos(u - us)], -1)


def in_eclipse(u_deg: ArrayLike, beta_deg: float = C.BUDGET_SUN_BETA_DEG, sun_u_deg: float = C.BUDGET_SUN_U_DEG,
               altitude_km: float = C.ALTITUDE_KM) -> NDArray[np.bool_]:
    """Whether the satellite is in the Earth's shadow (cylindrical shadow, spherical Earth), shape of ``u_deg``.

    In shadow when on the night side (the Sun's radial component negative) and closer to the
    Earth-Sun line than the Earth's radius, 6378.140 km.
    """
    s = sun_direction(u_deg, beta_deg, sun_u_deg)
    r = C.EARTH_RADIUS_KM + as_scalar(altitude_km, "altitude_km")
    if r <= C.EARTH_RADIUS_KM:
        raise ValueError(f"altitude_km must be positive; got {altitude_km}")
    along = s[..., 2]                                  # cos of the angle between the radius and the Sun
    return (along < 0) & (r * np.sqrt(np.clip(1 - along**2, 0, None)) < C.EARTH_RADIUS_KM)


@dataclass(frozen=True)
class OrbitGeometry:
    """The sensors' view along the orbit: the field, the Sun and the attitude.

    Attributes
    ----------
    u_deg : numpy.ndarray, shape (n,)
        Argument of latitude, deg.
    field_nT : numpy.ndarray, shape (n, 3)
        The true field in the orbit (reference) frame, nT.
    sun : numpy.ndarray, shape (n, 3)
        Unit vector to the Sun, orbit frame.
    sunlit : numpy.ndarray of bool, shape (n,)
        Where a sun sensor sees the Sun.
    attitude : numpy.ndarray, shape (3, 3)
        The true attitude A (body from orbit frame), constant: an Earth-pointing satellite.
    """

    u_deg: NDArray[np.float64] = field(repr=False)
    field_nT: NDArray[np.float64] = field(repr=False)
    sun: NDArray[np.float64] = field(repr=False)
    sunlit: NDArray[np.bool_] = field(repr=False)
    attitude: NDArray[np.float64]

    @property
    def field_body_nT(self) -> NDArray[np.float64]:
        """The true field in the body frame, A B, nT, (n, 3)."""
        return self.field_nT @ self.attitude.T

    @property
    def sun_body(self) -> NDArray[np.float64]:
        """The Sun in the body frame, (n, 3)."""
        return self.sun @ self.attitude.T


def orbit_geometry(u_deg: ArrayLike | None = None, *, field_nT: ArrayLike | None = None,
                   beta_deg: float = C.BUDGET_SUN_BETA_DEG, sun_u_deg: float = C.BUDGET_SUN_U_DEG,
                   attitude_rad: Sequence[float] = C.INITIAL_STATE[:3], dcm_form: str = "printed") -> OrbitGeometry:
    """The geometry of the budget on the thesis's orbit (550 km, 85 deg).

    Parameters
    ----------
    u_deg : array_like, shape (n,), optional
        Default: one orbit, 0.5 ... 359.5 deg in steps of 1 deg.
    field_nT : array_like, shape (n, 3), optional
        The true field in the orbit frame, nT (default: the thesis's dipole, eq. 2.1).
    beta_deg, sun_u_deg : float
        The Sun's geometry (:func:`sun_direction`).
    attitude_rad : three floats
        Roll, pitch, yaw of the body (default: the thesis's initial attitude, rad), held constant.
    dcm_form : str
        The DCM of :func:`magcal_lite.attitude.dcm` (the thesis's printed form by default).
    """
    u = np.arange(0.5, 360.0, 1.0) if u_deg is None else as_float_array(u_deg, "u_deg")
    if u.ndim != 1 or u.size == 0:
        raise ValueError(f"u_deg must be 1-D and not empty; got shape {u.shape}")
    B = fieldmod.dipole_field(u, unit="nT") if field_nT is None else as_vectors(field_nT, "field_nT")
    if B.shape != u.shape + (3,):
        raise ValueError(f"field_nT must have shape {u.shape + (3,)}; got {B.shape}")
    ang = as_float_array(attitude_rad, "attitude_rad")
    if ang.shape != (3,):
        raise ValueError(f"attitude_rad must hold roll, pitch, yaw; got shape {ang.shape}")
    A = attitude.dcm(*ang, form=dcm_form)
    return OrbitGeometry(u, B, sun_direction(u, beta_deg, sun_u_deg), ~in_eclipse(u, beta_deg, sun_u_deg), A)


@dataclass(frozen=True)
class ResidualCalibration:
    """What a calibration leaves: calibrated readings are ``(I + E) B + db``, per trial.

    Attributes
    ----------
    name : str
    bias_nT : numpy.ndarray, shape (N, 3)
        Residual bias db per trial, body frame, nT.
    matrix : numpy.ndarray, shape (N, 3, 3)
        Residual matrix error E per trial (scale factors on the diagonal, misalignment off it),
        dimensionless.
    """

    name: str
    bias_nT: NDArray[np.float64] = field(repr=False)
    matrix: NDArray[np.float64] = field(repr=False)

    def __post_init__(self) -> None:
        b = as_float_array(self.bias_nT, "bias_nT")
        if b.ndim != 2 or b.shape[1] != 3 or b.shape[0] == 0:
            raise ValueError(f"bias_nT must have shape (N, 3), N >= 1; got {b.shape}")
        E = as_float_array(self.matrix, "matrix")
        if E.shape != (b.shape[0], 3, 3):
            raise ValueError(f"matrix must have shape ({b.shape[0]}, 3, 3); got {E.shape}")
        object.__setattr__(self, "bias_nT", b)
        object.__setattr__(self, "matrix", E)

    @property
    def n_trials(self) -> int:
        """Trials N."""
        return int(self.bias_nT.shape[0])

    def reading(self, field_body_nT: ArrayLike) -> NDArray[np.float64]:
        """Calibrated readings of a true body field (n, 3), per trial: shape (N, n, 3), nT."""
        B = as_vectors(field_body_nT, "field_body_nT")
        return B + np.einsum("nij,kj->nki", self.matrix, B) + self.bias_nT[:, None, :]


def random_residuals(name: str, n_trials: int, rng: np.random.Generator, *, bias_nT: float = 0.0,
                     scale: float = 0.0, misalignment_rad: float = 0.0) -> ResidualCalibration:
    """Residual errors of given sizes in random directions, for sensitivity studies.

    The bias has magnitude ``bias_nT`` in a uniformly random direction; each axis's scale-factor
    error is +/- ``scale`` with a random sign; the misalignment is a rotation of the sensor axes
    by ``misalignment_rad`` about a random axis. E = diag(1 + scale errors) R - I.
    """
    n = as_count(n_trials, "n_trials")
    check_rng(rng)
    sizes = {k: as_scalar(v, k) for k, v in (("bias_nT", bias_nT), ("scale", scale), ("misalignment_rad", misalignment_rad))}
    for k, v in sizes.items():
        if v < 0:
            raise ValueError(f"{k} must be >= 0 (a size; the direction is drawn); got {v}")
    d = rng.standard_normal((n, 3))
    bias = sizes["bias_nT"] * d / np.linalg.norm(d, axis=1, keepdims=True)
    signs = rng.choice([-1.0, 1.0], size=(n, 3))
    axis = rng.standard_normal((n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    half = 0.5 * sizes["misalignment_rad"]
    R = ad.quaternion_to_dcm(np.concatenate([np.sin(half) * axis, np.full((n, 1), np.cos(half))], axis=1))
    E = (1.0 + sizes["scale"] * signs)[:, :, None] * R - np.eye(3)
    return ResidualCalibration(name, bias, E)


def ann_residual(params: ann_calibration.TrialParameters, rng: np.random.Generator, **options: object) -> ResidualCalibration:
    r"""The residual of the thesis's ANN heading calibration (§5.1), trial by trial, as a 3-D error.

    Each trial's network is trained as the ANN chapter trains it (``make_heading_data`` and
    ``train_calibration_net``, options passed to both where they apply). The calibrated output of
    the noise-free distorted turn is an affine function of the true horizontal field,
    :math:`\mathbf c = (I + E_2)\mathbf t + \mathbf e`, fitted exactly by ``affine_lstsq``.
    The thesis's network calibrates only the two horizontal axes: :math:`E_2` and
    :math:`\mathbf e` (G, converted to nT) fill the x-y block and the z axis is taken as perfect,
    which makes this residual a lower bound for a three-axis sensor.
    """
    if not isinstance(params, ann_calibration.TrialParameters):
        raise TypeError(f"params must be TrialParameters; got {type(params).__name__}")
    check_rng(rng)
    train_keys = {"epochs", "learning_rate", "momentum", "hidden", "activation"}
    data_opts = {k: v for k, v in options.items() if k not in train_keys}
    train_opts = {k: v for k, v in options.items() if k in train_keys}
    bias = np.zeros((len(params), 3))
    E = np.zeros((len(params), 3, 3))
    for k in range(len(params)):
        trial = params.trial(k)
        data = ann_calibration.make_heading_data(trial, rng, **data_opts)
        result, sx, st = ann_calibration.train_calibration_net(data, rng, **train_opts)
        clean = ann_calibration.make_heading_data(trial, rng, **{**data_opts, "noise_fraction": 0.0})
        out = st.invert(ann.forward(result.net, sx.apply(clean.measured)))
        W, c = ann_calibration.affine_lstsq(clean.target, out)       # out = target @ W + c
        E[k, :2, :2] = W.T - np.eye(2)
        bias[k, :2] = c * _NT_PER_G
    return ResidualCalibration("ANN", bias, E)


def course_residuals(
    n_trials: int,
    rng: np.random.Generator,
    *,
    setup: comparison.EstimationSetup | None = None,
    ann_params: ann_calibration.TrialParameters | None = None,
    include_ann: bool = True,
) -> dict[str, ResidualCalibration]:
    """The residual errors of the calibrations the course builds, from their own
    functions.

    ``LS`` is eq. 5.4 with the measured attitude (GYRO+LS), ``EKF+LS`` eq. 5.4 with
    EKF1's attitude, ``attitude-independent`` the Gauss-Newton bias from field
    magnitudes (converged trials only), all on the same ``n_trials`` trials of
    ``setup`` (Table 5.2's by default, so its magnetometer noise and attitude-noise
    reading are the comparison's); ``ANN`` is :func:`ann_residual` on ``ann_params``
    (Table 5.1's ten rows by default). The estimators of Tables 5.2-5.3 estimate a
    bias only, so their matrix error E is zero. The ANN's experiment does not depend
    on ``setup``: ``include_ann=False`` leaves it out (e.g. for a second table's
    setup), and the other entries are unchanged for the same ``rng``.
    """
    s = comparison.EstimationSetup.table("5.2") if setup is None else setup
    if not isinstance(include_ann, bool):
        raise TypeError(
            f"include_ann must be a bool; got {type(include_ann).__name__}"
        )
    check_rng(rng)
    data = comparison.simulate_estimation(
        s, as_count(n_trials, "n_trials", minimum=2), rng
    )
    true = np.array(s.true_bias_G)
    out: dict[str, ResidualCalibration] = {}
    if include_ann:
        params = (
            ann_calibration.table_5_1_parameters()
            if ann_params is None
            else ann_params
        )
        out["ANN"] = ann_residual(params, rng)
    estimates = {
        "LS": comparison.ls_bias(data, comparison.method_attitudes(data, "GYRO+LS")),
        "EKF+LS": comparison.ls_bias(
            data, comparison.method_attitudes(data, "EKF1+LS")
        ),
    }
    ai, _, converged = comparison.attitude_independent_bias(data)
    estimates["attitude-independent"] = ai[converged]
    for name, est in estimates.items():
        err = (est - true) * _NT_PER_G
        out[name] = ResidualCalibration(name, err, np.zeros((len(err), 3, 3)))
    return out


def attitude_errors_deg(geometry: OrbitGeometry, readings_nT: ArrayLike, reference_nT: ArrayLike | None = None) -> NDArray[np.float64]:
    """TRIAD's attitude error (deg) at every sample, Sun first (exact), magnetometer second.

    Parameters
    ----------
    geometry : OrbitGeometry
    readings_nT : array_like, shape (..., n, 3)
        Calibrated magnetometer readings in the body frame (e.g. ``ResidualCalibration.reading``).
    reference_nT : array_like, shape (n, 3), optional
        The reference field model in the orbit frame (default: the true field, ``geometry.field_nT``).

    Returns
    -------
    numpy.ndarray, shape (..., n)
        The error angle, computed at every sample as if the Sun were visible: select
        ``geometry.sunlit`` for what a sun sensor delivers.
    """
    if not isinstance(geometry, OrbitGeometry):
        raise TypeError(f"geometry must be an OrbitGeometry; got {type(geometry).__name__}")
    m = as_vectors(readings_nT, "readings_nT")
    if m.ndim < 2 or m.shape[-2] != geometry.u_deg.size:
        raise ValueError(f"readings_nT must have shape (..., {geometry.u_deg.size}, 3); got {m.shape}")
    ref = geometry.field_nT if reference_nT is None else as_vectors(reference_nT, "reference_nT")
    if ref.shape != geometry.field_nT.shape:
        raise ValueError(f"reference_nT must have shape {geometry.field_nT.shape}; got {ref.shape}")
    A = ad.triad(geometry.sun_body, m, geometry.sun, ref)
    return ad.attitude_error_deg(A, geometry.attitude)


def triad_error_gradient(field_body_nT: ArrayLike, sun_body: ArrayLike) -> NDArray[np.float64]:
    r"""The first-order sensitivity of TRIAD (Sun first) to a magnetometer error, rad per nT, (..., 3).

    A small error :math:`\delta\mathbf m` of the reading turns the attitude about the Sun by
    :math:`\delta\phi = \mathbf g\cdot\delta\mathbf m` with
    :math:`\mathbf g = \hat{\mathbf n}/(|\mathbf B|\sin\theta)`, :math:`\hat{\mathbf n}` the unit
    normal of the Sun-field plane and :math:`\theta` the Sun-field angle. A reference-field error
    :math:`\delta\mathbf M` acts as :math:`-A\,\delta\mathbf M`.
    """
    B = as_vectors(field_body_nT, "field_body_nT")
    s = as_vectors(sun_body, "sun_body")
    c = np.cross(s / np.linalg.norm(s, axis=-1, keepdims=True), B / np.linalg.norm(B, axis=-1, keepdims=True))
    sin = np.linalg.norm(c, axis=-1, keepdims=True)
    if np.any(sin == 0):
        raise ValueError("the Sun and the field are parallel at some sample: TRIAD is undefined there")
    return c / (sin**2 * np.linalg.norm(B, axis=-1, keepdims=True))


def noise_attitude_sd_deg(geometry: OrbitGeometry, sigma_nT: float,
                          sun_sigma_rad: float = np.radians(C.SUN_SENSOR_ACCURACY_DEG)) -> NDArray[np.float64]:
    """Per-sample attitude error (deg, root of the trace of the covariance) from white noise, (n,).

    The magnetometer's direction error is ``sigma_nT / |B|`` rad per axis, the sun sensor's
    ``sun_sigma_rad`` (default: the thesis's Table 2.1, 1 arc-minute); the two-vector covariance
    is :func:`magcal_lite.attitude_determination.attitude_covariance`, the bound the optimal
    (q-method) solution attains.
    """
    if not isinstance(geometry, OrbitGeometry):
        raise TypeError(f"geometry must be an OrbitGeometry; got {type(geometry).__name__}")
    s_m = as_scalar(sigma_nT, "sigma_nT", positive=True)
    s_s = as_scalar(sun_sigma_rad, "sun_sigma_rad", positive=True)
    B = geometry.field_body_nT
    body = np.stack([geometry.sun_body, B], axis=-2)
    sig = np.stack([np.full(len(B), s_s), s_m / np.linalg.norm(B, axis=-1)], axis=-1)
    P = ad.attitude_covariance(body, sig)
    return np.degrees(np.sqrt(np.trace(P, axis1=-2, axis2=-1)))


def spacecraft_dipole_nT(moment_Am2: ArrayLike, position_m: ArrayLike) -> NDArray[np.float64]:
    r"""The field of a magnetic dipole (a bus's residual moment, a magnetorquer), nT, (..., 3).

    :math:`\mathbf B = \frac{\mu_0}{4\pi}\,\frac{3(\mathbf m\cdot\hat{\mathbf r})\hat{\mathbf r} - \mathbf m}{r^3}`
    at ``position_m`` (m) from the dipole ``moment_Am2`` (A m^2), via
    :func:`magcal_lite.field.dipole_field_vector`.
    """
    m = as_vectors(moment_Am2, "moment_Am2")
    r = as_vectors(position_m, "position_m")
    if np.any(np.linalg.norm(r, axis=-1) == 0):
        raise ValueError("position_m must not be zero: the field is evaluated away from the dipole")
    return fieldmod.dipole_field_vector(r * 1e-3, C.MU0_OVER_4PI_T_M_PER_A * m) * 1e9


def distance_for_field_m(moment_Am2: ArrayLike, field_nT: ArrayLike) -> NDArray[np.float64]:
    r"""The distance (m) at which a dipole's field on its axis, :math:`2\mu_0 m/(4\pi r^3)`, falls to ``field_nT``.

    The axis is the worst direction (twice the equatorial field), so beyond this distance the
    dipole adds at most ``field_nT`` in any direction.
    """
    m = as_float_array(moment_Am2, "moment_Am2")
    b = as_float_array(field_nT, "field_nT")
    if np.any(m < 0) or np.any(b <= 0):
        raise ValueError("moment_Am2 must be >= 0 and field_nT > 0")
    return np.cbrt(2 * C.MU0_OVER_4PI_T_M_PER_A * m / (b * 1e-9))


def magnetometer_filter(
    data: comparison.EstimationData,
    *,
    measured_states: Sequence[int] = (3, 4, 5),
    p0_diag: ArrayLike | None = None,
    q_state: float = C.EKF_Q_SCALE,
) -> ekf.FilterHistory:
    """The nine-state EKF (``ekf.BiasEKFModel``) on the comparison's data: attitude,
    rates and bias.

    With the default ``measured_states`` it measures the rates and the magnetometer
    only, the situation of an eclipse (no sun sensor). Q = ``q_state`` on the six
    attitude states (default the thesis's 0.001 per step, rad^2 and (rad/s)^2), 0 on
    the constant bias; R = the thesis's sigmas on the measured states (in the setup's
    ``sigma_unit``) and sigma_m^2 on the magnetometer; P0 = ``p0_diag`` (default: an
    informed P0, 0.1 rad on the angles, 1e-3 rad/s on the rates and 0.05 G on the
    bias, standard deviations).
    """
    if not isinstance(data, comparison.EstimationData):
        raise TypeError(f"data must be EstimationData; got {type(data).__name__}")
    model = ekf.BiasEKFModel(
        data.setup.params,
        data.reference_field_G,
        measured_states=tuple(measured_states),
    )
    p0 = np.square(C.INFORMED_P0_STD) if p0_diag is None else p0_diag
    kf = ekf.bias_filter(
        model,
        data.setup.magnetometer_std_G,
        data.n_trials,
        sigma_unit=data.setup.sigma_unit,
        p0_diag=p0,
        q_state=q_state,
    )
    z = np.concatenate(
        [
            data.measured_states[:, 1:, list(model.measured_states)],
            data.magnetometer_G[:, 1:],
        ],
        axis=-1,
    )
    return ekf.run_filter(kf, z, measurement_model=model.measurement_model)


def euler_attitude_error_deg(angles_est_rad: ArrayLike, angles_true_rad: ArrayLike, dcm_form: str = "printed") -> NDArray[np.float64]:
    """The rotation angle (deg) between the attitudes of two sets of Euler angles (..., 3), shape (...)."""
    e = as_vectors(angles_est_rad, "angles_est_rad")
    t = as_vectors(angles_true_rad, "angles_true_rad")
    A_e = attitude.dcm(e[..., 0], e[..., 1], e[..., 2], dcm_form)
    A_t = attitude.dcm(t[..., 0], t[..., 1], t[..., 2], dcm_form)
    return ad.attitude_error_deg(A_e, A_t)
