"""Every numbered equation of the thesis, the code that implements it and the place in the book
that derives it: one registry, read three ways.

The book's page "Equations and their code" (``book/equations.md``) is drawn from it as a table;
the API reference reads it back, so that each function's entry says which equation it implements
and where the book derives it (loaded as a Sphinx extension, :func:`setup`); and the tests check
it against the package (each function named exists and its docstring cites its equation) and
against the book (each label exists).

>>> [e.numbers for e in EQUATIONS if "magcal_lite.kalman.kalman_gain" in e.code]
['4.17-4.18']
>>> len(thesis_numbers())
70
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

__all__ = ["Equation", "EQUATIONS", "thesis_numbers", "expand", "resolve", "reference", "equations_table",
           "defined_in", "setup"]

#: The thesis's numbered equations, chapter by chapter: (chapter, last number).
_CHAPTERS = ((2, 4), (3, 28), (4, 34), (5, 4))


@dataclass(frozen=True)
class Equation:
    """One numbered equation of the thesis, or a run of them that one piece of code implements.

    Attributes
    ----------
    numbers : str
        The thesis's number, ``"4.18"``, or a run, ``"4.21-4.22"``.
    what : str
        What it says, in a few words.
    code : tuple of str
        The public paths of the functions or classes that implement it, such as
        ``"magcal_lite.kalman.kalman_gain"``; empty for a step of a derivation that has no code
        of its own (``note`` says where it is checked).
    derived_at : str
        The label of the place in the book that derives it: an equation (``eq-...``), a theorem,
        definition, proposition or algorithm (``thm-``, ``def-``, ``prop-``, ``alg-``), or a
        chapter or section (``ch-``, ``sec-``).
    note : str
        Anything the table should add (a reading, a correction of the printed text).
    """

    numbers: str
    what: str
    code: tuple[str, ...]
    derived_at: str
    note: str = ""


_A = "magcal_lite.attitude"
_K = "magcal_lite.kalman"
_E = "magcal_lite.ekf"

#: The registry: every numbered equation of the thesis, in order, each number once.
EQUATIONS: tuple[Equation, ...] = (
    Equation("2.1", "tilted dipole field along a circular orbit", ("magcal_lite.field.dipole_field",
             "magcal_lite.field.dipole_coefficients"), "eq-dipole",
             "signs of the y and z rows reconstructed"),
    Equation("2.2", "projection of the field onto the horizontal plane", ("magcal_lite.heading.tilt_compensate",),
             "eq-tilt"),
    Equation("2.3", "heading from the horizontal components, by quadrant",
             ("magcal_lite.heading.heading_quadrant_table_deg", "magcal_lite.heading.heading_deg"), "eq-heading-table",
             "heading_deg is the same angle by atan2"),
    Equation("2.4", "bias and scale-factor model in the horizontal plane",
             ("magcal_lite.heading.apply_horizontal_errors", "magcal_lite.heading.remove_horizontal_errors"),
             "eq-2d-errors"),
    Equation("3.1-3.10", "output layer: descent step, chain rule, local gradient delta", ("magcal_lite.ann.backward",),
             "eq-bp-output"),
    Equation("3.11-3.12", "output layer: weight update", ("magcal_lite.ann.train",), "alg-backprop",
             "the printed sign is garbled; descent is meant"),
    Equation("3.13-3.14", "squared error summed over the outputs", ("magcal_lite.ann.loss",), "def-squared-error"),
    Equation("3.15-3.25", "hidden layer: chain rule through the hidden outputs", ("magcal_lite.ann.backward",),
             "eq-bp-hidden"),
    Equation("3.26-3.28", "hidden layer: weight update", ("magcal_lite.ann.train",), "alg-backprop"),
    Equation("4.1-4.3", "least-squares criterion of a line and its stationarity", (), "eq-ls-q",
             "steps of the derivation; the line they give is eq. 4.4-4.6"),
    Equation("4.4-4.6", "normal equations of a line, slope and intercept", ("magcal_lite.lsq.fit_line",), "eq-ls-line",
             "eq. 4.6 is printed with a wrong sign"),
    Equation("4.7-4.10", "linear state-space model and its noises", (f"{_K}.KalmanFilter",), "eq-kf-state"),
    Equation("4.11-4.14", "a priori and a posteriori errors and covariances", (), "def-kf-errors",
             "definitions; the consistency tests (NEES, NIS) check them"),
    Equation("4.15", "measurement update of the estimate", (f"{_K}.KalmanFilter.update",), "alg-kalman"),
    Equation("4.16", "covariance update for any gain (Joseph form)", (f"{_K}.joseph_update",), "eq-joseph"),
    Equation("4.17-4.18", "gain that minimises the trace of the covariance", (f"{_K}.kalman_gain",), "eq-kalman-gain"),
    Equation("4.19-4.20", "limits of the gain: R → 0 and P⁻ → 0", (), "sec-kalman-gain-limits",
             "limits of eq. 4.18, shown numerically on its page"),
    Equation("4.21-4.22", "prediction of the estimate and its covariance", (f"{_K}.KalmanFilter.predict",), "alg-kalman"),
    Equation("4.23-4.24", "gain and update of the cycle", (f"{_K}.KalmanFilter.update",), "alg-kalman"),
    Equation("4.25", "short form of the covariance update", (f"{_K}.short_form_update",), "alg-kalman"),
    Equation("4.26-4.27", "nonlinear model and measurement", (f"{_E}.ExtendedKalmanFilter",), "eq-ekf-model"),
    Equation("4.28-4.29", "Jacobians of the model and of the measurement", (f"{_E}.ExtendedKalmanFilter",),
             "eq-ekf-jacobians"),
    Equation("4.30-4.31", "extended filter: prediction", (f"{_E}.ExtendedKalmanFilter.predict",), "alg-ekf"),
    Equation("4.32-4.34", "extended filter: gain and update", (f"{_E}.ExtendedKalmanFilter.update",), "alg-ekf"),
    Equation("5.1", "attitude dynamics, Euler forward step, and its Jacobian F", (f"{_A}.step", f"{_A}.jacobian"),
             "eq-ekf-attitude", "signs of the wheel terms as printed"),
    Equation("5.2", "magnetometer measurement through the direction cosine matrix", (f"{_A}.dcm",), "eq-ls-meas",
             "the printed matrix is reconstructed"),
    Equation("5.3-5.4", "bias by least squares: the mean residual", ("magcal_lite.lsq.estimate_bias",), "eq-ls-bias"),
)


def thesis_numbers() -> list[str]:
    """Every numbered equation of the thesis, ``["2.1", ..., "5.4"]``."""
    return [f"{chapter}.{k}" for chapter, last in _CHAPTERS for k in range(1, last + 1)]


def expand(numbers: str) -> list[str]:
    """The numbers of a run: ``expand("4.21-4.24") == ["4.21", "4.22", "4.23", "4.24"]``.

    >>> expand("3.11-3.12")
    ['3.11', '3.12']
    """
    first, _, last = numbers.replace("–", "-").partition("-")
    if not last:
        return [first.strip()]
    chapter, start = (int(p) for p in first.strip().split("."))
    end_chapter, end = (int(p) for p in last.strip().split("."))
    if end_chapter != chapter or end < start:
        raise ValueError(f"numbers must be one equation or a run within a chapter, such as '4.21-4.24'; got {numbers!r}")
    return [f"{chapter}.{k}" for k in range(start, end + 1)]


def resolve(path: str) -> Any:
    """The object a public path names: ``resolve("magcal_lite.kalman.KalmanFilter.predict")``.

    Raises
    ------
    ValueError
        If no module along the path holds the rest of it as attributes.
    """
    parts = path.split(".")
    for split in range(len(parts) - 1, 0, -1):
        try:
            obj: Any = importlib.import_module(".".join(parts[:split]))
        except ImportError:
            continue
        try:
            for attr in parts[split:]:
                obj = getattr(obj, attr)
        except AttributeError:
            break
        return obj
    raise ValueError(f"{path!r} names nothing importable in magcal_lite")


def _role(label: str) -> str:
    """The role that links to a label of the book, by its kind: eq, prf:ref or ref."""
    if label.startswith("eq-"):
        return "eq"
    if label.split("-")[0] in {"thm", "def", "prop", "alg"}:
        return "prf:ref"
    return "ref"


def reference(label: str) -> str:
    """The MyST role that links to a label of the book, chosen by its kind."""
    return f"{{{_role(label)}}}`{label}`"


def _code_reference(path: str) -> str:
    return f"{{py:obj}}`{path.removeprefix('magcal_lite.')} <{path}>`"


def equations_table() -> str:
    """The registry as a Markdown table (MyST roles for the links): equation, what it says, its
    code (linked to the API reference) and where the book derives it."""
    rows = ["| Thesis eq. | What it says | Code | Derived in |", "|---|---|---|---|"]
    for eq in EQUATIONS:
        code = ", ".join(_code_reference(p) for p in eq.code) or "(a step of the derivation)"
        what = f"{eq.what} ({eq.note})" if eq.note else eq.what
        rows.append(f"| {eq.numbers.replace('-', '–')} | {what} | {code} | {reference(eq.derived_at)} |")
    return "\n".join(rows)


def defined_in(obj: Any) -> list[Equation]:
    """The registry's entries that ``obj`` implements (matched by identity, so re-exports count)."""
    return [eq for eq in EQUATIONS if any(_same(resolve(p), obj) for p in eq.code)]


def _same(a: Any, b: Any) -> bool:
    return a is b or getattr(a, "__func__", a) is getattr(b, "__func__", b)


def _rst_reference(label: str) -> str:
    return f":{_role(label)}:`{label}`"


def _autodoc_defined_in(app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    """Sphinx's ``autodoc-process-docstring``: end the entry of each registered function with the
    thesis equations it implements and where the book derives them."""
    entries = defined_in(obj)
    if not entries:
        return
    where = "; ".join(f"eq. {eq.numbers.replace('-', '–')}, derived in {_rst_reference(eq.derived_at)}" for eq in entries)
    lines.extend(["", f"*Defined in the book:* thesis {where} (all of them: :doc:`/book/equations`)."])


def setup(app: Any) -> dict[str, Any]:
    """Load the registry as a Sphinx extension: the API reference links each registered function back."""
    app.connect("autodoc-process-docstring", _autodoc_defined_in)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
