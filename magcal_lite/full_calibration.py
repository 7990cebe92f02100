r"""Calibration without attitude, complete: the bias and the symmetric correction D, and the ellipsoid fit.

Defined in the chapter "Least squares, the bias estimate and its limit" (its page
``book/least_squares_full_calibration.md``),
beyond the thesis, after Alonso & Shuster and Crassidis et al. (the complete calibration) and
Li & Griffiths (the ellipsoid fit):

* :func:`estimate_full_calibration` -- bias and symmetric D, 9 parameters, by Levenberg-Marquardt
  (:func:`magcal_lite.scalar_calibration.levenberg_marquardt`);
* :func:`full_calibration_residuals` -- its residuals and their Jacobian;
* :func:`fit_ellipsoid` -- the algebraic ellipsoid-specific fit of Li & Griffiths, which needs no
  reference field.

Measurement model: ``m_k = T B_k + b + v_k`` with ``v_k ~ N(0, sigma^2 I)`` and only the
magnitudes ``H_k = |B_k|`` known; the calibrated field ``(I + D)(m - b)`` is the true one up to a
rotation. Field values carry the caller's unit; ``noise_std`` and the results are in that unit.
The bias alone, from the same magnitudes, is in :mod:`magcal_lite.scalar_calibration`. Every
name here is also importable from :mod:`magcal_lite.scalar_calibration` and :mod:`magcal_lite.lsq`,
where it lived first.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite._validation import as_float_array, as_scalar, as_vectors
from magcal_lite.lsq import WeakDirection, solve_least_squares, weak_direction
from magcal_lite.scalar_calibration import _scalar_inputs, _warn_if_weak, levenberg_marquardt

__all__ = [
    "EllipsoidFitWarning",
    "FULL_PARAMETER_NAMES",
    "FullCalibration",
    "symmetric_from_vector",
    "full_calibration_residuals",
    "estimate_full_calibration",
    "EllipsoidFit",
    "fit_ellipsoid",
]


class EllipsoidFitWarning(UserWarning):
    """The ellipsoid fit's constraint bends the fit away from the data; the message says how far."""



# --- the full calibration: bias and symmetric D ----------------------------------------------------

_D_INDEX = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]
FULL_PARAMETER_NAMES = ["b_x", "b_y", "b_z", "D_xx", "D_yy", "D_zz", "D_xy", "D_xz", "D_yz"]


def symmetric_from_vector(d: ArrayLike) -> NDArray[np.float64]:
    """The symmetric 3x3 matrix from its six entries (D_xx, D_yy, D_zz, D_xy, D_xz, D_yz)."""
    v = as_float_array(d, "d")
    if v.shape[-1:] != (6,):
        raise ValueError(f"d must have shape (..., 6); got {v.shape}")
    out = np.zeros(v.shape[:-1] + (3, 3))
    for k, (i, j) in enumerate(_D_INDEX):
        out[..., i, j] = v[..., k]
        out[..., j, i] = v[..., k]
    return out


def _full_model(theta: NDArray[np.float64], m: NDArray[np.float64], H: NDArray[np.float64],
                s: float) -> tuple[NDArray[np.float64], ...]:
    """Residuals r (n,), their Jacobian (n, 9), their variances (n,) and the variances' Jacobian (n, 9)."""
    P = np.eye(3) + symmetric_from_vector(theta[3:])
    x = m - theta[:3]
    y = x @ P                                  # P symmetric: rows P x_k
    r = np.sum(y * y, axis=1) - H**2 - s**2 * np.trace(P @ P)
    u = y @ P                                  # rows P^2 x_k
    Pu = u @ P
    P3 = P @ P @ P
    J = np.empty((m.shape[0], 9))
    dvar = np.empty((m.shape[0], 9))
    J[:, :3] = -2 * u
    dvar[:, :3] = -8 * s**2 * Pu @ P           # var = 4 s^2 |u|^2 + 2 s^4 tr P^4; du/db = -P^2
    # For symmetric P with dP = E_ii, or E_ij + E_ji (i != j): d(x^T P^2 x) = 2 y^T dP x, and
    # u^T du = u^T dP y + (P u)^T dP x, d tr P^4 = 4 tr(P^3 dP).
    for k, (i, j) in enumerate(_D_INDEX):
        if i == j:
            J[:, 3 + k] = 2 * y[:, i] * x[:, i] - 2 * s**2 * P[i, i]
            udu = u[:, i] * y[:, i] + Pu[:, i] * x[:, i]
            dtr = 4 * P3[i, i]
        else:
            J[:, 3 + k] = 2 * (y[:, i] * x[:, j] + y[:, j] * x[:, i]) - 4 * s**2 * P[i, j]
            udu = u[:, i] * y[:, j] + u[:, j] * y[:, i] + Pu[:, i] * x[:, j] + Pu[:, j] * x[:, i]
            dtr = 8 * P3[i, j]
        dvar[:, 3 + k] = 8 * s**2 * udu + 2 * s**4 * dtr
    var = 4 * s**2 * np.sum(u * u, axis=1) + 2 * s**4 * np.trace(P3 @ P)
    return r, J, var, dvar


def _full_weighted(theta: NDArray[np.float64], m: NDArray[np.float64], H: NDArray[np.float64],
                   s: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """rho_k = r_k / sd_k(theta), with sd_k the standard deviation theta implies, and d rho / d theta."""
    r, J, var, dvar = _full_model(theta, m, H, s)
    sd = np.sqrt(var)
    return r / sd, J / sd[:, None] - (r / (2 * var * sd))[:, None] * dvar


def full_calibration_residuals(theta: ArrayLike, measured: ArrayLike, reference_norm: ArrayLike,
                               noise_std: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    r"""Residuals :math:`|(I+D)(\mathbf m_k - \mathbf b)|^2 - H_k^2 - \sigma^2\operatorname{tr}(I+D)^2`
    and their Jacobian (n, 9) in the parameters ``theta = (b, D_xx, D_yy, D_zz, D_xy, D_xz, D_yz)``."""
    th = as_float_array(theta, "theta")
    if th.shape != (9,):
        raise ValueError(f"theta must have shape (9,); got {th.shape}")
    m, H, s = _scalar_inputs(measured, reference_norm, noise_std, 1)
    if m.ndim != 2:
        raise ValueError(f"measured must have shape (n, 3); got {m.shape}")
    r, J, _, _ = _full_model(th, m, H, s)
    return r, J


@dataclass(frozen=True)
class FullCalibration:
    """Bias and symmetric correction ``D``: the calibrated field is ``(I + D)(m - b)``.

    Attributes
    ----------
    bias : numpy.ndarray, shape (3,)
        Field unit.
    D : numpy.ndarray, shape (3, 3)
        Symmetric, dimensionless; ``I + D = (T T^T)^(-1/2)`` for a sensor ``m = T B + b``.
    covariance : numpy.ndarray, shape (9, 9)
        Inverse Fisher information of ``(b, D_xx, D_yy, D_zz, D_xy, D_xz, D_yz)`` at the solution.
    parameter_names : list of str
        Names of the nine parameters, in that order.
    iterations : int
        Levenberg-Marquardt steps tried, accepted or refused, over all the passes.
    converged : bool
    cost : float
        Final weighted cost, about n/2 at a good fit.
    fisher_information : numpy.ndarray, shape (9, 9)
        ``J^T W J`` at the solution, W the inverse variances of the residuals.
    observability : WeakDirection
        The weakest direction of the information at the solution in its correlation form (the
        parameters have different units), with its condition number.
    cost_history : numpy.ndarray
        The weighted cost at the start and after each accepted step of the first pass (the
        weights held fixed): never increasing.
    """

    bias: NDArray[np.float64]
    D: NDArray[np.float64]
    covariance: NDArray[np.float64]
    parameter_names: list[str]
    iterations: int
    converged: bool
    cost: float
    fisher_information: NDArray[np.float64] = field(repr=False)
    observability: WeakDirection = field(repr=False)
    cost_history: NDArray[np.float64] = field(repr=False)

    def correct(self, measured: ArrayLike) -> NDArray[np.float64]:
        """Calibrated readings ``(I + D)(m - b)``: the true field up to an unknown rotation."""
        m = as_vectors(measured, "measured")
        return (m - self.bias) @ (np.eye(3) + self.D)


def _linear_full_start(m: NDArray[np.float64], H: NDArray[np.float64], s: float) -> NDArray[np.float64]:
    """Linear start: |P(m - b)|^2 = H^2 is linear in (Q = P^2, Q b, b^T Q b), solved by lstsq."""
    x, y, z = m.T
    X = np.column_stack([x * x, y * y, z * z, 2 * x * y, 2 * x * z, 2 * y * z, -2 * x, -2 * y, -2 * z,
                         np.ones_like(x)])
    q = solve_least_squares(X, H**2 + 3 * s**2)
    Q = symmetric_from_vector(q[:6])
    w, V = np.linalg.eigh(Q)
    if w[0] <= 0:
        raise ValueError("the linear start is not an ellipsoid (a non-positive eigenvalue of P^2): the data "
                         "do not constrain all nine parameters")
    b = np.linalg.solve(Q, q[6:9])
    P = (V * np.sqrt(w)) @ V.T
    D = P - np.eye(3)
    return np.concatenate([b, [D[i, j] for i, j in _D_INDEX]])


def _refuse_flat_readings(m: NDArray[np.float64], s: float) -> None:
    """ValueError when the readings vary across some direction by no more than the noise does.

    Across such a direction (a single plane of readings: one heading turn with no tilt, say) the
    magnitudes change only at second order with the bias along it and with D's entries across
    it: the data leave them unobservable, whatever the solver.
    """
    lam, V = np.linalg.eigh(np.cov(m.T))
    if lam[0] < 2 * s**2:                          # the field's own variance there below sigma^2
        normal = V[:, 0] * np.sign(V[np.argmax(np.abs(V[:, 0])), 0])
        raise ValueError(
            f"the readings vary across the direction {np.round(normal, 3) + 0.0} by {np.sqrt(lam[0]):.3g}, no more than "
            f"the noise ({s:.3g}): they lie in a plane, and the bias along it and D across it are unobservable "
            "from field magnitudes; the data need the field to leave the plane (tilt the body)")


def _full_start(m: NDArray[np.float64], H: NDArray[np.float64], s: float) -> tuple[NDArray[np.float64], str]:
    """The solver's start and where it came from: the linear start, or the ellipsoid fit."""
    note = "the ellipsoid fit (constant field magnitude)"
    if np.std(H) > 1e-3 * np.mean(H):
        try:
            return _linear_full_start(m, H, s), "the linear start"
        except ValueError as exc:
            note = f"the ellipsoid fit, which assumes a constant |B|, since the linear start failed ({exc})"
    # A constant |B| leaves the linear start's scale free; the ellipsoid fit is then the right start.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EllipsoidFitWarning)      # the damped solver refines a poor start
        ell = fit_ellipsoid(m)
    P = ell.calibration_matrix(float(np.mean(H)))
    return np.concatenate([ell.centre, [(P - np.eye(3))[i, j] for i, j in _D_INDEX]]), note


def estimate_full_calibration(
    measured: ArrayLike,
    reference_norm: ArrayLike,
    noise_std: float,
    *,
    max_iterations: int = 100,
    tolerance: float = 1e-5,
    warn_condition: float = 1e4,
    initial: ArrayLike | None = None,
) -> FullCalibration:
    r"""Bias and symmetric D from field magnitudes alone, by Levenberg-Marquardt (9
    parameters).

    Model: :math:`|(I + D)(\mathbf m_k - \mathbf b)| = H_k` up to noise (Alonso &
    Shuster's complete calibration; Crassidis et al. 2005). A linear least-squares
    start on the quadric coefficients, then
    :func:`magcal_lite.scalar_calibration.levenberg_marquardt`, whose cost never
    increases, on the residuals of :func:`full_calibration_residuals` each divided by
    the standard deviation that the current parameters imply, :math:`\rho_k =
    r_k/\sigma_k(\boldsymbol\theta)` (the Jacobian includes the derivative of
    :math:`\sigma_k`). Weights held fixed would let the fit lower the cost by
    shrinking :math:`I + D`, which shrinks the residuals' noise with it: on partial
    coverage the fixed-weight cost has its minimum far from the truth. A rotation of
    the sensor axes cannot be found without attitude, so ``D`` is symmetric by
    construction. When ``reference_norm`` is constant (a turntable) the linear start
    has no scale and the solver starts from :func:`fit_ellipsoid`; when the linear
    start fails on data whose magnitude varies (partial coverage), it also starts
    there: a poor start, which the damped solver corrects (a RuntimeWarning names the
    start if it does not converge).

    The observability is judged at the solution, from its Fisher information: an
    :class:`UnobservableWarning` names the weakest combination when the condition
    number of the information's correlation form exceeds ``warn_condition``. Readings
    that vary across some direction by no more than the noise (a single plane) leave
    parameters truly unobservable and are refused with a ValueError naming the
    direction.

    Parameters
    ----------
    measured : array_like, shape (n, 3)
        Readings, n >= 9.
    reference_norm : array_like, shape (n,)
        Reference field magnitudes, same unit.
    noise_std : float
        Noise standard deviation per axis, same unit.
    max_iterations : int
        Damped steps allowed in each pass.
    tolerance : float
        Converged when a Gauss-Newton step would move the estimate by less than this
        many standard deviations.
    warn_condition : float
        Warn above this condition number of the information at the solution.
    initial : array_like, shape (9,), optional
        Start here, ``(b, D_xx, D_yy, D_zz, D_xy, D_xz, D_yz)``, instead of the
        linear start.
    """
    m, H, s = _scalar_inputs(measured, reference_norm, noise_std, 9)
    if m.ndim != 2:
        raise ValueError(f"measured must have shape (n, 3); got {m.shape}")
    _refuse_flat_readings(m, s)
    if initial is None:
        theta, start = _full_start(m, H, s)
    else:
        start = "the given start"
        theta = as_float_array(initial, "initial")
        if theta.shape != (9,):
            raise ValueError(
                "initial must have shape (9,), (b, D_xx, D_yy, D_zz, D_xy, D_xz, "
                f"D_yz); got {theta.shape}"
            )
    fit = levenberg_marquardt(
        lambda th: _full_weighted(th, m, H, s),
        theta,
        tolerance=tolerance,
        max_iterations=max_iterations,
    )
    theta, converged = fit.x, fit.converged
    _, J, var, _ = _full_model(theta, m, H, s)
    F = J.T @ (J / var[:, None])
    scale = np.sqrt(np.diag(F))
    observability = weak_direction(F / np.outer(scale, scale))
    if not converged:
        warnings.warn(
            f"Levenberg-Marquardt did not converge in {max_iterations} steps from "
            f"{start}; the "
            "observability is judged where it stopped",
            RuntimeWarning,
            stacklevel=2,
        )
    # The parameters have different units: judge the condition of the correlation
    # form of F.
    _warn_if_weak(
        F / np.outer(scale, scale),
        FULL_PARAMETER_NAMES,
        warn_condition,
        at="at the solution",
    )
    return FullCalibration(
        bias=theta[:3],
        D=symmetric_from_vector(theta[3:]),
        covariance=np.linalg.inv(F),
        parameter_names=list(FULL_PARAMETER_NAMES),
        iterations=fit.iterations,
        converged=converged,
        cost=fit.cost,
        fisher_information=F,
        observability=observability,
        cost_history=fit.cost_history,
    )


# --- the algebraic ellipsoid fit -------------------------------------------------------------------

@dataclass(frozen=True)
class EllipsoidFit:
    r"""An ellipsoid ``(m - centre)^T Q (m - centre) = 1`` fitted to readings.

    Attributes
    ----------
    centre : numpy.ndarray, shape (3,)
        The hard-iron bias estimate, field unit.
    shape_matrix : numpy.ndarray, shape (3, 3)
        Q, symmetric positive definite, 1/(field unit)^2; ``Q = (T T^T)^-1 / H^2``.
    coefficients : numpy.ndarray, shape (10,)
        The algebraic quadric (a, b, c, f, g, h, p, q, r, d), unit norm.
    radial_residual_rms : float
        RMS of :math:`\sqrt{(\mathbf m_k - \mathbf c)^\mathsf{T}Q(\mathbf m_k - \mathbf c)} - 1`
        over the readings: the relative radial misfit (about the noise over the field magnitude
        when the fit is right).
    """

    centre: NDArray[np.float64]
    shape_matrix: NDArray[np.float64]
    coefficients: NDArray[np.float64]
    radial_residual_rms: float = 0.0

    def calibration_matrix(self, field_magnitude: float) -> NDArray[np.float64]:
        """``I + D = H Q^(1/2)``, which maps ``m - centre`` onto the sphere of radius ``field_magnitude``."""
        h = as_scalar(field_magnitude, "field_magnitude", positive=True)
        w, V = np.linalg.eigh(self.shape_matrix)
        return h * (V * np.sqrt(w)) @ V.T


def fit_ellipsoid(measured: ArrayLike) -> EllipsoidFit:
    r"""Ellipsoid-specific algebraic fit (Li & Griffiths, 2004), with no reference
    field.

    Fits :math:`a x^2 + b y^2 + c z^2 + 2fyz + 2gxz + 2hxy + 2px + 2qy + 2rz + d = 0`
    by minimising the algebraic distance :math:`|D\mathbf v|^2` under :math:`4J - I^2
    = 1` (:math:`I = a + b + c`, :math:`J = ab + bc + ca - f^2 - g^2 - h^2`), which
    forces an ellipsoid; a generalised eigenproblem. Assumes the true field magnitude
    is constant over the data.

    Its limits: the constraint :math:`4J > I^2` admits every ellipsoid whose shortest
    semi-axis is at least half the longest (Li & Griffiths' condition), and beyond
    that ratio only some: it excludes the flattened ones, :math:`4J - I^2 < 0` for
    semi-axes (1, 1, 1/3) for instance, while (3, 1, 1) passes. Readings on an
    excluded ellipsoid are forced onto a rounder one, which misses them by several
    per cent (10 % for (1, 1, 0.4), 15 % for (1, 1, 1/3)); the fit then warns
    (:class:`EllipsoidFitWarning`) with the axis ratio the data call for, found by
    the unconstrained quadric fit, and the misfit, ``radial_residual_rms``.
    :func:`estimate_full_calibration` with a constant ``reference_norm`` starts from
    this fit and refines it. Partial coverage of the sphere makes the quadric poorly
    determined (the fit may then fail, or warn); readings on a plane or a conic are
    refused.

    Parameters
    ----------
    measured : array_like, shape (n, 3)
        Readings, n >= 10, not all on a plane.
    """
    m = as_vectors(measured, "measured")
    if m.ndim != 2 or m.shape[0] < 10:
        raise ValueError(
            f"measured must have shape (n, 3) with n >= 10; got {m.shape}"
        )
    shift = m.mean(axis=0)
    scale = float(np.abs(m - shift).max())
    if scale == 0:
        raise ValueError("measured readings are all identical")
    x, y, z = ((m - shift) / scale).T
    Dm = np.column_stack(
        [
            x * x,
            y * y,
            z * z,
            2 * y * z,
            2 * x * z,
            2 * x * y,
            2 * x,
            2 * y,
            2 * z,
            np.ones_like(x),
        ]
    )
    S = Dm.T @ Dm
    S11, S12, S22 = S[:6, :6], S[:6, 6:], S[6:, 6:]
    if (
        np.linalg.cond(S22) > 1e12
        or np.linalg.matrix_rank(Dm, tol=1e-10 * np.linalg.norm(Dm, 2)) < 9
    ):
        raise ValueError(
            "the readings do not determine a quadric (too few distinct points, or "
            "all on a plane "
            "or a conic)"
        )
    C1 = np.array([[-1.0, 1.0, 1.0], [1.0, -1.0, 1.0], [1.0, 1.0, -1.0]])
    C = np.zeros((6, 6))
    C[:3, :3] = C1
    C[3:, 3:] = -4 * np.eye(3)
    Mred = S11 - S12 @ np.linalg.solve(S22, S12.T)
    _, V = np.linalg.eig(np.linalg.solve(C, Mred))
    V = np.real(V)
    # Of the eigenvectors, those with v^T C v > 0 satisfy the ellipsoid constraint
    # 4J - I^2 > 0; take the one of least algebraic distance v^T M v / v^T C v
    # (Li & Griffiths: the positive eigenvalue; with exact data it is zero up to
    # rounding, so choose by the constraint).
    q = np.einsum("ik,ij,jk->k", V, C, V)
    ok = np.where(q > 1e-12 * np.einsum("ik,ik->k", V, V))[0]
    if ok.size == 0:
        raise ValueError(
            "no ellipsoid fits these readings (no eigenvector satisfies 4J - I^2 > "
            "0)"
        )
    dist = np.einsum("ik,ij,jk->k", V[:, ok], Mred, V[:, ok]) / q[ok]
    v1 = V[:, ok[np.argmin(dist)]]
    v2 = -np.linalg.solve(S22, S12.T @ v1)
    a, b, c, f, g, h = v1
    Q = np.array([[a, h, g], [h, b, f], [g, f, c]])
    u = v2[:3]
    d = v2[3]
    if np.linalg.eigvalsh(Q)[0] * np.sign(a) <= 0:
        raise ValueError("the fitted quadric is not an ellipsoid")
    centre_n = -np.linalg.solve(Q, u)
    k = centre_n @ Q @ centre_n - d
    Qn = Q / k
    if np.any(np.linalg.eigvalsh(Qn) <= 0):
        raise ValueError("the fitted quadric is not a real ellipsoid")
    coef = np.concatenate([v1, v2])
    d_n = np.column_stack([x, y, z]) - centre_n
    misfit = float(
        np.sqrt(np.mean((np.sqrt(np.einsum("ki,ij,kj->k", d_n, Qn, d_n)) - 1) ** 2))
    )
    _warn_if_constrained(Dm, misfit)
    return EllipsoidFit(
        centre=shift + scale * centre_n,
        shape_matrix=Qn / scale**2,
        coefficients=coef / np.linalg.norm(coef),
        radial_residual_rms=misfit,
    )


def _warn_if_constrained(Dm: NDArray[np.float64], misfit: float) -> None:
    """Warn when the best unconstrained quadric is an ellipsoid that 4J - I^2 > 0 excludes."""
    v = np.linalg.svd(Dm, full_matrices=False)[2][-1]        # least |D v| with |v| = 1
    a, b, c, f, g, h = v[:6]
    Q = np.array([[a, h, g], [h, b, f], [g, f, c]])
    lam = np.linalg.eigvalsh(Q * np.sign(np.trace(Q)))
    if lam[0] <= 0:                                          # not an ellipsoid: nothing to compare with
        return
    inv, jnv = a + b + c, a * b + b * c + c * a - f * f - g * g - h * h
    if 4 * jnv - inv**2 < 0:
        warnings.warn(f"the readings lie on an ellipsoid with axis ratio {np.sqrt(lam[-1] / lam[0]):.2f}, beyond the "
                      "about 2 that the fit's constraint 4J - I^2 > 0 admits: the fitted ellipsoid misses them by "
                      f"{100 * misfit:.1f} % rms (radially); refine it with estimate_full_calibration and a constant "
                      "reference_norm", EllipsoidFitWarning, stacklevel=3)
