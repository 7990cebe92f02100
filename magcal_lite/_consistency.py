r"""Consistency of a Kalman filter: the NEES and the NIS, and the chi-square bounds of their averages.

Defined in the chapter "The Kalman filter" (``book/kalman.md``) and used by every filter of the
course (``magcal_lite.kalman``, ``ekf``, ``ukf``); the public names are those of
``magcal_lite.kalman``, where the chapters import them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite._validation import as_count, as_float_array, as_scalar, check_covariances

__all__ = ["quadratic_form", "nees", "nis", "ChiSquareBounds", "chi2_mean_bounds", "nees_bounds", "nis_bounds"]


# --- NEES and NIS --------------------------------------------------------------------

def quadratic_form(e: NDArray[np.float64], C: NDArray[np.float64]) -> NDArray[np.float64]:
    """e^T C^-1 e over any leading axes (no checks: the filters' runs call it on their own arrays)."""
    return np.einsum("...i,...i->...", e, np.linalg.solve(C, e[..., None])[..., 0])


def _checked_form(e: NDArray[np.float64], C: NDArray[np.float64], name: str,
                  given: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`quadratic_form` of ``C``, broadcast from ``given``, each matrix of which must be a
    symmetric positive definite covariance."""
    check_covariances(given, name, definite=True)
    try:
        return quadratic_form(e, C)
    except np.linalg.LinAlgError:
        raise ValueError(f"{name} is singular: a covariance here must be positive definite") from None


def nees(x_true: ArrayLike, x_est: ArrayLike, P: ArrayLike) -> NDArray[np.float64]:
    """Normalised estimation error squared (x - x_hat)^T P^-1 (x - x_hat), over leading dimensions.

    For a consistent filter it is chi-square distributed with n degrees of freedom (mean n).

    Parameters
    ----------
    x_true, x_est : array_like, shape (..., n)
        True states and estimates (they broadcast).
    P : array_like, shape (..., n, n)
        The estimates' covariances, each symmetric positive definite (a singular or
        indefinite one is an error).
    """
    xt = as_float_array(x_true, "x_true")
    xe = as_float_array(x_est, "x_est")
    C = as_float_array(P, "P")
    if xt.ndim == 0 or xe.ndim == 0 or xt.shape[-1] != xe.shape[-1]:
        raise ValueError(f"x_true {xt.shape} and x_est {xe.shape} must both have shape (..., n)")
    n = xe.shape[-1]
    if C.ndim < 2 or C.shape[-2:] != (n, n):
        raise ValueError(f"P must have shape (..., {n}, {n}); got {C.shape}")
    try:
        e = np.broadcast_to(xt - xe, np.broadcast_shapes((xt - xe).shape, C.shape[:-1]))
    except ValueError:
        raise ValueError(f"x_true {xt.shape}, x_est {xe.shape} and P {C.shape} do not broadcast") from None
    return _checked_form(e, np.broadcast_to(C, e.shape + (n,)), "P", C)


def nis(y: ArrayLike, S: ArrayLike, *, allow_nan: bool = False) -> NDArray[np.float64]:
    """Normalised innovation squared y^T S^-1 y, over leading dimensions.

    Chi-square with m degrees of freedom (mean m) when the filter's model is right. With
    ``allow_nan``, a NaN innovation (a skipped update) gives NaN; otherwise NaN is an error.
    Each S must be symmetric positive definite (a singular or indefinite one is an error).
    """
    yy = as_float_array(y, "y", allow_nan=allow_nan)
    SS = as_float_array(S, "S", allow_nan=allow_nan)
    if yy.ndim == 0:
        raise ValueError(f"y must have shape (..., m); got {yy.shape}")
    m = yy.shape[-1]
    if SS.ndim < 2 or SS.shape[-2:] != (m, m):
        raise ValueError(f"S must have shape (..., {m}, {m}); got {SS.shape}")
    try:
        shape = np.broadcast_shapes(yy.shape, SS.shape[:-1])
    except ValueError:
        raise ValueError(f"y {yy.shape} and S {SS.shape} do not broadcast") from None
    yy = np.broadcast_to(yy, shape)
    SS = np.broadcast_to(SS, shape + (m,))
    bad = np.isnan(yy).any(axis=-1) | np.isnan(SS).any(axis=(-1, -2))
    safe_S = np.where(bad[..., None, None], np.eye(m), SS)
    out = _checked_form(np.where(bad[..., None], 0.0, yy), safe_S, "S", safe_S)
    return np.where(bad, np.nan, out)


@dataclass(frozen=True)
class ChiSquareBounds:
    """Two-sided bounds for the average of ``trials`` independent chi-square(dof) values.

    Attributes
    ----------
    lower, upper : float
        The interval that holds the average with probability ``confidence``.
    dof : int
        Degrees of freedom of one value (n for NEES, m for NIS).
    trials : int
        How many values are averaged (Monte Carlo runs, or time steps for a time average).
    confidence : float
        Probability of the interval, e.g. 0.95.
    """

    lower: float
    upper: float
    dof: int
    trials: int
    confidence: float

    def contains(self, value: ArrayLike) -> NDArray[np.bool_]:
        """Whether each averaged value lies inside the bounds."""
        v = as_float_array(value, "value")
        return (v >= self.lower) & (v <= self.upper)


def chi2_mean_bounds(dof: int, trials: int = 1, confidence: float = 0.95) -> ChiSquareBounds:
    """Bounds of the mean of ``trials`` chi-square(dof) values: chi2(trials*dof) quantiles / trials."""
    from scipy.stats import chi2

    dof = as_count(dof, "dof")
    trials = as_count(trials, "trials")
    c = as_scalar(confidence, "confidence")
    if not 0 < c < 1:
        raise ValueError(f"confidence must lie strictly between 0 and 1; got {c}")
    lo, hi = chi2.ppf([(1 - c) / 2, (1 + c) / 2], dof * trials) / trials
    return ChiSquareBounds(float(lo), float(hi), dof, trials, c)


def nees_bounds(n_state: int, trials: int = 1, confidence: float = 0.95) -> ChiSquareBounds:
    """Bounds of the NEES averaged over ``trials`` Monte Carlo runs, for a state of length n."""
    return chi2_mean_bounds(as_count(n_state, "n_state"), trials, confidence)


def nis_bounds(n_meas: int, trials: int = 1, confidence: float = 0.95) -> ChiSquareBounds:
    """Bounds of the NIS averaged over ``trials`` runs (or time steps), for measurements of length m."""
    return chi2_mean_bounds(as_count(n_meas, "n_meas"), trials, confidence)
