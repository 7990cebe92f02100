"""Browser test of the built book (_build/html, produced by `make book`).

Every page of the book is served over HTTP on 127.0.0.1 and loaded once in headless Chromium
(Debian's `chromium`, driven by Python playwright; one browser, a few pages at a time, see
tests/book_browser.py). At 1366 px each page must

1. show no raw TeX delimiters and no stray `$` in its text, and have its math typeset;
2. have no empty table cells (a `|` inside `$...$` splits a Markdown table's row);
3. have internal links that all resolve to built files (and to existing ids, for #fragments);
4. have every image loaded, each with non-empty alt text;
5. have no duplicate ids, no formula in the tab order (unless it scrolls in its box), and each
   folded solution's button within a few Tab presses of its exercise;
6. pass axe-core (WCAG 2.1 A and AA) with no critical or serious violation, in light mode, in
   dark mode, and resized to a 390 px phone;
7. log no console errors and throw no uncaught exceptions,

and must load nothing from outside 127.0.0.1 (the book must work offline). Separate tests tap
the phone's navigation buttons (at 390 and 800 px), open a solution, check that the desktop has
one search box and no empty header strip, and search for "Kalman" over HTTP and from file://.

The layout rules (wide equations, code that scrolls, pages wider than a phone, small figure
text) are measured by tests/layout_audit.py; those in ENFORCED_LAYOUT_RULES fail this test.

The book is not built here: a missing book or a missing chromium fails the tests (never skips
them) with a message saying how to get it.
"""

import asyncio
import functools
import posixpath
import re
from collections.abc import Iterator
from dataclasses import dataclass
from html.parser import HTMLParser
from urllib.parse import unquote, urljoin, urlsplit

import book_browser as bb
import layout_audit
import pytest
from playwright.sync_api import Browser, Page, expect, sync_playwright

ROOT = bb.ROOT
BOOK_MISSING = bb.BOOK_MISSING
CHROMIUM_MISSING = bb.CHROMIUM_MISSING
RAW_TEX_DELIMITERS = ("\\(", "\\[", "$$")

# The layout rules of tests/layout_audit.py that fail the test: all four. "scrolling-code" holds
# because shown code is wrapped to the column (85 characters of code font at 1366 px, 82 in an
# exercise's or a solution's box: tools/wrap_code_cells.py) and printed output is kept as short.
# The figure rule reads each PNG's record of its smallest tick label (magcal_lite.plotting writes
# it, measured on the drawn axes); a figure without the record is a finding itself.
ENFORCED_LAYOUT_RULES: set[str] = {
    "wide-math", "scrolling-code", "page-scrolls-sideways", "small-figure-text"}

# Tab presses from an exercise's title to its solution's toggle button, at most: one per link in
# the exercise's text, then the button (the book needs 4 at most; formulas were 284 stops).
MAX_TABS_TO_SOLUTION = 6

PAGES = bb.collect_pages()


# --- what the built HTML itself says (parsed once per file) ------------------------------------

class _HtmlScan(HTMLParser):
    """Collects, from one HTML file, what the browser checks are compared against."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.ids: set[str] = set()
        self.math_elements = 0
        self.solution_dropdowns = 0
        self.refresh_url: str | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        attributes = {name: value or "" for name, value in attrs}
        if attributes.get("id"):
            self.ids.add(attributes["id"])
        if tag == "a" and attributes.get("name"):  # old-style anchors are fragment targets too
            self.ids.add(attributes["name"])
        classes = set(attributes.get("class", "").split())
        if tag in {"span", "div"} and "math" in classes:
            self.math_elements += 1
        if {"solution", "dropdown", "admonition"} <= classes:
            self.solution_dropdowns += 1
        if tag == "meta" and attributes.get("http-equiv", "").lower() == "refresh":
            _, _, url = attributes.get("content", "").partition("url=")
            self.refresh_url = url.strip() or None


@dataclass(frozen=True)
class HtmlFacts:
    ids: frozenset[str]
    math_elements: int
    solution_dropdowns: int
    refresh_url: str | None  # the target of a <meta http-equiv="Refresh"> redirect page


@functools.cache
def html_facts(rel: str) -> HtmlFacts:
    """Parse the built file ROOT/rel with html.parser (cached: link targets repeat a lot)."""
    scan = _HtmlScan()
    scan.feed((ROOT / rel).read_text(encoding="utf-8", errors="replace"))
    scan.close()
    return HtmlFacts(
        frozenset(scan.ids), scan.math_elements, scan.solution_dropdowns, scan.refresh_url
    )


def broken_link(page_rel: str, href: str) -> str | None:
    """Why the link `href` on the page `page_rel` is broken, or None if it is fine or external.

    A link with a scheme or a host (http:, https:, mailto:, ...) is external and not checked here.
    The rest is resolved against the page's path; it must name a file under ROOT and, if it has a
    #fragment and targets an HTML page, an id in that page.
    """
    parts = urlsplit(href)
    if parts.scheme or parts.netloc:
        return None
    if parts.path:
        target = posixpath.normpath(posixpath.join(posixpath.dirname(page_rel), unquote(parts.path)))
        if parts.path.endswith("/"):
            target = posixpath.join(target, "index.html")
    else:
        target = page_rel
    if target == ".." or target.startswith("../"):
        return f"{href!r} points outside the book"
    if (ROOT / target).is_dir():
        target = posixpath.join(target, "index.html")
    if not (ROOT / target).is_file():
        return f"{href!r}: no file {target}"
    fragment = unquote(parts.fragment)
    if fragment and target.endswith(".html") and fragment not in html_facts(target).ids:
        return f"{href!r}: {target} has no id {fragment!r}"
    return None


def served_rel(url: str) -> str:
    """The path, relative to ROOT, of the file a page's URL shows."""
    path = unquote(urlsplit(url).path).lstrip("/")
    return posixpath.join(path, "index.html") if path == "" or path.endswith("/") else path


def _context(text: str, needle: str, width: int = 40) -> str:
    at = text.index(needle)
    return " ".join(text[max(0, at - width): at + len(needle) + width].split())


# --- the checks of every page (async: run by the crawl) ------------------------------------------

MAIN_TEXT = """() => (document.querySelector("main") || document.querySelector("article")
                      || document.body).innerText"""

# Text outside code and typeset math that contains a "$": TeX that MathJax did not take.
STRAY_DOLLARS = """() => {
    const root = document.querySelector("main") || document.body;
    // Code, typeset formulas, and API signatures (their default values are Python literals).
    const skip = "pre, code, script, style, mjx-container, .highlight, .cell_input, .sig, .pre";
    const walker = document.createTreeWalker(root, NodeFilter.SHOW_TEXT);
    const out = [];
    while (walker.nextNode()) {
        const node = walker.currentNode;
        if (!node.nodeValue.includes("$") || !node.parentElement || node.parentElement.closest(skip)) continue;
        const block = node.parentElement.closest("p, li, td, th, dd, dt, h1, h2, h3, h4, div") || node.parentElement;
        out.push(block.textContent.replace(/\\s+/g, " ").trim().slice(0, 100));
    }
    return out;
}"""

# Table cells with nothing in them (the top-left header cell of a table may be empty).
EMPTY_CELLS = """() => {
    const out = [];
    document.querySelectorAll("main table:not(.indextable):not(.modindextable):not(.highlighttable)")
        .forEach((table) => {
            const caption = (table.querySelector("caption") || {}).textContent || "";
            const rows = Array.from(table.rows);
            rows.forEach((row, r) => Array.from(row.cells).forEach((cell, c) => {
                const corner = r === 0 && c === 0 && cell.tagName === "TH";
                const filled = cell.textContent.trim() || cell.querySelector("img, svg, mjx-container, .math");
                if (!filled && !corner) {
                    const first = (rows[r].cells[0] || {}).textContent || "";
                    out.push(`row ${r + 1} ("${first.trim().slice(0, 30)}"), column ${c + 1}`
                             + (caption ? ` of table "${caption.trim().slice(0, 40)}"` : ""));
                }
            }));
        });
    return out;
}"""

DUPLICATE_IDS = """() => {
    const count = new Map();
    document.querySelectorAll("[id]").forEach((el) => count.set(el.id, (count.get(el.id) || 0) + 1));
    return Array.from(count).filter(([, n]) => n > 1).map(([id, n]) => `${id} x${n}`);
}"""

# Formulas that are keyboard stops though they do not scroll in their box.
FORMULA_TAB_STOPS = """() => Array.from(document.querySelectorAll("mjx-container"))
    .filter((el) => el.tabIndex >= 0 && el.hasAttribute("tabindex") && !(el.scrollWidth > el.clientWidth + 1))
    .length"""

# Each folded solution and the exercise before it (solution_follow_exercise puts it there).
SOLUTION_PAIRS = """() => {
    const out = [];
    document.querySelectorAll("div.solution.dropdown").forEach((solution, k) => {
        let exercise = solution.previousElementSibling;
        while (exercise && !exercise.matches(".exercise, .solution")) exercise = exercise.previousElementSibling;
        const button = solution.querySelector("button.toggle-button");
        if (!exercise || !exercise.matches(".exercise") || !button) return;
        const title = exercise.querySelector(".admonition-title") || exercise;
        title.setAttribute("tabindex", "-1");
        title.dataset.tabStart = String(k);
        button.dataset.tabTarget = String(k);
        out.push({k, exercise: title.textContent.trim().slice(0, 60)});
    });
    return out;
}"""


async def math_problems(page, rel: str) -> list[str]:
    """No raw TeX delimiters or stray `$` in the text; math present in the source is typeset."""
    problems = []
    text = await page.evaluate(MAIN_TEXT)
    for delimiter in RAW_TEX_DELIMITERS:
        if delimiter in text:
            problems.append(f"raw TeX {delimiter!r} in the text: ...{_context(text, delimiter)}...")
    problems += [f"stray '$' in the text: {block!r}" for block in await page.evaluate(STRAY_DOLLARS)]
    math_elements = html_facts(rel).math_elements
    if math_elements:
        untypeset = await page.evaluate(
            """() => Array.from(document.querySelectorAll("span.math, div.math"))
                     .filter((el) => !el.querySelector("mjx-container")).length"""
        )
        if await page.locator("mjx-container").count() == 0:
            problems.append(f"{math_elements} math elements in the source, no mjx-container: "
                            "the math was not typeset (is MathJax loaded?)")
        elif untypeset:
            problems.append(f"{untypeset} of {math_elements} math elements not typeset")
    return problems


async def link_problems(page, rel: str) -> list[str]:
    """Every internal link resolves to a built file, and its #fragment to an id there."""
    hrefs = await page.evaluate(
        """() => Array.from(document.querySelectorAll("a[href]"), (a) => a.getAttribute("href"))"""
    )
    problems = (broken_link(rel, href) for href in dict.fromkeys(hrefs))
    return [f"broken link {problem}" for problem in problems if problem]


async def image_problems(page) -> list[str]:
    """Every <img> has loaded (complete, non-zero natural width) and has alt text."""
    images = await page.evaluate(
        """() => Array.from(document.images, (img) => ({
                src: img.getAttribute("src"),
                loaded: img.complete && img.naturalWidth > 0,
                alt: (img.getAttribute("alt") || "").trim(),
            }))"""
    )
    problems = []
    for image in images:
        if not image["loaded"]:
            problems.append(f"image not loaded: {image['src']}")
        if not image["alt"]:
            problems.append(f"image without alt text: {image['src']}")
    return problems


async def keyboard_problems(page) -> list[str]:
    """No duplicate ids; formulas out of the tab order; solutions a few Tabs from their exercise."""
    problems = [f"duplicate id {entry}" for entry in await page.evaluate(DUPLICATE_IDS)]
    stops = await page.evaluate(FORMULA_TAB_STOPS)
    if stops:
        problems.append(f"{stops} formulas are keyboard stops (tabindex >= 0) without scrolling")
    for pair in await page.evaluate(SOLUTION_PAIRS):
        await page.focus(f'[data-tab-start="{pair["k"]}"]')
        for presses in range(1, MAX_TABS_TO_SOLUTION + 1):
            await page.keyboard.press("Tab")
            if await page.evaluate(f'() => document.activeElement.dataset.tabTarget === "{pair["k"]}"'):
                break
        else:
            problems.append(f"the solution of {pair['exercise']!r} is more than "
                            f"{MAX_TABS_TO_SOLUTION} Tab presses from its exercise")
    return problems


# Freeze the theme's colour transitions, so that axe reads the colours of the mode switched to.
NO_TRANSITIONS = "*, *::before, *::after { transition: none !important; }"
# The theme and reader.js mark boxes that scroll as keyboard stops 300 ms after a resize.
RESIZE_SETTLE_MS = 500
SET_MODE = """(mode) => {
    document.documentElement.dataset.theme = mode;
    document.documentElement.dataset.mode = mode;
}"""


# bb.AXE_RUN swaps each formula's drawing for an empty box while axe runs, then puts it back.
STAND_INS_LEFT = "() => document.querySelectorAll('mjx-stand-in').length"


@dataclass
class PageReport:
    shown: str
    problems: list[str]
    findings: list[str]  # of the layout rules not enforced yet


async def audit_page(context, rel: str, base_url: str, axe: bb.AxeScript) -> PageReport:
    """Every check of one page, in one load: light, dark, then resized to a phone."""
    log = bb.PageLog()
    redirect = html_facts(rel).refresh_url
    page = await bb.open_page(context, bb.page_url(base_url, rel), log, redirect)
    shown = served_rel(page.url)
    problems: list[str] = []
    if redirect and (problem := broken_link(rel, redirect)):
        problems.append(f"broken redirect {problem}")
    if not (ROOT / shown).is_file():
        return PageReport(shown, problems + [f"the browser ended on {page.url}, not a built page"], [])
    problems += await math_problems(page, shown)
    problems += [f"empty table cell: {cell}" for cell in await page.evaluate(EMPTY_CELLS)]
    problems += await link_problems(page, shown)
    problems += await image_problems(page)
    problems += await keyboard_problems(page)
    findings = await layout_audit.measure_desktop(page, ROOT / shown, ENFORCED_LAYOUT_RULES)
    await page.add_style_tag(content=NO_TRANSITIONS)
    # Two passes of every rule: light at 1366 px, then dark on a phone (390 px: other buttons
    # show, more boxes scroll). The theme's frame (sidebars, header) that only a desktop shows is
    # the same on every page: test_dark_desktop_frame checks it in dark mode once.
    for mode, viewport in (("light", bb.DESKTOP), ("dark", bb.PHONE)):
        if viewport != page.viewport_size:
            await page.set_viewport_size(viewport)
            await page.wait_for_timeout(RESIZE_SETTLE_MS)
        await page.evaluate(SET_MODE, mode)
        where = f"{mode}, {viewport['width']} px"
        violations = await bb.run_axe(page, axe)
        problems += [f"{where}: {line}" for line in bb.failing_axe(violations)]
        if viewport == bb.PHONE:
            findings += await layout_audit.measure_phone(page, ENFORCED_LAYOUT_RULES)
    if left := await page.evaluate(STAND_INS_LEFT):
        problems.append(f"{left} formulas not put back after axe ran")
    problems += [str(finding) for finding in findings]
    problems += [f"request to outside the book blocked: {url}" for url in log.blocked]
    problems += log.errors
    await page.close()
    return PageReport(shown, problems, [])


REDIRECT = re.compile(r"""<meta[^>]*http-equiv=["']?refresh["']?[^>]*url=([^"'>\s]+)""", re.I)


def _shows_pdf_link(rel: str, hops: int = 3) -> bool:
    """Whether page ``rel`` links to the PDF, itself or through the pages it redirects to."""
    text = (ROOT / rel).read_text(errors="replace")
    if "magcal.pdf" in text:
        return True
    target = REDIRECT.search(text)
    if target is None or hops == 0:
        return False
    path = (ROOT / rel).parent / target.group(1).split("#")[0]
    return path.is_file() and _shows_pdf_link(str(path.resolve().relative_to(ROOT.resolve())), hops - 1)


# --- fixtures ---------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def base_url() -> Iterator[str | None]:
    """http://127.0.0.1:<free port>/ serving ROOT from a background thread; None if no book."""
    if not ROOT.is_dir():
        yield None  # the tests fail with BOOK_MISSING
        return
    with bb.serve_book() as url:
        yield url


@pytest.fixture(scope="module")
def reports(base_url: str | None) -> dict:
    """Every page audited once (one browser, a few pages at a time); empty if it cannot run."""
    if base_url is None or bb.chromium_path() is None or not PAGES:
        return {}
    axe = bb.axe_script()
    # A page that links to the PDF (the front page, and index.html, which redirects to it) waits
    # until it is printed (in `make test` it prints beside this test); it goes last, so that the
    # other pages need not wait.
    links_pdf = {rel for rel in PAGES if _shows_pdf_link(rel)}
    order = [rel for rel in PAGES if rel not in links_pdf] + sorted(links_pdf)

    async def visit(context, rel):
        if rel in links_pdf:
            await asyncio.to_thread(bb.wait_for_pdf)
        return await audit_page(context, rel, base_url, axe)

    return bb.crawl(order, visit, concurrency=bb.concurrency_default())


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser | None]:
    """Headless Debian chromium for the interactive tests; None if chromium is missing."""
    executable = bb.chromium_path()
    if executable is None:
        yield None  # the tests fail with CHROMIUM_MISSING
        return
    with sync_playwright() as playwright:
        chromium = playwright.chromium.launch(
            executable_path=executable, args=bb.CHROMIUM_ARGS, headless=True
        )
        try:
            yield chromium
        finally:
            chromium.close()


def test_chromium_is_installed() -> None:
    """`make test` installs chromium where it can; without it every browser test fails."""
    assert bb.chromium_path(), CHROMIUM_MISSING


@pytest.mark.parametrize("rel", PAGES or [None], ids=PAGES or ["book-missing"])
def test_page(reports: dict, rel: str | None) -> None:
    """The page renders its math and tables, links only to what exists, shows its images, is
    usable from the keyboard, passes axe in light, dark and phone form, logs no errors, and
    requests nothing from outside 127.0.0.1."""
    if rel is None:
        pytest.fail(BOOK_MISSING)
    if bb.chromium_path() is None:
        pytest.fail(CHROMIUM_MISSING)
    report = reports[rel]
    if isinstance(report, BaseException):
        raise report
    assert not report.problems, f"{rel} (shown as {report.shown}):\n  " + "\n  ".join(report.problems)


# --- interactive tests (sync) ------------------------------------------------------------------------

@dataclass
class Opened:
    page: Page
    log: bb.PageLog


@functools.cache
def _first_page_with(predicate_name: str) -> str | None:
    for rel in PAGES:
        if getattr(html_facts(rel), predicate_name):
            return rel
    return None


class _SyncOpen:
    """A fresh page (own context) of the sync browser, outside requests blocked, errors logged."""

    def __init__(self, browser: Browser | None, url: str | None, **context_options) -> None:
        if url is None:
            pytest.fail(BOOK_MISSING)
        if browser is None:
            pytest.fail(CHROMIUM_MISSING)
        self.browser, self.url, self.options = browser, url, context_options

    def __enter__(self) -> Opened:
        self.context = self.browser.new_context(**self.options)
        page = self.context.new_page()
        page.set_default_timeout(bb.TIMEOUT_MS)
        log = bb.PageLog()

        def route(route) -> None:
            if bb.is_local(route.request.url):
                route.continue_()
            else:
                log.blocked.append(route.request.url)
                route.abort()

        page.route("**/*", route)
        page.on("console", lambda m: m.type == "error" and log.errors.append(f"console error: {m.text}"))
        page.on("pageerror", lambda error: log.errors.append(f"uncaught exception: {error}"))
        page.goto(self.url, wait_until="load")
        page.evaluate(bb.WAIT_FOR_MATHJAX, bb.TIMEOUT_MS)
        return Opened(page, log)

    def __exit__(self, *exc) -> None:
        self.context.close()


# sphinx-exercise renders `:class: dropdown` solutions as <div class="solution dropdown admonition">
# with a <p class="admonition-title">; sphinx-togglebutton's script then adds the class `toggle`
# (and `toggle-hidden`, which hides every sibling after the title) and puts a
# <button class="toggle-button"> into the title.
SOLUTION = "div.solution.dropdown.admonition.toggle"
SOLUTION_BUTTON = ":scope > .admonition-title > button.toggle-button"
SOLUTION_CONTENT = ":scope > .admonition-title ~ *"


def test_solution_dropdown_opens(browser: Browser | None, base_url: str | None) -> None:
    """Clicking the first solution's toggle button shows the solution it hid."""
    rel = _first_page_with("solution_dropdowns")
    if not PAGES:
        pytest.fail(BOOK_MISSING)
    assert rel, "no page of the book has a solution dropdown (a solution with :class: dropdown)"
    with _SyncOpen(browser, base_url and bb.page_url(base_url, rel), viewport=bb.DESKTOP) as opened:
        solution = opened.page.locator(SOLUTION).first
        button = solution.locator(SOLUTION_BUTTON)
        content = solution.locator(SOLUTION_CONTENT).first
        expect(button).to_be_visible()  # sphinx-togglebutton has set the dropdown up
        assert not content.is_visible(), f"{rel}: the solution is shown before any click"
        button.click()
        expect(content).to_be_visible()
        expect(button).to_have_attribute("aria-expanded", "true")


def test_the_code_column_holds_85_characters(browser: Browser | None, base_url: str | None) -> None:
    """The scrolling-code measure on a page's first code cell: a line of 85 characters fits the
    column at 1366 px and one of 95 scrolls, so the rule can fail and the house rule's 85 is the
    column's real width."""
    with _SyncOpen(browser, base_url and bb.page_url(base_url, NAV_PAGE), viewport=bb.DESKTOP) as opened:

        def scrolls_with(n: int) -> bool:
            opened.page.evaluate(
                "(n) => { document.querySelector('main div.cell_input pre').textContent = 'x'.repeat(n); }", n)
            return any('"xxx' in f["where"] for f in opened.page.evaluate(layout_audit.SCROLLING_CODE))

        assert not scrolls_with(85), f"{NAV_PAGE}: a code line of 85 characters scrolls at 1366 px"
        assert scrolls_with(95), f"{NAV_PAGE}: a code line of 95 characters is not found to scroll"


# A chapter page with sections, code and a few formulas: those that load it need no more, and
# a page with fewer formulas opens faster.
NAV_PAGE = "book/sensors.html"


@pytest.mark.parametrize("width", [390, 800])
def test_phone_navigation_buttons_open_the_sidebars(browser: Browser | None, base_url: str | None,
                                                    width: int) -> None:
    """On a narrow screen, tapping the visible ☰ opens the chapter list and the visible ☷ the
    page's contents (pydata-sphinx-theme wires the first such buttons of the page)."""
    if not PAGES:
        pytest.fail(BOOK_MISSING)
    assert NAV_PAGE in PAGES, f"{NAV_PAGE} is not built"
    url = base_url and bb.page_url(base_url, NAV_PAGE)
    with _SyncOpen(browser, url, viewport={"width": width, "height": 844}, has_touch=True,
                   is_mobile=True) as opened:
        page = opened.page
        for toggle, dialog, link in (
            (".primary-toggle", "#pst-primary-sidebar-modal", "nav.bd-docs-nav a[href='kalman.html']"),
            (".secondary-toggle", "#pst-secondary-sidebar-modal", "nav.page-toc a[href='#exercises']"),
        ):
            visible = page.locator(f"{toggle}:visible")
            expect(visible).to_have_count(1)
            expect(page.locator(dialog)).not_to_have_attribute("open", "")
            visible.tap()
            expect(page.locator(dialog)).to_have_attribute("open", "")
            expect(page.locator(f"{dialog} {link}")).to_be_visible()
            page.keyboard.press("Escape")
            expect(page.locator(dialog)).not_to_have_attribute("open", "")
        assert not opened.log.errors, opened.log.errors


def test_desktop_has_one_search_box_and_no_empty_header(browser: Browser | None,
                                                        base_url: str | None) -> None:
    """At 1366 px the sidebar's search box is the only one, and no near-empty strip tops the page."""
    if not PAGES:
        pytest.fail(BOOK_MISSING)
    with _SyncOpen(browser, base_url and bb.page_url(base_url, NAV_PAGE), viewport=bb.DESKTOP) as opened:
        page = opened.page
        expect(page.locator(".search-button-field:visible")).to_have_count(1)
        header = page.locator("#pst-header")
        assert header.count() == 0 or not header.is_visible(), "the header strip is still shown"


def test_dark_desktop_frame(browser: Browser | None, base_url: str | None) -> None:
    """The theme's desktop frame (sidebars, article header) in dark mode: no critical or serious
    axe violation (each page's content is checked in dark mode by test_page, at 390 px)."""
    if not PAGES:
        pytest.fail(BOOK_MISSING)
    axe = bb.axe_script()
    with _SyncOpen(browser, base_url and bb.page_url(base_url, NAV_PAGE), viewport=bb.DESKTOP,
                   color_scheme="dark") as opened:
        page = opened.page
        assert page.evaluate("() => document.documentElement.dataset.theme") == "dark"
        page.evaluate(axe.source)
        frame = ["#pst-primary-sidebar", "#pst-secondary-sidebar", ".bd-header-article", "footer"]
        violations = page.evaluate(bb.AXE_RUN_ON, [frame, bb.AXE_TAGS])
        assert not bb.failing_axe(violations), "\n".join(bb.failing_axe(violations))


# Faults that axe must still find while the formulas' drawings are swapped for empty boxes:
# grey text beside the formulas, and display formulas that scroll but are no keyboard stop.
STAND_IN_FAULTS = ("p, li { color: #aaa !important; } mjx-container[display=true] "
                   "{ overflow-x: auto !important; max-width: 40px !important; }")
FAULTY_PAGE = "book/least_squares.html"  # four display formulas: two planted below, two not
# One of those formulas gets a link inside its drawing (as \\href makes), another a keyboard stop
# in its copy for screen readers: both scroll, but a reader can Tab into them, so axe must not
# report them, and they must stay as they are while axe runs.
PLANT_KEYBOARD_STOPS = """() => {
    const [first, second] = document.querySelectorAll("mjx-container[display=true]");
    first.id = "formula-with-link";
    first.querySelector(":scope > mjx-math").prepend(
        Object.assign(document.createElement("a"), {href: "#", textContent: "x"}));
    second.id = "formula-with-stop";
    second.querySelector(":scope > mjx-assistive-mml math").setAttribute("tabindex", "0");
}"""
SWAPPABLE = """() => [document.querySelectorAll("mjx-container > mjx-math").length,
    document.querySelectorAll("mjx-container > mjx-assistive-mml").length,
    document.querySelectorAll("#formula-with-link > mjx-math > a[href]").length,
    document.querySelectorAll("#formula-with-stop > mjx-assistive-mml math[tabindex]").length,
    document.querySelectorAll("mjx-container[display=true]").length]"""


def test_axe_finds_faults_beside_formulas_while_their_drawings_are_swapped_out(
        browser: Browser | None, base_url: str | None) -> None:
    """The swap in bb.AXE_RUN hides nothing from axe that it checks, and puts every formula
    back: the faults above are found, the two scrolling formulas a reader can Tab into are not
    reported, and the page has as many drawings and copies for screen readers after as before."""
    with _SyncOpen(browser, base_url and bb.page_url(base_url, FAULTY_PAGE),
                   viewport=bb.PHONE) as opened:
        page = opened.page
        page.add_style_tag(content=STAND_IN_FAULTS)
        page.evaluate("() => document.querySelectorAll('mjx-container').forEach("
                      "(el) => el.removeAttribute('tabindex'))")
        page.evaluate(PLANT_KEYBOARD_STOPS)
        before = page.evaluate(SWAPPABLE)
        assert before[1] == before[0] and before[2:4] == [1, 1] and before[4] > 2, before
        page.evaluate(bb.axe_script().source)
        found = {v["id"]: v["nodes"] for v in page.evaluate(bb.AXE_RUN, [bb.AXE_TAGS, None])}
        assert {"color-contrast", "scrollable-region-focusable"} <= set(found), found
        reported = found["scrollable-region-focusable"]
        assert not any("formula-with-link" in node or "formula-with-stop" in node for node in reported), reported
        assert page.evaluate(SWAPPABLE) == before and page.evaluate(STAND_INS_LEFT) == 0


# --- search ------------------------------------------------------------------------------------------

SEARCH_RESULTS = """() => Array.from(document.querySelectorAll("#search-results ul.search > li"), (li) => ({
    href: li.querySelector("a").getAttribute("href"),
    api: Boolean(li.querySelector(":scope > span")),  // an API entry: "(Python class, in ...)"
    snippet: (li.querySelector("p.context") || {}).textContent || null,
}))"""


def _search(opened: Opened, query: str) -> list[dict]:
    page = opened.page
    expect(page.locator("#search-results .search-summary")).to_contain_text("found", timeout=bb.TIMEOUT_MS)
    results = page.evaluate(SEARCH_RESULTS)
    # Snippets arrive one result after another: wait for those of the first five pages.
    pages = [r for r in results if not r["api"]][:5]
    for result in pages:
        expect(page.locator(f"#search-results ul.search > li:has(a[href='{result['href']}']) p.context")
               .first).to_be_attached()
    return page.evaluate(SEARCH_RESULTS)


def _check_kalman_results(results: list[dict], where: str) -> None:
    assert results, f"{where}: no results for 'Kalman'"
    kinds = [r["api"] for r in results]
    assert any(kinds) and not all(kinds), f"{where}: expected chapters and API entries, got {results[:5]}"
    first_api = kinds.index(True)
    assert all(kinds[first_api:]), (
        f"{where}: a chapter comes after an API entry: {[r['href'] for r in results]}")
    top = [r["href"].split("#")[0] for r in results[:2]]
    assert "book/kalman.html" in top, f"{where}: the Kalman chapter is not among the first two: {top}"
    for result in results[:first_api][:5]:
        snippet = " ".join((result["snippet"] or "").split())
        assert "kalman" in snippet.lower(), f"{where}: {result['href']} has no snippet with the word: {snippet!r}"
        assert "Contents" not in snippet and "Skip to main content" not in snippet, (
            f"{where}: {result['href']}'s snippet shows navigation: {snippet!r}")


def test_search_ranks_chapters_first_with_text_snippets(browser: Browser | None,
                                                         base_url: str | None) -> None:
    """Searching "Kalman": chapters first, the Kalman chapter first or second, API entries after
    every page, and snippets cut from the text, not from the navigation."""
    if not PAGES:
        pytest.fail(BOOK_MISSING)
    with _SyncOpen(browser, base_url and urljoin(base_url, "search.html?q=Kalman"), viewport=bb.DESKTOP) as opened:
        _check_kalman_results(_search(opened, "Kalman"), "over HTTP")
        assert not opened.log.errors, opened.log.errors


def test_search_works_from_file(browser: Browser | None) -> None:
    """Opened from file:// (where pages cannot be fetched), search still shows snippets and logs
    no errors."""
    if not PAGES:
        pytest.fail(BOOK_MISSING)
    url = (ROOT / "search.html").as_uri() + "?q=Kalman"
    with _SyncOpen(browser, url, viewport=bb.DESKTOP) as opened:
        _check_kalman_results(_search(opened, "Kalman"), "from file://")
        assert not opened.log.errors, opened.log.errors


# --- figures open their full-size image; the equations table on a phone -------------------------

FIGURE_PAGE = "book/ekf_thesis_filters.html"

FIRST_FIGURE = """() => {
    const img = document.querySelector("main figure img");
    if (!img) return null;
    const link = img.closest("a");
    const figure = img.closest("figure");
    figure.setAttribute("tabindex", "-1");
    figure.dataset.tabStart = "figure";
    return {natural: img.naturalWidth, alt: img.getAttribute("alt"),
            href: link ? link.getAttribute("href") : null,
            only_child: link ? link.children.length === 1 : false};
}"""


def test_a_figure_opens_its_full_size_image(browser: Browser | None, base_url: str | None) -> None:
    """A chapter's figure is a link, named by its alt text and reached by Tab with a visible focus
    outline, to a PNG as wide as the image the page shows."""
    if not PAGES:
        pytest.fail(BOOK_MISSING)
    with _SyncOpen(browser, base_url and bb.page_url(base_url, FIGURE_PAGE), viewport=bb.DESKTOP) as opened:
        page = opened.page
        figure = page.evaluate(FIRST_FIGURE)
        assert figure, f"{FIGURE_PAGE} has no figure"
        assert figure["href"], f"{FIGURE_PAGE}: the first figure's image is not a link"
        assert figure["href"].endswith(".png") and figure["only_child"], figure
        link = page.get_by_role("link", name=figure["alt"], exact=True)
        expect(link).to_have_count(1)
        page.focus('[data-tab-start="figure"]')
        page.keyboard.press("Tab")
        outline = page.evaluate("""() => {
            const el = document.activeElement;
            const style = getComputedStyle(el);
            return {tag: el.tagName, href: el.getAttribute("href"), style: style.outlineStyle,
                    width: parseFloat(style.outlineWidth)};
        }""")
        assert outline["tag"] == "A" and outline["href"] == figure["href"], (
            f"Tab from the figure reaches {outline}, not its link")
        assert outline["style"] != "none" and outline["width"] >= 2, f"no visible focus outline: {outline}"
        full = page.evaluate("""async (href) => {
            const img = new Image();
            img.src = new URL(href, document.baseURI).href;
            await img.decode();
            return img.naturalWidth;
        }""", figure["href"])
        assert full == figure["natural"], f"{figure['href']} is {full} px wide, the shown image {figure['natural']} px"
        assert not opened.log.errors, opened.log.errors


EQUATIONS_PAGE = "book/equations.html"

# Per table of the page: how far it scrolls sideways, and each code name broken inside a word
# (a span.pre laid out on more than one line) or at a line end that is not after "." or "_".
EQUATIONS_LAYOUT = """() => {
    const out = {page: document.documentElement.scrollWidth - document.documentElement.clientWidth,
                 scrolls: [], broken: [], names: 0};
    document.querySelectorAll("main table").forEach((table) => {
        for (let box = table; box && box.tagName !== "MAIN"; box = box.parentElement) {
            if (box.scrollWidth > box.clientWidth + 1)
                out.scrolls.push(`${box.tagName.toLowerCase()}.${box.className}: ${box.scrollWidth} px in ${box.clientWidth} px`);
        }
        table.querySelectorAll("code").forEach((code) => {
            out.names += 1;
            const spans = Array.from(code.querySelectorAll("span.pre"));
            spans.forEach((span, k) => {
                if (span.getClientRects().length > 1) out.broken.push(`${code.textContent} inside ${span.textContent}`);
                const next = spans[k + 1];
                if (next && next.getBoundingClientRect().top > span.getBoundingClientRect().top + 2
                    && !/[._]$/.test(span.textContent))
                    out.broken.push(`${code.textContent} after ${span.textContent}`);
            });
        });
    });
    return out;
}"""


def test_equations_table_reads_on_a_phone(browser: Browser | None, base_url: str | None) -> None:
    """At 390 px the equations page does not scroll sideways, neither does its table in its box,
    and no code name in it breaks except after a "." or a "_"."""
    if not PAGES:
        pytest.fail(BOOK_MISSING)
    with _SyncOpen(browser, base_url and bb.page_url(base_url, EQUATIONS_PAGE), viewport=bb.PHONE) as opened:
        page = opened.page
        page.wait_for_timeout(RESIZE_SETTLE_MS)
        layout = page.evaluate(EQUATIONS_LAYOUT)
        assert layout["names"] > 10, f"{EQUATIONS_PAGE}: only {layout['names']} code names in its table"
        assert layout["page"] <= 1, f"{EQUATIONS_PAGE} is {layout['page']} px wider than the phone"
        assert not layout["scrolls"], "the table scrolls sideways: " + "; ".join(layout["scrolls"])
        assert not layout["broken"], "names broken inside a word: " + "; ".join(layout["broken"][:10])


# --- code colours --------------------------------------------------------------------------------

# The colour of the text of each code block whose names and punctuation are written as plain
# text (_ext/plain_tokens.py), and of its operators (which keep their spans).
CODE_COLOURS = """() => {
    return Array.from(document.querySelectorAll("div.highlight.plain-tokens > pre"), (pre) => ({
        text: getComputedStyle(pre).color,
        operator: (pre.querySelector("span.o") && getComputedStyle(pre.querySelector("span.o")).color) || null,
    }));
}"""


def _rgb(hex_colour: str) -> str:
    return "rgb({}, {}, {})".format(*(int(hex_colour[i:i + 2], 16) for i in (0, 2, 4)))


def test_code_draws_names_in_the_colour_their_spans_had(browser: Browser | None, base_url: str | None) -> None:
    """In light and dark mode, a name in code is drawn in the colour the highlighting style gives
    names (the colour of the span it no longer has), and an operator in the style's own colour."""
    from pygments.styles import get_style_by_name
    from pygments.token import Name, Operator

    schemes = {"light": get_style_by_name("a11y-high-contrast-light"), "dark": get_style_by_name("a11y-high-contrast-dark")}
    with _SyncOpen(browser, base_url and bb.page_url(base_url, NAV_PAGE), viewport=bb.DESKTOP) as opened:
        for mode, style in schemes.items():
            opened.page.evaluate(SET_MODE, mode)
            blocks = opened.page.evaluate(CODE_COLOURS)
            assert len(blocks) > 5, f"{NAV_PAGE}: {len(blocks)} code blocks with plain-text names"
            assert {b["text"] for b in blocks} == {_rgb(style.style_for_token(Name)["color"])}, (mode, blocks[:3])
            operators = {b["operator"] for b in blocks} - {None}
            assert operators == {_rgb(style.style_for_token(Operator)["color"])}, (mode, operators)
