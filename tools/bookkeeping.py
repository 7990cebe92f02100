"""Keep the book's bookkeeping (``glue(...)`` calls and ``assert`` statements) out of sight.

A page shows the algorithm and its result; the glue that carries numbers into the prose and the
asserts that back its words run in cells the reader does not see. This tool measures that over
the MyST pages of ``book/`` and does the mechanical part of the move::

    python tools/bookkeeping.py report    # the share of glue/assert lines in visible code, per page
    python tools/bookkeeping.py hide      # split visible cells at their bookkeeping statements

``hide`` splits a visible code cell at the line ranges of its top-level ``glue(...)`` and
``assert`` statements (and of loops made of nothing else): the bookkeeping goes to a cell tagged
``remove-cell`` (``remove-input`` if it displays something) at the same point of the cell order,
so the page runs the same statements in the same order. A visible part that ends in a bare
expression which the split would make its cell's last gets a ``;``, so that it displays nothing
new. A cell's metadata (tags, a figure's caption and alt text, its name) stays with the visible
part that holds the cell's last statement. Solution cells are left alone.
"""

from __future__ import annotations

import ast
import pathlib
import re
import sys
from dataclasses import dataclass

ROOT = pathlib.Path(__file__).resolve().parent.parent
HIDDEN_TAGS = ("remove-cell", "remove-input")
CELL = re.compile(r"^```\{code-cell\}[^\n]*\n(?P<body>.*?)^```[ \t]*$", re.M | re.S)


@dataclass
class Cell:
    """One code cell of a page: its metadata block as written, its tags and its source."""

    start: int              # offset of the opening fence in the page
    end: int                # offset just after the closing fence
    header: str             # the opening fence line
    meta: str               # the metadata lines as written (":tags: [...]" or a --- YAML block ---)
    source: str
    tags: tuple[str, ...]

    @property
    def visible(self) -> bool:
        return not any(t in self.tags for t in HIDDEN_TAGS)


def _split_meta(body: str) -> tuple[str, str]:
    lines = body.splitlines(keepends=True)
    if lines and lines[0].strip() == "---":
        close = next(i for i in range(1, len(lines)) if lines[i].strip() == "---")
        return "".join(lines[:close + 1]), "".join(lines[close + 1:])
    k = 0
    while k < len(lines) and lines[k].startswith(":") and re.match(r"^:\w[\w-]*:", lines[k]):
        k += 1
    return "".join(lines[:k]), "".join(lines[k:])


def _tags(meta: str) -> tuple[str, ...]:
    m = re.search(r"^\s*:?tags:?\s*\[([^\]]*)\]", meta, re.M) or re.search(r"^tags:\s*\[([^\]]*)\]", meta, re.M)
    if m:
        return tuple(t.strip().strip("'\"") for t in m.group(1).split(",") if t.strip())
    m = re.search(r"^tags:\s*\n((?:\s+- .*\n)+)", meta, re.M)
    return tuple(t.strip()[2:].strip().strip("'\"") for t in m.group(1).splitlines()) if m else ()


def cells(text: str) -> list[Cell]:
    """The code cells of a MyST page, in order."""
    out = []
    for m in CELL.finditer(text):
        header = text[m.start():text.index("\n", m.start()) + 1]
        meta, source = _split_meta(m.group("body"))
        out.append(Cell(m.start(), m.end(), header, meta, source, _tags(meta)))
    return out


def _is_glue(node: ast.AST) -> bool:
    return (isinstance(node, ast.Expr) and isinstance(node.value, ast.Call)
            and isinstance(node.value.func, ast.Name) and node.value.func.id == "glue")


def _is_print(node: ast.Expr) -> bool:
    """A call that returns None and so displays nothing as a cell's last statement."""
    return (isinstance(node.value, ast.Call) and isinstance(node.value.func, ast.Name)
            and node.value.func.id in ("print", "glue"))


def is_bookkeeping(node: ast.stmt) -> bool:
    """A glue call, an assert, or a loop or branch made of nothing but those."""
    if _is_glue(node) or isinstance(node, ast.Assert):
        return True
    if isinstance(node, (ast.For, ast.If)) and not getattr(node, "orelse", None):
        return all(is_bookkeeping(n) for n in node.body)
    return False


def bookkeeping_lines(source: str) -> set[int]:
    """Line numbers (1-based) of ``source`` that belong to a glue call or an assert, at any depth."""
    lines: set[int] = set()
    for node in ast.walk(ast.parse(source)):
        if _is_glue(node) or isinstance(node, ast.Assert):
            lines.update(range(node.lineno, node.end_lineno + 1))
    return lines


def code_lines(source: str) -> set[int]:
    """Line numbers of ``source`` that hold code (not blank, not only a comment, not a magic)."""
    return {k for k, line in enumerate(source.splitlines(), 1)
            if line.strip() and not line.lstrip().startswith(("#", "%", "!"))}


@dataclass
class PageCount:
    """Visible code lines of a page, and those of them that are glue or asserts."""

    code: int
    bookkeeping: int
    crowded: list[str]       # visible cells whose code is mostly bookkeeping: their first lines


def count(text: str) -> PageCount:
    """Measure a MyST page's visible code cells."""
    total, kept, crowded = 0, 0, []
    for cell in cells(text):
        if not cell.visible or "solution" in cell.tags:
            code = code_lines(cell.source) if cell.visible else set()
            total += len(code)
            continue
        code = code_lines(cell.source)
        books = bookkeeping_lines(cell.source) & code
        total += len(code)
        kept += len(books)
        if code and 2 * len(books) > len(code):
            crowded.append(cell.source.splitlines()[0][:60])
    return PageCount(total, kept, crowded)


def _statement_spans(source: str) -> list[tuple[int, int, ast.stmt]]:
    """Each top-level statement with the lines it owns: comments and blank lines above it go with it."""
    body = ast.parse(source).body
    spans, first = [], 1
    for node in body:
        spans.append((first, node.end_lineno, node))
        first = node.end_lineno + 1
    n_lines = len(source.splitlines())
    if spans and spans[-1][1] < n_lines:
        spans[-1] = (spans[-1][0], n_lines, spans[-1][2])
    return spans


def _displays(node: ast.stmt) -> bool:
    """Whether a bookkeeping statement shows something (a glue without display=False)."""
    for n in ast.walk(node):
        if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id == "glue":
            kw = {k.arg: k.value for k in n.keywords}
            if not (isinstance(kw.get("display"), ast.Constant) and kw["display"].value is False):
                return True
    return False


def _fence(header: str, meta: str, source: str) -> str:
    return f"{header}{meta}{source.rstrip()}\n```"


def split_cell(cell: Cell) -> str | None:
    """The cell rewritten as visible and hidden parts, or None when there is nothing to move."""
    if not cell.visible or "solution" in cell.tags:
        return None
    try:
        spans = _statement_spans(cell.source)
    except SyntaxError:
        return None
    if not any(is_bookkeeping(node) for _, _, node in spans):
        return None
    lines = cell.source.splitlines()
    groups: list[tuple[bool, list[tuple[int, int, ast.stmt]]]] = []
    for span in spans:
        hidden = is_bookkeeping(span[2])
        if groups and groups[-1][0] == hidden:
            groups[-1][1].append(span)
        else:
            groups.append((hidden, [span]))
    visible_groups = [k for k, (hidden, _) in enumerate(groups) if not hidden]
    if not visible_groups:                           # all bookkeeping: the whole cell hides
        hidden_tag = "remove-input" if any(_displays(n) for _, _, n in spans) else "remove-cell"
        return _fence(cell.header, _with_tag(cell.meta, hidden_tag), cell.source)
    keeper = visible_groups[-1]                      # holds the cell's last visible statement
    parts = []
    for k, (hidden, group) in enumerate(groups):
        first, last = group[0][0], group[-1][1]
        while first <= last and not lines[first - 1].strip():
            first += 1                               # blank lines at a split are dropped
        text_lines = lines[first - 1:last]
        if not text_lines:
            continue
        if hidden:
            tag = "remove-input" if any(_displays(n) for _, _, n in group) else "remove-cell"
            parts.append(_fence(cell.header, f":tags: [{tag}]\n", "\n".join(text_lines)))
            continue
        node = group[-1][2]
        if k != len(groups) - 1 and isinstance(node, ast.Expr) and not _is_print(node):
            # it was not the cell's last statement, so it displayed nothing: keep it so
            end = node.end_lineno - first
            while end >= 0 and not text_lines[end].strip():
                end -= 1
            if not text_lines[end].rstrip().endswith(";"):
                text_lines[end] = text_lines[end].rstrip() + ";"
        parts.append(_fence(cell.header, cell.meta if k == keeper else _without_figure(cell.meta),
                            "\n".join(text_lines)))
    return "\n\n".join(parts)


def _with_tag(meta: str, tag: str) -> str:
    if not meta.strip():
        return f":tags: [{tag}]\n"
    if re.search(r"^:?tags:?\s*\[", meta, re.M):
        return re.sub(r"^(:?tags:?\s*\[)", rf"\g<1>{tag}, ", meta, count=1, flags=re.M)
    if meta.startswith("---"):
        return meta.replace("---\n", f"---\ntags: [{tag}]\n", 1)
    return f":tags: [{tag}]\n" + meta


def _without_figure(meta: str) -> str:
    """Metadata for a visible part that is not the cell's keeper: its tags only."""
    tags = _tags(meta)
    return f":tags: [{', '.join(tags)}]\n" if tags else ""


def hide(text: str) -> str:
    """The page with every visible cell's bookkeeping split out into hidden cells."""
    out, pos = [], 0
    for cell in cells(text):
        new = split_cell(cell)
        if new is None:
            continue
        out.append(text[pos:cell.start])
        out.append(new)
        pos = cell.end
    out.append(text[pos:])
    return "".join(out)


def pages() -> list[pathlib.Path]:
    return [p for p in sorted((ROOT / "book").glob("*.md"))
            if p.read_text(encoding="utf-8").startswith("---\njupytext:")]


def main(argv: list[str]) -> int:
    if argv not in (["report"], ["hide"]):
        print(__doc__, file=sys.stderr)
        return 2
    if argv == ["hide"]:
        for page in pages():
            text = page.read_text(encoding="utf-8")
            new = hide(text)
            if new != text:
                page.write_text(new, encoding="utf-8")
                print(f"split {page.relative_to(ROOT)}")
    total = kept = 0
    for page in pages():
        c = count(page.read_text(encoding="utf-8"))
        total, kept = total + c.code, kept + c.bookkeeping
        print(f"{page.name:36} {c.bookkeeping:4d} of {c.code:5d} visible code lines"
              + (f"; mostly bookkeeping: {c.crowded}" if c.crowded else ""))
    print(f"{'book':36} {kept:4d} of {total:5d} ({100 * kept / max(total, 1):.1f} %)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
