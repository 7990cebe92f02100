"""The course's filters run through filterpy 2.0.0 instead, the yardstick of the tests, the
chapters and the benchmarks: ``magcal_lite.ekf.filterpy_run`` and ``magcal_lite.ukf.filterpy_run``
(their public names)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite import constants as C
from magcal_lite._filter_checks import Function
from magcal_lite._validation import as_float_array


def ekf_filterpy_run(f: Function, F_jacobian: Function, h: Function, H_jacobian: Function, Q: ArrayLike, R: ArrayLike,
                 x0: ArrayLike, P0: ArrayLike, measurements: ArrayLike) -> NDArray[np.float64]:
    """The same filter run through ``filterpy.kalman.ExtendedKalmanFilter``, for comparison.

    filterpy's ``predict`` propagates x with the matrix F (x = F x); here, at every step, F is
    set to ``F_jacobian(x)`` before ``predict`` and x is then replaced by ``f(x)`` at the old
    state, so that both filters compute eqs. 4.30-4.31. (filterpy's ``predict_update``
    evaluates H at the state before the prediction, so it is not used.)

    Parameters
    ----------
    f, F_jacobian, h, H_jacobian, Q, R, x0, P0
        As for :class:`ExtendedKalmanFilter`.
    measurements : array_like, shape (n_steps, m)

    Returns
    -------
    numpy.ndarray, shape (n_steps + 1, n)
        The estimates, row 0 being x0.
    """
    from filterpy.kalman import ExtendedKalmanFilter as FilterpyEKF

    from magcal_lite import ekf

    ours = ekf.ExtendedKalmanFilter(f, F_jacobian, h, H_jacobian, Q, R, x0, P0)   # validates the input
    z = as_float_array(measurements, "measurements")
    n, m = ours.dim_x, ours.dim_z
    if z.ndim != 2 or z.shape[1] != m:
        raise ValueError(f"measurements must have shape (n_steps, {m}); got shape {z.shape}")
    kf = FilterpyEKF(dim_x=n, dim_z=m)
    kf.x = ours.x.reshape(n, 1).copy()
    kf.P, kf.Q, kf.R = ours.P.copy(), ours.Q.copy(), ours.R.copy()
    out = np.empty((z.shape[0] + 1, n))
    out[0] = kf.x[:, 0]
    for k, zk in enumerate(z, start=1):
        x_old = kf.x[:, 0].copy()
        kf.F = np.asarray(F_jacobian(x_old), dtype=float)
        kf.predict()                                      # P = F P F^T + Q (and x = F x, replaced next)
        kf.x = np.asarray(f(x_old), dtype=float).reshape(n, 1)
        kf.update(zk.reshape(m, 1), lambda x: np.asarray(H_jacobian(x[:, 0]), dtype=float),
                  lambda x: np.asarray(h(x[:, 0]), dtype=float).reshape(m, 1))
        out[k] = kf.x[:, 0]
    return out


@dataclass(frozen=True)
class FilterpyRun:
    """States ``x`` (n_steps + 1, n) and covariances ``P`` (n_steps + 1, n, n) of a filterpy run."""

    x: NDArray[np.float64]
    P: NDArray[np.float64]


def ukf_filterpy_run(f: Function, h: Function, Q: ArrayLike, R: ArrayLike, x0: ArrayLike, P0: ArrayLike,
                 measurements: ArrayLike, *, alpha: float = C.UKF_ALPHA, beta: float = C.UKF_BETA,
                 kappa: float = C.UKF_KAPPA) -> FilterpyRun:
    """The same filter through filterpy 2.0.0's ``UnscentedKalmanFilter`` and ``MerweScaledSigmaPoints``.

    filterpy's model functions take ``(x, dt)`` and ``x``; ``f`` is wrapped accordingly, with dt = 1
    (unused). Steps whose measurement holds NaN are passed as ``None``, which filterpy skips.
    """
    from filterpy.kalman import MerweScaledSigmaPoints
    from filterpy.kalman import UnscentedKalmanFilter as FilterpyUKF

    from magcal_lite import ukf

    ours = ukf.UnscentedKalmanFilter(f, h, Q, R, x0, P0, alpha=alpha, beta=beta, kappa=kappa)   # validates
    z = as_float_array(measurements, "measurements", allow_nan=True)
    n, m = ours.dim_x, ours.dim_z
    if z.ndim != 2 or z.shape[1] != m:
        raise ValueError(f"measurements must have shape (n_steps, {m}); got shape {z.shape}")
    points = MerweScaledSigmaPoints(n, alpha=alpha, beta=beta, kappa=kappa)
    kf = FilterpyUKF(dim_x=n, dim_z=m, dt=1.0, hx=lambda x: np.asarray(h(x), dtype=float),
                     fx=lambda x, dt: np.asarray(f(x), dtype=float), points=points)
    kf.x, kf.P, kf.Q, kf.R = ours.x.copy(), ours.P.copy(), ours.Q.copy(), ours.R.copy()
    xs, Ps = np.empty((z.shape[0] + 1, n)), np.empty((z.shape[0] + 1, n, n))
    xs[0], Ps[0] = kf.x, kf.P
    for k, zk in enumerate(z, start=1):
        kf.predict()
        kf.update(None if np.isnan(zk).any() else zk)
        xs[k], Ps[k] = kf.x, kf.P
    return FilterpyRun(x=xs, P=Ps)
