r"""IGRF-14: its Gauss coefficients, the spherical-harmonic sum it is, and its dipole.

Defined in the chapter "The Earth's field along the orbit, and heading" (``book/field_heading.md``).

IGRF writes the main field as the gradient of a scalar potential,

.. math::

    V(r, \theta, \phi, t) = a \sum_{n=1}^{N} \left(\frac{a}{r}\right)^{n+1} \sum_{m=0}^{n}
    \left[g_n^m(t)\cos m\phi + h_n^m(t)\sin m\phi\right] P_n^m(\cos\theta),

so that :math:`\mathbf B = -\nabla V`, with a = 6371.2 km, N = 13, the Schmidt
semi-normalised associated Legendre functions :math:`P_n^m` and Gauss coefficients (nT) tabulated every five years and interpolated linearly
in time between them. This module reads the coefficient file that ``ppigrf`` ships, evaluates
the sum with its own Legendre recursion (an implementation independent of ``ppigrf``'s, used to
cross-check it), and takes the dipole straight from the degree-1 coefficients:
:math:`\mu_0 \mathbf m / 4\pi = a^3 (g_1^1, h_1^1, g_1^0)` in Earth-fixed axes, so
:math:`M = a^3\sqrt{(g_1^0)^2 + (g_1^1)^2 + (h_1^1)^2}`. :func:`igrf_enu` is the course's pipeline
through ``ppigrf``.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass
from importlib import resources

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite.constants import IGRF_REFERENCE_RADIUS_KM
from magcal_lite._validation import as_count, as_float_array, as_vectors

__all__ = [
    "MIN_RADIUS_KM",
    "GaussCoefficients",
    "read_coefficients",
    "gauss_coefficients",
    "schmidt_legendre",
    "field_spherical",
    "IgrfDipole",
    "dipole_from_coefficients",
    "igrf_dipole",
    "igrf_enu",
]

#: Below the core-mantle boundary (about 3480 km) a potential-field model does not apply, km.
MIN_RADIUS_KM: float = 3480.0


@dataclass(frozen=True)
class GaussCoefficients:
    """Gauss coefficients of a spherical-harmonic field model, nT.

    Attributes
    ----------
    epochs : tuple of datetime.datetime
        The model's epochs (one for an interpolated set).
    g, h : numpy.ndarray, shape (n_epochs, N + 1, N + 1)
        ``g[k, n, m]`` is :math:`g_n^m` at ``epochs[k]`` (zero where m > n, and h is zero for m = 0).
    """

    epochs: tuple[_dt.datetime, ...]
    g: NDArray[np.float64]
    h: NDArray[np.float64]

    @property
    def max_degree(self) -> int:
        """N, the highest degree."""
        return self.g.shape[-1] - 1


def read_coefficients(path: str | None = None) -> GaussCoefficients:
    """Read a ``.shc`` coefficient file; by default the IGRF-14 file shipped with ``ppigrf``.

    The format: ``#`` comment lines, a line whose first five integers are (n_min, n_max,
    n_epochs, spline order, steps), a line of epochs in decimal years, then one line per
    coefficient, ``n m value value ...``, where a negative m stands for :math:`h_n^{|m|}`.
    """
    if path is None:
        text = resources.files("ppigrf").joinpath("IGRF14.shc").read_text(encoding="utf-8")
    else:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    lines = [line.split() for line in text.splitlines() if line.strip() and not line.startswith("#")]
    try:
        n_max = int(lines[0][1])
        years = [float(v) for v in lines[1]]
        g = np.zeros((len(years), n_max + 1, n_max + 1))
        h = np.zeros_like(g)
        for parts in lines[2:]:
            n, m = int(parts[0]), int(parts[1])
            values = np.array([float(v) for v in parts[2:]])
            (g if m >= 0 else h)[:, n, abs(m)] = values
    except (IndexError, ValueError) as exc:
        raise ValueError(f"path does not hold a readable .shc coefficient file ({exc})") from None
    epochs = tuple(_dt.datetime(int(y), 1, 1) for y in years)
    return GaussCoefficients(epochs, g, h)


def gauss_coefficients(date: _dt.datetime, model: GaussCoefficients | None = None) -> GaussCoefficients:
    """The coefficients at ``date``, linear in time between the model's epochs (IGRF-14 by default).

    Time is measured in seconds between the epochs' 1 January, as ``ppigrf`` does; IGRF's own
    definition in decimal years differs from it by leap days, at most a few hours in five years.
    """
    model = read_coefficients() if model is None else model
    if not isinstance(date, _dt.datetime):
        raise TypeError(f"date must be a datetime.datetime; got {type(date).__name__}")
    if date.tzinfo is not None:
        date = date.astimezone(_dt.timezone.utc).replace(tzinfo=None)
    if not model.epochs[0] <= date <= model.epochs[-1]:
        raise ValueError(f"date must lie in {model.epochs[0]:%Y}-{model.epochs[-1]:%Y}, the span of the model; got {date:%Y-%m-%d}")
    t = np.array([(e - model.epochs[0]).total_seconds() for e in model.epochs])
    x = (date - model.epochs[0]).total_seconds()
    k = int(np.clip(np.searchsorted(t, x, side="right") - 1, 0, len(t) - 2))
    w = (x - t[k]) / (t[k + 1] - t[k])
    g = (1 - w) * model.g[k] + w * model.g[k + 1]
    h = (1 - w) * model.h[k] + w * model.h[k + 1]
    return GaussCoefficients((date,), g[None], h[None])


def schmidt_legendre(max_degree: int, colatitude_deg: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    r"""Schmidt semi-normalised :math:`P_n^m(\cos\theta)` and :math:`dP_n^m/d\theta`, by recursion.

    :math:`P_0^0 = 1`, :math:`P_1^1 = \sin\theta`,
    :math:`P_n^n = \sqrt{(2n-1)/2n}\,\sin\theta\,P_{n-1}^{n-1}` (n >= 2), and for m < n
    :math:`P_n^m = [(2n-1)\cos\theta\,P_{n-1}^m - \sqrt{(n-1)^2 - m^2}\,P_{n-2}^m]/\sqrt{n^2 - m^2}`;
    the derivatives follow by differentiating each recursion. No Condon-Shortley phase.

    Returns
    -------
    (P, dP) : arrays of shape ``np.shape(colatitude_deg) + (N + 1, N + 1)``; zero where m > n.
    """
    n_max = as_count(max_degree, "max_degree", minimum=1)
    theta = np.radians(as_float_array(colatitude_deg, "colatitude_deg"))
    c, s = np.cos(theta), np.sin(theta)
    p = np.zeros(theta.shape + (n_max + 1, n_max + 1))
    dp = np.zeros_like(p)
    p[..., 0, 0] = 1.0
    for n in range(1, n_max + 1):
        if n == 1:
            p[..., 1, 1], dp[..., 1, 1] = s, c
        else:
            k = np.sqrt((2 * n - 1) / (2 * n))
            p[..., n, n] = k * s * p[..., n - 1, n - 1]
            dp[..., n, n] = k * (c * p[..., n - 1, n - 1] + s * dp[..., n - 1, n - 1])
        for m in range(n):
            a = np.sqrt(n * n - m * m)
            b = np.sqrt((n - 1) ** 2 - m * m) if n >= 2 else 0.0
            prev2, dprev2 = (p[..., n - 2, m], dp[..., n - 2, m]) if n >= 2 else (0.0, 0.0)
            p[..., n, m] = ((2 * n - 1) * c * p[..., n - 1, m] - b * prev2) / a
            dp[..., n, m] = ((2 * n - 1) * (c * dp[..., n - 1, m] - s * p[..., n - 1, m]) - b * dprev2) / a
    return p, dp


def field_spherical(
    radius_km: ArrayLike,
    colatitude_deg: ArrayLike,
    longitude_deg: ArrayLike,
    coefficients: GaussCoefficients,
    *,
    max_degree: int | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    r"""The field :math:`-\nabla V` of one set of Gauss coefficients: (B_r, B_theta,
    B_phi), nT.

    :math:`B_r = \sum (n+1)(a/r)^{n+2}\sum_m (g\cos m\phi + h\sin m\phi)P_n^m`,
    :math:`B_\theta = -\sum (a/r)^{n+2}\sum_m (g\cos m\phi + h\sin
    m\phi)\,dP_n^m/d\theta`, :math:`B_\phi = \sum (a/r)^{n+2}\sum_m m(g\sin m\phi -
    h\cos m\phi)P_n^m/\sin\theta`; B_theta points south, B_phi east. Inputs broadcast
    together; geocentric, r in km.
    """
    _check_one_set(coefficients)
    r, colat, lon = np.broadcast_arrays(
        as_float_array(radius_km, "radius_km"),
        as_float_array(colatitude_deg, "colatitude_deg"),
        as_float_array(longitude_deg, "longitude_deg"),
    )
    if np.any(r < MIN_RADIUS_KM):
        raise ValueError(
            f"radius_km must be >= {MIN_RADIUS_KM} km, outside the Earth's core"
        )
    sin_t = np.sin(np.radians(colat))
    if np.any(np.abs(sin_t) < 1e-12):
        raise ValueError(
            "colatitude_deg: B_phi is undefined on the rotation axis (a geographic "
            "pole)"
        )
    n_max = (
        coefficients.max_degree
        if max_degree is None
        else as_count(max_degree, "max_degree", maximum=coefficients.max_degree)
    )
    p, dp = schmidt_legendre(n_max, colat)
    g, h = (
        coefficients.g[0, : n_max + 1, : n_max + 1],
        coefficients.h[0, : n_max + 1, : n_max + 1],
    )
    n = np.arange(n_max + 1)[:, None]
    m = np.arange(n_max + 1)[None, :]
    phi = np.radians(lon)[..., None, None]
    cos_m, sin_m = np.cos(m * phi), np.sin(m * phi)
    ratio = (IGRF_REFERENCE_RADIUS_KM / r)[..., None, None] ** (n + 2)
    even = g * cos_m + h * sin_m
    b_r = np.sum(ratio * (n + 1) * even * p, axis=(-2, -1))
    b_theta = -np.sum(ratio * even * dp, axis=(-2, -1))
    b_phi = np.sum(ratio * m * (g * sin_m - h * cos_m) * p, axis=(-2, -1)) / sin_t
    return b_r, b_theta, b_phi


@dataclass(frozen=True)
class IgrfDipole:
    """The dipole part of IGRF at an epoch.

    Attributes
    ----------
    moment_vector : numpy.ndarray, shape (3,)
        mu0 m / (4 pi) = a^3 (g11, h11, g10) in Earth-fixed axes, T m^3.
    moment : float
        Its magnitude, T m^3 (compare the thesis's M_D = 7.86e15).
    tilt_deg : float
        Angle between the dipole axis and the rotation axis, deg (compare delta = 11.4).
    north_pole_longitude_deg : float
        East longitude of the north geomagnetic pole, deg.
    """

    moment_vector: NDArray[np.float64]
    moment: float
    tilt_deg: float
    north_pole_longitude_deg: float


def _check_one_set(coefficients: object) -> None:
    if not isinstance(coefficients, GaussCoefficients) or coefficients.g.shape[0] != 1:
        raise ValueError(
            "coefficients must be one set of GaussCoefficients (from "
            "gauss_coefficients(date))"
        )


def dipole_from_coefficients(coefficients: GaussCoefficients) -> IgrfDipole:
    """The centred dipole of the degree-1 Gauss coefficients: M = a^3 sqrt(g10^2 +
    g11^2 + h11^2)."""
    _check_one_set(coefficients)
    g10, g11, h11 = (
        coefficients.g[0, 1, 0],
        coefficients.g[0, 1, 1],
        coefficients.h[0, 1, 1],
    )
    a_m = IGRF_REFERENCE_RADIUS_KM * 1e3
    m = a_m**3 * 1e-9 * np.array([g11, h11, g10])
    moment = float(np.linalg.norm(m))
    pole = -m / moment
    return IgrfDipole(
        m,
        moment,
        float(np.degrees(np.arccos(pole[2]))),
        float(np.degrees(np.arctan2(pole[1], pole[0]))),
    )


def igrf_dipole(date: _dt.datetime) -> IgrfDipole:
    """IGRF-14's dipole at ``date``, from its degree-1 Gauss coefficients."""
    return dipole_from_coefficients(gauss_coefficients(date))


def _spherical(position_km: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    r = np.linalg.norm(position_km, axis=-1)
    colat = np.degrees(np.arccos(np.clip(position_km[..., 2] / r, -1.0, 1.0)))
    lon = np.degrees(np.arctan2(position_km[..., 1], position_km[..., 0]))
    return r, colat, lon


def igrf_enu(position_km: ArrayLike, date: _dt.datetime, *, max_degree: int = 13) -> NDArray[np.float64]:
    """IGRF-14 (ppigrf) at Earth-fixed Cartesian positions, as (east, north, up) in nT.

    Parameters
    ----------
    position_km : array_like, shape (..., 3)
        Earth-fixed geocentric position, km.
    date : datetime.datetime
        Epoch of the field model: IGRF-14 spans 1900.0 to 2030.0, both included.
    max_degree : int
        Truncation degree: 1 is the model's own dipole, 13 the full model.
    """
    import ppigrf

    pos = as_vectors(position_km, "position_km")
    if not isinstance(date, _dt.datetime):
        raise TypeError(f"date must be a datetime.datetime; got {type(date).__name__}")
    if date.tzinfo is not None:  # ppigrf wants naive UTC
        date = date.astimezone(_dt.timezone.utc).replace(tzinfo=None)
    if not _dt.datetime(1900, 1, 1) <= date <= _dt.datetime(2030, 1, 1):
        raise ValueError("date must lie in 1900-01-01 ... 2030-01-01 (1900.0 to 2030.0 inclusive), the span of IGRF-14; "
                         f"got {date:%Y-%m-%d %H:%M:%S}")
    as_count(max_degree, "max_degree", maximum=13)
    r, colat, lon = _spherical(pos)
    if np.any(np.minimum(colat, 180.0 - colat) < 1e-6):
        raise ValueError("position_km: IGRF's east and north are undefined exactly at a geographic pole;"
                         " move the sample off the rotation axis (e.g. offset u or the inclination slightly)")
    if np.any(r < MIN_RADIUS_KM):
        raise ValueError(f"position_km must lie outside the Earth's core (|r| >= {MIN_RADIUS_KM} km); got |r| = {r.min():.1f} km")
    br, btheta, bphi = ppigrf.igrf_gc(r, colat, lon, date, max_degree=max_degree)
    return np.stack([bphi[0], -btheta[0], br[0]], axis=-1).reshape(pos.shape)
