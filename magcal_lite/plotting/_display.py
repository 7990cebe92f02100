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
import functools
import io
import struct
import sys
import zlib
from collections.abc import Iterator
from typing import Any

import matplotlib
import matplotlib.pyplot as plt
from matplotlib.backend_bases import FigureCanvasBase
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
    return _smallest_drawn_label_pt(fig)


def _smallest_drawn_label_pt(fig: Figure) -> float | None:
    """:func:`smallest_tick_label_pt` of a figure drawn already (its last draw's labels)."""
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


def _inline_options(shell: Any) -> dict[str, Any]:
    """The inline backend's ``print_figure_kwargs`` in ``shell``, if it has one configured."""
    for configurable in getattr(shell, "configurables", ()):
        if type(configurable).__name__ == "InlineBackend":
            return dict(getattr(configurable, "print_figure_kwargs", {}) or {})
    return {}


def figure_png(fig: Figure, shell: Any = None, **kwargs: Any) -> str | None:
    """``fig`` as a base64 PNG (what IPython's PNG formatter returns) that records its tick size.

    Drawn as the inline backend draws it (the figure's dpi and colours, ``shell``'s inline
    ``print_figure_kwargs``, ``bbox_inches="tight"`` by default), with ``magcal:tick_label_pt`` =
    :func:`smallest_tick_label_pt` among the PNG's text chunks. None for an empty figure, as the
    inline backend.
    """
    if not fig.axes and not fig.lines:
        return None
    options: dict[str, Any] = {"format": "png", "facecolor": fig.get_facecolor(),
                               "edgecolor": fig.get_edgecolor(), "dpi": fig.dpi,
                               "bbox_inches": "tight"}
    options.update(_inline_options(shell))
    options.update(kwargs)
    buffer = io.BytesIO()
    if fig.canvas is None:  # pragma: no cover - a figure made outside pyplot
        FigureCanvasBase(fig)
    fig.canvas.print_figure(buffer, **options)
    # The print drew the figure: its labels are read from that draw, not from one more.
    pt = _smallest_drawn_label_pt(fig)
    png = buffer.getvalue()
    if pt is not None:
        png = _with_text_chunk(png, TICK_PT_KEY, f"{pt:g}")
    return base64.b64encode(png).decode("ascii")


def _with_text_chunk(png: bytes, key: str, value: str) -> bytes:
    """``png`` with a tEXt chunk ``key``: ``value`` (Latin-1) right after its header chunk."""
    body = key.encode("latin-1") + b"\x00" + value.encode("latin-1")
    chunk = struct.pack(">I", len(body)) + b"tEXt" + body
    chunk += struct.pack(">I", zlib.crc32(b"tEXt" + body))
    end_of_header = 8 + 12 + struct.unpack(">I", png[8:12])[0]
    return png[:end_of_header] + chunk + png[end_of_header:]


def _running_shell() -> Any:
    """The IPython shell this code runs in (a page's kernel), or None: IPython is not imported
    here, only asked, when it is loaded already."""
    ipython = sys.modules.get("IPython")
    return ipython.get_ipython() if ipython is not None else None


def register(shell: Any = None) -> bool:
    """Make ``shell`` (the running IPython, by default) show figures through :func:`figure_png`.

    The inline backend installs its own PNG formatter when it is first loaded, so it is loaded
    first (as pyplot loads it for the first figure). Returns False outside IPython (a script or
    a test: nothing to register).
    """
    shell = shell if shell is not None else _running_shell()
    if shell is None or not hasattr(shell, "display_formatter"):
        return False
    backend = matplotlib.get_backend(auto_select=False)
    if backend in _INLINE and "matplotlib_inline.backend_inline" not in sys.modules:
        plt.switch_backend(backend)
    shell.display_formatter.formatters["image/png"].for_type(
        Figure, functools.partial(figure_png, shell=shell))
    return True


PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_chunks(png: bytes) -> Iterator[tuple[bytes, bytes]]:
    """The (type, data) chunks of a PNG, in order, up to its end chunk."""
    if png[:8] != PNG_SIGNATURE:
        raise ValueError("png must be the bytes of a PNG file")
    at = 8
    while at + 8 <= len(png):
        (length,) = struct.unpack(">I", png[at:at + 4])
        kind, body = png[at + 4:at + 8], png[at + 8:at + 8 + length]
        if kind == b"IEND":
            return
        yield kind, body
        at += 12 + length


def png_text(png: bytes) -> dict[str, str]:
    """The tEXt chunks of a PNG, key to value (to check what a figure recorded)."""
    out = {}
    for kind, body in png_chunks(png):
        if kind == b"tEXt" and b"\x00" in body:
            key, _, value = body.partition(b"\x00")
            out[key.decode("latin-1")] = value.decode("latin-1")
    return out
