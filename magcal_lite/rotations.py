r"""Rotations: the elementary frame rotations, the direction cosine matrices built from them, their partials.

Defined in the chapter "Satellite attitude and the extended Kalman filter" (``book/ekf.md``, the
three forms of eq. 5.2) and used from the chapter "Least squares, the bias estimate and its limit"
(``book/least_squares.md``, the 3-2-1 matrix and the field's sensitivity to the angles).

The conventions, written once for the whole package:

* A frame rotation :math:`R_a(\alpha)` gives a vector's components in a frame turned by
  :math:`\alpha` about axis ``a`` (1, 2, 3 = x, y, z); for instance
  :math:`R_3(\alpha) = [[\cos\alpha, \sin\alpha, 0], [-\sin\alpha, \cos\alpha, 0], [0, 0, 1]]`.
* A direction cosine matrix (DCM) :math:`A` maps reference-frame (orbit-frame) components to
  body-frame components, ``body = A @ reference``; it is the product of three frame rotations,
  applied last first (:data:`DCM_FORMS`).
* The angles are roll, pitch and yaw, ``(roll_rad, pitch_rad, yaw_rad)``, the
  :math:`(\phi, \theta, \psi)` of the attitude state of eq. 5.1, in rad; they broadcast together,
  and every result carries their broadcast shape in front.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite._validation import as_float_array, as_vectors, check_choice

__all__ = [
    "DCM_FORMS",
    "rotation",
    "skew",
    "dcm",
    "dcm_partials",
    "euler_321_dcm",
    "field_attitude_jacobian",
]

#: Direction cosine matrices orbit -> body: the product of elementary frame rotations, last first,
#: as (axis, index of the angle in (roll, pitch, yaw)) pairs. "printed" is the thesis's matrix
#: (eq. 5.2), R1(psi) R2(theta) R3(phi); "213" is the sequence whose kinematics eq. 5.1 is,
#: R3(psi) R1(phi) R2(theta); "321" the aerospace sequence R1(phi) R2(theta) R3(psi).
DCM_FORMS: dict[str, tuple[tuple[int, int], ...]] = {
    "printed": ((1, 2), (2, 1), (3, 0)),
    "213": ((3, 2), (1, 0), (2, 1)),
    "321": ((1, 0), (2, 1), (3, 2)),
}


def _rotation_rows(axis: int, c: Any, s: Any, one: Any, zero: Any) -> list[list[Any]]:
    """The rows of R_axis from its cosine and sine: one layout for NumPy arrays and torch tensors."""
    return {1: [[one, zero, zero], [zero, c, s], [zero, -s, c]],
            2: [[c, zero, -s], [zero, one, zero], [s, zero, c]],
            3: [[c, s, zero], [-s, c, zero], [zero, zero, one]]}[axis]


def rotation(axis: int, angle_rad: ArrayLike) -> NDArray[np.float64]:
    """The elementary frame rotation R_axis(angle): components in a frame turned by ``angle_rad``.

    Parameters
    ----------
    axis : {1, 2, 3}
        The axis turned about (x, y, z).
    angle_rad : array_like
        Angle, rad; any shape.

    Returns
    -------
    numpy.ndarray, shape ``np.shape(angle_rad) + (3, 3)``
        For example R3(a) = [[cos a, sin a, 0], [-sin a, cos a, 0], [0, 0, 1]].
    """
    if isinstance(axis, bool) or not isinstance(axis, (int, np.integer)) or axis not in (1, 2, 3):
        raise ValueError(f"axis must be the integer 1, 2 or 3 (x, y, z); got {axis!r}")
    return _rotation(axis, as_float_array(angle_rad, "angle_rad"))


def _rotation(axis: int, a: NDArray[np.float64]) -> NDArray[np.float64]:
    """``rotation`` without the input checks (for callers that have made them)."""
    c, s = np.cos(a), np.sin(a)
    rows = _rotation_rows(axis, c, s, np.ones_like(c), np.zeros_like(c))
    return np.stack([np.stack(row, -1) for row in rows], -2)


def skew(v: ArrayLike) -> NDArray[np.float64]:
    """The cross-product matrix [v x] of vectors ``v`` (..., 3), shape (..., 3, 3): ``skew(v) @ w = v x w``."""
    v = as_vectors(v, "v")
    z = np.zeros_like(v[..., 0])
    return np.stack([np.stack([z, -v[..., 2], v[..., 1]], -1),
                     np.stack([v[..., 2], z, -v[..., 0]], -1),
                     np.stack([-v[..., 1], v[..., 0], z], -1)], -2)


def _angles(roll_rad: ArrayLike, pitch_rad: ArrayLike, yaw_rad: ArrayLike) -> tuple[NDArray[np.float64], ...]:
    """Checked roll, pitch and yaw (rad), broadcast together."""
    names = ("roll_rad", "pitch_rad", "yaw_rad")
    arrs = [as_float_array(v, n) for v, n in zip((roll_rad, pitch_rad, yaw_rad), names)]
    try:
        return tuple(np.broadcast_arrays(*arrs))
    except ValueError:
        shapes = ", ".join(f"{n} {a.shape}" for n, a in zip(names, arrs))
        raise ValueError(f"the angles must broadcast together; got {shapes}") from None


def dcm(
    roll_rad: ArrayLike,
    pitch_rad: ArrayLike,
    yaw_rad: ArrayLike,
    form: str = "printed",
) -> NDArray[np.float64]:
    """The direction cosine matrix A from the orbit frame to the body frame (eq.
    5.2).

    Parameters
    ----------
    roll_rad, pitch_rad, yaw_rad : array_like
        Roll phi, pitch theta and yaw psi, rad; broadcast together.
    form : {"printed", "213", "321"}
        Which matrix: see :data:`~magcal_lite.rotations.DCM_FORMS`. ``"printed"`` is
        the thesis's [[c(th)c(ph), c(th)s(ph), -s(th)], [s(ps)s(th)c(ph) -
        c(ps)s(ph), ...], ...].

    Returns
    -------
    numpy.ndarray, shape ``(..., 3, 3)``
        Body components = A @ orbit components.
    """
    check_choice(form, "form", DCM_FORMS)
    return _dcm(_angles(roll_rad, pitch_rad, yaw_rad), form)


def _dcm(angles: Sequence[Any], form: str,
         rotate: Callable[[int, Any], Any] | None = None) -> Any:
    """``dcm`` from checked, broadcast angles (roll, pitch, yaw): the product of the
    rotations of ``DCM_FORMS[form]``, left to right, each ``rotate(axis, angle)``
    (NumPy's by default; the torch twin of the attitude model passes its own)."""
    rotate = _rotation if rotate is None else rotate
    out = None
    for axis, index in DCM_FORMS[form]:
        r = rotate(axis, angles[index])
        out = r if out is None else out @ r
    return out


def euler_321_dcm(
    roll_rad: ArrayLike, pitch_rad: ArrayLike, yaw_rad: ArrayLike
) -> NDArray[np.float64]:
    r"""Direction cosine matrix of a 3-2-1 (yaw, pitch, roll) rotation, reference to
    body frame.

    ``A = R1(roll) R2(pitch) R3(yaw)`` with the frame rotations ``R1(a) = [[1, 0, 0],
    [0, c, s], [0, -s, c]]`` and likewise about y and z
    (:func:`~magcal_lite.rotations.rotation`). A vector with components ``M`` in the
    reference (orbit) frame has components ``A @ M`` in the body frame. This is the
    usual aerospace sequence, ``dcm(..., form="321")``; the thesis prints the same
    matrix with the letters phi and psi exchanged (``form="printed"``). Angles
    broadcast; the result has shape ``broadcast_shape + (3, 3)``.
    """
    return dcm(roll_rad, pitch_rad, yaw_rad, form="321")


def dcm_partials(roll_rad: ArrayLike, pitch_rad: ArrayLike, yaw_rad: ArrayLike,
                 form: str = "printed") -> NDArray[np.float64]:
    """The derivatives of :func:`~magcal_lite.rotations.dcm` by (roll, pitch, yaw), shape (..., 3, 3, 3).

    Index ``[..., k, :, :]`` is dA/d(angle k), per rad. Uses dR_a/d alpha = -[e_a x] R_a(alpha).
    """
    check_choice(form, "form", DCM_FORMS)
    return _dcm_partials(_angles(roll_rad, pitch_rad, yaw_rad), form)


def _dcm_partials(angles: Sequence[NDArray[np.float64]], form: str) -> NDArray[np.float64]:
    """``dcm_partials`` from checked, broadcast angles: A = R1 R2 R3, dA/d(angle of Ri) = R1..C_i Ri..R3."""
    (a1, i1), (a2, i2), (a3, i3) = DCM_FORMS[form]
    r1, r2, r3 = _rotation(a1, angles[i1]), _rotation(a2, angles[i2]), _rotation(a3, angles[i3])
    d1, d2, d3 = (-skew(np.eye(3)[a - 1]) for a in (a1, a2, a3))    # dR_a/d alpha at alpha = 0
    out = np.zeros(np.shape(angles[0]) + (3, 3, 3))
    out[..., i1, :, :] += d1 @ (r1 @ (r2 @ r3))
    out[..., i2, :, :] += r1 @ (d2 @ (r2 @ r3))
    out[..., i3, :, :] += (r1 @ r2) @ (d3 @ r3)
    return out


def field_attitude_jacobian(reference: ArrayLike, roll_rad: ArrayLike, pitch_rad: ArrayLike,
                            yaw_rad: ArrayLike, form: str = "321") -> NDArray[np.float64]:
    r"""Sensitivity of the body-frame field ``A M`` to the three angles, shape (..., 3, 3).

    Column j is :math:`\partial (A\mathbf M)/\partial\alpha_j`, from
    :func:`~magcal_lite.rotations.dcm_partials`; for the 3-2-1 matrix of
    :func:`~magcal_lite.rotations.euler_321_dcm` (the default) it equals
    :math:`(A\mathbf M)\times\mathbf g_j` with :math:`\mathbf g_1 = \mathbf e_1`,
    :math:`\mathbf g_2 = R_1\mathbf e_2`, :math:`\mathbf g_3 = R_1 R_2\mathbf e_3`, the body-frame
    axes of the three rotations. ``reference`` (..., 3) is M in the orbit frame; the angles
    broadcast against its leading axes. Units: field unit per rad.
    """
    M = as_vectors(reference, "reference")
    check_choice(form, "form", DCM_FORMS)
    angles = _angles(roll_rad, pitch_rad, yaw_rad)
    try:
        np.broadcast_shapes(angles[0].shape, M.shape[:-1])
    except ValueError:
        raise ValueError(f"the angles (shape {angles[0].shape}) must broadcast against the leading"
                         f" axes of reference (shape {M.shape}, leading {M.shape[:-1]})") from None
    return np.einsum("...jil,...l->...ij", _dcm_partials(angles, form), M)
