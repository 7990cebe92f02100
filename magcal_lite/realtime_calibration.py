r"""Real-time magnetometer calibration without attitude: the bias and the symmetric D, sample by
sample, from the field's magnitude alone, by an extended or an unscented Kalman filter.

Defined in the chapter "The unscented filter and real-time calibration without attitude"
(``book/ukf.md``); the approach is that of Crassidis, Lai and Harman (2005), here in the
parameters and the noise model of the least-squares chapter (``magcal_lite.lsq``).

Model: :math:`\mathbf m_k = T\mathbf B_k + \mathbf b + \mathbf v_k`,
:math:`\mathbf v_k \sim \mathcal N(0, \sigma^2 I)`, with the reference magnitude
:math:`H_k = |\mathbf B_k|` known from a field model and the attitude unknown. The parameters are
those of :func:`magcal_lite.lsq.estimate_full_calibration`,
:math:`\theta = (\mathbf b, D_{xx}, D_{yy}, D_{zz}, D_{xy}, D_{xz}, D_{yz})` with
:math:`I + D = (TT^\mathsf{T})^{-1/2}`, or the bias alone (D = 0). Each sample gives one scalar
measurement and its prediction,

.. math::

    z_k = |\mathbf m_k|^2 - H_k^2, \qquad
    h_k(\theta) = |\mathbf m_k|^2 - |(I + D)(\mathbf m_k - \mathbf b)|^2 + \sigma^2\operatorname{tr}(I + D)^2,

so that :math:`z_k - h_k(\theta)` is the least-squares chapter's residual
(:func:`magcal_lite.lsq.full_calibration_residuals`), centred (zero mean at the truth), of variance

.. math::

    \sigma_k^2 = 4\sigma^2\,|(I + D)^2(\mathbf m_k - \mathbf b)|^2 + 2\sigma^4\operatorname{tr}(I + D)^4,

its noise model. The parameters are constant: :math:`f(\theta) = \theta` and, by default, Q = 0.
The variance depends on :math:`\theta`; both filters evaluate it at the predicted estimate and
whiten the measurement, :math:`z_k/\sigma_k` against :math:`h_k/\sigma_k` with R = 1, which is the
same update as :math:`R = \sigma_k^2`. The functions below broadcast over leading axes (trials,
sigma points) of ``theta`` and ``measured``; units are the caller's (nT in the book).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite import constants as C
from magcal_lite import ekf, kalman, lsq, ukf
from magcal_lite._history import record_run
from magcal_lite._validation import as_covariance, as_float_array, as_scalar, check_choice

__all__ = [
    "PARAMETERS",
    "scalar_measurement",
    "predicted_measurement",
    "measurement_jacobian",
    "measurement_variance",
    "fisher_information",
    "realtime_filter",
    "RealtimeCalibrationRun",
    "calibrate_realtime",
    "calibration_step",
]

#: The two parameterisations: the nine of the full calibration, or the bias alone.
PARAMETERS: dict[str, list[str]] = {"full": list(lsq.FULL_PARAMETER_NAMES), "bias": list(lsq.FULL_PARAMETER_NAMES[:3])}
_D_INDEX = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]
#: Where each entry of the symmetric D sits in theta (lsq.symmetric_from_vector, as one gather).
_D_GATHER = np.array([[3, 6, 7], [6, 4, 8], [7, 8, 5]])


def _split(theta: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(b, I + D) from theta (..., 9) or (..., 3) (then D = 0)."""
    if theta.shape[-1] == 9:
        return theta[..., :3], np.eye(3) + theta[..., _D_GATHER]
    return theta, np.broadcast_to(np.eye(3), theta.shape[:-1] + (3, 3))


def _theta(theta: ArrayLike) -> NDArray[np.float64]:
    th = as_float_array(theta, "theta")
    if th.ndim == 0 or th.shape[-1] not in (3, 9):
        raise ValueError(f"theta must have shape (..., 9) (bias and D) or (..., 3) (bias alone); got {th.shape}")
    return th


def _inputs(theta: ArrayLike, measured: ArrayLike, noise_std: float) -> tuple[NDArray[np.float64], ...]:
    m = as_float_array(measured, "measured")
    if m.ndim == 0 or m.shape[-1] != 3:
        raise ValueError(f"measured must have shape (..., 3); got {m.shape}")
    return _theta(theta), m, as_scalar(noise_std, "noise_std", positive=True)


def _matvec(P: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """P v over leading axes, for 3 x 3 P (elementwise products: faster than matmul on tiny stacks)."""
    return np.sum(P * v[..., None, :], axis=-1)


def _h(theta, m, s):
    """h_k(theta) = ``|m|^2 - |(I + D)(m - b)|^2 + s^2 tr (I + D)^2``."""
    b, P = _split(theta)
    y = _matvec(P, m - b)                          # (I + D)(m - b)
    trace = np.sum(P * P, axis=(-1, -2))           # tr (I + D)^2
    return np.sum(m * m, axis=-1) - np.sum(y * y, axis=-1) + s**2 * trace


def _variance(theta, m, s):
    """sigma_k^2 = 4 s^2 |(I + D)^2 (m - b)|^2 + 2 s^4 tr (I + D)^4."""
    b, P = _split(theta)
    P2 = P @ P
    Py = _matvec(P2, m - b)                        # (I + D)^2 (m - b)
    trace = np.sum(P2 * P2, axis=(-1, -2))         # tr (I + D)^4
    return 4 * s**2 * np.sum(Py * Py, axis=-1) + 2 * s**4 * trace


def _jacobian(theta, m, s):
    b, P = _split(theta)
    x = m - b
    y = _matvec(P, x)
    cols = [2 * _matvec(P, y)]                                          # dh/db = 2 (I + D) y
    if theta.shape[-1] == 9:
        for i, j in _D_INDEX:
            if i == j:
                cols.append((-2 * y[..., i] * x[..., i] + 2 * s**2 * P[..., i, i])[..., None])
            else:
                cols.append((-2 * (y[..., i] * x[..., j] + y[..., j] * x[..., i]) + 4 * s**2 * P[..., i, j])[..., None])
    lead = np.broadcast_shapes(*(c.shape[:-1] for c in cols))
    return np.concatenate([np.broadcast_to(c, lead + c.shape[-1:]) for c in cols], axis=-1)


def scalar_measurement(measured: ArrayLike, reference_norm: ArrayLike) -> NDArray[np.float64]:
    r"""The attitude-independent measurement :math:`z_k = |\mathbf m_k|^2 - H_k^2`, shape (...)."""
    m = as_float_array(measured, "measured")
    if m.ndim == 0 or m.shape[-1] != 3:
        raise ValueError(f"measured must have shape (..., 3); got {m.shape}")
    H = as_float_array(reference_norm, "reference_norm")
    if np.any(H <= 0):
        raise ValueError("reference_norm must be positive (field magnitudes)")
    try:
        return np.sum(m * m, axis=-1) - H**2
    except ValueError:
        raise ValueError(f"reference_norm {H.shape} must broadcast to the readings' {m.shape[:-1]}") from None


def predicted_measurement(theta: ArrayLike, measured: ArrayLike, noise_std: float) -> NDArray[np.float64]:
    r""":math:`h_k(\theta) = |\mathbf m_k|^2 - |(I+D)(\mathbf m_k - \mathbf b)|^2 + \sigma^2\operatorname{tr}(I+D)^2`.

    ``theta`` (..., 9 or 3) and ``measured`` (..., 3) broadcast over their leading axes.
    """
    return _h(*_inputs(theta, measured, noise_std))


def measurement_jacobian(theta: ArrayLike, measured: ArrayLike, noise_std: float) -> NDArray[np.float64]:
    r""":math:`\partial h_k/\partial\theta`, shape (..., 9 or 3): minus the Jacobian of the residual.

    The same derivatives as :func:`magcal_lite.lsq.full_calibration_residuals` (tested), vectorised.
    """
    return _jacobian(*_inputs(theta, measured, noise_std))


def measurement_variance(theta: ArrayLike, measured: ArrayLike, noise_std: float) -> NDArray[np.float64]:
    r""":math:`\sigma_k^2 = 4\sigma^2|(I+D)^2(\mathbf m_k - \mathbf b)|^2 + 2\sigma^4\operatorname{tr}(I+D)^4`.

    The variance of the residual in the least-squares chapter's weights; with D = 0 (the bias
    alone) it is :math:`4\sigma^2|\mathbf m_k - \mathbf b|^2 + 6\sigma^4`.
    """
    return _variance(*_inputs(theta, measured, noise_std))


def fisher_information(theta: ArrayLike, readings: ArrayLike, reference_norm: ArrayLike,
                       noise_std: float) -> NDArray[np.float64]:
    r"""Fisher information of the scalar model, :math:`\sum_k J_k^\mathsf{T}J_k/\sigma_k^2`, (p, p).

    Evaluated at the true parameters ``theta`` (9,) or (3,) and the noise-free ``readings``
    :math:`T\mathbf B_k + \mathbf b` (n, 3); its inverse is the Cramér-Rao bound of the scalar model
    (the bound the batch estimator of ``lsq`` reaches). The Jacobian is that of
    :func:`magcal_lite.lsq.full_calibration_residuals`.
    """
    th = _theta(theta)
    if th.ndim != 1:
        raise ValueError(f"theta must have shape (9,) or (3,); got {th.shape}")
    full = np.concatenate([th, np.zeros(6)]) if th.size == 3 else th
    s = as_scalar(noise_std, "noise_std", positive=True)
    _, J = lsq.full_calibration_residuals(full, readings, reference_norm, s)
    J = J[:, :th.size]
    var = _variance(th, as_float_array(readings, "readings"), s)
    return J.T @ (J / var[:, None])


def _prior(parameters: str, x0: ArrayLike | None, P0: ArrayLike | None, Q: ArrayLike | None,
           reference_norm: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    p = len(PARAMETERS[parameters])
    x = np.zeros(p) if x0 is None else as_float_array(x0, "x0")
    if x.shape[-1:] != (p,) or x.ndim > 2:
        raise ValueError(f"x0 must have shape ({p},) or (N, {p}) for parameters={parameters!r}; got {x.shape}")
    if P0 is None:
        P = np.diag([(C.REALTIME_P0_BIAS_FRACTION * float(np.mean(reference_norm))) ** 2] * 3
                    + [C.REALTIME_P0_D_STD**2] * (p - 3))
    else:
        P = kalman.initial_covariance(P0, p)
    QQ = np.zeros((p, p)) if Q is None else as_covariance(Q, "Q", p, definite=False)
    return x, P, QQ


def realtime_filter(method: str, x0: ArrayLike, P0: ArrayLike, Q: ArrayLike | None = None, *, alpha: float = C.UKF_ALPHA,
                    beta: float = C.UKF_BETA, kappa: float = C.UKF_KAPPA) -> ukf.BatchUnscentedKalmanFilter | ekf.BatchExtendedKalmanFilter:
    """The calibration filter of N trials, ``method`` "ukf" or "ekf", at its prior.

    ``x0`` (N, p) and ``P0`` (p, p), p = 9 or 3. The state is constant (f = identity, F = I, Q = 0
    unless given); R = 1, because :func:`calibrate_realtime` whitens each scalar measurement. The
    measurement function changes with every sample and is given to ``update``.
    """
    check_choice(method, "method", ("ukf", "ekf"))
    x = as_float_array(x0, "x0")
    if x.ndim != 2 or x.shape[1] not in (3, 9):
        raise ValueError(f"x0 must have shape (N, 9) or (N, 3); got {x.shape}")
    p = x.shape[1]
    QQ = np.zeros((p, p)) if Q is None else Q
    unused = _unused_measurement
    if method == "ukf":
        return ukf.BatchUnscentedKalmanFilter(lambda X: X, unused, QQ, np.eye(1), x, P0, alpha=alpha, beta=beta,
                                              kappa=kappa)
    eye = np.eye(p)
    return ekf.BatchExtendedKalmanFilter(lambda X: X, lambda X: eye, unused, unused, QQ, np.eye(1), x, P0)


def _unused_measurement(x: NDArray[np.float64]) -> NDArray[np.float64]:
    raise RuntimeError("the calibration filter's measurement changes with each sample: pass h to update")


@dataclass(frozen=True)
class RealtimeCalibrationRun:
    """A real-time calibration run over one trial, or N trials at once (leading axis N).

    Attributes
    ----------
    method, parameters : str
        "ukf" or "ekf"; "full" (bias and D) or "bias".
    x : numpy.ndarray, shape ([N,] n_steps + 1, p)
        Estimates, row 0 the prior; columns named by ``parameter_names`` (field unit, and
        dimensionless for D).
    P_diag : numpy.ndarray, shape ([N,] n_steps + 1, p)
        Their variances.
    P : numpy.ndarray, shape ([N,] p, p)
        The covariance after the last sample.
    nis : numpy.ndarray, shape ([N,] n_steps)
        Normalised innovation squared of each scalar measurement (chi-square, 1 degree of freedom,
        if the filter is consistent); NaN where a sample was missing.
    nees : numpy.ndarray or None, shape ([N,] n_steps + 1)
        Normalised estimation error squared (chi-square, p degrees of freedom), when the truth
        was given.
    parameter_names : list of str
    """

    method: str
    parameters: str
    x: NDArray[np.float64]
    P_diag: NDArray[np.float64]
    P: NDArray[np.float64]
    nis: NDArray[np.float64]
    nees: NDArray[np.float64] | None
    parameter_names: list[str]

    @property
    def bias(self) -> NDArray[np.float64]:
        """The final bias estimate, ([N,] 3)."""
        return self.x[..., -1, :3]

    @property
    def D(self) -> NDArray[np.float64]:
        """The final symmetric D, ([N,] 3, 3) (zero when only the bias was estimated)."""
        return _split(self.x[..., -1, :])[1] - np.eye(3)

    def correct(self, measured: ArrayLike) -> NDArray[np.float64]:
        """Calibrated readings (I + D)(m - b) with the final estimate; ``measured`` ([N,] n, 3)."""
        b, P = _split(self.x[..., -1, :])
        m = as_float_array(measured, "measured")
        if m.ndim < 2 or m.shape[-1] != 3:
            raise ValueError(f"measured must have shape ([N,] n, 3); got {m.shape}")
        return _matvec(P[..., None, :, :], m - b[..., None, :])


def calibrate_realtime(measured: ArrayLike, reference_norm: ArrayLike, noise_std: float, *, method: str = "ukf",
                       parameters: str = "full", x0: ArrayLike | None = None, P0: ArrayLike | None = None,
                       Q: ArrayLike | None = None, truth: ArrayLike | None = None, alpha: float = C.UKF_ALPHA,
                       beta: float = C.UKF_BETA, kappa: float = C.UKF_KAPPA) -> RealtimeCalibrationRun:
    """Calibrate sample by sample from the field magnitudes: the bias and D (or the bias alone).

    Parameters
    ----------
    measured : array_like, shape ([N,] n_steps, 3)
        Readings m_k of one trial or of N independent trials; a row holding NaN is a missing
        sample (no update).
    reference_norm : array_like, shape (n_steps,) or (N, n_steps)
        Reference field magnitudes H_k from a field model (IGRF in the book), same unit.
    noise_std : float
        Noise standard deviation per axis, same unit.
    method : {"ukf", "ekf"}
    parameters : {"full", "bias"}
        Nine parameters (bias and D) or the bias alone.
    x0 : array_like, shape (p,) or (N, p), optional
        Prior estimate (default zero: no bias, D = 0).
    P0 : array_like, shape (p, p), optional
        Prior covariance (default: standard deviations of 10 % of the mean reference magnitude on
        the bias and 0.05 on each entry of D).
    Q : array_like, shape (p, p), optional
        Process noise per sample (default zero: constant parameters).
    truth : array_like, shape (p,) or (N, p), optional
        True parameters, for the NEES.
    alpha, beta, kappa : float
        The UKF's sigma-point parameters (unused by the EKF).

    Returns
    -------
    RealtimeCalibrationRun
    """
    check_choice(method, "method", ("ukf", "ekf"))
    check_choice(parameters, "parameters", tuple(PARAMETERS))
    m = as_float_array(measured, "measured", allow_nan=True)
    if m.ndim not in (2, 3) or m.shape[-1] != 3 or m.shape[-2] == 0:
        raise ValueError(f"measured must have shape (n_steps, 3) or (N, n_steps, 3); got {m.shape}")
    single = m.ndim == 2
    m = m[None] if single else m
    N, n_steps = m.shape[:2]
    H = as_float_array(reference_norm, "reference_norm")
    if H.shape not in ((n_steps,), (N, n_steps)) or np.any(H <= 0):
        raise ValueError(f"reference_norm must hold positive magnitudes of shape ({n_steps},) or ({N}, {n_steps});"
                         f" got shape {H.shape}")
    s = as_scalar(noise_std, "noise_std", positive=True)
    x_prior, P_prior, QQ = _prior(parameters, x0, P0, Q, H)
    p = P_prior.shape[0]
    if x_prior.ndim == 2 and x_prior.shape[0] != N:
        raise ValueError(f"x0 must have {N} rows, one per trial; got {x_prior.shape[0]}")
    x_start = np.broadcast_to(x_prior, (N, p)).copy()
    xt = None
    if truth is not None:
        xt = as_float_array(truth, "truth")
        if xt.shape not in ((p,), (N, p)):
            raise ValueError(f"truth must have shape ({p},) or ({N}, {p}); got {xt.shape}")
    kf = realtime_filter(method, x_start, P_prior, QQ, alpha=alpha, beta=beta, kappa=kappa)
    gaps = np.isnan(m).any(axis=-1)
    m_safe = np.where(gaps[..., None], 0.0, m)                  # h must stay finite on skipped rows
    z = np.where(gaps, np.nan, np.sum(m_safe * m_safe, axis=-1) - np.broadcast_to(H, (N, n_steps)) ** 2)
    truth_steps = None if xt is None else np.broadcast_to(np.expand_dims(xt, -2), (N, n_steps + 1, p))

    def step(k: int, z_k: NDArray[np.float64]) -> bool:
        calibration_step(kf, z_k[:, 0], m_safe[:, k - 1], s)
        return True

    run = record_run(kf, z[..., None], truth_steps, step)
    xs, pd, nis, nees = run.x, run.P_diag, run.nis, run.nees
    out = RealtimeCalibrationRun(method, parameters, xs, pd, kf.P.copy(), np.where(gaps, np.nan, nis), nees,
                                 list(PARAMETERS[parameters]))
    if single:
        out = RealtimeCalibrationRun(method, parameters, xs[0], pd[0], out.P[0], out.nis[0],
                                     None if nees is None else nees[0], out.parameter_names)
    return out


def calibration_step(
    kf: ukf.BatchUnscentedKalmanFilter | ekf.BatchExtendedKalmanFilter,
    z: NDArray[np.float64], m: NDArray[np.float64], s: float,
) -> NDArray[np.float64]:
    """One sample of the calibration filter ``kf`` (N trials): predict, update.

    ``z`` (N,) the scalar measurements ``|m|^2 - H^2`` (NaN: skip), ``m`` (N, 3) the
    readings (finite), ``s`` the noise per axis. Returns the NIS (N,).
    """
    kf.predict()                               # constant parameters
    sd = np.sqrt(_variance(kf.x, m, s))        # noise sd at the prediction
    zw = (z / sd)[:, None]                     # whitened: R = 1
    if isinstance(kf, ukf.BatchUnscentedKalmanFilter):
        mk, sk = m[:, None, :], sd[:, None]    # for all sigma points
        kf.update(zw, h=lambda X: (_h(X, mk, s) / sk)[..., None])
    else:
        kf.update(zw, lambda x: (_h(x, m, s) / sd)[:, None],
                  lambda x: (_jacobian(x, m, s) / sd[:, None])[:, None])
    return kf.nis
