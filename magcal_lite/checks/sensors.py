"""Checks for the workbook of the chapter "Spacecraft magnetometers and their errors"."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from magcal_lite.checks._common import ExerciseCheckError, Forbidden, Mistake, as_array, as_arrays, call, exercise_check
from magcal_lite import sensors

__all__ = ["check_undo_bias_and_scale", "check_minmax_bias", "check_fit_twelve_parameters"]

_NO_CORRECT = Forbidden((sensors, "correct", "magcal_lite.sensors.correct"),
                        why="The exercise is to invert the model m = s*B + b by hand.")


@exercise_check
def check_undo_bias_and_scale(fn: Callable[..., Any]) -> str:
    """Check ``fn(measured, bias, scale)``: removes a bias, then divides by the scale factors."""
    rng = np.random.default_rng(20261)
    # two sensors, so that an answer with the first one's numbers written in fails on the second
    for k, model in enumerate((sensors.SensorModel(bias=[0.3, -0.2, 0.1], scale=[0.9, 1.1, 1.05]),
                               sensors.SensorModel(bias=[-0.07, 0.15, 0.4], scale=[1.2, 0.8, 0.97]))):
        true = rng.normal(size=(50, 3))
        measured = sensors.measure(true, model)
        got = as_array(call(fn, "undo_bias_and_scale", measured, model.bias, model.scale, forbidden=_NO_CORRECT),
                       "undo_bias_and_scale", true.shape)
        if np.allclose(got, measured / model.scale - model.bias, atol=1e-9):
            raise ExerciseCheckError(
                "the order of the two steps is reversed: you divided by the scale factors before removing the bias.",
                "In m = s*B + b the scale acts first and the bias is added last, so undoing it takes them off in the"
                " opposite order: the bias comes off first.")
        if np.allclose(got, (measured - model.bias) * model.scale, atol=1e-9):
            raise ExerciseCheckError("you multiplied by the scale factors where undoing them divides.",
                                     "m = s*B + b multiplies B by s; the inverse divides (m - b) by s.")
        err = np.abs(got - true).max()
        if err > 1e-9:
            which = (" for a second sensor: use the bias and scale passed in, not numbers of your own" if k else "")
            raise ExerciseCheckError(f"the corrected field is off the true one by up to {err:.3g}{which}.",
                                     "Solve m = s*B + b for B, axis by axis: the bias and the scale are (3,) arrays that"
                                     " broadcast over the rows of m.", "B = (m - b)/s.")
    return "undo_bias_and_scale: correct."


@exercise_check
def check_minmax_bias(fn: Callable[..., Any]) -> str:
    """Check ``fn(measured)``: the hard-iron bias as the mid-range (max + min)/2 of each axis."""
    rng = np.random.default_rng(20262)
    directions = sensors.sphere_directions(4000, rng)
    # two sensors, so that a bias written into the answer fails on the second
    for k, model in enumerate((sensors.SensorModel(bias=[0.12, -0.05, 0.02], scale=[0.95, 1.04, 1.01]),
                               sensors.SensorModel(bias=[-0.04, 0.09, -0.11], scale=[1.03, 0.97, 0.99]))):
        measured = sensors.measure(directions, model)
        got = as_array(call(fn, "minmax_bias", measured), "minmax_bias", (3,))
        if np.allclose(got, measured.mean(axis=0), atol=1e-12):
            raise ExerciseCheckError(
                "you returned the mean of the samples. That is the bias only when the directions are"
                " spread evenly; the exercise asks for the mid-range of each axis.",
                "The mid-range is the midpoint of the largest and the smallest reading of the axis.")
        err = np.abs(got - model.bias).max()
        if err > 5e-3:
            raise ExerciseCheckError(
                f"the estimate is off the true bias by up to {err:.3g} (the bias itself is {np.abs(model.bias).max():.3g} at"
                " most)" + (" for a second sensor: compute it from the readings passed in." if k else "."),
                "Take the extremes over the samples (axis 0), separately for each sensor axis.",
                "(max + min)/2 of each column.")
    return f"minmax_bias: correct (error {err:.1e} for a bias of {np.linalg.norm(model.bias):.3f})."


@exercise_check
def check_fit_twelve_parameters(fn: Callable[..., Any]) -> str:
    """Check ``fn(measured, true)`` -> ``(T, b)``: the 12 parameters of m = T B + b by least squares.

    ``measured`` and ``true`` are (n, 3) readings and the true field at the same instants (an
    attitude reference). The check uses a sensor with every error of the chapter, noise-free
    and then noisy, and compares T (3, 3) and b (3,) with the truth.
    """
    rng = np.random.default_rng(20264)
    model = sensors.SensorModel(bias=[0.08, -0.05, 0.03], scale=[1.06, 0.93, 1.02], misalignment_rad=[0.02, -0.015, 0.01],
                                soft_iron=[[1.0, 0.04, -0.02], [0.04, 0.97, 0.03], [-0.02, 0.03, 1.01]])
    true = 0.45 * sensors.sphere_directions(400, rng)
    measured = sensors.measure(true, model)
    t_got, b_got = as_arrays(call(fn, "fit_twelve_parameters", measured, true), "fit_twelve_parameters",
                             {"T": (3, 3), "b": (3,)})
    if np.allclose(t_got, model.matrix.T, atol=1e-6) and not np.allclose(t_got, model.matrix, atol=1e-6):
        raise ExerciseCheckError("T is transposed.",
                                 "With the readings as rows, m_k^T = B_k^T T^T + b^T: the solution of the row-wise"
                                 " system holds T^T, not T.")
    inverse = np.linalg.inv(model.matrix)
    if np.allclose(t_got, inverse, atol=1e-6):
        raise ExerciseCheckError("you returned the inverse map (B from m); the exercise asks for T and b of m = T B + b.")
    no_offset, *_ = np.linalg.lstsq(true, measured, rcond=None)
    if np.allclose(t_got, no_offset.T, atol=1e-9) and np.allclose(b_got, 0.0):
        raise ExerciseCheckError("the fit has no intercept: b is not estimated.",
                                 "Add a column of ones to the design, so that b is fitted with T.")
    err_t, err_b = np.abs(t_got - model.matrix).max(), np.abs(b_got - model.bias).max()
    if err_t > 1e-9 or err_b > 1e-9:
        raise ExerciseCheckError(f"without noise the fit must be exact; T is off by {err_t:.2g}, b by {err_b:.2g}.",
                                 "Stack [B_k^T, 1] as the rows of the design and solve for all 12 parameters at once.")
    noisy = sensors.measure(true, sensors.SensorModel(bias=model.bias, scale=model.scale, misalignment_rad=model.misalignment_rad,
                                                      soft_iron=model.soft_iron, noise_std=0.002), rng)
    t_n, b_n = as_arrays(call(fn, "fit_twelve_parameters", noisy, true), "fit_twelve_parameters", {"T": (3, 3), "b": (3,)})
    if np.abs(t_n - model.matrix).max() > 0.005 or np.abs(b_n - model.bias).max() > 0.001:
        raise ExerciseCheckError("exact without noise, but far off with noise of 0.002.",
                                 "Use every sample, by least squares, not just enough of them to solve exactly.")
    recovered = np.linalg.solve(t_got, (measured - b_got).T).T
    return f"fit_twelve_parameters: correct (the inverse returns the true field to {np.abs(recovered - true).max():.1e})."


# Plausible wrong answers, each with what its check must say (the tests run every one).
MISTAKES = (
    Mistake("check_undo_bias_and_scale", "order of the two steps is reversed", lambda m, b, s: np.asarray(m) / s - b),
    Mistake("check_undo_bias_and_scale", "multiplied", lambda m, b, s: (np.asarray(m) - b) * s),
    Mistake("check_undo_bias_and_scale", "forget the `return`", lambda m, b, s: None),
    Mistake("check_undo_bias_and_scale", "shape", lambda m, b, s: np.asarray(m)[:, :2]),
    Mistake("check_undo_bias_and_scale", "off the true one", lambda m, b, s: np.asarray(m) - b, hint_says="B = (m - b)/s"),
    Mistake("check_undo_bias_and_scale", "second sensor: use the bias and scale passed in",
            lambda m, b, s: (m - np.array([0.3, -0.2, 0.1])) / np.array([0.9, 1.1, 1.05])),
    Mistake("check_undo_bias_and_scale", "calls magcal_lite.sensors.correct, which this exercise rules out",
            lambda m, b, s: sensors.correct(m, sensors.SensorModel(bias=b, scale=s))),
    Mistake("check_minmax_bias", "mean of the samples", lambda m: np.asarray(m).mean(axis=0)),
    Mistake("check_minmax_bias", "off the true bias", lambda m: np.median(m, axis=0) + 0.1),
    Mistake("check_minmax_bias", "second sensor: compute it from the readings passed in",
            lambda m: np.array([0.12, -0.05, 0.02])),
    Mistake("check_fit_twelve_parameters", "T returned shape", derive=lambda right: lambda m, b: right(m, b)[::-1]),
    Mistake("check_fit_twelve_parameters", "transposed", derive=lambda right: lambda m, b: (right(m, b)[0].T, right(m, b)[1])),
    Mistake("check_fit_twelve_parameters", "inverse map",
            derive=lambda right: lambda m, b: (np.linalg.inv(right(m, b)[0]), right(m, b)[1])),
    Mistake("check_fit_twelve_parameters", "no intercept",
            lambda m, b: (np.linalg.lstsq(b, m, rcond=None)[0].T, np.zeros(3))),
    Mistake("check_fit_twelve_parameters", "exact without noise, but far off",
            derive=lambda right: lambda m, b: right(m[:13], b[:13])),
)
