"""Checks for the workbook of the chapter "Neural networks and the ANN heading calibration"."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from magcal_lite import ann_calibration, heading
from magcal_lite.checks._common import ExerciseCheckError, Mistake, as_array, as_arrays, call, exercise_check

__all__ = ["check_tanh_derivative", "check_tanh_layer_backward", "check_nonlinear_distortion"]


@exercise_check
def check_tanh_derivative(fn: Callable[..., Any]) -> str:
    """Check ``fn(n, alpha)``: the derivative of tanh(alpha n), elementwise."""
    n = np.linspace(-3.0, 3.0, 61)
    for alpha in (1.0, 2.5):
        got = as_array(call(fn, "tanh_derivative", n, alpha), "tanh_derivative", n.shape)
        f = np.tanh(alpha * n)
        want = alpha * (1 - f**2)
        if alpha != 1.0 and np.allclose(got, 1 - f**2, atol=1e-9):
            raise ExerciseCheckError(f"with alpha = {alpha} your derivative misses a factor: the slope of the inner"
                                     " function alpha n.", "Chain rule: d/dn g(alpha n) = alpha g'(alpha n).")
        if np.allclose(got, alpha * (1 - f), atol=1e-9):
            raise ExerciseCheckError("the derivative is not symmetric in n, and tanh' is even: a power is missing.",
                                     "tanh' = 1 - tanh^2.")
        if alpha != 1.0 and np.allclose(got, alpha * (1 - np.tanh(n) ** 2), atol=1e-9):
            raise ExerciseCheckError(f"with alpha = {alpha}, the tanh in your derivative is evaluated at n, not at"
                                     " alpha n.")
        if np.allclose(got, alpha * f * (1 - f), atol=1e-9):
            raise ExerciseCheckError("that is the sigmoid's derivative, not tanh's.", "tanh' = 1 - tanh^2.")
        err = np.abs(got - want).max()
        if err > 1e-9:
            negative = " (it must be positive: tanh rises everywhere)" if np.any(got < 0) else ""
            raise ExerciseCheckError(f"with alpha = {alpha}, off by up to {err:.3g}{negative}.",
                                     "At n = 0 the derivative is alpha; far from 0 it falls to 0.",
                                     "Chain rule with tanh' = 1 - tanh^2.")
    return "tanh_derivative: correct."


def _numeric_grads(phi_in: np.ndarray, w: np.ndarray, b: np.ndarray, alpha: float, g_out: np.ndarray) -> tuple[np.ndarray, ...]:
    """Central differences of L = sum(g_out * tanh(alpha (phi_in @ w + b))) in w, b, phi_in."""

    def lval(p: np.ndarray, ww: np.ndarray, bb: np.ndarray) -> float:
        return float(np.sum(g_out * np.tanh(alpha * (p @ ww + bb))))

    out = []
    for which, arr in (("w", w), ("b", b), ("p", phi_in)):
        g = np.zeros_like(arr)
        h = 1e-6
        for idx in np.ndindex(arr.shape):
            plus, minus = arr.copy(), arr.copy()
            plus[idx] += h
            minus[idx] -= h
            args_p = {"w": (phi_in, plus, b), "b": (phi_in, w, plus), "p": (plus, w, b)}[which]
            args_m = {"w": (phi_in, minus, b), "b": (phi_in, w, minus), "p": (minus, w, b)}[which]
            g[idx] = (lval(*args_p) - lval(*args_m)) / (2 * h)
        out.append(g)
    return tuple(out)


@exercise_check
def check_tanh_layer_backward(fn: Callable[..., Any]) -> str:
    """Check ``fn(phi_in, w, b, alpha, grad_out)`` -> ``(grad_w, grad_b, grad_phi_in)`` for one tanh layer.

    The layer is ``phi_out = tanh(alpha (phi_in @ w + b))``; ``grad_out`` is dL/dphi_out, shape
    (n, n_out); the returned arrays are dL/dw (n_in, n_out), dL/db (n_out,), dL/dphi_in (n, n_in).
    """
    rng = np.random.default_rng(20263)
    phi_in = rng.normal(size=(6, 3))
    w = rng.normal(scale=0.7, size=(3, 4))
    b = rng.normal(scale=0.3, size=4)
    alpha = 1.7
    g_out = rng.normal(size=(6, 4))
    res = call(fn, "tanh_layer_backward", phi_in, w, b, alpha, g_out)
    gw, gb, gp = as_arrays(res, "tanh_layer_backward",
                           {"grad_w": w.shape, "grad_b": b.shape, "grad_phi_in": phi_in.shape})
    nw, nb, np_ = _numeric_grads(phi_in, w, b, alpha, g_out)
    f = np.tanh(alpha * (phi_in @ w + b))
    if np.allclose(gw, phi_in.T @ g_out, atol=1e-6):
        raise ExerciseCheckError("grad_w misses the activation's derivative: the gradient must pass through the tanh.",
                                 "Multiply grad_out by the derivative of the activation first (that product is delta).")
    if np.allclose(gw, phi_in.T @ (g_out * (1 - f**2)), atol=1e-6):
        raise ExerciseCheckError("grad_w misses the slope alpha of the activation.")
    if np.allclose(gw, -nw, atol=1e-6):
        raise ExerciseCheckError("grad_w has the wrong sign: return dL/dw itself, the descent step's minus comes later.")
    if np.allclose(gb, (g_out * alpha * (1 - f**2)).mean(axis=0), atol=1e-6):
        raise ExerciseCheckError("grad_b averages over the samples; the loss adds them.")
    for name, got, want in (("grad_w", gw, nw), ("grad_b", gb, nb), ("grad_phi_in", gp, np_)):
        rel = np.abs(got - want).max() / max(np.abs(want).max(), 1e-12)
        if rel > 1e-6:
            sign = " (its sign is wrong)" if np.allclose(got, -want, atol=1e-6) else ""
            hints = (("The weights carry delta back to the inputs.", "grad_phi_in = delta @ w.T.")
                     if name == "grad_phi_in" else ("delta = grad_out * f'(I), f' of the activation at its input I.",))
            raise ExerciseCheckError(f"{name} disagrees with finite differences{sign}: relative error {rel:.2e}.",
                                     *hints)
    return "tanh_layer_backward: correct (agrees with central differences to 1e-6)."


def _turn(n: int = 720) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    alpha = np.arange(n) * (360.0 / n)
    x, y = heading.horizontal_field(alpha, 1.0)
    return alpha, x, y


def _fit_rms(features: np.ndarray, target: np.ndarray, alpha: np.ndarray) -> float:
    try:
        a, c = ann_calibration.affine_lstsq(features, target)
        err = ann_calibration.heading_errors_deg(ann_calibration.apply_affine(features, a, c), alpha)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise ExerciseCheckError(
            f"a correction of your distortion cannot even be fitted ({exc}): the distortion loses information"
            " (it collapses or folds the circle). Keep it one-to-one and smooth."
        ) from None
    return float(np.sqrt(np.mean(err**2)))


@exercise_check
def check_nonlinear_distortion(fn: Callable[..., Any]) -> str:
    """Check ``fn(mxh, myh)`` -> ``(x, y)``: a distortion an affine map cannot undo but a smooth one can.

    On a unit-field turn, the best affine correction (what a linear 2-5-2 network can learn) must
    leave an RMS heading error above 1 deg, and a cubic-polynomial correction (a stand-in for a
    tanh network) must do at least twice as well, so the distortion is still invertible.
    """
    alpha, x, y = _turn()
    res = call(fn, "nonlinear_distortion", x, y)
    dx, dy = as_arrays(res, "nonlinear_distortion", {"x": x.shape, "y": y.shape})
    target = np.stack([x, y], -1)
    inputs = np.stack([dx, dy], -1)
    affine = _fit_rms(inputs, target, alpha)
    if affine <= 1.0:
        raise ExerciseCheckError(
            f"the best affine correction already brings the heading error down to {affine:.3f} deg RMS: "
            "your distortion is (nearly) affine (bias, scale, soft iron, rotation). Make it bend the circle."
        )
    cubic = np.stack([dx, dy, dx**2, dx * dy, dy**2, dx**3, dx**2 * dy, dx * dy**2, dy**3], -1)
    poly = _fit_rms(cubic, target, alpha)
    if poly > 0.5 * affine:
        raise ExerciseCheckError(
            f"affine leaves {affine:.2f} deg but even a cubic correction leaves {poly:.2f} deg: the distortion "
            "loses information (it folds the circle or is too rough) and no smooth network can undo it. Keep it one-to-one and smooth."
        )
    return (f"nonlinear_distortion: correct (affine fit leaves {affine:.2f} deg RMS,\n"
            f"a cubic fit {poly:.3f} deg).")


def _layer(phi_in: np.ndarray, w: np.ndarray, b: np.ndarray, alpha: float, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The layer's output f and its local gradient g * alpha * (1 - f^2), for the wrong answers below."""
    f = np.tanh(alpha * (phi_in @ w + b))
    return f, g * alpha * (1 - f**2)


# Plausible wrong answers, each with what its check must say (the tests run every one).
MISTAKES = (
    Mistake("check_tanh_derivative", "misses a factor: the slope", lambda n, a: 1 - np.tanh(a * n) ** 2),
    Mistake("check_tanh_derivative", "a power is missing", lambda n, a: a * (1 - np.tanh(a * n))),
    Mistake("check_tanh_derivative", "evaluated at n, not at", lambda n, a: a * (1 - np.tanh(n) ** 2)),
    Mistake("check_tanh_derivative", "sigmoid's derivative", lambda n, a: a * np.tanh(a * n) * (1 - np.tanh(a * n))),
    Mistake("check_tanh_derivative", "off by up to", lambda n, a: a / np.cosh(n)),
    Mistake("check_tanh_derivative", "forget the `return`", lambda n, a: None),
    Mistake("check_tanh_layer_backward", "misses the activation's derivative", lambda p, w, b, a, g: (p.T @ g, g.sum(0), g @ w.T)),
    Mistake("check_tanh_layer_backward", "misses the slope",
            lambda p, w, b, a, g: (p.T @ (g * (1 - _layer(p, w, b, a, g)[0] ** 2)), g.sum(0), g @ w.T)),
    Mistake("check_tanh_layer_backward", "wrong sign", derive=lambda right: lambda p, w, b, a, g: tuple(-v for v in right(p, w, b, a, g))),
    Mistake("check_tanh_layer_backward", "averages over the samples",
            derive=lambda right: lambda p, w, b, a, g: (right(p, w, b, a, g)[0], _layer(p, w, b, a, g)[1].mean(0),
                                                        right(p, w, b, a, g)[2])),
    Mistake("check_tanh_layer_backward", "grad_phi_in disagrees",
            derive=lambda right: lambda p, w, b, a, g: (*right(p, w, b, a, g)[:2], g @ w.T)),
    Mistake("check_tanh_layer_backward", "three arrays", derive=lambda right: lambda p, w, b, a, g: right(p, w, b, a, g)[:2]),
    Mistake("check_tanh_layer_backward", "grad_phi_in returned shape", lambda p, w, b, a, g: (w, b, p.T)),
    Mistake("check_tanh_layer_backward", "ZeroDivisionError", lambda *a: 1 / 0),
    Mistake("check_nonlinear_distortion", r"nearly\) affine", lambda x, y: (0.9 * x + 0.1, 1.1 * y - 0.05)),
    Mistake("check_nonlinear_distortion", r"nearly\) affine", lambda x, y: (x + 0.3 * y, y)),
    Mistake("check_nonlinear_distortion", "loses information", lambda x, y: (x**2, y**2)),
    Mistake("check_nonlinear_distortion", "loses information", lambda x, y: (np.abs(x), y)),
    Mistake("check_nonlinear_distortion", "must be finite", lambda x, y: (np.full_like(x, np.inf), y)),
    Mistake("check_nonlinear_distortion", "two arrays", lambda x, y: np.stack([x, y])),
)
