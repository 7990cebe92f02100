r"""Calibration without attitude: the bias from field magnitudes, and the damped Gauss-Newton solver.

Defined in the chapter "Least squares, the bias estimate and its limit" (its page
``book/least_squares_attitude_free.md``),
beyond the thesis, after Alonso & Shuster (TWOSTEP, and the centred estimator):

* :func:`centred_bias` -- the linear, centred estimator from ``|m - b|^2 = |H|^2``, plain or
  corrected for its errors-in-variables bias, unweighted or with TWOSTEP's weights;
* :func:`estimate_bias_attitude_independent` -- Gauss-Newton on the scalar residuals (TWOSTEP's
  second step), with the Fisher information and its weak direction;
* :func:`levenberg_marquardt` -- the damped Gauss-Newton solver of the nonlinear fits, whose cost
  never increases.

The complete calibration (bias and symmetric D) and the ellipsoid fit are in
:mod:`magcal_lite.full_calibration`; their names are importable from here too.

Measurement model: ``m_k = T B_k + b + v_k`` with ``v_k ~ N(0, sigma^2 I)`` and only the
magnitudes ``H_k = |B_k|`` known (from a field model); for the bias-only estimators ``T = I``.
Field values carry the caller's unit; ``noise_std`` and the results are in that unit. The bounds
these estimators are measured against are in :mod:`magcal_lite.lsq` (``crlb_bias`` with
``field_body``). Every name here is also importable from :mod:`magcal_lite.lsq`, where it lived
first.
"""

from __future__ import annotations

import importlib
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from dataclasses import field as dataclass_field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite._validation import as_count, as_float_array, as_scalar, as_vectors
from magcal_lite.lsq import weak_direction

__all__ = [
    "UnobservableWarning",
    "EllipsoidFitWarning",  # noqa: F822 (from full_calibration, by __getattr__)
    "centred_bias",
    "twostep_weights",
    "AttitudeIndependentBias",
    "scalar_residuals",
    "estimate_bias_attitude_independent",
    "DampedFit",
    "levenberg_marquardt",
    "FULL_PARAMETER_NAMES",  # noqa: F822 (from full_calibration, by __getattr__)
    "FullCalibration",  # noqa: F822 (from full_calibration, by __getattr__)
    "symmetric_from_vector",  # noqa: F822 (from full_calibration, by __getattr__)
    "full_calibration_residuals",  # noqa: F822 (from full_calibration, by __getattr__)
    "estimate_full_calibration",  # noqa: F822 (from full_calibration, by __getattr__)
    "EllipsoidFit",  # noqa: F822 (from full_calibration, by __getattr__)
    "fit_ellipsoid",  # noqa: F822 (from full_calibration, by __getattr__)
]


#: The names of :mod:`magcal_lite.full_calibration`, importable from here, where they lived first.
_FULL_CALIBRATION = ("EllipsoidFitWarning", "FULL_PARAMETER_NAMES", "FullCalibration", "symmetric_from_vector",
                     "full_calibration_residuals", "estimate_full_calibration", "EllipsoidFit", "fit_ellipsoid")


def __getattr__(name: str) -> Any:
    """``scalar_calibration.estimate_full_calibration`` and the other names of the complete calibration."""
    if name in _FULL_CALIBRATION:
        return getattr(importlib.import_module("magcal_lite.full_calibration"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_FULL_CALIBRATION))


class UnobservableWarning(UserWarning):
    """The data leave a parameter direction (nearly) unobservable; the message names it."""



# --- attitude-independent: centring and Gauss-Newton ------------------------------------------------

def _scalar_inputs(measured: ArrayLike, reference_norm: ArrayLike, noise_std: float,
                   min_samples: int) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    m = as_vectors(measured, "measured")
    if m.ndim < 2:
        raise ValueError(f"measured must have shape (..., n, 3); got {m.shape}")
    H = as_float_array(reference_norm, "reference_norm")
    n = m.shape[-2]
    if H.shape != (n,):
        raise ValueError(f"reference_norm must have shape ({n},) to match measured {m.shape}; got {H.shape}")
    if np.any(H <= 0):
        raise ValueError("reference_norm must be positive (field magnitudes)")
    if n < min_samples:
        raise ValueError(f"need at least {min_samples} samples; got {n}")
    return m, H, as_scalar(noise_std, "noise_std", positive=True)


def _warn_if_weak(F: NDArray[np.float64], names: list[str] | None, threshold: float, *, at: str = "") -> None:
    """Warn once if the information ``F`` (p, p), or any trial's of a batch (..., p, p), is ill-conditioned.

    For a batch the message counts the trials above ``threshold`` and names the weak direction of
    the worst of them.
    """
    Fs = F.reshape((-1,) + F.shape[-2:])
    w = np.linalg.eigvalsh(Fs)
    with np.errstate(divide="ignore"):
        cond = np.where(w[:, 0] > 0, w[:, -1] / np.where(w[:, 0] > 0, w[:, 0], 1.0), np.inf)
    weak = cond > threshold
    if not np.any(weak):
        return
    worst = int(np.argmax(cond))
    wd = weak_direction(Fs[worst])
    label = "" if names is None else " (" + ", ".join(f"{c:+.2f} {n}" for c, n in zip(wd.direction, names)
                                                     if abs(c) > 0.05) + ")"
    where = "" if F.ndim == 2 else f"in {int(np.sum(weak))} of {Fs.shape[0]} trials, worst: "
    warnings.warn(f"the data leave {where}the direction {np.round(wd.direction, 3) + 0.0}{label} nearly unobservable "
                  f"(information condition number {wd.condition:.2g}{' ' + at if at else ''})", UnobservableWarning,
                  stacklevel=3)


def twostep_weights(reference_norm: ArrayLike, noise_std: float) -> NDArray[np.float64]:
    r"""TWOSTEP's weights :math:`w_k = 1/\sigma_k^2`, :math:`\sigma_k^2 = 4\sigma^2H_k^2 + 6\sigma^4`, shape (n,).

    :math:`\sigma_k^2` is the variance of the effective noise
    :math:`\nu_k = 2\mathbf B_k\cdot\mathbf v_k + |\mathbf v_k|^2` of one scalar measurement, in
    (field unit)^4; samples where the field is strong are noisier and weigh less.
    """
    H = as_float_array(reference_norm, "reference_norm")
    if H.ndim != 1 or np.any(H <= 0):
        raise ValueError(f"reference_norm must be a 1-D array of positive field magnitudes; got shape {H.shape}")
    s = as_scalar(noise_std, "noise_std", positive=True)
    return 1.0 / (4 * s**2 * H**2 + 6 * s**4)


def centred_bias(
    measured: ArrayLike,
    reference_norm: ArrayLike,
    noise_std: float,
    *,
    correct: bool = True,
    weighted: bool = False,
) -> NDArray[np.float64]:
    r"""The centred linear estimate of the bias from :math:`|\mathbf m_k - \mathbf b|
    \approx H_k`.

    With :math:`z_k = |\mathbf m_k|^2 - H_k^2 = 2\mathbf m_k\cdot\mathbf b - |\mathbf
    b|^2 + \nu_k`, subtracting the (weighted) means removes :math:`|\mathbf b|^2` and
    leaves the linear model :math:`\tilde z_k = 2\tilde{\mathbf m}_k\cdot\mathbf b +
    \tilde\nu_k`. Plain least squares on it (``correct=False``) is biased because the
    regressor :math:`\tilde{\mathbf m}_k` carries the noise that :math:`\nu_k =
    2\mathbf B_k\cdot\mathbf v_k + |\mathbf v_k|^2` is made of. The corrected
    estimate subtracts the expected products (``correct=True``): with weights
    :math:`w_k`, :math:`W = \sum_k w_k`, centred means :math:`\bar{\mathbf m} =
    \sum_k w_k\mathbf m_k/W` and :math:`c_k = w_k(1 - w_k/W)`,

    .. math::

        \hat{\mathbf b} = \Big[\sum_k w_k\tilde{\mathbf m}_k
                                \tilde{\mathbf m}_k^\mathsf{T}
                               - \sigma^2\sum_k c_k\, I\Big]^{-1}
        \Big[\tfrac12\sum_k w_k\tilde{\mathbf m}_k\tilde z_k
             - \sigma^2\sum_k c_k\mathbf m_k\Big].

    Unweighted (``weighted=False``), :math:`w_k = 1` and :math:`\sum_k c_k = n - 1`.
    With ``weighted=True`` the weights are TWOSTEP's (:func:`twostep_weights`):
    Alonso & Shuster centre and fit with :math:`1/\sigma_k^2`; the correction for the
    weighted case is this course's.

    ``measured`` may carry leading trial axes, shape (..., n, 3); the result is (...,
    3). Raises ValueError, naming the direction, when the readings vary too little
    across some direction: with ``correct=True``, when the corrected matrix's
    smallest eigenvalue is below four times the noise's own scatter there,
    :math:`4\sigma^2\sqrt{2\sum_k w_k c_k}`.
    """
    m, H, s = _scalar_inputs(measured, reference_norm, noise_std, 4)
    w = twostep_weights(H, s) if weighted else np.ones_like(H)
    w = w / w.mean()  # the estimate does not depend on their scale
    c = w * (1 - w / w.sum())
    z = np.sum(m * m, axis=-1) - H**2
    mbar = np.einsum("k,...ki->...i", w, m)[..., None, :] / w.sum()
    mt = m - mbar
    zt = z - (z @ w)[..., None] / w.sum()
    G = np.einsum("k,...ki,...kj->...ij", w, mt, mt)
    rhs = 0.5 * np.einsum("k,...ki,...k->...i", w, mt, zt)
    if correct:
        G = G - s**2 * c.sum() * np.eye(3)
        rhs = rhs - s**2 * np.einsum("k,...ki->...i", c, m)
    lam, V = np.linalg.eigh(G)
    # Along a direction in which the field does not vary, the corrected eigenvalue is
    # zero up to the chi-square scatter of the noise, sd sigma^2 sqrt(2 sum w c):
    # refuse what the noise cannot resolve.
    floor = 4 * s**2 * np.sqrt(2 * np.sum(w * c)) if correct else 0.0
    bad = lam[..., 0] <= np.maximum(1e-12 * np.abs(lam[..., -1]), floor)
    if np.any(bad):
        first = np.argwhere(np.atleast_1d(bad))[0]
        direction = V.reshape(-1, 3, 3)[first[0] if bad.ndim else 0][:, 0]
        direction = direction * np.sign(direction[np.argmax(np.abs(direction))])
        raise ValueError(
            "the readings vary too little across the direction "
            f"{np.round(direction, 3) + 0.0} (coplanar or collinear "
            "data; with correct=True, less than the noise): the bias along it is "
            "unobservable without attitude"
        )
    return np.linalg.solve(G, rhs[..., None])[..., 0]


def scalar_residuals(bias: ArrayLike, measured: ArrayLike, reference_norm: ArrayLike,
                     noise_std: float) -> NDArray[np.float64]:
    r"""Residuals :math:`r_k = |\mathbf m_k - \mathbf b|^2 - H_k^2 - 3\sigma^2` (zero mean at the truth)."""
    b = as_vectors(bias, "bias")
    m, H, s = _scalar_inputs(measured, reference_norm, noise_std, 1)
    d = m - b[..., None, :]
    return np.sum(d * d, axis=-1) - H**2 - 3 * s**2


@dataclass(frozen=True)
class AttitudeIndependentBias:
    """The attitude-independent bias estimate and how it was reached.

    Attributes
    ----------
    bias : numpy.ndarray, shape (..., 3)
        Estimated bias, field unit.
    covariance : numpy.ndarray, shape (..., 3, 3)
        Inverse Fisher information at the estimate, field unit squared.
    fisher_information : numpy.ndarray, shape (..., 3, 3)
        ``sum_k 4 (m_k - b)(m_k - b)^T / sigma_k^2``, 1/(field unit)^2.
    initial_bias : numpy.ndarray, shape (..., 3)
        The corrected centred estimate that started the iterations.
    iterations : int
        Damped Gauss-Newton steps tried (the most over the trials).
    converged : numpy.ndarray of bool, shape (...)
        Whether each trial's Gauss-Newton step fell below the tolerance.
    cost : numpy.ndarray, shape (...)
        Final weighted cost ``1/2 sum r_k^2 / sigma_k^2`` (about n/2 at a good fit).
    """

    bias: NDArray[np.float64]
    covariance: NDArray[np.float64]
    fisher_information: NDArray[np.float64]
    initial_bias: NDArray[np.float64]
    iterations: int
    converged: NDArray[np.bool_]
    cost: NDArray[np.float64]


def estimate_bias_attitude_independent(measured: ArrayLike, reference_norm: ArrayLike, noise_std: float, *,
                                       max_iterations: int = 50, tolerance: float = 1e-5,
                                       initial_bias: ArrayLike | None = None,
                                       warn_condition: float = 1e4) -> AttitudeIndependentBias:
    r"""The magnetometer bias without attitude: damped Gauss-Newton on scalar residuals (TWOSTEP, step 2).

    Minimises :math:`\Phi(\mathbf b) = \frac12\sum_k r_k^2/\sigma_k^2` with
    :math:`r_k = |\mathbf m_k - \mathbf b|^2 - H_k^2 - 3\sigma^2` and
    :math:`\sigma_k^2 = 4\sigma^2 H_k^2 + 6\sigma^4` (the variance of
    :math:`2\mathbf B_k\cdot\mathbf v_k + |\mathbf v_k|^2`), starting from TWOSTEP's first step, the
    weighted and corrected :func:`centred_bias`.
    The Gauss-Newton step solves :math:`F\,\Delta = \mathbf g = \sum_k 2(\mathbf m_k - \mathbf b) r_k/\sigma_k^2`
    with :math:`F = \sum_k 4(\mathbf m_k - \mathbf b)(\mathbf m_k - \mathbf b)^\mathsf{T}/\sigma_k^2`,
    the Fisher information of this scalar model; ``covariance`` is its inverse at the estimate.
    Each trial takes Levenberg-Marquardt's damped step :math:`(F + \lambda_j\operatorname{diag}F)
    \Delta = \mathbf g` instead (as :func:`levenberg_marquardt`, trial by trial
    in one batch), so that its cost never increases, even from a poor start.

    Parameters
    ----------
    measured : array_like, shape (..., n, 3)
        Readings ``m_k = B_k + b + v_k`` (body frame); leading axes are independent trials.
    reference_norm : array_like, shape (n,)
        Reference field magnitudes ``H_k = |B_k|`` from a field model, same unit.
    noise_std : float
        Noise standard deviation per axis, same unit.
    max_iterations : int
        Damped steps allowed.
    tolerance : float
        A trial has converged when its Gauss-Newton step would move the bias by less than this
        many standard deviations, :math:`\sqrt{\Delta^\mathsf{T}F\Delta}`.
    initial_bias : array_like, shape (..., 3), optional
        Start here instead of at the weighted centred estimate.
    warn_condition : float
        Warn (:class:`UnobservableWarning`, naming the direction) above this condition number of
        the information at the estimate.
    """
    m, H, s = _scalar_inputs(measured, reference_norm, noise_std, 4)
    b0 = (centred_bias(m, H, s, weighted=True) if initial_bias is None
          else as_vectors(initial_bias, "initial_bias") + 0 * m[..., 0, :])
    as_count(max_iterations, "max_iterations")
    tol = as_scalar(tolerance, "tolerance", positive=True)
    w = twostep_weights(H, s)

    def parts(b: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        d = m - b[..., None, :]
        r = np.sum(d * d, axis=-1) - H**2 - 3 * s**2
        return (4 * np.einsum("...ki,...kj,k->...ij", d, d, w), 2 * np.einsum("...ki,...k,k->...i", d, r, w),
                0.5 * np.sum(w * r * r, axis=-1))

    b = b0.copy()
    F, g, cost = parts(b)
    lam = np.full(cost.shape, 1e-3)
    grow = np.full(cost.shape, 2.0)
    it = 0
    while True:
        gn = np.linalg.solve(F, g[..., None])[..., 0]
        converged = np.sqrt(np.einsum("...i,...i->...", gn, g)) < tol
        active = ~converged & (lam < 1e16)
        if it == max_iterations or not np.any(active):
            break
        it += 1
        step = np.linalg.solve(F + lam[..., None, None] * np.eye(3) * F, g[..., None])[..., 0]
        step = np.where(active[..., None], step, 0.0)
        F1, g1, cost1 = parts(b + step)
        better = active & (cost1 < cost)
        predicted = np.einsum("...i,...i->...", step, g) - 0.5 * np.einsum("...i,...ij,...j->...", step, F, step)
        with np.errstate(divide="ignore", invalid="ignore"):
            gain = (cost - cost1) / predicted
        b = np.where(better[..., None], b + step, b)
        F = np.where(better[..., None, None], F1, F)
        g = np.where(better[..., None], g1, g)
        cost = np.where(better, cost1, cost)
        shrink = np.maximum(1 / 3, 1 - (2 * np.where(better, gain, 1.0) - 1) ** 3)
        lam = np.where(better, lam * shrink, np.where(active, lam * grow, lam))
        grow = np.where(better, 2.0, np.where(active, 2 * grow, grow))
    _warn_if_weak(F, ["b_x", "b_y", "b_z"], warn_condition, at="at the estimate")   # every trial of a batch
    if not np.all(converged):
        warnings.warn(f"the damped Gauss-Newton did not converge in {max_iterations} steps for "
                      f"{int(np.sum(~converged))} trial(s)", RuntimeWarning, stacklevel=2)
    return AttitudeIndependentBias(bias=b, covariance=np.linalg.inv(F), fisher_information=F, initial_bias=b0,
                                   iterations=it, converged=np.asarray(converged), cost=cost)


# --- the damped Gauss-Newton solver: Levenberg-Marquardt ---------------------------------------------------

@dataclass(frozen=True)
class DampedFit:
    """The result of :func:`levenberg_marquardt`.

    Attributes
    ----------
    x : numpy.ndarray, shape (p,)
        The parameters at the end.
    cost : float
        ``|rho(x)|^2 / 2`` there.
    jacobian : numpy.ndarray, shape (n, p)
        The Jacobian of the residuals there; ``J^T J`` is the Fisher information when the
        residuals are weighted by their standard deviations.
    cost_history : numpy.ndarray, shape (accepted steps + 1,)
        The cost at the start and after each accepted step: never increasing.
    iterations : int
        Steps tried, accepted or refused.
    converged : bool
        Whether the last Gauss-Newton step was below the tolerance.
    """

    x: NDArray[np.float64]
    cost: float
    jacobian: NDArray[np.float64] = dataclass_field(repr=False)
    cost_history: NDArray[np.float64] = dataclass_field(repr=False)
    iterations: int
    converged: bool


def levenberg_marquardt(residuals: Callable[[NDArray[np.float64]], tuple[ArrayLike, ArrayLike]], x0: ArrayLike, *,
                        tolerance: float = 1e-5, max_iterations: int = 100, damping: float = 1e-3) -> DampedFit:
    r"""Minimise :math:`\Phi(\mathbf x) = \frac12|\boldsymbol\rho(\mathbf x)|^2` by Levenberg-Marquardt.

    Each step :math:`\boldsymbol\delta` minimises the linearised cost
    :math:`\frac12|\boldsymbol\rho + J\boldsymbol\delta|^2` plus the damping
    :math:`\frac\lambda2|S\boldsymbol\delta|^2`, :math:`S = \operatorname{diag}(|J_{:,i}|)`
    (Marquardt's scaling, which makes the step independent of the parameters' units):
    :math:`(J^\mathsf{T}J + \lambda S^2)\boldsymbol\delta = -J^\mathsf{T}\boldsymbol\rho`, solved
    as the least-squares problem :math:`[J;\ \sqrt\lambda S]\,\boldsymbol\delta \approx
    [-\boldsymbol\rho;\ 0]` (no normal equations are formed). A step is taken only if it lowers
    :math:`\Phi`, so the cost never increases; then :math:`\lambda` shrinks the more, the closer
    the actual decrease came to the decrease the linearisation predicted (Nielsen's rule). A step
    that does not lower it is refused and :math:`\lambda` grows, 2, 4, 8 ... times, toward a short
    step down the scaled gradient, which lowers :math:`\Phi` once :math:`\lambda` is large enough,
    unless :math:`\mathbf x` is stationary.

    Parameters
    ----------
    residuals : callable
        ``residuals(x)`` -> ``(rho, J)``, shapes (n,) and (n, p): the residuals, each divided by
        its standard deviation, and their Jacobian.
    x0 : array_like, shape (p,)
        The start.
    tolerance : float
        Converged when the Gauss-Newton step :math:`\boldsymbol\delta_0` (the step with
        :math:`\lambda = 0`) would move x by less than this many standard deviations,
        :math:`|J\boldsymbol\delta_0| <` ``tolerance`` (with weighted residuals, :math:`J^\mathsf{T}J`
        is the information, so :math:`|J\boldsymbol\delta_0|` is the step's length in standard
        deviations). Below about 1e-6 the cost's rounding hides the decrease.
    max_iterations : int
        Steps tried, accepted or refused, before giving up.
    damping : float
        The first :math:`\lambda`.
    """
    x = as_float_array(x0, "x0")
    if x.ndim != 1:
        raise ValueError(f"x0 must have shape (p,); got {x.shape}")
    tol = as_scalar(tolerance, "tolerance", positive=True)
    lam = as_scalar(damping, "damping", positive=True)
    as_count(max_iterations, "max_iterations")

    def evaluate(at):
        rho, J = (np.asarray(a, dtype=float) for a in residuals(at))
        if rho.ndim != 1 or J.shape != (rho.size, at.size):
            raise ValueError(f"residuals(x) must return shapes (n,) and (n, {at.size}); "
                             f"got {rho.shape} and {J.shape}")
        return rho, J, 0.5 * float(rho @ rho)

    rho, J, cost = evaluate(x)
    if not np.isfinite(cost):
        raise ValueError("the residuals are not finite at x0")
    history, it, grow, converged = [cost], 0, 2.0, False
    while it < max_iterations and lam < 1e16:
        gauss_newton = np.linalg.lstsq(J, -rho, rcond=None)[0]
        if np.linalg.norm(J @ gauss_newton) < tol:
            converged = True
            break
        it += 1
        S = np.diag(np.sqrt(lam) * np.linalg.norm(J, axis=0))
        step = np.linalg.lstsq(np.vstack([J, S]), np.r_[-rho, np.zeros(x.size)], rcond=None)[0]
        rho_new, J_new, cost_new = evaluate(x + step)
        if cost_new < cost:                            # accept (NaN never is)
            predicted = cost - 0.5 * np.sum((rho + J @ step) ** 2)
            gain = (cost - cost_new) / predicted
            x, rho, J, cost = x + step, rho_new, J_new, cost_new
            history.append(cost)
            lam *= max(1 / 3, 1 - (2 * gain - 1) ** 3)
            grow = 2.0
        else:                                          # refuse: a shorter, steeper step
            lam *= grow
            grow *= 2
    return DampedFit(x=x, cost=cost, jacobian=J, cost_history=np.array(history), iterations=it,
                     converged=converged)
