"""Checks for the workbook of the chapter "Satellite attitude and the extended Kalman filter"."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.linalg

from magcal_lite import attitude
from magcal_lite.checks._common import ExerciseCheckError, Forbidden, Mistake, Watched, as_array, call, exercise_check

__all__ = ["check_psi_row", "check_nees", "check_ekf2_spread"]

_NO_JACOBIAN = Forbidden((attitude, "jacobian", "magcal_lite.attitude.jacobian"),
                         why="The exercise is to differentiate the yaw update by hand.")


@exercise_check
def check_psi_row(fn: Callable[..., Any]) -> str:
    """Check ``fn(x, dt)``: the yaw row d psi_{k+1} / d x_k of the Jacobian of eq. 5.1, shape (6,)."""
    rng = np.random.default_rng(20263)
    for _ in range(8):
        x = rng.normal(size=6) * [0.4, 0.4, 2.0, 2e-3, 2e-3, 2e-2]
        dt = float(rng.uniform(0.5, 5.0))
        p = attitude.AttitudeParams(time_step_s=dt)
        want = attitude.jacobian(x, p)[2]
        got = as_array(call(fn, "psi_row", x.copy(), dt, forbidden=_NO_JACOBIAN), "psi_row", (6,))
        if np.allclose(got, want, rtol=1e-9, atol=1e-12):
            continue
        if np.allclose(got, want - np.eye(6)[2], rtol=1e-9, atol=1e-12):
            raise ExerciseCheckError(
                "the psi entry is off by exactly 1: psi_{k+1} contains psi_k itself, not only the step dt * (...).")
        if np.allclose(got - np.eye(6)[2], (want - np.eye(6)[2]) / dt, rtol=1e-9, atol=1e-12):
            raise ExerciseCheckError("the row is missing the factor dt on the derivative terms (Euler step of length dt).")
        across = x[3] * np.sin(x[2]) + x[4] * np.cos(x[2])
        if np.isclose(got[0], dt * across / np.cos(x[0]), rtol=1e-9) or np.isclose(got[0], dt * across * np.tan(x[0]), rtol=1e-9):
            raise ExerciseCheckError("the phi entry is off: check the derivative of tan(phi).",
                                     "d tan(phi) / d phi = 1 / cos(phi)^2.")
        bad = [k for k in range(6) if not np.isclose(got[k], want[k], rtol=1e-9, atol=1e-12)]
        names = ["phi", "theta", "psi", "omega_x", "omega_y", "omega_z"]
        signs = [names[k] for k in bad if np.isclose(got[k], -want[k], rtol=1e-9, atol=1e-12)]
        raise ExerciseCheckError(
            f"at x = {np.round(x, 4)}, dt = {dt:.3f} the entries for {', '.join(names[k] for k in bad)} are wrong"
            + (f" (the sign of {', '.join(signs)})." if signs else "."),
            "Differentiate psi + dt (tan(phi) (wx sin psi + wy cos psi) + wz) with respect to each state in turn,"
            " holding the others fixed.",
            f"At this state the row is {np.round(want, 6)}.")
    return "psi_row: correct on eight random states and steps."


def _call_watching_inverse(fn: Callable[..., Any], name: str, *args: Any) -> tuple[Any, list[str]]:
    """Call ``fn`` while recording any use of NumPy's or SciPy's ``inv`` or ``pinv`` (still computed)."""
    watched = Watched(*((module, attr, f"{label}.{attr}") for module, label in ((np.linalg, "np.linalg"),
                                                                                (scipy.linalg, "scipy.linalg"))
                        for attr in ("inv", "pinv")))
    return call(fn, name, *args, forbidden=watched), watched.used


@exercise_check
def check_nees(fn: Callable[..., Any]) -> str:
    """Check ``fn(errors, P)``: e^T P^-1 e for errors (..., n) and covariances (..., n, n), without
    forming P^-1 (no ``inv`` or ``pinv``, NumPy's or SciPy's)."""
    rng = np.random.default_rng(20264)
    a = rng.normal(size=(50, 4, 4))
    P = a @ np.swapaxes(a, -1, -2) + 0.5 * np.eye(4)          # correlated, positive definite
    e = rng.normal(size=(50, 4))
    want = np.einsum("ni,ni->n", e, np.linalg.solve(P, e[..., None])[..., 0])
    result, used = _call_watching_inverse(fn, "nees", e, P)
    got = as_array(result, "nees", (50,))
    if np.allclose(got, np.einsum("ni,nij,nj->n", e, P, e), rtol=1e-9):
        raise ExerciseCheckError("you computed e^T P e; the NEES weights the error by the inverse of P.")
    if np.allclose(got, np.sum(e**2 / np.diagonal(P, axis1=-2, axis2=-1), axis=-1), rtol=1e-9):
        raise ExerciseCheckError(
            "you divided by the diagonal of P only; with correlated errors the whole inverse matters: e^T P^-1 e."
        )
    if np.allclose(got, np.sqrt(want), rtol=1e-9):
        raise ExerciseCheckError("you returned the square root (a Mahalanobis distance); the NEES is its square.")
    if not np.allclose(got, want, rtol=1e-9):
        raise ExerciseCheckError(
            f"the values are off (the first by a factor {got[0] / want[0]:.4g}).",
            "Compute e^T P^-1 e for each trial, over any leading axes.",
            "Solve P x = e with np.linalg.solve(P, e[..., None]), then take e . x.")
    single = as_array(call(fn, "nees", e[0], P[0]), "nees (one error vector)", ())
    if not np.isclose(float(single), want[0], rtol=1e-9):
        raise ExerciseCheckError("for a single error of shape (n,) and P of shape (n, n) the result must be a number.")
    if used:
        raise ExerciseCheckError(
            f"the values are right, but you formed P^-1 ({used[0]}); solve P x = e instead"
            " (np.linalg.solve(P, e[..., None])), which is cheaper and more accurate."
        )
    return "nees: correct for a batch of 50 correlated covariances and for a single one."


@exercise_check
def check_ekf2_spread(fn: Callable[..., Any]) -> str:
    """Check ``fn(sigma_unit, n_trials, rng)``: EKF2+LS's sd of the bias per axis over the trials of Table 5.2, G, (3,).

    The check runs 60 trials in each reading: in degrees the spread must be near the Cramér-Rao
    bound at Table 5.2's sigma_m (an sd from 60 trials is known to about +/- 9 %), in radians far
    above it.
    """
    from magcal_lite import comparison

    bound = comparison.crlb_sd(comparison.EstimationSetup.table("5.2"))
    got = {unit: as_array(call(fn, "ekf2_spread", unit, 60, np.random.default_rng(20265)), "ekf2_spread", (3,))
           for unit in ("deg", "rad")}
    if np.allclose(got["deg"], got["rad"], rtol=1e-9):
        raise ExerciseCheckError(
            "the result does not depend on sigma_unit: pass it to EstimationSetup.table('5.2', sigma_unit=...), and feed"
            " eq. 5.4 EKF2's attitude (method_attitudes(data, 'EKF2+LS')), which is what the reading changes.")
    if np.all(got["deg"] < 0.5 * bound):
        raise ExerciseCheckError(
            f"in degrees the spread {np.round(got['deg'], 5)} G is far below the Cramer-Rao bound {bound[0]:.5f} G: use"
            " Table 5.2's own sigma_m (EstimationSetup.table('5.2', ...)), and return the sd of the estimates over the"
            " trials, not their standard error or mean.")
    if not np.all(np.abs(got["deg"] / bound - 1) < 0.35):
        raise ExerciseCheckError(
            f"in degrees EKF2+LS should spread about as much as the bound, {bound[0]:.5f} G per axis; got"
            f" {np.round(got['deg'], 5)} G. Use the sample sd over the trials (ddof=1) of eq. 5.4 fed EKF2's attitude.")
    if not got["rad"][0] > 5 * bound[0]:
        raise ExerciseCheckError(
            f"in radians EKF2's drift should spread b_x far beyond the bound {bound[0]:.5f} G; got {got['rad'][0]:.5f} G."
            " Did you feed eq. 5.4 EKF2's attitude rather than GYRO's measured one?")
    again = as_array(call(fn, "ekf2_spread", "deg", 60, np.random.default_rng(20266)), "ekf2_spread", (3,))
    if np.allclose(again, got["deg"], rtol=1e-12, atol=0.0):
        raise ExerciseCheckError(
            "another random generator gave the very same spread: simulate the trials with the rng passed in"
            " (comparison.simulate_estimation(setup, n_trials, rng)), not with numbers of your own.")
    return (f"ekf2_spread: correct ({got['deg'][0]:.4f} G along x in degrees,\n"
            f"{got['rad'][0]:.4f} G in radians, against a bound of {bound[0]:.4f} G).")


def _psi_row(x: Any, dt: float, *, one: float = 1.0, factor: float | None = None,
             phi_term: Callable[[float, float], float] | None = None) -> np.ndarray:
    """The yaw row with one slip at a time: the diagonal's 1, the factor dt, the phi entry."""
    phi, _, psi, wx, wy, _ = x
    across = wx * np.sin(psi) + wy * np.cos(psi)
    along = wx * np.cos(psi) - wy * np.sin(psi)
    step = dt if factor is None else factor
    d_phi = across / np.cos(phi) ** 2 if phi_term is None else phi_term(phi, across)
    return np.array([step * d_phi, 0.0, one + step * np.tan(phi) * along,
                     step * np.tan(phi) * np.sin(psi), step * np.tan(phi) * np.cos(psi), step])


def _spread(sigma_unit: str, n_trials: int, rng: np.random.Generator, *, method: str = "EKF2+LS",
            sigma_m: float | None = None, stat: str = "sd") -> np.ndarray:
    """The spread of one method's bias estimates, with one slip at a time: method, sigma_m, sd or standard error."""
    from magcal_lite import comparison

    changes = {} if sigma_m is None else {"magnetometer_std_G": sigma_m}
    setup = comparison.EstimationSetup.table("5.2", sigma_unit=sigma_unit, **changes)
    data = comparison.simulate_estimation(setup, n_trials, rng)
    est = comparison.ls_bias(data, comparison.method_attitudes(data, method))
    return est.std(axis=0, ddof=1) if stat == "sd" else est.std(axis=0, ddof=1) / np.sqrt(n_trials)


def _own_numbers(sigma_unit: str, n_trials: int, rng: np.random.Generator) -> np.ndarray:
    """The bound in degrees, ten times it in radians: right-looking numbers that ignore the rng."""
    from magcal_lite import comparison

    bound = comparison.crlb_sd(comparison.EstimationSetup.table("5.2"))
    return bound.copy() if sigma_unit == "deg" else 10 * bound


def _quadratic_form(e: Any, C: Any) -> np.ndarray:
    return np.einsum("...i,...ij,...j->...", e, C, e)


# Plausible wrong answers, each with what its check must say (the tests run every one).
MISTAKES = (
    Mistake("check_psi_row", "off by exactly 1", lambda x, dt: _psi_row(x, dt, one=0.0)),
    Mistake("check_psi_row", "factor dt", lambda x, dt: _psi_row(x, dt, factor=1.0)),
    Mistake("check_psi_row", "phi entry", lambda x, dt: _psi_row(x, dt, phi_term=lambda phi, a: a / np.cos(phi))),
    Mistake("check_psi_row", "phi entry", lambda x, dt: _psi_row(x, dt, phi_term=lambda phi, a: a * np.tan(phi))),
    Mistake("check_psi_row", "omega_x", derive=lambda right: lambda x, dt: right(x, dt) * np.r_[1, 1, 1, -1, 1, 1]),
    Mistake("check_psi_row", "shape", derive=lambda right: lambda x, dt: right(x, dt)[:5]),
    Mistake("check_psi_row", "forget the `return`", lambda x, dt: None),
    Mistake("check_psi_row", "IndexError", lambda x, dt: x[99]),
    Mistake("check_psi_row", "the entries for phi, theta, psi, omega_x, omega_y, omega_z are wrong", lambda x, dt: np.ones(6),
            hint_says="tan(phi) (wx sin psi"),
    Mistake("check_psi_row", "calls magcal_lite.attitude.jacobian, which this exercise rules out",
            lambda x, dt: attitude.jacobian(x, attitude.AttitudeParams(time_step_s=dt))[2]),
    Mistake("check_nees", r"e\^T P e", lambda e, P: _quadratic_form(e, P)),
    Mistake("check_nees", "diagonal", lambda e, P: np.sum(np.asarray(e) ** 2 / np.diagonal(P, axis1=-2, axis2=-1), axis=-1)),
    Mistake("check_nees", "square root", derive=lambda right: lambda e, P: np.sqrt(right(e, P))),
    Mistake("check_nees", "values are off", derive=lambda right: lambda e, P: 2 * right(e, P), hint_says="np.linalg.solve"),
    Mistake("check_nees", "shape", derive=lambda right: lambda e, P: right(e, P)[..., None] * np.ones(2)),
    Mistake("check_nees", "one error vector",
            derive=lambda right: lambda e, P: np.atleast_1d(right(e, P)) if np.ndim(e) == 1 else right(e, P)),
    Mistake("check_nees", r"you formed P\^-1", lambda e, P: _quadratic_form(e, np.linalg.inv(P))),
    Mistake("check_nees", r"you formed P\^-1 \(np.linalg.pinv\)", lambda e, P: _quadratic_form(e, np.linalg.pinv(P))),
    Mistake("check_nees", r"you formed P\^-1 \(scipy.linalg.inv\)", lambda e, P: _quadratic_form(e, scipy.linalg.inv(P))),
    # numpy's matrix_power(P, -1) calls its own bound inv
    Mistake("check_nees", r"you formed P\^-1 \(np.linalg.inv\)", lambda e, P: _quadratic_form(e, np.linalg.matrix_power(P, -1))),
    Mistake("check_nees", "raised ZeroDivisionError", lambda e, P: 1 / 0),
    Mistake("check_ekf2_spread", "does not depend on sigma_unit", derive=lambda right: lambda u, n, rng: right("deg", n, rng)),
    Mistake("check_ekf2_spread", "EKF2's attitude", lambda u, n, rng: _spread(u, n, rng, method="GYRO+LS")),
    Mistake("check_ekf2_spread", "far below", lambda u, n, rng: _spread(u, n, rng, stat="se")),
    Mistake("check_ekf2_spread", "about as much as the bound", lambda u, n, rng: _spread(u, n, rng, sigma_m=0.05)),
    Mistake("check_ekf2_spread", "forget the `return`", lambda u, n, rng: None),
    Mistake("check_ekf2_spread", "another random generator gave the very same spread", _own_numbers),
)
