"""Figures and tables of the chapter "What a calibrated magnetometer is for"
(``book/attitude_determination.md``).

Every figure is drawn for the book's text column (``COLUMN_IN`` wide, at 100 dpi) and returns
the matplotlib ``Figure``; axes carry units. The page's tables come from
:func:`magcal_lite.tables.markdown_table`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Ellipse
from matplotlib.ticker import FuncFormatter
from numpy.typing import ArrayLike

from magcal_lite._validation import as_float_array
from magcal_lite.plotting._common import COLUMN_IN, labelled_curves, panel_count

__all__ = ["plot_attitude_error_orbit", "plot_error_cloud", "plot_dipole_falloff",
           "plot_filter_attitude_errors"]

DPI = 100
TICK_PT = 9          # 12.5 px at 100 dpi: above the 9 px floor on screen
LABEL_PT = 10


def _style(ax: plt.Axes) -> None:
    """Font sizes for the column: ticks at TICK_PT, labels and title at LABEL_PT, legend at TICK_PT.

    Set on the axes (not through ``plt.rc_context``, whose exit can reset the backend and lose the
    figure in a notebook).
    """
    ax.tick_params(labelsize=TICK_PT)
    ax.xaxis.label.set_size(LABEL_PT)
    ax.yaxis.label.set_size(LABEL_PT)
    ax.title.set_size(LABEL_PT)
    legend = ax.get_legend()
    if legend is not None:
        for text in legend.get_texts():
            text.set_fontsize(TICK_PT)


def _finish(fig: Figure) -> Figure:
    """Style every axes of ``fig`` for the column and lay it out."""
    for ax in fig.axes:
        _style(ax)
    fig.tight_layout()
    return fig


def _shade(ax: plt.Axes, u: np.ndarray, dark: np.ndarray, label: str | None) -> None:
    """Shade the runs of ``dark`` samples along ``u``."""
    step = float(np.median(np.diff(u))) if u.size > 1 else 1.0
    edges = np.flatnonzero(np.diff(np.concatenate([[0], dark.astype(int), [0]])))
    for k, (a, b) in enumerate(zip(edges[::2], edges[1::2])):
        ax.axvspan(u[a] - step / 2, u[b - 1] + step / 2, color="0.88", lw=0, label=label if k == 0 else None)


def plot_attitude_error_orbit(u_deg: ArrayLike, panels: Mapping[str, Mapping[str, ArrayLike]],
                              sunlit: ArrayLike) -> Figure:
    """Attitude error (deg, log scale) against the argument of latitude, one panel per group of curves.

    Parameters
    ----------
    u_deg : array_like, shape (n,)
    panels : mapping of panel title to a mapping of label to errors (n,), deg
        Values in eclipse are not drawn (no sun sensor there); the eclipse is shaded.
    sunlit : array_like of bool, shape (n,)
    """
    if not isinstance(panels, Mapping) or not panels:
        raise ValueError("panels must be a non-empty mapping of title to curves")
    panel_count(len(panels), "panels")
    lit = np.asarray(sunlit, dtype=bool)
    u = as_float_array(u_deg, "u_deg")
    if lit.shape != u.shape:
        raise ValueError(f"sunlit must have shape {u.shape}; got {lit.shape}")
    fig, axes = plt.subplots(len(panels), 1, figsize=(COLUMN_IN, 2.9 * len(panels)), dpi=DPI,
                             sharex=True, squeeze=False)
    for ax, (title, curves) in zip(axes[:, 0], panels.items()):
        u, checked = labelled_curves(u_deg, "u_deg", curves, f"panels[{title!r}]")
        _shade(ax, u, ~lit, "eclipse")
        styles = ("-", "--", ":", "-.")
        top = 0.0
        for k, (label, y) in enumerate(checked.items()):
            ax.plot(u, np.where(lit, y, np.nan), lw=1.5, ls=styles[k % len(styles)], label=label)
            top = max(top, float(np.nanmax(np.where(lit, y, np.nan))))
        ax.set_yscale("log")
        if top > 0:
            ax.set_ylim(top=top * 30)            # room for the legend above the curves
        ax.set_ylabel("attitude error [deg]")
        ax.set_title(title, loc="left")
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(loc="upper left", ncol=2, framealpha=0.9)
    axes[-1, 0].set_xlabel("argument of latitude u [deg]")
    axes[-1, 0].set_xlim(u.min() - 0.5, u.max() + 0.5)
    return _finish(fig)


def plot_error_cloud(errors_rad: ArrayLike, covariance_rad2: ArrayLike, *, frame: ArrayLike | None = None,
                     axis_names: Sequence[str] = ("x", "y", "z"), n_sigma: float = 3.0) -> Figure:
    """Monte Carlo attitude errors (arcmin) in two planes, with the predicted ``n_sigma`` ellipses.

    Parameters
    ----------
    errors_rad : array_like, shape (N, 3)
        Error rotation vectors of N trials, rad, body frame.
    covariance_rad2 : array_like, shape (3, 3)
        The predicted covariance, rad^2, body frame.
    frame : array_like, shape (3, 3), optional
        Rows: the unit axes to show the errors along (default: the body axes).
    axis_names : three str
        Names of those axes, for the labels.
    """
    e = as_float_array(errors_rad, "errors_rad")
    P = as_float_array(covariance_rad2, "covariance_rad2")
    if e.ndim != 2 or e.shape[1] != 3:
        raise ValueError(f"errors_rad must have shape (N, 3); got {e.shape}")
    if P.shape != (3, 3):
        raise ValueError(f"covariance_rad2 must have shape (3, 3); got {P.shape}")
    R = np.eye(3) if frame is None else as_float_array(frame, "frame")
    if R.shape != (3, 3) or np.abs(R @ R.T - np.eye(3)).max() > 1e-9:
        raise ValueError("frame must hold three orthonormal rows")
    if len(axis_names) != 3:
        raise ValueError("axis_names must name three axes")
    e, P = e @ R.T, R @ P @ R.T
    to_arcmin = 60 * 180 / np.pi
    fig, axes = plt.subplots(1, 2, figsize=(COLUMN_IN, 3.3), dpi=DPI)
    for ax, (i, j) in zip(axes, ((0, 1), (1, 2))):
        ax.plot(e[:, i] * to_arcmin, e[:, j] * to_arcmin, ".", ms=2, alpha=0.3, color="C0", label="Monte Carlo")
        w, V = np.linalg.eigh(P[np.ix_([i, j], [i, j])])
        angle = np.degrees(np.arctan2(V[1, 1], V[0, 1]))
        ax.add_patch(Ellipse((0, 0), 2 * n_sigma * np.sqrt(w[1]) * to_arcmin, 2 * n_sigma * np.sqrt(w[0]) * to_arcmin,
                             angle=angle, fill=False, color="C3", lw=1.6, label=f"predicted {n_sigma:g}$\\sigma$"))
        ax.set_xlabel(f"about {axis_names[i]} [arcmin]")
        ax.set_ylabel(f"about {axis_names[j]} [arcmin]")
        ax.grid(True, alpha=0.3)
    # above the left panel, outside it: inside, any corner holds Monte Carlo points
    axes[0].legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), ncols=2, markerscale=4, frameon=False)
    return _finish(fig)


def plot_dipole_falloff(distance_m: ArrayLike, fields_nT: Mapping[str, ArrayLike], *, goal_nT: float,
                        marks_m: Sequence[float] = (0.5, 1.0)) -> Figure:
    """A spacecraft dipole's field against distance (log-log, nT, m), with a goal and boom lengths marked."""
    r, curves = labelled_curves(distance_m, "distance_m", fields_nT, "fields_nT")
    if np.any(r <= 0):
        raise ValueError("distance_m must be positive")
    fig, ax = plt.subplots(figsize=(COLUMN_IN, 3.4), dpi=DPI)
    for label, b in curves.items():
        ax.loglog(r, b, lw=1.6, label=label)
    ax.axhline(goal_nT, color="k", ls="--", lw=1, label=f"goal {goal_nT:.3g} nT")
    for m in marks_m:
        ax.axvline(m, color="0.5", ls=":", lw=1)
        ax.text(m, ax.get_ylim()[1], f" {m:g} m", va="top", ha="left", fontsize=9, color="0.3")
    ax.set_xlabel("distance from the dipole [m]")
    ax.set_ylabel("largest field [nT]")
    ax.grid(True, which="both", alpha=0.25)
    ax.legend(loc="lower left")
    return _finish(fig)


def plot_filter_attitude_errors(t_s: ArrayLike, errors_deg: Mapping[str, ArrayLike]) -> Figure:
    """RMS attitude error over trials (deg, log scale) against time (s), one line per filter.

    Errors must be positive (a log scale); leave out a first step that starts at the truth.
    """
    t, curves = labelled_curves(t_s, "t_s", errors_deg, "errors_deg")
    for label, e in curves.items():
        if np.any(e <= 0):
            raise ValueError(f"errors_deg[{label!r}] must be positive for the log scale")
    fig, ax = plt.subplots(figsize=(COLUMN_IN, 3.4), dpi=DPI)
    for label, e in curves.items():
        ax.semilogy(t, e, lw=1.4, label=label)
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(FuncFormatter(lambda v, _: f"{v:g}" if f"{v:g}"[0] in "25" else ""))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("attitude error, RMS over trials [deg]")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(loc="lower right")
    return _finish(fig)
