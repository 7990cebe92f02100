"""Tests of magcal_lite.sensors: the magnetometer error model and its inverse."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from magcal_lite.sensors import (
    SensorModel,
    correct,
    measure,
    nonorthogonality_matrix,
    sphere_directions,
)

PROPERTY = settings(deadline=None, max_examples=50, derandomize=True)
angles = st.floats(-0.7, 0.7)


def random_sensor_model(rng, *, field_magnitude=1.0, bias_fraction=0.1, scale_spread=0.05, misalignment_rad=0.02,
                        soft_iron_spread=0.0, noise_std=0.0):
    """A plausible sensor for the property tests: every error drawn uniformly within the given half-widths."""
    upper = np.triu(rng.uniform(-soft_iron_spread, soft_iron_spread, size=(3, 3)), 1)
    return SensorModel(bias=rng.uniform(-bias_fraction, bias_fraction, size=3) * field_magnitude,
                       scale=1.0 + rng.uniform(-scale_spread, scale_spread, size=3),
                       misalignment_rad=rng.uniform(-misalignment_rad, misalignment_rad, size=3),
                       soft_iron=np.eye(3) + upper + upper.T, noise_std=noise_std)


# --- nonorthogonality_matrix --------------------------------------------------------------------

def test_nonorthogonality_identity_at_zero():
    np.testing.assert_array_equal(nonorthogonality_matrix(0.0, 0.0, 0.0), np.eye(3))


@PROPERTY
@given(angles, angles, angles)
def test_nonorthogonality_rows_unit_and_lower_triangular(rho, phi, lam):
    n = nonorthogonality_matrix(rho, phi, lam)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, rtol=0, atol=1e-15)
    assert n[0, 1] == n[0, 2] == n[1, 2] == 0.0
    np.testing.assert_array_equal(n[0], [1.0, 0.0, 0.0])  # x sensing axis is body x
    assert np.isclose(n[0] @ n[1], np.sin(rho))  # y axis tilted by rho towards x


# --- SensorModel --------------------------------------------------------------------------------

def test_sensor_model_matrix_is_n_s_a():
    rng = np.random.default_rng(3)
    scale, angles_, soft = [1.05, 0.97, 1.02], [0.01, -0.02, 0.015], np.eye(3) + 0.02 * rng.normal(size=(3, 3))
    model = SensorModel(bias=[0.1, 0.2, 0.3], scale=scale, misalignment_rad=angles_, soft_iron=soft)
    expected = np.diag(scale) @ nonorthogonality_matrix(*angles_) @ soft
    np.testing.assert_allclose(model.matrix, expected, rtol=1e-15, atol=0)


def test_sensor_model_defaults_are_a_perfect_sensor():
    model = SensorModel()
    np.testing.assert_array_equal(model.matrix, np.eye(3))
    np.testing.assert_array_equal(model.bias, np.zeros(3))
    assert model.noise_std == 0.0


def test_sensor_model_fields_are_read_only_copies():
    bias = np.array([1.0, 2.0, 3.0])
    model = SensorModel(bias=bias)
    bias[0] = 99.0
    assert model.bias[0] == 1.0
    with pytest.raises(ValueError):
        model.bias[0] = 5.0


# --- measure / correct --------------------------------------------------------------------------

def test_measure_noise_free_is_t_b_plus_b():
    model = SensorModel(bias=[0.1, -0.2, 0.3], scale=[1.1, 0.9, 1.0], misalignment_rad=[0.01, 0.02, -0.01])
    field = np.array([[0.2, -0.1, 0.4], [1.0, 0.0, 0.0]])
    np.testing.assert_allclose(measure(field, model), field @ model.matrix.T + model.bias, rtol=1e-15)


@PROPERTY
@given(st.integers(0, 2**32 - 1), st.sampled_from([(3,), (7, 3), (2, 4, 3)]))
def test_correct_inverts_measure(seed, shape):
    rng = np.random.default_rng(seed)
    model = random_sensor_model(rng, field_magnitude=0.5, scale_spread=0.2, misalignment_rad=0.1, soft_iron_spread=0.1)
    field = rng.normal(scale=0.5, size=shape)
    measured = measure(field, model)
    assert measured.shape == shape
    np.testing.assert_allclose(correct(measured, model), field, rtol=1e-10, atol=1e-12)


def test_measure_noise_statistics():
    sigma, n = 0.01, 40_000
    rng = np.random.default_rng(11)
    model = random_sensor_model(rng, noise_std=sigma)
    field = np.tile([0.2, -0.1, 0.4], (n, 1))
    residual = measure(field, model, rng) - (field @ model.matrix.T + model.bias)
    np.testing.assert_allclose(residual.mean(axis=0), 0.0, atol=5 * sigma / np.sqrt(n))
    np.testing.assert_allclose(residual.std(axis=0), sigma, rtol=0.05)


def test_measure_same_seed_same_result_and_noise_present():
    model = SensorModel(noise_std=0.1)
    field = np.zeros((5, 3))
    a = measure(field, model, np.random.default_rng(42))
    b = measure(field, model, np.random.default_rng(42))
    c = measure(field, model, np.random.default_rng(43))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


@pytest.mark.parametrize("rng", [None, 42, np.random.RandomState(0)])
def test_noisy_measure_requires_generator(rng):
    with pytest.raises(TypeError, match="rng"):
        measure([1.0, 0.0, 0.0], SensorModel(noise_std=0.1), rng)


# --- sphere_directions ------------------------------------------------------------------------

@pytest.mark.parametrize("n", [1, 10, 1000])
def test_sphere_directions_unit_norm(n):
    v = sphere_directions(n, np.random.default_rng(n))
    assert v.shape == (n, 3)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, rtol=1e-14)


def test_sphere_directions_roughly_uniform():
    v = sphere_directions(20_000, np.random.default_rng(0))
    np.testing.assert_allclose(v.mean(axis=0), 0.0, atol=0.03)
    np.testing.assert_allclose((v**2).mean(axis=0), 1 / 3, atol=0.02)


# --- bad input ----------------------------------------------------------------------------------

GOOD = SensorModel()
RNG = np.random.default_rng(0)


BAD_INPUT = [
    (lambda: nonorthogonality_matrix("0", 0.0, 0.0), TypeError, "rho_rad"),
    (lambda: nonorthogonality_matrix(0.0, np.nan, 0.0), ValueError, "epsilon_rad"),
    (lambda: nonorthogonality_matrix(0.0, 0.0, np.inf), ValueError, "kappa_rad"),
    (lambda: nonorthogonality_matrix(0.0, 0.0, [0.1]), TypeError, "kappa_rad"),
    (lambda: SensorModel(bias=[1.0, 2.0]), ValueError, "bias"),
    (lambda: SensorModel(bias=[np.nan, 0, 0]), ValueError, "bias"),
    (lambda: SensorModel(bias="abc"), TypeError, "bias"),
    (lambda: SensorModel(scale=[1.0, -1.0, 1.0]), ValueError, "scale"),
    (lambda: SensorModel(scale=np.ones((3, 1))), ValueError, "scale"),
    (lambda: SensorModel(misalignment_rad=[0.0, 1.0, 0.0]), ValueError, "misalignment_rad"),
    (lambda: SensorModel(misalignment_rad=[0.0, np.inf, 0.0]), ValueError, "misalignment_rad"),
    (lambda: SensorModel(soft_iron=np.eye(2)), ValueError, "soft_iron"),
    (lambda: SensorModel(soft_iron=np.full((3, 3), np.nan)), ValueError, "soft_iron"),
    (lambda: SensorModel(soft_iron=np.zeros((3, 3))), ValueError, "soft_iron"),
    (lambda: SensorModel(noise_std=-0.1), ValueError, "noise_std"),
    (lambda: SensorModel(noise_std=np.nan), ValueError, "noise_std"),
    (lambda: SensorModel(noise_std="0.1"), TypeError, "noise_std"),
    (lambda: measure([1.0, 2.0], GOOD), ValueError, "field_true"),
    (lambda: measure([1.0, np.nan, 0.0], GOOD), ValueError, "field_true"),
    (lambda: measure(["a", "b", "c"], GOOD), TypeError, "field_true"),
    (lambda: measure([1.0, 0.0, 0.0], "model"), TypeError, "model"),
    (lambda: correct(np.zeros((4, 2)), GOOD), ValueError, "measured"),
    (lambda: correct([np.inf, 0.0, 0.0], GOOD), ValueError, "measured"),
    (lambda: correct([0.0, 0.0, 0.0], np.eye(3)), TypeError, "model"),
    (lambda: sphere_directions(0, RNG), ValueError, "n_directions"),
    (lambda: sphere_directions(2.0, RNG), ValueError, "n_directions"),
    (lambda: sphere_directions(True, RNG), ValueError, "n_directions"),
    (lambda: sphere_directions(3, None), TypeError, "rng"),
]


@pytest.mark.parametrize("call, exc, name", BAD_INPUT, ids=[f"{c[2]}-{i}" for i, c in enumerate(BAD_INPUT)])
def test_bad_input_names_argument(call, exc, name):
    with pytest.raises(exc, match=rf"\b{name}\b"):
        call()


def test_sensor_models_compare_by_identity_and_hash():
    model = SensorModel(bias=[1.0, 2.0, 3.0])
    assert model == model and model != SensorModel(bias=[1.0, 2.0, 3.0])
    assert {model: 1}[model] == 1
