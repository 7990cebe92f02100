r"""The unscented transform and the unscented Kalman filter, one filter and a batch for Monte Carlo.

Defined in the chapter "The unscented filter and real-time calibration without attitude"
(``book/ukf.md``): Julier and Uhlmann's transform with Wan and van der Merwe's scaled sigma
points (filterpy's ``MerweScaledSigmaPoints``). For a state of length n, lambda = alpha^2 (n +
kappa) - n and c^2 = n + lambda; the points are x and x +/- c L[:, i] (L L^T = P), with weights
Wm_0 = lambda / c^2, Wc_0 = Wm_0 + 1 - alpha^2 + beta, and 1 / (2 c^2) on the others. One cycle
(additive noise)::

    predict:  Y_j = f(X_j),  x- = sum Wm_j Y_j,  P- = sum Wc_j (Y_j - x-)(Y_j - x-)^T + Q
    update:   X-_j = sigma points of (x-, P-),  Z_j = h(X-_j),  z_hat = sum Wm_j Z_j,
              S = sum Wc_j (Z_j - z_hat)(.)^T + R,
              Pxz = sum Wc_j (X-_j - x-)(Z_j - z_hat)^T,
              K = Pxz S^-1,  x = x- + K (z - z_hat),  P = P- - K S K^T

The sigma points are **drawn again after the prediction**, from (x-, P-), so that the
measurement sees Q, as filterpy 2.0.0's ``UnscentedKalmanFilter`` does (one of the two forms of
Wan and van der Merwe's additive-noise filter). :class:`UnscentedKalmanFilter` performs filterpy's
operations in filterpy's order and so equals it bit for bit at every alpha;
:class:`BatchUnscentedKalmanFilter` steps N trials at once with NumPy's stacked Cholesky and
agrees with it to the rounding floor of a small alpha, about ``eps |x| / alpha^2``.

Every covariance the filters produce (P-, S, P) is factorised; one that is not positive definite
(or not finite) raises :class:`CovarianceError`, naming it and the step. ``f`` and ``h`` must
return finite values (ValueError); a measurement holding NaN (a telemetry gap) skips the update.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite import constants as C
from magcal_lite import kalman
from magcal_lite._filter_checks import FilterObject, Function, check_callable, check_run_inputs, model_result
from magcal_lite._filterpy_runs import FilterpyRun
from magcal_lite._filterpy_runs import ukf_filterpy_run as filterpy_run
from magcal_lite._history import record_run
from magcal_lite._validation import as_count, as_covariance, as_float_array, as_scalar

__all__ = ["SigmaPointWeights", "merwe_weights", "sigma_points", "unscented_transform", "CovarianceError",
           "UnscentedFilterBase", "UnscentedKalmanFilter", "BatchUnscentedKalmanFilter", "run_filter", "FilterpyRun",
           "filterpy_run"]



# --- the sigma points and their weights ------------------------------------------------------------

@dataclass(frozen=True)
class SigmaPointWeights:
    """The scaled sigma-point weights for a state of length n (:func:`merwe_weights`).

    ``Wm`` and ``Wc`` (2n + 1,) weigh the mean and the covariance: the centre point first, then the
    n points x + c L[:, i], then the n points x - c L[:, i] (filterpy's order).
    """

    n: int
    alpha: float
    beta: float
    kappa: float
    Wm: NDArray[np.float64]
    Wc: NDArray[np.float64]

    @property
    def lam(self) -> float:
        """lambda = alpha^2 (n + kappa) - n."""
        return self.alpha**2 * (self.n + self.kappa) - self.n

    @property
    def spread(self) -> float:
        """c^2 = n + lambda (= alpha^2 (n + kappa)): the points lie c standard deviations out."""
        return self.n + self.lam


def merwe_weights(n: int, alpha: float = C.UKF_ALPHA, beta: float = C.UKF_BETA, kappa: float = C.UKF_KAPPA) -> SigmaPointWeights:
    """The weights of the scaled unscented transform (filterpy's ``MerweScaledSigmaPoints``).

    Raises ValueError, naming the argument, for alpha <= 0 or n + kappa <= 0 (no real spread).
    """
    n = as_count(n, "n")
    a = as_scalar(alpha, "alpha")
    if a <= 0:
        raise ValueError(f"alpha must be positive (it sets the spread of the sigma points); got {a}")
    b = as_scalar(beta, "beta")
    k = as_scalar(kappa, "kappa")
    if n + k <= 0:
        raise ValueError(f"kappa must exceed -n = {-n} so that the sigma points have a real spread; got {k}")
    Wm, Wc = _weights(n, a, b, k)
    Wm.setflags(write=False)
    Wc.setflags(write=False)
    return SigmaPointWeights(n, a, b, k, Wm, Wc)


def _weights(n, alpha, beta, kappa):
    """Wm, Wc of the scaled transform, in filterpy's expressions."""
    lam = alpha**2 * (n + kappa) - n            # lambda; n + lambda = c^2
    Wm = np.full(2 * n + 1, 0.5 / (n + lam))    # the 2n outer points
    Wc = Wm.copy()
    Wm[0] = lam / (n + lam)                     # the centre point
    Wc[0] = lam / (n + lam) + (1 - alpha**2 + beta)
    return Wm, Wc


class CovarianceError(np.linalg.LinAlgError):
    """A covariance of a run is not positive definite. Attributes: ``name`` (which: "P0", "P-",
    "S", "P"), ``step`` (the filter step, 1 for the first) and ``trials`` (of a batch)."""

    def __init__(self, message: str, name: str = "P", step: int = 0, trials: tuple[int, ...] = ()) -> None:
        super().__init__(message)
        self.name, self.step, self.trials = name, step, trials


def _upper_factor(P: NDArray[np.float64], name: str, step: int | None) -> NDArray[np.float64]:
    """U with U^T U = P, upper triangular, or CovarianceError naming ``name`` and ``step``.

    One matrix (n, n): ``scipy.linalg.cholesky``, as filterpy computes it (the same bits). A stack
    (N, n, n): NumPy's lower factor, transposed (equal to rounding, some twenty times faster on a
    stack). Either reads only one triangle of P."""
    try:
        if not np.isfinite(P).all():             # NumPy's Cholesky would pass NaN on silently
            raise np.linalg.LinAlgError
        if P.ndim == 2:
            from scipy.linalg import cholesky

            return cholesky(P)
        return np.swapaxes(np.linalg.cholesky(P), -1, -2)
    except np.linalg.LinAlgError:
        stack = P.reshape((-1,) + P.shape[-2:])
        low = np.array([np.linalg.eigvalsh(p)[0] if np.all(np.isfinite(p)) else np.nan for p in stack])
        bad = tuple(int(j) for j in np.flatnonzero(~(low > 0)))
        where = "" if step is None else f" at step {step}"
        which = f" in trial(s) {list(bad[:5])}{' ...' if len(bad) > 5 else ''}" if P.ndim > 2 else ""
        what = (f"is not positive definite{where}{which} (smallest eigenvalue {np.nanmin(low):.3g})"
                if np.isfinite(low).all() else f"holds NaN or infinity{where}{which}")
        hint = ("P- - K S K^T has cancelled: a measurement far more precise than the prior"
                if name.startswith("P (the updated") else "check Q, R, P0, alpha, beta and the model's scale")
        raise CovarianceError(f"{name} {what}; the filter cannot go on from it: {hint}", name, step or 0,
                              bad if P.ndim > 2 else ()) from None


def _check_weights(weights: object) -> None:
    if not isinstance(weights, SigmaPointWeights):
        raise TypeError(f"weights must be SigmaPointWeights (merwe_weights(n, ...)); got {type(weights).__name__}")


def sigma_points(x: ArrayLike, P: ArrayLike, weights: SigmaPointWeights) -> NDArray[np.float64]:
    """The 2n + 1 sigma points of (x, P), shape (..., 2n + 1, n), in filterpy's order.

    ``x`` (n,) and ``P`` (n, n), or a stack (N, n) and (N, n, n). With U the upper Cholesky factor
    of c^2 P (U^T U = c^2 P; its row i is c L[:, i] for the lower factor L of P) the points are x,
    then x + U[i], then x - U[i]. Raises CovarianceError if P is not positive definite.
    """
    _check_weights(weights)
    x = as_float_array(x, "x")
    P = as_float_array(P, "P")
    n = weights.n
    if x.shape[-1:] != (n,) or P.shape[-2:] != (n, n) or x.shape[:-1] != P.shape[:-2] or x.ndim > 2:
        raise ValueError(f"x and P must have shapes ({n},) and ({n}, {n}), or (N, {n}) and (N, {n}, {n});"
                         f" got {x.shape} and {P.shape}")
    return _points(x, _upper_factor(weights.spread * P, "P", None))


def _points(x: NDArray[np.float64], U: NDArray[np.float64]) -> NDArray[np.float64]:
    x1 = x[..., None, :]
    return np.concatenate([x1, x1 + U, x1 - U], axis=-2)


def unscented_transform(sigmas: ArrayLike, weights: SigmaPointWeights,
                        noise_cov: ArrayLike | None = None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Weighted mean and covariance of transformed sigma points (..., 2n + 1, m), plus ``noise_cov``.

    Returns ``(mean (..., m), covariance (..., m, m))``, computed as filterpy does (the mean as
    ``Wm @ Y``, the covariance as ``d^T (diag(Wc) d)``), not symmetrised.
    """
    _check_weights(weights)
    Y = as_float_array(sigmas, "sigmas")
    if Y.ndim < 2 or Y.shape[-2] != weights.Wm.size:
        raise ValueError(f"sigmas must have shape (..., {weights.Wm.size}, m); got {Y.shape}")
    if noise_cov is not None and (noise_cov := as_float_array(noise_cov, "noise_cov")).shape[-2:] != (Y.shape[-1],) * 2:
        raise ValueError(f"noise_cov must have shape (m, m), m = {Y.shape[-1]} as the points; got {noise_cov.shape}")
    return _transform(Y, weights.Wm, weights.Wc, noise_cov)


def _transform(Y, Wm, Wc, noise_cov=None):
    """Mean and covariance of the points Y (..., 2n + 1, m) (+ noise)."""
    if Y.ndim == 2:                   # one filter: filterpy's very calls
        mean = np.dot(Wm, Y)
        d = Y - mean[np.newaxis, :]
        cov = np.dot(d.T, np.dot(np.diag(Wc), d))
    else:                             # a stack of trials
        mean = Wm @ Y
        d = Y - mean[..., None, :]
        cov = _t(d) @ (Wc[:, None] * d)
    return mean, cov if noise_cov is None else cov + noise_cov


def _mm(a, b):
    """a b: np.dot (filterpy's call) for one filter, matmul for a stack."""
    return np.dot(a, b) if a.ndim <= 2 and b.ndim <= 2 else a @ b


def _t(a):
    return np.swapaxes(a, -1, -2)


# --- the filter equations, for one filter (n,) or a stack of trials (N, n), in filterpy's order ---

def _predict(x, U, w, apply_f, Q, step):
    """Predict from x and the factor U of c^2 P: x-, P-, factor of c^2 P-."""
    Y = apply_f(_points(x, U))                  # sigma points through f
    x_prior, P_prior = _transform(Y, w.Wm, w.Wc, Q)
    U_prior = _upper_factor(w.spread * P_prior, "P- (the prediction)", step)
    return x_prior, P_prior, U_prior


def _update(x, P, U, z, w, apply_h, R, step):
    """Update x, P (U: factor of c^2 P) with z; rows holding NaN skip.

    Returns x, P, the factor of c^2 P, y, S, K and the NIS."""
    X = _points(x, U)                           # drawn again, from x- and P-
    Z = apply_h(X)
    z_pred, S = _transform(Z, w.Wm, w.Wc, R)
    S_inv = _inverse(S, step)                   # checks that S > 0
    dX, dZ = X - x[..., None, :], Z - z_pred[..., None, :]
    K = _mm(_cross_covariance(dX, dZ, w.Wc), S_inv)
    skip = np.isnan(z).any(axis=-1)
    K[skip] = 0.0                               # a gap: no update
    y = np.where(skip[..., None], 0.0, z) - z_pred
    x_new = x + (np.dot(K, y) if y.ndim == 1 else (K @ y[..., None])[..., 0])
    P_new = P - _mm(K, _mm(S, _t(K)))
    U_new = _upper_factor(w.spread * P_new, "P (the updated covariance)", step)
    nis = np.einsum("...i,...ij,...j->...", y, S_inv, y)
    y[skip] = np.nan
    return x_new, P_new, U_new, y, S, K, np.where(skip, np.nan, nis)


def _cross_covariance(dX, dZ, Wc):
    """P_xz = sum_j Wc_j dX_j dZ_j^T."""
    if dX.ndim == 2:                            # one filter: filterpy's loop
        Pxz = np.zeros((dX.shape[1], dZ.shape[1]))
        for i in range(Wc.size):
            Pxz += Wc[i] * np.outer(dX[i], dZ[i])
        return Pxz
    return _t(dX * Wc[:, None]) @ dZ            # a stack, at once


def _inverse(S: NDArray[np.float64], step: int) -> NDArray[np.float64]:
    """S^-1, after checking that S is positive definite (CovarianceError naming the step)."""
    _upper_factor(S, "S (the innovation covariance)", step)
    return np.linalg.inv(S)


def _each(fn: Function, X: NDArray[np.float64], name: str, shape: tuple[int, ...]) -> NDArray[np.float64]:
    """fn applied to each sigma point (rows of X), stacked; shapes and values checked once."""
    out = [np.asarray(fn(x), dtype=float) for x in X]
    if any(o.shape != shape for o in out):
        raise ValueError(f"{name}(x) must return shape {shape}; got shape {next(o.shape for o in out if o.shape != shape)}")
    return model_result(np.stack(out), name, (len(out),) + shape)




def _noise_covariance(R: ArrayLike, m: int, lead: tuple[int, ...]) -> NDArray[np.float64]:
    """An update's R: one (m, m), or one per trial (N, m, m) for a batch, each positive definite."""
    arr = as_float_array(R, "R")
    if lead and arr.shape == lead + (m, m):
        for j in range(lead[0]):
            as_covariance(arr[j], f"R[{j}]", m, definite=True)
        return arr
    return as_covariance(arr, "R", m, definite=True)


class UnscentedFilterBase(FilterObject):
    """What the single and the batched filter share: the model, the weights, ``predict`` and ``update``."""

    def _setup(self, f: object, h: object, Q: ArrayLike, R: ArrayLike, x: NDArray[np.float64], P0: ArrayLike,
               alpha: float, beta: float, kappa: float, lead: tuple[int, ...]) -> None:
        self.f, self.h = check_callable(f, "f"), check_callable(h, "h")
        n = x.shape[-1]
        self.Q = as_covariance(Q, "Q", n, definite=False)
        self.R = as_covariance(R, "R", definite=True)
        self.weights = merwe_weights(n, alpha, beta, kappa)
        self._start(x.copy(), np.array(np.broadcast_to(kalman.initial_covariance(P0, n, lead[0] if lead else None),
                                                        lead + (n, n))))
        self._factor: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
        self.step = 0

    def _sqrt(self, name: str) -> NDArray[np.float64]:
        """The upper factor of c^2 P: the one computed when this P was produced (it is the check of
        P's definiteness), unless x or P have been changed since."""
        if self._factor is not None and np.array_equal(self._factor[0], self.P):
            return self._factor[1]
        return _upper_factor(self.weights.spread * np.asarray(self.P, dtype=float), name, self.step)

    def predict(self) -> None:
        """Time update: sigma points of (x, P) through f, their mean and covariance plus Q."""
        U = self._sqrt("P0" if self.step == 0 else f"P (the covariance after step {self.step})")
        self.step += 1
        self.x, self.P, U = _predict(self.x, U, self.weights, self._apply_f, self.Q, self.step)
        self._factor = (self.P.copy(), U)

    def update(self, z: ArrayLike, R: ArrayLike | None = None, h: Function | None = None) -> bool:
        """Measurement update from sigma points drawn from the current (predicted) x and P.

        ``z`` is (m,) for one filter, (N, m) for a batch; a row holding NaN skips that update (x
        and P stay, ``y`` and ``nis`` NaN, ``K`` zero). ``R`` ((m, m), or (N, m, m)) and ``h``
        replace the filter's for this update only. Returns whether any row was applied.
        """
        m = self.dim_z
        lead = self.x.shape[:-1]
        zz = as_float_array(z, "z", allow_nan=True)
        if zz.shape != lead + (m,):
            raise ValueError(f"z must have shape {lead + (m,)}; got shape {zz.shape}")
        skip = np.isnan(zz).any(axis=-1)
        if np.all(skip):
            n = self.dim_x
            self.y, self.S = np.full(lead + (m,), np.nan), np.full(lead + (m, m), np.nan)
            self.K, self.nis = np.zeros(lead + (n, m)), (np.full(lead, np.nan) if lead else float("nan"))
            return False
        RR = self.R if R is None else _noise_covariance(R, m, lead)
        hh = self.h if h is None else check_callable(h, "h")
        U = self._sqrt("P- (the predicted covariance)")
        self.x, self.P, U, self.y, self.S, self.K, nis = _update(self.x, self.P, U, zz, self.weights,
                                                                 lambda X: self._apply_h(X, hh), RR, self.step)
        self._factor = (self.P.copy(), U)
        self.nis = nis if lead else float(nis)
        return True


class UnscentedKalmanFilter(UnscentedFilterBase):
    """The unscented Kalman filter with Wan and van der Merwe's scaled sigma points (additive noise).

    Attributes: ``x``, ``P`` (a priori after ``predict``, a posteriori after ``update``, the methods
    of :class:`UnscentedFilterBase`); ``y``, ``S``, ``K``, ``nis`` of the last update (innovation,
    its covariance, gain, y^T S^-1 y; None before the first); ``weights``; ``step``, the
    predictions made (the step that errors name).

    Parameters
    ----------
    f, h : callable
        ``f(x)`` -> the predicted state (n,) and ``h(x)`` -> the predicted measurement (m,), for
        one state x of shape (n,).
    Q : array_like, shape (n, n)
        Process noise per step, symmetric positive semi-definite (Q = 0: a constant state).
    R : array_like, shape (m, m)
        Measurement noise, symmetric positive definite.
    x0, P0 : array_like, shapes (n,) and (n, n)
        Initial estimate and covariance (symmetric positive definite).
    alpha, beta, kappa : float
        The sigma-point parameters of :func:`merwe_weights` (filterpy's names and meanings).

    Examples
    --------
    >>> kf = UnscentedKalmanFilter(lambda x: x, lambda x: x, [[0.0]], [[1.0]],
    ...                            [0.0], [[1.0]])
    >>> kf.predict(); kf.update([2.0])
    True
    >>> round(float(kf.x[0]), 12), round(float(kf.P[0, 0]), 12)
    (1.0, 0.5)
    """

    def __init__(self, f: Function, h: Function, Q: ArrayLike, R: ArrayLike, x0: ArrayLike, P0: ArrayLike, *,
                 alpha: float = C.UKF_ALPHA, beta: float = C.UKF_BETA, kappa: float = C.UKF_KAPPA) -> None:
        x = as_float_array(x0, "x0")
        if x.ndim != 1 or x.size == 0:
            raise ValueError(f"x0 must be a state vector of shape (n,); got shape {x.shape}")
        self._setup(f, h, Q, R, x, P0, alpha, beta, kappa, ())

    def _apply_f(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        return _each(self.f, X, "f", (self.dim_x,))

    def _apply_h(self, X: NDArray[np.float64], h: Function) -> NDArray[np.float64]:
        return _each(h, X, "h", (self.dim_z,))


class BatchUnscentedKalmanFilter(UnscentedFilterBase):
    """N independent unscented Kalman filters stepped together, for Monte Carlo.

    The parameters of :class:`UnscentedKalmanFilter`, with ``x0`` (N, n) and ``P0`` (n, n) or
    (N, n, n), and the same equations vectorised over the N trials. ``f`` and ``h`` receive all
    sigma points of all trials at once, (N, 2n + 1, n), and return (N, 2n + 1, n) and
    (N, 2n + 1, m).
    """

    def __init__(self, f: Function, h: Function, Q: ArrayLike, R: ArrayLike, x0: ArrayLike, P0: ArrayLike, *,
                 alpha: float = C.UKF_ALPHA, beta: float = C.UKF_BETA, kappa: float = C.UKF_KAPPA) -> None:
        x = as_float_array(x0, "x0")
        if x.ndim != 2 or x.shape[1] == 0:
            raise ValueError(f"x0 must have shape (N, n), one state per trial; got shape {x.shape}")
        self._setup(f, h, Q, R, x, P0, alpha, beta, kappa, x.shape[:1])

    @property
    def n_trials(self) -> int:
        return self.x.shape[0]

    def _apply_f(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        return model_result(self.f(X), "f", X.shape)

    def _apply_h(self, X: NDArray[np.float64], h: Function) -> NDArray[np.float64]:
        return model_result(h(X), "h", X.shape[:2] + (self.dim_z,))


def run_filter(kf: UnscentedKalmanFilter | BatchUnscentedKalmanFilter, measurements: ArrayLike,
               truth: ArrayLike | None = None,
               measurement_model: Callable[[int], Function] | None = None) -> kalman.FilterRun:
    """Run ``kf`` (advanced in place) through ``measurements``: predict, then update, at each step.

    The interface and result of :func:`magcal_lite.ekf.run_filter`: ``measurements`` (n_steps, m)
    or (N, n_steps, m), a row holding NaN skipping that update; ``truth`` (n_steps + 1, n) or
    (N, n_steps + 1, n) for the NEES; ``measurement_model(k)`` -> the h of step k = 1 ... n_steps.
    """
    if not isinstance(kf, (UnscentedKalmanFilter, BatchUnscentedKalmanFilter)):
        raise TypeError(f"kf must be an UnscentedKalmanFilter or BatchUnscentedKalmanFilter; got {type(kf).__name__}")
    z, truth = check_run_inputs(measurements, truth, measurement_model, kf.x.shape[:-1], kf.dim_x, kf.dim_z, "h")

    def step(k: int, z_k: NDArray[np.float64]) -> bool:
        kf.predict()
        return kf.update(z_k, h=measurement_model(k) if measurement_model is not None else None)

    return record_run(kf, z, truth, step)
