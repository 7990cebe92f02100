"""The book's figures, one module per chapter, so that the chapters show the algorithm, not the
styling. Every function returns the matplotlib ``Figure`` it drew; axes carry units.

The figures of the first two chapters are importable from here directly.
"""

from magcal_lite.plotting import _display
from magcal_lite.plotting.sensors_field import (
    plot_correction_residuals,
    plot_dipole_components,
    plot_field_comparison,
    plot_heading_errors,
    plot_point_clouds,
)

__all__ = [
    "plot_point_clouds",
    "plot_correction_residuals",
    "plot_dipole_components",
    "plot_field_comparison",
    "plot_heading_errors",
]

_display.register()  # in a page's kernel: every figure's PNG records its smallest text size
