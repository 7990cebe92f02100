"""Every figure of the HTML book opens its full-size image on a click (or Enter).

A figure is drawn for the text column, but the page may show it smaller (a phone shows it at a
fifth to two thirds of its drawn size). Each image of the content, a cell's output or a
``{figure}``/``{image}`` directive, becomes a link to its own PNG, as Sphinx itself links an
image that a ``:scale:`` or ``:width:`` option shrank (``html_scaled_image_link``), whose rule
this extends to every image. The link holds only the image, so its accessible name is the
image's alt text; it is a keyboard stop, and ``static/reader.css`` gives it a visible focus
outline. An image that already is a link, or carries the class ``no-scaled-link``, is left alone.
Only the ``html`` builder links them (the single page the PDF is printed from does not).
"""

from __future__ import annotations

import posixpath
from typing import Any

from docutils import nodes
from sphinx.util.osutil import relative_uri

LINK_CLASS = "figure-link"


def link_images(app: Any, doctree: nodes.document, docname: str) -> None:
    """Wrap every image of the page ``docname`` in a link to its file in ``_images/``."""
    if app.builder.name != "html":
        return
    images_dir = relative_uri(app.builder.get_target_uri(docname), "_images")
    for image in list(doctree.findall(nodes.image)):
        if isinstance(image.parent, nodes.reference) or "no-scaled-link" in image["classes"]:
            continue
        uri = image["uri"]
        if "://" in uri or uri.startswith("data:"):
            continue
        known = app.env.images.get(uri)
        target = posixpath.join(images_dir, known[1]) if known else uri
        link = nodes.reference("", "", internal=True, refuri=target, classes=[LINK_CLASS])
        image.replace_self(link)
        link.append(image)


def setup(app: Any) -> dict[str, bool]:
    app.connect("doctree-resolved", link_images)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
