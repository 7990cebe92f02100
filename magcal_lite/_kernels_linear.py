"""The compiled kernels of ``kalman.run_filter_batch`` (numba; imported only when numba is).
Used through ``magcal_lite._kernels``.

When the trials share P0 and their gaps (:func:`run_linear_shared`), the covariance recursion
never looks at the measurements, so P, S and K are computed once per step, as in the NumPy path;
the states of all trials are then updated in loops over the trials, which numba vectorises.
Otherwise every trial has its own covariance (:func:`run_linear`), and the model's written-out
steps run in the chunked workspace of ``magcal_lite._kernels_numba``. Cached on disk as the
drivers there are.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from magcal_lite._kernels_numba import _OPTIONS, CHUNK, STRIDE, _load, _packed, _parameters, _step, _update

# numba's cache of run_linear follows this file only; an edit of the helpers it calls (in
# _kernels_numba.py) changes the type of its kernel argument, which compiles it again.


@njit(**_OPTIONS)
def _ldl(S, L, d):
    """S = L diag(d) L^T for a symmetric positive definite S (m, m); L unit lower triangular."""
    m = S.shape[0]
    for j in range(m):
        v = S[j, j]
        for k in range(j):
            v -= L[j, k] * L[j, k] * d[k]
        d[j] = v
        L[j, j] = 1.0
        for i in range(j + 1, m):
            v = S[i, j]
            for k in range(j):
                v -= L[i, k] * L[j, k] * d[k]
            L[i, j] = v / d[j]


@njit(**_OPTIONS)
def _ldl_solve(L, d, b):
    """b <- S^-1 b with S = L diag(d) L^T (from :func:`_ldl`)."""
    m = b.shape[0]
    for i in range(m):
        for k in range(i):
            b[i] -= L[i, k] * b[k]
    for i in range(m):
        b[i] /= d[i]
    for i in range(m - 1, -1, -1):
        for k in range(i + 1, m):
            b[i] -= L[k, i] * b[k]


@njit(**_OPTIONS)
def _symmetric(A):
    n = A.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            v = 0.5 * (A[i, j] + A[j, i])
            A[i, j] = v
            A[j, i] = v


@njit(**_OPTIONS)
def _product(A, B, out, transpose_b, plus):
    """out = A B (or A B^T with ``transpose_b``), plus ``plus`` when it is not empty: the small
    products written as loops, which numba compiles in a fraction of the time of ``@``."""
    rows, inner = A.shape
    cols = out.shape[1]
    for i in range(rows):
        for j in range(cols):
            v = plus[i, j] if plus.shape[0] > 0 else 0.0
            for k in range(inner):
                v += A[i, k] * (B[j, k] if transpose_b else B[k, j])
            out[i, j] = v


@njit(**_OPTIONS)
def run_linear_shared(F, H, Q, R, x0, P0, z, bu, skip, xs, xps, ys, nis, Ps, Pps, Ss):
    """Run a linear filter whose trials share P0 and their gaps: P, S and K once per step, the
    states of all trials in loops over the trials (``kalman.run_filter_batch``'s shared case).
    ``z`` is (trials, steps, m), ``bu`` (trials, steps, n) or empty; the outputs are time-major,
    (steps, trials, ...), as in the NumPy path."""
    trials, steps, m = z.shape
    n = x0.shape[1]
    x = np.ascontiguousarray(x0.T)
    xm, y, v = np.empty((n, trials)), np.empty((m, trials)), np.empty((m, trials))
    P = P0.copy()
    L, d, K, Sinv, col = np.zeros((m, m)), np.zeros(m), np.zeros((n, m)), np.zeros((m, m)), np.zeros(m)
    FP, Pm, HP, S = np.empty((n, n)), np.empty((n, n)), np.empty((m, n)), np.empty((m, m))
    A, AP, KR, KRK = np.empty((n, n)), np.empty((n, n)), np.empty((n, m)), np.empty((n, n))
    none = np.empty((0, 0))
    for k in range(steps):
        _product(F, P, FP, False, none)
        _product(FP, F, Pm, True, Q)                     # F P F^T + Q
        _symmetric(Pm)
        _product(H, Pm, HP, False, none)
        _product(HP, H, S, True, R)                      # H P- H^T + R
        Pps[k], Ss[k] = Pm, S
        if skip[k]:
            P[:, :] = Pm
        else:
            _ldl(S, L, d)
            for j in range(n):                           # K^T = S^-1 H P-, column by column
                col[:] = HP[:, j]
                _ldl_solve(L, d, col)
                K[j, :] = col
            for j in range(m):
                col[:] = 0.0
                col[j] = 1.0
                _ldl_solve(L, d, col)
                Sinv[:, j] = col
            _product(K, H, A, False, none)
            for i in range(n):
                for j in range(n):
                    A[i, j] = (1.0 if i == j else 0.0) - A[i, j]     # I - K H
            _product(K, R, KR, False, none)
            _product(KR, K, KRK, True, none)
            _product(A, Pm, AP, False, none)
            _product(AP, A, P, True, KRK)                 # (I - K H) P- (I - K H)^T + K R K^T
            _symmetric(P)
        Ps[k] = P
        for i in range(n):
            for t in range(trials):
                xm[i, t] = bu[t, k, i] if bu.shape[0] > 0 else 0.0
            for j in range(n):
                f = F[i, j]
                if f != 0.0:
                    for t in range(trials):
                        xm[i, t] += f * x[j, t]
            for t in range(trials):
                xps[k, t, i] = xm[i, t]
        if not skip[k]:
            for r in range(m):
                for t in range(trials):
                    y[r, t] = z[t, k, r]
                for j in range(n):
                    h = H[r, j]
                    if h != 0.0:
                        for t in range(trials):
                            y[r, t] -= h * xm[j, t]
            for r in range(m):
                for t in range(trials):
                    v[r, t] = 0.0
                for q in range(m):
                    c = Sinv[r, q]
                    for t in range(trials):
                        v[r, t] += c * y[q, t]
            for t in range(trials):
                nis[k, t] = 0.0
            for r in range(m):
                for t in range(trials):
                    nis[k, t] += y[r, t] * v[r, t]
                    ys[k, t, r] = y[r, t]
            for i in range(n):
                for r in range(m):
                    c = K[i, r]
                    for t in range(trials):
                        xm[i, t] += c * y[r, t]
        for i in range(n):
            for t in range(trials):
                x[i, t] = xm[i, t]
                xs[k, t, i] = xm[i, t]


@njit(**_OPTIONS)
def _measurements(w, slot, z, m, per, k, t0, nc):
    """Measurements of step k into their slots; a row with NaN is a gap (skip = 1, z = 0).
    ``z`` is the flat (trials, steps, m) array, ``per`` = steps * m its trial stride; each
    trial's row is read at once (one page), trial after trial."""
    gap = slot[4] * STRIDE
    for t in range(nc):
        row = (t0 + t) * per + k * m
        skip = False
        for r in range(m):
            skip = skip or math.isnan(z[row + r])
        w[gap + t] = 1.0 if skip else 0.0
        for r in range(m):
            w[(slot[3] + r) * STRIDE + t] = 0.0 if skip else z[row + r]


@njit(**_OPTIONS)
def _unpack(w, block, n, t, out):
    """The symmetric matrix of a packed workspace block, for trial t, into ``out`` (n, n)."""
    for i in range(n):
        for j in range(n):
            out[i, j] = w[(block + _packed(i, j, n)) * STRIDE + t]


@njit(**_OPTIONS)
def run_linear(kernel, slot, size, x0, P0, z, bu, prm_array, xs, Ps, xps, Pps, ys, Ss, nis):
    """Run the linear filter of ``kernel``, every trial with its own covariance
    (``kalman.run_filter_batch`` when the trials' P0 or gaps differ); ``z`` is flat."""
    N, n = x0.shape
    steps, m = xs.shape[1], ys.shape[2]
    w = np.zeros(size * STRIDE)
    prm = _parameters(prm_array, kernel)
    field = (0.0, 0.0, 0.0)
    for t0 in range(0, N, CHUNK):
        nc = min(CHUNK, N - t0)
        _load(w, slot, x0, P0, t0, nc)
        for k in range(steps):
            _measurements(w, slot, z, m, steps * m, k, t0, nc)
            for t in range(nc):
                for i in range(n):
                    w[(slot[10] + i) * STRIDE + t] = bu[t0 + t, k, i] if bu.shape[0] > 0 else 0.0
            for t in range(nc):
                _step(w, t, prm, field, kernel)
            for t in range(nc):
                _update(w, t, prm, field, kernel)
            for t in range(nc):
                g = t0 + t
                gap = w[slot[4] * STRIDE + t] != 0.0
                for i in range(n):
                    xs[g, k, i] = w[(slot[0] + i) * STRIDE + t]
                    xps[g, k, i] = w[(slot[11] + i) * STRIDE + t]
                _unpack(w, slot[1], n, t, Ps[g, k])
                _unpack(w, slot[12], n, t, Pps[g, k])
                _unpack(w, slot[7], m, t, Ss[g, k])
                for r in range(m):
                    ys[g, k, r] = np.nan if gap else w[(slot[5] + r) * STRIDE + t]
                nis[g, k] = np.nan if gap else w[slot[6] * STRIDE + t]
