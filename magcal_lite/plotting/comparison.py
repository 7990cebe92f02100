"""Figures of the chapter "The comparison, rerun" (``book/comparison.md``), and the result tables of the estimation chapters.

Every plotting function returns the matplotlib ``Figure`` it drew; axes carry units.
``markdown_table`` here is :func:`magcal_lite.tables.markdown_table`, the course's one helper for
showing a small table of results as Markdown.
"""

from __future__ import annotations

from collections.abc import Mapping

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from magcal_lite._validation import as_float_array
from magcal_lite.plotting._common import COLUMN_IN

__all__ = ["plot_bias_summary", "plot_heading_errors", "plot_rmse_ratio"]

_AXES = ("$b_x$", "$b_y$", "$b_z$")


def _three(value: ArrayLike, name: str) -> np.ndarray:
    arr = as_float_array(value, name)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,) (G); got {arr.shape}")
    return arr


def plot_bias_summary(summaries: Mapping[str, object], true_bias_G: ArrayLike, crlb_sd_G: ArrayLike, *,
                      title: str | None = None) -> Figure:
    """Each method's mean bias error +/- its trials' sd per axis, against the CRLB band, G.

    Parameters
    ----------
    summaries : mapping of str to MethodSummary
        From :func:`magcal_lite.comparison.run_estimation_table` (``"truth"`` is labelled
        "attitude known").
    true_bias_G, crlb_sd_G : array_like, shape (3,)
    title : str, optional
        A title over the three panels (which table, how many trials), for a figure that stands
        alone, as the command line's do; a book figure has its caption instead. The legend
        sits above the panels.
    """
    if not isinstance(summaries, Mapping) or not summaries:
        raise ValueError("summaries must be a non-empty mapping of method name to MethodSummary")
    b, crlb = _three(true_bias_G, "true_bias_G"), _three(crlb_sd_G, "crlb_sd_G")
    fig, axes = plt.subplots(1, 3, figsize=(COLUMN_IN, 3.8), sharey=False, layout="constrained")
    names = list(summaries)
    for i, ax in enumerate(axes):
        ax.axhspan(-crlb[i], crlb[i], color="0.85", label="CRLB $\\pm 1\\sigma$")
        for j, name in enumerate(names):
            s = summaries[name]
            if not hasattr(s, "mean") or not hasattr(s, "sd"):
                raise TypeError(f"summaries[{name!r}] must be a MethodSummary; got {type(s).__name__}")
            ax.errorbar([j], [s.mean[i] - b[i]], yerr=[s.sd[i]], fmt="o", capsize=4,
                        label="attitude known" if name == "truth" else name)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xticks(range(len(names)), ["known" if n == "truth" else n for n in names], rotation=30, fontsize=9)
        ax.set_title(_AXES[i])
        ax.set_ylabel("estimate - true bias [G]")
    # One legend above the panels, outside them: inside, it would cover an error bar.
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside upper center",
               ncols=min(len(names) + 1, 3), frameon=False)
    _title(fig, title)
    return fig


def _title(fig: Figure, title: str | None) -> None:
    if title is not None:
        if not isinstance(title, str) or not title.strip():
            raise ValueError(f"title must be a non-empty string; got {title!r}")
        fig.suptitle(title, fontsize=10)
    if fig.get_layout_engine() is None:
        fig.tight_layout()


def plot_rmse_ratio(ratios: Mapping[str, ArrayLike]) -> Figure:
    """RMS error over the CRLB sd per axis for each method (dimensionless; 1 is the bound), log scale."""
    if not isinstance(ratios, Mapping) or not ratios:
        raise ValueError("ratios must be a non-empty mapping of method name to three ratios")
    fig, ax = plt.subplots(figsize=(COLUMN_IN, 3.8), layout="constrained")
    names = list(ratios)
    width = 0.8 / 3
    for i in range(3):
        vals = [_three(ratios[n], f"ratios[{n!r}]")[i] for n in names]
        ax.bar(np.arange(len(names)) + (i - 1) * width, vals, width, label=_AXES[i])
    ax.axhline(1.0, color="k", ls="--", lw=1, label="CRLB")
    ax.set_yscale("log")
    ax.set_xticks(range(len(names)), names, rotation=25, fontsize=8)
    ax.set_ylabel("RMS error / CRLB sd [-]")
    fig.legend(*ax.get_legend_handles_labels(), loc="outside upper center", ncols=4, frameon=False)
    return fig


def plot_heading_errors(rms_deg: Mapping[str, ArrayLike], *, title: str | None = None) -> Figure:
    """Histograms of per-trial RMS heading errors after the ANN (Table 5.1's last column), deg; ``title`` optional."""
    if not isinstance(rms_deg, Mapping) or not rms_deg:
        raise ValueError("rms_deg must be a non-empty mapping of label to per-trial RMS errors (deg)")
    fig, ax = plt.subplots(figsize=(6, 3.6), layout="constrained")
    for label, v in rms_deg.items():
        arr = as_float_array(v, f"rms_deg[{label!r}]")
        if arr.ndim != 1 or arr.size == 0:
            raise ValueError(f"rms_deg[{label!r}] must be a 1-D array of per-trial errors; got shape {arr.shape}")
        ax.hist(arr, bins=20, alpha=0.6, density=True, label=f"{label} ({arr.size} trials)")
    ax.set_xlabel("RMS heading error per trial [deg]")
    ax.set_ylabel("density [1/deg]")
    fig.legend(*ax.get_legend_handles_labels(), loc="outside upper center", ncols=2, frameon=False)
    _title(fig, title)
    return fig
