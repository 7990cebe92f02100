"""Accessibility fixes of the HTML that sphinx-exercise, sphinx-proof and docutils write.

- Duplicate ids: sphinx-exercise gives every exercise's and solution's body the id
  ``exercise-content`` / ``solution-content``, and sphinx-proof every theorem-like body the id
  ``proof-content`` and every proof the id ``proof``, so a page with several repeats them (an id
  must be unique; assistive technology and fragment links pick the first). Each becomes a class
  of the same name (a proof's: ``prf-proof``, styled in ``reader.css`` as sphinx-proof styled
  ``div#proof``), the node keeps its other ids.
- The bibliography: docutils writes ``<div role="list">`` around entries with the deprecated
  role ``doc-biblioentry``, which axe reads as a list whose children are not list items. The
  entries become ``role="listitem"``.
- The chapter list: the theme's toggle of a chapter with sections is a ``<summary>`` holding only
  an icon, which has no name for a screen reader (axe: summary-name). Each is named after its
  chapter ("Sections of ..."), in every written page once the build ends (the theme writes the
  list itself, outside the page's body).
"""

from __future__ import annotations

import html
import pathlib
import re
from typing import Any

from docutils import nodes
from sphinx.transforms.post_transforms import SphinxPostTransform

# The ids the two extensions repeat, and the class each becomes.
SHARED_IDS = {
    "exercise-content": "exercise-content",
    "solution-content": "solution-content",
    "proof-content": "proof-content",
    "proof": "prf-proof",
}


class UniqueBoxIds(SphinxPostTransform):
    """Replace the ids that every exercise, solution and proof box repeats by classes."""

    default_priority = 900

    def run(self, **kwargs: Any) -> None:
        for node in self.document.findall(nodes.Element):
            ids = node.get("ids")
            if not ids or not SHARED_IDS.keys() & set(ids):
                continue
            node["ids"] = [name for name in ids if name not in SHARED_IDS]
            for name in ids:
                css_class = SHARED_IDS.get(name)
                if css_class and css_class not in node["classes"]:
                    node["classes"].append(css_class)


BIBLIOGRAPHY_ENTRY = ('role="doc-biblioentry"', 'role="listitem"')


def bibliography_roles(app: Any, pagename: str, templatename: str, context: dict, doctree: Any) -> None:
    """Give the entries of a citation list the role that a list's children must have."""
    body = context.get("body")
    if body and BIBLIOGRAPHY_ENTRY[0] in body:
        context["body"] = body.replace(*BIBLIOGRAPHY_ENTRY)


# A chapter's link, then its toggle: <a ...>Title</a><details><summary>.
TOGGLE = re.compile(r'(<a class="[^"]*reference internal[^"]*" href="[^"]*">)([^<]+)(</a><details[^>]*>)<summary>')


def name_toggles(text: str) -> str:
    """``text`` with every chapter-list toggle named after its chapter."""
    def named(match: re.Match) -> str:
        title = html.unescape(match.group(2)).strip()
        label = html.escape(f"Sections of {title}", quote=True)
        return f'{match.group(1)}{match.group(2)}{match.group(3)}<summary aria-label="{label}">'
    return TOGGLE.sub(named, text)


def name_toggles_in_pages(app: Any, exception: BaseException | None) -> None:
    """Name the chapter-list toggles of every page the HTML builders wrote."""
    if exception is not None or app.builder.format != "html":
        return
    for page in pathlib.Path(app.outdir).rglob("*.html"):
        text = page.read_text(encoding="utf-8")
        named = name_toggles(text)
        if named != text:
            page.write_text(named, encoding="utf-8")


def setup(app: Any) -> dict[str, bool]:
    app.add_post_transform(UniqueBoxIds)
    app.connect("html-page-context", bibliography_roles)
    app.connect("build-finished", name_toggles_in_pages)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
