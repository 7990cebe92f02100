"""Read each page once ``tools/execute_pages.py`` has executed it, so that the two run side by side.

``make book`` starts the build beside the execution of the pages (``execute_pages.py -- BUILD COMMAND``):
the build loads its extensions, reads the pages that are not notebooks and each page that has
been executed while the kernels run the others, instead of starting when the last page is done.
The script hands over a folder in ``MAGCAL_AWAIT_PAGES`` holding

- ``order``: the pages it executes, as document names, one per line, in the order in which its
  kernels take them up;
- ``pid``: its process id;
- ``<document name with "/" as "--">.done``: written once the page's outputs are in the build's
  jupyter-cache, or once the page failed (the build then executes it and reports its error in
  the usual way).

Here the pages of ``order`` are read last, in that order, and the build waits before reading each
until its ``.done`` exists, or until the process of ``pid`` has ended (the build then finds the page
in the cache or executes it itself). Without ``MAGCAL_AWAIT_PAGES`` this extension does nothing.
"""

from __future__ import annotations

import os
import pathlib
import time
from typing import Any

ENV = "MAGCAL_AWAIT_PAGES"
POLL_S = 0.05


def marker(folder: pathlib.Path, docname: str) -> pathlib.Path:
    """The file that says the page ``docname`` (e.g. ``book/kalman``) is done."""
    return folder / (docname.replace("/", "--") + ".done")


def _folder() -> pathlib.Path | None:
    value = os.environ.get(ENV)
    return pathlib.Path(value) if value else None


def _order(folder: pathlib.Path) -> list[str]:
    return (folder / "order").read_text(encoding="utf-8").split()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def reorder(docnames: list[str], order: list[str]) -> None:
    """``docnames`` in place: the pages not in ``order`` first, as they were, then those of
    ``order``, in its order."""
    rank = {name: k for k, name in enumerate(order)}
    docnames.sort(key=lambda name: (name in rank, rank.get(name, 0)))


def _reorder_docs(app: Any, env: Any, docnames: list[str]) -> None:
    folder = _folder()
    if folder is not None:
        reorder(docnames, _order(folder))


def wait_for(folder: pathlib.Path, docname: str, pid: int) -> None:
    """Return once ``docname``'s marker exists in ``folder`` or the process ``pid`` has ended."""
    done = marker(folder, docname)
    while not done.exists() and _alive(pid):
        time.sleep(POLL_S)


def _await_page(app: Any, docname: str, source: list[str]) -> None:
    folder = _folder()
    if folder is not None and docname in _order(folder):
        wait_for(folder, docname, int((folder / "pid").read_text(encoding="utf-8")))


def setup(app: Any) -> dict[str, Any]:
    app.connect("env-before-read-docs", _reorder_docs)
    app.connect("source-read", _await_page)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
