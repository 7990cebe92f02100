r"""Least squares: the line fit, the magnetometer bias with the attitude known or measured, and its limits.

Defined in the chapter "Least squares, the bias estimate and its limit" (``book/least_squares.md``).

Thesis §4.1 (eqs. 4.1-4.6, the straight line) and §5.2.1 (eqs. 5.2-5.4, the bias when the
attitude is known), and the bounds that any bias estimator is measured against:

* :func:`fit_line` -- ``y ~ a + b x`` by the normal equations (4.4)-(4.6);
* :func:`estimate_bias` -- eq. 5.4, ``b = (sum m - sum A M) / n``, with covariance sigma^2/n I;
* :func:`attitude_error_effect` -- what erroneous Euler angles do to eq. 5.4, to first order;
* :func:`crlb_bias` -- the Cramér-Rao lower bound of the bias, attitude known or unknown;
* :func:`crlb_bias_attitude_measured` -- the bound when the attitude is measured with known
  noise, between those two; :func:`estimate_bias_attitude_weighted` attains it to first order;
* :func:`weak_direction` -- the least-observed direction of an information matrix.

The geometry, :func:`euler_321_dcm` and :func:`field_attitude_jacobian`, is that of
:mod:`magcal_lite.rotations`. The attitude-independent ("scalar checking") estimators of Alonso &
Shuster and Crassidis et al. are in :mod:`magcal_lite.scalar_calibration` (the bias alone, and
the damped Gauss-Newton solver :func:`~magcal_lite.scalar_calibration.levenberg_marquardt`) and
:mod:`magcal_lite.full_calibration` (bias and D, the ellipsoid fit); their names are importable
from here too.

Measurement model throughout: ``m_k = A_k M_k + b + v_k`` with ``v_k ~ N(0, sigma^2 I)``. Field
values carry the caller's unit (gauss where the thesis is rerun, nT elsewhere); ``noise_std`` and
the results are in that unit; angles are in rad.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite._validation import as_count, as_float_array, as_scalar, as_vectors
from magcal_lite.rotations import euler_321_dcm, field_attitude_jacobian

__all__ = [
    "LineFit",
    "fit_line",
    "solve_least_squares",
    "euler_321_dcm",
    "field_attitude_jacobian",
    "BiasEstimate",
    "estimate_bias",
    "AttitudeErrorEffect",
    "attitude_error_effect",
    "crlb_bias",
    "fisher_information_bias",
    "crlb_bias_attitude_measured",
    "estimate_bias_attitude_weighted",
    "WeakDirection",
    "weak_direction",
]

#: The attitude-free names, importable from here, by the module that defines them.
_MOVED: dict[str, tuple[str, ...]] = {
    "magcal_lite.scalar_calibration": (
        "UnobservableWarning", "centred_bias", "twostep_weights", "AttitudeIndependentBias", "scalar_residuals",
        "estimate_bias_attitude_independent", "DampedFit", "levenberg_marquardt"),
    "magcal_lite.full_calibration": (
        "EllipsoidFitWarning", "FULL_PARAMETER_NAMES", "FullCalibration", "symmetric_from_vector",
        "full_calibration_residuals", "estimate_full_calibration", "EllipsoidFit", "fit_ellipsoid"),
}


def __getattr__(name: str) -> Any:
    """``lsq.centred_bias`` and the other attitude-independent names, from their own modules."""
    for module, names in _MOVED.items():
        if name in names:
            return getattr(importlib.import_module(module), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# --- eqs. 4.1-4.6: the straight line -------------------------------------------------------------

@dataclass(frozen=True)
class LineFit:
    """A least-squares line ``y = intercept + slope * x`` (thesis: ``y = a + b x``).

    Unpacks as ``a, b = fit_line(x, y)``.
    """

    intercept: float
    slope: float

    def __iter__(self) -> Iterator[float]:
        yield self.intercept
        yield self.slope

    def __call__(self, x: ArrayLike) -> NDArray[np.float64]:
        """The line's value at ``x``."""
        return self.intercept + self.slope * as_float_array(x, "x")


def fit_line(x: ArrayLike, y: ArrayLike) -> LineFit:
    r"""Fit ``y = a + b x`` by least squares, thesis eqs. 4.4-4.6.

    .. math::

        b = \frac{n\sum x_j y_j - \sum x_j \sum y_j}
                 {n \sum x_j^2 - (\sum x_j)^2}, \qquad
        a = \bar y - b\,\bar x

    (the thesis prints ``a = ybar + b xbar``; the sign is wrong). The sums are formed
    about the means, which is algebraically the same and loses less to rounding.

    Parameters
    ----------
    x, y : array_like, shape (n,)
        The data, n >= 2, with at least two distinct ``x``.

    Returns
    -------
    LineFit
        Intercept ``a`` and slope ``b``.
    """
    x = as_float_array(x, "x")
    y = as_float_array(y, "y")
    if x.ndim != 1 or y.shape != x.shape:
        raise ValueError(
            f"x and y must be 1-D of the same length; got shapes {x.shape} and "
            f"{y.shape}"
        )
    if x.size < 2:
        raise ValueError(f"a line needs at least 2 points; got {x.size}")
    dx = x - x.mean()
    sxx = float(dx @ dx)
    if sxx <= 1e-14 * max(1.0, float(np.abs(x).max())) ** 2 * x.size:
        raise ValueError(
            "x must hold at least two distinct values: with one x the slope is "
            "undetermined"
        )
    slope = float(dx @ (y - y.mean())) / sxx
    return LineFit(intercept=float(y.mean() - slope * x.mean()), slope=slope)


def solve_least_squares(X: ArrayLike, y: ArrayLike, *, rcond: float = 1e-12) -> NDArray[np.float64]:
    """Minimise ``|X theta - y|`` with ``numpy.linalg.lstsq`` (an SVD, never ``inv(X^T X)``).

    Raises ValueError when ``X`` is rank deficient at tolerance ``rcond`` (relative to its largest
    singular value), naming the unobservable combination of columns.
    """
    X = as_float_array(X, "X")
    y = as_float_array(y, "y")
    if X.ndim != 2 or y.ndim != 1 or X.shape[0] != y.shape[0]:
        raise ValueError(f"X must be (n, p) and y (n,); got {X.shape} and {y.shape}")
    theta, _, rank, sv = np.linalg.lstsq(X, y, rcond=rcond)
    if rank < X.shape[1]:
        _, _, vt = np.linalg.svd(X)
        raise ValueError(f"X is rank deficient ({rank} < {X.shape[1]} columns): the combination "
                         f"{np.round(vt[-1], 3)} of the parameters is unobservable")
    return theta


# --- eqs. 5.2-5.4: the bias with the attitude known ------------------------------------------------

@dataclass(frozen=True)
class BiasEstimate:
    """The bias of eq. 5.4 and, when the noise is known, its covariance.

    Attributes
    ----------
    bias : numpy.ndarray, shape (..., 3)
        Estimated bias, field unit (one per trial when ``measured`` had leading trial axes).
    covariance : numpy.ndarray, shape (3, 3) or (..., 3, 3), or None
        Its covariance, field unit squared: ``noise_std**2 / n * I`` for eq. 5.4 (None without
        ``noise_std``); per trial for :func:`estimate_bias_attitude_weighted`.
    n_samples : int
        Samples per estimate.
    """

    bias: NDArray[np.float64]
    covariance: NDArray[np.float64] | None
    n_samples: int


def estimate_bias(measured: ArrayLike, dcm: ArrayLike, reference: ArrayLike,
                  noise_std: float | None = None) -> BiasEstimate:
    r"""The magnetometer bias by least squares with the attitude known, thesis eq.
    5.4.

    Model (5.2): :math:`\mathbf m_k = A_k\mathbf M_k + \mathbf b + \mathbf v_k`.
    Minimising
    :math:`\sum_k |\mathbf m_k - A_k\mathbf M_k - \mathbf b|^2` (5.3) gives

    .. math:: \hat{\mathbf b}
              = \frac1n\Big(\sum_k \mathbf m_k - \sum_k A_k \mathbf M_k\Big),

    the sample mean of the residual, with covariance :math:`\sigma^2/n\,I` for white
    noise.

    Parameters
    ----------
    measured : array_like, shape (..., n, 3)
        Magnetometer readings in the body frame; leading axes are independent trials.
    dcm : array_like, shape (n, 3, 3)
        Direction cosine matrices A_k, reference (orbit) frame to body frame.
    reference : array_like, shape (n, 3)
        Reference field M_k in the orbit frame, same unit as ``measured``.
    noise_std : float, optional
        Noise standard deviation per axis; gives the covariance.
    """
    m = as_vectors(measured, "measured")
    A = as_float_array(dcm, "dcm")
    M = as_vectors(reference, "reference")
    if m.ndim < 2:
        raise ValueError(f"measured must have shape (..., n, 3); got {m.shape}")
    n = m.shape[-2]
    if M.shape != (n, 3):
        raise ValueError(
            f"reference must have shape ({n}, 3) to match measured {m.shape}; got "
            f"{M.shape}"
        )
    if A.shape != (n, 3, 3):
        raise ValueError(
            f"dcm must have shape ({n}, 3, 3) to match measured {m.shape}; got "
            f"{A.shape}"
        )
    orth = np.abs(A @ np.swapaxes(A, -1, -2) - np.eye(3)).max()
    if orth > 1e-6:
        raise ValueError(
            "dcm must hold rotation matrices (A A^T = I); the worst deviates by "
            f"{orth:.2g}"
        )
    if n < 1:
        raise ValueError("measured must hold at least one sample")
    predicted = np.einsum("kij,kj->ki", A, M)
    bias = (m.sum(axis=-2) - predicted.sum(axis=0)) / n
    cov = None
    if noise_std is not None:
        cov = as_scalar(noise_std, "noise_std", positive=True) ** 2 / n * np.eye(3)
    return BiasEstimate(bias=bias, covariance=cov, n_samples=n)


@dataclass(frozen=True)
class AttitudeErrorEffect:
    """First-order effect of Euler-angle errors on the bias of eq. 5.4.

    Attributes
    ----------
    bias : numpy.ndarray, shape (3,)
        Extra bias ``-(1/n) sum_k J_k mu``, field unit, for a constant angle error ``mu``.
    covariance : numpy.ndarray, shape (3, 3)
        Total covariance ``sigma_v^2/n I + sigma_a^2/n^2 sum_k J_k J_k^T``, field unit squared.
    attitude_covariance : numpy.ndarray, shape (3, 3)
        The second term alone.
    """

    bias: NDArray[np.float64]
    covariance: NDArray[np.float64]
    attitude_covariance: NDArray[np.float64]


def attitude_error_effect(jacobian: ArrayLike, noise_std: float, angle_error_std_rad: float,
                          angle_error_mean_rad: ArrayLike = (0.0, 0.0, 0.0)) -> AttitudeErrorEffect:
    r"""Bias and covariance of eq. 5.4 when ``A`` is evaluated at erroneous Euler angles.

    With :math:`\hat\alpha_k = \alpha_k + \boldsymbol\mu + \boldsymbol\epsilon_k`,
    :math:`\boldsymbol\epsilon_k \sim \mathcal N(0, \sigma_a^2 I)` independent of the noise,
    :math:`\hat{\mathbf b} - \mathbf b \approx \bar{\mathbf v} - \frac1n\sum_k J_k(\boldsymbol\mu +
    \boldsymbol\epsilon_k)` to first order, ``J_k`` from :func:`field_attitude_jacobian`.
    """
    J = as_float_array(jacobian, "jacobian")
    if J.ndim != 3 or J.shape[1:] != (3, 3):
        raise ValueError(f"jacobian must have shape (n, 3, 3); got {J.shape}")
    sv = as_scalar(noise_std, "noise_std", positive=True)
    sa = as_scalar(angle_error_std_rad, "angle_error_std_rad")
    if sa < 0:
        raise ValueError(f"angle_error_std_rad must be >= 0; got {sa}")
    mu = as_float_array(angle_error_mean_rad, "angle_error_mean_rad")
    if mu.shape != (3,):
        raise ValueError(f"angle_error_mean_rad must have shape (3,); got {mu.shape}")
    n = J.shape[0]
    att = sa**2 / n**2 * np.einsum("kij,klj->il", J, J)
    return AttitudeErrorEffect(bias=-J.mean(axis=0) @ mu, covariance=sv**2 / n * np.eye(3) + att,
                               attitude_covariance=att)


# --- the Cramér-Rao bound and the weak direction --------------------------------------------------

def fisher_information_bias(noise_std: float, *, n_samples: int | None = None,
                            field_body: ArrayLike | None = None) -> NDArray[np.float64]:
    r"""Fisher information of the bias, (3, 3), in 1/(field unit)^2.

    Attitude known (``n_samples``): each reading carries :math:`I/\sigma^2`, so
    :math:`F = n I/\sigma^2`. Attitude unknown (``field_body``, the true body-frame field
    :math:`\mathbf B_k`, (n, 3)): only :math:`|\mathbf B_k|` is known, the direction is a nuisance
    parameter, and each reading informs the bias only along :math:`\hat{\mathbf B}_k`:
    :math:`F = \sigma^{-2}\sum_k \hat{\mathbf B}_k\hat{\mathbf B}_k^\mathsf{T}`.
    """
    s = as_scalar(noise_std, "noise_std", positive=True)
    if (n_samples is None) == (field_body is None):
        raise ValueError("give exactly one of n_samples (attitude known) and field_body (attitude unknown)")
    if n_samples is not None:
        return as_count(n_samples, "n_samples") / s**2 * np.eye(3)
    B = as_vectors(field_body, "field_body")
    if B.ndim != 2:
        raise ValueError(f"field_body must have shape (n, 3); got {B.shape}")
    norm = np.linalg.norm(B, axis=1, keepdims=True)
    if np.any(norm == 0):
        raise ValueError("field_body must not contain zero vectors")
    u = B / norm
    return u.T @ u / s**2


def crlb_bias(noise_std: float, *, n_samples: int | None = None,
              field_body: ArrayLike | None = None) -> NDArray[np.float64]:
    """Cramér-Rao lower bound on the covariance of any unbiased bias estimator, (3, 3).

    The inverse of :func:`fisher_information_bias`: ``noise_std**2 / n * I`` with the attitude
    known (``n_samples``), ``sigma^2 (sum_k Bhat_k Bhat_k^T)^-1`` without it (``field_body``).
    Raises ValueError when the information is singular (a direction is unobservable).
    """
    F = fisher_information_bias(noise_std, n_samples=n_samples, field_body=field_body)
    w, V = np.linalg.eigh(F)
    if w[0] <= 1e-12 * w[-1]:
        raise ValueError(f"the Fisher information is singular: the bias along {np.round(V[:, 0], 3)} "
                         "is unobservable from these data")
    return (V / w) @ V.T


def _measured_attitude_covariances(noise_std: float, attitude_jacobian: ArrayLike,
                                   attitude_std_rad: ArrayLike) -> NDArray[np.float64]:
    """C_k = sigma^2 I + J_k S_a J_k^T, shape (..., n, 3, 3): the covariance of one residual of eq. 5.4."""
    s = as_scalar(noise_std, "noise_std", positive=True)
    J = as_float_array(attitude_jacobian, "attitude_jacobian")
    if J.ndim < 3 or J.shape[-2:] != (3, 3):
        raise ValueError(f"attitude_jacobian must have shape (..., n, 3, 3), d(A M_k)/d(angles); got {J.shape}")
    sa = as_float_array(attitude_std_rad, "attitude_std_rad")
    if sa.shape not in ((), (3,)) or np.any(sa < 0):
        raise ValueError(f"attitude_std_rad must be one or three standard deviations >= 0 (rad); got {sa}")
    return s**2 * np.eye(3) + np.einsum("...ij,j,...kj->...ik", J, np.broadcast_to(sa**2, (3,)), J)


def crlb_bias_attitude_measured(noise_std: float, attitude_jacobian: ArrayLike,
                                attitude_std_rad: ArrayLike) -> NDArray[np.float64]:
    r"""Cramér-Rao bound on the bias when the attitude is *measured* with known
    noise, (..., 3, 3).

    Model: :math:`\mathbf m_k = A(\boldsymbol\alpha_k)\mathbf M_k + \mathbf b +
    \mathbf v_k` and :math:`\tilde{\boldsymbol\alpha}_k = \boldsymbol\alpha_k +
    \boldsymbol\epsilon_k`, with :math:`\mathbf v_k \sim \mathcal N(0, \sigma^2 I)`,
    :math:`\boldsymbol\epsilon_k \sim \mathcal N(0, S_a)`, :math:`S_a =
    \operatorname{diag}(\sigma_a^2)`, all independent, and the true angles
    :math:`\boldsymbol\alpha_k` unknown (3n nuisance parameters, no dynamics linking
    them). Eliminating them from the Fisher information leaves

    .. math:: F = \sum_k \big(\sigma^2 I + J_k S_a J_k^\mathsf{T}\big)^{-1}, \qquad
              J_k = \partial (A\mathbf M_k)/\partial\boldsymbol\alpha ,

    which runs from the attitude-known :math:`nI/\sigma^2` (:math:`S_a = 0`) to the
    attitude-unknown :math:`\sigma^{-2}\sum_k\hat{\mathbf B}_k\hat{\mathbf
    B}_k^\mathsf{T}` (as :math:`S_a \to \infty`, the columns of :math:`J_k` spanning
    the plane across :math:`\mathbf B_k`). A filter that also uses a model of the
    attitude's motion knows more than this model and is not bound by it.

    Parameters
    ----------
    noise_std : float
        Magnetometer noise sigma per axis, field unit.
    attitude_jacobian : array_like, shape (..., n, 3, 3)
        :math:`J_k`, column j the derivative of the body-frame field by angle j
        (field unit/rad), e.g. :func:`field_attitude_jacobian`; leading axes are
        separate runs.
    attitude_std_rad : float or array_like, shape (3,)
        Standard deviation of the measured angles' errors (rad), one or one per
        angle.
    """
    F = np.linalg.inv(
        _measured_attitude_covariances(
            noise_std, attitude_jacobian, attitude_std_rad
        )
    ).sum(axis=-3)
    return np.linalg.inv(F)


def estimate_bias_attitude_weighted(measured: ArrayLike, dcm: ArrayLike, reference: ArrayLike, noise_std: float,
                                    attitude_jacobian: ArrayLike, attitude_std_rad: ArrayLike) -> BiasEstimate:
    r"""Eq. 5.4 weighted for a measured attitude: it attains :func:`crlb_bias_attitude_measured` to first order.

    Each residual :math:`\mathbf r_k = \mathbf m_k - A(\tilde{\boldsymbol\alpha}_k)\mathbf M_k
    \approx \mathbf b + \mathbf v_k - J_k\boldsymbol\epsilon_k` has covariance
    :math:`C_k = \sigma^2 I + J_k S_a J_k^\mathsf{T}`; weighted least squares gives
    :math:`\hat{\mathbf b} = (\sum_k C_k^{-1})^{-1}\sum_k C_k^{-1}\mathbf r_k`, with covariance
    :math:`(\sum_k C_k^{-1})^{-1}`. Eq. 5.4 is the special case of equal :math:`C_k`.

    Parameters
    ----------
    measured : array_like, shape (..., n, 3)
    dcm : array_like, shape (..., n, 3, 3)
        A at the *measured* angles.
    reference : array_like, shape (n, 3)
    noise_std, attitude_jacobian, attitude_std_rad
        As for :func:`crlb_bias_attitude_measured` (the Jacobian may be taken at the measured angles).
    """
    m = as_vectors(measured, "measured")
    A = as_float_array(dcm, "dcm")
    M = as_vectors(reference, "reference")
    if m.ndim < 2 or A.shape != m.shape + (3,) or M.shape != m.shape[-2:]:
        raise ValueError(f"measured (..., n, 3), dcm (..., n, 3, 3) and reference (n, 3) must agree; got "
                         f"{m.shape}, {A.shape} and {M.shape}")
    W = np.linalg.inv(_measured_attitude_covariances(noise_std, attitude_jacobian, attitude_std_rad))
    if W.shape[-3:] != A.shape[-3:] or W.shape[:-3] not in ((), m.shape[:-2]):
        raise ValueError(f"attitude_jacobian must have shape {A.shape} or {A.shape[-3:]}; got {W.shape}")
    r = m - np.einsum("...kij,kj->...ki", A, M)
    cov = np.linalg.inv(W.sum(axis=-3))
    bias = np.einsum("...ij,...j->...i", cov, np.einsum("...kij,...kj->...i", W, r))
    return BiasEstimate(bias=bias, covariance=cov, n_samples=m.shape[-2])


@dataclass(frozen=True)
class WeakDirection:
    """The least-observed direction of an information matrix.

    Attributes
    ----------
    direction : numpy.ndarray, shape (p,)
        Unit eigenvector of the smallest eigenvalue (sign fixed: largest component positive).
    eigenvalues : numpy.ndarray, shape (p,)
        All eigenvalues, ascending.
    condition : float
        Largest over smallest eigenvalue (inf when singular).
    """

    direction: NDArray[np.float64]
    eigenvalues: NDArray[np.float64]
    condition: float


def weak_direction(information: ArrayLike) -> WeakDirection:
    """Eigen-decompose a symmetric information matrix and return its weakest direction."""
    F = as_float_array(information, "information")
    if F.ndim != 2 or F.shape[0] != F.shape[1]:
        raise ValueError(f"information must be a square matrix; got shape {F.shape}")
    if not np.allclose(F, F.T, rtol=1e-10, atol=1e-12 * np.abs(F).max()):
        raise ValueError("information must be symmetric")
    w, V = np.linalg.eigh(F)
    d = V[:, 0] * np.sign(V[np.argmax(np.abs(V[:, 0])), 0])
    cond = float(w[-1] / w[0]) if w[0] > 0 else float("inf")
    return WeakDirection(direction=d, eigenvalues=w, condition=cond)
