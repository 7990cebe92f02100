r"""The thesis's attitude model of an Earth-pointing satellite (eq. 5.1), its Jacobian and its DCM.

Defined in the chapter "Satellite attitude and the extended Kalman filter" (its page
``book/ekf_model.md``).

The state is :math:`x = [\phi, \theta, \psi, \omega_x, \omega_y, \omega_z]`: roll, pitch and yaw
of the body relative to the orbit frame (rad), and the body's inertial angular rate in body axes
(rad/s). The orbit frame is that of :mod:`magcal_lite.field` (x along track, y orbit normal,
z radial up); it turns at the orbital rate about its own y axis. Eq. 5.1 is an Euler-forward
step of

.. math::

    \dot\phi &= \omega_x\cos\psi - \omega_y\sin\psi, \\
    \dot\theta &= (\omega_x\sin\psi + \omega_y\cos\psi)/\cos\phi - \omega_{orb}, \\
    \dot\psi &= \tan\phi\,(\omega_x\sin\psi + \omega_y\cos\psi) + \omega_z, \\
    J_x\dot\omega_x &= (J_y - J_z)\,\omega_y\omega_z + M_x + s_x H_m\omega_z, \\
    J_y\dot\omega_y &= (J_z - J_x)\,\omega_x\omega_z + M_y, \\
    J_z\dot\omega_z &= (J_x - J_y)\,\omega_x\omega_y + M_z + s_z H_m\omega_x,

with the wheel signs :math:`(s_x, s_z) = (+1, +1)` as printed, or :math:`(+1, -1)` for a wheel
of momentum :math:`H_m` along +y (Euler's equations with a pitch wheel). Every function accepts a
batch of states of shape ``(..., 6)``.

The direction cosine matrices of eq. 5.2 (:data:`~magcal_lite.rotations.DCM_FORMS`, :func:`rotation`, :func:`dcm`,
:func:`dcm_partials`) are those of :mod:`magcal_lite.rotations`, importable from here too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite import constants as C
from magcal_lite._validation import as_count, as_float_array, as_scalar, as_vectors, check_choice, check_rng, rng_keyword
from magcal_lite.rotations import DCM_FORMS, _dcm, _dcm_partials, _rotation_rows, dcm, dcm_partials, rotation, skew

__all__ = [
    "WHEEL_CONVENTIONS",
    "DCM_FORMS",
    "AttitudeParams",
    "derivative",
    "step",
    "jacobian",
    "step_torch",
    "rotation",
    "dcm",
    "dcm_partials",
    "gravity_gradient_torque",
    "kinematic_mismatch",
    "thesis_measurement_std",
    "Trajectory",
    "simulate",
]

#: Sign conventions of the wheel terms: (s_x, s_z) multiplying H_m omega_z and H_m omega_x.
WHEEL_CONVENTIONS: dict[str, tuple[float, float]] = {
    "printed": (1.0, 1.0),   # eq. 5.1 and its Jacobian as printed
    "pitch": (1.0, -1.0),    # a wheel of momentum H_m along body +y: -omega x h in Euler's equations
    "none": (0.0, 0.0),      # no wheel
}

def _three(value: ArrayLike, name: str, *, positive: bool = False) -> tuple[float, float, float]:
    arr = as_float_array(value, name)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have three components; got shape {arr.shape}")
    if positive and np.any(arr <= 0):
        raise ValueError(f"{name} must be positive; got {arr}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class AttitudeParams:
    """The constants of eq. 5.1 and the interpretation of the printed model.

    ``AttitudeParams()`` is the thesis's model exactly as printed.

    Parameters
    ----------
    wheel_momentum_nms : float
        Momentum-wheel angular momentum H_m, N m s (thesis: 0.85, printed "N.m").
    orbit_rate_rad_s : float
        Orbital rate omega_orb, rad/s (0.00111).
    inertia_kg_m2 : tuple of float
        Principal moments of inertia (J_x, J_y, J_z), kg m^2 ((983, 985, 84)).
    time_step_s : float
        Euler step Delta t, s (2.5).
    torque_nm : tuple of float
        External disturbance torques (M_x, M_y, M_z), N m ((1e-6, -1e-6, 5e-4)).
    initial_state : tuple of float
        [phi, theta, psi] in rad and [omega_x, omega_y, omega_z] in rad/s.
    wheel : {"printed", "pitch", "none"}
        Signs of the wheel terms; see :data:`WHEEL_CONVENTIONS`.
    dcm_form : {"printed", "213", "321"}
        The orbit-to-body direction cosine matrix; see :data:`~magcal_lite.rotations.DCM_FORMS`.
    gravity_gradient : bool
        Add the gravity-gradient torque 3 omega_orb^2 r x (J r), r = A z the radial direction in
        body axes (:func:`gravity_gradient_torque`; not in the thesis, whose torques do not depend
        on the attitude, which leaves the angles unobservable from the rates).
    """

    wheel_momentum_nms: float = C.WHEEL_MOMENTUM_NMS
    orbit_rate_rad_s: float = C.ORBIT_RATE_RAD_S
    inertia_kg_m2: tuple[float, float, float] = C.INERTIA_KG_M2
    time_step_s: float = C.TIME_STEP_S
    torque_nm: tuple[float, float, float] = C.DISTURBANCE_TORQUE_NM
    initial_state: tuple[float, ...] = C.INITIAL_STATE
    wheel: str = "printed"
    dcm_form: str = "printed"
    gravity_gradient: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "wheel_momentum_nms", as_scalar(self.wheel_momentum_nms, "wheel_momentum_nms"))
        object.__setattr__(self, "orbit_rate_rad_s", as_scalar(self.orbit_rate_rad_s, "orbit_rate_rad_s"))
        object.__setattr__(self, "time_step_s", as_scalar(self.time_step_s, "time_step_s", positive=True))
        object.__setattr__(self, "inertia_kg_m2", _three(self.inertia_kg_m2, "inertia_kg_m2", positive=True))
        object.__setattr__(self, "torque_nm", _three(self.torque_nm, "torque_nm"))
        x0 = as_float_array(self.initial_state, "initial_state")
        if x0.shape != (6,):
            raise ValueError(f"initial_state must have six components; got shape {x0.shape}")
        object.__setattr__(self, "initial_state", tuple(float(v) for v in x0))
        check_choice(self.wheel, "wheel", WHEEL_CONVENTIONS)
        check_choice(self.dcm_form, "dcm_form", DCM_FORMS)
        if not isinstance(self.gravity_gradient, bool):
            raise TypeError(f"gravity_gradient must be True or False; got {self.gravity_gradient!r}")

    @property
    def wheel_signs(self) -> tuple[float, float]:
        """(s_x, s_z): the signs of H_m omega_z in the x equation and of H_m omega_x in the z equation."""
        return WHEEL_CONVENTIONS[self.wheel]


def _check_params(params: object) -> AttitudeParams:
    if not isinstance(params, AttitudeParams):
        raise TypeError(f"params must be an AttitudeParams; got {type(params).__name__}")
    return params


def _states(x: ArrayLike, name: str = "x") -> NDArray[np.float64]:
    """Check a batch of states. Only phi exactly at +/-90 deg (to 1e-9) is refused: a filter's
    estimate can step across it, which :func:`magcal_lite.ekf.run_filter` counts
    (``FilterHistory.roll_crossings``)."""
    arr = as_vectors(x, name, 6)
    if np.any(np.abs(np.cos(arr[..., 0])) < 1e-9):
        raise ValueError(f"{name}: roll phi = +/-90 deg is the Euler-angle singularity of eq. 5.1 (1/cos phi)")
    return arr


def derivative(x: ArrayLike, params: AttitudeParams) -> NDArray[np.float64]:
    """The time derivative of the state, the right-hand side of eq. 5.1 before the
    Euler step.

    Parameters
    ----------
    x : array_like, shape (..., 6)
        States [phi, theta, psi (rad), omega_x, omega_y, omega_z (rad/s)].
    params : AttitudeParams

    Returns
    -------
    numpy.ndarray, shape (..., 6)
        [rad/s] x 3 and [rad/s^2] x 3.
    """
    return _derivative(_states(x), _check_params(params))


def _derivative(x: NDArray[np.float64], p: AttitudeParams) -> NDArray[np.float64]:
    """:func:`derivative` without the input checks (for callers that made them)."""
    phi, psi = x[..., 0], x[..., 2]
    wx, wy, wz = x[..., 3], x[..., 4], x[..., 5]
    jx, jy, jz = p.inertia_kg_m2
    mx, my, mz = p.torque_nm
    sx, sz = p.wheel_signs
    hm = p.wheel_momentum_nms
    c, s = np.cos(psi), np.sin(psi)
    across = wx * s + wy * c
    out = np.stack(
        [
            wx * c - wy * s,
            across / np.cos(phi) - p.orbit_rate_rad_s,
            np.tan(phi) * across + wz,
            ((jy - jz) * wy * wz + mx + sx * hm * wz) / jx,
            ((jz - jx) * wx * wz + my) / jy,
            ((jx - jy) * wx * wy + mz + sz * hm * wx) / jz,
        ],
        axis=-1,
    )
    if p.gravity_gradient:
        out[..., 3:] += gravity_gradient_torque(x, p)[0] / np.array(p.inertia_kg_m2)
    return out


def gravity_gradient_torque(x: ArrayLike, params: AttitudeParams) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    r"""The gravity-gradient torque on the body and its derivatives by the three angles.

    :math:`\boldsymbol\tau = 3\omega_{orb}^2\,\hat{\mathbf r}\times J\hat{\mathbf r}` with
    :math:`\hat{\mathbf r} = A(\phi, \theta, \psi)\hat{\mathbf z}` the radial (zenith)
    direction in body axes and :math:`3\mu/r^3 = 3\omega_{orb}^2` on a circular orbit (Markley &
    Crassidis, ch. 3). It depends on the attitude, which the thesis's torques do not.

    Returns
    -------
    (torque, d_torque)
        N m, shape (..., 3); and N m/rad, shape (..., 3, 3), column j the derivative by angle j.
    """
    x = _states(x)
    p = _check_params(params)
    k = 3 * p.orbit_rate_rad_s**2
    J = np.array(p.inertia_kg_m2)
    angles = (x[..., 0], x[..., 1], x[..., 2])
    r = _dcm(angles, p.dcm_form)[..., :, 2]
    dr = _dcm_partials(angles, p.dcm_form)[..., :, :, 2]            # (..., angle, component)
    torque = k * np.cross(r, J * r)
    d_torque = k * (np.cross(dr, (J * r)[..., None, :]) + np.cross(r[..., None, :], J * dr))
    return torque, np.swapaxes(d_torque, -1, -2)


def step(x: ArrayLike, params: AttitudeParams) -> NDArray[np.float64]:
    """One Euler-forward step of eq. 5.1: x + Delta t * derivative(x), shape (...,
    6)."""
    p = _check_params(params)
    x = _states(x)
    return x + p.time_step_s * _derivative(x, p)


def jacobian(x: ArrayLike, params: AttitudeParams) -> NDArray[np.float64]:
    """The Jacobian F = d step / d x of eq. 5.1 (the thesis's F_u), shape (..., 6,
    6).

    Parameters
    ----------
    x : array_like, shape (..., 6)
        States at which to linearise.
    params : AttitudeParams
    """
    x = _states(x)
    p = _check_params(params)
    dt = p.time_step_s
    phi, psi = x[..., 0], x[..., 2]
    wx, wy, wz = x[..., 3], x[..., 4], x[..., 5]
    jx, jy, jz = p.inertia_kg_m2
    sx, sz = p.wheel_signs
    hm = p.wheel_momentum_nms
    c, s = np.cos(psi), np.sin(psi)
    cp, tp = np.cos(phi), np.tan(phi)
    across = wx * s + wy * c          # d across / d psi = wx c - wy s = along
    along = wx * c - wy * s
    F = np.zeros(x.shape[:-1] + (6, 6))
    F[..., 0, 2] = -across
    F[..., 0, 3] = c
    F[..., 0, 4] = -s
    F[..., 1, 0] = across * tp / cp
    F[..., 1, 2] = along / cp
    F[..., 1, 3] = s / cp
    F[..., 1, 4] = c / cp
    F[..., 2, 0] = across / cp**2
    F[..., 2, 2] = tp * along
    F[..., 2, 3] = tp * s
    F[..., 2, 4] = tp * c
    F[..., 2, 5] = 1.0
    F[..., 3, 4] = (jy - jz) * wz / jx
    F[..., 3, 5] = ((jy - jz) * wy + sx * hm) / jx
    F[..., 4, 3] = (jz - jx) * wz / jy
    F[..., 4, 5] = (jz - jx) * wx / jy
    F[..., 5, 3] = ((jx - jy) * wy + sz * hm) / jz
    F[..., 5, 4] = (jx - jy) * wx / jz
    if p.gravity_gradient:
        F[..., 3:, :3] = (
            gravity_gradient_torque(x, p)[1] / np.array(p.inertia_kg_m2)[:, None]
        )
    F *= dt
    F += np.eye(6)
    return F


def step_torch(x: Any, params: AttitudeParams) -> Any:
    """Eq. 5.1 written with torch operations, for checking :func:`jacobian` by ``torch.autograd``.

    Parameters
    ----------
    x : torch.Tensor, shape (6,) or (n, 6), float64
    params : AttitudeParams

    Returns
    -------
    torch.Tensor, the same shape as ``x``.
    """
    import torch

    if not isinstance(x, torch.Tensor) or x.shape[-1:] != (6,):
        raise TypeError("x must be a torch.Tensor of shape (..., 6)")
    p = _check_params(params)
    dt = p.time_step_s
    jx, jy, jz = p.inertia_kg_m2
    mx, my, mz = p.torque_nm
    sx, sz = p.wheel_signs
    hm = p.wheel_momentum_nms
    phi, theta, psi, wx, wy, wz = x.unbind(-1)
    across = wx * torch.sin(psi) + wy * torch.cos(psi)
    gx = gy = gz = 0.0
    if p.gravity_gradient:
        def rotate(axis: int, angle: Any) -> Any:
            c, s = torch.cos(angle), torch.sin(angle)
            rows = _rotation_rows(axis, c, s, torch.ones_like(c), torch.zeros_like(c))
            return torch.stack([torch.stack(row, -1) for row in rows], -2)

        A = _dcm((phi, theta, psi), p.dcm_form, rotate)
        r = A[..., :, 2]
        Jr = torch.stack([jx * r[..., 0], jy * r[..., 1], jz * r[..., 2]], -1)
        gx, gy, gz = (3 * p.orbit_rate_rad_s**2 * torch.linalg.cross(r, Jr)).unbind(-1)
    return torch.stack(
        [
            phi + dt * (wx * torch.cos(psi) - wy * torch.sin(psi)),
            theta + dt * (across / torch.cos(phi) - p.orbit_rate_rad_s),
            psi + dt * (torch.tan(phi) * across + wz),
            wx + dt / jx * ((jy - jz) * wy * wz + mx + sx * hm * wz + gx),
            wy + dt / jy * ((jz - jx) * wx * wz + my + gy),
            wz + dt / jz * ((jx - jy) * wx * wy + mz + sz * hm * wx + gz),
        ],
        dim=-1,
    )


def kinematic_mismatch(x: ArrayLike, params: AttitudeParams, h_s: float = 1e-3) -> NDArray[np.float64]:
    r"""How far the DCM of ``params.dcm_form`` is from obeying the kinematics of eq. 5.1, rad/s.

    A DCM consistent with the kinematics satisfies
    :math:`\dot A = -[\boldsymbol\omega_{rel}\times] A` with
    :math:`\boldsymbol\omega_{rel} = \boldsymbol\omega - \omega_{orb} A\,\hat{\mathbf y}`, the
    body rate relative to the orbit frame. Returns the largest element of
    :math:`\dot A A^\mathsf{T} + [\boldsymbol\omega_{rel}\times]` per state, with
    :math:`\dot A` by a central difference of step ``h_s`` (s) along the Euler-angle rates:
    about ``h_s^2`` for a consistent form, of the order of the rates otherwise.

    Returns
    -------
    numpy.ndarray, shape ``x.shape[:-1]``
    """
    x = _states(x)
    p = _check_params(params)
    h = as_scalar(h_s, "h_s", positive=True)
    rates = derivative(x, p)[..., :3]
    forward, backward = x[..., :3] + h * rates, x[..., :3] - h * rates
    a = dcm(x[..., 0], x[..., 1], x[..., 2], p.dcm_form)
    a_dot = (dcm(*np.moveaxis(forward, -1, 0), p.dcm_form) - dcm(*np.moveaxis(backward, -1, 0), p.dcm_form)) / (2 * h)
    w_rel = x[..., 3:] - p.orbit_rate_rad_s * a[..., :, 1]
    residual = a_dot @ np.swapaxes(a, -1, -2) + skew(w_rel)
    return np.abs(residual).max(axis=(-1, -2))


def thesis_measurement_std(unit: str = "deg") -> NDArray[np.float64]:
    """The thesis's measurement standard deviations (0.0289 x 3, 0.0069 x 3) in the state's units.

    Parameters
    ----------
    unit : {"deg", "rad"}
        How to read the printed numbers: as deg and deg/s (the default; converted to rad and
        rad/s here), or as rad and rad/s. The thesis's EKF2 column decides for degrees
        (``book/ekf.md``): read as radians, EKF2's attitude drifts far more than its tables allow.

    Returns
    -------
    numpy.ndarray, shape (6,)
        Standard deviations of [phi, theta, psi] (rad) and of the rates (rad/s).
    """
    check_choice(unit, "unit", ("rad", "deg"))
    sigma = np.array([C.EKF_SIGMA_ATTITUDE] * 3 + [C.EKF_SIGMA_RATE] * 3)
    return np.radians(sigma) if unit == "deg" else sigma


@dataclass(frozen=True)
class Trajectory:
    """A simulated run of eq. 5.1 and its noisy measurements.

    Attributes
    ----------
    t_s : numpy.ndarray, shape (n_steps + 1,)
        Times, s.
    states : numpy.ndarray, shape (..., n_steps + 1, 6)
        True states, k = 0 ... n_steps.
    measurements : numpy.ndarray, shape (..., n_steps + 1, 6)
        z_k = x_k + measurement_std * randn; row k = 0 is the initial state, not used by the
        filters.
    measurement_std : numpy.ndarray, shape (6,)
        The measurement standard deviations used, in the state's units (rad, rad/s).
    """

    t_s: NDArray[np.float64]
    states: NDArray[np.float64]
    measurements: NDArray[np.float64]
    measurement_std: NDArray[np.float64]

    @property
    def sigma(self) -> NDArray[np.float64]:
        """The former name of ``measurement_std``."""
        return self.measurement_std


@rng_keyword(2)
def simulate(
    n_steps: int,
    params: AttitudeParams,
    *,
    rng: np.random.Generator,
    measurement_std: ArrayLike | None = None,
    n_trials: int | None = None,
    process_noise_std: ArrayLike = 0.0,
    sigma: ArrayLike | None = None,
) -> Trajectory:
    """Simulate eq. 5.1 from ``params.initial_state`` and measure every state with white noise.

    Parameters
    ----------
    n_steps : int
        Number of steps (the thesis: 600).
    params : AttitudeParams
    rng : numpy.random.Generator
        The only source of randomness.
    measurement_std : array_like, shape (6,), optional
        Measurement noise standard deviations in the state's units (rad, rad/s); default
        ``thesis_measurement_std()`` (the thesis's figures read in degrees).
    n_trials : int, optional
        Simulate this many independent trials at once; the arrays gain a leading axis.
    process_noise_std : float or array_like, shape (6,)
        Standard deviation of white noise added to the state after each step (the thesis's
        truth has none: 0).
    sigma : array_like, shape (6,), optional
        The former name of ``measurement_std``, still accepted.
    """
    as_count(n_steps, "n_steps")
    p = _check_params(params)
    check_rng(rng)
    if sigma is not None and measurement_std is not None:
        raise TypeError("give measurement_std or its former name sigma, not both")
    name = "measurement_std" if sigma is None else "sigma"
    std = measurement_std if sigma is None else sigma
    sig = thesis_measurement_std() if std is None else as_float_array(std, name)
    if sig.shape != (6,) or np.any(sig < 0):
        raise ValueError(f"{name} must hold six standard deviations >= 0; got {sig}")
    q = as_float_array(process_noise_std, "process_noise_std")
    if q.shape not in ((), (6,)):
        raise ValueError(f"process_noise_std must be a number or six numbers (rad and rad/s per step); got shape {q.shape}")
    if np.any(q < 0):
        raise ValueError(f"process_noise_std must be >= 0; got {q}")
    q = np.broadcast_to(q, (6,))
    if n_trials is not None and (isinstance(n_trials, bool) or not isinstance(n_trials, (int, np.integer)) or n_trials < 1):
        raise ValueError(f"n_trials must be a positive integer or None; got {n_trials!r}")
    lead = () if n_trials is None else (int(n_trials),)
    states = np.empty(lead + (int(n_steps) + 1, 6))
    x = np.broadcast_to(np.array(p.initial_state), lead + (6,)).copy()
    states[..., 0, :] = x
    for k in range(1, int(n_steps) + 1):
        x = step(x, p)
        if np.any(q > 0):
            x = x + q * rng.standard_normal(x.shape)
        states[..., k, :] = x
    measurements = states + sig * rng.standard_normal(states.shape)
    t = p.time_step_s * np.arange(int(n_steps) + 1)
    return Trajectory(t_s=t, states=states, measurements=measurements, measurement_std=sig)
