"""The compiled drivers of the batched filters (numba); imported only when numba is.

Used through ``magcal_lite._kernels``. Each driver runs chunks of ``CHUNK`` trials through all
steps: a pass reads the measurements (``BLOCK`` steps at a time) and evaluates the sines and
cosines, a vectorised pass runs the model's straight-line step (``_kernel_source.StepSource``)
for every trial of the chunk, and a vectorised pass writes the EKF's history past the caches,
laid out with the trials innermost (``_write``) and returned as (trials, steps, ...) views. A
driver is compiled once per model structure (its ``key``, a string literal) and cached on disk
beside this module, or, where that is read-only, in numba's user cache.
"""

from __future__ import annotations

import ast
import hashlib
import math
import pathlib

import llvmlite.binding as _llvm
import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core.datamodel import models
from numba.extending import NativeValue, intrinsic, register_model, typeof_impl, unbox

from magcal_lite._kernel_source import StepSource


def _cache_writable() -> bool:
    """Whether numba finds a writable cache for this file: its ``__pycache__``, or numba's user
    cache (``~/.cache/numba``) where the package is read-only."""
    from numba.core.caching import FunctionCache

    try:
        FunctionCache(_cache_writable)
    except RuntimeError:
        print("magcal_lite: numba finds no writable cache for the compiled filter kernels, so they are "
              "compiled again in every process (set NUMBA_CACHE_DIR to a writable folder).")
        return False
    return True


_OPTIONS = dict(cache=_cache_writable(), fastmath={"contract"}, error_model="numpy", boundscheck=False, nogil=True)
#: Trials per chunk, and the workspace's values per slot (not a power of two, so that the slots
#: of a trial do not fall on the same cache sets). They are defined here, in the file whose
#: change makes numba recompile the drivers; the generated steps carry them in their keys.
CHUNK = 64
STRIDE = CHUNK + 4
#: Steps whose measurements are read at once per trial: a trial's rows of BLOCK steps lie
#: together in the caller's (trials, steps, m) array, so that each visit to its page reads BLOCK
#: rows, not one.
BLOCK = 8
_FLAGS = ("contract",)


class Kernel:
    """A model's steps, as an argument of the drivers: numba compiles a driver once per key."""

    def __init__(self, source: StepSource) -> None:
        self.source = source
        self.key = source.key


#: This file's digest, part of every kernel's numba type. numba's cache of a driver follows only
#: the file that defines it, and the drivers of ``_kernels_linear`` call the helpers of this one:
#: with the digest in their argument's type, an edit here compiles them again too.
_HELPERS = hashlib.sha1(pathlib.Path(__file__).read_bytes()).hexdigest()[:16]


class KernelType(types.Type):
    """The numba type of a :class:`Kernel`; two kernels have the same type if their keys agree
    (and this file, their helpers, is the same)."""

    def __init__(self, key: str) -> None:
        self.source_key = key
        super().__init__(name=f"FilterKernel({key}, helpers {_HELPERS})")


@typeof_impl.register(Kernel)
def _typeof_kernel(value, context):
    return KernelType(value.key)


register_model(KernelType)(models.OpaqueModel)


@unbox(KernelType)
def _unbox_kernel(typ, obj, c):
    return NativeValue(c.context.get_dummy_value())


class _Emitter(ast.NodeVisitor):
    """LLVM IR for a generated step: assignments of arithmetic on names, numbers, ``w[k + t]``
    (the workspace), ``prm[k]`` and ``field[k]`` (tuples)."""

    def __init__(self, builder, data, t, tuples):
        self.builder, self.data, self.t, self.tuples, self.names = builder, data, t, tuples, {}

    def run(self, source: str) -> None:
        for statement in ast.parse(source).body[0].body:
            if isinstance(statement, ast.Assign):
                (target,) = statement.targets
                value = self.visit(statement.value)
                if isinstance(target, ast.Name):
                    self.names[target.id] = value
                else:
                    self.builder.store(value, self._pointer(target))
            elif not isinstance(statement, ast.Pass):
                raise TypeError(f"unexpected statement in a generated step: {ast.dump(statement)}")

    def _pointer(self, node):
        offset = node.slice.left.value                         # w[<constant> + t]
        index = self.builder.add(self.t, ir.Constant(self.t.type, offset))
        return self.builder.gep(self.data, [index], inbounds=True)

    def visit_Subscript(self, node):
        if node.value.id == "w":
            return self.builder.load(self._pointer(node), align=8)
        return self.builder.extract_value(self.tuples[node.value.id], node.slice.value)

    def visit_Name(self, node):
        return self.names[node.id]

    def visit_Constant(self, node):
        return ir.Constant(ir.DoubleType(), float(node.value))

    def visit_UnaryOp(self, node):
        return self.builder.fneg(self.visit(node.operand), flags=_FLAGS)

    def visit_BinOp(self, node):
        ops = {ast.Add: self.builder.fadd, ast.Sub: self.builder.fsub, ast.Mult: self.builder.fmul,
               ast.Div: self.builder.fdiv}
        return ops[type(node.op)](self.visit(node.left), self.visit(node.right), flags=_FLAGS)


def _step_intrinsic(part: str, tuple_names: tuple[str, ...]):
    """An intrinsic that inlines the generated step ``part`` of a kernel into the caller."""
    def typer(typingctx, w, t, *rest):
        kernel = rest[-1]
        if not isinstance(kernel, KernelType):
            return None
        source = StepSource.from_key(kernel.source_key).parts[part]

        def codegen(context, builder, signature, args):
            data = context.make_array(signature.args[0])(context, builder, value=args[0]).data
            _Emitter(builder, data, args[1], dict(zip(tuple_names, args[2:-1]))).run(source)
            return context.get_dummy_value()
        return types.none(w, t, *rest), codegen
    return typer


@intrinsic
def _step(typingctx, w, t, prm, field, kernel):
    """The model's predict step for trial t (generated: ``StepSource.parts["predict"]``)."""
    return _step_intrinsic("predict", ("prm", "field"))(typingctx, w, t, prm, field, kernel)


@intrinsic
def _update(typingctx, w, t, prm, field, kernel):
    """The model's update step for trial t (generated: ``StepSource.parts["update"]``)."""
    return _step_intrinsic("update", ("prm", "field"))(typingctx, w, t, prm, field, kernel)


@intrinsic
def _nees(typingctx, w, t, kernel):
    """The NEES of trial t against the truth in its slots (generated)."""
    return _step_intrinsic("nees", ())(typingctx, w, t, kernel)


@intrinsic
def _parameters(typingctx, prm, kernel):
    """The kernel's parameter array as a tuple (held in registers by the steps)."""
    if not isinstance(kernel, KernelType):
        return None
    count = len(StepSource.from_key(kernel.source_key).params)
    tuple_type = types.UniTuple(types.float64, count)

    def codegen(context, builder, signature, args):
        data = context.make_array(signature.args[0])(context, builder, value=args[0]).data
        values = [builder.load(builder.gep(data, [ir.Constant(ir.IntType(64), k)])) for k in range(count)]
        return context.make_tuple(builder, tuple_type, values)
    return tuple_type(prm, kernel), codegen


@njit(inline="always", **_OPTIONS)
def _packed(i, j, n):
    if i > j:
        i, j = j, i
    return i * n - i * (i - 1) // 2 + (j - i)


@njit(**_OPTIONS)
def _load(w, slot, x0, P0, t0, nc):
    """Trials t0 ... t0 + nc of (x0, P0) into the workspace's x and packed P."""
    n = x0.shape[1]
    for t in range(nc):
        for i in range(n):
            w[(slot[0] + i) * STRIDE + t] = x0[t0 + t, i]
            for j in range(i, n):
                w[(slot[1] + _packed(i, j, n)) * STRIDE + t] = P0[t0 + t, i, j]


#: pi/2 in three parts, the first two of 33 significant bits, so that k * part is exact for
#: |k| < 2^20 (Cody and Waite's argument reduction), and 2/pi.
_PI_2 = (1.5707963267341256, 6.077100506303966e-11, 2.0222662487959506e-21)
_TWO_PI = 0.6366197723675814
#: Beyond this |angle|, rad, the reduction above is not exact: :func:`_trig` calls libm there.
_REDUCED = 1.0e5
#: Taylor coefficients of sin r / r and cos r in r^2, to r^16 and r^18 (|r| <= pi/4: the next
#: terms are below 1e-19, under the rounding of the result).
_SIN = tuple((-1.0) ** k / math.factorial(2 * k + 1) for k in range(1, 9))
_COS = tuple((-1.0) ** k / math.factorial(2 * k) for k in range(1, 10))


@njit(inline="always", **_OPTIONS)
def _sincos(x):
    """(sin x, cos x) to about one unit in the last place for |x| <= 1e5, in arithmetic only
    (so that a loop of them vectorises, where calls to libm would not)."""
    k = np.floor(x * _TWO_PI + 0.5)
    r = ((x - k * _PI_2[0]) - k * _PI_2[1]) - k * _PI_2[2]
    r2 = r * r
    ps = _SIN[7]
    for c in (_SIN[6], _SIN[5], _SIN[4], _SIN[3], _SIN[2], _SIN[1], _SIN[0]):
        ps = ps * r2 + c
    pc = _COS[8]
    for c in (_COS[7], _COS[6], _COS[5], _COS[4], _COS[3], _COS[2], _COS[1], _COS[0]):
        pc = pc * r2 + c
    s = r + r * r2 * ps
    c = 1.0 + r2 * pc
    q = k - 4.0 * np.floor(0.25 * k)                      # the quadrant, 0 ... 3
    odd = (q == 1.0) | (q == 3.0)
    sin_x = c if odd else s
    cos_x = s if odd else c
    return (-sin_x if q >= 2.0 else sin_x), (-cos_x if (q == 1.0) | (q == 2.0) else cos_x)


@njit(inline="always", **_OPTIONS)
def _sincos_into(angle, cos_out, sin_out):
    """cos and sin of every angle (rad) of ``angle`` into ``cos_out`` and ``sin_out``: by
    :func:`_sincos`, and through libm for the angles beyond ``_REDUCED`` or not finite."""
    far = 0
    for t in range(angle.shape[0]):
        sin_t, cos_t = _sincos(angle[t])
        cos_out[t] = cos_t
        sin_out[t] = sin_t
        far += 0 if abs(angle[t]) <= _REDUCED else 1
    if far:
        for t in range(angle.shape[0]):
            if not abs(angle[t]) <= _REDUCED:
                cos_out[t] = math.cos(angle[t])
                sin_out[t] = math.sin(angle[t])


@njit(**_OPTIONS)
def _trig(w, slot, pitch, nc):
    """cos and sin of roll and yaw (and of pitch if ``pitch``) into the trig slots; returns
    whether a state was not finite or a roll at +/-90 deg (to 1e-9), which the reference refuses.
    (Through views of the slots: their indices are then known to be positive, which lets the
    compiler vectorise the loop.)"""
    n = slot[1] - slot[0]
    for a in (0, 1, 2):
        if a == 1 and not pitch:
            continue
        x, c, s = (slot[0] + a) * STRIDE, (slot[2] + 2 * a) * STRIDE, (slot[2] + 2 * a + 1) * STRIDE
        _sincos_into(w[x:x + nc], w[c:c + nc], w[s:s + nc])
    total, roll_cos = w[slot[13] * STRIDE:slot[13] * STRIDE + nc], w[slot[2] * STRIDE:slot[2] * STRIDE + nc]
    total[:] = 0.0
    for i in range(n):
        state = w[(slot[0] + i) * STRIDE:(slot[0] + i) * STRIDE + nc]
        for t in range(nc):
            total[t] += state[t]
    bad = 0
    for t in range(nc):
        bad += 0 if abs(total[t]) < math.inf and abs(roll_cos[t]) >= 1e-9 else 1
    return bad > 0


@njit(**_OPTIONS)
def _fetch(z, m, per, k0, count, t0, nc, zb):
    """The measurements of steps k0 ... k0 + count - 1 into ``zb`` (slot kk * m + r, trial t):
    ``z`` is the flat (trials, steps, m) array, ``per`` = steps * m its trial stride; each
    trial's rows of the block are read at once (together in memory), trial after trial."""
    for t in range(nc):
        row = (t0 + t) * per + k0 * m
        for j in range(count * m):
            zb[j * CHUNK + t] = z[row + j]


@njit(**_OPTIONS)
def _block_measurements(w, slot, zb, kk, m, nc):
    """Measurements of step kk of the block in ``zb`` into their slots; a row with NaN is a gap
    (skip = 1, z = 0). (Through views, so that the loops over the trials vectorise.)"""
    gap = w[slot[4] * STRIDE:slot[4] * STRIDE + nc]
    gap[:] = 0.0
    for r in range(m):
        src = zb[(kk * m + r) * CHUNK:(kk * m + r) * CHUNK + nc]
        for t in range(nc):
            gap[t] = 1.0 if math.isnan(src[t]) else gap[t]
    for r in range(m):
        src = zb[(kk * m + r) * CHUNK:(kk * m + r) * CHUNK + nc]
        dst = w[(slot[3] + r) * STRIDE:(slot[3] + r) * STRIDE + nc]
        for t in range(nc):
            dst[t] = 0.0 if gap[t] != 0.0 else src[t]


@njit(**_OPTIONS)
def _roll_sides(w, slot, roll, side, cross, t0, nc, count):
    """Count the roll estimates crossing +/-90 deg (cos changes sign) since the last call; the
    cosine of roll is read from the trig slots, where :func:`_trig` has just put it."""
    for t in range(nc):
        c = w[slot[2] * STRIDE + t] if roll == 0 else math.cos(w[(slot[0] + roll) * STRIDE + t])
        now = c > 0.0
        if count and now != side[t]:
            cross[t0 + t] += 1
        side[t] = now


#: Values of one vector store of the history (32 bytes); the history's rows start on multiples
#: of it (``_kernels.run_ekf`` pads them to 8 trials, in blocks ``_kernels._history_block``
#: starts on 64 bytes), and so does every chunk (CHUNK is a multiple of it).
LANES = 4


def _vector_store(gapped: bool):
    """Codegen of dst[i:i + LANES] = src[a:a + LANES] as one aligned non-temporal store, with NaN
    where src[g + j] != 0 (a gap) if ``gapped``. Non-temporal: past the caches, so that a line
    of the history is not first read from memory (it is written once, and is far larger than
    the caches). One double marked so compiles to a plain store on x86 (MOVNTI takes an integer
    register, and only AMD's SSE4a has MOVNTSD), which is why the store is a vector, and aligned:
    a misaligned one would fault."""
    def codegen(context, builder, signature, args):
        vector = ir.VectorType(ir.DoubleType(), LANES)
        dst = context.make_array(signature.args[0])(context, builder, value=args[0]).data
        src = context.make_array(signature.args[2])(context, builder, value=args[2]).data

        def load(index):
            return builder.load(builder.bitcast(builder.gep(src, [index], inbounds=True), vector.as_pointer()), align=8)
        value = load(args[3])
        if gapped:
            nan = ir.Constant(vector, [float("nan")] * LANES)
            gap = builder.fcmp_unordered("!=", load(args[4]), ir.Constant(vector, [0.0] * LANES))
            value = builder.select(gap, nan, value)
        target = builder.bitcast(builder.gep(dst, [args[1]], inbounds=True), vector.as_pointer())
        store = builder.store(value, target, align=8 * LANES)
        store.set_metadata("nontemporal", builder.module.add_metadata([ir.Constant(ir.IntType(32), 1)]))
        return context.get_dummy_value()
    return codegen


def _doubles(*arrays) -> bool:
    """Whether the numba types are all 1-d C-contiguous float64 arrays."""
    return all(isinstance(a, types.Array) and a.ndim == 1 and a.layout == "C" and a.dtype == types.float64
               for a in arrays)


@intrinsic
def _stream(typingctx, dst, index, src, at):
    """dst[index:index + LANES] = src[at:at + LANES], stored past the caches (dst[index] on a
    32-byte boundary). Only for contiguous float64 arrays: the store ignores strides."""
    if not _doubles(dst, src):
        return None
    return types.none(dst, index, src, at), _vector_store(False)


@intrinsic
def _stream_gapped(typingctx, dst, index, src, at, gap):
    """As :func:`_stream`, with NaN where src[gap + j] != 0."""
    if not _doubles(dst, src):
        return None
    return types.none(dst, index, src, at, gap), _vector_store(True)


@intrinsic
def _fence(typingctx):
    """Order the non-temporal stores before whatever follows (they are weakly ordered): x86's
    SFENCE, which both vendors document for this, and elsewhere LLVM's sequentially consistent
    fence (on x86 that would be a locked instruction, which Intel documents as a fence of
    non-temporal stores and AMD does not)."""
    def codegen(context, builder, signature, args):
        if _llvm.get_process_triple().startswith(("x86_64", "i386", "i686")):
            sfence = builder.module.declare_intrinsic("llvm.x86.sse.sfence", fnty=ir.FunctionType(ir.VoidType(), []))
            builder.call(sfence, [])
        else:
            builder.fence("seq_cst")
        return context.get_dummy_value()
    return types.none(), codegen


@njit(**_OPTIONS)
def _write(w, slot, n, m, N, row_stride, nc, t0, k, xs, pd, ys, nis, updated):
    """The state after step k (x, diag P) and, for k >= 1, its innovation and NIS (NaN on a
    gap) and whether it was updated, into the flat histories laid out trials innermost,
    (steps + 1, n, rows), (steps, m, rows) and (steps, rows), ``row_stride`` = rows >= trials
    a multiple of LANES (the padding is not part of the views returned; ``updated`` is
    (steps, trials)): each slot's values for the chunk are consecutive there, so the writes are
    whole cache lines, LANES values per store, rounded up into the padding (a chunk's last store
    reads no further than CHUNK values into its slot: CHUNK is a multiple of LANES)."""
    for i in range(n + n):
        at = slot[0] + i if i < n else slot[1] + (i - n) * n - (i - n) * (i - n - 1) // 2
        out = xs if i < n else pd
        row = (k * n + (i if i < n else i - n)) * row_stride + t0
        for t in range(0, nc, LANES):
            _stream(out, row + t, w, at * STRIDE + t)
    if k == 0:
        return
    gap = slot[4] * STRIDE
    done = updated[(k - 1) * N + t0:(k - 1) * N + t0 + nc]
    for t in range(nc):
        done[t] = w[gap + t] == 0.0
    for r in range(m + 1):
        at = slot[5] + r if r < m else slot[6]
        row = ((k - 1) * m + r) * row_stride + t0 if r < m else (k - 1) * row_stride + t0
        out = ys if r < m else nis
        for t in range(0, nc, LANES):
            _stream_gapped(out, row + t, w, at * STRIDE + t, gap + t)


@njit(**_OPTIONS)
def _final(w, slot, n, m, t0, nc, x, P, y, S, nis):
    """The filter's state after the run: x, P, and the last update's y, S, NIS."""
    for t in range(nc):
        g = t0 + t
        gap = w[slot[4] * STRIDE + t] != 0.0
        for i in range(n):
            x[g, i] = w[(slot[0] + i) * STRIDE + t]
            for j in range(n):
                P[g, i, j] = w[(slot[1] + _packed(i, j, n)) * STRIDE + t]
        for r in range(m):
            y[g, r] = np.nan if gap else w[(slot[5] + r) * STRIDE + t]
            for s in range(m):
                S[g, r, s] = w[(slot[7] + _packed(r, s, m)) * STRIDE + t]
        nis[g] = np.nan if gap else w[slot[6] * STRIDE + t]


#: The workspace blocks whose first slot the drivers are given, in this order.
SLOTS = ("x", "P", "trig", "z", "skip", "y", "nis", "S", "truth", "nees", "bu", "xp", "Pp", "scratch")


@njit(**_OPTIONS)
def run_ekf(kernel, slot, size, with_field, steps, x0, P0, z, fields, prm_array, truth, roll, row_stride, xs, pd, ys,
            nis, updated, nees, cross, x_end, P_end, y_end, S_end, nis_end):
    """Run the EKF of ``kernel`` over every trial (see ``magcal_lite._kernels.run_ekf``);
    returns True if the run met a state the reference refuses (the results are then void).
    ``z`` and ``truth`` are flat views of their C-ordered (trials, steps, ...) arrays; ``xs``,
    ``pd``, ``ys`` and ``nis`` of the histories laid out trials innermost, ``row_stride`` values
    a row, starting on 32-byte boundaries (see :func:`_write`)."""
    N, n = x0.shape
    m = y_end.shape[1]
    if (CHUNK % LANES or row_stride % LANES or row_stride < N or xs.size != (steps + 1) * n * row_stride or pd.size != xs.size
            or ys.size != steps * m * row_stride or nis.size != steps * row_stride):
        raise ValueError("the histories must be (steps + 1, n, rows), (steps, m, rows) and (steps, rows) with "
                         "rows >= trials a multiple of 4 (and CHUNK a multiple of 4)")
    if (xs.ctypes.data | pd.ctypes.data | ys.ctypes.data | nis.ctypes.data) % (8 * LANES):
        raise ValueError("the histories must start on 32-byte boundaries")
    w = np.zeros(size * STRIDE)
    zb = np.empty(BLOCK * m * CHUNK)
    side = np.zeros(CHUNK, dtype=np.bool_)
    with_truth = truth.size > 0
    prm = _parameters(prm_array, kernel)
    bad = False
    for t0 in range(0, N, CHUNK):
        nc = min(CHUNK, N - t0)
        _load(w, slot, x0, P0, t0, nc)
        _write(w, slot, n, m, N, row_stride, nc, t0, 0, xs, pd, ys, nis, updated)
        for k in range(steps + 1):
            if with_truth:
                for i in range(n):
                    for t in range(nc):
                        w[(slot[8] + i) * STRIDE + t] = truth[((t0 + t) * (steps + 1) + k) * n + i]
                for t in range(nc):
                    _nees(w, t, kernel)
                for t in range(nc):
                    nees[t0 + t, k] = w[slot[9] * STRIDE + t]
            bad = _trig(w, slot, False, nc) or bad
            if roll >= 0:
                _roll_sides(w, slot, roll, side, cross, t0, nc, k > 0)
            if k == steps:
                break
            kk = k % BLOCK
            if kk == 0:
                _fetch(z, m, steps * m, k, min(BLOCK, steps - k), t0, nc, zb)
            _block_measurements(w, slot, zb, kk, m, nc)
            field = (fields[k + 1, 0], fields[k + 1, 1], fields[k + 1, 2])
            for t in range(nc):
                _step(w, t, prm, field, kernel)
            if with_field:
                bad = _trig(w, slot, True, nc) or bad
            for t in range(nc):
                _update(w, t, prm, field, kernel)
            _write(w, slot, n, m, N, row_stride, nc, t0, k + 1, xs, pd, ys, nis, updated)
        _final(w, slot, n, m, t0, nc, x_end, P_end, y_end, S_end, nis_end)
    _fence()
    return bad
