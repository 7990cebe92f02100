"""Figures and tables of the chapter "The unscented filter and real-time calibration without
attitude" (``book/ukf.md``).

Every figure is drawn for the book's text column (``COLUMN_IN`` wide) and returned as the
matplotlib ``Figure``; axes carry units. The page's tables come from
:func:`magcal_lite.tables.markdown_table`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FixedLocator, NullLocator
from numpy.typing import ArrayLike

from magcal_lite._validation import as_float_array
from magcal_lite.plotting._common import COLUMN_IN, panel_count

__all__ = ["plot_transform_check", "plot_calibration_run", "plot_consistency_runs",
           "plot_bounds"]

def _math(name: str) -> str:
    """A parameter name such as "D_xy" as mathtext, $D_{xy}$."""
    base, _, sub = name.partition("_")
    return f"${base}_{{{sub}}}$" if sub else name


def _curve(values: ArrayLike, name: str, shape: tuple[int, ...]) -> np.ndarray:
    v = as_float_array(values, name, allow_nan=True)
    if v.shape != shape:
        raise ValueError(f"{name} must have shape {shape}; got {v.shape}")
    return v


def plot_transform_check(ratio: ArrayLike, errors: Mapping[str, Mapping[str, ArrayLike]],
                         sampling: Mapping[str, ArrayLike]) -> Figure:
    """Relative errors of a propagated mean and standard deviation against the input's spread.

    Parameters
    ----------
    ratio : array_like, shape (k,)
        The input's standard deviation over its mean's length, ``sigma/|mu|``, dimensionless.
    errors : mapping
        Method (e.g. "unscented", "linearised") to {"mean": (k,), "sd": (k,)}: the absolute
        relative error against Monte Carlo, dimensionless.
    sampling : mapping
        {"mean": (k,), "sd": (k,)}: two standard errors of the Monte Carlo itself, drawn as a band.
    """
    r = as_float_array(ratio, "ratio")
    if r.ndim != 1 or np.any(r <= 0):
        raise ValueError(f"ratio must be 1-D and positive; got shape {r.shape}")
    if not isinstance(errors, Mapping) or not errors:
        raise ValueError("errors must be a non-empty mapping of method to {'mean': ..., 'sd': ...}")
    fig, axes = plt.subplots(1, 2, figsize=(COLUMN_IN, 3.3), sharex=True, layout="constrained")
    for ax, key, title in zip(axes, ("mean", "sd"), ("mean", "standard deviation")):
        band = _curve(sampling[key], f"sampling[{key!r}]", r.shape)
        ax.fill_between(r, 1e-17, band, color="0.85", label="Monte Carlo noise (2 SE)")
        low = band.min()
        for j, (label, curves) in enumerate(errors.items()):
            v = np.maximum(_curve(curves[key], f"errors[{label!r}][{key!r}]", r.shape), 1e-16)
            ax.loglog(r, v, "o-", color=f"C{j}", ms=4, lw=1.2, label=label)
            low = min(low, v.min())
        ax.set(xlabel=r"$\sigma/|\mu|$ [-]", ylabel="relative error [-]", title=title,
               ylim=(0.5 * low, None))
        ax.grid(alpha=0.3, which="both")
    # above the panels: inside, the legend would sit on the Monte Carlo band
    fig.legend(*axes[1].get_legend_handles_labels(), loc="outside upper center", ncols=3,
               frameon=False)
    return fig


def plot_calibration_run(t_h: ArrayLike, runs: Mapping[str, tuple[ArrayLike, ArrayLike]], truth: ArrayLike,
                         bound_sd: ArrayLike, names: Sequence[str], panels: Sequence[int],
                         batch: ArrayLike | None = None, units: Sequence[str] | None = None) -> Figure:
    """Estimation errors with each filter's own +/-2 sigma against time, for a few parameters.

    The y axis is linear within one Cramér-Rao standard deviation of zero and logarithmic
    beyond (symlog), so that both the prior's thousands of nT and the final few nT show.

    Parameters
    ----------
    t_h : array_like, shape (steps,)
        Time, h.
    runs : mapping
        Filter label to (estimates (steps, p), standard deviations (steps, p)).
    truth, bound_sd : array_like, shape (p,)
        True parameters and the Cramér-Rao standard deviations (dashed lines at +/-2 sigma).
    names : sequence of str
        The p parameter names.
    panels : sequence of int
        Which parameters to draw, one panel each: one to four (what the column holds).
    batch : array_like, shape (p,), optional
        The batch estimate, whose error is marked at the end of the run.
    units : sequence of str, optional
        Unit of each parameter ("nT", "-").

    Raises
    ------
    ValueError
        When ``panels`` names no parameter or more than four, or a parameter index out of range.
    """
    t = as_float_array(t_h, "t_h")
    th = as_float_array(truth, "truth")
    sd_b = as_float_array(bound_sd, "bound_sd")
    p = th.size
    if t.ndim != 1 or sd_b.shape != (p,) or len(names) != p or not runs:
        raise ValueError("t_h must be 1-D, bound_sd and names must match truth, runs non-empty")
    units = list(units) if units is not None else ["-"] * p
    panels = list(panels)
    panel_count(len(panels), "panels")
    if any(isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < p for i in panels):
        raise ValueError(f"panels must hold parameter indices 0 ... {p - 1}; got {panels}")
    rows = (len(panels) + 1) // 2
    fig, axes = plt.subplots(rows, 2, figsize=(COLUMN_IN, 2.4 * rows + 0.6), sharex=True, squeeze=False)
    for ax, i in zip(axes.flat, panels):
        for j, (label, (x, sd)) in enumerate(runs.items()):
            x = _curve(x, f"runs[{label!r}] estimates", (t.size, p))
            sd = _curve(sd, f"runs[{label!r}] sd", (t.size, p))
            ax.fill_between(t, -2 * sd[:, i], 2 * sd[:, i], color=f"C{j}", alpha=0.18, lw=0,
                            label=f"{label}: its own ±2σ")
            ax.plot(t, x[:, i] - th[i], color=f"C{j}", lw=0.9, label=f"{label}: error")
        for sign in (-2, 2):
            ax.axhline(sign * sd_b[i], color="k", ls="--", lw=0.8, label="Cramér–Rao ±2σ" if sign > 0 else None)
        if batch is not None:
            bt = as_float_array(batch, "batch")
            ax.plot(t[-1], bt[i] - th[i], "k*", ms=9, label="batch error")
        ax.set_yscale("symlog", linthresh=sd_b[i])
        lo, hi = ax.get_ylim()
        decades = 10.0 ** np.arange(np.ceil(np.log10(2 * sd_b[i])), np.floor(np.log10(max(-lo, hi))) + 1)
        decades = decades[::max(1, int(np.ceil(decades.size / 3)))]        # at most three a side
        ax.yaxis.set_major_locator(FixedLocator(np.r_[-decades[::-1], 0.0, decades]))
        ax.yaxis.set_minor_locator(NullLocator())
        ax.set(ylabel=f"{_math(names[i])} error [{units[i]}]")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [h]")
    for ax in axes.flat[len(panels):]:
        ax.set_visible(False)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.1 if rows > 1 else 0.18, 1, 1))
    return fig


def plot_consistency_runs(t_h: ArrayLike, panels: Mapping[str, Mapping[str, ArrayLike]],
                          bounds: Mapping[str, tuple[float, float]]) -> Figure:
    """Monte Carlo averaged NEES / NIS against time, one panel per statistic, with 95 % bounds.

    ``panels`` maps a statistic ("NEES", "NIS") to labelled curves of shape (steps,); ``bounds``
    maps it to its (lower, upper) bounds. Time in hours.
    """
    t = as_float_array(t_h, "t_h")
    if t.ndim != 1:
        raise ValueError(f"t_h must be 1-D, one time per step, h; got shape {t.shape}")
    if not isinstance(panels, Mapping) or not panels or set(bounds) != set(panels):
        raise ValueError("panels must be a non-empty mapping, and bounds must give (lower, upper) for each")
    panel_count(len(panels), "panels", most=2)  # side by side: two fit the column
    fig, axes = plt.subplots(1, len(panels), figsize=(COLUMN_IN, 3.3), squeeze=False,
                             layout="constrained")
    for ax, (title, curves) in zip(axes[0], panels.items()):
        for j, (label, values) in enumerate(curves.items()):
            ax.semilogy(t, _curve(values, f"panels[{title!r}][{label!r}]", t.shape), color=f"C{j}", lw=1.0,
                        label=str(label))
        lo, hi = bounds[title]
        ax.axhline(lo, color="k", ls="--", lw=1, label="95 % bounds")
        ax.axhline(hi, color="k", ls="--", lw=1)
        ax.set(xlabel="time [h]", ylabel=f"average {title} [-]")
        ax.grid(alpha=0.3, which="both")
    fig.legend(*axes[0][0].get_legend_handles_labels(), loc="outside upper center",
               ncols=4, frameon=False)
    return fig


def plot_bounds(names: Sequence[str], bounds: Mapping[str, ArrayLike], prior_sd: ArrayLike) -> Figure:
    """Cramér-Rao standard deviation over the prior's, per parameter, for several data spans (log bars)."""
    prior = as_float_array(prior_sd, "prior_sd")
    if prior.shape != (len(names),) or np.any(prior <= 0) or not bounds:
        raise ValueError("prior_sd must hold one positive value per name, and bounds must be non-empty")
    fig, ax = plt.subplots(figsize=(COLUMN_IN, 3.0))
    width = 0.8 / len(bounds)
    pos = np.arange(len(names))
    for j, (label, sd) in enumerate(bounds.items()):
        v = _curve(sd, f"bounds[{label!r}]", prior.shape) / prior
        ax.bar(pos + (j - (len(bounds) - 1) / 2) * width, v, width, color=f"C{j}", label=label)
    ax.axhline(1.0, color="k", ls="--", lw=1, label="the prior's σ")
    ax.set_yscale("log")
    ax.set_xticks(pos, [_math(n) for n in names])
    ax.set(ylabel="Cramér–Rao σ / prior σ [-]")
    ax.grid(alpha=0.3, axis="y", which="both")
    ax.legend(fontsize=8, ncol=len(bounds) + 1, loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False)
    fig.tight_layout()
    return fig
