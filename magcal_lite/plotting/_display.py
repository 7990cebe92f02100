"""How the book's pages show a figure: a PNG that records the size of its smallest tick label.

The book's layout check (``tests/layout_audit.py``, rule ``small-figure-text``) computes the
on-screen size of a figure's tick labels from their size in points, the PNG's resolution and
the width the page shows it at. The size in points is measured here, on the drawn figure, and
written into the PNG as the text chunk ``magcal:tick_label_pt``. Importing
``magcal_lite.plotting`` inside IPython (a page's kernel) registers :func:`figure_png` as the
PNG formatter of matplotlib figures, in place of the inline backend's own.
"""

from __future__ import annotations

import base64
import importlib
import struct
from typing import Any

import matplotlib
from matplotlib.figure import Figure
from matplotlib.text import Text

#: The PNG text chunk that holds the smallest tick label's size, in points.
TICK_PT_KEY = "magcal:tick_label_pt"

_INLINE = ("inline", "module://matplotlib_inline.backend_inline")


def _shown(text: Text) -> bool:
    return bool(text.get_visible() and text.get_text().strip())


def smallest_tick_label_pt(fig: Figure) -> float | None:
    """The font size (pt) of the smallest tick label drawn on ``fig``.

    Every visible axes is read (3-D axes with their z axis, colour bars included), major and
    minor ticks, after the figure is drawn, so that the labels are those the locators chose.
    A figure without a single tick label (a diagram) gives the size of its smallest visible
    text instead; a figure without any text gives None.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    """
    if not isinstance(fig, Figure):
        raise TypeError(f"fig must be a matplotlib Figure; got {type(fig).__name__}")
    fig.draw_without_rendering()
    sizes = []
    for ax in fig.get_axes():
        if not ax.get_visible() or not ax.axison:
            continue
        axes = [ax.xaxis, ax.yaxis] + ([ax.zaxis] if hasattr(ax, "zaxis") else [])
        for axis in axes:
            if not axis.get_visible():
                continue
            for minor in (False, True):
                sizes += [t.get_fontsize() for t in axis.get_ticklabels(minor=minor) if _shown(t)]
    if not sizes:
        sizes = [t.get_fontsize() for t in fig.findobj(Text) if _shown(t)]
    return float(min(sizes)) if sizes else None


def figure_png(fig: Figure, **kwargs: Any) -> str | None:
    """``fig`` as a base64 PNG (what IPython's PNG formatter returns) that records its tick size.

    Drawn as the inline backend draws it (its ``print_figure_kwargs``, ``bbox_inches="tight"`` by
    default), with ``magcal:tick_label_pt`` = :func:`smallest_tick_label_pt` among the PNG's text
    chunks. None for an empty figure, as the inline backend.
    """
    from IPython.core.pylabtools import print_figure

    options: dict[str, Any] = {"bbox_inches": "tight"}
    try:
        from matplotlib_inline.config import InlineBackend

        options.update(InlineBackend.instance().print_figure_kwargs)
    except ImportError:  # pragma: no cover - ipykernel always brings matplotlib-inline
        pass
    options.update(kwargs)
    metadata = dict(options.pop("metadata", None) or {})
    pt = smallest_tick_label_pt(fig)
    if pt is not None:
        metadata[TICK_PT_KEY] = f"{pt:g}"
    data = print_figure(fig, "png", metadata=metadata, **options)
    if data is None:
        return None
    return base64.b64encode(data).decode("ascii") if isinstance(data, bytes) else data


def register(shell: Any = None) -> bool:
    """Make ``shell`` (the running IPython, by default) show figures through :func:`figure_png`.

    The inline backend installs its own PNG formatter when it is first loaded, so it is loaded
    first. Returns False outside IPython (a script or a test: nothing to register).
    """
    if shell is None:
        try:
            from IPython import get_ipython
        except ImportError:  # pragma: no cover
            return False
        shell = get_ipython()
    if shell is None or not hasattr(shell, "display_formatter"):
        return False
    if matplotlib.get_backend(auto_select=False) in _INLINE:
        importlib.import_module("matplotlib_inline.backend_inline")
    shell.display_formatter.formatters["image/png"].for_type(Figure, figure_png)
    return True


def png_text(png: bytes) -> dict[str, str]:
    """The tEXt chunks of a PNG, key to value (to check what a figure recorded)."""
    if png[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("png must be the bytes of a PNG file")
    out, at = {}, 8
    while at + 8 <= len(png):
        (length,) = struct.unpack(">I", png[at:at + 4])
        kind, body = png[at + 4:at + 8], png[at + 8:at + 8 + length]
        if kind == b"tEXt" and b"\x00" in body:
            key, _, value = body.partition(b"\x00")
            out[key.decode("latin-1")] = value.decode("latin-1")
        elif kind == b"IEND":
            break
        at += 12 + length
    return out
