"""Shared machinery of the exercise checks: the error type, safe calls of the reader's code, the
rules of what an answer may call, the checks' graduated hints, and the declared wrong answers
(:class:`Mistake`) that the tests hold each check to."""

from __future__ import annotations

import functools
import inspect
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["ExerciseCheckError", "exercise_check", "call", "run_answer", "as_array", "as_arrays", "as_number",
           "as_numbers", "Forbidden", "Watched", "Mistake", "Accepted"]


class ExerciseCheckError(AssertionError):
    """The reader's answer does not pass its check; the message says why.

    ``hints`` are the further help a check can give, each more explicit than the last; the
    reader asks for them with ``check_x(answer, hint=1)``, ``hint=2``, ...
    """

    def __init__(self, message: str, *hints: str) -> None:
        super().__init__(message)
        self.message = message
        self.hints = hints


def exercise_check(check: Callable[[Any], str]) -> Callable[..., str]:
    """Make ``check(answer)`` a reader's check: ``check(answer, hint=0)``.

    On a failure the reader sees the check's message and, with ``hint=k``, its first ``k`` hints,
    and a traceback that stops at the check cell: the check's own code, which holds the reference
    answer, is never shown (an error raised by the reader's code keeps its own traceback).
    """

    @functools.wraps(check)
    def reader_check(answer: Any, hint: int = 0) -> str:
        __tracebackhide__ = True                # pytest and IPython: do not show this frame
        if isinstance(hint, bool) or not isinstance(hint, int) or hint < 0:
            raise TypeError(f"hint must be a whole number >= 0 (how much help to give); got {hint!r}")
        try:
            return check(answer)
        except ExerciseCheckError as err:
            failure = err
        text = failure.message
        given = failure.hints[:hint]
        if given:
            text += "\n" + "\n".join(f"Hint {k + 1}: {h}" for k, h in enumerate(given))
        if len(failure.hints) > hint:
            text += f"\n(For a hint, run {check.__name__}(your_function, hint={hint + 1}).)"
        # Raised outside the except clause, with no traceback into the check: the reader sees the
        # message, not the reference code around the line that raised it.
        error = ExerciseCheckError(text, *failure.hints)
        error.__cause__ = failure.__cause__
        error.__suppress_context__ = True
        raise error

    signature = inspect.signature(check)
    reader_check.__signature__ = signature.replace(parameters=[  # type: ignore[attr-defined]
        *signature.parameters.values(),
        inspect.Parameter("hint", inspect.Parameter.POSITIONAL_OR_KEYWORD, default=0, annotation="int")])
    return reader_check


class _ForbiddenCall(BaseException):
    """Raised inside the reader's code by a function the exercise rules out (not an Exception,
    so that a bare ``except Exception`` in the answer cannot swallow it)."""


class Forbidden:
    """Functions an exercise rules out, by ``(owner, attribute name, label)``.

    While the reader's function runs, each is replaced, on its module or object and under any
    name the reader's module bound it to, by one that stops the call and says why.
    """

    def __init__(self, *rules: tuple[Any, str, str], why: str = "") -> None:
        self.rules = rules
        self.why = why

    def _replacement(self, label: str, original: Callable[..., Any]) -> Callable[..., Any]:
        def stop(*args: Any, **kwargs: Any) -> Any:
            raise _ForbiddenCall(label)
        return stop

    @contextmanager
    def active(self, fn: Callable[..., Any]) -> Iterator[None]:
        patched: list[tuple[Any, str, Any, bool]] = []     # (namespace, name, original, is_dict)
        try:
            stops: dict[int, Callable[..., Any]] = {}          # id of each ruled-out function -> its stand-in
            for owner, attr, label in self.rules:
                original = getattr(owner, attr)
                stop = self._replacement(label, original)
                # on a class, put back what the class holds (a classmethod), not the bound method
                held = vars(owner)[attr] if isinstance(owner, type) and attr in vars(owner) else original
                patched.append((owner, attr, held, False))
                setattr(owner, attr, stop)
                stops[id(original)] = stop
            # every other name bound to one of them, in one pass: the reader's own, a library module that
            # imported it under its own name (numpy's internals, a re-export)
            spaces = [getattr(fn, "__globals__", {}), *(m.__dict__ for m in list(sys.modules.values())
                                                       if isinstance(getattr(m, "__dict__", None), dict))]
            for space in spaces:
                for name, value in list(space.items()):
                    stop = stops.get(id(value))
                    if stop is not None:
                        patched.append((space, name, value, True))
                        space[name] = stop
            # the reader's default arguments and closures
            defaults = getattr(fn, "__defaults__", None)
            if defaults and any(id(d) in stops for d in defaults):
                patched.append((fn, "__defaults__", defaults, False))
                fn.__defaults__ = tuple(stops.get(id(d), d) for d in defaults)
            kwdefaults = getattr(fn, "__kwdefaults__", None)
            if kwdefaults and any(id(d) in stops for d in kwdefaults.values()):
                patched.append((fn, "__kwdefaults__", kwdefaults, False))
                fn.__kwdefaults__ = {k: stops.get(id(d), d) for k, d in kwdefaults.items()}
            for cell in getattr(fn, "__closure__", None) or ():
                try:
                    captured = cell.cell_contents
                except ValueError:                          # an empty cell
                    continue
                if id(captured) in stops:
                    patched.append((cell, "cell_contents", captured, False))
                    cell.cell_contents = stops[id(captured)]
            yield
        finally:
            for where, name, original, is_dict in reversed(patched):
                if is_dict:
                    where[name] = original
                else:
                    setattr(where, name, original)


class Watched(Forbidden):
    """Functions whose use by the reader's code is recorded, by label in ``used``, and let run."""

    def __init__(self, *rules: tuple[Any, str, str]) -> None:
        super().__init__(*rules)
        self.used: list[str] = []

    def _replacement(self, label: str, original: Callable[..., Any]) -> Callable[..., Any]:
        def record(*args: Any, **kwargs: Any) -> Any:
            self.used.append(label)
            return original(*args, **kwargs)
        return record


def call(fn: Callable[..., Any], name: str, *args: Any, forbidden: Forbidden | None = None) -> Any:
    """Call the reader's ``fn``; turn the stub's NotImplementedError, a ruled-out call and any crash into advice."""
    if not callable(fn):
        raise ExerciseCheckError(f"expected a function {name}(...); got {type(fn).__name__}")
    rules = forbidden if forbidden is not None else Forbidden()
    try:
        with rules.active(fn):
            return fn(*args)
    except NotImplementedError:
        raise ExerciseCheckError(
            f"{name} is still the stub: replace the `raise NotImplementedError` line with your code."
        ) from None
    except _ForbiddenCall as stop:
        why = f" {rules.why}" if rules.why else ""
        raise ExerciseCheckError(f"{name} calls {stop.args[0]}, which this exercise rules out: write it"
                                 f" yourself.{why}") from None
    except Exception as exc:
        raise ExerciseCheckError(f"{name} raised {type(exc).__name__}: {exc}") from exc


def _missing(value: Any, name: str) -> None:
    if value is None:
        raise ExerciseCheckError(f"{name} returned None: did you forget the `return`?")


def as_array(value: Any, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """The reader's result as a float array of ``shape``, or advice on what came back instead.

    Where an array is asked (``shape`` not ``()``), a list or tuple is refused, naming the type and
    the shape expected; where a number is asked (``shape == ()``), a Python or NumPy number or a
    0-d array is accepted.
    """
    _missing(value, name)
    if not shape:
        return np.asarray(as_number(value, name))
    if not isinstance(value, np.ndarray):
        kind = type(value).__name__
        advice = " (np.array(...) turns it into one)" if isinstance(value, (list, tuple)) else ""
        raise ExerciseCheckError(f"{name} returned a {kind}; it must return a NumPy array of shape {shape}{advice}.")
    if value.shape != shape:
        raise ExerciseCheckError(f"{name} returned shape {value.shape}; expected {shape}")
    try:
        values = value.astype(float)
    except (TypeError, ValueError):
        raise ExerciseCheckError(f"{name} returned an array of {value.dtype}, not of numbers") from None
    bad = int(np.sum(~np.isfinite(values)))
    if bad:
        raise ExerciseCheckError(f"{name} returned {bad} NaN or infinite value(s) of {values.size}: every entry must be finite"
                                 " (a number, not NaN or inf).")
    return values


def as_number(value: Any, name: str) -> float:
    """The reader's result as a float, from a Python or NumPy number or a 0-d array."""
    _missing(value, name)
    if isinstance(value, np.ndarray) and value.shape != ():
        raise ExerciseCheckError(f"{name} returned an array of shape {value.shape}; it must return one number")
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating, np.ndarray)):
        raise ExerciseCheckError(f"{name} returned a {type(value).__name__}; it must return one number")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ExerciseCheckError(f"{name} returned {value!r}, not a number") from None
    if not np.isfinite(number):
        raise ExerciseCheckError(f"{name} returned {number}: it must be finite (a number, not NaN or inf).")
    return number


def as_arrays(value: Any, name: str, parts: dict[str, tuple[int, ...]]) -> list[np.ndarray]:
    """The reader's tuple of arrays, one per named part with its shape, or advice on what came back."""
    _missing(value, name)
    if not isinstance(value, (tuple, list)) or len(value) != len(parts):
        count = ("one", "two", "three", "four", "five")[len(parts) - 1] if len(parts) <= 5 else str(len(parts))
        raise ExerciseCheckError(f"{name} must return {count} arrays: ({', '.join(parts)})")
    return [as_array(v, label, shape) for v, (label, shape) in zip(value, parts.items())]


def as_numbers(value: Any, name: str, parts: tuple[str, ...]) -> np.ndarray:
    """The reader's pair (or tuple) of numbers, such as ``(a, b)``, as a float array of ``len(parts)``."""
    _missing(value, name)
    if isinstance(value, np.ndarray) and value.shape == (len(parts),):
        return as_array(value, name, (len(parts),))
    if not isinstance(value, (tuple, list)) or len(value) != len(parts):
        got = f"shape {value.shape}" if isinstance(value, np.ndarray) else f"a {type(value).__name__}"
        raise ExerciseCheckError(f"{name} must return {len(parts)} numbers ({', '.join(parts)}); it returned {got}")
    return np.array([as_number(v, label) for v, label in zip(value, parts)])


def run_answer(fn: Callable[..., Any], *args: Any) -> Any:
    """Run the reader's ``fn`` outside a check, as a check runs it: an untouched stub or a crash
    raises :class:`ExerciseCheckError` with advice instead of a bare traceback."""
    __tracebackhide__ = True
    try:
        return call(fn, getattr(fn, "__name__", "your function"), *args)
    except ExerciseCheckError as err:
        failure = err
    error = ExerciseCheckError(failure.message)
    error.__cause__ = failure.__cause__
    error.__suppress_context__ = True
    raise error


@dataclass(frozen=True)
class Mistake:
    """A plausible wrong answer to an exercise, and what its check must say about it.

    Each check module lists its mistakes in ``MISTAKES``; the tests run every one through its
    check and require an :class:`ExerciseCheckError` whose message matches ``message`` (a regular
    expression). Give the wrong answer either as ``answer`` (a function of the exercise's
    arguments) or as ``derive``: a function of the right answer (the book's solution, which the
    tests pass in) that returns the wrong one, such as ``lambda right: lambda x, y: right(x, y)[::-1]``,
    so that the solution is typed once, in the book. ``hint_says``, if given, is text that the
    first message must not contain and the last hint must (the hints are graduated).

    >>> Mistake("check_minmax_bias", "forget the `return`", answer=lambda m: None).check
    'check_minmax_bias'
    """

    check: str
    message: str
    answer: Callable[..., Any] | None = None
    derive: Callable[[Callable[..., Any]], Callable[..., Any]] | None = None
    hint_says: str | None = None

    def __post_init__(self) -> None:
        if (self.answer is None) == (self.derive is None):
            raise TypeError(f"Mistake for {self.check}: give exactly one of answer= and derive=")

    def wrong_answer(self, right: Callable[..., Any] | None) -> Callable[..., Any]:
        """The wrong answer itself, built from ``right`` (the reference solution) where needed."""
        if self.answer is not None:
            return self.answer
        if right is None:
            raise TypeError(f"Mistake for {self.check} is derived from the solution; pass it")
        return self.derive(right)  # type: ignore[misc]


@dataclass(frozen=True)
class Accepted:
    """An answer other than the book's that the check must accept (``derive`` as in :class:`Mistake`),
    listed in a check module's ``ACCEPTED``: a free sign, another valid route."""

    check: str
    derive: Callable[[Callable[..., Any]], Callable[..., Any]]
    why: str = ""
