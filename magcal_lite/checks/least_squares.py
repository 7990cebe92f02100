"""Checks for the workbook of the chapter "Least squares, the bias estimate and its limit"."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.linalg
import scipy.stats

from magcal_lite import field, lsq
from magcal_lite.checks._common import Accepted, ExerciseCheckError, Forbidden, Mistake, as_array, as_numbers, call, exercise_check

__all__ = ["check_line_by_normal_equations", "check_bias_by_residual_mean", "check_weakest_bias_direction"]

_NO_FITTER = Forbidden((lsq, "fit_line", "magcal_lite.lsq.fit_line"), (np, "polyfit", "np.polyfit"),
                       (np.linalg, "lstsq", "np.linalg.lstsq"), (np.linalg, "pinv", "np.linalg.pinv"),
                       (scipy.linalg, "lstsq", "scipy.linalg.lstsq"), (scipy.linalg, "pinv", "scipy.linalg.pinv"),
                       (scipy.stats, "linregress", "scipy.stats.linregress"),
                       why="The exercise is to reach the line from the sums of the normal equations.")


@exercise_check
def check_line_by_normal_equations(fn: Callable[..., Any]) -> str:
    """Check ``fn(x, y)`` -> ``(a, b)``: the line y = a + b x of eqs. 4.5-4.6."""
    rng = np.random.default_rng(20264)
    cases = [
        (np.array([-1.3, -0.1, 0.2, 1.3]), np.array([0.103, 1.099, 0.808, 1.897])),
        (np.linspace(2.0, 7.0, 12), None),
        (rng.uniform(-5.0, 9.0, 40), None),
    ]
    for k, (x, y) in enumerate(cases):
        if y is None:
            y = 1.5 - 0.7 * x + rng.normal(0.0, 0.2, x.size)
        want = lsq.fit_line(x, y)
        got = as_numbers(call(fn, "line_by_normal_equations", x.copy(), y.copy(), forbidden=_NO_FITTER),
                         "line_by_normal_equations", ("a", "b"))
        if np.allclose(got, [want.slope, want.intercept], rtol=1e-9, atol=1e-12):
            raise ExerciseCheckError("you returned (b, a); the exercise asks for (a, b): intercept first, then slope.")
        if np.isclose(got[1], want.slope, rtol=1e-9, atol=1e-12) and np.isclose(
                got[0], y.mean() + want.slope * x.mean(), rtol=1e-9, atol=1e-12) and abs(x.mean()) > 1e-9:
            raise ExerciseCheckError(
                "the slope is right but the intercept has the wrong sign of its slope term: the sign printed in the"
                " thesis's eq. 4.6.",
                "Divide eq. 4.4a, sum y = n a + b sum x, by n and solve for a.")
        if not np.isclose(got[1], want.slope, rtol=1e-9, atol=1e-12):
            sign = " (its sign is wrong)" if np.isclose(got[1], -want.slope, rtol=1e-9) else ""
            raise ExerciseCheckError(
                f"the slope is wrong for data set {k + 1}{sign}.",
                "Eliminate a between the two normal equations (eq. 4.4) and solve for b.",
                "Eq. 4.5: b = (n sum xy - sum x sum y) / (n sum x^2 - (sum x)^2).")
        if not np.isclose(got[0], want.intercept, rtol=1e-9, atol=1e-12):
            raise ExerciseCheckError(f"the slope is right but the intercept is wrong for data set {k + 1}.",
                                     "With b known, eq. 4.4a gives a from the means of x and y.")
    return ("line_by_normal_equations: correct on three data sets,\n"
            "including the four points of Fig. 4.1.")


def _geometry(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    u = np.linspace(10.0, 130.0, n)
    M = field.dipole_field(u)                                   # G, orbit frame
    angles = rng.normal(0.0, 0.3, size=(n, 3))                  # large angles: A and A^T differ clearly
    return lsq.euler_321_dcm(*angles.T), M


@exercise_check
def check_bias_by_residual_mean(fn: Callable[..., Any]) -> str:
    """Check ``fn(measured, dcm, reference)`` -> (3,): eq. 5.4 with A mapping orbit to body."""
    rng = np.random.default_rng(20265)
    A, M = _geometry(rng, 200)
    bias = np.array([0.0227, 0.0065, 0.0016])
    body = np.einsum("kij,kj->ki", A, M)
    measured = body + bias + rng.normal(0.0, 0.01, size=body.shape)
    want = lsq.estimate_bias(measured, A, M).bias
    got = as_array(call(fn, "bias_by_residual_mean", measured.copy(), A.copy(), M.copy()), "bias_by_residual_mean", (3,))
    transposed = (measured - np.einsum("kji,kj->ki", A, M)).mean(axis=0)
    if np.allclose(got, transposed, atol=1e-12):
        raise ExerciseCheckError("you rotated with the transpose of each A_k: the rotation goes the wrong way.",
                                 "A maps the orbit frame to the body frame, so the predicted body field is A_k M_k;"
                                 " with np.einsum, contract the last index of dcm with the reference.")
    if np.allclose(got, measured.mean(axis=0) - M.mean(axis=0), atol=1e-12):
        raise ExerciseCheckError("you subtracted the orbit-frame reference without rotating it into the body frame.")
    if np.allclose(got, (measured - body).sum(axis=0), atol=1e-12):
        raise ExerciseCheckError("you returned the sum of the residuals; eq. 5.4 divides by n.")
    if not np.allclose(got, want, atol=1e-12):
        raise ExerciseCheckError(f"the estimate is off by up to {np.abs(got - want).max():.3g} G.",
                                 "Predict each body-frame reading from the reference and its attitude, and average"
                                 " what the measurement adds to it.", "b = mean over k of (m_k - A_k M_k).")
    return "bias_by_residual_mean: correct (eq. 5.4 with 200 rotated samples)."


@exercise_check
def check_weakest_bias_direction(fn: Callable[..., Any]) -> str:
    """Check ``fn(field_body)`` -> unit (3,): the least observable bias direction without attitude."""
    rng = np.random.default_rng(20266)
    cases = []
    ang = np.linspace(0.0, 2 * np.pi, 300)
    planar = np.column_stack([np.cos(ang), 0.02 * rng.normal(size=ang.size), 2 * np.sin(ang)]) * 30000.0
    cases.append(("a field that sweeps the x-z plane", planar, np.array([0.0, 1.0, 0.0])))
    tilt = lsq.euler_321_dcm(0.4, -0.3, 1.1)
    cases.append(("the same field seen by a tilted body", planar @ tilt.T, tilt @ np.array([0.0, 1.0, 0.0])))
    # A cone whose magnitude is largest where the direction leans along x: weighting by |B|^2 (the
    # raw vectors) makes y look weakest, the directions alone make x weakest.
    cone = np.column_stack([0.2 * np.cos(ang), 0.3 * np.sin(ang), np.ones_like(ang)]) * (
        1 + 2 * np.cos(ang) ** 2)[:, None] * 20000.0
    for label, B, want in cases:
        got = as_array(call(fn, "weakest_bias_direction", B.copy()), "weakest_bias_direction", (3,))
        norm = np.linalg.norm(got)
        if not np.isclose(norm, 1.0, atol=1e-6):
            raise ExerciseCheckError(f"return a unit vector; |result| = {norm:.4g} for {label}.")
        if abs(abs(got @ want) - 1.0) > 1e-3:
            u = B / np.linalg.norm(B, axis=1, keepdims=True)
            strongest = abs(abs(got @ np.linalg.eigh(u.T @ u)[1][:, -1]) - 1.0) < 1e-3
            raise ExerciseCheckError(
                f"for {label} that is not the weakest direction"
                + (": it is the strongest (the largest eigenvalue's)." if strongest else "."),
                "The information about the bias along a unit vector v grows with sum_k (u_k . v)^2, u_k the field's"
                " directions: find the v that makes it smallest.",
                "Take the eigenvector of the smallest eigenvalue of sum_k u_k u_k^T, u_k = B_k/|B_k|"
                " (np.linalg.eigh sorts eigenvalues in ascending order).")
    got = as_array(call(fn, "weakest_bias_direction", cone.copy()), "weakest_bias_direction", (3,))
    F = lsq.fisher_information_bias(1.0, field_body=cone)
    want = lsq.weak_direction(F).direction
    if abs(abs(got @ want) - 1.0) > 1e-3:
        unnormalised = np.linalg.eigh(cone.T @ cone)[1][:, 0]
        hint = (" You used the raw vectors B_k; only their directions carry information without attitude:"
                " normalise each B_k first.") if abs(abs(got @ unnormalised) - 1.0) < 1e-3 else ""
        raise ExerciseCheckError(f"for a field of varying magnitude that is not the weakest direction.{hint}",
                                 "Only the field's directions carry information without attitude.")
    return ("weakest_bias_direction: correct on a planar sweep, a tilted body\n"
            "and a cone of varying magnitude.")


def _slope_without_n(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """The slope with the sums' factors n dropped, and no intercept."""
    n = x.size
    return 0.0, (np.sum(x * y) - np.sum(x) * np.sum(y)) / (n * np.sum(x * x))


def _unit_rows(B: Any) -> np.ndarray:
    B = np.asarray(B)
    return B / np.linalg.norm(B, axis=1, keepdims=True)


def _design(x: np.ndarray) -> np.ndarray:
    return np.column_stack([np.ones_like(x), x])


# Plausible wrong answers, each with what its check must say (the tests run every one).
MISTAKES = (
    Mistake("check_line_by_normal_equations", "sign printed",
            derive=lambda right: lambda x, y: (np.mean(y) + right(x, y)[1] * np.mean(x), right(x, y)[1])),
    Mistake("check_line_by_normal_equations", r"\(b, a\)", derive=lambda right: lambda x, y: tuple(right(x, y))[::-1]),
    Mistake("check_line_by_normal_equations", "slope",
            lambda x, y: (0.0, (np.sum(x * y) - np.sum(x) * np.sum(y)) / (np.sum(x * x) - np.sum(x) ** 2))),
    Mistake("check_line_by_normal_equations", "slope", _slope_without_n, hint_says="n sum xy"),
    Mistake("check_line_by_normal_equations", "intercept", derive=lambda right: lambda x, y: (right(x, y)[0] + 0.1, right(x, y)[1])),
    Mistake("check_line_by_normal_equations", "forget the `return`", lambda x, y: None),
    Mistake("check_line_by_normal_equations", r"slope is wrong for data set 1 \(its sign is wrong\)",
            derive=lambda right: lambda x, y: (right(x, y)[0], -right(x, y)[1])),
    Mistake("check_line_by_normal_equations", r"2 numbers \(a, b\)", lambda x, y: [1.0, 2.0, 3.0]),
    Mistake("check_line_by_normal_equations", "calls magcal_lite.lsq.fit_line, which this exercise rules out",
            lambda x, y: tuple(lsq.fit_line(x, y))),
    Mistake("check_line_by_normal_equations", "calls np.polyfit, which this exercise rules out",
            lambda x, y: tuple(np.polyfit(x, y, 1)[::-1])),
    Mistake("check_line_by_normal_equations", "calls np.linalg.lstsq, which this exercise rules out",
            lambda x, y: tuple(np.linalg.lstsq(_design(x), y, rcond=None)[0])),
    Mistake("check_line_by_normal_equations", "calls np.linalg.pinv, which this exercise rules out",
            lambda x, y: tuple(np.linalg.pinv(_design(x)) @ y)),
    Mistake("check_line_by_normal_equations", "calls scipy.linalg.lstsq, which this exercise rules out",
            lambda x, y: tuple(scipy.linalg.lstsq(_design(x), y)[0])),
    Mistake("check_line_by_normal_equations", "calls scipy.stats.linregress, which this exercise rules out",
            lambda x, y: (lambda fit: (fit.intercept, fit.slope))(scipy.stats.linregress(x, y))),
    Mistake("check_bias_by_residual_mean", r"returned a list; it must return a NumPy array of shape \(3,\)",
            derive=lambda right: lambda m, A, M: list(right(m, A, M))),
    Mistake("check_bias_by_residual_mean", "transpose of each A_k",
            lambda m, A, M: (np.asarray(m) - np.einsum("kji,kj->ki", A, M)).mean(axis=0)),
    Mistake("check_bias_by_residual_mean", "without rotating", lambda m, A, M: (np.asarray(m) - M).mean(axis=0)),
    Mistake("check_bias_by_residual_mean", "divides by n",
            lambda m, A, M: (np.asarray(m) - np.einsum("kij,kj->ki", A, M)).sum(axis=0)),
    Mistake("check_bias_by_residual_mean", "off by up to", lambda m, A, M: np.zeros(3)),
    Mistake("check_bias_by_residual_mean", "shape", lambda m, A, M: np.zeros(4)),
    Mistake("check_weakest_bias_direction", "normalise", lambda B: np.linalg.eigh(np.asarray(B).T @ B)[1][:, 0]),
    Mistake("check_weakest_bias_direction", "unit vector", derive=lambda right: lambda B: 2 * right(B)),
    Mistake("check_weakest_bias_direction", "it is the strongest",
            lambda B: np.linalg.eigh(_unit_rows(B).T @ _unit_rows(B))[1][:, -1]),
    Mistake("check_weakest_bias_direction", "tilted body", lambda B: np.array([0.0, 1.0, 0.0])),
)

# Answers other than the book's that the checks must accept.
ACCEPTED = (
    Accepted("check_weakest_bias_direction", lambda right: lambda B: -right(B), why="a direction's sign is free"),
)
