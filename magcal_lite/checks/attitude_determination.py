"""Checks for the workbook of the chapter "What a calibrated magnetometer is for"."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from magcal_lite import attitude_determination as ad
from magcal_lite.checks._common import ExerciseCheckError, Forbidden, Mistake, as_array, call, exercise_check

__all__ = ["check_optimal_quaternion"]

_NO_Q_METHOD = Forbidden((ad, "q_method", "ad.q_method"), (ad, "davenport_matrix", "ad.davenport_matrix"),
                         (ad, "wahba_svd", "ad.wahba_svd"),     # the same optimum by the SVD, then converted
                         (Rotation, "align_vectors", "scipy's Rotation.align_vectors"),
                         why="The exercise is to build Davenport's K and take its eigenvector yourself.")


def _problems(rng: np.random.Generator) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    cases = []
    for label, n, sigma in (("two noise-free pairs", 2, 0.0), ("six noisy pairs", 6, 0.02),
                            ("a large rotation and unequal weights", 4, 0.01)):
        q = rng.standard_normal(4)
        if label.startswith("a large"):
            q = np.array([0.9, -0.3, 0.2, 0.1])          # about 170 deg: q4 small
        A = ad.quaternion_to_dcm(q / np.linalg.norm(q))
        r = rng.standard_normal((n, 3))
        r /= np.linalg.norm(r, axis=1, keepdims=True)
        b = ad.perturb_directions(r @ A.T, sigma, rng)
        w = rng.uniform(0.1, 5.0, n) if label.startswith("a large") else np.ones(n)
        cases.append((label, b, r, w))
    return cases


def _same_rotation(q1: np.ndarray, q2: np.ndarray) -> bool:
    return bool(np.allclose(q1, q2, atol=1e-8) or np.allclose(q1, -q2, atol=1e-8))


def _top_eigenvector(K: np.ndarray) -> np.ndarray:
    return np.linalg.eigh(K)[1][:, -1]


@exercise_check
def check_optimal_quaternion(fn: Callable[..., Any]) -> str:
    """Check ``fn(body, reference, weights)`` -> (4,): the q-method's scalar-last quaternion, q4 >= 0."""
    rng = np.random.default_rng(20268)
    for label, b, r, w in _problems(rng):
        want = ad.q_method(b, r, w)
        got = as_array(call(fn, "optimal_quaternion", b.copy(), r.copy(), w.copy(), forbidden=_NO_Q_METHOD),
                       "optimal_quaternion", (4,))
        norm = np.linalg.norm(got)
        if not np.isclose(norm, 1.0, atol=1e-8):
            raise ExerciseCheckError(f"return a unit quaternion; |q| = {norm:.6g} for {label}.")
        if np.allclose(got, np.roll(want, 1), atol=1e-8) or np.allclose(got, -np.roll(want, 1), atol=1e-8):
            raise ExerciseCheckError(
                "your quaternion is scalar first; the course stores it scalar last, q = [q1, q2, q3, q4] "
                "with q4 = cos(angle/2).", "Put sigma = tr B in K[3, 3] and z in the last column and row.")
        if np.allclose(got, -want, atol=1e-8):
            raise ExerciseCheckError(f"right rotation, wrong sign for {label}: return the quaternion with q4 >= 0.")
        if np.allclose(got, np.concatenate([-want[:3], want[3:]]), atol=1e-8):
            raise ExerciseCheckError(
                f"you returned the inverse rotation for {label} (the vector part has the wrong sign).",
                "Check the order of body and reference in B and in z.",
                "z = sum w_i b_i x r_i (body cross reference), and B = sum w_i b_i r_i^T.")
        if not np.allclose(got, want, atol=1e-8):
            lam = np.linalg.eigvalsh(ad.davenport_matrix(b, r, w))
            K = ad.davenport_matrix(b, r, w)
            hint = ""
            flipped = K.copy()
            flipped[:3, :3] += 2 * K[3, 3] * np.eye(3)               # S + sigma I instead of S - sigma I
            if np.isclose(got @ K @ got, lam[0], atol=1e-8):
                hint = " It is the eigenvector of the smallest eigenvalue: np.linalg.eigh sorts them ascending."
            elif _same_rotation(got, ad.q_method(b, r)):
                hint = " It ignores the weights: B and z are weighted sums over the pairs."
            elif _same_rotation(got, _top_eigenvector(flipped)):
                hint = " Check the sign of sigma = tr B in the upper-left block of K."
            raise ExerciseCheckError(f"for {label} that is not the optimal quaternion.{hint}",
                                     "Build K from B = sum w_i b_i r_i^T, sigma = tr B, z = sum w_i b_i x r_i, and take"
                                     " the eigenvector of its largest eigenvalue.")
    return ("optimal_quaternion: correct on noise-free, noisy and weighted problems,\n"
            "scalar last with q4 >= 0.")


def _davenport(b: np.ndarray, r: np.ndarray, w: np.ndarray, *, sign_of_sigma: float = -1.0) -> np.ndarray:
    """Davenport's K by hand, or with S + sigma I in its upper-left block (``sign_of_sigma=+1``): a sign slip."""
    B = np.einsum("k,ki,kj->ij", w, b, r)
    K = np.zeros((4, 4))
    K[:3, :3] = B + B.T + sign_of_sigma * np.trace(B) * np.eye(3)
    K[:3, 3] = K[3, :3] = np.einsum("k,ki->i", w, np.cross(b, r))
    K[3, 3] = np.trace(B)
    return K


def _top_scalar_positive(K: np.ndarray) -> np.ndarray:
    q = np.linalg.eigh(K)[1][:, -1]
    return q if q[3] >= 0 else -q


# Plausible wrong answers, each with what its check must say (the tests run every one).
MISTAKES = (
    Mistake("check_optimal_quaternion", "forget the `return`", lambda b, r, w: None),
    Mistake("check_optimal_quaternion", "shape", derive=lambda right: lambda b, r, w: right(b, r, w)[:3]),
    Mistake("check_optimal_quaternion", "unit quaternion", derive=lambda right: lambda b, r, w: 2 * right(b, r, w)),
    Mistake("check_optimal_quaternion", "scalar first", derive=lambda right: lambda b, r, w: np.roll(right(b, r, w), 1)),
    Mistake("check_optimal_quaternion", "wrong sign", derive=lambda right: lambda b, r, w: -right(b, r, w)),
    Mistake("check_optimal_quaternion", "inverse rotation", derive=lambda right: lambda b, r, w: right(b, r, w) * [-1, -1, -1, 1]),
    Mistake("check_optimal_quaternion", "smallest eigenvalue", lambda b, r, w: np.linalg.eigh(_davenport(b, r, w))[1][:, 0]),
    Mistake("check_optimal_quaternion", "ignores the weights", derive=lambda right: lambda b, r, w: right(b, r, np.ones(len(w)))),
    Mistake("check_optimal_quaternion", "calls ad.q_method, which this exercise rules out", lambda b, r, w: ad.q_method(b, r, w)),
    Mistake("check_optimal_quaternion", "calls ad.wahba_svd, which this exercise rules out", lambda b, r, w: ad.wahba_svd(b, r, w)),
    Mistake("check_optimal_quaternion", "calls ad.davenport_matrix",
            lambda b, r, w: _top_scalar_positive(ad.davenport_matrix(b, r, w))),
    Mistake("check_optimal_quaternion", "calls scipy's Rotation.align_vectors",
            lambda b, r, w: Rotation.align_vectors(b, r, w)[0].as_quat()),
    Mistake("check_optimal_quaternion", r"returned a list; it must return a NumPy array of shape \(4,\)",
            derive=lambda right: lambda b, r, w: list(right(b, r, w))),
    Mistake("check_optimal_quaternion", "sign of sigma", lambda b, r, w: _top_scalar_positive(_davenport(b, r, w, sign_of_sigma=1.0))),
    Mistake("check_optimal_quaternion", "not the optimal quaternion", lambda b, r, w: np.array([0.0, 0.0, 0.0, 1.0])),
)
