"""The pages' sources: the bookkeeping (glue calls, asserts) stays out of the code the reader sees."""

from __future__ import annotations

import importlib.util
import pathlib
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("bookkeeping", ROOT / "tools" / "bookkeeping.py")
bookkeeping = sys.modules.setdefault("bookkeeping", importlib.util.module_from_spec(_spec))
_spec.loader.exec_module(bookkeeping)

PAGES = bookkeeping.pages()
LIMIT = 0.02            # glue and assert lines may be at most 2 % of the book's visible code lines


def test_the_pages_are_found():
    names = {p.stem for p in PAGES}
    assert {"ekf", "ekf_model", "least_squares", "ann"} <= names


def test_glue_and_asserts_are_under_two_percent_of_the_visible_code():
    counts = {p.name: bookkeeping.count(p.read_text(encoding="utf-8")) for p in PAGES}
    code = sum(c.code for c in counts.values())
    kept = sum(c.bookkeeping for c in counts.values())
    worst = sorted(counts.items(), key=lambda kv: -kv[1].bookkeeping)[:3]
    assert kept <= LIMIT * code, (
        f"{kept} of {code} visible code lines are glue(...) or assert ({100 * kept / code:.1f} %); "
        f"most on {[(k, c.bookkeeping) for k, c in worst]}: run `python tools/bookkeeping.py hide`")


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_no_visible_cell_is_mostly_bookkeeping(page):
    crowded = bookkeeping.count(page.read_text(encoding="utf-8")).crowded
    assert not crowded, f"{page.name}: visible cells made mostly of glue or asserts, starting {crowded}"


def test_the_measure_sees_bookkeeping_and_the_split_moves_it():
    page = ('```{code-cell} ipython3\nx = 1\nassert x == 1\nglue("x", x, display=False)\n```\n\n'
            '```{code-cell} ipython3\n:tags: [remove-cell]\nassert x\n```\n')
    before = bookkeeping.count(page)
    assert (before.code, before.bookkeeping) == (3, 2) and before.crowded
    after = bookkeeping.hide(page)
    counted = bookkeeping.count(after)
    assert (counted.code, counted.bookkeeping, counted.crowded) == (1, 0, [])
    assert after.count(":tags: [remove-cell]") == 2 and "x = 1\n```" in after


def test_a_split_keeps_a_middle_expression_silent_and_a_cells_metadata():
    page = ('```{code-cell} ipython3\n---\nmystnb:\n  figure:\n    name: fig-x\n---\n'
            'table(1)\nassert ok\nplot(x);\n```\n')
    after = bookkeeping.hide(page)
    visible, hidden, last = after.split("\n\n")
    assert visible.rstrip().endswith("table(1);\n```") and "mystnb" not in visible
    assert ":tags: [remove-cell]" in hidden and "assert ok" in hidden
    assert "name: fig-x" in last and last.rstrip().endswith("plot(x);\n```")
