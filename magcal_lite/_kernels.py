"""Compiled kernels for the batched filters: the fast path of :func:`magcal_lite.ekf.run_filter`
and :func:`magcal_lite.kalman.run_filter_batch`.

Defined for the benchmarks of the course (``benchmarks/ekf.md``); the chapters derive and show the
NumPy filters, which stay the reference. When numba is installed, a batched run of a model whose
structure the kernels know is handed to a compiled driver (``magcal_lite._kernels_numba``) that
computes the same equations, trial by trial, with the matrix products written out for the
model's sparsity (``magcal_lite._kernel_source``); its results equal the reference's to rounding
(tested to 1e-12 of each quantity's scale). The models it knows:

* the thesis's EKF on eq. 5.1 with any set of measured states, from
  ``ekf.thesis_filter(..., n_trials=N)``, its four functions untouched;
* the nine-state bias EKF, ``ekf.BatchExtendedKalmanFilter(model.f, model.F_jacobian, ...)`` run
  with ``measurement_model=model.measurement_model`` of an ``ekf.BiasEKFModel``;
* every linear filter of ``kalman.run_filter_batch``.

Everything else runs on the NumPy path. ``backend`` chooses: ``"auto"`` (the kernel where it
applies and numba is importable), ``"numba"`` (the kernel, or an error saying why not),
``"numpy"`` (the reference). The first compilation of a model takes seconds; numba caches it on
disk (beside the package, or in its user cache where that is read-only), so later processes load
it in a fraction of a second. Without numba, ``"auto"`` prints a one-line notice (once) and runs
the reference.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import sys
import tempfile
from typing import Any

try:
    import fcntl
except ImportError:  # no fcntl on Windows: there each process compiles what it needs itself
    fcntl = None

import numpy as np
from numpy.typing import NDArray

__all__ = ["BACKENDS", "check_backend", "numba_available", "mark_attitude", "run_ekf", "body_field"]

#: The choices of ``backend``.
BACKENDS: tuple[str, ...] = ("auto", "numba", "numpy")

_NOTICE = ("magcal_lite: numba is not installed, so the batched filters run on the NumPy reference "
           "path (the same results, slower); `pip install numba` for the compiled kernels.")


def check_backend(backend: object) -> str:
    """``backend`` if it is one of :data:`BACKENDS`, else a ValueError naming the choices."""
    if not isinstance(backend, str) or backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(map(repr, BACKENDS))}; got {backend!r}")
    return backend


@functools.lru_cache(maxsize=None)
def _compiled() -> Any:
    """The numba drivers, or None (with the one-line notice) when numba cannot be imported."""
    try:
        from magcal_lite import _kernels_numba
    except ImportError:
        print(_NOTICE)
        return None
    return _kernels_numba


def numba_available() -> bool:
    """Whether the compiled kernels can be used in this environment."""
    return _compiled() is not None


def _driver(backend: str, supported: bool, what: str) -> Any:
    """The compiled module for ``backend``, or None for the NumPy path (errors for "numba")."""
    if backend == "numpy":
        return None
    if not supported:
        if backend == "numba":
            raise ValueError(f"backend='numba': the compiled kernel does not know this {what}; use backend='auto' or 'numpy'")
        return None
    module = _compiled()
    if module is None and backend == "numba":
        raise ImportError("backend='numba' needs numba, which is not installed (pip install numba)")
    return module


def mark_attitude(kf: Any, params: Any, measured: tuple[int, ...]) -> Any:
    """Record that ``kf``'s four functions are the thesis's EKF on eq. 5.1 measuring ``measured``.

    :func:`run_ekf` uses the kernel only while the filter's functions are still these.
    """
    kf._kernel_model = ("attitude", params, tuple(measured), (kf.f, kf.F_jacobian, kf.h, kf.H_jacobian))
    return kf


@functools.lru_cache(maxsize=64)
def _source(*args: Any, **options: Any) -> Any:
    """The written-out steps of a model (``_kernel_source.StepSource``), made once per model."""
    from magcal_lite._kernel_source import StepSource

    return StepSource(*args, **options)


@contextlib.contextmanager
def _compile_lock(dispatcher: Any, types: tuple) -> Any:
    """Hold, across processes, the lock of ``dispatcher``'s compilation for the argument ``types``.

    Two processes that start at once (the book's page kernels, nbval's two halves) would both
    compile a model neither finds in the cache; with the lock the second waits for the first and
    then loads its compilation from the cache.
    """
    names = ",".join(map(str, types))
    key = hashlib.sha1(f"{dispatcher.py_func.__code__.co_filename}:{dispatcher.__name__}:{names}".encode()).hexdigest()
    path = os.path.join(tempfile.gettempdir(), f"magcal-lite-compile-{os.getuid()}-{key[:20]}.lock")
    handle = None
    try:
        handle = open(path, "a")
        fcntl.flock(handle, fcntl.LOCK_EX)
    except OSError:  # no lock where the temporary folder refuses the file (or has no locks):
        if handle is not None:  # each process compiles
            handle.close()
        handle = None
    if handle is None:  # outside the handler, so that the call's own error is not chained to it
        yield
        return
    with handle:
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _call(dispatcher: Any, *args: Any) -> Any:
    """``dispatcher(*args)``: a compiled driver, compiled (or loaded from the cache) under
    :func:`_compile_lock` when this process has not yet compiled it for these types."""
    if fcntl is None:
        return dispatcher(*args)
    types = tuple(map(dispatcher.typeof_pyval, args))
    if types in dispatcher.overloads:
        return dispatcher(*args)
    with _compile_lock(dispatcher, types):
        return dispatcher(*args)


def _frozen(a: NDArray[Any]) -> NDArray[Any]:
    """A C-contiguous read-only view of ``a`` (a copy only where ``a`` is not contiguous).

    numba compiles a driver again for each combination of its arrays' write flags, so the
    inputs the drivers only read are always handed over read-only: one compilation per model,
    whatever the caller's arrays are.
    """
    view = np.ascontiguousarray(a).view()
    view.flags.writeable = False
    return view


def _is_diagonal(A: NDArray[np.float64]) -> bool:
    return not np.any(A - np.diag(np.diag(A)))


def _attitude_values(params: Any) -> dict[str, float]:
    jx, jy, jz = params.inertia_kg_m2
    mx, my, mz = params.torque_nm
    sx, sz = params.wheel_signs
    return dict(dt=params.time_step_s, orb=params.orbit_rate_rad_s, jx=jx, jy=jy, jz=jz, mx=mx, my=my, mz=mz,
                sx=sx, sz=sz, hm=params.wheel_momentum_nms)


def _matrix_values(values: dict[str, float], prefix: str, A: NDArray[np.float64]) -> None:
    for i, j in np.ndindex(A.shape):
        values[f"{prefix}{i}_{j}"] = float(A[i, j])


def _ekf_model(kf: Any, measurement_model: Any, n_steps: int) -> tuple | None:
    """(model, params, measured, fields) for a filter the kernel knows, else None."""
    from magcal_lite import attitude
    from magcal_lite.ekf import BiasEKFModel

    tag = getattr(kf, "_kernel_model", None)
    if tag is not None and measurement_model is None:
        model, params, measured, functions = tag
        if all(a is b for a, b in zip(functions, (kf.f, kf.F_jacobian, kf.h, kf.H_jacobian))):
            return model, params, measured, np.zeros((n_steps + 1, 3)), ()
    bias = getattr(measurement_model, "__self__", None)
    if (isinstance(bias, BiasEKFModel) and measurement_model.__func__ is BiasEKFModel.measurement_model
            and kf.f == bias.f and kf.F_jacobian == bias.F_jacobian and len(bias.reference_field) > n_steps):
        fields = np.ascontiguousarray(bias.reference_field[:n_steps + 1])
        return "bias", bias.params, bias.measured_states, fields, attitude.DCM_FORMS[bias.params.dcm_form]
    return None


#: Memory of recent EKF histories, kept for reuse (at most two blocks, the latest used first):
#: a block is handed out again only when nothing refers to it any more, that is when every
#: history made in it has been dropped. Mapping fresh memory (page faults, zeroing) cost this
#: virtual machine between a fifth and twice the kernel's own time per call.
_BLOCKS: list[NDArray[np.float64]] = []


def _history_block(words: int) -> NDArray[np.float64]:
    """A float64 block of at least ``words`` values starting on a 64-byte boundary (a cache line,
    so that the kernel's rows of 64 trials fill whole lines): a free block of this size from
    :data:`_BLOCKS`, or a new one."""
    for k, block in enumerate(_BLOCKS):
        # free: referred to only by the list, the loop's name and getrefcount's argument
        if block.size == words and sys.getrefcount(block) == 3:
            _BLOCKS.insert(0, _BLOCKS.pop(k))
            return block
    buffer = np.empty(words + 8)
    start = (-buffer.ctypes.data % 64) // 8
    block = buffer[start:start + words]
    _BLOCKS.insert(0, block)
    del _BLOCKS[2:]
    return block


def _histories(shapes: dict[str, tuple[int, ...]]) -> dict[str, NDArray[np.float64]]:
    """Empty float64 arrays of ``shapes``, views of one block of :func:`_history_block`, each
    starting on a cache line."""
    sizes = {name: -(-int(np.prod(shape)) // 8) * 8 for name, shape in shapes.items()}
    block = _history_block(sum(sizes.values()))
    out, at = {}, 0
    for name, shape in shapes.items():
        out[name] = block[at:at + int(np.prod(shape))].reshape(shape)
        at += sizes[name]
    return out


def run_ekf(kf: Any, z: NDArray[np.float64], truth: NDArray[np.float64] | None, measurement_model: Any,
            backend: str) -> Any:
    """Run a :class:`~magcal_lite.ekf.BatchExtendedKalmanFilter` through the compiled kernel.

    Returns the run's :class:`~magcal_lite.ekf.FilterHistory` and leaves ``kf`` as the NumPy
    path would (x, P, and the last update's y, S, nis), or returns None when the NumPy path is
    to run instead: ``backend="numpy"``, a model the kernel does not know, numba missing, or a
    run that met an error the reference reports (a non-finite state, roll at +/-90 deg).
    The arguments have been checked by :func:`magcal_lite.ekf.run_filter`.
    """
    from magcal_lite.ekf import FilterHistory

    backend = check_backend(backend)
    n_steps = z.shape[1]
    spec = _ekf_model(kf, measurement_model, n_steps) if backend != "numpy" else None
    module = _driver(backend, spec is not None, "filter model")
    if module is None:
        return None
    model, params, measured, fields, form = spec
    N, n = kf.x.shape
    m = kf.R.shape[0]
    # The NEES step is always written out and run only when ``truth`` is given (the driver's
    # ``with_truth``): one compilation serves the runs with and without a truth.
    source = _source(model, n, m, tuple(measured), q_diagonal=_is_diagonal(kf.Q), r_diagonal=_is_diagonal(kf.R),
                     dcm_form=tuple(form), nees=True, stride=module.STRIDE)
    values = _attitude_values(params)
    _matrix_values(values, "q", kf.Q)
    _matrix_values(values, "r", kf.R)
    prm = np.array([values[name] for name in source.params])
    slot = tuple(source.layout.slot.get(k, -1) for k in module.SLOTS)
    roll = -1 if kf.roll_index is None else kf.roll_index
    # The histories are written trials innermost and returned as (trials, steps, ...) views of
    # that memory: the kernel then writes whole cache lines in order (see _kernels_numba._write).
    rows = -(-N // 8) * 8  # a row of each history: the trials, padded to whole cache lines
    out = dict(**_histories(dict(xs=(n_steps + 1, n, rows), pd=(n_steps + 1, n, rows), ys=(n_steps, m, rows),
                                 nis=(n_steps, rows))),
               updated=np.empty((n_steps, N), dtype=np.bool_), nees=np.empty((N, n_steps + 1) if truth is not None else (0, 0)),
               cross=np.zeros(N, dtype=np.int64), x_end=np.empty((N, n)), P_end=np.empty((N, n, n)),
               y_end=np.empty((N, m)), S_end=np.empty((N, m, m)), nis_end=np.empty(N))
    flat = [a.reshape(-1) if name in ("xs", "pd", "ys", "nis", "updated") else a for name, a in out.items()]
    bad = _call(module.run_ekf, module.Kernel(source), slot, source.layout.size, model == "bias", n_steps,
                _frozen(kf.x), _frozen(kf.P), _frozen(z.reshape(-1)), _frozen(fields), _frozen(prm),
                _frozen((truth if truth is not None else np.zeros(0)).reshape(-1)), roll, rows, *flat)
    if bad:
        return None
    kf.x, kf.P, kf.y, kf.S, kf.nis = out["x_end"], out["P_end"], out["y_end"], out["S_end"], out["nis_end"]
    xs, pd, ys = (np.moveaxis(out[name][..., :N], -1, 0) for name in ("xs", "pd", "ys"))
    return FilterHistory(x=xs, P_diag=pd, y=ys, nis=out["nis"][:, :N].T, updated=out["updated"].T,
                         nees=out["nees"] if truth is not None else None,
                         roll_crossings=out["cross"] if kf.roll_index is not None else None)


def _pattern(A: NDArray[np.float64]) -> str:
    """The zero pattern of a matrix, entry by entry: "0", "1" (exactly one) or "x"."""
    return "".join("0" if v == 0.0 else "1" if v == 1.0 else "x" for v in A.ravel())


def run_linear(model: Any, x: NDArray[np.float64], P: NDArray[np.float64], z: NDArray[np.float64],
               Bu: NDArray[np.float64] | None, skip: NDArray[np.bool_], backend: str) -> Any:
    """Run ``kalman.run_filter_batch``'s trials through the compiled kernel.

    Returns the :class:`~magcal_lite.kalman.FilterRun` the NumPy path would (with the same
    read-only shared views when the trials share P0 and their gaps), or None for the NumPy path
    (``backend="numpy"``, numba missing, or trials with their own covariance and more than 9
    states or measurements, whose written-out step would take long to compile). The arguments
    have been checked by ``run_filter_batch``: x (trials, n), P (n, n) or (trials, n, n), z
    (trials, steps, m) with NaN rows for gaps, Bu (trials, steps, n) or None, skip (trials, steps).
    """
    from magcal_lite.kalman import FilterRun

    backend = check_backend(backend)
    F, H, Q, R = model.F, model.H, model.Q, model.R
    n, m = F.shape[0], H.shape[0]
    trials, steps = z.shape[:2]
    shared = P.shape == (n, n) and bool(np.all(skip == skip[:1]))
    module = _driver(backend, shared or max(n, m) <= 9, "linear model (more than 9 states or measurements)")
    if module is None:
        return None
    from magcal_lite import _kernels_linear

    bu = _frozen(Bu if Bu is not None else np.zeros((0, 0, 0)))
    z = _frozen(z)
    if shared:
        xs, xps = np.empty((steps, trials, n)), np.empty((steps, trials, n))
        ys, nis = np.full((steps, trials, m), np.nan), np.full((steps, trials), np.nan)
        Ps, Pps, Ss = np.empty((steps, n, n)), np.empty((steps, n, n)), np.empty((steps, m, m))
        _call(_kernels_linear.run_linear_shared, *map(_frozen, (F, H, Q, R, x, P)), z, bu, _frozen(skip[0]),
              xs, xps, ys, nis, Ps, Pps, Ss)
        xs, xps, ys, nis = (np.swapaxes(a, 0, 1) for a in (xs, xps, ys, nis))
        Ps, Pps, Ss = (np.broadcast_to(a, (trials,) + a.shape) for a in (Ps, Pps, Ss))
        return FilterRun(x=xs, P=Ps, x_prior=xps, P_prior=Pps, y=ys, S=Ss, nis=nis,
                         updated=np.broadcast_to(~skip[0], (trials, steps)))
    source = _source("linear", n, m, (), q_diagonal=_is_diagonal(Q), r_diagonal=_is_diagonal(R),
                     pattern=(_pattern(F), _pattern(H)), stride=module.STRIDE)
    values: dict[str, float] = {}
    for prefix, A in (("q", Q), ("r", R), ("f", F), ("h", H)):
        _matrix_values(values, prefix, A)
    prm = np.array([values[name] for name in source.params])
    slot = tuple(source.layout.slot.get(k, -1) for k in module.SLOTS)
    out = dict(x=np.empty((trials, steps, n)), P=np.empty((trials, steps, n, n)), x_prior=np.empty((trials, steps, n)),
               P_prior=np.empty((trials, steps, n, n)), y=np.empty((trials, steps, m)), S=np.empty((trials, steps, m, m)),
               nis=np.empty((trials, steps)))
    _call(_kernels_linear.run_linear, module.Kernel(source), slot, source.layout.size, _frozen(x), _frozen(np.broadcast_to(P, (trials, n, n))),
          _frozen(z.reshape(-1)), bu, _frozen(prm), out["x"], out["P"], out["x_prior"], out["P_prior"], out["y"], out["S"], out["nis"])
    return FilterRun(updated=~skip, **out)


def body_field(angles: NDArray[np.float64], M: NDArray[np.float64], form: str,
               measured: NDArray[np.float64] | None = None, backend: str = "auto") -> NDArray[np.float64] | None:
    """A(angles) M, (N, K, 3), through the compiled kernel, for roll, pitch, yaw ``angles``
    (N, K, 3), rad, M (K, 3) and a DCM form of ``rotations.DCM_FORMS``; or, given ``measured``
    (N, K, 3), the mean over k of measured - A M, (N, 3) (eq. 5.4). None without numba (the
    caller then runs NumPy: ``estimation.rotate_field`` and ``estimation.ls_bias``), or for
    ``backend="numpy"``."""
    if _driver(check_backend(backend), True, "field") is None:
        return None
    from magcal_lite import _kernels_field as module
    from magcal_lite.rotations import DCM_FORMS

    seq = np.array(DCM_FORMS[form], dtype=np.int64)
    N, K = angles.shape[:2]
    M = np.ascontiguousarray(M, dtype=float)
    if measured is None:
        out = np.empty((N, K, 3))
        _call(module.body_field, angles, M, seq, out)
    else:
        out = np.empty((N, 3))
        _call(module.mean_residual, angles, M, seq, measured, out)
    return out
