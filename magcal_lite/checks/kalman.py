"""Checks for the workbook of the chapter "The Kalman filter" (``book/kalman.md``)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from magcal_lite.checks._common import ExerciseCheckError, Mistake, as_number, as_numbers, call, exercise_check
from magcal_lite.kalman import nis_bounds

__all__ = ["check_scalar_kalman_step", "check_steady_state_gain", "check_r_verdict"]


def _reference_step(x: float, p: float, z: float, q: float, r: float) -> tuple[float, float]:
    p_prior = p + q
    k = p_prior / (p_prior + r)
    return x + k * (z - x), (1 - k) * p_prior


@exercise_check
def check_scalar_kalman_step(fn: Callable[..., Any]) -> str:
    """Check ``fn(x, p, z, q, r) -> (x_new, p_new)``: one predict/update of a scalar random walk."""
    cases = [(0.0, 4.0, 2.0, 1.0, 1.0), (1.5, 0.2, -0.4, 0.05, 2.0), (-3.0, 10.0, 7.0, 0.0, 0.5), (2.0, 1.0, 2.0, 3.0, 1e-6)]
    for x, p, z, q, r in cases:
        got = as_numbers(call(fn, "scalar_kalman_step", x, p, z, q, r), "scalar_kalman_step", ("x_new", "p_new"))
        want = np.array(_reference_step(x, p, z, q, r))
        if np.allclose(got, want, rtol=1e-9, atol=1e-12):
            continue
        no_q = np.array(_reference_step(x, p, z, 0.0, r))
        if q > 0 and np.allclose(got, no_q, rtol=1e-9):
            raise ExerciseCheckError("the prediction did not add the process noise q.",
                                     "A random walk's uncertainty grows by q in the prediction, before the update.")
        k_wrong = r / (p + q + r)
        if np.isclose(got[0], x + k_wrong * (z - x), rtol=1e-9):
            raise ExerciseCheckError(
                "your gain weighs the measurement the wrong way round: with it, a precise z (small r) is trusted less.",
                "The gain is the share of the total variance that the prediction carries.")
        k_upd_first = p / (p + r)
        if np.allclose(got, [x + k_upd_first * (z - x), (1 - k_upd_first) * p + q], rtol=1e-9):
            raise ExerciseCheckError("you updated before predicting: the step is predict, then update with z.")
        part = "estimate" if not np.isclose(got[0], want[0], rtol=1e-9, atol=1e-12) else "variance"
        raise ExerciseCheckError(
            f"the new {part} is wrong for x={x}, p={p}, z={z}, q={q}, r={r}.",
            "Predict: the estimate stays, the variance grows by q. Update: move the estimate toward z by the gain,"
            " and shrink the variance by the same share.",
            "p- = p + q, K = p-/(p- + r), x_new = x + K (z - x), p_new = (1 - K) p-.")
    return "scalar_kalman_step: correct."


def _reference_gain(q: float, r: float) -> float:
    p_prior = (q + np.sqrt(q * q + 4 * q * r)) / 2
    return p_prior / (p_prior + r)


@exercise_check
def check_steady_state_gain(fn: Callable[..., Any]) -> str:
    """Check ``fn(q, r)``: the steady-state gain of a scalar random walk measured directly."""
    for q, r in [(1.0, 1.0), (0.01, 4.0), (25.0, 0.5), (1e-6, 1.0)]:
        got = as_number(call(fn, "steady_state_gain", q, r), "steady_state_gain")
        want = _reference_gain(q, r)
        if np.isclose(got, want, rtol=1e-8):
            continue
        p_prior = want * r / (1 - want)
        if np.isclose(got, p_prior, rtol=1e-8) or np.isclose(got, (1 - want) * p_prior, rtol=1e-8):
            raise ExerciseCheckError(
                f"for q={q}, r={r} you returned a steady-state covariance, not the gain.",
                "The gain follows from the steady-state prior variance as in any update.")
        bad_root = (q - np.sqrt(q * q + 4 * q * r)) / 2
        if np.isclose(got, bad_root / (bad_root + r), rtol=1e-8):
            raise ExerciseCheckError(
                "you took the negative root of the quadratic for P-; a covariance is positive.")
        raise ExerciseCheckError(
            f"for q={q}, r={r} that is not the steady-state gain" + (" (a gain lies between 0 and 1)."
                                                                    if not 0 <= got <= 1 else "."),
            "Write the fixed point p- = (1 - K) p- + q with K = p-/(p- + r): a quadratic in p-.",
            "p-^2 - q p- - q r = 0; take its positive root, then K = p-/(p- + r).")
    return "steady_state_gain: correct."


def _verdict(values: np.ndarray, m: int) -> str:
    bounds = nis_bounds(m, values.size)
    mean = values.mean()
    return "R too small" if mean > bounds.upper else "R too large" if mean < bounds.lower else "consistent"


def _nis_cases() -> list[tuple[np.ndarray, int, str]]:
    rng = np.random.default_rng(20265)
    cases = []
    for m, steps, scale in [(3, 1000, 0.88), (3, 1000, 1.0), (3, 1000, 1.12), (1, 400, 2.0), (2, 600, 0.5),
                            (2, 600, 1.0)]:
        values = scale * rng.chisquare(m, size=steps)
        values[steps // 3: steps // 3 + steps // 5] = np.nan     # a telemetry gap: no innovation
        cases.append((values, m, _verdict(values[np.isfinite(values)], m)))
    return cases


@exercise_check
def check_r_verdict(fn: Callable[..., Any]) -> str:
    """Check ``fn(nis_values, n_meas)``: "R too small", "R too large" or "consistent" from a NIS series."""
    cases = _nis_cases()
    verdicts = {want for _, _, want in cases}
    assert verdicts == {"R too small", "R too large", "consistent"}, verdicts   # the check can tell all three
    for values, m, want in cases:
        got = call(fn, "r_verdict", values.copy(), m)
        if got is None:
            raise ExerciseCheckError("r_verdict returned None: did you forget the `return`?")
        if got not in {"R too small", "R too large", "consistent"}:
            raise ExerciseCheckError(f"r_verdict must return 'R too small', 'R too large' or 'consistent'; got {got!r}")
        if got == want:
            continue
        mean = np.nanmean(values)
        swapped = {got, want} == {"R too small", "R too large"}
        if got == _verdict(np.nan_to_num(values), m) and not swapped:
            raise ExerciseCheckError(
                "you counted the gap's NaN as zeros (or as values): skip the NaN of the gap, averaging and"
                " counting only the finite NIS values.")
        if swapped:
            raise ExerciseCheckError(
                "the verdicts are swapped: a NIS above its bound means the innovations are larger than the"
                " filter's S expects, so the assumed R is too small.")
        if got == "consistent":
            raise ExerciseCheckError(
                f"a series of {np.isfinite(values).sum()} NIS values (m={m}) averaging {mean:.3f} is outside the"
                " 95 % bounds of the *time average*: use nis_bounds(m, number of values), not the bounds of one"
                " value, and skip the NaN of the gap (np.nanmean, and count only finite values).")
        raise ExerciseCheckError(
            f"you returned {got!r} for a series of finite values averaging {mean:.3f} with m={m}; that is not the"
            " verdict its bounds give.",
            "Compare the mean of the finite values with nis_bounds(m, number of finite values).")
    return "r_verdict: correct."


def _mean_verdict(values: Any, m: int, count: int | None) -> str:
    """A verdict from ``np.mean`` of ``values`` and the bounds of ``count`` values (all of them if None)."""
    values = np.asarray(values)
    bounds = nis_bounds(m, values.size if count is None else count)
    mean = np.mean(values)
    return "R too small" if mean > bounds.upper else "R too large" if mean < bounds.lower else "consistent"


_SWAP = {"R too small": "R too large", "R too large": "R too small"}

# Plausible wrong answers, each with what its check must say (the tests run every one).
MISTAKES = (
    Mistake("check_scalar_kalman_step", "process noise", derive=lambda right: lambda x, p, z, q, r: right(x, p, z, 0.0, r)),
    Mistake("check_scalar_kalman_step", "the wrong way round", lambda x, p, z, q, r: (x + r / (p + q + r) * (z - x), p)),
    Mistake("check_scalar_kalman_step", "updated before predicting",
            lambda x, p, z, q, r: (x + p / (p + r) * (z - x), (1 - p / (p + r)) * p + q)),
    Mistake("check_scalar_kalman_step", "the new estimate is wrong for x=", lambda x, p, z, q, r: (z, p),
            hint_says="K = p-/(p- + r)"),
    Mistake("check_scalar_kalman_step", "forget the `return`", lambda x, p, z, q, r: None),
    Mistake("check_scalar_kalman_step", r"must return 2 numbers \(x_new, p_new\)", lambda x, p, z, q, r: x),
    Mistake("check_steady_state_gain", "covariance", lambda q, r: (q + np.sqrt(q * q + 4 * q * r)) / 2),
    Mistake("check_steady_state_gain", "negative root",
            lambda q, r: (lambda p: p / (p + r))((q - np.sqrt(q * q + 4 * q * r)) / 2)),
    Mistake("check_steady_state_gain", "not the steady-state gain", lambda q, r: q / (q + r), hint_says="positive root"),
    Mistake("check_steady_state_gain", "returned a list; it must return one number", lambda q, r: [1.0, 2.0]),
    Mistake("check_r_verdict", "swapped", derive=lambda right: lambda v, m: _SWAP.get(right(v, m), "consistent")),
    Mistake("check_r_verdict", "time average",
            lambda v, m: _mean_verdict(np.asarray(v)[np.isfinite(v)], m, count=1)),
    Mistake("check_r_verdict", "counted the gap's NaN as zeros", derive=lambda right: lambda v, m: right(np.nan_to_num(v), m)),
    # np.mean over a series with a gap is NaN: every comparison fails and "consistent" comes back
    Mistake("check_r_verdict", "skip the NaN", lambda v, m: _mean_verdict(v, m, count=None)),
    Mistake("check_r_verdict", "must return", lambda v, m: "ok"),
    Mistake("check_r_verdict", "forget the `return`", lambda v, m: None),
    Mistake("check_r_verdict", "ZeroDivisionError", lambda v, m: 1 / 0),
)
