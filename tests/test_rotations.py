"""Tests of magcal_lite.rotations: the elementary rotations, the three DCM forms, their partials,
and the names that the attitude and least-squares modules re-export."""

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from magcal_lite import attitude, attitude_determination, lsq, rotations
from magcal_lite.rotations import DCM_FORMS, dcm, dcm_partials, rotation

PROPERTY = settings(deadline=None, max_examples=40, derandomize=True)


# --- one implementation, several names -----------------------------------------------------------

def test_the_old_names_are_the_rotations_modules_functions():
    assert lsq.euler_321_dcm is rotations.euler_321_dcm
    assert lsq.field_attitude_jacobian is rotations.field_attitude_jacobian
    for name in ("DCM_FORMS", "rotation", "dcm", "dcm_partials", "_dcm", "_dcm_partials"):
        assert getattr(attitude, name) is getattr(rotations, name)


def test_the_321_matrix_and_the_field_jacobian_equal_the_general_forms_exactly():
    rng = np.random.default_rng(3)
    ang = rng.uniform(-2, 2, size=(3, 50))
    M = rng.normal(size=(50, 3))
    np.testing.assert_array_equal(lsq.euler_321_dcm(*ang), attitude.dcm(*ang, form="321"))
    partials = attitude.dcm_partials(*ang, form="321")                    # (n, angle, 3, 3)
    np.testing.assert_array_equal(lsq.field_attitude_jacobian(M, *ang),
                                  np.einsum("kjil,kl->kij", partials, M))


def test_the_321_field_jacobian_is_the_cross_product_with_the_rotation_axes():
    """Column j = (A M) x g_j, g_j the body-frame axis of the j-th rotation (the form of the chapter)."""
    rng = np.random.default_rng(4)
    roll, pitch, yaw = rng.uniform(-2, 2, size=(3, 30))
    M = rng.normal(size=(30, 3))
    B = np.einsum("kij,kj->ki", rotations.euler_321_dcm(roll, pitch, yaw), M)
    g = np.stack([np.broadcast_to([1.0, 0.0, 0.0], B.shape), rotation(1, roll)[..., :, 1],
                  (rotation(1, roll) @ rotation(2, pitch))[..., :, 2]], -1)
    np.testing.assert_allclose(rotations.field_attitude_jacobian(M, roll, pitch, yaw), rotations.skew(B) @ g,
                               rtol=0, atol=1e-14)


@pytest.mark.parametrize("form", list(DCM_FORMS))
def test_the_field_jacobian_of_every_form_matches_finite_differences(form):
    rng = np.random.default_rng(8)
    ang = rng.uniform(-1, 1, size=(10, 3))
    M = rng.normal(size=(10, 3))
    h = 1e-6
    fd = np.stack([(np.einsum("kij,kj->ki", dcm(*(ang + h * e).T, form=form), M)
                    - np.einsum("kij,kj->ki", dcm(*(ang - h * e).T, form=form), M)) / (2 * h) for e in np.eye(3)], -1)
    np.testing.assert_allclose(rotations.field_attitude_jacobian(M, *ang.T, form=form), fd, atol=1e-9)
    with pytest.raises(ValueError, match="form"):
        rotations.field_attitude_jacobian(M, *ang.T, form="xyz")


def test_skew_is_the_cross_product_and_the_quaternion_matrix_uses_it():
    rng = np.random.default_rng(2)
    v, w = rng.normal(size=(2, 7, 3))
    np.testing.assert_allclose(np.einsum("kij,kj->ki", rotations.skew(v), w), np.cross(v, w), atol=1e-15)
    with pytest.raises(ValueError, match="v"):
        rotations.skew(np.ones((2, 2)))
    q = rng.normal(size=(5, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    A = attitude_determination.quaternion_to_dcm(q)
    np.testing.assert_allclose(A @ np.swapaxes(A, -1, -2), np.broadcast_to(np.eye(3), A.shape), atol=1e-14)


def test_the_torch_rotations_are_the_numpy_ones():
    """The attitude model's torch twin builds A from the same rows (checked through its gravity gradient)."""
    a = np.random.default_rng(9).uniform(-1, 1, size=(4, 3))
    for form in DCM_FORMS:
        A_t = rotations._dcm(torch.tensor(a.T, dtype=torch.float64), form, lambda axis, angle: torch.stack(
            [torch.stack(row, -1) for row in rotations._rotation_rows(
                axis, torch.cos(angle), torch.sin(angle), torch.ones_like(angle), torch.zeros_like(angle))], -2))
        np.testing.assert_allclose(A_t.numpy(), dcm(*a.T, form=form), rtol=0, atol=1e-15)


# --- the three forms of eq. 5.2 -----------------------------------------------------------------

def test_printed_dcm_is_the_thesis_matrix():
    ph, th, ps = 0.3, -0.2, 1.1
    c, s = np.cos, np.sin
    printed = np.array([
        [c(th) * c(ph), c(th) * s(ph), -s(th)],
        [s(ps) * s(th) * c(ph) - c(ps) * s(ph), s(ps) * s(th) * s(ph) + c(ps) * c(ph), s(ps) * c(th)],
        [c(ps) * s(th) * c(ph) + s(ps) * s(ph), c(ps) * s(th) * s(ph) - s(ps) * c(ph), c(ps) * c(th)],
    ])
    np.testing.assert_allclose(dcm(ph, th, ps), printed, rtol=0, atol=1e-15)


@pytest.mark.parametrize("form", list(DCM_FORMS))
@PROPERTY
@given(seed=st.integers(0, 2**32 - 1))
def test_dcm_is_a_rotation(form, seed):
    a = np.random.default_rng(seed).uniform(-3, 3, size=(3, 8))
    A = dcm(*a, form=form)
    assert A.shape == (8, 3, 3)
    np.testing.assert_allclose(A @ np.swapaxes(A, -1, -2), np.broadcast_to(np.eye(3), A.shape), atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(A), 1.0, atol=1e-14)


@pytest.mark.parametrize("form", list(DCM_FORMS))
def test_dcm_partials_match_finite_differences(form):
    a = np.random.default_rng(5).uniform(-1, 1, size=(6, 3))
    eps = 1e-6
    fd = np.stack([(dcm(*(a + eps * e).T, form=form) - dcm(*(a - eps * e).T, form=form)) / (2 * eps)
                   for e in np.eye(3)], axis=1)
    np.testing.assert_allclose(dcm_partials(*a.T, form=form), fd, rtol=0, atol=1e-9)


def test_small_angle_printed_dcm_swaps_roll_and_yaw():
    d = 1e-4
    printed = dcm(d, 0.0, 0.0) - np.eye(3)
    consistent = dcm(0.0, 0.0, d, form="213") - np.eye(3)
    np.testing.assert_allclose(printed, consistent, atol=1e-8)      # printed roll acts about z


def test_rotation_and_dcm_reject_bad_input():
    with pytest.raises(ValueError, match="axis"):
        rotation(4, 0.1)
    with pytest.raises(ValueError, match="form"):
        dcm(0.0, 0.0, 0.0, form="xyz")
    with pytest.raises(ValueError, match="broadcast"):
        dcm(np.zeros(2), np.zeros(3), 0.0)
    with pytest.raises(TypeError, match="roll_rad"):
        dcm("a", 0.0, 0.0)
    with pytest.raises(ValueError, match="form"):
        dcm_partials(0.0, 0.0, 0.0, form="12")


@pytest.mark.parametrize("axis", [1.0, 2.5, True, "1", np.float64(3.0)])
def test_rotation_takes_only_an_integer_axis(axis):
    with pytest.raises(ValueError, match=r"axis must be the integer 1, 2 or 3"):
        rotation(axis, 0.1)
    assert np.array_equal(rotation(np.int64(3), 0.1), rotation(3, 0.1))


# --- the 3-2-1 matrix and the field's sensitivity to the angles -------------------------------------------------------------------

@PROPERTY
@given(st.floats(-3, 3), st.floats(-1.5, 1.5), st.floats(-3, 3))
def test_euler_321_dcm_is_a_rotation_and_the_product_of_axis_rotations(phi, theta, psi):
    A = rotations.euler_321_dcm(phi, theta, psi)
    np.testing.assert_allclose(A @ A.T, np.eye(3), atol=1e-14)
    assert np.isclose(np.linalg.det(A), 1.0)
    c, s = np.cos, np.sin
    R1 = np.array([[1, 0, 0], [0, c(phi), s(phi)], [0, -s(phi), c(phi)]])
    R2 = np.array([[c(theta), 0, -s(theta)], [0, 1, 0], [s(theta), 0, c(theta)]])
    R3 = np.array([[c(psi), s(psi), 0], [-s(psi), c(psi), 0], [0, 0, 1]])
    np.testing.assert_allclose(A, R1 @ R2 @ R3, atol=1e-14)


def test_euler_321_dcm_broadcasts_and_rejects_nan():
    assert rotations.euler_321_dcm(np.zeros(4), 0.0, np.zeros(4)).shape == (4, 3, 3)
    with pytest.raises(ValueError, match="pitch_rad"):
        rotations.euler_321_dcm(0.0, np.nan, 0.0)


def test_field_attitude_jacobian_matches_finite_differences():
    rng = np.random.default_rng(5)
    ang = rng.normal(0, 0.5, size=(20, 3))
    M = rng.normal(size=(20, 3))
    J = rotations.field_attitude_jacobian(M, *ang.T)
    h = 1e-6
    for j in range(3):
        e = np.eye(3)[j] * h
        fd = (np.einsum("kij,kj->ki", rotations.euler_321_dcm(*(ang + e).T), M)
              - np.einsum("kij,kj->ki", rotations.euler_321_dcm(*(ang - e).T), M)) / (2 * h)
        np.testing.assert_allclose(J[..., j], fd, atol=1e-8)
    with pytest.raises(ValueError, match="reference"):
        rotations.field_attitude_jacobian(np.ones((20, 2)), *ang.T)
    with pytest.raises(ValueError, match=r"angles \(shape \(4,\)\) must broadcast against the leading"
                       r" axes of reference \(shape \(5, 3\)"):
        rotations.field_attitude_jacobian(np.ones((5, 3)), np.zeros(4), 0, 0)
    assert rotations.field_attitude_jacobian(np.ones(3), np.zeros(4), 0, 0).shape == (4, 3, 3)


def test_tilt_compensation_is_the_level_frame_of_the_321_rotation_without_yaw():
    """Eq. 2.2, written out in heading.py as the thesis prints it, is (R1(roll) R2(pitch))^T m, first two rows."""
    from magcal_lite import heading

    rng = np.random.default_rng(12)
    m = rng.normal(size=(25, 3))
    roll_deg, pitch_deg = rng.uniform(-40, 40, size=(2, 25))
    level = np.einsum("kji,kj->ki", rotations.euler_321_dcm(np.radians(roll_deg), np.radians(pitch_deg), 0.0), m)
    np.testing.assert_allclose(np.stack(heading.tilt_compensate(m, roll_deg, pitch_deg), -1), level[:, :2], atol=1e-14)
