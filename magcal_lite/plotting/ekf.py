"""Figures of the chapter "Satellite attitude and the extended Kalman filter" (``book/ekf.md``).

Every function returns the matplotlib ``Figure`` it drew; axes carry units.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from numpy.typing import ArrayLike, NDArray
from scipy import stats

from magcal_lite._validation import as_count, as_float_array
from magcal_lite.plotting._common import COLUMN_IN, MAX_PANELS, panel_count

__all__ = [
    "STATE_LABELS",
    "plot_attitude_runs",
    "plot_filter_states",
    "plot_covariance_diagonal",
    "plot_consistency",
    "plot_bias_estimates",
]

#: Names and units of the six states of eq. 5.1, for axis labels.
STATE_LABELS: tuple[tuple[str, str], ...] = (
    (r"$\phi$", "rad"), (r"$\theta$", "rad"), (r"$\psi$", "rad"),
    (r"$\omega_x$", "rad/s"), (r"$\omega_y$", "rad/s"), (r"$\omega_z$", "rad/s"),
)


def _time(t_s: ArrayLike) -> NDArray[np.float64]:
    t = as_float_array(t_s, "t_s")
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"t_s must be 1-D with at least two times; got shape {t.shape}")
    return t


def _track(value: ArrayLike, name: str, n: int, width: int = 6) -> NDArray[np.float64]:
    arr = as_float_array(value, name, allow_nan=True)
    if arr.shape != (n, width):
        raise ValueError(f"{name} must have shape ({n}, {width}), one row per time; got shape {arr.shape}")
    return arr


def _state_index(value: object, name: str) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an integer state index, 0 ... 5; got {value!r}")
    if not 0 <= value <= 5:
        raise ValueError(f"{name} must be a state index, 0 ... 5; got {value}")
    return int(value)


def _states(states: Sequence[int], most: int = MAX_PANELS, name: str = "states") -> list[int]:
    if isinstance(states, (str, bytes)) or not isinstance(states, Sequence | np.ndarray):
        raise TypeError(f"{name} must be a sequence of state indices, 0 ... 5; got {states!r}")
    idx = [_state_index(j, f"{name}[{i}]") for i, j in enumerate(states)]
    if not idx or len(idx) > most or len(set(idx)) != len(idx):
        raise ValueError(f"{name} must be 1 to {most} distinct state indices; got {idx}")
    return idx


def plot_attitude_runs(t_s: ArrayLike, runs: Mapping[str, ArrayLike], states: Sequence[int] = (0, 1, 2)) -> Figure:
    """Some of the six states of eq. 5.1 (``states``, at most four, one panel each, stacked)
    against time for several labelled runs (each (n, 6)), their legend above the panels."""
    t = _time(t_s)
    idx = _states(states)
    if not isinstance(runs, Mapping) or not runs:
        raise ValueError("runs must be a non-empty mapping of label to (n, 6) state arrays")
    runs = {str(k): _track(v, f"runs[{k!r}]", t.size) for k, v in runs.items()}
    fig, axes = plt.subplots(len(idx), 1, figsize=(COLUMN_IN, 1.2 + 1.9 * len(idx)), sharex=True,
                             layout="constrained", squeeze=False)
    for ax, j in zip(axes[:, 0], idx):
        for label, x in runs.items():
            ax.plot(t, x[:, j], label=label)
        name, unit = STATE_LABELS[j]
        ax.set_ylabel(f"{name} [{unit}]")
    axes[-1, 0].set_xlabel("time [s]")
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside upper center",
               ncols=min(len(runs), 2), frameon=False)
    return fig


def plot_filter_states(
    t_s: ArrayLike,
    truth: ArrayLike,
    measured: ArrayLike,
    estimate: ArrayLike,
    innovations: ArrayLike,
    measured_states: Sequence[int] = (0, 1, 2, 3, 4, 5),
    state: int = 0,
) -> Figure:
    """One state of a filter's run in three panels: one of the thesis's Figs 5.5-5.10 (or 5.12-5.17).

    Panels, side by side: measured and estimated state (with the truth); estimation error;
    innovation (only for a measured state; an unmeasured one gets a panel saying so). The
    legend of the first panel sits above the panels, outside them, so that it covers no data.

    Parameters
    ----------
    t_s : array_like, shape (n,)
        Times of steps 1 ... n, s.
    truth, measured, estimate : array_like, shape (n, 6)
        True, measured and estimated states at those times.
    innovations : array_like, shape (n, len(measured_states))
    measured_states : sequence of int
        Which states the filter measured.
    state : int
        Which state to draw, 0 ... 5 (``STATE_LABELS``).
    """
    t = _time(t_s)
    idx = _states(measured_states, 6, "measured_states")
    j = _state_index(state, "state")
    truth = _track(truth, "truth", t.size)
    measured = _track(measured, "measured", t.size)
    estimate = _track(estimate, "estimate", t.size)
    innovations = _track(innovations, "innovations", t.size, len(idx))
    fig, axes = plt.subplots(1, 3, figsize=(COLUMN_IN, 3.1), sharex=True, layout="constrained")
    name, unit = STATE_LABELS[j]
    ax = axes[0]
    if j in idx:
        ax.plot(t, measured[:, j], ".", ms=1.5, color="0.65", label="measured")
    ax.plot(t, estimate[:, j], lw=1.0, color="C0", label="estimated")
    ax.plot(t, truth[:, j], lw=1.0, ls="--", color="k", label="true")
    ax.set_ylabel(f"{name} [{unit}]")
    fig.legend(*ax.get_legend_handles_labels(), loc="outside upper center", ncols=3, frameon=False,
               markerscale=4)
    axes[1].plot(t, estimate[:, j] - truth[:, j], lw=0.8, color="C3", label="estimated - true")
    axes[1].set_ylabel(f"error in {name} [{unit}]")
    axes[2].set_ylabel(f"innovation {name} [{unit}]")
    if j in idx:
        axes[2].plot(t, innovations[:, idx.index(j)], lw=0.6, color="C2", label="innovation")
    else:
        axes[2].text(0.5, 0.5, "not measured", ha="center", va="center", transform=axes[2].transAxes)
        axes[2].set_yticks([])  # an empty panel: no scale to read
    for ax in axes:
        ax.set_xlabel("time [s]")
        ax.xaxis.set_major_locator(plt.MaxNLocator(3))
    return fig


def plot_covariance_diagonal(t_s: ArrayLike, p_diags: Mapping[str, ArrayLike]) -> Figure:
    """The diagonal of P against time (thesis Fig. 5.11), one panel per labelled filter, log scale.

    Each value of ``p_diags`` has shape (n, 6): the variances, rad^2 and (rad/s)^2. One to four
    filters: two panels a row, drawn for the text column, sharing one log scale; the six states'
    legend below the panels.

    Raises
    ------
    ValueError
        When ``p_diags`` is empty or holds more than four filters (more panels than the column
        holds), or a value does not have shape (n, 6).
    """
    t = _time(t_s)
    if not isinstance(p_diags, Mapping) or not p_diags:
        raise ValueError("p_diags must be a non-empty mapping of label to (n, 6) variances")
    panel_count(len(p_diags), "p_diags")
    p_diags = {str(k): _track(v, f"p_diags[{k!r}]", t.size) for k, v in p_diags.items()}
    cols = min(2, len(p_diags))
    rows = -(-len(p_diags) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(COLUMN_IN, 0.9 + 2.9 * rows), sharex=True,
                             sharey=True, layout="constrained", squeeze=False)
    for ax in axes.flat[len(p_diags):]:
        ax.set_visible(False)
    for k, (ax, (label, pd)) in enumerate(zip(axes.flat, p_diags.items())):
        for j in range(6):
            name, unit = STATE_LABELS[j]
            squared = "rad$^2$" if unit == "rad" else "(rad/s)$^2$"
            ax.semilogy(t, pd[:, j], label=f"{name} [{squared}]", ls="-" if j < 3 else "--")
        ax.set_title(label)
        ax.set_xlabel("time [s]")
        if k % cols == 0:
            ax.set_ylabel("variance in P [rad$^2$, (rad/s)$^2$]")
        ax.xaxis.set_major_locator(plt.MaxNLocator(4))
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside lower center", ncols=3,
               frameon=False)
    return fig


def plot_consistency(
    t_s: ArrayLike, averages: Mapping[str, ArrayLike], dims: Mapping[str, int], n_trials: int
) -> Figure:
    """Trial-averaged NEES or NIS against time with the two-sided 95 % chi-square band.

    Parameters
    ----------
    t_s : array_like, shape (n,)
    averages : mapping of label to array, shape (n,)
        The average over ``n_trials`` trials of NEES or NIS.
    dims : mapping of label to int
        Degrees of freedom of each statistic (the band of the average is chi2(N d)/N).
    n_trials : int
    """
    t = _time(t_s)
    if not isinstance(averages, Mapping) or not averages or set(averages) != set(dims):
        raise ValueError("averages and dims must be non-empty mappings with the same labels")
    as_count(n_trials, "n_trials")
    panel_count(len(averages), "averages")
    # two panels a row: drawn for the text column, so that the tick labels stay legible; one
    # legend above the panels, where it covers neither the curves nor the band
    cols = min(2, len(averages))
    rows = -(-len(averages) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(COLUMN_IN / 2 * cols, 0.4 + 3.0 * rows),
                             layout="constrained", squeeze=False)
    for ax in axes.flat[len(averages):]:
        ax.set_visible(False)
    for ax, (label, avg) in zip(axes.flat, averages.items()):
        avg = as_float_array(avg, f"averages[{label!r}]")
        if avg.shape != t.shape:
            raise ValueError(f"averages[{label!r}] must have shape {t.shape}; got {avg.shape}")
        d = int(dims[label])
        lo, hi = stats.chi2.ppf([0.025, 0.975], n_trials * d) / n_trials
        ax.semilogy(t, avg, lw=0.8, label="average over trials")
        ax.axhspan(lo, hi, color="C2", alpha=0.25, label="95 % band")
        ax.axhline(d, color="C2", lw=1.0, label="degrees of freedom")
        ax.set_title(f"{label}, {d} dof")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("normalised squared error [-]")
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside upper center", ncols=3,
               frameon=False)
    return fig


def plot_bias_estimates(estimates: Mapping[str, ArrayLike], true_bias: ArrayLike, unit: str = "G") -> Figure:
    """Per-trial bias estimates of several methods (each (N, 3)) around the true bias, per axis."""
    if not isinstance(estimates, Mapping) or not estimates:
        raise ValueError("estimates must be a non-empty mapping of method to (N, 3) estimates")
    truth = as_float_array(true_bias, "true_bias")
    if truth.shape != (3,):
        raise ValueError(f"true_bias must have shape (3,); got {truth.shape}")
    est = {}
    for k, v in estimates.items():
        arr = as_float_array(v, f"estimates[{k!r}]")
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise ValueError(f"estimates[{k!r}] must have shape (N, 3); got {arr.shape}")
        est[str(k)] = arr
    fig, axes = plt.subplots(1, 3, figsize=(COLUMN_IN, 3.8), layout="constrained")
    names = list(est)
    for j, ax in enumerate(axes):
        ax.boxplot([est[k][:, j] - truth[j] for k in names], showfliers=False)
        ax.set_xticks(range(1, len(names) + 1), names, rotation=30, ha="right", fontsize="small")
        ax.axhline(0.0, color="k", lw=0.8, label="no error")
        ax.set_ylabel(f"error in $b_{'xyz'[j]}$ [{unit}]")
        ax.set_xlabel("method [-]")
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside upper center", frameon=False)
    return fig
