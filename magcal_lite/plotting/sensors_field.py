"""Figures of the chapters "Spacecraft magnetometers and their errors" and "The Earth's field along the orbit, and heading".

Every function returns the matplotlib ``Figure`` it drew; axes carry units.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator
from numpy.typing import ArrayLike

from magcal_lite._validation import as_vectors
from magcal_lite.plotting._common import COLUMN_IN, labelled_curves

__all__ = [
    "plot_point_clouds",
    "plot_correction_residuals",
    "plot_dipole_components",
    "plot_field_comparison",
    "plot_heading_errors",
]


def plot_point_clouds(
    clouds: Mapping[str, ArrayLike], unit: str, radius: float | None = None, view: str = "3d"
) -> Figure:
    """Labelled clouds of field vectors (each (n, 3)), one panel each, two a row (at most four).

    ``view="3d"`` draws each cloud in 3-D; ``view="xy"`` its projection on the x-y plane, where
    ``radius`` adds the circle of that radius about the origin (the true sphere's outline) and
    marks each cloud's mid-range centre. All panels share one scale. The figure is drawn for the
    book's text column (``COLUMN_IN`` wide), so that its labels keep matplotlib's default size.
    """
    if not isinstance(clouds, Mapping) or not clouds or len(clouds) > 4:
        raise ValueError("clouds must be a mapping of one to four labels to (n, 3) arrays")
    if view not in ("3d", "xy"):
        raise ValueError(f"view must be '3d' or 'xy'; got {view!r}")
    clouds = {str(k): as_vectors(v, f"clouds[{k!r}]") for k, v in clouds.items()}
    if any(c.ndim != 2 for c in clouds.values()):
        raise ValueError("clouds must hold arrays of shape (n, 3)")
    n = len(clouds)
    cols = min(n, 2)
    rows = -(-n // cols)
    fig = plt.figure(figsize=(COLUMN_IN, 3.6 * rows), layout="constrained")
    everything = np.concatenate(list(clouds.values()))
    lim = np.abs(everything).max() * 1.05
    ticks = MaxNLocator(nbins=4, symmetric=True).tick_values(-lim, lim)
    ticks = ticks[np.abs(ticks) < lim]                    # round values inside the panel
    circle = np.linspace(0.0, 2 * np.pi, 200)
    for k, (label, cloud) in enumerate(clouds.items()):
        c = np.asarray(cloud)
        if view == "3d":
            ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
            ax.scatter(c[:, 0], c[:, 1], c[:, 2], s=2, c=c[:, 2], cmap="viridis")
            ax.set(xlim=(-lim, lim), ylim=(-lim, lim), zlim=(-lim, lim), xticks=ticks, yticks=ticks,
                   zticks=ticks)
            ax.set_title(label)
            ax.set_xlabel(f"$m_x$ [{unit}]", labelpad=12)
            ax.set_ylabel(f"$m_y$ [{unit}]", labelpad=12)
            ax.set_zlabel(f"$m_z$ [{unit}]", labelpad=12)
            ax.set_box_aspect((1, 1, 1), zoom=0.85)
            continue
        flat = fig.add_subplot(rows, cols, k + 1)
        flat.scatter(c[:, 0], c[:, 1], s=1, color="C0", alpha=0.5, label="readings")
        if radius is not None:
            flat.plot(radius * np.cos(circle), radius * np.sin(circle), "k--", lw=1, label="true sphere")
            centre = (c.max(axis=0) + c.min(axis=0)) / 2
            flat.plot(centre[0], centre[1], "r+", ms=10, mew=2, label="centre")
        flat.set(xlim=(-lim, lim), ylim=(-lim, lim), aspect="equal", xticks=ticks, yticks=ticks)
        flat.set_title(f"{label}\nx-y projection")  # two lines: a long label stays in the panel
        flat.set_xlabel(f"$m_x$ [{unit}]")
        flat.set_ylabel(f"$m_y$ [{unit}]")
        flat.grid(alpha=0.3)
    if view == "xy":  # one legend above the panels: in a corner it would cover readings
        legend = fig.legend(*fig.axes[0].get_legend_handles_labels(), loc="outside upper center",
                            ncols=3, frameon=False)
        legend.legend_handles[0].set_sizes([20])  # the readings' dot, large enough to see
    return fig


def plot_correction_residuals(angle_deg: ArrayLike, residuals: Mapping[str, ArrayLike], unit: str) -> Figure:
    """Residual ``|corrected - true|`` against a sweep angle, one line per correction."""
    angle_deg, residuals = labelled_curves(angle_deg, "angle_deg", residuals, "residuals", allow_nan=True)
    fig, ax = plt.subplots(figsize=(7, 3.4))
    for label, r in residuals.items():
        ax.plot(angle_deg, r, label=label)
    ax.set_xlabel("rotation angle about the body z axis [deg]")
    ax.set_ylabel(f"residual |B corrected - B true| [{unit}]")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), ncols=len(residuals), frameon=False, fontsize=8)
    fig.tight_layout()
    return fig


def plot_dipole_components(u_deg: ArrayLike, field: ArrayLike, unit: str, figure_numbers: Sequence[str] = ("2.1", "2.2", "2.3")) -> Figure:
    """The three components of eq. 2.1 against u, one panel each (the thesis's Figs 2.1-2.3).

    Three panels side by side, drawn for the text column; u is the argument of latitude.
    """
    u_deg, checked = labelled_curves(u_deg, "u_deg", {"eq. 2.1": field}, "field", vectors=True)
    f = checked["eq. 2.1"]
    fig, axes = plt.subplots(1, 3, figsize=(COLUMN_IN, 3.0), sharex=True, layout="constrained")
    names = ("x, along track", "y, orbit normal", "z, radial up")
    for ax, k, name, num in zip(axes, range(3), names, figure_numbers):
        ax.plot(u_deg, f[:, k], color=f"C{k}")
        ax.set_title(f"$M_{'xyz'[k]}$, {name}\n(thesis Fig. {num})")
        ax.set_xlabel("u [deg]")
        ax.set_ylabel(f"field [{unit}]")
        ax.set_xticks([0, 120, 240, 360])
        ax.grid(alpha=0.3)
    return fig


def plot_field_comparison(u_deg: ArrayLike, models: Mapping[str, ArrayLike], direction_error_deg: Mapping[str, ArrayLike]) -> Figure:
    """Orbit-frame components of several field models (nT), and their direction errors (deg).

    A 2 x 2 grid drawn for the book's text column: the three components, then the direction
    errors against IGRF-14; one legend for the models below the grid (a model keeps its colour in
    every panel when ``direction_error_deg`` uses its label; otherwise they follow in order).
    """
    _, models = labelled_curves(u_deg, "u_deg", models, "models", vectors=True)
    u_deg, direction_error_deg = labelled_curves(u_deg, "u_deg", direction_error_deg, "direction_error_deg", allow_nan=True)
    fig, axes = plt.subplots(2, 2, figsize=(COLUMN_IN, 6.2), layout="constrained")
    axes = axes.ravel()
    colour = {label: f"C{j}" for j, label in enumerate(models)}
    for label, f in models.items():
        f = np.asarray(f)
        for k in range(3):
            axes[k].plot(u_deg, f[:, k], label=label, color=colour[label], lw=1.2)
    for k, name in enumerate(("x, along track", "y, orbit normal", "z, radial up")):
        axes[k].set_title(name)
        axes[k].set_ylabel("field [nT]")
    for j, (label, e) in enumerate(direction_error_deg.items(), start=1):
        axes[3].plot(u_deg, e, label=label, color=colour.get(label, f"C{j}"), lw=1.2)
    axes[3].set_title("direction error against IGRF-14")
    axes[3].set_ylabel("angle [deg]")
    for ax in axes:
        ax.set_xlabel("argument of latitude u [deg]")
        ax.set_xticks([0, 90, 180, 270, 360])
        ax.grid(alpha=0.3)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncols=2, frameon=False)
    return fig


def plot_heading_errors(heading_deg: ArrayLike, errors: Mapping[str, ArrayLike]) -> Figure:
    """Heading error (deg) against true heading (deg), one line per error source."""
    heading_deg, errors = labelled_curves(heading_deg, "heading_deg", errors, "errors", allow_nan=True)
    fig, ax = plt.subplots(figsize=(7, 3.6), layout="constrained")
    for label, e in errors.items():
        ax.plot(heading_deg, e, label=label)
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xlabel("true magnetic heading [deg]")
    ax.set_ylabel("heading error [deg]")
    ax.set_xticks(np.arange(0, 361, 45))
    ax.grid(alpha=0.3)
    columns = len(errors) if len(errors) <= 3 else -(-len(errors) // 2)  # four: two rows of two
    fig.legend(*ax.get_legend_handles_labels(), loc="outside upper center", ncols=columns, frameon=False)
    return fig
