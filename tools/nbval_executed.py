"""A pytest plugin that keeps what nbval's run of each notebook produced, for the book's build.

nbval executes every generated notebook (``notebooks/*.ipynb``) cell by cell and checks that each
cell runs. The book's build would execute the same code once more; with this plugin
(``pytest -p nbval_executed --nbval-save-executed DIR``, ``tools/`` on ``PYTHONPATH``) every
notebook whose cells all passed is written to ``DIR`` with the outputs nbval's kernel returned,
and ``tools/execute_pages.py --executed DIR`` hands them to the build. A notebook with a failed
or skipped cell is not written, so its page is executed again by the build.

nbval runs each cell without storing it in the kernel's history, and IPython decides whether a
cell ending in ``;`` is quiet by looking at the last cell of that history: under nbval such a
cell still returns its value. The plugin drops that value, by IPython's own rule, so that the
saved outputs are those a notebook front end (and the book's own executor) would show.
"""

from __future__ import annotations

import copy
import pathlib

import nbformat
import pytest
from IPython.core.displayhook import DisplayHook

_KEY = pytest.StashKey[dict]()


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--nbval-save-executed", metavar="DIR", default=None,
                     help="write each notebook whose cells all passed, with nbval's outputs, to DIR")


def pytest_configure(config: pytest.Config) -> None:
    config.stash[_KEY] = {}


def _output(out: dict) -> nbformat.NotebookNode:
    kind = out["output_type"]
    if kind == "stream":
        return nbformat.v4.new_output("stream", name=out["name"], text=out["text"])
    if kind == "execute_result":
        return nbformat.v4.new_output("execute_result", data=out["data"], metadata=out.get("metadata", {}),
                                      execution_count=out.get("execution_count"))
    return nbformat.v4.new_output(kind, data=out.get("data", {}), metadata=out.get("metadata", {}))


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo):
    outcome = yield
    report = outcome.get_result()
    if report.when != "call" or not hasattr(item, "test_outputs") or not hasattr(item, "cell_num"):
        return
    runs = item.config.stash[_KEY].setdefault(str(item.parent.path), {"nb": item.parent.nb, "cells": {}})
    runs["cells"][item.cell_num] = list(item.test_outputs or []) if report.passed else None


def pytest_sessionfinish(session: pytest.Session) -> None:
    folder = session.config.getoption("--nbval-save-executed")
    if folder is None:
        return
    out_dir = pathlib.Path(folder)
    out_dir.mkdir(parents=True, exist_ok=True)
    for path, run in session.config.stash[_KEY].items():
        nb = copy.deepcopy(run["nb"])
        code = [c for c in nb.cells if c.cell_type == "code"]
        cells = run["cells"]
        if len(cells) != len(code) or any(outs is None for outs in cells.values()):
            continue                     # a cell failed or did not run: the build runs the page
        for count, cell in enumerate(code, start=1):
            quiet = DisplayHook.semicolon_at_end_of_expression(cell.source)
            cell.outputs = [_output(o) for o in cells[count - 1]
                            if not (quiet and o["output_type"] == "execute_result")]
            cell.execution_count = count
        nbformat.write(nb, out_dir / pathlib.Path(path).name)
