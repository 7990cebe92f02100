"""tools/execute_pages.py's kernels: a kernel that runs several pages resets itself between them,
so that a page sees nothing of the page before and prints what a fresh kernel prints."""

from __future__ import annotations

import pathlib
import sys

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
