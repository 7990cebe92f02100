"""Measurements of how the book's content fits its column: the four layout rules.

1. ``wide-math``: a display equation (with its number) wider than its column at 1366 px;
2. ``scrolling-code``: a code block or a cell output that scrolls sideways at 1366 px;
3. ``page-scrolls-sideways``: a page wider than a 390 px phone screen (and what sticks out);
4. ``small-figure-text``: a figure whose smallest text is under 9 px on screen at 1366 px.

For (4) the on-screen size of a figure's smallest text, in CSS px, is

    px = pt * dpi / 72 * shown / natural

with ``pt`` its size in points at drawing time, read from the PNG's text chunk
``magcal:smallest_text_pt`` (written by ``magcal_lite.plotting``'s PNG formatter: the smallest
visible text of any kind measured on the drawn figure, tick labels, axis labels, titles, legend
entries and annotations alike), ``dpi`` the PNG's resolution (its pHYs chunk, which matplotlib
writes from the figure's dpi), so that ``pt * dpi / 72`` is the text's height in the image's
pixels, and ``shown / natural`` the width
the page shows the image at (CSS px at 1366 px) over its width in pixels. A PNG figure without
the record, or without a resolution, is itself a finding: nothing is assumed. Only the
content's images count (Sphinx copies them to ``_images/``), not the theme's icons.

The rules are measured by ``python tools/layout_audit.py``; ``tests/test_browser.py`` fails on
those listed in its ``ENFORCED_LAYOUT_RULES`` (all four).
"""

from __future__ import annotations

import pathlib
import struct
from dataclasses import dataclass
from typing import Any
from urllib.parse import unquote, urlsplit

from magcal_lite.plotting import _display

RULES = ("wide-math", "scrolling-code", "page-scrolls-sideways", "small-figure-text")
MIN_TEXT_PX = 9.0  # a figure's smallest text, on screen at 1366 px
TEXT_PT_KEY = _display.TEXT_PT_KEY  # what magcal_lite.plotting records in each PNG


@dataclass(frozen=True)
class Finding:
    rule: str
    where: str
    detail: str

    def __str__(self) -> str:
        return f"{self.rule}: {self.where}: {self.detail}"


WIDE_MATH = """() => {
    const out = [];
    document.querySelectorAll("main div.math").forEach((box, k) => {
        const math = box.querySelector("mjx-container > mjx-math");
        if (!math) return;
        const number = box.querySelector(".eqno");
        const column = box.clientWidth;
        const width = math.getBoundingClientRect().width
            + (number ? number.getBoundingClientRect().width + 8 : 0);
        if (width > column + 1) {
            const label = box.id || (number ? number.textContent.trim().replace(/#$/, "") : `#${k + 1}`);
            out.push({where: `equation ${label}`,
                      detail: `${Math.round(width)} px (with its number) in a ${column} px column`});
        }
    });
    return out;
}"""

SCROLLING_CODE = """() => {
    const out = [];
    const seen = new Set();
    document.querySelectorAll("main pre, main .cell_output .output, main .cell_output table").forEach((el) => {
        const box = el;
        if (seen.has(box) || !(box.scrollWidth > box.clientWidth + 1) || !box.clientWidth) return;
        seen.add(box);
        const kind = el.closest(".cell_output") ? "output" : "source";
        const text = ((el.innerText || "").split("\\n").find((line) => line.trim()) || "").trim().slice(0, 60);
        out.push({where: `${kind} "${text}"`,
                  detail: `${box.scrollWidth} px of content in ${box.clientWidth} px`});
    });
    return out;
}"""

SIDEWAYS_PAGE = """() => {
    const width = document.documentElement.clientWidth;
    const scroll = document.documentElement.scrollWidth;
    if (scroll <= width + 1) return [];
    // The outermost elements that stick out, not inside a box that scrolls on its own.
    const culprits = [];
    for (const el of document.querySelectorAll("main *")) {
        const rect = el.getBoundingClientRect();
        if (rect.right <= width + 1 || rect.width === 0) continue;
        let clipped = false;
        for (let up = el.parentElement; up && up !== document.body; up = up.parentElement) {
            const style = getComputedStyle(up);
            if (style.overflowX !== "visible" && up.clientWidth < up.scrollWidth + 1 &&
                up.getBoundingClientRect().right <= width + 1) { clipped = true; break; }
            if (culprits.includes(up)) { clipped = true; break; }
        }
        if (!clipped) culprits.push(el);
    }
    return [{where: "page", detail: `${scroll} px wide on a ${width} px screen; sticking out: ` +
        culprits.slice(0, 3).map((el) => el.tagName.toLowerCase() +
            (el.className && typeof el.className === "string" ? "." + el.className.split(" ")[0] : "")
            + ` (${Math.round(el.getBoundingClientRect().right)} px)`).join(", ")}];
}"""

FIGURES = """() => Array.from(document.querySelectorAll("main img"), (img) => ({
    src: img.getAttribute("src"),
    natural: img.naturalWidth,
    shown: img.getBoundingClientRect().width,
    alt: (img.getAttribute("alt") || "").slice(0, 50),
}))"""


def png_facts(path: pathlib.Path) -> tuple[float | None, float | None]:
    """(dpi from the pHYs chunk, smallest text's size in pt from the text chunk), each None if absent."""
    data = path.read_bytes()
    if data[:8] != _display.PNG_SIGNATURE:
        return None, None
    dpi = None
    for kind, body in _display.png_chunks(data):
        if kind == b"pHYs" and len(body) == 9 and body[8] == 1:  # unit: metre
            dpi = struct.unpack(">I", body[:4])[0] * 0.0254
    text_pt = _display.png_text(data).get(TEXT_PT_KEY)
    return dpi, None if text_pt is None else float(text_pt)


def text_px(figure: dict, page_file: pathlib.Path) -> tuple[pathlib.Path, float | None, str | None] | None:
    """(PNG path, its smallest text's px on screen, why it cannot be measured) of one shown figure.

    None for an image that is not a local PNG (or not laid out); px is None when the PNG lacks
    its resolution or its text size record, and the reason says which.
    """
    src = figure["src"] or ""
    if not figure["natural"] or not figure["shown"] or urlsplit(src).scheme:
        return None
    path = (page_file.parent / unquote(urlsplit(src).path)).resolve()
    if path.suffix.lower() != ".png" or not path.is_file() or path.parent.name != "_images":
        return None  # not a figure of the content (the theme's icons live in _static/)
    dpi, text_pt = png_facts(path)
    if dpi is None or text_pt is None:
        missing = " and no ".join(
            name for name, value in (("resolution (pHYs)", dpi), (f"{TEXT_PT_KEY} record", text_pt))
            if value is None)
        return path, None, f"the PNG has no {missing}: its text cannot be measured"
    return path, text_pt * dpi / 72 * figure["shown"] / figure["natural"], None


def figure_findings(figures: list[dict], page_file: pathlib.Path) -> list[Finding]:
    """Figures whose smallest text is under MIN_TEXT_PX on screen, or cannot be measured."""
    out = []
    for figure in figures:
        measured = text_px(figure, page_file)
        if measured is None:
            continue
        path, px, why = measured
        where = f"figure {path.name} ({figure['alt']!r})"
        if px is None:
            out.append(Finding("small-figure-text", where, why or ""))
        elif px < MIN_TEXT_PX:
            dpi, text_pt = png_facts(path)
            scale = figure["shown"] / figure["natural"]
            out.append(Finding(
                "small-figure-text", where,
                f"smallest text {px:.1f} px on screen ({text_pt:g} pt drawn at {dpi:.0f} dpi, "
                f"{figure['natural']} px shown at {figure['shown']:.0f} px = {100 * scale:.0f} %)"))
    return out


async def measure_desktop(page: Any, page_file: pathlib.Path, rules: set[str]) -> list[Finding]:
    """The rules measured at 1366 px on a loaded page (MathJax done, images loaded)."""
    found: list[Finding] = []
    if "wide-math" in rules:
        found += [Finding("wide-math", f["where"], f["detail"]) for f in await page.evaluate(WIDE_MATH)]
    if "scrolling-code" in rules:
        found += [Finding("scrolling-code", f["where"], f["detail"])
                  for f in await page.evaluate(SCROLLING_CODE)]
    if "small-figure-text" in rules:
        found += figure_findings(await page.evaluate(FIGURES), page_file)
    return found


async def measure_phone(page: Any, rules: set[str]) -> list[Finding]:
    """The rules measured at 390 px (the page resized to a phone's width)."""
    if "page-scrolls-sideways" not in rules:
        return []
    return [Finding("page-scrolls-sideways", f["where"], f["detail"])
            for f in await page.evaluate(SIDEWAYS_PAGE)]
