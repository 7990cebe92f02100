"""Execute the book's pages in parallel, into the cache the Sphinx build then reads.

Jupyter Book v1 executes its pages one after another while Sphinx reads them, and its reading
cannot run in parallel with this stack's extensions (``benchmarks/README.md`` says why). The pages
do not depend on one another, so this script executes them beforehand, one kernel per core, in the
same way the build would (myst-nb's reader, jupyter-cache's executor, each page's own folder as
the working directory), and stores each executed notebook in the build's jupyter-cache. The build
(``execute_notebooks: cache``) then finds every page there by the hash of its code and reads its
outputs instead of running it again. A page that fails here is not stored: the build runs it
again and reports its error in the usual way.

Each kernel runs its share of the pages one after another (the next largest page as soon as it is
free), its namespace reset and its figures closed between pages (``RESET``), so that a page finds
the modules already imported but nothing of the page before; ``--fresh-kernels`` starts a new
kernel for every page instead, as nbval does (the outputs are the same: ``--compare`` checks it).

``make test`` runs every page once under nbval as well; there ``tools/nbval_executed.py`` keeps the
outputs of nbval's run, and ``--executed DIR`` stores those in the cache instead of executing the
pages a second time (a page is taken from there only if its code cells are the page's, in order).

Given ``-- BUILD COMMAND`` at the end, the script starts that command (``make book``: the
strict HTML build) beside the kernels and stores each page as soon as it is done; the build's
extension ``_ext/await_pages.py`` reads the pages that are not notebooks first and then each
executed page once it is stored, so that the build's start-up and its reading of the pages run
while the kernels execute the rest. The script's exit status is then the build's.

Usage: ``python tools/execute_pages.py [--jobs N] [--cache PATH] [--executed DIR] [--fresh-kernels]
[PAGE.md ...] [-- BUILD COMMAND]``
(default: every page of ``_toc.yml`` that is a notebook, ``os.cpu_count()`` kernels,
``_build/.jupyter_cache``, no build).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import os
import pathlib
import queue
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from typing import NamedTuple

import nbformat
import yaml
from jupyter_cache import get_cache
from jupyter_cache.base import CacheBundleIn
from jupyter_cache.executors.utils import single_nb_execution
from jupyter_client.manager import KernelManager
from nbclient import NotebookClient
from myst_nb.core.read import is_myst_markdown_notebook, read_myst_markdown_notebook
from myst_parser.config.main import MdParserConfig

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "_ext"))
import await_pages  # noqa: E402  (the build's side of --: _ext/await_pages.py)


def _config() -> dict:
    return yaml.safe_load((ROOT / "_config.yml").read_text(encoding="utf-8"))


def toc_pages() -> list[pathlib.Path]:
    """The pages of ``_toc.yml`` that are MyST notebooks, in the table of contents' order."""
    toc = yaml.safe_load((ROOT / "_toc.yml").read_text(encoding="utf-8"))
    names: list[str] = [toc["root"]]

    def walk(node: object) -> None:
        if isinstance(node, dict):
            if "file" in node:
                names.append(node["file"])
            for value in node.values():
                walk(value)
        elif isinstance(node, list):
            for item in node:
                walk(item)

    walk({k: v for k, v in toc.items() if k != "root"})
    pages = []
    for name in names:
        path = ROOT / (name if name.endswith(".md") else name + ".md")
        if path.exists() and is_myst_markdown_notebook(path.read_text(encoding="utf-8")):
            pages.append(path)
    return pages


def _md_config() -> MdParserConfig:
    extensions = _config().get("parse", {}).get("myst_enable_extensions", [])
    return MdParserConfig(enable_extensions=set(extensions))


def read_page(path: pathlib.Path) -> nbformat.NotebookNode:
    """The notebook myst-nb reads from ``path`` (the same cells, sources and metadata)."""
    text = path.read_text(encoding="utf-8")
    return read_myst_markdown_notebook(text, config=_md_config(), add_source_map=True, path=str(path))


def execute_page(path: str, timeout: int) -> tuple[str, str | None, str | None, float]:
    """Execute one page in its own folder; (path, executed notebook as JSON or None, error, s)."""
    nb = read_page(pathlib.Path(path))
    result = single_nb_execution(nb, cwd=str(pathlib.Path(path).parent), allow_errors=False,
                                 timeout=timeout, meta_override=True)
    if result.err is not None:
        return path, None, result.exc_string or repr(result.err), result.time
    return path, nbformat.writes(nb), None, result.time


# Run in a kernel between two pages: the previous page's names, figures and output history go.
RESET = """get_ipython().run_line_magic("reset", "-f")
import matplotlib.pyplot
matplotlib.pyplot.close("all")
del matplotlib"""


def execute_in(km: KernelManager, path: str, timeout: int) -> tuple[str, str | None, str | None, float]:
    """Execute one page in the running kernel of ``km``, after RESET; as :func:`execute_page`."""
    nb = read_page(pathlib.Path(path))  # executed as read: the build finds it by its hash
    start = time.perf_counter()
    reset = km.client()
    reset.start_channels()
    try:
        reset.wait_for_ready(timeout=timeout)
        reply = reset.execute_interactive(RESET, timeout=timeout, output_hook=lambda msg: None)
        if reply["content"]["status"] != "ok":
            raise RuntimeError(f"the kernel's reset failed: {reply['content'].get('evalue')}")
        client = NotebookClient(nb, km=km, timeout=timeout, allow_errors=False, record_timing=False,
                                resources={"metadata": {"path": str(pathlib.Path(path).parent)}})
        try:
            client.execute()
        finally:
            if client.kc is not None:
                client.kc.stop_channels()
    except Exception as exc:  # a failing cell, a timeout, a dead kernel: the build reports it
        return path, None, f"{type(exc).__name__}: {exc}", time.perf_counter() - start
    finally:
        reset.stop_channels()
    return path, nbformat.writes(nb), None, time.perf_counter() - start


def run_reusing_kernels(pages: list[pathlib.Path], jobs: int, timeout: int, report,
                        stop: threading.Event | None = None) -> None:
    """Execute ``pages`` on ``jobs`` kernels, each taking the next page when it is free (and
    none once ``stop`` is set: the kernels finish the pages they run and are shut down)."""
    todo: queue.Queue[pathlib.Path] = queue.Queue()
    for page in pages:
        todo.put(page)

    def lane() -> None:
        km = KernelManager(kernel_name="python3")
        km.start_kernel(cwd=str(ROOT / "book"))
        try:
            while stop is None or not stop.is_set():
                try:
                    page = todo.get_nowait()
                except queue.Empty:
                    return
                result = execute_in(km, str(page), timeout)
                report(*result)
                if result[1] is None and not km.is_alive():
                    km.start_kernel(cwd=str(ROOT / "book"))
        finally:
            km.shutdown_kernel(now=True)

    threads = [threading.Thread(target=lane) for _ in range(min(jobs, len(pages)))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()


def outputs_from(executed: pathlib.Path, page: pathlib.Path) -> nbformat.NotebookNode | None:
    """The page as myst-nb reads it, with the outputs of an executed copy of its notebook, or None
    when there is no copy or its code cells are not the page's (the same sources, in order)."""
    copy_path = executed / (page.stem + ".ipynb")
    if not copy_path.is_file():
        return None
    ran = [c for c in nbformat.read(copy_path, as_version=4).cells if c.cell_type == "code"]
    nb = read_page(page)
    code = [c for c in nb.cells if c.cell_type == "code"]
    if len(ran) != len(code) or any(a.source != b.source for a, b in zip(ran, code)):
        print(f"execute_pages: {copy_path.name} is not {page.name}'s code; executing the page",
              file=sys.stderr)
        return None
    for cell, done in zip(code, ran):
        cell.outputs = done.outputs
        cell.execution_count = done.execution_count
    return nb


def _store(cache, path: str, nb: nbformat.NotebookNode, seconds: float | None) -> None:
    cache.cache_notebook_bundle(CacheBundleIn(nb, path, data={"execution_seconds": seconds}),
                                check_validity=False, overwrite=True)


class Build(NamedTuple):
    """The build started beside the pages (:func:`start_build`) and the folder it reads markers from."""

    process: subprocess.Popen
    folder: pathlib.Path


def docname(page: pathlib.Path) -> str:
    """Sphinx's name of a page: its path from the book's root, without ``.md`` (its absolute
    path for a page outside the book)."""
    page = page.resolve().with_suffix("")
    return (page.relative_to(ROOT) if page.is_relative_to(ROOT) else page).as_posix()


def start_build(command: list[str], pages: list[pathlib.Path]) -> Build:
    """Start ``command``, the book's build, which reads each of ``pages`` once it is done here.

    The build's extension ``_ext/await_pages.py`` reads the pages' order and this process's id
    from the folder handed over in its environment, and a page's marker (written by ``main``
    once the page is stored or has failed) from there.
    """
    folder = pathlib.Path(tempfile.mkdtemp(prefix="magcal-await-pages-"))
    (folder / "order").write_text("".join(docname(p) + "\n" for p in pages), encoding="utf-8")
    (folder / "pid").write_text(str(os.getpid()), encoding="utf-8")
    env = dict(os.environ, **{await_pages.ENV: str(folder)})
    try:
        return Build(subprocess.Popen(command, env=env, cwd=ROOT), folder)
    except BaseException:  # no such command: no folder left behind
        shutil.rmtree(folder, ignore_errors=True)
        raise


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    build_command = argv[argv.index("--") + 1:] if "--" in argv else []
    argv = argv[:argv.index("--")] if "--" in argv else argv
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pages", nargs="*", type=pathlib.Path, help="pages to execute (default: the table of contents)")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="kernels at once (default: the cores)")
    parser.add_argument("--cache", type=pathlib.Path, default=ROOT / "_build" / ".jupyter_cache",
                        help="the build's jupyter-cache folder (default _build/.jupyter_cache)")
    parser.add_argument("--executed", type=pathlib.Path, default=None,
                        help="a folder of notebooks already executed (nbval's run): their outputs are used")
    parser.add_argument("--fresh-kernels", action="store_true",
                        help="a new kernel for every page (default: one kernel per job, reset between pages)")
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs must be at least 1, got {args.jobs}")
    pages = [p.resolve() for p in args.pages] or toc_pages()
    for page in pages:
        if not page.is_file():
            parser.error(f"no such page: {page}")
    timeout = int(_config().get("execute", {}).get("timeout", 300))
    # The longest pages first, so that the last kernel to finish is not the one that started last.
    pages.sort(key=lambda p: p.stat().st_size, reverse=True)
    cache = get_cache(str(args.cache))
    cache.list_cache_records()  # creates the cache's database before a build beside us reads it
    start = time.perf_counter()
    failed = []
    reused = 0
    if args.executed is not None:
        remaining = []
        for page in pages:
            nb = outputs_from(args.executed, page)
            if nb is None:
                remaining.append(page)
            else:
                _store(cache, str(page), nb, None)
                reused += 1
        print(f"execute_pages: {reused} pages taken from the executed notebooks in {args.executed}")
        pages_to_run = remaining
    else:
        pages_to_run = pages
    # Each page is stored as soon as it is done, by this thread (the cache is not shared between
    # threads); with a build command, its marker then tells the build beside us to read it.
    results: queue.Queue[tuple[str, str | None, str | None, float]] = queue.Queue()
    build = start_build(build_command, pages_to_run) if build_command else None
    stop = threading.Event()  # set on Ctrl-C (or an error here): the kernels take no more pages

    reported: set[str] = set()

    def handle(path: str, text: str | None, error: str | None, seconds: float) -> None:
        reported.add(path)
        doc = docname(pathlib.Path(path))
        name = doc + ".md"
        if text is None:
            failed.append(name)
            print(f"execute_pages: {name} failed after {seconds:.1f} s (the build runs it again"
                  f" and reports the error):\n{error}", file=sys.stderr)
        else:
            _store(cache, path, nbformat.reads(text, as_version=4), seconds)
            print(f"execute_pages: {name} in {seconds:.1f} s", flush=True)
        if build is not None:
            await_pages.marker(build.folder, doc).touch()

    try:
        if args.fresh_kernels:
            with concurrent.futures.ProcessPoolExecutor(max_workers=args.jobs) as pool:
                jobs = [pool.submit(execute_page, str(p), timeout) for p in pages_to_run]
                for job in concurrent.futures.as_completed(jobs):
                    handle(*job.result())
        elif pages_to_run:
            runner = threading.Thread(target=run_reusing_kernels,
                                      args=(pages_to_run, args.jobs, timeout, lambda *r: results.put(r), stop))
            runner.start()
            while runner.is_alive() or not results.empty():
                try:
                    handle(*results.get(timeout=0.1))
                except queue.Empty:
                    pass
            runner.join()
    except BaseException:
        stop.set()
        if build is not None:
            build.process.kill()
            shutil.rmtree(build.folder, ignore_errors=True)
        raise
    # A page left without a result (its kernel's lane ended on an error, printed above) is failed
    # too: the build must not wait for its marker, and then executes it and reports its error.
    for page in pages_to_run:
        if str(page) not in reported:
            handle(str(page), None, "no result: the kernel executing it ended on an error", 0.0)
    print(f"execute_pages: {len(pages_to_run) - len(failed)} of {len(pages_to_run)} pages executed in"
          f" {time.perf_counter() - start:.1f} s with {args.jobs} kernels"
          f"{' (a new one per page)' if args.fresh_kernels else ''}")
    if build is None:
        return 0
    try:
        return build.process.wait()
    finally:
        shutil.rmtree(build.folder, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
