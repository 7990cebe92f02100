r"""The Earth's magnetic field along a circular orbit: the thesis's tilted dipole and IGRF-14.

Defined in the chapter "The Earth's field along the orbit, and heading" (``book/field_heading.md``).

Frames. The **orbit frame** of eq. 2.1 has x along the track (the inertial velocity direction),
y along the orbit normal (the orbital angular momentum, r x v) and z radial, pointing up (away
from the Earth's centre); it is right-handed. IGRF is evaluated in Earth-fixed geocentric
spherical coordinates and expressed either as (east, north, up) or in the orbit frame. The book's
heading chapter uses north-east-down (NED) for a vehicle; :func:`enu_to_ned` converts.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite import constants as C
from magcal_lite._validation import as_float_array, as_scalar, as_vectors, check_choice
from magcal_lite.igrf import MIN_RADIUS_KM, IgrfDipole, igrf_dipole, igrf_enu
from magcal_lite.rotations import rotation

__all__ = [
    "dipole_coefficients",
    "dipole_field",
    "convert_field",
    "orbital_period_s",
    "argument_of_latitude_deg",
    "CircularOrbit",
    "dipole_field_vector",
    "enu_to_ned",
    "enu_to_xyz",
    "orbit_facing_dipole",
    "to_orbit_frame",
    "igrf_along_orbit",
    "igrf_enu",
    "igrf_dipole",
    "IgrfDipole",
    "MIN_RADIUS_KM",
    "FieldComparison",
    "compare_fields",
]


def convert_field(values: ArrayLike, from_unit: str, to_unit: str) -> NDArray[np.float64]:
    """Convert field values between tesla ("T"), gauss ("G") and nanotesla ("nT")."""
    check_choice(from_unit, "from_unit", C.TESLA_PER_UNIT)
    check_choice(to_unit, "to_unit", C.TESLA_PER_UNIT)
    arr = as_float_array(values, "values")
    return arr * (C.TESLA_PER_UNIT[from_unit] / C.TESLA_PER_UNIT[to_unit])


def dipole_coefficients(
    inclination_deg: float = C.INCLINATION_DEG,
    delta_deg: float = C.DIPOLE_TILT_DEG,
    lambda_deg: float = C.LAMBDA_STAR_DEG,
) -> NDArray[np.float64]:
    """The coefficients (a1, a2, a3) of thesis eq. 2.1, dimensionless.

    a1 = sin i cos d - cos i sin d cos l*, a2 = sin d sin l*, a3 = sin i sin d cos l* + cos i cos d.
    """
    return _coefficients(
        as_scalar(inclination_deg, "inclination_deg"), as_scalar(delta_deg, "delta_deg"), as_scalar(lambda_deg, "lambda_deg")
    )


def _coefficients(inclination_deg: float, delta_deg: float, lambda_deg: ArrayLike) -> NDArray[np.float64]:
    """(a1, a2, a3) stacked on the first axis, broadcast over an array of lambda* (deg)."""
    i, d, lam = np.radians(inclination_deg), np.radians(delta_deg), np.radians(lambda_deg)
    return np.stack(
        np.broadcast_arrays(
            np.sin(i) * np.cos(d) - np.cos(i) * np.sin(d) * np.cos(lam),
            np.sin(d) * np.sin(lam),
            np.sin(i) * np.sin(d) * np.cos(lam) + np.cos(i) * np.cos(d),
        )
    )


def dipole_field(
    u_deg: ArrayLike,
    *,
    unit: str = "G",
    inclination_deg: float = C.INCLINATION_DEG,
    delta_deg: float = C.DIPOLE_TILT_DEG,
    lambda_deg: float = C.LAMBDA_STAR_DEG,
    altitude_km: float = C.ALTITUDE_KM,
    moment: float = C.DIPOLE_MOMENT_T_M3,
    t_s: ArrayLike | None = None,
) -> NDArray[np.float64]:
    r"""The tilted-dipole field along a circular orbit, thesis eq. 2.1.

    .. math::

        \mathbf M = \frac{M_D}{r^3}
        \begin{bmatrix} a_1\cos u + a_2\sin u \\ a_3 \\
                        -2(a_1\sin u - a_2\cos u)\end{bmatrix}

    Parameters
    ----------
    u_deg : array_like
        Argument of latitude (angle from the ascending node along the orbit), deg.
    unit : {"G", "nT", "T"}
        Unit of the result; the thesis works in gauss.
    inclination_deg, delta_deg, lambda_deg : float
        Orbit inclination i, dipole tilt delta, and lambda*, deg (thesis values by
        default).
    altitude_km : float
        Orbit altitude above the thesis's Earth radius of 6378.140 km, km.
    moment : float
        Dipole strength M_D = mu0 m / (4 pi), T m^3 (the thesis's "Wb m").
    t_s : array_like, optional
        Time of each sample, s, broadcastable against ``u_deg``. Given, lambda* turns
        with the Earth, lambda*(t) = ``lambda_deg`` - omega_E t (omega_E = 7.292e-5
        rad/s), as the thesis's definition of lambda* (the node's longitude minus the
        dipole's) implies, and eq. 2.1 is then the exact field of the rotating
        dipole. None (the default, as in the thesis's runs) freezes lambda* at
        ``lambda_deg``.

    Returns
    -------
    numpy.ndarray
        Components in the orbit frame (x along track, y orbit normal, z radial up),
        shape ``np.broadcast_shapes(np.shape(u_deg), np.shape(t_s)) + (3,)``.
    """
    u = np.radians(as_float_array(u_deg, "u_deg"))
    check_choice(unit, "unit", C.TESLA_PER_UNIT)
    alt = as_scalar(altitude_km, "altitude_km")
    if C.EARTH_RADIUS_KM + alt < MIN_RADIUS_KM:
        raise ValueError(
            "altitude_km must put the orbit outside the Earth's core (radius >= "
            f"{MIN_RADIUS_KM} km); got {alt}"
        )
    m_d = as_scalar(moment, "moment", positive=True)
    inc, delta, lam = (
        as_scalar(v, n)
        for v, n in (
            (inclination_deg, "inclination_deg"),
            (delta_deg, "delta_deg"),
            (lambda_deg, "lambda_deg"),
        )
    )
    if t_s is not None:
        t = as_float_array(t_s, "t_s")
        try:
            u, t = np.broadcast_arrays(u, t)
        except ValueError:
            raise ValueError(
                f"t_s {t.shape} must broadcast against u_deg {u.shape}"
            ) from None
        lam = lam - np.degrees(C.EARTH_ROTATION_RAD_S * t)
    a1, a2, a3 = _coefficients(inc, delta, lam)
    r_m = (C.EARTH_RADIUS_KM + alt) * 1e3
    b0 = m_d / r_m**3 / C.TESLA_PER_UNIT[unit]
    return b0 * np.stack(
        np.broadcast_arrays(
            a1 * np.cos(u) + a2 * np.sin(u),
            a3,
            -2.0 * (a1 * np.sin(u) - a2 * np.cos(u)),
        ),
        axis=-1,
    )


def orbital_period_s(altitude_km: float = C.ALTITUDE_KM) -> float:
    """Period of a circular orbit at ``altitude_km`` (km) above 6378.140 km, s (Kepler's third law).

    Raises
    ------
    ValueError
        For a negative altitude: inside the Earth the point-mass law does not hold and there is
        no orbit.
    """
    alt = as_scalar(altitude_km, "altitude_km")
    if alt < 0:
        raise ValueError(f"altitude_km must be >= 0 (an orbit above the surface); got {alt}")
    r = C.EARTH_RADIUS_KM + alt
    return float(2 * np.pi * np.sqrt(r**3 / C.EARTH_MU_KM3_S2))


def argument_of_latitude_deg(t_s: ArrayLike, altitude_km: float = C.ALTITUDE_KM, u0_deg: float = 0.0) -> NDArray[np.float64]:
    """Argument of latitude u (deg) at times ``t_s`` (s) on a circular orbit, starting at ``u0_deg``."""
    t = as_float_array(t_s, "t_s")
    return as_scalar(u0_deg, "u0_deg") + 360.0 * t / orbital_period_s(altitude_km)


@dataclass(frozen=True)
class CircularOrbit:
    """A circular orbit about a spherical Earth, in an inertial frame whose z is the rotation axis.

    Parameters
    ----------
    inclination_deg : float
        Inclination i, deg.
    raan_deg : float
        Right ascension of the ascending node, deg, measured from the inertial x axis, which is
        the Earth-fixed x axis (Greenwich meridian) at t = 0.
    altitude_km : float
        Altitude above 6378.140 km, km.
    """

    inclination_deg: float = C.INCLINATION_DEG
    raan_deg: float = 0.0
    altitude_km: float = C.ALTITUDE_KM

    def __post_init__(self) -> None:
        as_scalar(self.inclination_deg, "inclination_deg")
        as_scalar(self.raan_deg, "raan_deg")
        if as_scalar(self.altitude_km, "altitude_km") <= -C.EARTH_RADIUS_KM:
            raise ValueError("altitude_km must be above the Earth's centre")

    @property
    def radius_km(self) -> float:
        """Orbit radius, km."""
        return C.EARTH_RADIUS_KM + self.altitude_km

    def frame(self, u_deg: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Inertial unit vectors (x along track, y orbit normal, z radial up), each (..., 3)."""
        u = np.radians(as_float_array(u_deg, "u_deg"))[..., None]
        i, om = np.radians(self.inclination_deg), np.radians(self.raan_deg)
        node = np.array([np.cos(om), np.sin(om), 0.0])
        normal = np.array([np.sin(i) * np.sin(om), -np.sin(i) * np.cos(om), np.cos(i)])
        ahead = np.cross(normal, node)
        radial = np.cos(u) * node + np.sin(u) * ahead
        track = -np.sin(u) * node + np.cos(u) * ahead
        return track, np.broadcast_to(normal, radial.shape), radial

    def time_s(self, u_deg: ArrayLike, u0_deg: float = 0.0) -> NDArray[np.float64]:
        """Time since the satellite passed ``u0_deg``, s, at arguments of latitude ``u_deg``."""
        u = as_float_array(u_deg, "u_deg")
        return (u - as_scalar(u0_deg, "u0_deg")) / 360.0 * orbital_period_s(self.altitude_km)

    def earth_fixed(self, u_deg: ArrayLike, t_s: ArrayLike) -> tuple[NDArray[np.float64], ...]:
        """The orbit frame and the position in Earth-fixed axes at times ``t_s`` (s).

        The Earth-fixed axes coincide with the inertial ones at t = 0 and turn about z at
        the Earth's rotation rate. Returns ``(track, normal, radial, position_km)``, each (..., 3).
        """
        t = as_float_array(t_s, "t_s")
        u = as_float_array(u_deg, "u_deg")
        if np.shape(u) != np.shape(t):
            raise ValueError(f"u_deg {np.shape(u)} and t_s {np.shape(t)} must have the same shape")
        rot = rotation(3, C.EARTH_ROTATION_RAD_S * t)          # inertial -> Earth-fixed components
        out = tuple(np.einsum("...ij,...j->...i", rot, v) for v in self.frame(u_deg))
        return out + (out[2] * self.radius_km,)


def orbit_facing_dipole(dipole_north_longitude_deg: float, lambda_deg: float = C.LAMBDA_STAR_DEG, **orbit: float) -> CircularOrbit:
    """The orbit whose angle lambda* to a dipole is ``lambda_deg``, so that eq. 2.1 applies to it.

    For a dipole whose north pole lies at longitude alpha_N, eq. 2.1 is the exact field of that
    dipole (Earth's rotation neglected) on the orbit with ascending node at
    Omega = alpha_N + 90 deg + lambda* (checked in the tests against :func:`dipole_field_vector`).
    """
    raan = as_scalar(dipole_north_longitude_deg, "dipole_north_longitude_deg") + 90.0 + as_scalar(lambda_deg, "lambda_deg")
    return CircularOrbit(raan_deg=raan, **orbit)


def to_orbit_frame(b_xyz: ArrayLike, frame: tuple[NDArray[np.float64], ...]) -> NDArray[np.float64]:
    """Components (along track, orbit normal, radial up) of Cartesian vectors ``b_xyz``."""
    b = as_vectors(b_xyz, "b_xyz")
    if not isinstance(frame, (tuple, list)) or len(frame) < 3:
        raise ValueError("frame must be the (track, normal, radial[, position]) tuple of CircularOrbit.frame")
    axes = [as_vectors(axis, f"frame[{k}]") for k, axis in enumerate(frame[:3])]
    try:
        return np.stack([np.sum(b * axis, axis=-1) for axis in axes], axis=-1)
    except ValueError:
        raise ValueError(f"frame axes {axes[0].shape} must broadcast against b_xyz {b.shape}") from None


def dipole_field_vector(position_km: ArrayLike, moment_vector: ArrayLike) -> NDArray[np.float64]:
    r"""The field of a centred dipole, :math:`(3(\mathbf m\cdot\hat r)\hat r - \mathbf m)/r^3`, in T.

    Parameters
    ----------
    position_km : array_like, shape (..., 3)
        Position from the Earth's centre, km (any Cartesian axes).
    moment_vector : array_like, shape (3,)
        mu0 m / (4 pi) in the same axes, T m^3 (the Earth's points roughly to geographic south).
    """
    r = as_vectors(position_km, "position_km") * 1e3
    m = as_vectors(moment_vector, "moment_vector")
    dist = np.linalg.norm(r, axis=-1, keepdims=True)
    if np.any(dist == 0):
        raise ValueError("position_km must not be the Earth's centre")
    rhat = r / dist
    return (3 * np.sum(rhat * m, axis=-1, keepdims=True) * rhat - m) / dist**3


def enu_to_ned(enu: ArrayLike) -> NDArray[np.float64]:
    """Reorder (east, north, up) components as (north, east, down)."""
    v = as_vectors(enu, "enu")
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def _enu_basis(position_km: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    up = position_km / np.linalg.norm(position_km, axis=-1, keepdims=True)
    east = np.cross([0.0, 0.0, 1.0], up)
    norm = np.linalg.norm(east, axis=-1, keepdims=True)
    if np.any(norm < 1e-12):
        raise ValueError("position_km: east and north are undefined on the rotation axis (a geographic pole)")
    east = east / norm
    return east, np.cross(up, east), up


def enu_to_xyz(enu: ArrayLike, position_km: ArrayLike) -> NDArray[np.float64]:
    """Cartesian components of (east, north, up) vectors given at ``position_km``."""
    v = as_vectors(enu, "enu")
    east, north, up = _enu_basis(as_vectors(position_km, "position_km"))
    return v[..., :1] * east + v[..., 1:2] * north + v[..., 2:] * up


def igrf_along_orbit(
    orbit: CircularOrbit, u_deg: ArrayLike, date: _dt.datetime, *, max_degree: int = 13, earth_rotates: bool = True
) -> NDArray[np.float64]:
    """IGRF-14 along ``orbit`` in the orbit frame, nT, shape (n, 3).

    Time runs from the first sample of ``u_deg``; with ``earth_rotates=False`` the Earth is
    frozen at t = 0, as eq. 2.1 assumes.
    """
    if not isinstance(orbit, CircularOrbit):
        raise TypeError(f"orbit must be a CircularOrbit; got {type(orbit).__name__}")
    u = as_float_array(u_deg, "u_deg")
    if u.size == 0:
        raise ValueError("u_deg must hold at least one angle")
    t = orbit.time_s(u, float(u.flat[0])) if earth_rotates else np.zeros_like(u)
    frame = orbit.earth_fixed(u, t)
    return to_orbit_frame(enu_to_xyz(igrf_enu(frame[3], date, max_degree=max_degree), frame[3]), frame)


@dataclass(frozen=True)
class FieldComparison:
    """Two field models along the same track, and how far apart they are.

    Attributes
    ----------
    u_deg : numpy.ndarray, shape (n,)
        Argument of latitude, deg.
    reference_nT, model_nT : numpy.ndarray, shape (n, 3)
        The two fields in the orbit frame, nT.
    vector_error_nT : numpy.ndarray, shape (n,)
        Norm of the difference, ``|model - reference|``, nT.
    direction_error_deg : numpy.ndarray, shape (n,)
        Angle between the two vectors, deg.
    """

    u_deg: NDArray[np.float64]
    reference_nT: NDArray[np.float64]
    model_nT: NDArray[np.float64]
    vector_error_nT: NDArray[np.float64]
    direction_error_deg: NDArray[np.float64]

    @property
    def rms_vector_error_nT(self) -> float:
        """Root mean square of the vector error, nT."""
        return float(np.sqrt(np.mean(self.vector_error_nT**2)))

    @property
    def rms_direction_error_deg(self) -> float:
        """Root mean square of the direction error, deg."""
        return float(np.sqrt(np.mean(self.direction_error_deg**2)))


def compare_fields(u_deg: ArrayLike, reference_nT: ArrayLike, model_nT: ArrayLike) -> FieldComparison:
    """Vector and direction differences between a reference field and a model, sample by sample."""
    u = as_float_array(u_deg, "u_deg")
    ref = as_vectors(reference_nT, "reference_nT")
    mod = as_vectors(model_nT, "model_nT")
    if ref.shape != mod.shape or ref.shape[:-1] != u.shape:
        raise ValueError(f"u_deg {u.shape}, reference_nT {ref.shape} and model_nT {mod.shape} must match")
    for name, v in (("reference_nT", ref), ("model_nT", mod)):
        if np.any(np.linalg.norm(v, axis=-1) == 0):
            raise ValueError(f"{name} holds a zero vector, whose direction is undefined")
    cos = np.sum(ref * mod, axis=-1) / (np.linalg.norm(ref, axis=-1) * np.linalg.norm(mod, axis=-1))
    return FieldComparison(
        u_deg=u,
        reference_nT=ref,
        model_nT=mod,
        vector_error_nT=np.linalg.norm(mod - ref, axis=-1),
        direction_error_deg=np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))),
    )
