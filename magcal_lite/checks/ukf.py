"""Checks for the workbook of the chapter "The unscented filter and real-time calibration without
attitude" (``book/ukf.md``)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import filterpy.kalman
import numpy as np

from magcal_lite import ukf
from magcal_lite.checks._common import ExerciseCheckError, Forbidden, Mistake, as_arrays, call, exercise_check
from magcal_lite.ukf import merwe_weights, sigma_points, unscented_transform

__all__ = ["check_sigma_weights", "check_unscented"]

_LIBRARY_WEIGHTS = ((ukf, "_weights", "magcal_lite.ukf._weights"),
                    (filterpy.kalman, "MerweScaledSigmaPoints", "filterpy.kalman.MerweScaledSigmaPoints"))
_NO_WEIGHTS = Forbidden((ukf, "merwe_weights", "magcal_lite.ukf.merwe_weights"), *_LIBRARY_WEIGHTS,
                        why="The exercise is to derive the weights from the two conditions on the points.")
_NO_TRANSFORM = Forbidden(*((ukf, name, f"magcal_lite.ukf.{name}") for name in
                            ("merwe_weights", "sigma_points", "unscented_transform", "_points", "_transform")),
                          *_LIBRARY_WEIGHTS, (filterpy.kalman, "unscented_transform", "filterpy.kalman.unscented_transform"),
                          why="The exercise is to build the points, their weights and the weighted sums yourself.")

_WEIGHT_CASES = [(1, 1e-3, 2.0, 0.0), (3, 0.5, 2.0, 0.0), (4, 1.0, 0.0, 0.0), (2, 1.0, 2.0, 1.0), (9, 1e-3, 2.0, 0.0)]


@exercise_check
def check_sigma_weights(fn: Callable[..., Any]) -> str:
    """Check ``fn(n, alpha, beta, kappa) -> (Wm, Wc)``: the weights of the scaled sigma points."""
    for n, alpha, beta, kappa in _WEIGHT_CASES:
        want = merwe_weights(n, alpha, beta, kappa)
        Wm, Wc = as_arrays(call(fn, "sigma_weights", n, alpha, beta, kappa, forbidden=_NO_WEIGHTS), "sigma_weights",
                           {"Wm": (2 * n + 1,), "Wc": (2 * n + 1,)})
        where = f"for n={n}, alpha={alpha}, beta={beta}, kappa={kappa}"
        # relative to the size of the weights: at small alpha they are ~1e6 and sum to 1
        scale = np.abs(want.Wm).max()
        if np.allclose(Wm, want.Wm, rtol=1e-9, atol=1e-12 * scale) and \
                np.allclose(Wc, want.Wc, rtol=1e-9, atol=1e-12 * scale):
            continue
        c2 = want.spread
        if np.allclose(Wm[1:], 1 / c2, rtol=1e-9):
            raise ExerciseCheckError(f"{where} your outer weights are twice too large: with them the points spread"
                                     " twice the covariance P.",
                                     "Each pair +/- c L_i contributes 2 w c^2 L_i L_i^T to the covariance.")
        if np.allclose(Wm[1:], want.Wm[1:], rtol=1e-9) and not np.isclose(Wm[0], want.Wm[0], rtol=1e-9):
            total = float(np.sum(Wm))
            raise ExerciseCheckError(f"{where} the centre weight of the mean is off: your mean weights sum to"
                                     f" {total:.6g}.", "The mean weights must sum to one.")
        if np.allclose(Wm, want.Wm, rtol=1e-9) and np.allclose(Wc[1:], want.Wc[1:], rtol=1e-9):
            if np.isclose(Wc[0], Wm[0], rtol=1e-9):
                raise ExerciseCheckError(f"{where} Wc[0] equals Wm[0]: the covariance's centre weight is raised.",
                                         "By 1 - alpha^2 + beta.")
            raise ExerciseCheckError(f"{where} Wc[0] is off; the rest of the weights are right.",
                                     "Wc[0] = Wm[0] + 1 - alpha^2 + beta.")
        raise ExerciseCheckError(f"{where} the weights are wrong" +
                                 (" (your mean weights do not sum to one)." if not np.isclose(np.sum(Wm), 1.0) else "."),
                                 "The points must reproduce the mean and P: two conditions for w0 and w.",
                                 "c^2 = alpha^2 (n + kappa), outer weights 1/(2 c^2), W0 = 1 - n/c^2.")
    return "sigma_weights: correct."


def _cases() -> list[tuple[Callable[[np.ndarray], np.ndarray], np.ndarray, np.ndarray, int, str]]:
    rng = np.random.default_rng(20291)
    L = rng.normal(size=(3, 3))
    P3 = 0.05 * (L @ L.T) + 0.01 * np.eye(3)
    return [
        (lambda x: np.atleast_1d(x @ x), np.array([1.0, 0.5, -0.2]), P3, 1, "|x|^2"),
        (lambda x: np.array([np.linalg.norm(x), np.arctan2(x[1], x[0])]), np.array([2.0, 1.0, 0.3]), P3, 2,
         "(|x|, atan2(x_y, x_x))"),
        (lambda x: np.array([np.sin(x[0]) * x[1]]), np.array([0.4, 1.5]), np.array([[0.2, 0.05], [0.05, 0.1]]), 1,
         "sin(x_0) x_1"),
    ]


@exercise_check
def check_unscented(fn: Callable[..., Any]) -> str:
    """Check ``fn(g, mean, cov, alpha, beta, kappa) -> (mean_y, cov_y)``: the unscented transform."""
    for g, mean, cov, m, label in _cases():
        for alpha, beta, kappa in [(1e-3, 2.0, 0.0), (1.0, 2.0, 0.0), (0.5, 0.0, 1.0)]:
            w = merwe_weights(mean.size, alpha, beta, kappa)
            X = sigma_points(mean, cov, w)
            want_m, want_P = unscented_transform(np.array([g(x) for x in X]), w)
            got_m, got_P = as_arrays(call(fn, "unscented", g, mean.copy(), cov.copy(), alpha, beta, kappa,
                                          forbidden=_NO_TRANSFORM),
                                     "unscented", {"mean_y": (m,), "cov_y": (m, m)})
            where = f"for g = {label}, alpha={alpha}, beta={beta}, kappa={kappa}"
            # the transform's own rounding floor at small alpha is about eps |y| / alpha^2
            tol = 1e-7 + 1e-13 / alpha**2
            if np.allclose(got_m, want_m, rtol=tol, atol=tol) and np.allclose(got_P, want_P, rtol=tol, atol=tol):
                continue
            gy = np.atleast_1d(g(mean))
            if np.allclose(got_m, gy, rtol=1e-9) and not np.allclose(want_m, gy, rtol=1e-9):
                raise ExerciseCheckError(f"{where} your mean is g(mean): that is the linearisation.",
                                         "Weight the transformed points, sum_j Wm_j g(X_j).")
            if np.allclose(got_m, want_m, rtol=tol, atol=tol):
                plain = np.cov(np.array([g(x) for x in X]).T, bias=True).reshape(m, m)
                if np.allclose(got_P, plain, rtol=1e-6):
                    raise ExerciseCheckError(f"{where} your covariance is the plain covariance of the points.",
                                             "Weight each outer product by Wc_j.")
                raise ExerciseCheckError(f"{where} the mean is right but the covariance is not.",
                                         "sum_j Wc_j (Y_j - y)(Y_j - y)^T, about the transformed mean y.")
            raise ExerciseCheckError(f"{where} the mean is wrong.",
                                     "Points: mean, mean + L[:, i], mean - L[:, i], with L = cholesky(c^2 cov) (its"
                                     " columns, not its rows).", "c^2 = alpha^2 (n + kappa).")
    return "unscented: correct."


def _weights(n: int, alpha: float, beta: float, kappa: float, *, outer: float = 0.5, centre_extra: bool = True,
             centre: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Merwe's weights with one slip at a time: the outer weights, the centre weight, Wc[0]'s extra term."""
    c2 = alpha**2 * (n + kappa)
    Wm = np.full(2 * n + 1, outer / c2)
    Wc = Wm.copy()
    Wm[0] = 1 - n / c2 if centre is None else centre
    Wc[0] = Wm[0] + (1 - alpha**2 + beta if centre_extra else 0.0)
    return Wm, Wc


def _unscented(g: Callable[[np.ndarray], Any], mean: Any, cov: Any, alpha: float = 1e-3, beta: float = 2.0,
               kappa: float = 0.0, *, plain: bool = False, linearised: bool = False,
               scale: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The transform with one slip at a time: a plain covariance, the linearised mean, the points' scale."""
    mean = np.asarray(mean, dtype=float)
    n = mean.size
    Wm, Wc = _weights(n, alpha, beta, kappa)
    c2 = alpha**2 * (n + kappa) if scale is None else scale
    L = np.linalg.cholesky(c2 * np.asarray(cov))
    X = np.vstack([mean, mean + L.T, mean - L.T])
    Y = np.array([np.atleast_1d(g(x)) for x in X])
    y = np.atleast_1d(g(mean)) if linearised else Wm @ Y
    d = Y - y
    P = np.cov(Y.T, bias=True).reshape(y.size, y.size) if plain else (Wc[:, None] * d).T @ d
    return y, P


# Plausible wrong answers, each with what its check must say (the tests run every one).
MISTAKES = (
    Mistake("check_sigma_weights", "twice too large", lambda n, a, b, k: _weights(n, a, b, k, outer=1.0)),
    Mistake("check_sigma_weights", "centre weight of the mean", lambda n, a, b, k: _weights(n, a, b, k, centre=0.0)),
    Mistake("check_sigma_weights", r"Wc\[0\] equals Wm\[0\]", lambda n, a, b, k: _weights(n, a, b, k, centre_extra=False)),
    Mistake("check_sigma_weights", r"Wc\[0\] is",
            derive=lambda right: lambda n, a, b, k: (right(n, a, b, k)[0], right(n, a, b, k)[1] + np.eye(2 * n + 1)[0])),
    Mistake("check_sigma_weights", "must return two arrays", derive=lambda right: lambda n, a, b, k: right(n, a, b, k)[0]),
    Mistake("check_sigma_weights", "shape", lambda n, a, b, k: (np.ones(2 * n), np.ones(2 * n))),
    Mistake("check_sigma_weights", "do not sum to one", lambda n, a, b, k: (np.ones(2 * n + 1), np.ones(2 * n + 1)),
            hint_says="1/(2 c^2)"),
    Mistake("check_sigma_weights", "forget the `return`", lambda n, a, b, k: None),
    Mistake("check_sigma_weights", "calls filterpy.kalman.MerweScaledSigmaPoints, which this exercise rules out",
            lambda n, a, b, k: (lambda p: (p.Wm, p.Wc))(filterpy.kalman.MerweScaledSigmaPoints(n, a, b, k))),
    Mistake("check_sigma_weights", "calls magcal_lite.ukf.merwe_weights, which this exercise rules out",
            lambda n, a, b, k: tuple(ukf.merwe_weights(n, a, b, k))[:2]),
    Mistake("check_unscented", "linearisation",
            lambda g, m, c, a=1e-3, b=2.0, k=0.0: _unscented(g, m, c, a, b, k, linearised=True)),
    Mistake("check_unscented", "plain covariance", lambda g, m, c, a=1e-3, b=2.0, k=0.0: _unscented(g, m, c, a, b, k, plain=True)),
    Mistake("check_unscented", "the mean is wrong", lambda g, m, c, a=1e-3, b=2.0, k=0.0: _unscented(g, m, c, a, b, k, scale=1.0)),
    Mistake("check_unscented", "must return two arrays", lambda g, m, c, a=1e-3, b=2.0, k=0.0: (np.zeros(1),)),
    Mistake("check_unscented", "forget the `return`", lambda g, m, c, a=1e-3, b=2.0, k=0.0: None),
    Mistake("check_unscented", "ZeroDivisionError", lambda g, m, c, a=1e-3, b=2.0, k=0.0: 1 / 0),
    Mistake("check_unscented", "calls magcal_lite.ukf.sigma_points, which this exercise rules out",
            lambda g, m, c, a=1e-3, b=2.0, k=0.0: ukf.sigma_points(m, c, None)),
)
