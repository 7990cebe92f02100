"""Long dotted names in a table that a phone shows break only after a ``.`` or a ``_``.

The equations page (``book/equations.md``) lists the code of each equation as links such as
``ekf.thesis_filter``; at 390 px a browser breaks such a name wherever it must
(``thesis_filt|er``) or the table scrolls sideways. In every container of the class
``break-identifiers`` each inline literal gets a ``<wbr>`` (a break opportunity that adds no
character, so copying the name copies the name) after every ``.`` and ``_``; the book's CSS
(``static/reader.css``) lets such a literal break there and nowhere else.
"""

from __future__ import annotations

import re
from typing import Any

from docutils import nodes

CONTAINER_CLASS = "break-identifiers"
AFTER = re.compile(r"(?<=[._])(?=\w)")


def add_break_opportunities(app: Any, doctree: nodes.document, docname: str) -> None:
    """Put a ``<wbr>`` after each ``.`` and ``_`` of the inline literals of the marked containers."""
    if app.builder.format != "html":
        return
    for box in doctree.findall(nodes.container):
        if CONTAINER_CLASS not in box["classes"]:
            continue
        for literal in list(box.findall(nodes.literal)):
            for text in list(literal.findall(nodes.Text)):
                parts = AFTER.split(str(text))
                if len(parts) < 2:
                    continue
                pieces: list[nodes.Node] = []
                for k, part in enumerate(parts):
                    if k:
                        pieces.append(nodes.raw("", "<wbr>", format="html"))
                    pieces.append(nodes.Text(part))
                text.parent.replace(text, pieces)


def setup(app: Any) -> dict[str, bool]:
    app.connect("doctree-resolved", add_break_opportunities)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
