"""tools/execute_pages.py's kernels: a kernel that runs several pages resets itself between them,
so that a page sees nothing of the page before and prints what a fresh kernel prints."""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys
import tempfile
import threading
import time

import nbformat
import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))
import execute_pages  # noqa: E402

pytestmark = pytest.mark.slow  # starts Jupyter kernels

HEADER = """---
kernelspec:
  display_name: Python 3
  language: python
  name: python3
---

# A page
"""


def page(tmp_path: pathlib.Path, name: str, *cells: str) -> pathlib.Path:
    path = tmp_path / f"{name}.md"
    path.write_text(HEADER + "".join(f"\n```{{code-cell}} ipython3\n{c}\n```\n" for c in cells))
    return path


def outputs(text: str) -> list[list[dict]]:
    nb = nbformat.reads(text, as_version=4)
    return [[{k: v for k, v in o.items() if k != "execution_count"} for o in c.outputs]
            for c in nb.cells if c.cell_type == "code"]


def test_a_reused_kernel_forgets_the_page_before_and_prints_what_a_fresh_one_prints(tmp_path):
    first = page(tmp_path, "first", "import matplotlib.pyplot as plt\nleft_over = 41\nplt.figure();",
                 "print(left_over + 1)")
    second = page(tmp_path, "second",
                  "import matplotlib.pyplot as plt\nprint('left_over' in globals(), len(plt.get_fignums()))",
                  "import numpy as np\nnp.arange(3)")
    km = execute_pages.KernelManager(kernel_name="python3")
    km.start_kernel(cwd=str(tmp_path))
    try:
        ran = [execute_pages.execute_in(km, str(p), timeout=60) for p in (first, second)]
    finally:
        km.shutdown_kernel(now=True)
    assert [r[2] for r in ran] == [None, None], ran
    assert outputs(ran[0][1])[1][0]["text"] == "42\n"
    assert outputs(ran[1][1])[0][0]["text"] == "False 0\n"     # no name, no figure left over
    fresh = execute_pages.execute_page(str(second), timeout=60)
    assert fresh[2] is None
    assert outputs(ran[1][1]) == outputs(fresh[1])
    assert len(nbformat.reads(ran[1][1], as_version=4).cells) == len(execute_pages.read_page(second).cells)
    # the build finds the executed page in its cache by the hash of the page as it reads it
    from jupyter_cache import get_cache

    cache = get_cache(str(tmp_path / "cache"))
    _, executed_key = cache.create_hashed_notebook(nbformat.reads(ran[1][1], as_version=4))
    _, page_key = cache.create_hashed_notebook(execute_pages.read_page(second))
    assert executed_key == page_key


def test_a_failing_page_is_reported_and_the_kernel_goes_on(tmp_path):
    bad = page(tmp_path, "bad", "raise RuntimeError('on purpose')")
    good = page(tmp_path, "good", "print(1 + 1)")
    km = execute_pages.KernelManager(kernel_name="python3")
    km.start_kernel(cwd=str(tmp_path))
    try:
        failed = execute_pages.execute_in(km, str(bad), timeout=60)
        after = execute_pages.execute_in(km, str(good), timeout=60)
    finally:
        km.shutdown_kernel(now=True)
    assert failed[1] is None and "on purpose" in failed[2]
    assert after[2] is None and outputs(after[1])[0][0]["text"] == "2\n"


# A build beside the pages (execute_pages.py -- COMMAND): it reads the pages in the order given,
# each once its marker is there, and finds it in the cache then; the script's status is the build's.
FAKE_BUILD = """
import os, pathlib, signal, sys
signal.alarm(60)  # a marker that never comes fails the test instead of hanging it
sys.path[:0] = [{ext!r}, {tools!r}]
import await_pages, execute_pages
from jupyter_cache import get_cache
folder = pathlib.Path(os.environ[await_pages.ENV])
pid = int((folder / "pid").read_text())
cache = get_cache({cache!r})
for name in (folder / "order").read_text().split():
    await_pages.wait_for(folder, name, pid)
    cache.match_cache_notebook(execute_pages.read_page(pathlib.Path(name + ".md")))  # KeyError if absent
    print("read", pathlib.Path(name).name, flush=True)
"""


def run_with_fake_build(tmp_path, *pages):
    cache = tmp_path / "cache"
    script = FAKE_BUILD.format(ext=str(ROOT / "_ext"), tools=str(ROOT / "tools"), cache=str(cache))
    return execute_pages.main(["--jobs", "2", "--cache", str(cache), *map(str, pages), "--",
                               sys.executable, "-c", script])


def test_the_build_beside_the_pages_reads_each_once_it_is_stored(tmp_path, capfd):
    small = page(tmp_path, "small", "print(1)")
    large = page(tmp_path, "large", "import time\ntime.sleep(1.5)\n# " + "x" * 400, "print(2)")
    assert run_with_fake_build(tmp_path, small, large) == 0
    out = capfd.readouterr().out
    assert out.index("read large") > out.index("large.md in")        # after the page was stored
    assert out.index("read small") > out.index("read large")         # in the kernels' order
    assert not any(f.name.startswith("magcal-await-pages-") for f in pathlib.Path(tempfile.gettempdir()).iterdir()
                   if f.is_dir() and (f / "pid").is_file() and (f / "pid").read_text() == str(os.getpid()))


def test_a_page_that_fails_is_marked_done_and_the_build_s_status_is_returned(tmp_path, capfd):
    bad = page(tmp_path, "bad", "raise RuntimeError('on purpose')")
    assert run_with_fake_build(tmp_path, bad) == 1                    # the fake build's KeyError
    captured = capfd.readouterr()
    assert "bad.md failed" in captured.err and "KeyError" in captured.err


def test_the_build_reads_the_other_pages_first_then_the_executed_ones_in_their_order():
    await_pages = execute_pages.await_pages
    names = ["intro", "book/b", "api", "book/a", "references"]
    await_pages.reorder(names, ["book/a", "book/b"])
    assert names == ["intro", "api", "references", "book/a", "book/b"]


def test_waiting_ends_with_the_marker_or_with_the_executing_process(tmp_path):
    await_pages = execute_pages.await_pages
    ended = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                           text=True, check=True)
    start = time.perf_counter()
    await_pages.wait_for(tmp_path, "book/kalman", int(ended.stdout))   # that process is gone
    assert time.perf_counter() - start < 1
    timer = threading.Timer(0.3, await_pages.marker(tmp_path, "book/kalman").touch)
    timer.start()
    await_pages.wait_for(tmp_path, "book/kalman", os.getpid())
    assert await_pages.marker(tmp_path, "book/kalman").exists()
    timer.join()


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")  # the lane's error
def test_a_page_left_without_a_result_is_failed_and_the_build_does_not_wait_for_it(tmp_path, capfd,
                                                                                   monkeypatch):
    """A kernel's lane that ends on an error it does not catch leaves its page without a result:
    the build must still get its marker (and then executes it), not wait for it forever."""
    ok, lost = page(tmp_path, "ok", "print(1)"), page(tmp_path, "lost", "print(2)")
    execute_in = execute_pages.execute_in

    def unreachable(km, path, timeout):
        if path == str(lost):
            raise OSError("the kernel cannot be reached")
        return execute_in(km, path, timeout)

    monkeypatch.setattr(execute_pages, "execute_in", unreachable)
    assert run_with_fake_build(tmp_path, ok, lost) == 1               # the fake build's KeyError
    captured = capfd.readouterr()
    assert "lost.md failed" in captured.err and "1 of 2 pages executed" in captured.out
    assert "read ok" in captured.out and "KeyError" in captured.err


def test_the_kernels_take_no_more_pages_once_stopped(tmp_path):
    """Ctrl-C sets ``stop``: the kernels finish the page they run and take no other (the
    script used to go on executing every page after it)."""
    pages = [page(tmp_path, f"p{k}", "print(1)") for k in range(3)]
    stop, reported = threading.Event(), []

    def report(*result):
        reported.append(result[0])
        stop.set()

    execute_pages.run_reusing_kernels(pages, 1, 60, report, stop)
    assert reported == [str(pages[0])]
