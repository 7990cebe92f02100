r"""Attitude from vector measurements: TRIAD, Wahba's problem (SVD and q-method), the attitude
covariance, and the error between two attitudes.

Defined in the chapter "What a calibrated magnetometer is for: attitude, and the error budget"
(``book/attitude_determination.md``).

Conventions (those of Markley & Crassidis, *Fundamentals of Spacecraft Attitude Determination
and Control*, 2014):

* The **attitude matrix** :math:`A` maps reference-frame components to body-frame components,
  :math:`\mathbf b = A\mathbf r` (the direction cosine matrix, body from reference). In the
  course the reference frame is the orbit frame of eq. 2.1.
* **Quaternions are scalar last**, :math:`\mathbf q = [q_1, q_2, q_3, q_4] =
  [\hat{\mathbf e}\sin(\vartheta/2), \cos(\vartheta/2)]`, with
  :math:`A(\mathbf q) = (q_4^2 - |\mathbf q_{1:3}|^2) I + 2\mathbf q_{1:3}\mathbf q_{1:3}^\mathsf{T}
  - 2 q_4 [\mathbf q_{1:3}\times]`. Returned quaternions have :math:`q_4 \ge 0`. (SciPy's
  ``Rotation.from_quat`` uses the same storage order but an active rotation, so
  ``quaternion_to_dcm(q)`` equals ``Rotation.from_quat(q).inv().as_matrix()``.)
* **Small attitude errors** are rotation vectors :math:`\delta\boldsymbol\vartheta` in the body
  frame with :math:`A_{\text{est}} = \exp(-[\delta\boldsymbol\vartheta\times])\,A_{\text{true}}`.

Every function is vectorised over leading axes: ``body`` of shape ``(..., n, 3)`` holds ``n``
observations for each leading index. Vectors are normalised to unit length: the weights alone set
each observation's influence. Bad input (NaN, wrong shapes, negative weights, zero vectors, fewer
than two non-parallel directions) raises ``ValueError`` naming the argument.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite._validation import as_float_array, as_vectors, check_rng, rng_keyword
from magcal_lite.rotations import skew

__all__ = [
    "triad",
    "attitude_profile_matrix",
    "wahba_loss",
    "wahba_svd",
    "davenport_matrix",
    "q_method",
    "quaternion_to_dcm",
    "attitude_error_deg",
    "attitude_error_vector",
    "attitude_information",
    "attitude_covariance",
    "perturb_directions",
]

#: Two directions count as parallel when the sine of their angle is below this.
PARALLEL_TOLERANCE: float = 1e-6


def _unit(v: NDArray[np.float64], name: str) -> NDArray[np.float64]:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(norm == 0):
        raise ValueError(f"{name} holds a zero vector, whose direction is undefined")
    return v / norm


def _rotations(value: ArrayLike, name: str) -> NDArray[np.float64]:
    A = as_float_array(value, name)
    if A.ndim < 2 or A.shape[-2:] != (3, 3):
        raise ValueError(f"{name} must have shape (..., 3, 3); got shape {A.shape}")
    orth = np.abs(A @ np.swapaxes(A, -1, -2) - np.eye(3)).max(initial=0.0)
    if orth > 1e-6 or np.any(np.linalg.det(A) < 0):
        raise ValueError(f"{name} must hold proper rotation matrices (A A^T = I, det A = +1); "
                         f"the worst deviates from orthogonality by {orth:.2g}")
    return A


def triad(
    b1: ArrayLike, b2: ArrayLike, r1: ArrayLike, r2: ArrayLike
) -> NDArray[np.float64]:
    r"""The TRIAD attitude matrix from two vector pairs (Black 1964; Shuster & Oh
    1981).

    Two orthonormal triads are built from the body vectors and from the reference
    vectors,

    .. math::

        \mathbf t_1 = \hat{\mathbf v}_1,\quad
        \mathbf t_2 = \frac{\mathbf v_1\times\mathbf v_2}
                           {|\mathbf v_1\times\mathbf v_2|},\quad
        \mathbf t_3 = \mathbf t_1\times\mathbf t_2,

    and :math:`A = [\mathbf t_{1b}\ \mathbf t_{2b}\ \mathbf t_{3b}]\, [\mathbf
    t_{1r}\ \mathbf t_{2r}\ \mathbf t_{3r}]^\mathsf{T}`. The first pair is matched
    exactly (:math:`A\hat{\mathbf r}_1 = \hat{\mathbf b}_1`); the second only fixes
    the rotation about it. Put the more accurate sensor first.

    Parameters
    ----------
    b1, b2 : array_like, shape (..., 3)
        The primary and secondary vectors measured in the body frame (any length, not
        zero).
    r1, r2 : array_like, shape (..., 3)
        The same two vectors in the reference frame.

    Returns
    -------
    numpy.ndarray, shape (..., 3, 3)
        A, body from reference (b = A r).
    """
    names = ("b1", "b2", "r1", "r2")
    vecs = [_unit(as_vectors(v, n), n) for v, n in zip((b1, b2, r1, r2), names)]
    try:
        vecs = np.broadcast_arrays(*vecs)
    except ValueError:
        raise ValueError(
            "b1, b2, r1, r2 must broadcast together; got shapes "
            f"{[v.shape for v in vecs]}"
        ) from None

    def frame(
        v1: NDArray[np.float64], v2: NDArray[np.float64], pair: str
    ) -> NDArray[np.float64]:
        c = np.cross(v1, v2)
        s = np.linalg.norm(c, axis=-1, keepdims=True)
        if np.any(s < PARALLEL_TOLERANCE):
            raise ValueError(
                f"{pair} are parallel (or anti-parallel) in "
                f"{int(np.sum(s < PARALLEL_TOLERANCE))} case(s):"
                " two non-parallel vectors are needed to fix an attitude"
            )
        t2 = c / s
        return np.stack([v1, t2, np.cross(v1, t2)], axis=-1)  # columns t1, t2, t3

    body = frame(vecs[0], vecs[1], "b1 and b2")
    ref = frame(vecs[2], vecs[3], "r1 and r2")
    return body @ np.swapaxes(ref, -1, -2)


def _observations(body: ArrayLike, reference: ArrayLike, weights: ArrayLike | None
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Unit body and reference vectors (..., n, 3) and weights (..., n), checked and broadcast."""
    b = as_vectors(body, "body")
    r = as_vectors(reference, "reference")
    if b.ndim < 2 or r.ndim < 2:
        raise ValueError(f"body and reference must have shape (..., n, 3); got {b.shape} and {r.shape}")
    if b.shape[-2] != r.shape[-2]:
        raise ValueError(f"body has {b.shape[-2]} vectors but reference has {r.shape[-2]}: they must pair up")
    if b.shape[-2] < 2:
        raise ValueError(f"body must hold at least two vectors, shape (..., n >= 2, 3); got {b.shape}")
    n = b.shape[-2]
    w = np.ones(n) if weights is None else as_float_array(weights, "weights")
    if w.ndim < 1 or w.shape[-1] != n:
        raise ValueError(f"weights must have shape (..., {n}), one per vector pair; got {w.shape}")
    if np.any(w < 0):
        raise ValueError(f"weights must be >= 0; {int(np.sum(w < 0))} are negative")
    try:
        lead = np.broadcast_shapes(b.shape[:-2], r.shape[:-2], w.shape[:-1])
    except ValueError:
        raise ValueError(f"the leading axes of body {b.shape}, reference {r.shape} and weights {w.shape} "
                         "do not broadcast") from None
    b = np.broadcast_to(_unit(b, "body"), lead + (n, 3))
    r = np.broadcast_to(_unit(r, "reference"), lead + (n, 3))
    w = np.broadcast_to(w, lead + (n,))
    if np.any(w.sum(axis=-1) == 0):
        raise ValueError("weights must not all be zero")
    for v, name in ((b, "body"), (r, "reference")):
        # The weighted scatter of the directions has a second eigenvalue ~ sin^2(angle): zero if
        # every direction that carries weight is parallel to one line.
        scatter = np.einsum("...k,...ki,...kj->...ij", w, v, v)
        eig = np.linalg.eigvalsh(scatter)
        if np.any(eig[..., 1] <= PARALLEL_TOLERANCE**2 * eig[..., 2]):
            raise ValueError(f"{name} needs at least two non-parallel vectors with positive weight; "
                             "with one direction the rotation about it is undetermined")
    return b, r, w


def attitude_profile_matrix(body: ArrayLike, reference: ArrayLike, weights: ArrayLike | None = None) -> NDArray[np.float64]:
    r"""The attitude profile matrix :math:`B = \sum_i w_i\,\hat{\mathbf b}_i\hat{\mathbf r}_i^\mathsf{T}`, (..., 3, 3).

    Wahba's loss is :math:`L(A) = \sum_i w_i - \operatorname{tr}(A B^\mathsf{T})`, so :math:`B`
    holds everything the data say about the attitude.
    """
    b, r, w = _observations(body, reference, weights)
    return np.einsum("...k,...ki,...kj->...ij", w, b, r)


def wahba_loss(A: ArrayLike, body: ArrayLike, reference: ArrayLike, weights: ArrayLike | None = None) -> NDArray[np.float64]:
    r"""Wahba's loss :math:`L(A) = \tfrac12\sum_i w_i|\hat{\mathbf b}_i - A\hat{\mathbf r}_i|^2`, shape (...)."""
    A = _rotations(A, "A")
    b, r, w = _observations(body, reference, weights)
    resid = b - np.einsum("...ij,...kj->...ki", A, r)
    return 0.5 * np.einsum("...k,...k->...", w, np.sum(resid**2, axis=-1))


def wahba_svd(
    body: ArrayLike, reference: ArrayLike, weights: ArrayLike | None = None
) -> NDArray[np.float64]:
    r"""The attitude that minimises Wahba's loss, by the singular value decomposition
    (Markley 1988).

    With :math:`B = U\Sigma V^\mathsf{T}`, the optimum among proper rotations is
    :math:`A = U\operatorname{diag}(1, 1, \det U\det V)\,V^\mathsf{T}`.

    Parameters
    ----------
    body : array_like, shape (..., n, 3)
        Measured directions in the body frame, n >= 2, at least two non-parallel.
    reference : array_like, shape (..., n, 3)
        The same directions in the reference frame (broadcast against ``body``).
    weights : array_like, shape (..., n), optional
        Non-negative weights; for sensors of direction noise sigma_i (rad),
        1/sigma_i^2 makes the solution the maximum-likelihood attitude. Default: all
        1.

    Returns
    -------
    numpy.ndarray, shape (..., 3, 3)
        A, body from reference, det A = +1.
    """
    B = attitude_profile_matrix(body, reference, weights)
    U, _, Vt = np.linalg.svd(B)
    d = np.linalg.det(U) * np.linalg.det(Vt)
    D = np.zeros(B.shape)
    D[..., 0, 0] = D[..., 1, 1] = 1.0
    D[..., 2, 2] = d
    return U @ D @ Vt


def davenport_matrix(body: ArrayLike, reference: ArrayLike, weights: ArrayLike | None = None) -> NDArray[np.float64]:
    r"""Davenport's symmetric 4x4 matrix K, scalar-last, shape (..., 4, 4).

    .. math::

        K = \begin{bmatrix} S - \operatorname{tr}B\, I_3 & \mathbf z \\
        \mathbf z^\mathsf{T} & \operatorname{tr}B \end{bmatrix},\qquad
        S = B + B^\mathsf{T},\quad
        \mathbf z = \sum_i w_i\,\hat{\mathbf b}_i\times\hat{\mathbf r}_i,

    so that :math:`\operatorname{tr}(A(\mathbf q)B^\mathsf{T}) = \mathbf q^\mathsf{T}K\mathbf q`.
    """
    b, r, w = _observations(body, reference, weights)
    B = np.einsum("...k,...ki,...kj->...ij", w, b, r)
    z = np.einsum("...k,...ki->...i", w, np.cross(b, r))
    tr = np.trace(B, axis1=-2, axis2=-1)
    K = np.zeros(B.shape[:-2] + (4, 4))
    K[..., :3, :3] = B + np.swapaxes(B, -1, -2) - tr[..., None, None] * np.eye(3)
    K[..., :3, 3] = z
    K[..., 3, :3] = z
    K[..., 3, 3] = tr
    return K


def q_method(
    body: ArrayLike, reference: ArrayLike, weights: ArrayLike | None = None
) -> NDArray[np.float64]:
    r"""The optimal quaternion of Wahba's problem by Davenport's q-method, scalar
    last, shape (..., 4).

    The quaternion that maximises :math:`\mathbf q^\mathsf{T}K\mathbf q` on the unit
    sphere is the eigenvector of :func:`davenport_matrix` for its largest eigenvalue
    :math:`\lambda_{\max} = \sum_i w_i - L_{\min}`. The sign is chosen so that
    :math:`q_4 \ge 0`. Arguments as :func:`wahba_svd`; :func:`quaternion_to_dcm`
    turns the result into A.
    """
    K = davenport_matrix(body, reference, weights)
    _, vec = np.linalg.eigh(K)
    q = vec[..., :, -1]
    return np.where(q[..., 3:] < 0, -q, q)


def quaternion_to_dcm(q: ArrayLike) -> NDArray[np.float64]:
    r"""The attitude matrix of a scalar-last quaternion (Markley & Crassidis eq. 2.125), (..., 3, 3).

    :math:`A(\mathbf q) = (q_4^2 - |\boldsymbol\rho|^2) I + 2\boldsymbol\rho\boldsymbol\rho^\mathsf{T}
    - 2q_4[\boldsymbol\rho\times]` with :math:`\boldsymbol\rho = (q_1, q_2, q_3)`. ``q`` must have
    unit norm (to 1e-6); q and -q give the same A.
    """
    qa = as_vectors(q, "q", length=4)
    norm = np.linalg.norm(qa, axis=-1)
    if np.any(np.abs(norm - 1.0) > 1e-6):
        raise ValueError(f"q must be unit quaternions (scalar last); norms range {norm.min():.6g} to {norm.max():.6g}")
    qa = qa / norm[..., None]
    rho, q4 = qa[..., :3], qa[..., 3]
    eye = np.broadcast_to(np.eye(3), qa.shape[:-1] + (3, 3))
    return ((q4**2 - np.sum(rho**2, axis=-1))[..., None, None] * eye
            + 2 * rho[..., :, None] * rho[..., None, :] - 2 * q4[..., None, None] * skew(rho))


def _relative(A_est: ArrayLike, A_true: ArrayLike) -> NDArray[np.float64]:
    E = _rotations(A_est, "A_est")
    T = _rotations(A_true, "A_true")
    try:
        return E @ np.swapaxes(T, -1, -2)
    except ValueError:
        raise ValueError(f"A_est {E.shape} and A_true {T.shape} must broadcast together") from None


def attitude_error_deg(A_est: ArrayLike, A_true: ArrayLike) -> NDArray[np.float64]:
    r"""The angle of the rotation :math:`A_{\text{est}}A_{\text{true}}^\mathsf{T}`, deg, in [0, 180], shape (...).

    Computed as :math:`\operatorname{atan2}(|\operatorname{vex}(R - R^\mathsf{T})|/2,
    (\operatorname{tr}R - 1)/2)`, accurate for small angles too (where an arccos of the trace
    loses half the digits).
    """
    R = _relative(A_est, A_true)
    s = 0.5 * np.linalg.norm(np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                                       R[..., 1, 0] - R[..., 0, 1]], -1), axis=-1)
    c = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    return np.degrees(np.arctan2(s, c))


def attitude_error_vector(A_est: ArrayLike, A_true: ArrayLike) -> NDArray[np.float64]:
    r"""The error rotation vector :math:`\delta\boldsymbol\vartheta` (rad, body frame), shape (..., 3).

    Defined by :math:`A_{\text{est}} = \exp(-[\delta\boldsymbol\vartheta\times])A_{\text{true}}`,
    the convention of :func:`attitude_covariance`. Its norm is :func:`attitude_error_deg` in rad;
    the axis is ill-conditioned near 180 deg, where errors are no longer small.
    """
    R = _relative(A_est, A_true)
    v = 0.5 * np.stack([R[..., 1, 2] - R[..., 2, 1], R[..., 2, 0] - R[..., 0, 2], R[..., 0, 1] - R[..., 1, 0]], -1)
    s = np.linalg.norm(v, axis=-1)
    angle = np.arctan2(s, 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0))
    scale = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 1.0)
    return v * scale[..., None]


def attitude_information(body: ArrayLike, noise_std_rad: ArrayLike) -> NDArray[np.float64]:
    r"""The Fisher information of the attitude error angles, rad^-2, shape (..., 3, 3).

    Under the QUEST measurement model (Shuster & Oh 1981), each unit vector is measured with an
    error perpendicular to it of covariance :math:`\sigma_i^2(I - \hat{\mathbf b}_i\hat{\mathbf b}_i^\mathsf{T})`,
    and

    .. math:: F = \sum_i \sigma_i^{-2}\,(I - \hat{\mathbf b}_i\hat{\mathbf b}_i^\mathsf{T}),

    which is also the Hessian of Wahba's loss with weights :math:`1/\sigma_i^2` at its minimum.
    With a single direction F has rank 2: the rotation about it is unobservable.

    Parameters
    ----------
    body : array_like, shape (..., n, 3)
        The true (or estimated) body-frame directions, n >= 1.
    noise_std_rad : array_like, shape (..., n)
        Each direction's error per perpendicular axis, rad, positive.
    """
    b = as_vectors(body, "body")
    if b.ndim < 2:
        raise ValueError(f"body must have shape (..., n, 3); got {b.shape}")
    b = _unit(b, "body")
    s = as_float_array(noise_std_rad, "noise_std_rad")
    if s.ndim < 1 or s.shape[-1] != b.shape[-2]:
        raise ValueError(f"noise_std_rad must have shape (..., {b.shape[-2]}), one per vector; got {s.shape}")
    if np.any(s <= 0):
        raise ValueError("noise_std_rad must be positive (a standard deviation, rad)")
    eye = np.eye(3)
    return np.einsum("...k,...kij->...ij", s**-2.0, eye - b[..., :, None] * b[..., None, :])


def attitude_covariance(body: ArrayLike, noise_std_rad: ArrayLike) -> NDArray[np.float64]:
    r"""The Cramér-Rao covariance of the attitude error angles, :math:`P = F^{-1}`, rad^2, (..., 3, 3).

    ``F`` from :func:`attitude_information`; the optimal (q-method, SVD) solution attains it to
    first order. Raises ValueError when F is singular (all directions parallel: one axis is
    unobservable).
    """
    F = attitude_information(body, noise_std_rad)
    b = _unit(as_vectors(body, "body"), "body")
    eig = np.linalg.eigvalsh(np.einsum("...ki,...kj->...ij", b, b))     # the directions' scatter
    if np.any(eig[..., 1] <= PARALLEL_TOLERANCE**2 * eig[..., 2]):
        raise ValueError("body has only one direction (all vectors parallel): the rotation about it is "
                         "unobservable and the attitude covariance is infinite along it")
    return np.linalg.inv(F)


@rng_keyword(2)
def perturb_directions(directions: ArrayLike, noise_std_rad: ArrayLike, *, rng: np.random.Generator) -> NDArray[np.float64]:
    r"""Noisy unit vectors under the QUEST measurement model, shape of ``directions``.

    :math:`\hat{\mathbf v}' = (\hat{\mathbf v} + \sigma(I - \hat{\mathbf v}\hat{\mathbf v}^\mathsf{T})\mathbf n)
    /|\cdot|` with :math:`\mathbf n \sim \mathcal N(0, I)`: an error of ``noise_std_rad`` (rad) on each
    axis perpendicular to the vector, to first order.

    Parameters
    ----------
    directions : array_like, shape (..., 3)
        The true directions (normalised here).
    noise_std_rad : array_like, broadcastable to ``directions.shape[:-1]``
        Standard deviation per perpendicular axis, rad, >= 0.
    rng : numpy.random.Generator
    """
    v = _unit(as_vectors(directions, "directions"), "directions")
    s = as_float_array(noise_std_rad, "noise_std_rad")
    if np.any(s < 0):
        raise ValueError("noise_std_rad must be >= 0 (a standard deviation, rad)")
    check_rng(rng)
    try:
        s = np.broadcast_to(s, v.shape[:-1])[..., None]
    except ValueError:
        raise ValueError(f"noise_std_rad {s.shape} must broadcast to {v.shape[:-1]}") from None
    n = rng.standard_normal(v.shape)
    n -= np.sum(n * v, axis=-1, keepdims=True) * v
    out = v + s * n
    return out / np.linalg.norm(out, axis=-1, keepdims=True)
