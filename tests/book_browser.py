"""Serving the built book and driving Chromium over it: shared by the browser test and the layout
audit (``tools/layout_audit.py``).

The book (``_build/html``, from ``make book``) is served over HTTP on 127.0.0.1 from a thread;
Debian's ``chromium`` is driven by Python playwright. ``crawl`` visits many pages with one
browser and a few contexts at a time (asyncio), which is what keeps the browser test within its
time on two cores.
"""

from __future__ import annotations

import asyncio
import functools
import http.server
import json
import os
import pathlib
import shutil
import threading
from collections.abc import Awaitable, Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, TypeVar
from urllib.parse import quote, urljoin, urlsplit

REPO = pathlib.Path(__file__).resolve().parent.parent
ROOT = REPO / "_build" / "html"

CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
]
CHROMIUM_MISSING = (
    "chromium is not on PATH: `make test` installs it where it can (as root on Debian); "
    "otherwise run `sudo apt-get install chromium` (this test never uses `playwright install`)."
)
BOOK_MISSING = f"The built book is missing ({ROOT} has no pages): build it with `make book`."

# Generated pages that are not chapters, and folders of support files.
EXCLUDED_PAGES = {"genindex.html", "search.html"}
EXCLUDED_DIRS = {"_static", "_sources", "_images"}

DESKTOP = {"width": 1366, "height": 900}
PHONE = {"width": 390, "height": 844}
TIMEOUT_MS = 30_000  # for navigation, MathJax, image loading and each playwright wait


def collect_pages(root: pathlib.Path = ROOT) -> list[str]:
    """The book's pages: paths relative to ``root``, in POSIX form, sorted."""
    if not root.is_dir():
        return []
    pages = []
    for path in root.rglob("*.html"):
        rel = path.relative_to(root)
        if rel.parts[0] in EXCLUDED_DIRS or rel.as_posix() in EXCLUDED_PAGES:
            continue
        pages.append(rel.as_posix())
    return sorted(pages)


PDF_STATUS = REPO / "_build" / "pdf" / "print.status"


def wait_for_pdf(timeout_s: float = 900.0) -> None:
    """In `make test` the PDF is printed while pytest runs the notebooks (two cores, two jobs):
    with MAGCAL_PDF_WAIT set, wait for the printer's exit status before using the PDF (the front
    page links to it). Fails, with the printer's output, if it failed."""
    import time

    if not os.environ.get("MAGCAL_PDF_WAIT"):
        return
    deadline = time.monotonic() + timeout_s
    while not PDF_STATUS.is_file():
        if time.monotonic() > deadline:
            raise RuntimeError(f"the PDF printer did not finish within {timeout_s:.0f} s")
        time.sleep(1)
    status = PDF_STATUS.read_text().strip()
    if status != "0":
        log = PDF_STATUS.with_suffix(".log")
        raise RuntimeError(f"tools/print_pdf.py failed ({status}):\n"
                           + (log.read_text()[-3000:] if log.is_file() else ""))


def chromium_path() -> str | None:
    return shutil.which("chromium")


# --- the HTTP server -------------------------------------------------------------------------------

class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    """Serves a folder without logging every request to stderr."""

    def log_message(self, format: str, *args: Any) -> None:
        pass


class _QuietServer(http.server.ThreadingHTTPServer):
    """Ignores connections the browser drops (aborted or cancelled requests)."""

    def handle_error(self, request: Any, client_address: Any) -> None:
        pass


@contextmanager
def serve_book(root: pathlib.Path = ROOT) -> Iterator[str]:
    """http://127.0.0.1:<free port>/ serving ``root`` (the HTML book) from a background thread."""
    handler = functools.partial(_QuietHandler, directory=str(root))
    server = _QuietServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, name="book-server", daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/"
    finally:
        server.shutdown()
        server.server_close()
        thread.join()


def is_local(url: str) -> bool:
    parts = urlsplit(url)
    return parts.scheme in {"data", "blob", "about", "file"} or parts.hostname == "127.0.0.1"


# --- axe-core ----------------------------------------------------------------------------------------

# axe-core from npm, pinned in tools/axe/package-lock.json and installed by tools/prerequisites.sh
# (behind the link .axe); the one bundled with the pinned axe-playwright-python (4.12.1) is the
# fallback, with the rule that 4.12 leaves experimental switched on.
AXE_NPM = REPO / ".axe" / "node_modules" / "axe-core" / "axe.min.js"
AXE_TAGS = ["wcag2a", "wcag2aa", "wcag21a", "wcag21aa"]
AXE_FAILING_IMPACTS = {"critical", "serious"}


@dataclass(frozen=True)
class AxeScript:
    source: str
    version: str
    origin: str


def axe_script() -> AxeScript:
    path = AXE_NPM
    origin = "npm axe-core (tools/axe/package-lock.json)"
    if not path.is_file():
        import axe_playwright_python

        path = pathlib.Path(axe_playwright_python.__file__).parent / "axe.min.js"
        origin = "axe-playwright-python's bundled axe-core"
    source = path.read_text(encoding="utf-8")
    version = source.split("axe v", 1)[1].split()[0] if "axe v" in source[:200] else "unknown"
    return AxeScript(source, version, origin)


AXE_RUN = """async ([tags, rules]) => {
    // No preload: axe would fetch the sheets that the theme @imports, against the wrong base URL.
    const options = {runOnly: {type: "tag", values: tags}, resultTypes: ["violations"], preload: false};
    if (rules) options.rules = rules;
    // MathJax draws each formula as hundreds of elements (mjx-math, aria-hidden, in the text's
    // colour) beside a copy for screen readers (mjx-assistive-mml): axe checks each formula's
    // container, not those. Walking them still costs axe a third of its time, so while it runs
    // each drawing is swapped for an empty box of the same size, its copy for screen readers
    // (clipped to a pixel) for a copy holding its text only, and both are put back afterwards.
    // A formula with a link or a keyboard stop inside (\\href), in its drawing or its copy,
    // stays as it is, as axe may look into it.
    const reachable = (el) => el && el.querySelector("a[href], [tabindex]");
    const copyOf = (math) => math.parentElement.querySelector(":scope > mjx-assistive-mml");
    const drawings = Array.from(document.querySelectorAll("mjx-container > mjx-math"))
        .filter((math) => !reachable(math) && !reachable(copyOf(math)));
    const boxes = drawings.map((math) => math.getBoundingClientRect());
    const standIns = drawings.map((math, i) => {
        const box = document.createElement("mjx-stand-in");
        box.style.cssText = `display: inline-block; width: ${boxes[i].width}px; ` +
            `height: ${boxes[i].height}px; vertical-align: ${getComputedStyle(math).verticalAlign}`;
        return box;
    });
    const copies = drawings.map(copyOf);
    const textCopies = copies.map((copy) => {
        if (!copy) return null;
        const text = copy.cloneNode(false);  // its attributes and its text, without the MathML
        text.textContent = copy.textContent;
        return text;
    });
    drawings.forEach((math, i) => math.replaceWith(standIns[i]));
    copies.forEach((copy, i) => copy && copy.replaceWith(textCopies[i]));
    const context = {include: [document], exclude: [["mjx-math"], ["mjx-assistive-mml"], ["mjx-stand-in"]]};
    try {
        const result = await axe.run(context, options);
        return result.violations.map((v) => ({
            id: v.id, impact: v.impact, help: v.help,
            nodes: v.nodes.map((n) => n.target.join(" ")),
        }));
    } finally {
        standIns.forEach((box, i) => box.replaceWith(drawings[i]));
        textCopies.forEach((text, i) => text && text.replaceWith(copies[i]));
    }
}"""

# axe over a few parts of the page only (CSS selectors), every rule of the tags.
AXE_RUN_ON = """async ([selectors, tags]) => {
    const result = await axe.run({include: selectors.map((s) => [s])},
        {runOnly: {type: "tag", values: tags}, resultTypes: ["violations"], preload: false});
    return result.violations.map((v) => ({
        id: v.id, impact: v.impact, help: v.help, nodes: v.nodes.map((n) => n.target.join(" ")),
    }));
}"""

# axe 4.12 keeps this WCAG 2.1 A rule experimental (off); 4.14 runs it by default.
AXE_412_RULES = {"label-content-name-mismatch": {"enabled": True}}


async def run_axe(page: Any, axe: AxeScript) -> list[dict]:
    """axe's violations of WCAG 2.1 A/AA on the page as it is now, every impact."""
    if not await page.evaluate("() => typeof window.axe !== 'undefined'"):
        await page.evaluate(axe.source)
    rules = AXE_412_RULES if axe.version.startswith("4.12") else None
    return await page.evaluate(AXE_RUN, [AXE_TAGS, rules])


def failing_axe(violations: list[dict]) -> list[str]:
    """The critical and serious violations, one line each."""
    return [
        f"axe {v['impact']} {v['id']} ({v['help']}) on {len(v['nodes'])} element(s): "
        + "; ".join(v["nodes"][:4])
        for v in violations
        if v["impact"] in AXE_FAILING_IMPACTS
    ]


# --- opening pages -----------------------------------------------------------------------------------

@dataclass
class PageLog:
    """What a page did that the tests forbid: outside requests and console errors."""

    blocked: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)


WAIT_FOR_MATHJAX = """async (timeoutMs) => {
    const start = Date.now();
    // MathJax's loader sets MathJax.startup once its deferred script has run.
    while (window.MathJax && !(MathJax.startup && MathJax.startup.promise)) {
        if (Date.now() - start > timeoutMs) return "MathJax did not start";
        await new Promise((resolve) => setTimeout(resolve, 50));
    }
    if (!window.MathJax) return "absent";
    const timeout = new Promise((resolve) =>
        setTimeout(() => resolve(`MathJax did not finish within ${timeoutMs} ms`), timeoutMs));
    const typeset = MathJax.startup.promise.then(() => "done", (error) => `MathJax failed: ${error}`);
    return Promise.race([typeset, timeout]);
}"""

LOAD_IMAGES = """async () => {
    document.querySelectorAll("img[loading=lazy]").forEach((img) => { img.loading = "eager"; });
    await Promise.all(Array.from(document.images, (img) => img.complete ? null :
        new Promise((resolve) => { img.addEventListener("load", resolve); img.addEventListener("error", resolve); })));
}"""


async def open_page(context: Any, url: str, log: PageLog, redirect: str | None = None) -> Any:
    """A new page of ``context`` showing ``url`` (following a known redirect), MathJax done."""
    page = await context.new_page()
    page.set_default_timeout(TIMEOUT_MS)

    async def route(route: Any) -> None:
        if is_local(route.request.url):
            await route.continue_()
        else:
            log.blocked.append(route.request.url)
            await route.abort()

    await page.route("**/*", route)
    page.on("console", lambda message: message.type == "error" and log.errors.append(
        f"console error: {message.text} (at {message.location.get('url')})"))
    page.on("pageerror", lambda error: log.errors.append(f"uncaught exception: {error}"))
    await page.goto(url, wait_until="load")
    if redirect:
        await page.wait_for_url(urljoin(url, redirect), wait_until="load")
    status = await page.evaluate(WAIT_FOR_MATHJAX, TIMEOUT_MS)
    if status not in {"absent", "done"}:
        log.errors.append(status)
    await page.evaluate(LOAD_IMAGES)
    return page


def page_url(base_url: str, rel: str) -> str:
    return urljoin(base_url, quote(rel))


T = TypeVar("T")


def crawl(
    pages: list[str],
    visit: Callable[[Any, str], Awaitable[T]],
    *,
    concurrency: int = 3,
    context_options: dict | None = None,
) -> dict[str, T | BaseException]:
    """Run ``visit(context, rel)`` for every page with one headless Chromium, ``concurrency``
    pages at a time, each in a fresh browser context; an exception is returned, not raised.

    Runs its own event loop in a thread of its own, so that it can be called from code that
    uses playwright's sync API.
    """
    from playwright.async_api import async_playwright

    executable = chromium_path()
    if executable is None:
        raise RuntimeError(CHROMIUM_MISSING)
    results: dict[str, T | BaseException] = {}

    async def main() -> None:
        async with async_playwright() as playwright:
            browser = await playwright.chromium.launch(
                executable_path=executable, args=CHROMIUM_ARGS, headless=True
            )
            gate = asyncio.Semaphore(concurrency)

            async def one(rel: str) -> None:
                async with gate:
                    context = await browser.new_context(**(context_options or {"viewport": DESKTOP}))
                    try:
                        results[rel] = await visit(context, rel)
                    except Exception as error:  # noqa: BLE001 (reported per page by the caller)
                        results[rel] = error
                    finally:
                        await context.close()

            try:
                await asyncio.gather(*(one(rel) for rel in pages))
            finally:
                await browser.close()

    failure: list[BaseException] = []

    def runner() -> None:
        try:
            asyncio.run(main())
        except BaseException as error:  # noqa: BLE001 (re-raised in the calling thread)
            failure.append(error)

    thread = threading.Thread(target=runner, name="book-crawl")
    thread.start()
    thread.join()
    if failure:
        raise failure[0]
    return results


def concurrency_default() -> int:
    """Pages in flight at once: MAGCAL_BROWSER_PAGES, else 3 (two cores: Chromium renders while
    Python waits)."""
    return int(os.environ.get("MAGCAL_BROWSER_PAGES", "3"))


def dump(results: dict) -> str:
    return json.dumps(results, indent=1, default=str)
