"""TRIAD, Wahba's problem and the attitude covariance, against SciPy and by Monte Carlo."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from magcal_lite import attitude_determination as ad


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _random_attitudes(rng, n):
    return ad.quaternion_to_dcm(_unit(rng.standard_normal((n, 4))))


def _rotvec_dcm(theta):
    """A = exp(-[theta x]) (a frame rotation by theta), via SciPy's active rotation transposed."""
    return Rotation.from_rotvec(theta).as_matrix().swapaxes(-1, -2)


@pytest.fixture
def rng():
    return np.random.default_rng(1616)


def test_wahba_matches_scipy_align_vectors(rng):
    for n in (2, 3, 7, 20):
        for _ in range(40):
            A = _random_attitudes(rng, 1)[0]
            r = _unit(rng.standard_normal((n, 3)))
            b = ad.perturb_directions(r @ A.T, 0.1, rng)
            w = rng.uniform(0.1, 4.0, n)
            want = Rotation.align_vectors(b, r, w)[0].as_matrix()
            assert np.abs(ad.wahba_svd(b, r, w) - want).max() < 1e-10
            assert np.abs(ad.quaternion_to_dcm(ad.q_method(b, r, w)) - want).max() < 1e-10


def test_svd_and_q_method_agree_batched_and_broadcast(rng):
    r = _unit(rng.standard_normal((5, 3)))                          # one reference set, broadcast
    A = _random_attitudes(rng, 12).reshape(3, 4, 3, 3)
    b = ad.perturb_directions(np.einsum("...ij,kj->...ki", A, r), 0.05, rng)
    w = rng.uniform(0.5, 2.0, (3, 4, 5))
    A_svd = ad.wahba_svd(b, r, w)
    q = ad.q_method(b, r, w)
    assert A_svd.shape == (3, 4, 3, 3) and q.shape == (3, 4, 4)
    assert np.abs(ad.quaternion_to_dcm(q) - A_svd).max() < 1e-10
    assert np.all(q[..., 3] >= 0)
    assert np.allclose(np.linalg.det(A_svd), 1.0)
    lam = np.linalg.eigvalsh(ad.davenport_matrix(b, r, w))[..., -1]
    assert np.allclose(lam, w.sum(-1) - ad.wahba_loss(A_svd, b, r, w), atol=1e-12)


def test_svd_stays_proper_when_the_best_orthogonal_matrix_is_a_reflection(rng):
    r = _unit(rng.standard_normal((6, 3)))
    b = r * np.array([1.0, 1.0, -1.0])                # a mirror image: the best orthogonal fit is improper
    A = ad.wahba_svd(b, r)
    assert np.isclose(np.linalg.det(A), 1.0)
    want = Rotation.align_vectors(b, r)[0].as_matrix()
    assert np.isclose(ad.wahba_loss(A, b, r), ad.wahba_loss(want, b, r), atol=1e-12)
    assert np.abs(A - ad.quaternion_to_dcm(ad.q_method(b, r))).max() < 1e-8


def test_davenport_identity(rng):
    b, r = _unit(rng.standard_normal((2, 8, 3)))
    w = rng.uniform(0.1, 1.0, 8)
    B = ad.attitude_profile_matrix(b, r, w)
    K = ad.davenport_matrix(b, r, w)
    for q in _unit(rng.standard_normal((20, 4))):
        assert np.isclose(np.trace(ad.quaternion_to_dcm(q) @ B.T), q @ K @ q, atol=1e-12)


def test_triad_is_exact_on_noise_free_pairs(rng):
    A = _random_attitudes(rng, 500)
    r1, r2 = rng.standard_normal((2, 500, 3)) * 3.0               # lengths do not matter
    b1, b2 = np.einsum("nij,nj->ni", A, r1), np.einsum("nij,nj->ni", A, r2)
    assert ad.attitude_error_deg(ad.triad(b1, b2, r1, r2), A).max() < 1e-10


def test_triad_is_scipy_with_an_infinite_primary_weight(rng):
    for _ in range(30):
        A = _random_attitudes(rng, 1)[0]
        r = _unit(rng.standard_normal((2, 3)))
        b = ad.perturb_directions(r @ A.T, 0.05, rng)
        want = Rotation.align_vectors(b, r, [np.inf, 1.0])[0].as_matrix()
        assert np.abs(ad.triad(b[0], b[1], r[0], r[1]) - want).max() < 1e-10
        got = ad.triad(b[0], b[1], r[0], r[1])
        assert np.allclose(got @ r[0], b[0], atol=1e-12)              # the primary is matched exactly


def test_quaternion_convention_is_scalar_last_markley(rng):
    q = _unit(rng.standard_normal((50, 4)))
    A = ad.quaternion_to_dcm(q)
    assert np.allclose(A, Rotation.from_quat(q).inv().as_matrix(), atol=1e-14)
    assert np.allclose(ad.quaternion_to_dcm(-q), A)
    # a rotation by angle t about z: q = [0, 0, sin(t/2), cos(t/2)], A = R3(t), b = A r
    t = 0.3
    Az = ad.quaternion_to_dcm([0.0, 0.0, np.sin(t / 2), np.cos(t / 2)])
    assert np.allclose(Az, [[np.cos(t), np.sin(t), 0], [-np.sin(t), np.cos(t), 0], [0, 0, 1]])


def test_attitude_error_angle_and_vector(rng):
    A = _random_attitudes(rng, 100)
    theta = rng.standard_normal((100, 3)) * 1e-3
    A_est = _rotvec_dcm(theta) @ A
    assert np.allclose(ad.attitude_error_vector(A_est, A), theta, atol=1e-15, rtol=1e-9)
    assert np.allclose(ad.attitude_error_deg(A_est, A), np.degrees(np.linalg.norm(theta, axis=1)), rtol=1e-9)
    tiny = _rotvec_dcm(np.array([0.0, 2e-9, 0.0]))
    assert np.isclose(ad.attitude_error_deg(tiny, np.eye(3)), np.degrees(2e-9), rtol=1e-6)   # no arccos loss
    big = _rotvec_dcm(np.array([0.0, 0.0, np.radians(120.0)]))
    assert np.isclose(ad.attitude_error_deg(big, np.eye(3)), 120.0)
    assert np.allclose(ad.attitude_error_vector(big, np.eye(3)), [0.0, 0.0, np.radians(120.0)])
    assert ad.attitude_error_deg(A, A).max() == 0.0


def test_information_is_the_hessian_of_wahbas_loss(rng):
    A = _random_attitudes(rng, 1)[0]
    r = _unit(rng.standard_normal((4, 3)))
    b = r @ A.T
    sigma = np.array([0.01, 0.02, 0.05, 0.1])
    w = sigma**-2.0

    def loss(theta):
        return ad.wahba_loss(_rotvec_dcm(theta) @ A, b, r, w)

    h = 1e-4
    E = np.eye(3) * h
    H = np.array([[(loss(E[i] + E[j]) - loss(E[i] - E[j]) - loss(-E[i] + E[j]) + loss(-E[i] - E[j])) / (4 * h * h)
                   for j in range(3)] for i in range(3)])
    assert np.allclose(H, ad.attitude_information(b, sigma), rtol=1e-5)


def test_covariance_against_monte_carlo(rng):
    A = _random_attitudes(rng, 1)[0]
    r = _unit(rng.standard_normal((3, 3)))
    b = r @ A.T
    sigma = np.array([0.002, 0.01, 0.03])
    n = 20000
    noisy = ad.perturb_directions(np.broadcast_to(b, (n, 3, 3)), sigma, rng)
    err = ad.attitude_error_vector(ad.quaternion_to_dcm(ad.q_method(noisy, r, sigma**-2.0)), A)
    P = ad.attitude_covariance(b, sigma)
    nees = np.einsum("ni,ni->n", err, np.linalg.solve(P, err.T).T)
    assert abs(nees.mean() - 3.0) < 5 * np.sqrt(6.0 / n)                 # chi-square(3): var 6
    ratio = np.sqrt(np.diag(np.cov(err.T)) / np.diag(P))
    assert np.all(np.abs(ratio - 1) < 5 / np.sqrt(2 * n))
    assert np.abs(err.mean(axis=0) / np.sqrt(np.diag(P) / n)).max() < 5        # unbiased


def test_one_direction_leaves_a_null_axis():
    b = np.array([[0.0, 0.6, 0.8]])
    F = ad.attitude_information(b, [0.01])
    w, V = np.linalg.eigh(F)
    assert abs(w[0]) < 1e-9 and abs(abs(V[:, 0] @ b[0]) - 1) < 1e-12
    with pytest.raises(ValueError, match="unobservable"):
        ad.attitude_covariance(b, [0.01])
    with pytest.raises(ValueError, match="unobservable"):
        ad.attitude_covariance(np.array([[0.0, 0.6, 0.8], [0.0, -1.2, -1.6]]), [0.01, 0.02])


def test_covariance_of_very_unequal_sensors_is_finite():
    b = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    P = ad.attitude_covariance(b, [1e-12, 1e-2])
    assert np.all(np.isfinite(P)) and P[2, 2] > 0


def test_perturbed_directions_follow_the_quest_model(rng):
    v = _unit(np.array([0.3, -0.4, 0.87]))
    out = ad.perturb_directions(np.broadcast_to(v, (40000, 3)), 1e-3, rng)
    assert np.allclose(np.linalg.norm(out, axis=1), 1.0)
    d = out - v
    assert np.allclose(np.cov(d.T), 1e-6 * (np.eye(3) - np.outer(v, v)), atol=3e-8)


@pytest.mark.parametrize("call, match", [
    (lambda: ad.wahba_svd(np.ones((1, 3)), np.ones((1, 3))), "at least two"),
    (lambda: ad.wahba_svd([[1, 0, 0], [2, 0, 0]], [[0, 1, 0], [0, 0, 1]]), "body needs at least two non-parallel"),
    (lambda: ad.q_method([[1, 0, 0], [0, 1, 0]], [[0, 1, 0], [0, -3, 0]]), "reference needs at least two non-parallel"),
    (lambda: ad.wahba_svd([[1, 0, 0], [0, 1, 0], [0, 0, 1]], [[1, 0, 0], [0, 1, 0], [0, 0, 1]], [1, 0, 0]),
     "body needs at least two"),
    (lambda: ad.wahba_svd([[1, 0, 0], [np.nan, 1, 0]], [[1, 0, 0], [0, 1, 0]]), "body must be finite"),
    (lambda: ad.wahba_svd([[1, 0], [0, 1]], [[1, 0], [0, 1]]), r"body must have shape \(\.\.\., 3\)"),
    (lambda: ad.wahba_svd(np.eye(3), np.eye(3)[:2]), "pair up"),
    (lambda: ad.wahba_svd(np.eye(3), np.eye(3), [1.0, -1.0, 1.0]), "weights must be >= 0"),
    (lambda: ad.wahba_svd(np.eye(3), np.eye(3), [1.0, 1.0]), r"weights must have shape"),
    (lambda: ad.wahba_svd(np.eye(3), np.eye(3), [0.0, 0.0, 0.0]), "not all be zero"),
    (lambda: ad.q_method([[0, 0, 0], [0, 1, 0]], np.eye(3)[:2]), "zero vector"),
    (lambda: ad.wahba_svd(np.ones((2, 3, 3)), np.ones((4, 3, 3))), "do not broadcast"),
    (lambda: ad.triad([1, 0, 0], [2, 0, 0], [1, 0, 0], [0, 1, 0]), "b1 and b2 are parallel"),
    (lambda: ad.triad([1, 0, 0], [0, 1, 0], [1, 0, 0], [-1, 0, 0]), "r1 and r2 are parallel"),
    (lambda: ad.triad([1, 0, 0], [0, np.inf, 0], [1, 0, 0], [0, 1, 0]), "b2 must be finite"),
    (lambda: ad.triad([1, 0, 0], [0, 1], [1, 0, 0], [0, 1, 0]), r"b2 must have shape"),
    (lambda: ad.quaternion_to_dcm([0, 0, 0, 2.0]), "unit quaternions"),
    (lambda: ad.quaternion_to_dcm([0, 0, 1.0]), r"q must have shape \(\.\.\., 4\)"),
    (lambda: ad.attitude_error_deg(2 * np.eye(3), np.eye(3)), "A_est must hold proper rotation"),
    (lambda: ad.attitude_error_deg(np.eye(3), np.diag([1.0, 1.0, -1.0])), "A_true must hold proper rotation"),
    (lambda: ad.attitude_error_vector(np.eye(3), np.eye(2)), r"A_true must have shape"),
    (lambda: ad.attitude_information(np.eye(3), [0.1, 0.1]), "noise_std_rad must have shape"),
    (lambda: ad.attitude_information(np.eye(3), [0.1, 0.0, 0.1]), "noise_std_rad must be positive"),
    (lambda: ad.perturb_directions(np.eye(3), -1.0, np.random.default_rng(0)), "noise_std_rad must be >= 0"),
])
def test_bad_input_names_the_argument(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_perturb_directions_needs_a_generator():
    with pytest.raises(TypeError, match="rng"):
        ad.perturb_directions(np.eye(3), 0.1, 42)
