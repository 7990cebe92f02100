"""What the figure modules share: the column they are drawn for, the panel limit, input checks."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite._validation import as_float_array, as_vectors

#: Width of the book's text column, in. At 1366 px the column shows an image at most about
#: 740 px wide; a figure drawn 7.2 in wide at the pages' 100 dpi is about 730 px (its tight
#: bounding box), so it is shown at its natural size and 10 pt text stays 13.9 px on screen.
COLUMN_IN = 7.2

#: More panels than this do not fit the text column legibly.
MAX_PANELS = 4


def panel_count(count: int, name: str, most: int = MAX_PANELS) -> int:
    """``count`` panels for the figure, or a ValueError naming the argument ``name`` they come from.

    Raises
    ------
    ValueError
        When ``count`` is not 1 ... ``most``: a figure of the column holds at most four panels.
    """
    if not 1 <= count <= most:
        raise ValueError(f"{name} gives {count} panels; a figure of the text column holds 1 to {most} "
                         f"(draw the rest in a second figure)")
    return count


def labelled_curves(
    x: ArrayLike, x_name: str, curves: Mapping[str, ArrayLike], name: str, *, vectors: bool = False,
    allow_nan: bool = False,
) -> tuple[NDArray[np.float64], dict[str, NDArray[np.float64]]]:
    """Check a 1-D abscissa and a mapping of label to curves with one value (or 3-vector) per point.

    Raises
    ------
    ValueError
        Naming ``x_name`` or ``name[label]`` when a shape does not fit or a value is not finite.
    """
    x = as_float_array(x, x_name)
    if x.ndim != 1:
        raise ValueError(f"{x_name} must be 1-D; got shape {x.shape}")
    if not isinstance(curves, Mapping) or not curves:
        raise ValueError(f"{name} must be a non-empty mapping of label to values")
    out = {}
    for label, y in curves.items():
        key = f"{name}[{label!r}]"
        y = as_vectors(y, key) if vectors else as_float_array(y, key, allow_nan=allow_nan)
        if y.shape[:1] != x.shape or (not vectors and y.ndim != 1):
            raise ValueError(f"{key} has shape {y.shape}; expected {x.shape[0]} values to match {x_name}")
        out[str(label)] = y
    return x, out
