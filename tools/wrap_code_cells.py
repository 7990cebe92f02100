"""Wrap the shown code cells of the MyST pages to the column's width.

The book's column holds about 85 characters of the theme's code font at 1366 px (82 inside an
exercise or a solution, whose box is indented). This tool finds, in every code cell a reader
sees (not tagged ``remove-cell`` or ``remove-input``), the lines longer than that, and lets
``ruff format`` rewrap only the statements that hold them (``--range``), so that the rest of the
cell stays as written. The cell's metadata lines (``:tags:``, a ``---`` YAML block) and the
Markdown around the cells are not touched; IPython magics are kept aside while ruff reads the
cell. Long strings and comments are beyond a formatter: they are listed for wrapping by hand::

    python tools/wrap_code_cells.py report [FILE ...]   # the lines too long, per cell
    python tools/wrap_code_cells.py wrap [FILE ...]     # rewrap them; then list what is left

Without files, every ``book/*.md`` and ``exercises/*.md``.
"""

from __future__ import annotations

import ast
import io
import pathlib
import re
import shutil
import subprocess
import sys
import tokenize

ROOT = pathlib.Path(__file__).resolve().parent.parent
WIDTH = 85                # characters of code font in the column at 1366 px
BOXED_WIDTH = 82          # inside an exercise's or a solution's box
HIDDEN_TAGS = ("remove-cell", "remove-input")
FENCE = re.compile(r"^```\{code-cell\}[^\n]*$")
BOX_START = re.compile(r"^```\{(exercise|solution)-start\}")
BOX_END = re.compile(r"^```\{(exercise|solution)-end\}")
MAGIC = re.compile(r"^\s*[%!]")
MAGIC_MARK = "#__magic__ "


def _ruff() -> str:
    local = ROOT / ".venv" / "bin" / "ruff"
    return str(local) if local.exists() else (shutil.which("ruff") or "ruff")


def _meta_length(body: list[str]) -> int:
    """How many of a cell's first lines are metadata (``:key: value`` lines or a YAML block)."""
    if body and body[0].strip() == "---":
        return next(k for k in range(1, len(body)) if body[k].strip() == "---") + 1
    k = 0
    while k < len(body) and re.match(r"^:\w[\w-]*:", body[k]):
        k += 1
    return k


def code_cells(lines: list[str]) -> list[tuple[int, int, int, bool]]:
    """(first code line, end, width, shown) for each code cell: line indices into ``lines``."""
    out = []
    boxed = False
    k = 0
    while k < len(lines):
        if BOX_START.match(lines[k]):
            boxed = True
        elif BOX_END.match(lines[k]):
            boxed = False
        if FENCE.match(lines[k]):
            end = next(j for j in range(k + 1, len(lines)) if lines[j].rstrip() == "```")
            body = lines[k + 1:end]
            meta = _meta_length(body)
            text = "\n".join(body[:meta])
            shown = not any(tag in text for tag in HIDDEN_TAGS)
            out.append((k + 1 + meta, end, BOXED_WIDTH if boxed else WIDTH, shown))
            k = end
        k += 1
    return out


def _format_range(source: str, first: int, last: int, width: int) -> str | None:
    """``source`` with the statements on lines ``first``..``last`` (1-based) rewrapped."""
    end_col = len(source.splitlines()[last - 1]) + 1
    run = subprocess.run(
        [_ruff(), "format", "--isolated", f"--line-length={width}",
         f"--range={first}:1-{last}:{end_col}", "--stdin-filename", "cell.py", "-"],
        input=source, capture_output=True, text=True)
    return run.stdout if run.returncode == 0 else None


def _statement_span(tree: ast.Module, line: int) -> tuple[int, int]:
    """The innermost simple statement's lines that hold ``line``; the line alone if none does."""
    best = (line, line)
    for node in ast.walk(tree):
        if isinstance(node, ast.stmt) and node.lineno <= line <= node.end_lineno:
            if not isinstance(node, (ast.FunctionDef, ast.ClassDef, ast.For, ast.While, ast.If,
                                     ast.With, ast.Try, ast.AsyncFunctionDef)) or node.lineno == line:
                best = (node.lineno, node.end_lineno)
    return best


def _statements(tree: ast.Module) -> list[ast.stmt]:
    nodes = [node for node in ast.walk(tree) if isinstance(node, ast.stmt)]
    return sorted(nodes, key=lambda node: (node.lineno, node.col_offset))


def _semicolons(source: str) -> list[bool]:
    """For each statement in source order: whether a ``;`` ends its line (it hides the display)."""
    lines = [line.encode() for line in source.splitlines()]  # ast's columns count UTF-8 bytes
    return [bool(re.match(rb"^\s*;\s*(#.*)?$", lines[node.end_lineno - 1][node.end_col_offset:]))
            for node in _statements(ast.parse(source))]


def _restore_semicolons(source: str, flags: list[bool]) -> str:
    """``source`` with a ``;`` after each statement flagged, where ruff removed it."""
    lines = [line.encode() for line in source.splitlines()]
    nodes = _statements(ast.parse(source))
    assert len(nodes) == len(flags), "the formatter changed the statements"
    for node, flag in sorted(zip(nodes, flags), key=lambda pair: -pair[0].end_lineno):
        line = lines[node.end_lineno - 1]
        rest = line[node.end_col_offset:]
        if flag and not rest.lstrip().startswith(b";"):
            lines[node.end_lineno - 1] = line[:node.end_col_offset] + b";" + rest
    return "\n".join(line.decode() for line in lines) + "\n"


def _trailing_comments(source: str, width: int) -> str:
    """Over-long lines whose trailing comment makes them so: the gap before the comment shrunk
    to two spaces, or, if that is not enough, the comment put on its own line above."""
    lines = source.splitlines()
    comments = {}
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type == tokenize.COMMENT and token.line[:token.start[1]].strip():
            comments[token.start[0]] = token.start[1]
    for number in sorted(comments, reverse=True):
        line = lines[number - 1]
        if len(line) <= width:
            continue
        code, comment = line[:comments[number]].rstrip(), line[comments[number]:]
        if len(code) + 2 + len(comment) <= width:
            lines[number - 1] = f"{code}  {comment}"
        elif len(code) <= width:
            indent = code[:len(code) - len(code.lstrip())]
            lines[number - 1:number] = [indent + comment, code]
    return "\n".join(lines) + "\n"


def wrap_cell(code: list[str], width: int) -> list[str]:
    """The cell's code lines with its over-long statements rewrapped by ruff."""
    masked = [MAGIC_MARK + line if MAGIC.match(line) else line for line in code]
    source = "\n".join(masked) + "\n"
    try:
        flags = _semicolons(source)
        source = _trailing_comments(source, width)
    except (SyntaxError, tokenize.TokenError):
        return code
    tried: set[tuple[int, int]] = set()
    while True:
        try:
            tree = ast.parse(source)
        except SyntaxError:
            return code
        lines = source.splitlines()
        spans = [_statement_span(tree, n) for n, line in enumerate(lines, 1) if len(line) > width]
        spans = [s for s in spans if s not in tried]
        if not spans:
            break
        tried.add(spans[0])
        result = _format_range(source, *spans[0], width)
        if result is not None:
            source = result
    source = _restore_semicolons(source, flags)
    return [line[len(MAGIC_MARK):] if line.startswith(MAGIC_MARK) else line
            for line in source.rstrip("\n").split("\n")]


def long_lines(path: pathlib.Path) -> list[tuple[int, int, int]]:
    """(line number, length, width) of each shown code line longer than its column."""
    lines = path.read_text(encoding="utf-8").split("\n")
    return [(n + 1, len(lines[n]), width)
            for first, end, width, shown in code_cells(lines) if shown
            for n in range(first, end) if len(lines[n]) > width]


def wrap_file(path: pathlib.Path) -> bool:
    lines = path.read_text(encoding="utf-8").split("\n")
    changed = False
    for first, end, width, shown in reversed(code_cells(lines)):
        code = lines[first:end]
        if not shown or all(len(line) <= width for line in code):
            continue
        new = wrap_cell(code, width)
        if new != code:
            lines[first:end] = new
            changed = True
    if changed:
        path.write_text("\n".join(lines), encoding="utf-8")
    return changed


def main(argv: list[str]) -> int:
    if not argv or argv[0] not in ("report", "wrap"):
        print(__doc__)
        return 2
    files = [pathlib.Path(a) for a in argv[1:]] or sorted(
        [*ROOT.glob("book/*.md"), *ROOT.glob("exercises/*.md")])
    if argv[0] == "wrap":
        for path in files:
            if wrap_file(path):
                print(f"rewrapped {path}")
    left = 0
    for path in files:
        for number, length, width in long_lines(path):
            print(f"{path}:{number}: {length} > {width} characters")
            left += 1
    print(f"{left} shown code lines longer than the column")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
