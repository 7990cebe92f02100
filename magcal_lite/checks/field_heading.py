"""Checks for the workbook of the chapter "The Earth's field along the orbit, and heading"."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

import datetime as _dt

from magcal_lite import field, heading
from magcal_lite.checks._common import (ExerciseCheckError, Forbidden, as_array, as_arrays, as_number, as_numbers, call,
                                        Mistake, exercise_check)

__all__ = ["check_heading_atan2", "check_dipole_magnitude_range", "check_fit_horizontal_ellipse", "check_nondipole_fraction"]

_NO_HEADING = Forbidden((heading, "heading_deg", "magcal_lite.heading.heading_deg"),
                        (heading, "heading_quadrant_table_deg", "magcal_lite.heading.heading_quadrant_table_deg"),
                        why="The exercise is the heading from a single np.arctan2 of your own.")


@exercise_check
def check_heading_atan2(fn: Callable[..., Any]) -> str:
    """Check ``fn(mxh, myh)``: heading in [0, 360) deg by a single atan2, including due north."""
    cases = {(1.0, 0.0): 0.0, (0.0, -1.0): 90.0, (-1.0, 0.0): 180.0, (0.0, 1.0): 270.0, (1.0, -1.0): 45.0}
    for (x, y), want in cases.items():
        got = as_number(call(fn, "heading_atan2", np.array(x), np.array(y), forbidden=_NO_HEADING), "heading_atan2")
        if abs(heading.heading_error_deg(got, want)) > 1e-9:
            note = " (the thesis's table has no row for this case)" if (x, y) == (1.0, 0.0) else ""
            if want != 0 and abs(heading.heading_error_deg(np.degrees(got), want)) < 1e-6:
                what = " (in radians: the heading is asked in degrees)"
            elif abs(heading.heading_error_deg(got, -want)) < 1e-9:
                what = " (the mirror image: the heading turns the wrong way)"
            else:
                what = ""
            raise ExerciseCheckError(
                f"heading_atan2({x}, {y}) gave {got}; expected {want} deg{what}{note}.",
                "The heading is measured clockwise from north, and y points right: a field with a positive y component"
                " lies west of north.", "alpha = atan2(-myh, mxh), in degrees, wrapped into [0, 360).")
    alpha = np.linspace(0.0, 360.0, 721)[:-1]
    mxh, myh = heading.horizontal_field(alpha)
    got = as_array(call(fn, "heading_atan2", mxh, myh, forbidden=_NO_HEADING), "heading_atan2", alpha.shape)
    if np.any(got < 0) or np.any(got >= 360):
        raise ExerciseCheckError("headings must lie in [0, 360): some of yours are outside; wrap negative angles.",
                                 "x % 360 maps any angle into [0, 360).")
    # just west of north: atan2 gives -1e-15 deg or so, and -1e-15 % 360 rounds to 360.0
    tiny = np.array([1e-15, 1e-16, 1e-300, 5e-324])
    edge = as_array(call(fn, "heading_atan2", np.ones(4), tiny, forbidden=_NO_HEADING), "heading_atan2", (4,))
    if np.any(edge >= 360) or np.any(edge < 0):
        raise ExerciseCheckError(
            f"heading_atan2(1, {tiny[np.argmax(edge)]:g}) gave {float(edge.max())!r}, outside [0, 360): a tiny negative"
            " angle % 360 rounds up to 360.0 in floating point.", "Map 360.0 back to 0.0 (e.g. with np.where).")
    err = np.abs(heading.heading_error_deg(got, alpha)).max()
    if err > 1e-9:
        raise ExerciseCheckError(f"off by up to {err:.3g} deg over a full turn.", "Check the signs in atan2.")
    return "heading_atan2: correct on the axes, due north included, and over a full turn."


def _b0_tesla() -> float:
    """M_D / r^3 at the thesis's orbit, T."""
    return field.C.DIPOLE_MOMENT_T_M3 / ((field.C.EARTH_RADIUS_KM + field.C.ALTITUDE_KM) * 1e3) ** 3


def _sampled_range(inc: float, delta: float, lam: float) -> np.ndarray:
    """(min, max) of |M| / (M_D/r^3) over one orbit, from 36 001 samples of eq. 2.1."""
    u = np.linspace(0.0, 360.0, 36001)
    unit_field = field.dipole_field(u, unit="T", inclination_deg=inc, delta_deg=delta, lambda_deg=lam) / _b0_tesla()
    norm = np.linalg.norm(unit_field, axis=-1)
    return np.array([norm.min(), norm.max()])


@exercise_check
def check_dipole_magnitude_range(fn: Callable[..., Any]) -> str:
    """Check ``fn(inclination_deg, delta_deg, lambda_deg)`` -> (min, max) of ``|M| / (M_D / r^3)``."""
    for inc, delta, lam in [(85.0, 11.4, 15.0), (0.0, 0.0, 0.0), (51.6, 9.2, 120.0), (98.0, 11.4, 300.0)]:
        got = as_numbers(call(fn, "dipole_magnitude_range", inc, delta, lam), "dipole_magnitude_range", ("min", "max"))
        want = _sampled_range(inc, delta, lam)
        if np.allclose(got, want, rtol=1e-6):
            continue
        where = f"for i={inc}, delta={delta}, lambda*={lam}"
        if np.allclose(got, _sampled_range(*np.radians([inc, delta, lam])), rtol=1e-6):
            raise ExerciseCheckError(
                f"{where} your range is that of angles of {np.round(np.radians([inc, delta, lam]), 4)} deg: you"
                " converted the angles to radians and then passed them to a function that takes degrees.",
                "The arguments are already in degrees, and so are field.dipole_coefficients' parameters: pass them"
                " through unchanged (convert only where you call np.sin or np.cos yourself).")
        if np.allclose(got, _sampled_range(*np.degrees([inc, delta, lam])), rtol=1e-6):
            raise ExerciseCheckError(
                f"{where} your range is that of angles read in radians: np.sin and np.cos take radians, and the"
                " arguments are in degrees.", "Convert with np.radians before np.sin or np.cos (or let"
                " field.dipole_coefficients, which takes degrees, do it).")
        if np.allclose(got, want[::-1], rtol=1e-6):
            raise ExerciseCheckError(f"{where} you returned (max, min); the exercise asks for (min, max).")
        if np.allclose(got, want**2, rtol=1e-6):
            raise ExerciseCheckError(f"{where} you returned the range of |M|^2, not of |M|.")
        raise ExerciseCheckError(
            f"{where} your (min, max) is not the field's range (in units of M_D/r^3).",
            "Write |M|^2 with A^2 = a1^2 + a2^2 and a phase shift of u: it oscillates between two values.",
            "The extremes are sqrt(A^2 + a3^2) and sqrt(4 A^2 + a3^2).")
    return "dipole_magnitude_range: correct for four orbits, the equatorial one included."


@exercise_check
def check_fit_horizontal_ellipse(fn: Callable[..., Any]) -> str:
    """Check ``fn(x, y)`` -> ``(centre, semi_axes)``: the axis-aligned ellipse of eq. 2.4 readings.

    Readings of eq. 2.4 over headings alpha, x = SF_x H cos(alpha) + S_x and
    y = -SF_y H sin(alpha) + S_y, lie on an ellipse with centre (S_x, S_y) and semi-axes
    (SF_x H, SF_y H). The check gives only part of a turn (240 deg), where the mid-range of
    the readings is not the centre, first without and then with noise.
    """
    h = 0.2
    sf, bias = np.array([0.72, 0.93]), np.array([0.031, -0.017])
    alpha = np.linspace(0.0, 240.0, 121)
    x, y = heading.apply_horizontal_errors(*heading.horizontal_field(alpha, h), sf, bias)
    centre, axes = as_arrays(call(fn, "fit_horizontal_ellipse", x, y), "fit_horizontal_ellipse", {"centre": (2,), "semi_axes": (2,)})
    mid = np.array([(x.max() + x.min()) / 2, (y.max() + y.min()) / 2])
    if np.allclose(centre, mid, atol=1e-9):
        raise ExerciseCheckError("that is the mid-range of the readings, which is the centre only over a whole turn.",
                                 "Fit the conic A x^2 + C y^2 + D x + E y = 1 to all points instead.")
    if np.allclose(centre, [x.mean(), y.mean()], atol=1e-9):
        raise ExerciseCheckError("that is the mean of the readings, the centre only for evenly spread headings over a whole turn.")
    if np.allclose(axes, sf * h, rtol=1e-6) and not np.allclose(centre, bias, atol=1e-9):
        sign = " (its sign is wrong)" if np.allclose(centre, -bias, atol=1e-9) else ""
        raise ExerciseCheckError(f"the semi-axes are right but the centre {np.round(centre, 5)} is not{sign}.",
                                 "Complete the square in x and in y.", "x0 = -D / (2A), y0 = -E / (2C).")
    if not (np.allclose(centre, bias, atol=1e-9) and np.allclose(np.abs(axes), sf * h, rtol=1e-6)):
        wrong = " and ".join(part for part, ok in (("the centre", np.allclose(centre, bias, atol=1e-9)),
                                                   ("the semi-axes", np.allclose(np.abs(axes), sf * h, rtol=1e-6)))
                             if not ok)
        squared = " (they look squared: take the square root)" if np.allclose(np.abs(axes), (sf * h) ** 2, rtol=1e-6) else ""
        raise ExerciseCheckError(f"without noise the fit must be exact, and {wrong} are off{squared}.",
                                 "After completing the square, divide by the right-hand side to read the semi-axes.")
    rng = np.random.default_rng(20265)
    xn, yn = x + 0.002 * rng.standard_normal(x.shape), y + 0.002 * rng.standard_normal(y.shape)
    c_n, a_n = as_arrays(call(fn, "fit_horizontal_ellipse", xn, yn), "fit_horizontal_ellipse", {"centre": (2,), "semi_axes": (2,)})
    if np.abs(c_n - bias).max() > 0.004 or np.abs(np.abs(a_n) / (sf * h) - 1).max() > 0.03:
        raise ExerciseCheckError("exact without noise but far off with 1 % noise.", "Fit all points by least squares.")
    return "fit_horizontal_ellipse: correct, on part of a turn, with and without noise."


def _nondipole_fraction(altitude_km: float, inclination_deg: float, date: _dt.datetime) -> float:
    """The reference answer (see check_nondipole_fraction)."""
    dipole = field.igrf_dipole(date)
    orbit = field.orbit_facing_dipole(dipole.north_pole_longitude_deg, field.C.LAMBDA_STAR_DEG,
                                      inclination_deg=inclination_deg, altitude_km=altitude_km)
    u = np.arange(1.0, 361.0)
    full = field.igrf_along_orbit(orbit, u, date)
    part = full - field.igrf_along_orbit(orbit, u, date, max_degree=1)
    return float(np.sqrt(np.mean(np.sum(part**2, axis=-1)) / np.mean(np.sum(full**2, axis=-1))))


@exercise_check
def check_nondipole_fraction(fn: Callable[..., Any]) -> str:
    """Check ``fn(altitude_km, inclination_deg, date)``: the rms of ``norm(IGRF - its dipole)`` over that of ``norm(IGRF)``.

    The orbit: circular, facing IGRF's dipole with lambda* = 15 deg (``field.orbit_facing_dipole``),
    sampled at u = 1, 2, ..., 360 deg with the Earth turning (``field.igrf_along_orbit``).
    """
    first = _dt.datetime(2025, 1, 1)
    cases = ((550.0, 85.0, first), (420.0, 51.6, first), (2000.0, 98.0, first), (550.0, 85.0, _dt.datetime(2030, 1, 1)))
    for alt, inc, date in cases:
        got = as_number(call(fn, "nondipole_fraction", alt, inc, date), "nondipole_fraction")
        want = _nondipole_fraction(alt, inc, date)
        if abs(got / want - 1) > 1e-6:
            hint = " (is it the ratio of rms values, not of the rms field errors in nT?)" if got > 1 else ""
            when = f" on {date:%Y-%m-%d} (use the date passed in)" if date != first else ""
            # how far off and which way, not the value itself: a value would let an answer look it up
            raise ExerciseCheckError(f"for {alt:g} km and {inc:g} deg{when} your value is {abs(got / want - 1):.2%}"
                                     f" too {'high' if got > want else 'low'}{hint}.",
                                     "Subtract the max_degree=1 field from the full one, sample by sample, before"
                                     " taking any magnitude.")
    return "nondipole_fraction: correct for three orbits and a second date."


def _ignores_the_date(altitude_km: float, inclination_deg: float, date: _dt.datetime) -> float:
    """Right for each orbit, but always at the check's first date."""
    return _nondipole_fraction(altitude_km, inclination_deg, _dt.datetime(2025, 1, 1))


# Plausible wrong answers, each with what its check must say (the tests run every one).
MISTAKES = (
    Mistake("check_heading_atan2", "expected 90", lambda x, y: np.degrees(np.arctan2(y, x)) % 360,
            hint_says="atan2(-myh, mxh)"),
    Mistake("check_heading_atan2", "wrap negative", lambda x, y: np.degrees(np.arctan2(-np.asarray(y), x))),
    Mistake("check_heading_atan2", "ZeroDivisionError", lambda x, y: 1 / 0),
    # a tiny negative angle % 360 rounds to 360.0: the edge the check must catch
    Mistake("check_heading_atan2", r"outside \[0, 360\)", lambda x, y: np.degrees(np.arctan2(-np.asarray(y), x)) % 360),
    Mistake("check_heading_atan2", "returned nan: it must be finite", lambda x, y: np.full(np.shape(x), np.nan)),
    Mistake("check_heading_atan2", "calls magcal_lite.heading.heading_deg, which this exercise rules out",
            lambda x, y: heading.heading_deg(x, y)),
    Mistake("check_heading_atan2", "calls magcal_lite.heading.heading_quadrant_table_deg, which this exercise rules out",
            lambda x, y: heading.heading_quadrant_table_deg(x, y)),
    Mistake("check_dipole_magnitude_range", "field's range", lambda i, d, l: (1.0, 2.0)),
    Mistake("check_dipole_magnitude_range", r"must return 2 numbers \(min, max\)", lambda i, d, l: 1.0),
    # converted to radians, then handed to field.dipole_coefficients, which takes degrees
    Mistake("check_dipole_magnitude_range", "converted the angles to radians",
            derive=lambda right: lambda i, d, l: right(*np.radians([i, d, l])), hint_says="pass them through unchanged"),
    # np.cos of degrees: the angles read as radians
    Mistake("check_dipole_magnitude_range", "np.sin and np.cos take radians",
            derive=lambda right: lambda i, d, l: right(*np.degrees([i, d, l])), hint_says="Convert with np.radians"),
    Mistake("check_dipole_magnitude_range", r"returned \(max, min\)", derive=lambda right: lambda i, d, l: right(i, d, l)[::-1]),
    Mistake("check_fit_horizontal_ellipse", "mid-range",
            lambda x, y: (np.array([(x.max() + x.min()) / 2, (y.max() + y.min()) / 2]), np.ones(2))),
    Mistake("check_fit_horizontal_ellipse", "mean of the readings", lambda x, y: (np.array([x.mean(), y.mean()]), np.ones(2))),
    Mistake("check_fit_horizontal_ellipse", "centre .* is not", lambda x, y: (np.zeros(2), np.array([0.144, 0.186]))),
    Mistake("check_fit_horizontal_ellipse", "centre returned shape", lambda x, y: (np.zeros(3), np.ones(2))),
    Mistake("check_nondipole_fraction", "too high", lambda a, i, d: 0.5),
    Mistake("check_nondipole_fraction", "ratio of rms values", lambda a, i, d: 3000.0),
    Mistake("check_nondipole_fraction", "10.00% too high", derive=lambda right: lambda a, i, d: 1.1 * right(a, i, d)),
    Mistake("check_nondipole_fraction", r"on 2030-01-01 \(use the date passed in\)", _ignores_the_date),
)
