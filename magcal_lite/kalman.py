r"""The linear discrete Kalman filter (thesis §4.2, eqs. 4.7-4.25): its equations as plain
functions, the filter object, its batched runs, and its consistency tests (NEES, NIS).

Defined in the chapter "The Kalman filter" (``book/kalman.md``). The model, in the names of the
equations (the thesis writes A for F)::

    x_k = F x_{k-1} + B u_{k-1} + w_{k-1},   w ~ N(0, Q)          (4.7, 4.9)
    z_k = H x_k + v_k,                         v ~ N(0, R)          (4.8, 4.10)

One cycle of the filter::

    predict:  x- = F x + B u                                         (4.21)
              P- = F P F^T + Q                                       (4.22)
    update:   y  = z - H x-            (innovation)
              S  = H P- H^T + R        (innovation covariance)
              K  = P- H^T S^-1                                       (4.23)
              x  = x- + K y                                          (4.24)
              P  = (I - K H) P- (I - K H)^T + K R K^T   (Joseph form, 4.16)

The thesis's short form P = (I - K H) P- (4.25) is equal in exact arithmetic when K is the
optimal gain; in floating point it can lose symmetry and positive definiteness, which the Joseph
form keeps (the chapter shows a case). :func:`short_form_update` is provided to show that.

The equations are written once, in :func:`predict` and :func:`update` (as filterpy's
``kalman_filter.predict``/``update``, over any leading axes); :class:`KalmanFilter`, the runs and
the extended filters of ``magcal_lite.ekf`` all call them. Each replaces P by (P + P^T)/2 after
the prediction and the update, so that the covariances are symmetric bit for bit (the Joseph form
alone leaves rounding-level asymmetry, about 1e-16 of the largest entry); the equation helpers
:func:`joseph_update` and :func:`short_form_update` return their formulas as computed.

Telemetry gaps: a measurement ``z`` that holds any NaN is *skipped*: the state and covariance
stay those of the prediction, the innovation is reported as NaN and the gain as zero. This is the
one place where NaN in is not an error.

Units are those of the state and measurement (the chapter uses nT for a magnetometer bias).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite import _kernels
from magcal_lite._consistency import ChiSquareBounds, chi2_mean_bounds, nees, nees_bounds, nis, nis_bounds
from magcal_lite._filter_checks import (FilterObject, LinearModel, control_term, linear_model, observation_matrix,
                                         step_covariance, vector)
from magcal_lite._history import FilterRun
from magcal_lite._validation import as_count, as_covariance, as_float_array, as_square_matrix

__all__ = [
    "predict", "update", "Update", "KalmanFilter", "FilterRun", "run_filter", "run_filter_batch",
    "kalman_gain", "joseph_update", "short_form_update", "initial_covariance",
    "nees", "nis", "ChiSquareBounds", "chi2_mean_bounds", "nees_bounds", "nis_bounds",
]


# --- the equations, on arrays with any leading (trial) dimensions -------------------------------

def _t(a: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.swapaxes(a, -1, -2)


def kalman_gain(P_prior: ArrayLike, H: ArrayLike, R: ArrayLike) -> NDArray[np.float64]:
    """The optimal gain K = P- H^T (H P- H^T + R)^-1, eq. 4.18 / 4.23 (from d tr(P)/dK = 0, eq. 4.17).

    Broadcasts over leading dimensions; solves a linear system rather than inverting S (a
    singular S is a ValueError).
    """
    P = as_float_array(P_prior, "P_prior")
    H = as_float_array(H, "H")
    R = as_float_array(R, "R")
    if P.ndim < 2 or H.ndim < 2 or R.ndim < 2 or H.shape[-1] != P.shape[-1] or R.shape[-1] != H.shape[-2]:
        raise ValueError(f"P_prior {P.shape}, H {H.shape} and R {R.shape} do not chain: need (n, n), (m, n), (m, m)")
    S = H @ P @ _t(H) + R
    try:
        return _t(np.linalg.solve(S, H @ P))         # K^T = S^-1 H P (S and P symmetric)
    except np.linalg.LinAlgError:
        raise ValueError("S = H P_prior H^T + R is singular (no gain exists): P_prior must be positive"
                         " semi-definite and R positive definite") from None


def _gain_arrays(P_prior: ArrayLike, K: ArrayLike, H: ArrayLike, *rest: ArrayLike) -> list[NDArray[np.float64]]:
    names = ("P_prior", "K", "H", "R")
    arrays = [as_float_array(a, name) for a, name in zip((P_prior, K, H) + rest, names)]
    P, K, H = arrays[:3]
    if K.shape[-2:] != (P.shape[-1], H.shape[-2]):
        raise ValueError(f"K must have shape (n, m) = {(P.shape[-1], H.shape[-2])}; got {K.shape}")
    return arrays


def _joseph(P, K, H, R):
    """(I - K H) P (I - K H)^T + K R K^T: the one implementation of eq. 4.16."""
    ikh = np.eye(P.shape[-1]) - K @ H
    return ikh @ P @ _t(ikh) + K @ R @ _t(K)


def joseph_update(P_prior: ArrayLike, K: ArrayLike, H: ArrayLike, R: ArrayLike) -> NDArray[np.float64]:
    """Joseph form P = (I - K H) P- (I - K H)^T + K R K^T, eq. 4.16: valid for any gain K.

    The covariance update of every filter here (:func:`update`, :class:`KalmanFilter`, the runs,
    ``magcal_lite.ekf``); returned as computed, not symmetrised.
    """
    return _joseph(*_gain_arrays(P_prior, K, H, R))


def short_form_update(P_prior: ArrayLike, K: ArrayLike, H: ArrayLike) -> NDArray[np.float64]:
    """The short form P = (I - K H) P-, eq. 4.25: equal to the Joseph form only for the optimal K.

    Provided to show how it fails in floating point; the filters here use :func:`joseph_update`.
    """
    P, K, H = _gain_arrays(P_prior, K, H)
    return (np.eye(P.shape[-1]) - K @ H) @ P


def _symmetrise(P):
    """(P + P^T) / 2: removes the rounding-level asymmetry of a computed covariance."""
    return 0.5 * (P + _t(P))


def _solve(S: NDArray[np.float64], B: NDArray[np.float64]) -> NDArray[np.float64]:
    """S^-1 B for a symmetric positive definite S (..., m, m).

    A stack (N, m, m) is solved by Gauss-Jordan elimination vectorised over the stack, with the
    stack index last so that each step is one contiguous NumPy operation; no pivoting is needed,
    since every pivot of a positive definite matrix is positive. For the small systems of the
    filters it is about twice as fast as ``numpy.linalg.solve`` on the same stack, to the same
    accuracy (tested). Anything else goes to ``numpy.linalg.solve``.
    """
    if S.ndim != 3 or B.ndim != 3:
        return np.linalg.solve(S, B)
    m = S.shape[1]
    A = np.ascontiguousarray(np.concatenate([S, B], axis=2).transpose(1, 2, 0))   # (m, m + k, N)
    for i in range(m):
        A[i] /= A[i, i]
        factors = A[:, i].copy()
        factors[i] = 0.0
        A -= factors[:, None, :] * A[i][None]
    return A[:, m:].transpose(2, 0, 1)


def _predict(x, P, F, Q, Bu=None, fx=None):
    """x- = F x + B u (or ``fx``, the EKF's f(x)), P- = F P F^T + Q symmetrised; F
    (n, n) or (..., n, n)."""
    if fx is None:
        x = x @ F.T if F.ndim == 2 else (F @ x[..., None])[..., 0]
        if Bu is not None:
            x = x + Bu
    else:
        x = fx
    return x, _symmetrise(F @ P @ _t(F) + Q)


def _update(x, P, z, H, R, hx=None):
    """One Joseph-form update of (..., n) states; rows of z with NaN are skipped.

    ``hx`` is the predicted measurement (default H x; the EKF's h(x)). P may be one
    (n, n) shared by a stack of states x (N, n) whose z has no gaps (the
    shared-covariance run). Returns x, P, y, S, K, nis; y and nis are NaN and K zero
    on skipped rows.
    """
    skip = np.isnan(z).any(axis=-1)
    gaps = bool(skip.any())
    if hx is None:
        hx = x @ H.T if H.ndim == 2 else (H @ x[..., None])[..., 0]
    y = (np.where(skip[..., None], 0.0, z) if gaps else z) - hx
    n = P.shape[-1]
    shared = P.ndim == 2 and x.ndim == 2
    HP = H @ P
    S = HP @ _t(H) + R
    # one solve gives S^-1 H P (the transposed gain, S and P symmetric)
    # and S^-1 y (for the NIS)
    sol = _solve(S, np.concatenate([HP, y.T if shared else y[..., None]], axis=-1))
    K = _t(sol[..., :n])  # K = P H^T S^-1
    nis_value = np.einsum(
        "...i,...i->...", y, sol[:, n:].T if shared else sol[..., n]
    )
    if gaps:
        K = np.where(skip[..., None, None], 0.0, K)
    x_new = x + (y @ K.T if shared else (K @ y[..., None])[..., 0])
    P_new = _symmetrise(_joseph(P, K, H, R))      # eq. 4.16
    if gaps:
        y = np.where(skip[..., None], np.nan, y)
        nis_value = np.where(skip, np.nan, nis_value)
    return x_new, P_new, y, S, K, nis_value


@dataclass(frozen=True)
class Update:
    """The result of :func:`update`: the posterior ``x``, ``P``, the innovation ``y``, its
    covariance ``S``, the gain ``K``, the NIS y^T S^-1 y, and ``applied`` (False where z held NaN)."""

    x: NDArray[np.float64]
    P: NDArray[np.float64]
    y: NDArray[np.float64]
    S: NDArray[np.float64]
    K: NDArray[np.float64]
    nis: NDArray[np.float64]
    applied: NDArray[np.bool_]


def _stack(x: ArrayLike, P: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    x = as_float_array(x, "x")
    P = as_float_array(P, "P")
    if x.ndim == 0 or P.shape[-2:] != (x.shape[-1],) * 2 or P.shape[:-2] != x.shape[:-1]:
        raise ValueError(f"x and P must have shapes (..., n) and (..., n, n) with the same leading axes;"
                         f" got {x.shape} and {P.shape}")
    return x, step_covariance(P)


def predict(x: ArrayLike, P: ArrayLike, F: ArrayLike, Q: ArrayLike,
            Bu: ArrayLike | None = None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The time update x- = F x + B u (4.21), P- = F P F^T + Q (4.22), over leading axes.

    The plain-function form of :meth:`KalmanFilter.predict` (as filterpy's ``kalman_filter.predict``):
    ``x`` (..., n), ``P`` (..., n, n), ``F`` (n, n), ``Q`` (n, n), ``Bu`` (..., n) the control
    term already multiplied by B. Returns ``(x-, P-)``, P- symmetrised. P is checked lightly, as
    it is checked at every step: symmetric, with diagonal >= 0 and ``abs(P_ij) <= sqrt(P_ii P_jj)``
    (no eigenvalues; the filters check P0 fully, :func:`initial_covariance`).
    """
    x, P = _stack(x, P)
    n = x.shape[-1]
    F = as_square_matrix(F, "F", n)
    Q = as_covariance(Q, "Q", n, definite=False)
    if Bu is not None:
        Bu = as_float_array(Bu, "Bu")
        if Bu.shape[-1:] != (n,):
            raise ValueError(f"Bu must have shape (..., {n}); got {Bu.shape}")
    return _predict(x, P, F, Q, Bu)


def update(x: ArrayLike, P: ArrayLike, z: ArrayLike, H: ArrayLike, R: ArrayLike) -> Update:
    """The measurement update in Joseph form (4.23, 4.24, 4.16), over leading axes.

    The plain-function form of :meth:`KalmanFilter.update` (as filterpy's ``kalman_filter.update``):
    ``x`` (..., n), ``P`` (..., n, n), ``z`` (..., m), ``H`` (m, n), ``R`` (m, m). A row of ``z``
    holding NaN is skipped (x and P kept, y and nis NaN, K zero, ``applied`` False). P is checked
    lightly, as in :func:`predict`.
    """
    x, P = _stack(x, P)
    n = x.shape[-1]
    H = observation_matrix(H, n)
    R = as_covariance(R, "R", H.shape[0], definite=True)
    z = as_float_array(z, "z", allow_nan=True)
    if z.shape != x.shape[:-1] + (H.shape[0],):
        raise ValueError(f"z must have shape {x.shape[:-1] + (H.shape[0],)}; got {z.shape}")
    x, P, y, S, K, nis_value = _update(x, P, z, H, R)
    return Update(x, P, y, S, K, nis_value, ~np.isnan(z).any(axis=-1))


def initial_covariance(P0: ArrayLike, n: int, n_trials: int | None = None) -> NDArray[np.float64]:
    """``P0`` checked by the rule of every filter here: symmetric positive definite, shape (n, n),
    or, for ``n_trials`` trials, (n, n) or one per trial (n_trials, n, n). Returned as given.
    ``n`` and ``n_trials`` (None or at least 1) are counts."""
    n = as_count(n, "n")
    n_trials = None if n_trials is None else as_count(n_trials, "n_trials")
    P = as_float_array(P0, "P0")
    if n_trials is not None and P.shape == (n_trials, n, n):
        for k in range(n_trials):
            as_covariance(P[k], f"P0[{k}]", n, definite=True)
        return P
    if n_trials is not None and P.shape != (n, n):
        raise ValueError(f"P0 must have shape ({n}, {n}) or ({n_trials}, {n}, {n}); got shape {P.shape}")
    return as_covariance(P, "P0", n, definite=True)


# --- the filter object ----------------------------------------------------------------------------

class KalmanFilter(FilterObject):
    """A linear Kalman filter with the Joseph-form covariance update (thesis eqs. 4.21-4.24, 4.16)
    of the linear model x_k = F x_(k-1) + B u_(k-1) + w, z_k = H x_k + v, w ~ N(0, Q),
    v ~ N(0, R) (eqs. 4.7-4.10).

    Parameters
    ----------
    F : array_like, shape (n, n)
        State transition matrix (the thesis's A).
    H : array_like, shape (m, n)
        Observation matrix.
    Q : array_like, shape (n, n)
        Process-noise covariance, symmetric positive semi-definite (the thesis's G Q G^T).
    R : array_like, shape (m, m)
        Measurement-noise covariance, symmetric positive definite.
    x0 : array_like, shape (n,)
        Initial state estimate.
    P0 : array_like, shape (n, n)
        Initial covariance, symmetric positive definite.
    B : array_like, shape (n, l), optional
        Control-input matrix; :meth:`predict` then accepts ``u`` of shape (l,).

    Attributes
    ----------
    x, P : numpy.ndarray
        The current estimate and its covariance (a priori after :meth:`predict`, a posteriori
        after :meth:`update`). Both methods symmetrise P, replacing it by (P + P^T)/2, so P is
        symmetric bit for bit at all times (as in ``magcal_lite.ekf``).
    y, S, K, nis : numpy.ndarray or None
        The last update's innovation z - H x-, its covariance H P- H^T + R, the gain and the
        NIS y^T S^-1 y (None before the first update). After a skipped update (z with NaN) ``y``
        and ``nis`` are NaN and ``K`` zero; ``S`` is still H P- H^T + R.

    The methods, attributes and the return of :meth:`update` are those of
    :class:`magcal_lite.ekf.ExtendedKalmanFilter`, and P0 is checked by the same rule
    (:func:`initial_covariance`: positive definite).

    Examples
    --------
    >>> kf = KalmanFilter(F=[[1.0]], H=[[1.0]], Q=[[0.0]], R=[[1.0]],
    ...                   x0=[0.0], P0=[[1.0]])
    >>> kf.predict(); kf.update([2.0])
    True
    >>> float(kf.x[0]), float(kf.P[0, 0])
    (1.0, 0.5)
    """

    def __init__(self, F: ArrayLike, H: ArrayLike, Q: ArrayLike, R: ArrayLike, x0: ArrayLike, P0: ArrayLike,
                 B: ArrayLike | None = None) -> None:
        self._model = linear_model(F, H, Q, R, B)
        n = self._model.F.shape[0]
        self._start(vector(x0, "x0", n), initial_covariance(P0, n).copy())

    @property
    def F(self) -> NDArray[np.float64]:
        return self._model.F

    @property
    def H(self) -> NDArray[np.float64]:
        return self._model.H

    @property
    def Q(self) -> NDArray[np.float64]:
        return self._model.Q

    @property
    def R(self) -> NDArray[np.float64]:
        return self._model.R

    @property
    def B(self) -> NDArray[np.float64] | None:
        return self._model.B

    def predict(self, u: ArrayLike | None = None) -> None:
        """Time update: x- = F x + B u (4.21), P- = F P F^T + Q (4.22)."""
        Bu = control_term(self._model.B, u)
        self.x, self.P = _predict(self.x, self.P, self._model.F, self._model.Q, Bu)

    def update(self, z: ArrayLike) -> bool:
        """Measurement update x = x- + K (z - H x-) in Joseph form (4.15, 4.23, 4.24, 4.16); returns
        whether it was applied.

        A ``z`` holding any NaN (a telemetry gap) is skipped: ``x`` and ``P`` are kept, ``y``
        and ``nis`` become NaN and ``K`` zero, and the method returns False.
        """
        z = vector(z, "z", self.dim_z, allow_nan=True)
        self.x, self.P, self.y, self.S, self.K, self.nis = _update(self.x, self.P, z, self._model.H, self._model.R)
        return not np.isnan(z).any()


# --- runs over whole sequences --------------------------------------------------------------------

def run_filter_batch(F: ArrayLike, H: ArrayLike, Q: ArrayLike, R: ArrayLike, x0: ArrayLike, P0: ArrayLike,
                     zs: ArrayLike, us: ArrayLike | None = None, B: ArrayLike | None = None, *,
                     backend: str = "auto") -> FilterRun:
    """Run independent trials of the same filter at once, vectorised over trials.

    Each step is predict, then update with that step's measurement (as filterpy's
    ``batch_filter``). Trials share F, H, Q, R (and B) and broadcast over everything else.

    Parameters
    ----------
    F, H, Q, R, B : array_like
        As for :class:`KalmanFilter`.
    x0 : array_like, shape (n,) or (trials, n)
        Initial estimates.
    P0 : array_like, shape (n, n) or (trials, n, n)
        Initial covariances, each symmetric positive definite.
    zs : array_like, shape (trials, steps, m)
        Measurements; a row holding NaN is a skipped update (a gap) in that trial only.
    us : array_like, shape (steps, l) or (trials, steps, l), optional
        Control inputs, applied in the prediction of the same step.
    backend : {"auto", "numba", "numpy"}
        "auto" runs the compiled kernel of ``magcal_lite._kernels`` when numba is installed
        (the same results to rounding); "numpy" runs the code of this module.

    Returns
    -------
    FilterRun
        Arrays with leading dimensions (trials, steps).

    Notes
    -----
    As in :class:`KalmanFilter`, P is symmetrised after every prediction and update, and the NIS
    comes from the same linear solve as the gain (no matrix is inverted).

    The covariance recursion does not depend on the measurements. When all trials share ``P0``
    (shape (n, n)) and their gaps fall on the same steps, P, S and K are computed once per step
    and only the states are propagated per trial; the result's ``P``, ``P_prior`` and ``S`` are
    then read-only broadcast views. Otherwise every trial carries its own covariance.
    """
    model = linear_model(F, H, Q, R, B)
    n, m = model.F.shape[0], model.H.shape[0]
    z = as_float_array(zs, "zs", allow_nan=True)
    if z.ndim != 3 or z.shape[-1] != m:
        raise ValueError(f"zs must have shape (trials, steps, {m}); got {z.shape}")
    trials, steps = z.shape[:2]
    if steps == 0 or trials == 0:
        raise ValueError(f"zs must hold at least one trial and one step; got shape {z.shape}")
    x = as_float_array(x0, "x0")
    if x.shape not in {(n,), (trials, n)}:
        raise ValueError(f"x0 must have shape ({n},) or ({trials}, {n}); got {x.shape}")
    P = initial_covariance(P0, n, trials)
    Bu = None
    if us is not None:
        if model.B is None:
            raise ValueError("us was given but B is None")
        u = as_float_array(us, "us")
        if u.shape not in {(steps, model.B.shape[1]), (trials, steps, model.B.shape[1])}:
            raise ValueError(f"us must have shape ({steps}, {model.B.shape[1]}) or "
                             f"({trials}, {steps}, {model.B.shape[1]}); got {u.shape}")
        Bu = np.broadcast_to(u @ model.B.T, (trials, steps, n))
    skip = np.isnan(z).any(axis=-1)
    x = np.broadcast_to(x, (trials, n)).copy()
    compiled = _kernels.run_linear(model, x, P, z, Bu, skip, backend)
    if compiled is not None:                              # the compiled kernel ran it
        return compiled
    if P.shape == (n, n) and bool(np.all(skip == skip[:1])):
        return _run_shared_covariance(model, x, P, z, Bu, skip[0])
    P = np.broadcast_to(P, (trials, n, n)).copy()
    out = {name: np.empty((trials, steps) + shape) for name, shape in
           [("x", (n,)), ("P", (n, n)), ("x_prior", (n,)), ("P_prior", (n, n)), ("y", (m,)), ("S", (m, m)),
            ("nis", ())]}
    for k in range(steps):
        x, P = _predict(x, P, model.F, model.Q, None if Bu is None else Bu[:, k])
        out["x_prior"][:, k], out["P_prior"][:, k] = x, P
        x, P, y, S, _, nis_k = _update(x, P, z[:, k], model.H, model.R)
        out["x"][:, k], out["P"][:, k], out["y"][:, k], out["S"][:, k], out["nis"][:, k] = x, P, y, S, nis_k
    return FilterRun(updated=~skip, **out)


def _run_shared_covariance(model: LinearModel, x: NDArray[np.float64], P0: NDArray[np.float64], z: NDArray[np.float64],
                           Bu: NDArray[np.float64] | None, skip: NDArray[np.bool_]) -> FilterRun:
    """All trials share P0 and their gaps: P, S and K do not depend on the data, so they are
    computed once per step and only the states are propagated per trial. The covariance arrays
    of the result are read-only broadcast views of shape (trials, steps, ...)."""
    trials, steps, m = z.shape
    n = model.F.shape[0]
    # time-major buffers: each step writes one contiguous block
    xs, xps, ys = np.empty((steps, trials, n)), np.empty((steps, trials, n)), np.full((steps, trials, m), np.nan)
    Ps, Pps, Ss = np.empty((steps, n, n)), np.empty((steps, n, n)), np.empty((steps, m, m))
    nis_values = np.full((steps, trials), np.nan)
    zt = np.swapaxes(z, 0, 1)
    Bt = None if Bu is None else np.swapaxes(Bu, 0, 1)
    P = P0
    for k in range(steps):
        x, P = _predict(x, P, model.F, model.Q, None if Bt is None else Bt[k])
        xps[k], Pps[k] = x, P
        if skip[k]:
            Ss[k] = model.H @ P @ model.H.T + model.R
        else:                                     # one P, S and K for every trial
            x, P, ys[k], Ss[k], _, nis_values[k] = _update(x, P, zt[k], model.H, model.R)
        xs[k], Ps[k] = x, P
    xs, xps, ys, nis_values = (np.swapaxes(a, 0, 1) for a in (xs, xps, ys, nis_values))

    def shared(a: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.broadcast_to(a, (trials,) + a.shape)

    return FilterRun(x=xs, P=shared(Ps), x_prior=xps, P_prior=shared(Pps), y=ys, S=shared(Ss), nis=nis_values,
                     updated=np.broadcast_to(~skip, (trials, steps)))


def run_filter(F: ArrayLike, H: ArrayLike, Q: ArrayLike, R: ArrayLike, x0: ArrayLike, P0: ArrayLike,
               zs: ArrayLike, us: ArrayLike | None = None, B: ArrayLike | None = None, *,
               backend: str = "auto") -> FilterRun:
    """Run one filter over a measurement sequence ``zs`` of shape (steps, m): predict, then update.

    The single-trial case of :func:`run_filter_batch` (same equations, same code); the result's
    arrays have leading dimension (steps,). NaN rows of ``zs`` are skipped updates. ``backend``
    as for :func:`run_filter_batch`.
    """
    given = {}
    for name, value, ndim, shape in (("zs", zs, 2, "(steps, m)"), ("x0", x0, 1, "(n,)"), ("P0", P0, 2, "(n, n)"),
                                     ("us", us, 2, "(steps, l)")):
        arr = None if value is None else as_float_array(value, name, allow_nan=name == "zs")
        if arr is not None and arr.ndim != ndim:
            raise ValueError(f"{name} must have shape {shape}; got {arr.shape}")
        given[name] = arr
    z, x0, P0, us = given["zs"], given["x0"], given["P0"], given["us"]
    if len(z) == 0:
        raise ValueError(f"zs must hold at least one step; got shape {z.shape}")
    run = run_filter_batch(F, H, Q, R, x0, P0, z[None], us, B, backend=backend)
    return FilterRun(**{name: getattr(run, name)[0] for name in ("x", "P", "x_prior", "P_prior", "y", "S", "nis", "updated")})
