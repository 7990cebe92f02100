"""The exercise workbooks and their checks, found rather than listed: every stub fails its check
with a helpful message, the book's reference solution (the cell tagged ``solution`` that defines
the same function) passes it, every wrong answer a check module declares (its ``MISTAKES``) fails
with the message declared, and every workbook cell runs with the solutions in place.

A new exercise needs no line here: the book's page (exercise and solution), the workbook (stub
and check cell) and the check module (the check and its ``MISTAKES``) are enough.
"""

from __future__ import annotations

import ast
import contextlib
import importlib
import io
import pathlib
import pkgutil
import re

import jupytext
import numpy as np
import pytest

import magcal_lite.checks
from magcal_lite.checks import ExerciseCheckError
from magcal_lite.checks import field_heading as field_checks
from magcal_lite.checks import sensors as sensor_checks
from magcal_lite.checks._common import Accepted, Forbidden, Mistake

ROOT = pathlib.Path(__file__).resolve().parent.parent
WORKBOOKS = sorted((ROOT / "exercises").glob("*.md"))


def _code_cells(path: pathlib.Path) -> list:
    return [c for c in jupytext.read(path).cells if c.cell_type == "code"]


def _defined_function(source: str) -> str:
    names = [n.name for n in ast.parse(source).body if isinstance(n, ast.FunctionDef)]
    assert len(names) == 1, f"a stub or solution cell must define exactly one function; found {names}"
    return names[0]


def _solutions() -> dict[str, str]:
    out = {}
    for md in sorted((ROOT / "book").glob("*.md")):
        for cell in _code_cells(md):
            if "solution" in cell.metadata.get("tags", []):
                out[_defined_function(cell.source)] = cell.source
    return out


def _called_check(check_source: str) -> str:
    """The check function a check cell calls: ``print(check_x(x))`` -> ``check_x``."""
    called = re.findall(r"\b(check_\w+)\(", check_source)
    assert len(called) == 1, f"a check cell calls one check; this one calls {called}: {check_source!r}"
    return called[0]


def _workbook_cases() -> list[tuple[str, str, str, str, str]]:
    """(workbook, function name, setup, stub, check) sources for every stub; setup is the first cell."""
    cases = []
    for md in WORKBOOKS:
        cells = _code_cells(md)
        for k, cell in enumerate(cells):
            if "stub" in cell.metadata.get("tags", []):
                check = cells[k + 1].source
                assert "check_" in check, f"{md.name}: the cell after a stub must run its check"
                cases.append((md.name, _defined_function(cell.source), cells[0].source, cell.source, check))
    return cases


CASES = _workbook_cases()
SOLUTIONS = _solutions()
CASES_BY_NAME = {case[1]: case for case in CASES}
EXERCISE_OF_CHECK = {_called_check(case[4]): case[1] for case in CASES}
CHECK_MODULES = [importlib.import_module(f"magcal_lite.checks.{m.name}")
                 for m in pkgutil.iter_modules(magcal_lite.checks.__path__) if not m.name.startswith("_")]
CHECKS = {name: (module, getattr(module, name)) for module in CHECK_MODULES for name in module.__all__}
MISTAKES = [(module, mistake) for module in CHECK_MODULES for mistake in getattr(module, "MISTAKES", ())]
ACCEPTED = [(module, accepted) for module in CHECK_MODULES for accepted in getattr(module, "ACCEPTED", ())]


def _ids(cases):
    return [f"{c[0]}::{c[1]}" for c in cases]


def test_every_workbook_has_stubs():
    workbooks = {case[0] for case in CASES}
    assert workbooks == {p.name for p in WORKBOOKS}


def test_stubs_and_solutions_pair_up():
    """Every coding exercise in the book has a stub in a workbook, and every stub a solution."""
    assert {case[1] for case in CASES} == set(SOLUTIONS)


def test_every_check_is_called_by_a_workbook_and_declares_its_mistakes():
    """Each public check of each check module has a check cell, and at least one declared wrong answer."""
    assert set(EXERCISE_OF_CHECK) == set(CHECKS)
    declared = {mistake.check for _, mistake in MISTAKES}
    assert set(CHECKS) <= declared, f"checks with no MISTAKES: {sorted(set(CHECKS) - declared)}"
    for module, entry in [*MISTAKES, *ACCEPTED]:
        assert entry.check in module.__all__, f"{module.__name__}: {entry.check} is not one of its checks"
        assert isinstance(entry, (Mistake, Accepted))


def _namespace(case) -> dict:
    namespace: dict = {}
    exec(case[2], namespace)
    return namespace


@pytest.mark.parametrize("case", CASES, ids=_ids(CASES))
def test_untouched_stub_fails_helpfully(case):
    _, name, setup, stub, check = case
    namespace = _namespace(case)
    exec(stub, namespace)
    with pytest.raises(ExerciseCheckError, match="still the stub"):
        exec(check, namespace)


@pytest.mark.parametrize("case", CASES, ids=_ids(CASES))
def test_reference_solution_passes(case, capsys):
    _, name, setup, _, check = case
    namespace = _namespace(case)
    exec(SOLUTIONS[name], namespace)
    exec(check, namespace)
    assert "correct" in capsys.readouterr().out


def _solution(name: str):
    namespace = _namespace(CASES_BY_NAME[name])
    exec(SOLUTIONS[name], namespace)
    return namespace[name]


def _right_answer_for(check_name: str):
    return _solution(EXERCISE_OF_CHECK[check_name])


def _held(owner, attr):
    """What ``owner.attr`` holds: on a class, the entry itself (a classmethod), not a new bound method."""
    return vars(owner)[attr] if isinstance(owner, type) and attr in vars(owner) else getattr(owner, attr)


def _ruled_out(module) -> list[tuple[object, str, object]]:
    """Every function a check module's rules stop, with what its owner holds now."""
    return [(owner, attr, _held(owner, attr)) for rules in vars(module).values() if isinstance(rules, Forbidden)
            for owner, attr, _ in rules.rules]


@pytest.mark.parametrize("module, mistake", MISTAKES,
                         ids=[f"{m.__name__.rsplit('.', 1)[1]}::{x.check}::{x.message or x.hint_says}" for m, x in MISTAKES])
def test_a_declared_mistake_fails_its_check_with_its_message(module, mistake):
    """Each wrong answer a check module declares fails, saying what was declared; where it calls a
    function the exercise rules out, the message says why and the function is put back after; where
    hints are declared, the first message keeps the formula back and the last hint gives it."""
    check = getattr(module, mistake.check)
    right = _right_answer_for(mistake.check) if mistake.derive is not None else None
    answer = mistake.wrong_answer(right)
    before = _ruled_out(module)
    with np.errstate(divide="ignore", invalid="ignore"):
        with pytest.raises(ExerciseCheckError, match=mistake.message) as first:
            check(answer)
    assert all(_held(owner, attr) is held for owner, attr, held in before), "a ruled-out function was not restored"
    if "which this exercise rules out" in mistake.message:
        assert "The exercise is" in str(first.value)                   # it says why
    if mistake.hint_says is not None:
        assert mistake.hint_says not in str(first.value) and "hint=1" in str(first.value)
        levels = len(first.value.hints)
        assert levels >= 1
        with pytest.raises(ExerciseCheckError) as full:
            check(answer, hint=levels)
        text = str(full.value)
        assert mistake.hint_says in text and "Hint 1:" in text and "For a hint" not in text
        assert text.split("\n")[0] == str(first.value).split("\n")[0]


@pytest.mark.parametrize("module, accepted", ACCEPTED, ids=[a.why for _, a in ACCEPTED])
def test_a_declared_alternative_passes(module, accepted):
    answer = accepted.derive(_right_answer_for(accepted.check))
    assert "correct" in getattr(module, accepted.check)(answer)


@pytest.mark.parametrize("name", sorted(CHECKS))
def test_every_check_rejects_a_non_function(name):
    with pytest.raises(ExerciseCheckError, match="expected a function"):
        CHECKS[name][1](42)


def test_tuple_answers_are_checked_part_by_part():
    from magcal_lite.checks._common import as_arrays

    with pytest.raises(ExerciseCheckError, match="forget the `return`"):
        as_arrays(None, "f", {"a": (2,)})
    with pytest.raises(ExerciseCheckError, match=r"f must return two arrays: \(a, b\)"):
        as_arrays((np.zeros(2),), "f", {"a": (2,), "b": (3,)})
    with pytest.raises(ExerciseCheckError, match="b returned shape"):
        as_arrays((np.zeros(2), np.zeros(2)), "f", {"a": (2,), "b": (3,)})




def _listified(value):
    """The answer with every array turned into a list: a tuple of arrays stays a tuple."""
    if isinstance(value, np.ndarray) and value.ndim:
        return value.tolist()
    if isinstance(value, tuple):
        return tuple(_listified(v) for v in value)
    return value


READERS = ("as_array", "as_arrays", "as_numbers", "as_number")


def _kind(module, check, right, monkeypatch) -> str:
    """What the exercise asks for, read from how its check reads the book's solution: "arrays" (an
    array of a shape, or a tuple of them), "numbers" (a pair such as (a, b)), "number", or "other" (a
    verdict's words)."""
    used: set[str] = set()
    for reader in READERS:
        if hasattr(module, reader):
            original = getattr(module, reader)

            def recording(value, name, *shape, _reader=reader, _original=original):
                if not (_reader == "as_array" and shape == ((),)):
                    used.add(_reader)
                return _original(value, name, *shape)
            monkeypatch.setattr(module, reader, recording)
    assert "correct" in check(right)
    monkeypatch.undo()
    if used & {"as_array", "as_arrays"}:
        return "arrays"
    return "numbers" if "as_numbers" in used else "number" if "as_number" in used else "other"


@pytest.mark.parametrize("case", CASES, ids=_ids(CASES))
def test_the_type_of_an_answer_is_held_to_what_the_exercise_asks(case, monkeypatch):
    """Where an array is asked, a list is refused, naming the type and the shape; where a pair of
    numbers (a, b) is asked, a tuple or an array is the answer; where one number is asked, a list is
    refused; where a verdict is asked, a word outside the verdicts is declared wrong."""
    _, name, _, _, check_source = case
    right = _solution(name)
    module, check = CHECKS[_called_check(check_source)]
    kind = _kind(module, check, right, monkeypatch)
    if kind == "arrays":
        with pytest.raises(ExerciseCheckError, match=r"returned a list; it must return a NumPy array of shape \("):
            check(lambda *args: _listified(right(*args)))
    elif kind == "numbers":
        for wrap in (tuple, np.array):
            assert "correct" in check(lambda *args, w=wrap: w(np.asarray(right(*args)).tolist()))
    elif kind == "number":
        with pytest.raises(ExerciseCheckError, match="it must return one number"):
            check(lambda *args: [float(right(*args))])
    else:
        assert any(m.check == _called_check(check_source) and "must return" in m.message for _, m in MISTAKES)


def test_a_ruled_out_function_imported_under_its_own_name_is_caught_too():
    namespace: dict = {}
    exec("import numpy as np\nfrom magcal_lite.heading import heading_deg\n"
         "def heading_atan2(x, y):\n    return heading_deg(x, y)\n", namespace)
    with pytest.raises(ExerciseCheckError, match="calls magcal_lite.heading.heading_deg"):
        field_checks.check_heading_atan2(namespace["heading_atan2"])
    from magcal_lite.heading import heading_deg

    assert namespace["heading_deg"] is heading_deg                    # the reader's name is restored


def test_a_ruled_out_function_reached_through_another_module_or_a_default_argument_is_caught():
    """numpy binds polyfit in its own internals too; a default argument holds the function itself."""
    import importlib

    from magcal_lite.checks import least_squares as lsq_checks

    internals = importlib.import_module("numpy.lib._polynomial_impl")
    before = internals.polyfit

    def through_internals(x, y):
        return tuple(internals.polyfit(x, y, 1)[::-1])

    def through_a_default(x, y, _fit=np.polyfit):
        return tuple(_fit(x, y, 1)[::-1])

    def make_closure(fit):
        def through_a_closure(x, y):
            return tuple(fit(x, y, 1)[::-1])
        return through_a_closure

    for answer in (through_internals, through_a_default, make_closure(np.polyfit)):
        with pytest.raises(ExerciseCheckError, match="calls np.polyfit, which this exercise rules out"):
            lsq_checks.check_line_by_normal_equations(answer)
    assert internals.polyfit is before and through_a_default.__defaults__ == (np.polyfit,)



def _frames(error: BaseException) -> list[str]:
    import traceback

    return [f.filename for e in (error, error.__cause__) if e is not None
            for f in traceback.extract_tb(e.__traceback__)]


@pytest.mark.parametrize("case", CASES, ids=_ids(CASES))
def test_a_failing_check_shows_no_line_of_the_check(case):
    """The traceback of a failing check, chained causes included, has no frame in the check's own
    module, whose code holds the reference answer: the reader sees the message."""
    _, name, setup, stub, check = case
    namespace: dict = {}
    exec(setup, namespace)
    exec(stub, namespace)
    with pytest.raises(ExerciseCheckError) as err:
        exec(check, namespace)
    frames = _frames(err.value)
    assert not [f for f in frames if "magcal_lite/checks/" in f and not f.endswith("_common.py")], frames


def test_a_crash_in_the_answer_keeps_its_own_traceback_and_hides_the_check():
    def undo_bias_and_scale(m, b, s):
        return {}["missing"]

    with pytest.raises(ExerciseCheckError, match="raised KeyError") as err:
        sensor_checks.check_undo_bias_and_scale(undo_bias_and_scale)
    frames = _frames(err.value)
    assert any(f == __file__ for f in frames)                        # the reader's own line is shown
    assert not [f for f in frames if f.endswith("checks/sensors.py")]


def _run_cells_untouched(path: pathlib.Path) -> list[tuple[str, BaseException | None]]:
    namespace: dict = {}
    outcomes = []
    for cell in _code_cells(path):
        try:
            exec(cell.source, namespace)
            outcomes.append((cell.source, None))
        except Exception as exc:                                      # noqa: BLE001 - recorded, then asserted
            outcomes.append((cell.source, exc))
    return outcomes


@pytest.mark.parametrize("workbook", WORKBOOKS, ids=lambda p: p.stem)
def test_with_the_stubs_untouched_every_cell_fails_only_with_advice(workbook, capsys):
    """Run top to bottom as a reader would before writing anything: no bare NotImplementedError,
    in a check cell or in a cell that uses an answer (the Kalman gain's, the UKF transform's)."""
    for source, exc in _run_cells_untouched(workbook):
        if exc is not None:
            assert isinstance(exc, ExerciseCheckError), f"{workbook.name}: {source[:60]!r} raised {exc!r}"
            assert "still the stub" in str(exc)



@pytest.mark.parametrize("workbook", WORKBOOKS, ids=lambda p: p.stem)
def test_with_the_solutions_in_place_every_cell_runs(workbook):
    """Every cell of the workbook, top to bottom in one namespace as a reader runs it, each stub
    replaced by the book's solution: the set-up cells, the cells that use an answer after its check
    (the Kalman gain's, the UKF transform's), every check cell printing that the answer is correct."""
    namespace: dict = {}
    checks = 0
    for cell in _code_cells(workbook):
        source = cell.source
        if "stub" in cell.metadata.get("tags", []):
            source = SOLUTIONS[_defined_function(source)]
        printed = io.StringIO()
        with contextlib.redirect_stdout(printed):
            exec(compile(source, f"{workbook.name} cell", "exec"), namespace)
        if re.search(r"print\(check_\w+\(", source):
            checks += 1
            assert "correct" in printed.getvalue(), f"{workbook.name}: {source!r} printed {printed.getvalue()!r}"
    assert checks == sum(case[0] == workbook.name for case in CASES)


def test_hint_must_be_a_whole_number():
    with pytest.raises(TypeError, match="hint must be a whole number"):
        sensor_checks.check_minmax_bias(lambda m: m, hint=-1)


