"""What the filters (``magcal_lite.kalman``, ``ekf``, ``ukf``) share besides their equations: the
state every filter object carries, and the checks of their models, their functions' results and
their runs' measurements, each failing with a message that names the argument and the shape
expected."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite._validation import as_covariance, as_float_array, as_square_matrix, check_covariances

Function = Callable[[NDArray[np.float64]], ArrayLike]


def observation_matrix(H: ArrayLike, n: int, name: str = "H") -> NDArray[np.float64]:
    arr = as_float_array(H, name)
    if arr.ndim != 2 or arr.shape[1] != n:
        raise ValueError(f"{name} must have shape (m, {n}) to act on a state of length {n}; got {arr.shape}")
    return arr


def vector(value: ArrayLike, name: str, size: int, *, allow_nan: bool = False) -> NDArray[np.float64]:
    arr = as_float_array(value, name, allow_nan=allow_nan)
    if arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},); got shape {arr.shape}")
    return arr


@dataclass(frozen=True)
class LinearModel:
    F: NDArray[np.float64]
    H: NDArray[np.float64]
    Q: NDArray[np.float64]
    R: NDArray[np.float64]
    B: NDArray[np.float64] | None


def linear_model(F: ArrayLike, H: ArrayLike, Q: ArrayLike, R: ArrayLike, B: ArrayLike | None) -> LinearModel:
    F = as_square_matrix(F, "F")
    n = F.shape[0]
    H = observation_matrix(H, n)
    Q = as_covariance(Q, "Q", n, definite=False)
    R = as_covariance(R, "R", H.shape[0], definite=True)
    if B is not None:
        B = as_float_array(B, "B")
        if B.ndim != 2 or B.shape[0] != n:
            raise ValueError(f"B must have shape ({n}, l) to act on the state; got {B.shape}")
    return LinearModel(F, H, Q, R, B)


def control_term(B: NDArray[np.float64] | None, u: ArrayLike | None) -> NDArray[np.float64] | None:
    if u is None:
        return None
    if B is None:
        raise ValueError("u was given but the filter has no control matrix B")
    u = as_float_array(u, "u")
    if u.shape[-1:] != (B.shape[1],):
        raise ValueError(f"u must have shape (..., {B.shape[1]}) to match B {B.shape}; got {u.shape}")
    return u @ B.T


def check_callable(fn: object, name: str) -> Function:
    if not callable(fn):
        raise TypeError(f"{name} must be a function of the state vector; got {type(fn).__name__}")
    return fn  # type: ignore[return-value]


def state_indices(value: object, name: str, *, allow_empty: bool) -> tuple[int, ...]:
    """Distinct attitude-state indices 0-5 from a sequence or a 1-D integer array."""
    if isinstance(value, np.ndarray):
        if value.ndim != 1 or not (value.size == 0 or np.issubdtype(value.dtype, np.integer)):
            raise ValueError(f"{name} must be a 1-D sequence of integer state indices 0-5; got an array of"
                             f" dtype {value.dtype} and shape {value.shape}")
        value = value.tolist()
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise TypeError(f"{name} must be a sequence of state indices 0-5, e.g. (3, 4, 5); got {type(value).__name__}")
    idx = tuple(value)
    if any(isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < 6 for i in idx):
        raise ValueError(f"{name} must hold state indices 0-5 (phi, theta, psi, omega_x, omega_y, omega_z); got {value!r}")
    if len(set(idx)) != len(idx):
        raise ValueError(f"{name} must hold distinct state indices; got {value!r}")
    if not idx and not allow_empty:
        raise ValueError(f"{name} must name at least one state; got {value!r}")
    return tuple(int(i) for i in idx)


def check_roll_index(value: object, n: int) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 0 <= value < n:
        raise ValueError(f"roll_index must be None or a state index 0 ... {n - 1}; got {value!r}")
    return int(value)


def model_functions(f: object, F_jacobian: object, h: object, H_jacobian: object) -> tuple[Function, ...]:
    """The four model functions of an EKF, each checked to be callable."""
    return tuple(check_callable(fn, name) for fn, name in
                 ((f, "f"), (F_jacobian, "F_jacobian"), (h, "h"), (H_jacobian, "H_jacobian")))


def model_result(value: ArrayLike, name: str, *shapes: tuple[int, ...]) -> NDArray[np.float64]:
    """``value``, the result of the model function ``name``, as an array of one of ``shapes``."""
    arr = as_float_array(value, f"{name}(x)")
    if arr.shape not in shapes:
        wanted = " or ".join(map(str, dict.fromkeys(shapes)))    # each alternative once
        raise ValueError(f"{name}(x) must return shape {wanted}; got shape {arr.shape}")
    return arr


def shape_text(*dims: object) -> str:
    """A shape for a message, its named dimensions unquoted: ``(N, n_steps, 2)``."""
    return f"({', '.join(map(str, dims))}{',' if len(dims) == 1 else ''})"


def check_run_inputs(measurements: ArrayLike, truth: ArrayLike | None, measurement_model: object,
                     lead: tuple[int, ...], n: int, m: int, returns: str
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """The inputs of a filter run (this module's and the UKF's), checked: ``measurements`` of shape
    ``lead + (n_steps, m)`` (NaN allowed: a skipped update), ``truth`` of ``lead + (n_steps + 1, n)``
    or None, ``measurement_model`` a function of the step returning ``returns``, or None. An empty
    run (no step) is refused, as by ``magcal_lite.kalman.run_filter``."""
    z = as_float_array(measurements, "measurements", allow_nan=True)
    if z.ndim != len(lead) + 2 or z.shape[:len(lead)] != lead or z.shape[-1] != m:
        raise ValueError(f"measurements must have shape {shape_text(*lead, 'n_steps', m)}; got shape {z.shape}")
    n_steps = z.shape[-2]
    if n_steps == 0:
        raise ValueError(f"measurements must hold at least one step; got shape {z.shape}")
    if truth is not None:
        truth = as_float_array(truth, "truth")
        if truth.shape != lead + (n_steps + 1, n):
            raise ValueError(f"truth must have shape {lead + (n_steps + 1, n)}; got shape {truth.shape}")
    if measurement_model is not None and not callable(measurement_model):
        raise TypeError(f"measurement_model must be a function of the step k returning {returns}")
    return z, truth


def measurement_functions(measurement_model: Callable[[int], object] | None, k: int) -> tuple[object, object]:
    """``measurement_model(k)`` checked to be a pair ``(h, H_jacobian)`` of functions of the state;
    ``(None, None)`` without a model."""
    if measurement_model is None:
        return None, None
    pair = measurement_model(k)
    if not isinstance(pair, (tuple, list)) or len(pair) != 2 or not all(map(callable, pair)):
        raise TypeError("measurement_model(k) must return a pair (h, H_jacobian) of functions of the"
                        f" state; at k = {k} it returned {type(pair).__name__} {pair!r:.60}")
    return pair[0], pair[1]


def step_covariance(P: NDArray[np.float64], name: str = "P") -> NDArray[np.float64]:
    """``P`` (..., n, n), given to a plain filter step, checked lightly (it runs every step):
    symmetric, diagonal >= 0 and every 2x2 principal minor >= 0 (:func:`check_covariances`
    with ``light``), without the eigenvalues of the filters' check of P0."""
    check_covariances(P, name, definite=False, light=True)
    return P


class FilterObject:
    """The state every filter object carries: the estimate ``x`` and its covariance ``P``, and
    ``y``, ``S``, ``K``, ``nis`` of the last update (None before the first); ``dim_x`` and
    ``dim_z`` (from ``R``)."""

    R: NDArray[np.float64]

    def _start(self, x: NDArray[np.float64], P: NDArray[np.float64]) -> None:
        self.x, self.P = x, P
        self.y: NDArray[np.float64] | None = None
        self.S: NDArray[np.float64] | None = None
        self.K: NDArray[np.float64] | None = None
        self.nis: NDArray[np.float64] | float | None = None

    @property
    def dim_x(self) -> int:
        """The number of states n."""
        return self.x.shape[-1]

    @property
    def dim_z(self) -> int:
        """The number of measurements m."""
        return self.R.shape[0]
