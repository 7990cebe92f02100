"""Checks for the workbook of the chapter "The comparison, rerun" (``book/comparison.md``)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.stats

from magcal_lite import comparison
from magcal_lite.checks._common import ExerciseCheckError, Forbidden, Mistake, as_array, call, exercise_check

__all__ = ["check_paired_z", "check_noise_rerun"]

_NO_PAIRED = Forbidden((comparison, "paired_difference", "magcal_lite.comparison.paired_difference"),
                       (scipy.stats, "ttest_rel", "scipy.stats.ttest_rel"),
                       (scipy.stats, "ttest_1samp", "scipy.stats.ttest_1samp"),
                       why="The exercise is to build the paired test from the per-trial differences.")


@exercise_check
def check_paired_z(fn: Callable[..., Any]) -> str:
    """Check ``fn(a, b, true_bias)``: the paired z-score per axis of mean(e_a^2 - e_b^2), shape (3,)."""
    rng = np.random.default_rng(20271)
    true = np.array([0.02, 0.006, 0.0015])
    common = rng.normal(0.0, 0.002, (400, 3))                  # the shared noise of both methods
    a = true + common + rng.normal(0.0, 0.0004, (400, 3))
    b = true + common + rng.normal(0.0, 0.0007, (400, 3)) + [0.0, 0.0004, 0.0]
    want = comparison.paired_difference(a, b, true).z
    got = as_array(call(fn, "paired_z", a.copy(), b.copy(), true.copy(), forbidden=_NO_PAIRED), "paired_z", (3,))
    if np.allclose(got, want, rtol=1e-6):
        return "paired_z: correct; the paired test sees what an unpaired one would miss."
    if np.allclose(got, -want, rtol=1e-6):
        raise ExerciseCheckError("the sign is reversed: negative must mean that a is the more accurate.")
    da, db = (a - true) ** 2, (b - true) ** 2
    unpaired = (da.mean(0) - db.mean(0)) / np.sqrt(da.var(0, ddof=1) / 400 + db.var(0, ddof=1) / 400)
    if np.allclose(got, unpaired, rtol=1e-6):
        raise ExerciseCheckError(
            "you used the unpaired standard error, from the two methods' variances apart; with common random numbers"
            " the trials pair up.",
            "Take the standard error of the per-trial differences of the squared errors.")
    plain = (a - b).mean(0) / ((a - b).std(0, ddof=1) / np.sqrt(400))
    if np.allclose(got, plain, rtol=1e-6):
        raise ExerciseCheckError(
            "you compared the estimates a - b, which tests whether the methods agree on average, not which is"
            " more accurate.", "Compare the squared errors of the two methods, trial by trial.")
    ratio = got / want
    scale = (f" (off by a constant factor {ratio[0]:.4g} on every axis: check the standard error's sqrt(N) and ddof)"
             if np.allclose(ratio, ratio[0], rtol=1e-6) else "")
    raise ExerciseCheckError(
        f"the z-scores are wrong{scale}.",
        "z = mean(d) / standard error of mean(d), with d the per-trial difference of the squared errors.",
        "z = mean(d) / (sd(d, ddof=1) / sqrt(N)), d = (a - true)^2 - (b - true)^2 per trial and axis.")


@exercise_check
def check_noise_rerun(fn: Callable[..., Any]) -> str:
    """Check ``fn(sigma_m, n_trials, rng)``: GYRO+LS's RMS bias error over the CRLB sd per axis, (3,).

    At 0.05 G the ratio must be about 1 (the attitude noise, 0.0289 deg, adds nothing); at 1e-4 G
    (10 nT) the attitude noise dominates and the ratio must be well above 1.
    """
    quiet = 1e-4
    results = {}
    for sigma in (0.05, quiet):
        got = as_array(call(fn, "rmse_over_crlb", sigma, 300, np.random.default_rng(20272)), "rmse_over_crlb", (3,))
        results[sigma] = got
    if np.all(results[0.05] < 0.05):
        raise ExerciseCheckError("the values are tiny, like an RMS error in gauss: divide by the CRLB sd, sigma_m / sqrt(n).")
    if np.allclose(results[quiet], results[0.05], rtol=1e-9):
        raise ExerciseCheckError(
            "the result does not change with sigma_m: pass it to EstimationSetup(magnetometer_std_G=...), and feed"
            " eq. 5.4 the measured angles (GYRO+LS), not the true ones, whose error only scales with sigma_m."
        )
    if np.all(np.abs(results[0.05] - 1) < 0.15) and np.all(results[quiet] < 0.6):
        raise ExerciseCheckError(
            f"at {quiet} G the ratio is far below 1, which no unbiased estimator can reach: the bound must use the"
            " same sigma_m as the run (comparison.crlb_sd(setup))."
        )
    if not np.all(np.abs(results[0.05] - 1) < 0.15):
        raise ExerciseCheckError(
            f"at sigma_m = 0.05 G the ratio should be close to 1 (attitude noise adds little); got {np.round(results[0.05], 3)}."
        )
    if not np.all((results[quiet] > 1.3) & (results[quiet] < 3.0)):
        raise ExerciseCheckError(
            f"at sigma_m = {quiet} G the attitude noise should dominate (ratio about 1.5 to 2); got"
            f" {np.round(results[quiet], 3)}. Did you use the measured angles (GYRO+LS) rather than the true ones?"
        )
    again = as_array(call(fn, "rmse_over_crlb", 0.05, 300, np.random.default_rng(20273)), "rmse_over_crlb", (3,))
    if np.allclose(again, results[0.05], rtol=1e-12, atol=0.0):
        raise ExerciseCheckError(
            "another random generator gave the very same ratios: simulate the trials with the rng passed in"
            " (comparison.simulate_estimation(setup, n_trials, rng)), not with numbers of your own.")
    return (f"rmse_over_crlb: correct (about {results[0.05].mean():.2f} at 0.05 G and {results[quiet].mean():.2f}"
            f" at {quiet} G).")


def _rmse_ratio(sigma_m: float, n_trials: int, rng: np.random.Generator, *, attitude: str = "GYRO+LS",
                bound_sigma: float | None = None, ratio: bool = True) -> np.ndarray:
    """RMSE over the bound with one slip at a time: the attitude fed in, the bound's sigma_m, no division."""
    setup = comparison.EstimationSetup(magnetometer_std_G=sigma_m)
    data = comparison.simulate_estimation(setup, n_trials, rng)
    est = comparison.ls_bias(data, comparison.method_attitudes(data, attitude))
    rmse = np.sqrt(np.mean((est - np.array(setup.true_bias_G)) ** 2, axis=0))
    if not ratio:
        return rmse
    sig = sigma_m if bound_sigma is None else bound_sigma
    return rmse / comparison.crlb_sd(comparison.EstimationSetup(magnetometer_std_G=sig))


def _unpaired_z(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    ea, eb = (a - t) ** 2, (b - t) ** 2
    return (ea.mean(0) - eb.mean(0)) / np.sqrt(ea.var(0, ddof=1) / len(a) + eb.var(0, ddof=1) / len(a))


# Plausible wrong answers, each with what its check must say (the tests run every one).
MISTAKES = (
    Mistake("check_paired_z", "sign is reversed", derive=lambda right: lambda a, b, t: -right(a, b, t)),
    Mistake("check_paired_z", "unpaired", _unpaired_z),
    Mistake("check_paired_z", "compared the estimates a - b",
            lambda a, b, t: (a - b).mean(0) / ((a - b).std(0, ddof=1) / np.sqrt(len(a)))),
    Mistake("check_paired_z", "shape", derive=lambda right: lambda a, b, t: right(a, b, t)[:2]),
    Mistake("check_paired_z", "constant factor 2 on every axis", derive=lambda right: lambda a, b, t: 2 * right(a, b, t)),
    Mistake("check_paired_z", "the z-scores are wrong", lambda a, b, t: np.ones(3), hint_says="sd(d, ddof=1)"),
    Mistake("check_paired_z", "calls magcal_lite.comparison.paired_difference, which this exercise rules out",
            lambda a, b, t: comparison.paired_difference(a, b, t).z),
    Mistake("check_paired_z", "calls scipy.stats.ttest_rel, which this exercise rules out",
            lambda a, b, t: scipy.stats.ttest_rel((a - t) ** 2, (b - t) ** 2).statistic),
    Mistake("check_noise_rerun", "divide by the CRLB", lambda s, n, rng: _rmse_ratio(s, n, rng, ratio=False)),
    Mistake("check_noise_rerun", "does not change with sigma_m", lambda s, n, rng: _rmse_ratio(0.05, n, rng)),
    Mistake("check_noise_rerun", "same sigma_m", lambda s, n, rng: _rmse_ratio(s, n, rng, bound_sigma=0.05)),
    Mistake("check_noise_rerun", "measured angles", lambda s, n, rng: _rmse_ratio(s, n, rng, attitude="truth")),
    Mistake("check_noise_rerun", "forget the `return`", lambda s, n, rng: None),
    Mistake("check_noise_rerun", "another random generator gave the very same ratios",
            lambda s, n, rng: np.ones(3) if s == 0.05 else np.full(3, 1.7)),
)
