"""Compiled kernels of the estimation harness (numba): the body-frame field A(angles) M of the
simulation, and eq. 5.4's mean residual, in one pass per trial.

Used through ``magcal_lite._kernels.body_field``; the NumPy code of
:func:`magcal_lite.estimation.rotate_field` and :func:`magcal_lite.estimation.ls_bias` is the
reference they equal to rounding (tested to 1e-12).
"""

from __future__ import annotations

import numpy as np
from numba import njit

# numba's cache of the kernels below follows this file only: after an edit of _sincos_into (in
# _kernels_numba.py) delete __pycache__/_kernels_field.* so that they are compiled again.
from magcal_lite._kernels_numba import _OPTIONS, _sincos_into


@njit(inline="always", **_OPTIONS)
def _turn(v0, v1, v2, axis, c, s):
    """R_axis v for the frame rotation of cosine c and sine s (``rotations.rotation``)."""
    if axis == 1:
        return v0, c * v1 + s * v2, c * v2 - s * v1
    if axis == 2:
        return c * v0 - s * v2, v1, c * v2 + s * v0
    return c * v0 + s * v1, c * v1 - s * v0, v2


@njit(**_OPTIONS)
def _field_trig(angles, n, seq, ang, cs, sn):
    """Cosines and sines of trial n's angles, rotation by rotation, into cs and sn (3, K)."""
    K = ang.shape[0]
    for r in range(3):
        index = seq[r, 1]
        for k in range(K):
            ang[k] = angles[n, k, index]
        _sincos_into(ang, cs[r], sn[r])


@njit(inline="always", **_OPTIONS)
def _body(M, k, seq, cs, sn):
    """A M[k] with the k-th cosines and sines of the three rotations ``seq``, last first."""
    v0, v1, v2 = M[k, 0], M[k, 1], M[k, 2]
    for r in range(2, -1, -1):
        v0, v1, v2 = _turn(v0, v1, v2, seq[r, 0], cs[r, k], sn[r, k])
    return v0, v1, v2


@njit(**_OPTIONS)
def body_field(angles, M, seq, out):
    """A(angles[n, k]) M[k] into ``out`` (N, K, 3), for angles (N, K, 3) and M (K, 3); A is the
    product of the rotations ``seq`` ((axis, angle index) rows, left to right)."""
    N, K = angles.shape[0], angles.shape[1]
    ang, cs, sn = np.empty(K), np.empty((3, K)), np.empty((3, K))
    for n in range(N):
        _field_trig(angles, n, seq, ang, cs, sn)
        for k in range(K):
            out[n, k, 0], out[n, k, 1], out[n, k, 2] = _body(M, k, seq, cs, sn)


@njit(**_OPTIONS)
def mean_residual(angles, M, seq, mag, out):
    """Eq. 5.4: the mean over k of mag[n, k] - A(angles[n, k]) M[k] into ``out`` (N, 3)."""
    N, K = angles.shape[0], angles.shape[1]
    ang, cs, sn = np.empty(K), np.empty((3, K)), np.empty((3, K))
    for n in range(N):
        _field_trig(angles, n, seq, ang, cs, sn)
        s0 = s1 = s2 = 0.0
        for k in range(K):
            v0, v1, v2 = _body(M, k, seq, cs, sn)
            s0 += mag[n, k, 0] - v0
            s1 += mag[n, k, 1] - v1
            s2 += mag[n, k, 2] - v2
        out[n, 0], out[n, 1], out[n, 2] = s0 / K, s1 / K, s2 / K
