"""The equations registry (``magcal_lite/equations.py``) against the package and the book: every
numbered thesis equation once, each function named exists and cites its equation in its
docstring, each place named exists in the book, and the page and the API reference read it."""

from __future__ import annotations

import inspect
import pathlib
import re

import jupytext
import pytest

from magcal_lite import equations
from magcal_lite.equations import EQUATIONS, expand, resolve

ROOT = pathlib.Path(__file__).resolve().parent.parent
_NUMBER = r"\d\.\d+(?:\s*[-–]\s*\d\.\d+)?"
_CITATION = re.compile(rf"(?:\b[Ee]qs?\.?|\b[Ee]quations?|\()\s*({_NUMBER}(?:\s*(?:,|and|&)\s*{_NUMBER})*)")


def cited(doc: str) -> set[str]:
    """The equation numbers a docstring cites: "eq. 4.18", "eqs. 4.21-4.24", "(4.7)", "eqs. 2.1 and 2.2"."""
    out: set[str] = set()
    for group in _CITATION.findall(doc):
        for item in re.split(r"\s*(?:,|and|&)\s*", group):
            out.update(expand(re.sub(r"\s+", "", item)))
    return out


def test_the_citation_reader_reads_the_forms_the_docstrings_use():
    assert cited("Joseph form (thesis eq. 4.16).") == {"4.16"}
    assert cited("the cycle, eqs. 4.21-4.24, and (4.7), (4.8)") == {"4.21", "4.22", "4.23", "4.24", "4.7", "4.8"}
    assert cited("a time step of 2.5 s and 3.5 % noise") == set()


def test_every_numbered_equation_of_the_thesis_is_registered_once():
    registered = [n for eq in EQUATIONS for n in expand(eq.numbers)]
    assert sorted(registered, key=lambda n: tuple(map(int, n.split(".")))) == equations.thesis_numbers()


CODE = [(eq.numbers, path) for eq in EQUATIONS for path in eq.code]


@pytest.mark.parametrize("numbers, path", CODE, ids=[f"{n}:{p}" for n, p in CODE])
def test_each_function_named_exists_and_its_docstring_cites_its_equation(numbers, path):
    obj = resolve(path)
    assert callable(obj), f"{path} is not a function or class"
    missing = set(expand(numbers)) - cited(inspect.getdoc(obj) or "")
    assert not missing, f"{path}'s docstring does not cite eq. {sorted(missing)}"


def _labels() -> set[str]:
    text = "\n".join(p.read_text() for p in (ROOT / "book").glob("*.md"))
    return (set(re.findall(r"^\(([\w-]+)\)=\s*$", text, re.M)) | set(re.findall(r"^\$\$ *\(([\w-]+)\)\s*$", text, re.M))
            | set(re.findall(r"^:label: *([\w-]+)\s*$", text, re.M)))


def test_each_place_named_is_a_label_of_the_book_and_linked_by_its_kind():
    labels = _labels()
    for eq in EQUATIONS:
        assert eq.derived_at in labels, f"eq. {eq.numbers}: no label {eq.derived_at!r} in book/"
    assert equations.reference("eq-joseph") == "{eq}`eq-joseph`"
    assert equations.reference("alg-kalman") == "{prf:ref}`alg-kalman`"
    assert equations.reference("ch-ekf") == "{ref}`ch-ekf`"


NEAR = 600  # characters around a labelled equation (or the whole labelled directive)


def _near_label(label: str) -> str:
    """The book's text around ``label``: a ``$$`` block from its opening line, a ``(label)=``
    target, or a directive's ``:label:`` to the end of the directive, widened by NEAR."""
    for page in sorted((ROOT / "book").glob("*.md")):
        text = page.read_text()
        if m := re.search(rf"^\$\$ *\({re.escape(label)}\)\s*$", text, re.M):
            start = text.rfind("\n$$\n", 0, m.start())
            return text[max(0, start - NEAR): m.end() + NEAR]
        if m := re.search(rf"^\({re.escape(label)}\)=\s*$", text, re.M):
            return text[max(0, m.start() - NEAR): m.end() + NEAR]
        if m := re.search(rf"^:label: *{re.escape(label)}\s*$", text, re.M):
            fence = text.rfind("\n```{", 0, m.start())
            end = text.find("\n```\n", m.end())
            return text[max(0, fence - NEAR): end + NEAR]
    raise AssertionError(f"no label {label!r} in book/")


@pytest.mark.parametrize("eq", EQUATIONS, ids=[eq.numbers for eq in EQUATIONS])
def test_the_place_named_for_an_equation_names_its_thesis_number(eq):
    """Where the registry says an equation is derived, the book names its thesis number nearby:
    a label pointed at another equation's derivation fails here."""
    near = _near_label(eq.derived_at)
    named = [n for n in expand(eq.numbers) if re.search(rf"(?<![\d.]){re.escape(n)}(?!\d)", near)]
    assert named, f"eq. {eq.numbers}: the text around {eq.derived_at!r} never names it"


def test_the_page_draws_its_table_from_the_registry_in_a_cell_whose_input_is_hidden():
    page = ROOT / "book" / "equations.md"
    cells = [c for c in jupytext.read(page).cells if c.cell_type == "code"]
    assert cells and all("remove-input" in c.metadata.get("tags", []) or "remove-cell" in c.metadata.get("tags", [])
                         for c in cells)
    assert any("equations_table()" in c.source for c in cells)
    assert "book/equations" in (ROOT / "_toc.yml").read_text()
    table = equations.equations_table()
    assert table.count("\n|") == len(EQUATIONS) + 1
    assert "{py:obj}`kalman.joseph_update <magcal_lite.kalman.joseph_update>`" in table


def test_the_api_entry_of_a_registered_function_says_where_the_book_derives_it():
    from magcal_lite import kalman, sensors

    lines = ["Joseph form."]
    equations._autodoc_defined_in(None, "function", "magcal_lite.kalman.joseph_update", kalman.joseph_update, {}, lines)
    assert lines[-1].startswith("*Defined in the book:* thesis eq. 4.16, derived in :eq:`eq-joseph`")
    assert ":doc:`/book/equations`" in lines[-1]
    predict = ["Predict."]
    equations._autodoc_defined_in(None, "method", "magcal_lite.kalman.KalmanFilter.predict", kalman.KalmanFilter.predict,
                                  {}, predict)
    assert ":prf:ref:`alg-kalman`" in predict[-1]
    untouched = ["Apply the error model."]
    equations._autodoc_defined_in(None, "function", "magcal_lite.sensors.measure", sensors.measure, {}, untouched)
    assert untouched == ["Apply the error model."]


def test_a_path_that_names_nothing_is_refused():
    with pytest.raises(ValueError, match="names nothing importable"):
        resolve("magcal_lite.kalman.no_such_function")
    with pytest.raises(ValueError, match="a run within a chapter"):
        expand("4.24-4.21")
