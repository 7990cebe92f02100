"""How the book's pages show a figure: a PNG that records the size of its smallest text.

The book's layout check (``tests/layout_audit.py``, rule ``small-figure-text``) computes the
on-screen size of a figure's smallest text (tick labels, axis labels, titles, legends,
annotations: any text that is drawn) from its size in points, the PNG's resolution and the
width the page shows it at. The size in points is measured here, on the drawn figure, and
written into the PNG as the text chunk ``magcal:smallest_text_pt``. Importing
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
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.axis import Axis
from matplotlib.backend_bases import FigureCanvasBase
from matplotlib.figure import Figure
from matplotlib.text import Text

#: The PNG text chunk that holds the size of the smallest text on the figure, in points.
TEXT_PT_KEY = "magcal:smallest_text_pt"

_INLINE = ("inline", "module://matplotlib_inline.backend_inline")


def _shown(text: Text) -> bool:
    return bool(text.get_visible() and text.get_text().strip() and text.get_alpha() != 0)


def _drawn_texts(artist: Artist) -> Iterator[Text]:
    """The visible, non-empty texts that drawing ``artist`` draws (itself and its children).

    An invisible artist hides its children; an axes turned off (``ax.axis("off")``) draws no
    axis and no spine (a 3-D axes: no axis after ``ax.set_axis_off()``); an axis draws only the
    tick labels of the ticks its locators chose (those inside the view), its label and its offset
    text.
    """
    if not artist.get_visible():
        return
    if isinstance(artist, Axis):
        for minor in (False, True):
            yield from (t for t in artist.get_ticklabels(minor=minor) if _shown(t))
        yield from (t for t in (artist.label, artist.offsetText) if _shown(t))
        return
    if isinstance(artist, Text) and _shown(artist):
        yield artist
    skip: set[int] = set()
    if isinstance(artist, Axes):
        # A 3-D axes draws its axes itself (``axison`` is False there, ``_axis3don`` says).
        axes_drawn = getattr(artist, "_axis3don", artist.axison)
        skip = {id(a) for a in artist._axis_map.values() if not axes_drawn}
        skip |= {id(a) for a in artist.spines.values() if not artist.axison}
    for child in artist.get_children():
        if id(child) not in skip:
            yield from _drawn_texts(child)


def smallest_text_pt(fig: Figure) -> float | None:
    """The font size (pt) of the smallest visible text drawn on ``fig``.

    Every kind of text counts: tick labels (major and minor, of every visible axes, 3-D axes with
    their z axis, colour bars included), axis labels and offset texts, titles, legend entries and
    titles, annotations and free texts, the figure's own titles and legends. Read after the figure
    is drawn, so that the tick labels are those the locators chose. Empty and invisible texts
    (or texts inside an invisible artist) do not count. A figure without any text gives None.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    """
    if not isinstance(fig, Figure):
        raise TypeError(f"fig must be a matplotlib Figure; got {type(fig).__name__}")
    fig.draw_without_rendering()
    return _smallest_drawn_text_pt(fig)


def _smallest_drawn_text_pt(fig: Figure) -> float | None:
    """:func:`smallest_text_pt` of a figure drawn already (its last draw's tick labels)."""
    sizes = [float(t.get_fontsize()) for t in _drawn_texts(fig)]
    return min(sizes) if sizes else None


def _inline_options(shell: Any) -> dict[str, Any]:
    """The inline backend's ``print_figure_kwargs`` in ``shell``, if it has one configured."""
    for configurable in getattr(shell, "configurables", ()):
        if type(configurable).__name__ == "InlineBackend":
            return dict(getattr(configurable, "print_figure_kwargs", {}) or {})
    return {}


def figure_png(fig: Figure, shell: Any = None, **kwargs: Any) -> str | None:
    """``fig`` as a base64 PNG (what IPython's PNG formatter returns) that records its text size.

    Drawn as the inline backend draws it (the figure's dpi and colours, ``shell``'s inline
    ``print_figure_kwargs``, ``bbox_inches="tight"`` by default), with ``magcal:smallest_text_pt``
    = :func:`smallest_text_pt` among the PNG's text chunks. None for an empty figure, as the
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
    # The print drew the figure: its texts are read from that draw, not from one more.
    pt = _smallest_drawn_text_pt(fig)
    png = buffer.getvalue()
    if pt is not None:
        png = _with_text_chunk(png, TEXT_PT_KEY, f"{pt:g}")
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
