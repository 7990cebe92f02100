"""Figures of the chapter "The Kalman filter" (``book/kalman.md``).

Every function returns the matplotlib ``Figure`` it drew; axes carry units.
"""

from __future__ import annotations

from collections.abc import Mapping

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch
from numpy.typing import ArrayLike

from magcal_lite._validation import as_float_array
from magcal_lite.plotting._common import COLUMN_IN, panel_count

__all__ = ["plot_kalman_cycle", "plot_bias_tracking", "plot_covariance_forms", "plot_consistency"]


def plot_kalman_cycle() -> Figure:
    """The predict/correct cycle of the Kalman filter, the thesis's Fig. 4.2 redrawn with equations.

    Drawn for the text column: the time update above, the measurement update below, the arrows
    between them on the right (the a priori values down) and on the left (the a posteriori
    values up, for the next step); the start enters at the top left, the measurement at the
    right of the lower box.
    """
    fig, ax = plt.subplots(figsize=(COLUMN_IN, 4.4))
    ax.set(xlim=(0, 10), ylim=(0, 6.2))
    ax.axis("off")
    boxes = {
        "predict": (3.6, "#e8f0fb", "Time update (predict)\n"
                    r"$\hat x^-_k = A\hat x_{k-1} + Bu_{k-1}$  (4.21)" "\n"
                    r"$P^-_k = AP_{k-1}A^\mathsf{T} + Q$  (4.22)"),
        "correct": (0.3, "#fbeee8", "Measurement update (correct)\n"
                    r"$K_k = P^-_kH^\mathsf{T}(HP^-_kH^\mathsf{T} + R)^{-1}$  (4.23)" "\n"
                    r"$\hat x_k = \hat x^-_k + K_k(z_k - H\hat x^-_k)$  (4.24)" "\n"
                    r"$P_k = (I - K_kH)P^-_k(I - K_kH)^\mathsf{T} + K_kRK_k^\mathsf{T}$  (4.16)"),
    }
    x0, width = 2.0, 6.0
    for key, (y0, colour, text) in boxes.items():
        height = 1.9 if key == "predict" else 2.5
        ax.add_patch(FancyBboxPatch((x0, y0), width, height, boxstyle="round,pad=0.1", fc=colour, ec="k"))
        ax.text(x0 + width / 2, y0 + height / 2, text, ha="center", va="center", fontsize=10,
                linespacing=1.6)
    arrow = dict(arrowstyle="-|>", mutation_scale=14, lw=1.4, color="k")
    ax.add_patch(FancyArrowPatch((8.2, 4.4), (8.2, 2.1), connectionstyle="arc3,rad=-0.5", **arrow))
    ax.add_patch(FancyArrowPatch((1.8, 1.9), (1.8, 4.2), connectionstyle="arc3,rad=-0.5", **arrow))
    ax.text(9.0, 3.25, r"$\hat x^-_k,\ P^-_k$", ha="left", va="center", fontsize=10)
    ax.text(1.0, 3.25, r"$\hat x_k,\ P_k$" "\n" r"$k \to k+1$", ha="right", va="center", fontsize=10)
    ax.add_patch(FancyArrowPatch((0.6, 6.0), (1.9, 5.0), **arrow))
    ax.text(0.0, 6.05, r"start: $\hat x_0,\ P_0$", fontsize=10, va="bottom")
    ax.add_patch(FancyArrowPatch((9.9, 0.3), (8.2, 0.9), **arrow))
    ax.text(10.0, 0.15, r"measurement $z_k$", fontsize=10, va="top", ha="right")
    fig.tight_layout()
    return fig


def _series(t: ArrayLike, name: str) -> np.ndarray:
    t = as_float_array(t, name)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array; got shape {t.shape}")
    return t


def plot_bias_tracking(t_s: ArrayLike, true_bias: ArrayLike, estimate: ArrayLike, std: ArrayLike, unit: str,
                       gap: tuple[float, float] | None = None) -> Figure:
    """True and estimated bias components against time, with the filter's 2-sigma band.

    Parameters
    ----------
    t_s : array_like, shape (steps,)
        Time, s.
    true_bias, estimate, std : array_like, shape (steps, 3)
        True bias, its estimate and the estimate's standard deviation (sqrt of diag P), in ``unit``.
    unit : str
        Field unit for the axis labels.
    gap : (float, float), optional
        Start and end of a telemetry gap, s, shaded.
    """
    t = _series(t_s, "t_s")
    arrays = {}
    for name, value in [("true_bias", true_bias), ("estimate", estimate), ("std", std)]:
        arr = as_float_array(value, name)
        if arr.shape != (t.size, 3):
            raise ValueError(f"{name} must have shape ({t.size}, 3); got {arr.shape}")
        arrays[name] = arr
    fig, axes = plt.subplots(3, 1, figsize=(COLUMN_IN, 6.6), sharex=True, layout="constrained")
    for k, ax in enumerate(axes):
        est, sd = arrays["estimate"][:, k], arrays["std"][:, k]
        ax.fill_between(t, est - 2 * sd, est + 2 * sd, color="C0", alpha=0.25, label=r"estimate $\pm 2\sigma$")
        ax.plot(t, arrays["true_bias"][:, k], "k", lw=1.2, label="true bias")
        ax.plot(t, est, "C0", lw=1.0, label="estimate")
        if gap is not None:
            ax.axvspan(gap[0], gap[1], color="0.85", label="telemetry gap")
        ax.set_ylabel(f"$b_{'xyz'[k]}$ [{unit}]")
        ax.grid(alpha=0.3)
    # above the panels: inside, the legend would cover the start of the run
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside upper center", ncols=4,
               frameon=False)
    axes[-1].set_xlabel("time [s]")
    return fig


def plot_covariance_forms(steps: ArrayLike, curves: Mapping[str, ArrayLike], ylabel: str) -> Figure:
    """Curves (one per covariance form) of a diagnostic against the step number, log scale."""
    k = _series(steps, "steps")
    if not isinstance(curves, Mapping) or not curves:
        raise ValueError("curves must be a non-empty mapping of label to values")
    fig, ax = plt.subplots(figsize=(COLUMN_IN, 3.8), layout="constrained")
    for label, values in curves.items():
        v = as_float_array(values, f"curves[{label!r}]", allow_nan=True)
        if v.shape != k.shape:
            raise ValueError(f"curves[{label!r}] must have shape {k.shape}; got {v.shape}")
        ax.semilogy(k, np.abs(v), label=str(label))
    ax.set(xlabel="step k", ylabel=ylabel)
    ax.grid(alpha=0.3, which="both")
    fig.legend(*ax.get_legend_handles_labels(), loc="outside upper center", ncols=min(len(curves), 3),
               frameon=False)
    return fig


def plot_consistency(t_s: ArrayLike, panels: Mapping[str, Mapping[str, ArrayLike]],
                     bounds: Mapping[str, tuple[float, float]]) -> Figure:
    """Monte Carlo averaged NEES / NIS against time, one panel per statistic, with chi-square bounds.

    One or two panels side by side (three or four: two a row), drawn for the text column; a
    curve's label keeps its colour in every panel, and one legend above the panels names them.

    Parameters
    ----------
    t_s : array_like, shape (steps,)
        Time, s.
    panels : mapping of str to mapping of str to array_like
        Panel title (e.g. "NEES") to labelled curves, each of shape (steps,), dimensionless.
    bounds : mapping of str to (float, float)
        Panel title to its (lower, upper) 95 % bounds.
    """
    t = _series(t_s, "t_s")
    if not isinstance(panels, Mapping) or not panels:
        raise ValueError("panels must be a non-empty mapping")
    if not isinstance(bounds, Mapping) or set(bounds) != set(panels):
        raise ValueError("bounds must give (lower, upper) for every panel")
    panel_count(len(panels), "panels")
    cols = min(2, len(panels))
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(COLUMN_IN, 0.7 + 3.0 * rows), squeeze=False,
                             layout="constrained")
    for ax in axes.flat[len(panels):]:
        ax.set_visible(False)
    colour: dict[str, str] = {}
    legend: dict[str, object] = {}
    for ax, (title, curves) in zip(axes.flat, panels.items()):
        for label, values in curves.items():
            v = as_float_array(values, f"panels[{title!r}][{label!r}]", allow_nan=True)
            if v.shape != t.shape:
                raise ValueError(f"panels[{title!r}][{label!r}] must have shape {t.shape}; got {v.shape}")
            colour.setdefault(str(label), f"C{len(colour)}")
            (line,) = ax.semilogy(t, v, color=colour[str(label)], lw=1.0)
            legend.setdefault(str(label), line)
        lo, hi = bounds[title]
        legend.setdefault("95 % bounds", ax.axhline(lo, color="k", ls="--", lw=1))
        ax.axhline(hi, color="k", ls="--", lw=1)
        ax.set(xlabel="time [s]", ylabel=f"average {title} [-]", title=title)
        ax.xaxis.set_major_locator(plt.MaxNLocator(4))
        ax.grid(alpha=0.3, which="both")
    fig.legend(list(legend.values()), list(legend), loc="outside upper center",
               ncols=min(len(legend), 4), frameon=False)
    return fig
