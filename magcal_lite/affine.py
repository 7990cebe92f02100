"""The least-squares affine map, batched: the closed form that a linear network's training
tends to.

Defined in the chapter "Neural networks and the ANN heading calibration" (``book/ann_heading.md``):
a network whose activations are all linear computes an affine map of its inputs, and trained to
convergence on a squared error it is this fit. :mod:`magcal_lite.ann_calibration` uses it as the
reference of the ANN heading calibration, and the comparison as the ANN's 3-D form; its names
are importable from there too.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite._validation import as_float_array

__all__ = ["affine_lstsq", "apply_affine"]


def affine_lstsq(
    inputs: ArrayLike, targets: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Least-squares affine map ``targets ~ inputs @ A + c``, batched over leading
    axes.

    Each fit is solved by ``numpy.linalg.lstsq`` on the design matrix ``[inputs, 1]``
    (an orthogonal factorisation), never by forming the normal equations, whose
    condition number is the square of the design's (see the least-squares chapter).

    Parameters
    ----------
    inputs : array_like, shape (..., n, d_in)
    targets : array_like, shape (..., n, d_out)

    Returns
    -------
    (A, c) : shapes (..., d_in, d_out) and (..., d_out)

    Raises
    ------
    ValueError
        If the shapes do not match, or if a fit is not determined (fewer than
        ``d_in + 1`` samples, or inputs that lie on a line or a point, so that
        ``[inputs, 1]`` has rank below ``d_in + 1``).
    """
    x, t = as_float_array(inputs, "inputs"), as_float_array(targets, "targets")
    if x.ndim < 2 or t.ndim != x.ndim or x.shape[:-1] != t.shape[:-1]:
        raise ValueError(
            f"inputs {x.shape} and targets {t.shape} must be (..., n, d) with the "
            "same n"
        )
    n, d_in, d_out = x.shape[-2], x.shape[-1], t.shape[-1]
    batch = x.shape[:-2]
    design = np.concatenate([x, np.ones(x.shape[:-1] + (1,))], axis=-1).reshape(
        -1, n, d_in + 1
    )
    rhs = t.reshape(-1, n, d_out)
    coef = np.empty((design.shape[0], d_in + 1, d_out))
    for k in range(design.shape[0]):
        coef[k], _, rank, _ = np.linalg.lstsq(design[k], rhs[k], rcond=None)
        if rank < d_in + 1:
            raise ValueError(
                f"the affine fit is not determined: [inputs, 1] of fit {k} has rank "
                f"{rank}, needs {d_in + 1} "
                f"(at least {d_in + 1} samples that do not lie on a line)"
            )
    coef = coef.reshape(batch + (d_in + 1, d_out))
    return coef[..., :-1, :], coef[..., -1, :]


def apply_affine(inputs: ArrayLike, a: ArrayLike, c: ArrayLike) -> NDArray[np.float64]:
    """``inputs @ a + c`` (batched as :func:`affine_lstsq` returns them)."""
    return as_float_array(inputs, "inputs") @ as_float_array(a, "a") + as_float_array(c, "c")[..., None, :]
