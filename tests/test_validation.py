"""Tests of the shared input checks in magcal_lite._validation."""

import numpy as np
import pytest

from magcal_lite import _validation
from magcal_lite._validation import as_float_array, as_matrix, as_scalar, as_vectors, check_choice


# --- as_float_array -----------------------------------------------------------------------------

@pytest.mark.parametrize(
    "value, expected",
    [(1, [1.0]), ([1, 2], [1.0, 2.0]), (np.array([True, False]), [1.0, 0.0]), (np.float32(2.5), [2.5])],
)
def test_as_float_array_returns_float64(value, expected):
    out = as_float_array(value, "x")
    assert out.dtype == np.float64
    np.testing.assert_array_equal(np.atleast_1d(out), expected)


@pytest.mark.parametrize(
    "value",
    ["abc", ["a", "b"], np.array([1, "x"], dtype=object), None, [1 + 2j], np.array([1j]), [[1, 2], [3]]],
    ids=["str", "str-list", "object", "None", "complex-list", "complex-array", "ragged"],
)
def test_as_float_array_rejects_non_real_types(value):
    with pytest.raises(TypeError, match="my_arg"):
        as_float_array(value, "my_arg")


@pytest.mark.parametrize("value", [np.nan, [1.0, np.inf], [[-np.inf, 0.0]]])
def test_as_float_array_rejects_non_finite(value):
    with pytest.raises(ValueError, match="my_arg must be finite"):
        as_float_array(value, "my_arg")


def test_as_float_array_allow_nan_keeps_nan_but_rejects_inf():
    out = as_float_array([1.0, np.nan], "x", allow_nan=True)
    assert np.isnan(out[1]) and out[0] == 1.0
    with pytest.raises(ValueError, match="my_arg.*infinite"):
        as_float_array([np.nan, np.inf], "my_arg", allow_nan=True)


def test_as_float_array_counts_bad_values():
    with pytest.raises(ValueError, match="2 value"):
        as_float_array([np.nan, 1.0, np.inf], "x")


# --- as_vectors / as_matrix ---------------------------------------------------------------------

@pytest.mark.parametrize("shape, length", [((3,), 3), ((5, 3), 3), ((2, 4, 2), 2)])
def test_as_vectors_accepts_trailing_length(shape, length):
    assert as_vectors(np.zeros(shape), "v", length).shape == shape


@pytest.mark.parametrize("value", [1.0, [1.0, 2.0], np.zeros((3, 2)), np.zeros((0,))])
def test_as_vectors_rejects_wrong_shape(value):
    with pytest.raises(ValueError, match=r"vec must have shape \(\.\.\., 3\)"):
        as_vectors(value, "vec")


def test_as_vectors_checks_finiteness_and_type_first():
    with pytest.raises(ValueError, match="vec must be finite"):
        as_vectors([1.0, np.nan, 0.0], "vec")
    with pytest.raises(TypeError, match="vec"):
        as_vectors(["a", "b", "c"], "vec")


def test_as_matrix_exact_shape():
    np.testing.assert_array_equal(as_matrix(np.eye(3), "mat"), np.eye(3))
    assert as_matrix(np.zeros((2, 4)), "mat", (2, 4)).shape == (2, 4)
    for bad in [np.eye(2), np.zeros((3, 3, 1)), np.zeros(9)]:
        with pytest.raises(ValueError, match=r"mat must have shape \(3, 3\)"):
            as_matrix(bad, "mat")
    with pytest.raises(ValueError, match="mat must be finite"):
        as_matrix(np.full((3, 3), np.inf), "mat")


# --- as_scalar ----------------------------------------------------------------------------------

@pytest.mark.parametrize("value", [3, 2.5, np.int64(4), np.float32(0.5), -1.0, 0])
def test_as_scalar_accepts_real_numbers(value):
    out = as_scalar(value, "s")
    assert isinstance(out, float) and out == float(value)


@pytest.mark.parametrize("value", [True, "1.0", None, [1.0], np.array([1.0]), 1j])
def test_as_scalar_rejects_non_numbers(value):
    with pytest.raises(TypeError, match="sc must be a real number"):
        as_scalar(value, "sc")


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_as_scalar_rejects_non_finite(value):
    with pytest.raises(ValueError, match="sc must be finite"):
        as_scalar(value, "sc")


@pytest.mark.parametrize("value", [0, 0.0, -1e-300, -5])
def test_as_scalar_positive(value):
    with pytest.raises(ValueError, match="sc must be positive"):
        as_scalar(value, "sc", positive=True)
    assert as_scalar(1e-300, "sc", positive=True) == 1e-300


@pytest.mark.parametrize("value", [-1e-300, -5])
def test_as_scalar_nonnegative_allows_zero(value):
    with pytest.raises(ValueError, match="sd must be >= 0"):
        as_scalar(value, "sd", nonnegative=True)
    assert as_scalar(0, "sd", nonnegative=True) == 0.0


# --- check_covariances ---------------------------------------------------------------------------

SPD, PSD = np.array([[2.0, 1.0], [1.0, 2.0]]), np.array([[1.0, 1.0], [1.0, 1.0]])


@pytest.mark.parametrize("arr, definite, light, match", [
    (np.stack([SPD, SPD, -SPD]), False, False, r"C\[2\] must be positive semi-definite"),
    (np.stack([[SPD, SPD], [SPD, SPD.T + [[0, 1], [0, 0]]]]), False, False, r"C\[1, 1\] must be symmetric"),
    (PSD, True, False, "C must be positive definite; it is singular"),
    (np.diag([1.0, -1.0]), True, False, "C must be positive definite; its smallest eigenvalue is -1"),
    (np.diag([1.0, -1.0]), False, True, "smallest diagonal entry"),
    (np.array([[1.0, 2.0], [2.0, 1.0]]), False, True, r"exceeds sqrt\(P_ii P_jj\) by 1"),
])
def test_check_covariances_names_the_matrix_at_fault(arr, definite, light, match):
    with pytest.raises(ValueError, match=match):
        _validation.check_covariances(arr, "C", definite=definite, light=light)


def test_check_covariances_passes_covariances_and_rounding():
    stack = np.stack([SPD, PSD, 1e-30 * SPD])
    _validation.check_covariances(stack, "C", definite=False)
    _validation.check_covariances(stack, "C", definite=False, light=True)
    _validation.check_covariances(SPD + [[0.0, 1e-15], [0.0, 0.0]], "C", definite=True)   # rounding


# --- check_choice -------------------------------------------------------------------------------

def test_check_choice_returns_valid_value():
    assert check_choice("nT", "unit", ["T", "G", "nT"]) == "nT"
    assert check_choice("b", "unit", iter(["a", "b"])) == "b"  # any iterable, consumed once


@pytest.mark.parametrize("value", ["mT", "g", "", None, 1, ["G"]])
def test_check_choice_message_names_argument_and_lists_choices(value):
    with pytest.raises(ValueError, match=r"unit must be one of 'T', 'G', 'nT'; got") as info:
        check_choice(value, "unit", {"T": 1, "G": 2, "nT": 3})
    assert repr(value) in str(info.value)


@pytest.mark.parametrize("value", [0, -3, 2.0, "3", True, None])
def test_as_count_rejects_non_counts(value):
    with pytest.raises(ValueError, match="n_steps must be a positive integer"):
        _validation.as_count(value, "n_steps")


def test_as_count_ranges():
    assert _validation.as_count(np.int64(4), "k", minimum=4) == 4
    with pytest.raises(ValueError, match="k must be an integer >= 4"):
        _validation.as_count(3, "k", minimum=4)
    with pytest.raises(ValueError, match="k must be an integer from 1 to 13"):
        _validation.as_count(14, "k", maximum=13)


def test_check_rng_names_the_argument():
    rng = np.random.default_rng(1)
    assert _validation.check_rng(rng) is rng
    with pytest.raises(TypeError, match="noise_rng must be a numpy.random.Generator"):
        _validation.check_rng(42, "noise_rng")


# --- rng_keyword ---------------------------------------------------------------------------------

def test_rng_keyword_takes_the_former_positional_rng_and_the_keyword_alike():
    import inspect

    @_validation.rng_keyword(1)
    def draw(n_draws, scale=1.0, *, rng):
        return scale * rng.uniform(size=n_draws)

    assert inspect.signature(draw).parameters["rng"].kind is inspect.Parameter.KEYWORD_ONLY
    assert draw.__kwdefaults__ is None

    @_validation.rng_keyword(0)
    def scaled(*, rng, scale=2.0):
        return scale * rng.uniform()

    assert scaled.__kwdefaults__ == {"scale": 2.0}
    assert scaled(np.random.default_rng(1)) == scaled(rng=np.random.default_rng(1))
    by_keyword = draw(3, rng=np.random.default_rng(1))
    np.testing.assert_array_equal(draw(3, np.random.default_rng(1)), by_keyword)
    np.testing.assert_array_equal(draw(3, np.random.default_rng(1), 2.0), 2 * by_keyword)
    np.testing.assert_array_equal(draw(3, 2.0, rng=np.random.default_rng(1)), 2 * by_keyword)
    with pytest.raises(TypeError, match="rng"):
        draw(3)
