"""How the built book fits its column (``make audit``): per page, every display equation wider
than the column at 1366 px, every code block and output that scrolls sideways at 1366 px, the
page if it scrolls sideways at 390 px, and every figure whose smallest text (tick labels,
legends, labels, titles) is under 9 px on screen at 1366 px (and each page's smallest figure
text, px). The measurements are those of tests/layout_audit.py, which says how each is taken.

Usage::

    python tools/layout_audit.py            # report; exit 0
    python tools/layout_audit.py --strict   # exit 1 when anything is found
    python tools/layout_audit.py --json out.json
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
from collections import Counter

REPO = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))

import book_browser as bb  # noqa: E402  (the browser helpers live beside the tests)
import layout_audit as la  # noqa: E402


def audit(pages: list[str], smallest: dict[str, float | None]) -> dict[str, list[la.Finding] | BaseException]:
    """The findings of every page; ``smallest`` receives each page's smallest figure text (px)."""
    rules = set(la.RULES)
    with bb.serve_book() as base_url:

        async def visit(context, rel):
            log = bb.PageLog()
            page = await bb.open_page(context, bb.page_url(base_url, rel), log)
            found = await la.measure_desktop(page, bb.ROOT / rel, rules)
            sizes = [m[1] for f in await page.evaluate(la.FIGURES)
                     if (m := la.text_px(f, bb.ROOT / rel)) and m[1] is not None]
            smallest[rel] = min(sizes) if sizes else None
            await page.set_viewport_size(bb.PHONE)
            await page.wait_for_timeout(300)
            found += await la.measure_phone(page, rules)
            await page.close()
            return found

        return bb.crawl(pages, visit, concurrency=bb.concurrency_default())


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--strict", action="store_true", help="exit 1 when anything is found")
    parser.add_argument("--json", type=pathlib.Path, help="also write the findings as JSON here")
    args = parser.parse_args(argv)
    pages = [rel for rel in bb.collect_pages() if rel != "index.html"]
    if not pages:
        print(bb.BOOK_MISSING, file=sys.stderr)
        return 1
    if bb.chromium_path() is None:
        print(bb.CHROMIUM_MISSING, file=sys.stderr)
        return 1
    smallest: dict[str, float | None] = {}
    results = audit(pages, smallest)
    counts: dict[str, Counter] = {}
    total = 0
    for rel in pages:
        result = results[rel]
        if isinstance(result, BaseException):
            print(f"{rel}: could not be measured: {result}")
            total += 1
            continue
        counts[rel] = Counter(finding.rule for finding in result)
        total += len(result)
        if result:
            print(f"\n{rel}")
            for finding in result:
                print(f"  {finding}")
    width = max(len(rel) for rel in pages)
    print("\nFindings per page and rule (1366 px; the page at 390 px):")
    print(f"  {'page':<{width}}  " + "  ".join(la.RULES))
    for rel, count in counts.items():
        print(f"  {rel:<{width}}  " + "  ".join(f"{count[rule]:>{len(rule)}}" for rule in la.RULES))
    overall = sum(counts.values(), Counter())
    print(f"  {'all pages':<{width}}  " + "  ".join(f"{overall[rule]:>{len(rule)}}" for rule in la.RULES))
    print("\nSmallest figure text on screen at 1366 px (px; pages with figures):")
    for rel in pages:
        if smallest.get(rel) is not None:
            print(f"  {rel:<{width}}  {smallest[rel]:5.1f}")
    if args.json:
        args.json.write_text(json.dumps(
            {rel: [vars(f) for f in r] if not isinstance(r, BaseException) else str(r)
             for rel, r in results.items()}, indent=1) + "\n", encoding="utf-8")
    return 1 if args.strict and total else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
