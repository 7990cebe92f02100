r"""Heading from a three-axis magnetometer: tilt compensation, the heading angle, the 2-D errors.

Defined in the chapter "The Earth's field along the orbit, and heading" (``book/field_heading.md``).

Vehicle axes as in the thesis's Fig. 2.4: x forward, y to the right, z down; roll phi about x,
pitch theta about y. The heading alpha is measured from magnetic north to the horizontal x axis,
clockwise seen from above, in [0, 360) deg.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite._validation import as_float_array, as_vectors

__all__ = [
    "tilt_compensate",
    "heading_deg",
    "heading_quadrant_table_deg",
    "horizontal_field",
    "apply_horizontal_errors",
    "remove_horizontal_errors",
    "heading_error_deg",
]


def _same_shape(a: ArrayLike, b: ArrayLike, name_a: str, name_b: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    x, y = as_float_array(a, name_a), as_float_array(b, name_b)
    try:
        return tuple(np.broadcast_arrays(x, y))  # type: ignore[return-value]
    except ValueError:
        raise ValueError(f"{name_a} {x.shape} and {name_b} {y.shape} must broadcast together") from None


def tilt_compensate(
    field: ArrayLike, roll_deg: ArrayLike, pitch_deg: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    r"""Project a body-frame field onto the horizontal plane, thesis eq. 2.2.

    .. math::

        M_{xH} = M_x\cos\theta + M_y\sin\theta\sin\phi
                 + M_z\cos\phi\sin\theta, \qquad
        M_{yH} = M_y\cos\phi - M_z\sin\phi

    Parameters
    ----------
    field : array_like, shape (..., 3)
        Field in vehicle axes (x forward, y right, z down), any unit.
    roll_deg, pitch_deg : array_like
        Roll phi and pitch theta, deg, broadcastable against ``field[..., 0]``.

    Returns
    -------
    (mxh, myh) : tuple of numpy.ndarray
        Horizontal components, in the unit of ``field``.
    """
    m = as_vectors(field, "field")
    phi, theta = _same_shape(roll_deg, pitch_deg, "roll_deg", "pitch_deg")
    phi, theta = np.radians(phi), np.radians(theta)
    try:
        np.broadcast_shapes(m.shape[:-1], phi.shape)
    except ValueError:
        raise ValueError(
            f"roll_deg/pitch_deg {phi.shape} must broadcast against field "
            f"{m.shape[:-1]}"
        ) from None
    mx, my, mz = m[..., 0], m[..., 1], m[..., 2]
    mxh = (
        mx * np.cos(theta)
        + my * np.sin(theta) * np.sin(phi)
        + mz * np.cos(phi) * np.sin(theta)
    )
    myh = my * np.cos(phi) - mz * np.sin(phi)
    return mxh, myh


def heading_deg(mxh: ArrayLike, myh: ArrayLike) -> NDArray[np.float64]:
    """Magnetic heading in [0, 360) deg: alpha = atan2(-M_yH, M_xH), equal to thesis eq. 2.3.

    Raises
    ------
    ValueError
        Where the horizontal field is zero (heading undefined), or on non-finite input.
    """
    x, y = _same_shape(mxh, myh, "mxh", "myh")
    if np.any((x == 0) & (y == 0)):
        raise ValueError("heading is undefined where mxh == myh == 0 (no horizontal field)")
    alpha = np.degrees(np.arctan2(-y, x)) % 360.0
    return np.where(alpha >= 360.0, 0.0, alpha)  # -tiny % 360 rounds to 360.0


def heading_quadrant_table_deg(mxh: ArrayLike, myh: ArrayLike) -> NDArray[np.float64]:
    """The heading exactly as the quadrant table of thesis eq. 2.3 prints it.

    Returns NaN where the table has no row: M_xH > 0 with M_yH = 0 (heading north, 0 deg), and
    M_xH = M_yH = 0. Kept for comparison with :func:`heading_deg`, which covers every case.
    """
    x, y = _same_shape(mxh, myh, "mxh", "myh")
    out = np.full(x.shape, np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        atan = np.degrees(np.arctan(y / x))
    out = np.where((x == 0) & (y < 0), 90.0, out)
    out = np.where((x == 0) & (y > 0), 270.0, out)
    out = np.where(x < 0, 180.0 - atan, out)
    out = np.where((x > 0) & (y < 0), -atan, out)
    out = np.where((x > 0) & (y > 0), 360.0 - atan, out)
    return out


def horizontal_field(heading: ArrayLike, strength: float = 1.0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The horizontal components seen at a heading: M_xH = H cos alpha, M_yH = -H sin alpha.

    Parameters
    ----------
    heading : array_like
        Heading alpha, deg.
    strength : float or array_like
        Horizontal field strength H, any unit; an array must broadcast against ``heading``.
    """
    a, h = _same_shape(heading, strength, "heading", "strength")
    if np.any(h < 0):
        raise ValueError("strength must be >= 0 (a negative strength would turn the heading by 180 deg)")
    a = np.radians(a)
    return h * np.cos(a), -h * np.sin(a)


def apply_horizontal_errors(
    mxh: ArrayLike, myh: ArrayLike, scale: ArrayLike = (1.0, 1.0), bias: ArrayLike = (0.0, 0.0)
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The 2-D error model of thesis eq. 2.4: measured = SF * true + S, per horizontal axis.

    Parameters
    ----------
    mxh, myh : array_like
        True horizontal components.
    scale : array_like, shape (2,)
        Scale factors (SF_x, SF_y), dimensionless, non-zero.
    bias : array_like, shape (2,)
        Biases (S_x, S_y), in the unit of the field.
    """
    x, y = _same_shape(mxh, myh, "mxh", "myh")
    sf, s = _pair(scale, "scale"), _pair(bias, "bias")
    if np.any(sf == 0):
        raise ValueError(f"scale must be non-zero; got {sf}")
    return sf[0] * x + s[0], sf[1] * y + s[1]


def remove_horizontal_errors(
    mxh_measured: ArrayLike, myh_measured: ArrayLike, scale: ArrayLike, bias: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Invert eq. 2.4: true = (measured - S) / SF."""
    x, y = _same_shape(mxh_measured, myh_measured, "mxh_measured", "myh_measured")
    sf, s = _pair(scale, "scale"), _pair(bias, "bias")
    if np.any(sf == 0):
        raise ValueError(f"scale must be non-zero; got {sf}")
    return (x - s[0]) / sf[0], (y - s[1]) / sf[1]


def heading_error_deg(estimated: ArrayLike, true: ArrayLike) -> NDArray[np.float64]:
    """Heading difference estimated - true, wrapped into [-180, 180) deg."""
    e, t = _same_shape(estimated, true, "estimated", "true")
    out = (e - t + 180.0) % 360.0 - 180.0
    return np.where(out >= 180.0, out - 360.0, out)  # (x % 360) can round up to 360.0


def _pair(value: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = as_float_array(value, name)
    if arr.shape != (2,):
        raise ValueError(f"{name} must have shape (2,) for the x and y axes; got shape {arr.shape}")
    return arr
