"""Input checks shared by the public functions: each error names the argument at fault."""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable
from typing import Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray


def as_float_array(value: ArrayLike, name: str, *, allow_nan: bool = False) -> NDArray[np.float64]:
    """Return ``value`` as a float64 array, or raise naming ``name``.

    Raises
    ------
    TypeError
        If ``value`` is not numeric (strings, objects, complex numbers).
    ValueError
        If ``value`` holds NaN or infinity (NaN is allowed with ``allow_nan``).
    """
    try:
        arr = np.asarray(value)
    except Exception as exc:  # ragged nested lists and the like
        raise TypeError(f"{name} must be a numeric array; got {type(value).__name__}") from exc
    if arr.dtype == object or not (
        np.issubdtype(arr.dtype, np.floating)
        or np.issubdtype(arr.dtype, np.integer)
        or np.issubdtype(arr.dtype, np.bool_)
    ):
        raise TypeError(f"{name} must be a real numeric array; got dtype {arr.dtype}")
    arr = arr.astype(np.float64, copy=False)
    bad = ~np.isfinite(arr) if not allow_nan else np.isinf(arr)
    if bad.any():
        what = "infinite" if allow_nan else "NaN or infinite"
        raise ValueError(f"{name} must be finite; {int(bad.sum())} value(s) are {what}")
    return arr


def as_vectors(value: ArrayLike, name: str, length: int = 3) -> NDArray[np.float64]:
    """Return ``value`` as a finite float array of shape ``(..., length)``."""
    arr = as_float_array(value, name)
    if arr.ndim == 0 or arr.shape[-1] != length:
        raise ValueError(f"{name} must have shape (..., {length}); got shape {arr.shape}")
    return arr


def as_matrix(value: ArrayLike, name: str, shape: tuple[int, int] = (3, 3)) -> NDArray[np.float64]:
    """Return ``value`` as a finite float array of exactly ``shape``."""
    arr = as_float_array(value, name)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}; got shape {arr.shape}")
    return arr


def as_scalar(value: object, name: str, *, positive: bool = False, nonnegative: bool = False) -> float:
    """Return ``value`` as a finite float (strictly positive with ``positive``, >= 0 with
    ``nonnegative``: a standard deviation or a variance that may be zero)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number; got {type(value).__name__}")
    out = float(value)
    if not np.isfinite(out):
        raise ValueError(f"{name} must be finite; got {out}")
    if positive and out <= 0:
        raise ValueError(f"{name} must be positive; got {out}")
    if nonnegative and out < 0:
        raise ValueError(f"{name} must be >= 0; got {out}")
    return out


def check_choice(value: object, name: str, choices: Iterable[str]) -> str:
    """Return ``value`` if it is one of ``choices``, or raise naming the allowed values."""
    choices = tuple(choices)
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}; got {value!r}")
    return value


def as_count(value: object, name: str, *, minimum: int = 1, maximum: int | None = None) -> int:
    """Return ``value`` as an int in [minimum, maximum], or raise naming ``name``.

    Booleans are refused: ``True`` is an int to Python but never a count.

    Raises
    ------
    ValueError
        For a non-integer or an integer out of range, naming ``name`` and the range.
    """
    if maximum is not None:
        span = f"an integer from {minimum} to {maximum}"
    else:
        span = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, np.integer))
        or value < minimum
        or (maximum is not None and value > maximum)
    ):
        raise ValueError(f"{name} must be {span}; got {value!r}")
    return int(value)


def check_rng(rng: object, name: str = "rng") -> np.random.Generator:
    """Return ``rng`` if it is a numpy Generator, else raise a TypeError naming ``name``."""
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"{name} must be a numpy.random.Generator (numpy.random.default_rng(seed)); got {type(rng).__name__}")
    return rng


_F = TypeVar("_F", bound=Callable[..., Any])


def rng_keyword(position: int) -> Callable[[_F], _F]:
    """Make ``rng`` keyword-only while a call that passes it at its former ``position`` still works.

    The decorated function declares ``rng`` after ``*``; a positional argument at index
    ``position`` (counted from 0) is handed over as ``rng=``, so that the callers written before
    the change run unchanged.
    """
    def decorate(fn: _F) -> _F:
        @functools.wraps(fn)
        def call(*args: Any, **kwargs: Any) -> Any:
            if len(args) > position and "rng" not in kwargs:
                kwargs["rng"] = args[position]
                args = args[:position] + args[position + 1:]
            return fn(*args, **kwargs)

        call.__kwdefaults__ = fn.__kwdefaults__          # read by callers that look up a default
        return call  # type: ignore[return-value]

    return decorate


def as_square_matrix(value: ArrayLike, name: str, size: int | None = None) -> NDArray[np.float64]:
    """Return ``value`` as a finite square matrix, of shape (size, size) when ``size`` is given."""
    arr = as_float_array(value, name)
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1]:
        want = f" of shape ({size}, {size})" if size is not None else ""
        raise ValueError(f"{name} must be a square matrix{want}; got shape {arr.shape}")
    if size is not None and arr.shape[0] != size:
        raise ValueError(f"{name} must have shape ({size}, {size}) to chain with the state; got {arr.shape}")
    return arr


def as_covariance(value: ArrayLike, name: str, size: int | None = None, *, definite: bool) -> NDArray[np.float64]:
    """Return ``value`` as a symmetric positive definite (or semi-definite) matrix, by the rule of
    :func:`check_covariances`."""
    arr = as_square_matrix(value, name, size)
    check_covariances(arr, name, definite=definite)
    return arr


def check_covariances(arr: NDArray[np.float64], name: str, *, definite: bool, light: bool = False) -> None:
    """Raise a ValueError unless every matrix of ``arr`` (..., n, n) is a covariance.

    Symmetry is required to 1e-12 of each matrix's largest entry. Positive definite
    (``definite``): every eigenvalue > 0; positive semi-definite: eigenvalues down to -1e-12
    of that scale (rounding). With ``light`` no eigenvalue is computed, only what a
    semi-definite matrix must satisfy at O(n^2) cost: diagonal >= 0 and every 2x2 principal
    minor >= 0 (|P_ij| <= sqrt(P_ii P_jj), to the same 1e-12). A matrix of a stack is named
    by its index, ``P[2]``.
    """
    if light and _light_pass(arr):
        return
    scale = np.maximum(np.abs(arr).max(axis=(-1, -2), initial=0.0), np.finfo(float).tiny)
    tol = 1e-12 * scale

    def fail(bad: NDArray[np.bool_], text: str, values: NDArray[np.float64]) -> None:
        if bad.any():
            k = tuple(int(i) for i in np.argwhere(bad)[0])
            where = f"{name}[{', '.join(map(str, k))}]" if k else name
            raise ValueError(text.format(where=where, value=float(values[k])))

    asym = np.abs(arr - np.swapaxes(arr, -1, -2)).max(axis=(-1, -2), initial=0.0)
    fail(asym > tol, f"{{where}} must be symmetric; max |{name} - {name}^T| = {{value:.3g}}", asym)
    if light:
        d = np.diagonal(arr, axis1=-2, axis2=-1)
        fail((d < 0).any(axis=-1), "{where} must be positive semi-definite; its smallest diagonal"
             " entry (a variance) is {value:.3g}", d.min(axis=-1, initial=np.inf))
        excess = np.abs(arr) - np.sqrt(np.maximum(d[..., :, None] * d[..., None, :], 0.0))
        fail((excess > tol[..., None, None]).any(axis=(-1, -2)), "{where} must be positive"
             " semi-definite; an off-diagonal entry exceeds sqrt(P_ii P_jj) by {value:.3g}",
             excess.max(axis=(-1, -2), initial=-np.inf))
        return
    low = np.linalg.eigvalsh(arr).min(axis=-1, initial=np.inf)
    if definite:
        fail((low <= 0) & (low >= -tol), "{where} must be positive definite; it is singular"
             " (smallest eigenvalue {value:.3g})", low)
        fail(low <= 0, "{where} must be positive definite; its smallest eigenvalue is {value:.3g}", low)
    fail(low < -tol, "{where} must be positive semi-definite; its smallest eigenvalue is {value:.3g}", low)


def _light_pass(arr: NDArray[np.float64]) -> bool:
    """The light checks of :func:`check_covariances` in a few whole-array operations (they run at
    every filter step), with the tolerance scaled by the largest variance, which for a matrix
    that passes is its largest entry: passing here implies passing there; a failure is reported
    by the detailed checks."""
    d = np.diagonal(arr, axis1=-2, axis2=-1)
    if not (d >= 0).all():
        return False
    tol = 1e-12 * np.maximum(d.max(axis=-1), np.finfo(float).tiny)[..., None, None]
    sd = np.sqrt(d)
    return bool((np.abs(arr) <= sd[..., :, None] * sd[..., None, :] + tol).all()
                and (np.abs(arr - np.swapaxes(arr, -1, -2)) <= tol).all())
