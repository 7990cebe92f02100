r"""The three-axis magnetometer and its errors: the forward model and its exact inverse.

Defined in the chapter "Spacecraft magnetometers and their errors" (``book/sensors.md``).

The model, for a true field :math:`\mathbf B` in the sensor's body frame, is

.. math::

    \mathbf m = T\,\mathbf B + \mathbf b + \mathbf v, \qquad T = S\,N\,A,

with :math:`A` the soft-iron matrix, :math:`N` the non-orthogonality (rows: the sensing axes' unit
vectors, so :math:`N\mathbf B` holds the field's projections on them),
:math:`S = \operatorname{diag}(s_x, s_y, s_z)` the gains of the three sensing elements, :math:`\mathbf b`
the hard-iron bias and :math:`\mathbf v \sim \mathcal N(0, \sigma^2 I)` white noise. Field values
carry whatever unit the caller uses (gauss in the thesis); the bias and noise are in that unit.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite._validation import as_count, as_float_array, as_matrix, as_scalar, as_vectors, check_rng, rng_keyword

__all__ = [
    "SensorModel",
    "nonorthogonality_matrix",
    "measure",
    "correct",
    "sphere_directions",
]


def nonorthogonality_matrix(rho_rad: float, epsilon_rad: float, kappa_rad: float) -> NDArray[np.float64]:
    """The matrix whose rows are the unit vectors of non-orthogonal sensing axes.

    The x sensing axis is the body x axis; the y axis lies in the body x-y plane, tilted by
    ``rho_rad`` towards x; the z axis is tilted by ``epsilon_rad`` towards x and ``kappa_rad``
    towards y. All three angles zero give the identity.

    Parameters
    ----------
    rho_rad, epsilon_rad, kappa_rad : float
        Small misalignment angles, rad.

    Returns
    -------
    numpy.ndarray, shape (3, 3)
        Lower-triangular, each row of unit length.
    """
    r = as_scalar(rho_rad, "rho_rad")
    p = as_scalar(epsilon_rad, "epsilon_rad")
    lam = as_scalar(kappa_rad, "kappa_rad")
    return np.array(
        [
            [1.0, 0.0, 0.0],
            [np.sin(r), np.cos(r), 0.0],
            [np.sin(p) * np.cos(lam), np.sin(lam), np.cos(p) * np.cos(lam)],
        ]
    )


def _three_vector(value: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = as_float_array(value, name)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,); got shape {arr.shape}")
    return arr


@dataclass(frozen=True, eq=False)
class SensorModel:
    """The errors of one three-axis magnetometer.

    Parameters
    ----------
    bias : array_like, shape (3,)
        Hard-iron bias b, in the field unit.
    scale : array_like, shape (3,)
        Scale factors (s_x, s_y, s_z), dimensionless, each positive; 1 is a perfect axis.
    misalignment_rad : array_like, shape (3,)
        Non-orthogonality angles (rho, epsilon, kappa), rad; see :func:`nonorthogonality_matrix`.
    soft_iron : array_like, shape (3, 3)
        Soft-iron matrix A (identity: none). Must be invertible.
    noise_std : float
        Standard deviation of the white measurement noise per axis, in the field unit.

    Two models compare equal only if they are the same object (they hold arrays).
    """

    bias: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    scale: NDArray[np.float64] = field(default_factory=lambda: np.ones(3))
    misalignment_rad: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    soft_iron: NDArray[np.float64] = field(default_factory=lambda: np.eye(3))
    noise_std: float = 0.0

    def __post_init__(self) -> None:
        bias = _three_vector(self.bias, "bias")
        scale = _three_vector(self.scale, "scale")
        if np.any(scale <= 0):
            raise ValueError(f"scale factors must be positive; got {scale}")
        angles = _three_vector(self.misalignment_rad, "misalignment_rad")
        if np.any(np.abs(angles) >= np.pi / 4):
            raise ValueError("misalignment_rad must be small angles, |angle| < pi/4 rad")
        soft = as_matrix(self.soft_iron, "soft_iron")
        noise = as_scalar(self.noise_std, "noise_std")
        if noise < 0:
            raise ValueError(f"noise_std must be >= 0; got {noise}")
        for name, value in [("bias", bias), ("scale", scale), ("misalignment_rad", angles), ("soft_iron", soft)]:
            value = value.copy()
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, "noise_std", noise)
        if np.linalg.cond(self.matrix) > 1e8:
            raise ValueError("the error matrix S N A is singular: check scale and soft_iron")

    @property
    def matrix(self) -> NDArray[np.float64]:
        """The combined linear error T = S N A, shape (3, 3): soft iron bends the
        field, each sensing axis projects it, each element applies its own gain."""
        n = nonorthogonality_matrix(*self.misalignment_rad)
        return np.diag(self.scale) @ n @ self.soft_iron


@rng_keyword(2)
def measure(
    field_true: ArrayLike,
    model: SensorModel,
    *,
    rng: np.random.Generator | None = None,
) -> NDArray[np.float64]:
    """What the magnetometer reads for a true field: m = T B + b + v.

    Parameters
    ----------
    field_true : array_like, shape (..., 3)
        True field in the sensor's body frame, in the field unit of ``model``.
    model : SensorModel
        The sensor's errors.
    rng : numpy.random.Generator, optional
        Source of the noise v. Required when ``model.noise_std > 0``.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        The measurements.
    """
    b = as_vectors(field_true, "field_true")
    if not isinstance(model, SensorModel):
        raise TypeError(f"model must be a SensorModel; got {type(model).__name__}")
    out = b @ model.matrix.T + model.bias
    if model.noise_std > 0:
        if not isinstance(rng, np.random.Generator):
            raise TypeError(
                "rng must be a numpy.random.Generator when model.noise_std > 0"
            )
        out = out + rng.normal(0.0, model.noise_std, size=out.shape)
    return out


def correct(measured: ArrayLike, model: SensorModel) -> NDArray[np.float64]:
    """Invert the error model: B = T^-1 (m - b). Exact when the measurement has no
    noise.

    Parameters
    ----------
    measured : array_like, shape (..., 3)
        Magnetometer readings, in the field unit of ``model``.
    model : SensorModel
        The (estimated) errors to remove.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        The corrected field; the noise passes through as T^-1 v.
    """
    m = as_vectors(measured, "measured")
    if not isinstance(model, SensorModel):
        raise TypeError(f"model must be a SensorModel; got {type(model).__name__}")
    return np.linalg.solve(
        model.matrix, (m - model.bias).reshape(-1, 3).T
    ).T.reshape(m.shape)


@rng_keyword(1)
def sphere_directions(n_directions: int, *, rng: np.random.Generator) -> NDArray[np.float64]:
    """``n_directions`` unit vectors drawn uniformly on the sphere, shape (n_directions, 3)."""
    n = as_count(n_directions, "n_directions")
    check_rng(rng)
    v = rng.normal(size=(int(n), 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)
