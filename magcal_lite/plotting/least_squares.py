"""Figures of the chapter "Least squares, the bias estimate and its limit" (``book/least_squares.md``).

Every function returns the matplotlib ``Figure`` it drew; axes carry units.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
from matplotlib.ticker import MaxNLocator
import numpy as np
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from magcal_lite._validation import as_float_array, as_vectors
from magcal_lite.plotting._common import COLUMN_IN

__all__ = ["plot_line_fit", "plot_bias_monte_carlo", "plot_error_against_bound", "plot_field_directions"]

_AXES = ("x", "y", "z")


def plot_line_fit(x: ArrayLike, y: ArrayLike, intercept: float, slope: float,
                  curves: Mapping[str, ArrayLike] | None = None, curve_x: ArrayLike | None = None,
                  unit: str = "-") -> Figure:
    """Data points, the least-squares line ``intercept + slope x`` and optional reference curves.

    ``curves`` maps labels to values at ``curve_x`` (for the thesis's Fig. 4.1, the cubic
    through the points). ``unit`` labels both axes (dimensionless: "-").
    """
    x = as_float_array(x, "x")
    y = as_float_array(y, "y")
    if x.ndim != 1 or x.shape != y.shape or x.size < 2:
        raise ValueError(f"x and y must be 1-D of the same length >= 2; got {x.shape} and {y.shape}")
    fig, ax = plt.subplots(figsize=(6.0, 4.2), layout="constrained")
    lo, hi = x.min(), x.max()
    pad = 0.15 * (hi - lo)
    grid = np.linspace(lo - pad, hi + pad, 200) if curve_x is None else as_float_array(curve_x, "curve_x")
    if curves:
        for label, values in curves.items():
            values = as_float_array(values, f"curves[{label!r}]")
            if values.shape != grid.shape:
                raise ValueError(f"curves[{label!r}] has shape {values.shape}; expected {grid.shape} (curve_x)")
            ax.plot(grid, values, "--", lw=1.5, label=label)
    ax.plot(grid, intercept + slope * grid, "C3", lw=2, label=f"least squares: y = {intercept:.3f} + {slope:.3f} x")
    ax.plot(x, y, "ko", ms=6, label="data")
    ax.set_xlabel(f"x [{unit}]")
    ax.set_ylabel(f"y [{unit}]")
    ax.grid(alpha=0.3)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside upper center", ncols=2, frameon=False)
    return fig


def plot_bias_monte_carlo(estimates: Mapping[str, ArrayLike], truth: ArrayLike, bound_sd: ArrayLike,
                          unit: str) -> Figure:
    """Histograms of bias estimates per axis, each against the normal density of the bound.

    ``estimates`` maps labels to (trials, 3) arrays; ``bound_sd`` (3,) is the square root of the
    CRLB's diagonal, centred on ``truth`` (3,).
    """
    if not isinstance(estimates, Mapping) or not estimates:
        raise ValueError("estimates must be a non-empty mapping of label to (trials, 3) arrays")
    est = {str(k): as_vectors(v, f"estimates[{k!r}]") for k, v in estimates.items()}
    if any(v.ndim != 2 or v.shape[0] < 2 for v in est.values()):
        raise ValueError("estimates must hold arrays of shape (trials, 3) with at least 2 trials")
    truth = as_vectors(truth, "truth")
    sd = as_vectors(bound_sd, "bound_sd")
    if truth.shape != (3,) or sd.shape != (3,) or np.any(sd <= 0):
        raise ValueError("truth and bound_sd must have shape (3,), bound_sd positive")
    fig, axes = plt.subplots(1, 3, figsize=(COLUMN_IN, 3.2), layout="constrained")
    for k, ax in enumerate(axes):
        grid = truth[k] + sd[k] * np.linspace(-4.5, 4.5, 200)
        for j, (label, v) in enumerate(est.items()):
            ax.hist(v[:, k], bins=40, density=True, alpha=0.45, color=f"C{j}", label=label)
        ax.plot(grid, np.exp(-0.5 * ((grid - truth[k]) / sd[k]) ** 2) / (sd[k] * np.sqrt(2 * np.pi)), "k",
                lw=1.5, label="N(true, CRLB)")
        ax.axvline(truth[k], color="k", ls=":", lw=1)
        ax.set_xlabel(f"$\\hat b_{_AXES[k]}$ [{unit}]")
        ax.set_ylabel(f"density [1/{unit}]")
        ax.tick_params(labelsize=9)
        ax.xaxis.set_major_locator(MaxNLocator(3))
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside upper center",
               ncols=len(est) + 1, frameon=False)
    return fig


def plot_error_against_bound(rows: Mapping[str, Mapping[str, ArrayLike]]) -> Figure:
    """Bars of each estimator's mean error and standard deviation per axis, in units of the bound.

    ``rows`` maps estimator labels to ``{"bias": (3,), "sd": (3,)}``, both divided by the
    bound's standard deviation (dimensionless). Two panels side by side, drawn for the text
    column, with one legend for both above them.
    """
    if not isinstance(rows, Mapping) or not rows:
        raise ValueError("rows must be a non-empty mapping of estimator label to {'bias', 'sd'}")
    fig, axes = plt.subplots(1, 2, figsize=(COLUMN_IN, 3.6), sharey=False, layout="constrained")
    width = 0.8 / len(rows)
    top = 0.0
    for j, (label, row) in enumerate(rows.items()):
        if not isinstance(row, Mapping) or set(row) != {"bias", "sd"}:
            raise ValueError(f"rows[{label!r}] must be a mapping with keys 'bias' and 'sd'")
        for ax, key in zip(axes, ("bias", "sd")):
            vals = as_vectors(row[key], f"rows[{label!r}][{key!r}]")
            ax.bar(np.arange(3) + (j - (len(rows) - 1) / 2) * width, vals, width, label=str(label), color=f"C{j}")
            if key == "sd":
                top = max(top, float(vals.max()))
    axes[0].axhline(0.0, color="k", lw=0.8)
    axes[1].axhline(1.0, color="k", ls="--", lw=1, label="the bound")
    axes[0].set_ylabel("mean error / bound sd [-]")
    axes[1].set_ylabel("sd / bound sd [-]")
    for ax in axes:
        ax.set_xticks(range(3), [f"$b_{a}$" for a in _AXES])
        ax.set_xlabel("bias component [-]")
        ax.grid(alpha=0.3, axis="y")
    axes[1].set_ylim(0.0, 1.15 * max(top, 1.0))
    fig.legend(*axes[1].get_legend_handles_labels(), loc="outside upper center", ncols=3,
               frameon=False)
    return fig


def plot_field_directions(directions: Mapping[str, ArrayLike], weak: Mapping[str, ArrayLike]) -> Figure:
    """Body-frame field directions (unit vectors, (n, 3)) in three projections, with weak directions.

    ``weak`` maps the same labels to a unit vector (3,) drawn as an arrow from the origin. Three
    square panels side by side, drawn for the text column, with one legend above them.
    """
    if not isinstance(directions, Mapping) or not directions:
        raise ValueError("directions must be a non-empty mapping of label to (n, 3) unit vectors")
    dirs = {str(k): as_vectors(v, f"directions[{k!r}]") for k, v in directions.items()}
    if not isinstance(weak, Mapping) or set(map(str, weak)) - set(dirs):
        raise ValueError("weak must map labels of directions to (3,) vectors")
    fig, axes = plt.subplots(1, 3, figsize=(COLUMN_IN, 2.8), layout="constrained")
    pairs: Sequence[tuple[int, int]] = [(0, 1), (0, 2), (1, 2)]
    circle = np.linspace(0.0, 2 * np.pi, 200)
    for ax, (i, j) in zip(axes, pairs):
        ax.plot(np.cos(circle), np.sin(circle), color="0.8", lw=1)
        for n, (label, d) in enumerate(dirs.items()):
            ax.plot(d[:, i], d[:, j], ".", ms=2, color=f"C{n}", label=f"field direction, {label}")
            if label in weak:
                w = as_vectors(weak[label], f"weak[{label!r}]")
                ax.annotate("", xy=(w[i], w[j]), xytext=(0, 0),
                            arrowprops=dict(arrowstyle="->", color=f"C{n}", lw=2))
        ax.set(xlim=(-1.1, 1.1), ylim=(-1.1, 1.1), aspect="equal", xticks=(-1, 0, 1),
               yticks=(-1, 0, 1))
        ax.set_xlabel(f"body {_AXES[i]} [-]")
        ax.set_ylabel(f"body {_AXES[j]} [-]")
        ax.grid(alpha=0.3)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside upper center", ncols=2,
               frameon=False, markerscale=4)
    return fig
