"""Figures of the chapter "Neural networks and the ANN heading calibration" (``book/ann.md``).

Every function returns the matplotlib ``Figure`` it drew; axes carry units.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from magcal_lite._validation import as_float_array
from magcal_lite.ann import Activation
from magcal_lite.plotting._common import COLUMN_IN, labelled_curves, panel_count

__all__ = ["plot_activations", "plot_loss_curves", "plot_field_2d", "plot_angle_sweep", "plot_rms_comparison",
           "plot_stream_positions"]


def plot_activations(n: ArrayLike, activations: Sequence[Activation]) -> Figure:
    """One panel per activation: f(n) and f'(n) against the net input n (the thesis's Figs 3.3-3.6).

    One to four activations, two panels a row (the text column's width).

    Raises
    ------
    ValueError
        When ``n`` is not 1-D, or ``activations`` is empty, holds more than four (more panels
        than the column holds) or holds something else than ``Activation``.
    TypeError
        When ``activations`` is a single ``Activation`` or not a sequence.
    """
    n = as_float_array(n, "n")
    if n.ndim != 1:
        raise ValueError(f"n must be 1-D; got shape {n.shape}")
    if isinstance(activations, Activation) or not isinstance(activations, Iterable):
        raise TypeError("activations must be a sequence of magcal_lite.ann.Activation; got "
                        f"{type(activations).__name__} (wrap a single one in a list)")
    acts = list(activations)
    if not acts or not all(isinstance(a, Activation) for a in acts):
        raise ValueError("activations must be a non-empty sequence of magcal_lite.ann.Activation")
    panel_count(len(acts), "activations")
    cols = min(len(acts), 2)                      # two panels a row: the text column's width
    rows = -(-len(acts) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(COLUMN_IN, 0.3 + 2.9 * rows), sharex=True, squeeze=False,
                             layout="constrained")
    for ax in axes.ravel()[len(acts):]:
        ax.remove()
    for k, (ax, a) in enumerate(zip(axes.ravel(), acts)):
        ax.plot(n, a(n), label="f(n)")
        ax.plot(n, a.derivative(n), "--", label="f'(n)")
        ax.set_title(f"{a.name}, α = {a.alpha:g}")
        ax.set_xlabel("net input n (dimensionless)")
        if k % cols == 0:
            ax.set_ylabel("f(n), f'(n) (dimensionless)")
        ax.grid(alpha=0.3)
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside upper center", ncols=2, frameon=False)
    return fig


def plot_loss_curves(
    curves: Mapping[str, ArrayLike], *, ylabel: str = "loss (mean squared error, scaled units²)", paired: bool = False
) -> Figure:
    """Loss against epoch, log scale, one line per labelled curve (curves may differ in length).

    With ``paired``, curves go in pairs (training, held out): each pair shares a colour, the
    first solid, the second dashed.
    """
    if not isinstance(curves, Mapping) or not curves:
        raise ValueError("curves must be a non-empty mapping of label to losses")
    if paired and len(curves) % 2:
        raise ValueError(f"paired curves come in twos; got {len(curves)}")
    fig, ax = plt.subplots(figsize=(COLUMN_IN, 3.8), layout="constrained")
    styles = ["-", "--", ":", "-."]
    for k, (label, y) in enumerate(curves.items()):
        y = as_float_array(y, f"curves[{label!r}]")
        if y.ndim != 1 or np.any(y <= 0):
            raise ValueError(f"curves[{label!r}] must be a 1-D array of positive losses")
        if paired:
            ax.semilogy(np.arange(y.size), y, "-" if k % 2 == 0 else "--", color=f"C{k // 2}", label=str(label))
        else:
            ax.semilogy(np.arange(y.size), y, styles[k % len(styles)], label=str(label))
    ax.set_xlabel("epoch")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    return fig


def plot_field_2d(target: ArrayLike, measured: ArrayLike, calibrated: ArrayLike, *, unit: str = "G") -> Figure:
    """The horizontal field over a turn: target (red), measured (green), calibrated (blue); Fig. 5.1."""
    arrays = {}
    for name, v in (("target", target), ("measured", measured), ("calibrated", calibrated)):
        a = as_float_array(v, name)
        if a.ndim != 2 or a.shape[1] != 2:
            raise ValueError(f"{name} must have shape (n, 2); got {a.shape}")
        arrays[name] = a
    fig, ax = plt.subplots(figsize=(5.0, 5.6), layout="constrained")
    ax.plot(*arrays["measured"].T, ".", color="tab:green", ms=3, label="measured (network input)")
    ax.plot(*arrays["calibrated"].T, ".", color="tab:blue", ms=3, label="calibrated (network output)")
    ax.plot(*arrays["target"].T, "-", color="tab:red", lw=1.5, label="target (true field)")
    ax.set_xlabel(f"$M_{{xH}}$ ({unit})")
    ax.set_ylabel(f"$M_{{yH}}$ ({unit})")
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), fontsize="small", ncol=2)
    return fig


def plot_angle_sweep(x: ArrayLike, curves: Mapping[str, ArrayLike], *, ylabel: str, xlabel: str = "true heading α (deg)") -> Figure:
    """Angles (or angle errors) over a turn; Figs 5.2-5.4.

    With several curves the first (the target) is drawn as a thin black line on top and the
    others as dots; a single curve is drawn as a line.
    """
    x, ys = labelled_curves(x, "x", curves, "curves")
    fig, ax = plt.subplots(figsize=(6.4, 3.6), layout="constrained")
    for k, (label, y) in enumerate(ys.items()):
        if len(ys) == 1:
            ax.plot(x, y, lw=0.8, label=label)
        elif k == 0:
            ax.plot(x, y, "k-", lw=1.0, zorder=3, label=label)
        else:
            ax.plot(x, y, ".", ms=2.5, color=f"C{k}", label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside upper center", ncols=min(len(ys), 3),
               markerscale=4, frameon=False)
    return fig


def plot_rms_comparison(trials: ArrayLike, bars: Mapping[str, ArrayLike], *, ylabel: str = "RMS heading error (deg)") -> Figure:
    """Grouped bars per trial (e.g. the thesis's Table 5.1 RMS beside a rerun)."""
    t, ys = labelled_curves(trials, "trials", bars, "bars")
    fig, ax = plt.subplots(figsize=(7.0, 3.6), layout="constrained")
    width = 0.8 / len(ys)
    for k, (label, y) in enumerate(ys.items()):
        ax.bar(t + (k - (len(ys) - 1) / 2) * width, y, width, label=label)
    ax.set_xticks(t)
    ax.set_xlabel("trial")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, axis="y")
    fig.legend(*ax.get_legend_handles_labels(), loc="outside upper center", ncols=min(len(ys), 3), frameon=False)
    return fig


def plot_stream_positions(positions: ArrayLike, first_draw: int, draws_per_trial: int) -> Figure:
    """Where Table 5.1's rows lie in MATLAB's stream: draw index against trial, one point per row.

    The line is ``first_draw + draws_per_trial * trial``; the rows that it passes without a point
    are the trials the table does not print.
    """
    pos = as_float_array(positions, "positions")
    if pos.ndim != 1 or pos.size < 2:
        raise ValueError(f"positions must be 1-D with at least two rows; got shape {pos.shape}")
    if not (isinstance(draws_per_trial, (int, np.integer)) and draws_per_trial > 0):
        raise ValueError(f"draws_per_trial must be a positive integer; got {draws_per_trial!r}")
    trials = (pos - first_draw) / draws_per_trial
    span = np.arange(0, int(np.ceil(trials.max())) + 1)
    fig, ax = plt.subplots(figsize=(6.4, 3.4), layout="constrained")
    ax.plot(span, first_draw + draws_per_trial * span, "-", color="0.6", lw=1, label=f"{first_draw} + {draws_per_trial} × trial")
    ax.plot(trials, pos, "o", color="C0", label="a printed row of Table 5.1")
    for k, (t, y) in enumerate(zip(trials, pos), start=1):
        ax.annotate(f"row {k}", (t, y), textcoords="offset points", xytext=(-6, 8), fontsize="small", ha="right")
    missing = sorted(set(span) - set(np.round(trials).astype(int)))
    ax.plot(missing, first_draw + draws_per_trial * np.asarray(missing), "x", color="C3", ms=8, label="trial not printed")
    ax.set_xlabel("trial of the run (0-based)")
    ax.set_ylabel("index of the row's first draw")
    ax.set_xticks(span)
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small", loc="upper left")
    return fig
