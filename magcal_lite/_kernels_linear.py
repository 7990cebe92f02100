"""The compiled kernel of ``kalman.run_filter_batch`` when the trials share P0 and their gaps
(numba; imported only when numba is). Used through ``magcal_lite._kernels``.

The covariance recursion never looks at the measurements, so P, S and K are computed once per
step, as in the NumPy path; the states of all trials are then updated in loops over the trials,
which numba vectorises. Cached on disk as the drivers of ``magcal_lite._kernels_numba`` are.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from magcal_lite._kernels_numba import _OPTIONS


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
