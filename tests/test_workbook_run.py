"""The workbooks run as a reader runs them: `jupyter nbconvert --execute` in the course's
environment, each stub replaced by the book's reference solution (an untouched stub raises
NotImplementedError by design, and test_exercises.py checks that its check says so).

Every cell of every workbook, the set-up cells included, also runs in-process in
test_exercises.py (``test_with_the_solutions_in_place_every_cell_runs``); here one workbook runs
through a Jupyter kernel in `make test`, all of them with MAGCAL_WORKBOOKS=all. Each starts a
kernel, so these tests are marked slow: `make check` leaves them out.

JupyterLab, `make lab`'s front end, is in the same environment: its version is the locked one.
"""

from __future__ import annotations

import ast
import os
import pathlib
import subprocess
import sys

import nbformat
import pytest

from test_exercises import SOLUTIONS

pytestmark = pytest.mark.slow

ROOT = pathlib.Path(__file__).resolve().parent.parent
JUPYTER = pathlib.Path(sys.executable).parent / "jupyter"
# One workbook in `make test` (each costs a kernel and about 8 s); MAGCAL_WORKBOOKS=all runs
# every one (the reference solutions of all are checked in-process by test_exercises.py).
ALL_WORKBOOKS = sorted((ROOT / "exercises").glob("*.ipynb"))
WORKBOOKS = ALL_WORKBOOKS if os.environ.get("MAGCAL_WORKBOOKS") == "all" else [ROOT / "exercises" / "sensors.ipynb"]


def _defined_function(source: str) -> str:
    return next(n.name for n in ast.parse(source).body if isinstance(n, ast.FunctionDef))


def solved(workbook: pathlib.Path) -> tuple[nbformat.NotebookNode, int]:
    """The workbook with each stub cell's source replaced by its solution; the number of stubs."""
    notebook = nbformat.read(workbook, as_version=4)
    stubs = 0
    for cell in notebook.cells:
        if cell.cell_type == "code" and "stub" in cell.metadata.get("tags", []):
            cell.source = SOLUTIONS[_defined_function(cell.source)]
            stubs += 1
    return notebook, stubs


def _stream_text(cell: nbformat.NotebookNode) -> str:
    return "".join(out.get("text", "") for out in cell.get("outputs", []) if out.output_type == "stream")


@pytest.mark.parametrize("workbook", WORKBOOKS, ids=[w.stem for w in WORKBOOKS])
def test_workbook_runs_with_nbconvert(workbook: pathlib.Path, tmp_path: pathlib.Path) -> None:
    """Every cell runs without an error and every check cell reports the answer correct."""
    notebook, stubs = solved(workbook)
    assert stubs, f"{workbook.name} has no stub cell"
    source = tmp_path / workbook.name
    nbformat.write(notebook, source)
    run = subprocess.run(
        [str(JUPYTER), "nbconvert", "--to", "notebook", "--execute", "--output", "executed",
         "--ExecutePreprocessor.timeout=600", str(source)],
        cwd=tmp_path, capture_output=True, text=True,
    )
    assert run.returncode == 0, f"nbconvert failed on {workbook.name}:\n{run.stderr[-3000:]}"
    executed = nbformat.read(tmp_path / "executed.ipynb", as_version=4)
    cells = [c for c in executed.cells if c.cell_type == "code"]
    errors = [out for c in cells for out in c.outputs if out.output_type == "error"]
    assert not errors, f"{workbook.name}: {errors[0].ename}: {errors[0].evalue}"
    checks = [c for c in cells if "check_" in c.source and "stub" not in c.metadata.get("tags", [])
              and "import" not in c.source]
    assert len(checks) == stubs, f"{workbook.name}: {len(checks)} check cells for {stubs} stubs"
    for cell in checks:
        assert "correct" in _stream_text(cell), f"{workbook.name}: {cell.source!r} printed {_stream_text(cell)!r}"


def test_jupyterlab_is_the_locked_version() -> None:
    """`make lab` starts this JupyterLab, the one requirements.lock pins."""
    locked = next(line.split("==")[1].strip() for line in (ROOT / "requirements.lock").read_text().splitlines()
                  if line.startswith("jupyterlab=="))
    run = subprocess.run([str(JUPYTER), "lab", "--version"], capture_output=True, text=True, check=True)
    assert run.stdout.strip() == locked


def _check_source_lines(module: str) -> list[str]:
    """The lines of a check module long enough to be recognised in a traceback."""
    text = (ROOT / "magcal_lite" / "checks" / f"{module}.py").read_text()
    return [line.strip() for line in text.splitlines() if len(line.strip()) > 25 and not line.strip().startswith(("#", '"""'))]


@pytest.mark.parametrize("workbook", ["ann", "ekf", "sensors"])
def test_a_failing_check_shows_its_message_not_its_code(workbook: str, tmp_path: pathlib.Path) -> None:
    """Run as the reader first does, stubs untouched: each check cell's error, as Jupyter shows it,
    says the stub is still there, and no line of the check's code (which holds the reference
    answer) appears in the traceback."""
    if os.environ.get("MAGCAL_WORKBOOKS") != "all" and workbook != "ann":
        pytest.skip("one workbook in make test; MAGCAL_WORKBOOKS=all runs the three")
    source = tmp_path / f"{workbook}.ipynb"
    source.write_bytes((ROOT / "exercises" / f"{workbook}.ipynb").read_bytes())
    run = subprocess.run(
        [str(JUPYTER), "nbconvert", "--to", "notebook", "--execute", "--allow-errors", "--output", "executed",
         "--ExecutePreprocessor.timeout=600", str(source)],
        cwd=tmp_path, capture_output=True, text=True,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    executed = nbformat.read(tmp_path / "executed.ipynb", as_version=4)
    errors = [out for c in executed.cells if c.cell_type == "code" for out in c.outputs if out.output_type == "error"]
    assert errors and all(e.ename == "ExerciseCheckError" and "still the stub" in e.evalue for e in errors)
    shown = "\n".join(line for e in errors for line in e.traceback)
    leaked = [line for line in _check_source_lines(workbook) if line in shown]
    assert not leaked, f"{workbook}: the traceback shows the check's code: {leaked[:3]}"
