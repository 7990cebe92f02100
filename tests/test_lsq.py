"""Tests of magcal_lite.lsq: the line fit, the bias with and without attitude, the full calibration,
the ellipsoid fit, and the figures of the least-squares chapter."""

import importlib
import warnings

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from magcal_lite import constants as C
from magcal_lite import field, full_calibration, lsq, scalar_calibration, sensors
from magcal_lite.plotting import least_squares as plots

PROPERTY = settings(deadline=None, max_examples=40, derandomize=True)
D_INDEX = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]


def quarter_orbit(rng, n=600, unit="nT", angle_sd=0.02):
    u = field.argument_of_latitude_deg(C.TIME_STEP_S * np.arange(n), u0_deg=1.0)
    M = field.dipole_field(u, unit=unit)
    A = lsq.euler_321_dcm(*rng.normal(0.0, angle_sd, size=(n, 3)).T)
    return A, M, np.einsum("kij,kj->ki", A, M)


def tumbling_orbit(n=2200):
    t = C.TIME_STEP_S * np.arange(n)
    M = field.dipole_field(field.argument_of_latitude_deg(t, u0_deg=1.0), unit="nT")
    A = lsq.euler_321_dcm(0.011 * t, 0.007 * t + 0.3, 0.005 * t)
    return np.einsum("kij,kj->ki", A, M), np.linalg.norm(M, axis=1)


# --- fit_line and solve_least_squares ----------------------------------------------------------

def test_fit_line_exact_on_a_line_and_unpacks():
    x = np.array([0.0, 1.0, 2.0, 5.0])
    a, b = lsq.fit_line(x, 3.0 - 2.0 * x)
    assert np.isclose(a, 3.0) and np.isclose(b, -2.0)
    assert np.allclose(lsq.fit_line(x, 3.0 - 2.0 * x)(x), 3.0 - 2.0 * x)


@PROPERTY
@given(st.integers(0, 2**32 - 1), st.integers(3, 60))
def test_fit_line_matches_lstsq_and_zeroes_the_gradient(seed, n):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-10, 10, n)
    y = rng.normal(size=n) + 0.3 * x
    fit = lsq.fit_line(x, y)
    ref = np.linalg.lstsq(np.column_stack([np.ones(n), x]), y, rcond=None)[0]
    np.testing.assert_allclose([fit.intercept, fit.slope], ref, rtol=1e-9, atol=1e-12)
    r = y - fit.intercept - fit.slope * x
    assert abs(r.sum()) < 1e-9 * n and abs((x * r).sum()) < 1e-8 * n      # the normal equations


def test_fit_line_fig_4_1_and_the_printed_sign_is_wrong():
    x = np.array([-1.3, -0.1, 0.2, 1.3])
    y = x**3 - x + 1
    a, b = lsq.fit_line(x, y)
    assert np.isclose(a, 0.9601, atol=1e-4) and np.isclose(b, 0.6670, atol=1e-4)
    assert not np.isclose(y.mean() + b * x.mean(), a, atol=1e-3)


@pytest.mark.parametrize("x, y, match", [
    ([1.0], [2.0], "at least 2"),
    ([1.0, 1.0, 1.0], [1.0, 2.0, 3.0], "distinct"),
    ([1.0, 2.0], [1.0, 2.0, 3.0], "same length"),
    ([[1.0, 2.0]], [[1.0, 2.0]], "1-D"),
    ([1.0, np.nan], [1.0, 2.0], "finite"),
])
def test_fit_line_rejects_bad_input(x, y, match):
    with pytest.raises(ValueError, match=match):
        lsq.fit_line(x, y)


def test_fit_line_rejects_non_numeric():
    with pytest.raises(TypeError, match="x"):
        lsq.fit_line(["a", "b"], [1.0, 2.0])


def test_solve_least_squares_names_the_unobservable_combination():
    X = np.column_stack([np.ones(5), np.arange(5.0), 2 * np.arange(5.0)])
    with pytest.raises(ValueError, match="rank deficient"):
        lsq.solve_least_squares(X, np.arange(5.0))
    with pytest.raises(ValueError, match="must be"):
        lsq.solve_least_squares(np.ones(5), np.ones(5))
    X2 = np.column_stack([np.ones(5), np.arange(5.0)])
    np.testing.assert_allclose(lsq.solve_least_squares(X2, 1 + 2 * np.arange(5.0)), [1, 2])


# --- estimate_bias (eq. 5.4) and its bound ------------------------------------------------------

def test_estimate_bias_exact_without_noise_and_batched():
    rng = np.random.default_rng(1)
    A, M, B = quarter_orbit(rng, n=50, unit="G", angle_sd=0.5)
    one = lsq.estimate_bias(B + C.TRUE_BIAS_G, A, M)
    np.testing.assert_allclose(one.bias, C.TRUE_BIAS_G, atol=1e-15)
    assert one.covariance is None and one.n_samples == 50
    batch = B + C.TRUE_BIAS_G + rng.normal(0, 0.01, size=(7, 50, 3))
    est = lsq.estimate_bias(batch, A, M, noise_std=0.01)
    assert est.bias.shape == (7, 3)
    np.testing.assert_allclose(est.bias[3], (batch[3] - B).mean(axis=0), atol=1e-15)
    np.testing.assert_allclose(est.covariance, 0.01**2 / 50 * np.eye(3))


def test_estimate_bias_attains_the_crlb_by_monte_carlo():
    rng = np.random.default_rng(2)
    A, M, B = quarter_orbit(rng, unit="G")
    sigma = 0.05
    est = lsq.estimate_bias(B + C.TRUE_BIAS_G + rng.normal(0, sigma, size=(4000, 600, 3)), A, M, sigma)
    ratio = est.bias.std(axis=0, ddof=1) / np.sqrt(np.diag(lsq.crlb_bias(sigma, n_samples=600)))
    assert np.all(np.abs(ratio - 1) < 0.03)


@pytest.mark.parametrize("args, match", [
    ((np.ones((5, 3)), np.tile(np.eye(3), (4, 1, 1)), np.ones((5, 3))), "dcm must have shape"),
    ((np.ones((5, 3)), np.tile(np.eye(3), (5, 1, 1)), np.ones((4, 3))), "reference must have shape"),
    ((np.ones(3), np.tile(np.eye(3), (1, 1, 1)), np.ones((1, 3))), r"\(\.\.\., n, 3\)"),
    ((np.ones((5, 3)), 2 * np.tile(np.eye(3), (5, 1, 1)), np.ones((5, 3))), "rotation"),
    ((np.full((5, 3), np.inf), np.tile(np.eye(3), (5, 1, 1)), np.ones((5, 3))), "finite"),
])
def test_estimate_bias_rejects_bad_input(args, match):
    with pytest.raises(ValueError, match=match):
        lsq.estimate_bias(*args)


def test_estimate_bias_rejects_bad_noise():
    eye = np.tile(np.eye(3), (5, 1, 1))
    with pytest.raises(ValueError, match="noise_std"):
        lsq.estimate_bias(np.ones((5, 3)), eye, np.ones((5, 3)), noise_std=-1.0)
    with pytest.raises(TypeError, match="noise_std"):
        lsq.estimate_bias(np.ones((5, 3)), eye, np.ones((5, 3)), noise_std="1")


def test_crlb_bias_both_cases_and_singular_geometry():
    np.testing.assert_allclose(lsq.crlb_bias(2.0, n_samples=8), 0.5 * np.eye(3))
    B = np.array([[1.0, 0, 0], [0, 2.0, 0], [0, 0, 3.0], [0, 0, -1.0]])
    np.testing.assert_allclose(lsq.crlb_bias(1.0, field_body=B), np.diag([1.0, 1.0, 0.5]))
    with pytest.raises(ValueError, match="unobservable"):
        lsq.crlb_bias(1.0, field_body=np.array([[1.0, 0, 0], [0, 1.0, 0], [2.0, 1.0, 0]]))
    with pytest.raises(ValueError, match="exactly one"):
        lsq.crlb_bias(1.0)
    with pytest.raises(ValueError, match="exactly one"):
        lsq.crlb_bias(1.0, n_samples=3, field_body=B)
    with pytest.raises(ValueError, match="n_samples"):
        lsq.crlb_bias(1.0, n_samples=0)
    with pytest.raises(ValueError, match="zero vectors"):
        lsq.crlb_bias(1.0, field_body=np.zeros((4, 3)))


def test_weak_direction_and_its_input_checks():
    wd = lsq.weak_direction(np.diag([3.0, 0.1, 2.0]))
    np.testing.assert_allclose(wd.direction, [0, 1, 0])
    assert np.isclose(wd.condition, 30.0)
    assert lsq.weak_direction(np.diag([1.0, 0.0, 1.0])).condition == float("inf")
    with pytest.raises(ValueError, match="square"):
        lsq.weak_direction(np.ones((2, 3)))
    with pytest.raises(ValueError, match="symmetric"):
        lsq.weak_direction(np.array([[1.0, 2.0], [0.0, 1.0]]))


def test_attitude_error_effect_matches_simulation():
    rng = np.random.default_rng(3)
    n = 300
    u = np.linspace(1.0, 95.0, n)
    M = field.dipole_field(u)
    ang = rng.normal(0, 0.02, size=(n, 3))
    A = lsq.euler_321_dcm(*ang.T)
    J = lsq.field_attitude_jacobian(M, *ang.T)
    mu = np.array([0.02, 0.0, -0.01])
    eff = lsq.attitude_error_effect(J, 1e-3, 0.0, mu)
    A_hat = lsq.euler_321_dcm(*(ang + mu).T)
    extra = (np.einsum("kij,kj->ki", A, M) - np.einsum("kij,kj->ki", A_hat, M)).mean(axis=0)
    np.testing.assert_allclose(extra, eff.bias, atol=np.sum(mu**2) * 0.5)
    np.testing.assert_allclose(eff.covariance, 1e-6 / n * np.eye(3))
    with pytest.raises(ValueError, match="jacobian"):
        lsq.attitude_error_effect(np.ones((3, 3)), 1.0, 0.1)
    with pytest.raises(ValueError, match="angle_error_std_rad"):
        lsq.attitude_error_effect(J, 1.0, -0.1)
    with pytest.raises(ValueError, match="angle_error_mean_rad"):
        lsq.attitude_error_effect(J, 1.0, 0.1, [0.0, 0.0])


# --- attitude-independent bias -----------------------------------------------------------------

def test_centred_bias_plain_is_biased_corrected_is_not():
    rng = np.random.default_rng(4)
    _, M, B = quarter_orbit(rng)
    H = np.linalg.norm(M, axis=1)
    b = C.TRUE_BIAS_G * 1e5
    m = B + b + rng.normal(0, 100.0, size=(1500, 600, 3))
    bound = np.sqrt(np.diag(lsq.crlb_bias(100.0, field_body=B)))
    plain = (lsq.centred_bias(m, H, 100.0, correct=False).mean(axis=0) - b) / bound
    corrected = (lsq.centred_bias(m, H, 100.0).mean(axis=0) - b) / bound
    assert np.abs(plain).max() > 0.5 and np.abs(corrected).max() < 0.2


def test_corrected_centring_is_unbiased_by_monte_carlo():
    # The proposition's correction is G - (n-1) sigma^2 I; a factor 2 there leaves a bias of
    # (+15, -11, +30) nT here, about 8 standard errors, as large as plain centring's and of opposite sign.
    rng = np.random.default_rng(41)
    _, M, B = quarter_orbit(rng, n=400)
    H = np.linalg.norm(M, axis=1)
    b = C.TRUE_BIAS_G * 1e5
    sigma, trials = 150.0, 4000
    m = B + b + rng.normal(0, sigma, size=(trials, 400, 3))
    corrected = lsq.centred_bias(m, H, sigma)
    plain = lsq.centred_bias(m, H, sigma, correct=False)
    se = corrected.std(axis=0, ddof=1) / np.sqrt(trials)
    assert np.all(np.abs(corrected.mean(axis=0) - b) < 4 * se)
    assert np.abs(plain.mean(axis=0) - b).max() > 10 * se.max()
    # The same draws with the factor 2 are measurably biased: the test separates the two.
    mt = m - m.mean(axis=-2, keepdims=True)
    z = np.sum(m * m, axis=-1) - H**2
    G = np.einsum("tki,tkj->tij", mt, mt) - 2 * 399 * sigma**2 * np.eye(3)
    rhs = 0.5 * np.einsum("tki,tk->ti", mt, z - z.mean(axis=-1, keepdims=True)) - 399 * sigma**2 * m.mean(axis=-2)
    twice = np.linalg.solve(G, rhs[..., None])[..., 0]
    assert np.abs(twice.mean(axis=0) - b).max() > 6 * se.max()


@pytest.mark.filterwarnings("ignore:Gauss-Newton did not converge:RuntimeWarning")
def test_batched_gauss_newton_warns_for_each_weak_trial():
    rng = np.random.default_rng(42)
    B_good, H = tumbling_orbit(800)
    a = np.linspace(0.0, 1.5 * np.pi, 800)
    u = np.column_stack([np.cos(a), 0.003 * np.sin(3 * a), np.sin(a)])
    B_flat = H[:, None] * u / np.linalg.norm(u, axis=1, keepdims=True)   # same |B|, directions nearly in x-z
    b = np.array([300.0, -200.0, 100.0])
    m = np.stack([B_good, B_flat]) + b + rng.normal(0, 20.0, size=(2, 800, 3))
    with pytest.warns(lsq.UnobservableWarning, match=r"in 1 of 2 trials.*b_y"):
        lsq.estimate_bias_attitude_independent(m, H, 20.0, initial_bias=b)
    with warnings.catch_warnings():
        warnings.simplefilter("error")                      # the good trial alone does not warn
        lsq.estimate_bias_attitude_independent(m[:1], H, 20.0, initial_bias=b)
    with pytest.warns(lsq.UnobservableWarning, match="b_y") as caught:
        lsq.estimate_bias_attitude_independent(m[1], H, 20.0, initial_bias=b)
    assert "trials" not in str(caught[0].message)          # a single run names no trial count


@pytest.mark.parametrize("seed", range(5))
def test_corrected_centring_refuses_a_direction_only_noise_spans(seed):
    # Field exactly in the x-z plane: along y the readings vary by the noise alone, and the
    # corrected G - (n-1) sigma^2 I is zero there up to scatter, of either sign.
    rng = np.random.default_rng(seed)
    a = np.linspace(0.0, np.pi, 400)
    B = 30000.0 * np.column_stack([np.cos(a), np.zeros_like(a), np.sin(a)])
    m = B + np.array([200.0, 100.0, 0.0]) + rng.normal(0, 50.0, size=B.shape)
    with pytest.raises(ValueError, match=r"less than the noise"):
        lsq.centred_bias(m, np.full(400, 30000.0), 50.0)


def test_centred_bias_exact_without_noise():
    rng = np.random.default_rng(6)
    B = 30000.0 * sensors.sphere_directions(50, rng)
    b = np.array([300.0, -200.0, 100.0])
    for correct in (False, True):
        np.testing.assert_allclose(lsq.centred_bias(B + b, np.full(50, 30000.0), 1e-6, correct=correct), b, atol=1e-3)


def test_gauss_newton_reaches_its_bound_and_reports_it():
    rng = np.random.default_rng(7)
    _, M, B = quarter_orbit(rng)
    H = np.linalg.norm(M, axis=1)
    b = C.TRUE_BIAS_G * 1e5
    m = B + b + rng.normal(0, 50.0, size=(1000, 600, 3))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        est = lsq.estimate_bias_attitude_independent(m, H, 50.0)
    bound = np.sqrt(np.diag(lsq.crlb_bias(50.0, field_body=B)))
    assert est.converged.all() and est.iterations < 10
    assert np.all(est.bias.std(axis=0) / bound < 1.15)
    assert np.all(np.abs(est.bias.mean(axis=0) - b) / bound < 0.15)
    np.testing.assert_allclose(np.sqrt(np.diag(est.covariance[0])), bound, rtol=0.02)
    assert est.bias.shape == (1000, 3) and est.cost.shape == (1000,)
    assert abs(np.median(est.cost) / 300 - 1) < 0.1


def test_gauss_newton_single_run_and_start():
    rng = np.random.default_rng(8)
    B, H = tumbling_orbit(800)
    b = np.array([500.0, -300.0, 200.0])
    m = B + b + rng.normal(0, 20.0, size=B.shape)
    est = lsq.estimate_bias_attitude_independent(m, H, 20.0, initial_bias=np.zeros(3))
    assert bool(est.converged) and np.all(np.abs(est.bias - b) < 5 * np.sqrt(np.diag(est.covariance)))


def test_scalar_residuals_zero_mean_at_the_truth():
    rng = np.random.default_rng(9)
    B, H = tumbling_orbit(2000)
    b = np.array([100.0, 50.0, -30.0])
    r = lsq.scalar_residuals(b, B + b + rng.normal(0, 30.0, size=B.shape), H, 30.0)
    sd = np.sqrt(4 * 30.0**2 * H**2 + 6 * 30.0**4)
    assert abs(np.mean(r / sd)) < 4 / np.sqrt(2000)
    assert abs(np.std(r / sd) - 1) < 0.05


def test_unobservable_direction_is_refused_or_warned():
    u = np.linspace(1.0, 95.0, 400)
    M = field.dipole_field(u, unit="nT", inclination_deg=90.0, delta_deg=0.0)
    rng = np.random.default_rng(10)
    m = M + np.array([200.0, 100.0, 0.0]) + rng.normal(0, 50.0, size=M.shape)
    with pytest.raises(ValueError, match=r"direction \[-?0\.0*1? +1\. +-?0\.0*1?\]"):
        lsq.estimate_bias_attitude_independent(m, np.linalg.norm(M, axis=1), 50.0)
    M2 = field.dipole_field(u, unit="nT", inclination_deg=90.0, delta_deg=0.5)
    with pytest.warns(lsq.UnobservableWarning, match="b_y"):
        lsq.estimate_bias_attitude_independent(M2 + 100.0 + rng.normal(0, 50.0, size=M.shape),
                                               np.linalg.norm(M2, axis=1), 50.0, initial_bias=np.full(3, 100.0))


@pytest.mark.parametrize("args, exc, match", [
    ((np.ones((3, 3)), np.ones(3), 1.0), ValueError, "at least 4"),
    ((np.ones((5, 3)), np.ones(4), 1.0), ValueError, "reference_norm must have shape"),
    ((np.ones((5, 3)), -np.ones(5), 1.0), ValueError, "positive"),
    ((np.ones((5, 3)), np.ones(5), 0.0), ValueError, "noise_std"),
    ((np.ones((5, 2)), np.ones(5), 1.0), ValueError, "measured"),
    ((np.full((5, 3), np.nan), np.ones(5), 1.0), ValueError, "finite"),
    ((np.ones((5, 3)), np.ones(5), None), TypeError, "noise_std"),
])
def test_attitude_independent_estimators_reject_bad_input(args, exc, match):
    for fn in (lsq.estimate_bias_attitude_independent, lsq.centred_bias):
        with pytest.raises(exc, match=match):
            fn(*args)


def test_estimate_bias_attitude_independent_warns_when_not_converged():
    B, H = tumbling_orbit(400)
    m = B + 300.0 + np.random.default_rng(11).normal(0, 20.0, size=B.shape)
    with pytest.warns(RuntimeWarning, match="did not converge"):
        lsq.estimate_bias_attitude_independent(m, H, 20.0, max_iterations=1, initial_bias=np.zeros(3))


# --- the full calibration and the ellipsoid fit --------------------------------------------------

@pytest.fixture(scope="module")
def tumbling_sensor():
    B, H = tumbling_orbit()
    model = sensors.SensorModel(bias=[2270.0, 650.0, 160.0], scale=[1.02, 0.98, 1.01],
                                misalignment_rad=[0.01, -0.005, 0.008], noise_std=50.0)
    w, V = np.linalg.eigh(model.matrix @ model.matrix.T)
    D = (V / np.sqrt(w)) @ V.T - np.eye(3)
    return B, H, model, D, sensors.measure(B, model, np.random.default_rng(12))


def test_full_calibration_recovers_bias_and_D(tumbling_sensor):
    B, H, model, D, m = tumbling_sensor
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fc = lsq.estimate_full_calibration(m, H, 50.0)
    sd = np.sqrt(np.diag(fc.covariance))
    err = np.r_[fc.bias - model.bias, [fc.D[i, j] - D[i, j] for i, j in D_INDEX]]
    assert fc.converged and np.all(np.abs(err / sd) < 4.5)
    np.testing.assert_allclose(fc.D, fc.D.T)
    assert fc.parameter_names[0] == "b_x" and len(fc.parameter_names) == 9
    np.testing.assert_allclose(np.linalg.norm(fc.correct(m), axis=1), H, rtol=0.02)


def test_full_calibration_jacobian_matches_finite_differences(tumbling_sensor):
    B, H, model, D, m = tumbling_sensor
    theta = np.r_[model.bias + 3.0, [D[i, j] + 2e-3 for i, j in D_INDEX]]
    r, J = lsq.full_calibration_residuals(theta, m[:100], H[:100], 50.0)
    for k, h in enumerate(np.r_[np.full(3, 1e-3), np.full(6, 1e-8)]):
        e = np.eye(9)[k] * h
        fd = (lsq.full_calibration_residuals(theta + e, m[:100], H[:100], 50.0)[0]
              - lsq.full_calibration_residuals(theta - e, m[:100], H[:100], 50.0)[0]) / (2 * h)
        np.testing.assert_allclose(J[:, k], fd, rtol=1e-5, atol=1e-6 * np.abs(J).max())
    with pytest.raises(ValueError, match="theta"):
        lsq.full_calibration_residuals(theta[:8], m, H, 50.0)


def test_full_calibration_warns_on_nadir_quarter_orbit():
    rng = np.random.default_rng(13)
    _, M, B = quarter_orbit(rng)
    m = B + np.array([2270.0, 650.0, 160.0]) + rng.normal(0, 50.0, size=B.shape)
    with pytest.warns(lsq.UnobservableWarning, match="nearly unobservable"):
        lsq.estimate_full_calibration(m, np.linalg.norm(M, axis=1), 50.0)


def test_full_calibration_falls_back_to_the_ellipsoid_start_and_names_it_if_it_fails(tumbling_sensor, monkeypatch):
    B, H, model, D, m = tumbling_sensor
    calls = []
    fit = lsq.fit_ellipsoid

    def counting_fit(x):
        calls.append(1)
        return fit(x)

    def failing_start(*args):
        raise ValueError("the linear start is not an ellipsoid")

    monkeypatch.setattr(full_calibration, "fit_ellipsoid", counting_fit)
    monkeypatch.setattr(full_calibration, "_linear_full_start", failing_start)
    with warnings.catch_warnings():
        warnings.simplefilter("error")                      # the damped solver recovers: nothing to say
        fc = lsq.estimate_full_calibration(m, H, 50.0)
    assert fc.converged and len(calls) == 1                 # the ellipsoid is fitted once
    with pytest.warns(RuntimeWarning, match="did not converge in 2 steps from the ellipsoid fit.*linear start failed"):
        assert not lsq.estimate_full_calibration(m, H, 50.0, max_iterations=2).converged


def test_full_calibration_constant_field_starts_from_the_ellipsoid_silently():
    rng = np.random.default_rng(43)
    model = sensors.SensorModel(bias=[2270.0, 650.0, 160.0], scale=[1.02, 0.98, 1.01],
                                misalignment_rad=[0.01, -0.005, 0.008], noise_std=50.0)
    m = sensors.measure(30000.0 * sensors.sphere_directions(1500, rng), model, rng)
    with warnings.catch_warnings():
        warnings.simplefilter("error")                      # the right start for a turntable: no warning
        fc = lsq.estimate_full_calibration(m, np.full(1500, 30000.0), 50.0)
    assert fc.converged and np.all(np.abs(fc.bias - model.bias) < 5 * np.sqrt(np.diag(fc.covariance))[:3])


@pytest.mark.parametrize("args, match", [
    ((np.ones((8, 3)), np.ones(8), 1.0), "at least 9"),
    ((np.ones((2, 10, 3)), np.ones(10), 1.0), r"shape \(n, 3\)"),
    ((np.ones((10, 3)), np.ones(9), 1.0), "reference_norm"),
])
def test_full_calibration_rejects_bad_input(args, match):
    with pytest.raises(ValueError, match=match):
        lsq.estimate_full_calibration(*args)


def test_symmetric_from_vector():
    S = lsq.symmetric_from_vector([1, 2, 3, 4, 5, 6])
    np.testing.assert_array_equal(S, [[1, 4, 5], [4, 2, 6], [5, 6, 3]])
    with pytest.raises(ValueError, match="d must have shape"):
        lsq.symmetric_from_vector([1, 2, 3])


def test_ellipsoid_fit_constant_field_and_failure_on_orbit(tumbling_sensor):
    B, H, model, D, m = tumbling_sensor
    rng = np.random.default_rng(14)
    lab = sensors.measure(30000.0 * sensors.sphere_directions(2000, rng), model, rng)
    fit = lsq.fit_ellipsoid(lab)
    assert np.abs(fit.centre - model.bias).max() < 15.0
    assert np.abs(fit.calibration_matrix(30000.0) - np.eye(3) - D).max() < 1e-3
    assert np.isclose(np.linalg.norm(fit.coefficients), 1.0)
    assert np.abs(lsq.fit_ellipsoid(m).centre - model.bias).max() > 500.0     # |B| varies on orbit


def test_ellipsoid_fit_exact_without_noise():
    rng = np.random.default_rng(15)
    T = np.array([[1.1, 0.05, 0.0], [0.05, 0.9, 0.02], [0.0, 0.02, 1.0]])
    c = np.array([3.0, -1.0, 2.0])
    m = sensors.sphere_directions(200, rng) @ T.T + c
    fit = lsq.fit_ellipsoid(m)
    np.testing.assert_allclose(fit.centre, c, atol=1e-9)
    np.testing.assert_allclose(fit.shape_matrix, np.linalg.inv(T @ T.T), atol=1e-9)


@pytest.mark.parametrize("m, match", [
    (np.ones((9, 3)), "n >= 10"),
    (np.ones((20, 3)), "identical"),
    (np.column_stack([np.cos(np.arange(20.0)), np.sin(np.arange(20.0)), np.zeros(20)]), "quadric"),
])
def test_ellipsoid_fit_rejects_degenerate_input(m, match):
    with pytest.raises(ValueError, match=match):
        lsq.fit_ellipsoid(m)
    with pytest.raises(ValueError, match="field_magnitude"):
        lsq.fit_ellipsoid(30.0 * sensors.sphere_directions(50, np.random.default_rng(0))).calibration_matrix(-1.0)


# --- the chapter's figures --------------------------------------------------------------------

@pytest.fixture(scope="module")
def figures():
    x = np.array([-1.3, -0.1, 0.2, 1.3])
    grid = np.linspace(-1.5, 1.5, 50)
    est = np.random.default_rng(0).normal(size=(100, 3))
    u = sensors.sphere_directions(40, np.random.default_rng(1))
    figs = {
        "line": plots.plot_line_fit(x, x**3 - x + 1, 0.96, 0.667, {"cubic": grid**3 - grid + 1}, curve_x=grid),
        "mc": plots.plot_bias_monte_carlo({"ls": est}, np.zeros(3), np.ones(3), unit="G"),
        "bars": plots.plot_error_against_bound({"a": {"bias": np.zeros(3), "sd": np.ones(3)},
                                                "b": {"bias": np.ones(3), "sd": np.ones(3)}}),
        "dirs": plots.plot_field_directions({"a": u}, {"a": np.array([0.0, 1.0, 0.0])}),
    }
    yield figs
    plt.close("all")


@pytest.mark.parametrize("name", ["line", "mc", "bars", "dirs"])
def test_figures_have_units_and_legends(figures, name):
    fig = figures[name]
    for ax in fig.axes:
        for label in (ax.get_xlabel(), ax.get_ylabel()):
            assert label and "[" in label and "]" in label, f"{name}: axis label {label!r} has no unit"
    assert fig.legends or any(ax.get_legend() is not None for ax in fig.axes)


@pytest.mark.parametrize("call, match", [
    (lambda: plots.plot_line_fit([1.0], [1.0], 0.0, 1.0), "x and y"),
    (lambda: plots.plot_line_fit([1.0, 2.0], [1.0, 2.0], 0.0, 1.0, {"c": [1.0]}, curve_x=[0.0, 1.0]), "curves"),
    (lambda: plots.plot_bias_monte_carlo({}, np.zeros(3), np.ones(3), "G"), "estimates"),
    (lambda: plots.plot_bias_monte_carlo({"a": np.ones((5, 3))}, np.zeros(3), -np.ones(3), "G"), "bound_sd"),
    (lambda: plots.plot_error_against_bound({"a": {"bias": np.zeros(3)}}), "keys"),
    (lambda: plots.plot_error_against_bound({}), "rows"),
    (lambda: plots.plot_field_directions({"a": np.ones((4, 3))}, {"b": np.ones(3)}), "weak"),
    (lambda: plots.plot_field_directions({}, {}), "directions"),
])
def test_figures_reject_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()
    plt.close("all")


def test_remaining_public_functions_reject_bad_input(tumbling_sensor):
    B, H, model, D, m = tumbling_sensor
    with pytest.raises(ValueError, match="field_body"):
        lsq.fisher_information_bias(1.0, field_body=np.ones((2, 4, 3)))
    with pytest.raises(ValueError, match="noise_std"):
        lsq.fisher_information_bias(-1.0, n_samples=3)
    with pytest.raises(ValueError, match="bias"):
        lsq.scalar_residuals(np.ones(2), m, H, 50.0)
    with pytest.raises(ValueError, match="initial_bias"):
        lsq.estimate_bias_attitude_independent(m, H, 50.0, initial_bias=np.ones(4))
    fc = lsq.estimate_full_calibration(m, H, 50.0)
    with pytest.raises(ValueError, match="measured"):
        fc.correct(np.ones((4, 2)))
    with pytest.raises(ValueError, match="x"):
        lsq.fit_line([0.0, 1.0], [0.0, 1.0])([np.nan])


# --- the bound with the attitude measured, and the estimator that attains it ----------------------

def _measured_geometry(n=300, seed=5):
    rng = np.random.default_rng(seed)
    M = field.dipole_field(field.argument_of_latitude_deg(2.5 * np.arange(n), u0_deg=1.0))      # G
    angles = np.column_stack([0.3 * np.sin(np.arange(n) / 40), rng.normal(0, 0.05, n), np.arange(n) / 60])
    return M, angles, lsq.field_attitude_jacobian(M, *angles.T)


def test_measured_attitude_bound_is_the_schur_complement_of_the_full_fisher_matrix():
    M, angles, J = _measured_geometry(n=6)
    s, sa = 0.01, np.array([0.02, 0.03, 0.05])
    n = len(M)
    D = np.zeros((6 * n, 3 + 3 * n))                     # rows: m_k (3) and alpha_k (3); columns: b, alpha_1..n
    W = np.zeros((6 * n, 6 * n))
    for k in range(n):
        D[6 * k:6 * k + 3, :3] = np.eye(3)
        D[6 * k:6 * k + 3, 3 + 3 * k:6 + 3 * k] = J[k]
        D[6 * k + 3:6 * k + 6, 3 + 3 * k:6 + 3 * k] = np.eye(3)
        W[6 * k:6 * k + 3, 6 * k:6 * k + 3] = np.eye(3) / s**2
        W[6 * k + 3:6 * k + 6, 6 * k + 3:6 * k + 6] = np.diag(1 / sa**2)
    F = D.T @ W @ D
    schur = F[:3, :3] - F[:3, 3:] @ np.linalg.solve(F[3:, 3:], F[3:, :3])
    np.testing.assert_allclose(lsq.crlb_bias_attitude_measured(s, J, sa), np.linalg.inv(schur), rtol=1e-9)


def test_measured_attitude_bound_runs_from_attitude_known_to_attitude_unknown():
    M, angles, J = _measured_geometry()
    B = np.einsum("kij,kj->ki", lsq.euler_321_dcm(*angles.T), M)
    s = 0.005
    np.testing.assert_allclose(lsq.crlb_bias_attitude_measured(s, J, 0.0), s**2 / len(M) * np.eye(3), rtol=1e-12)
    np.testing.assert_allclose(lsq.crlb_bias_attitude_measured(s, J, 1e4), lsq.crlb_bias(s, field_body=B), rtol=1e-5)
    mid = np.diag(lsq.crlb_bias_attitude_measured(s, J, 0.03))
    assert np.all(mid > s**2 / len(M)) and np.all(mid < np.diag(lsq.crlb_bias(s, field_body=B)))
    with pytest.raises(ValueError, match="attitude_jacobian"):
        lsq.crlb_bias_attitude_measured(s, J[0], 0.03)
    with pytest.raises(ValueError, match="attitude_std_rad"):
        lsq.crlb_bias_attitude_measured(s, J, [0.1, 0.1])


def test_weighted_estimate_attains_the_measured_attitude_bound_and_eq_5_4_does_not():
    M, angles, J = _measured_geometry()
    rng = np.random.default_rng(8)
    s, sa, N = 0.005, 0.03, 2000
    b = np.array([0.0227, 0.0065, 0.0016])
    B = np.einsum("kij,kj->ki", lsq.euler_321_dcm(*angles.T), M)
    m = B + b + rng.normal(0, s, (N,) + B.shape)
    measured_angles = angles + rng.normal(0, sa, (N,) + angles.shape)
    A_hat = lsq.euler_321_dcm(*np.moveaxis(measured_angles, -1, 0))
    J_hat = lsq.field_attitude_jacobian(M, *np.moveaxis(measured_angles, -1, 0))
    wls = lsq.estimate_bias_attitude_weighted(m, A_hat, M, s, J_hat, sa)
    plain = (m - np.einsum("nkij,kj->nki", A_hat, M)).mean(axis=1)
    bound = np.sqrt(np.diag(lsq.crlb_bias_attitude_measured(s, J, sa)))
    predicted_plain = np.sqrt(np.diag(lsq.attitude_error_effect(J, s, sa).covariance))
    assert np.all(np.abs(wls.bias.std(0, ddof=1) / bound - 1) < 0.06)          # attains it (sd to +/- 1.6 %)
    assert np.all(np.abs(plain.std(0, ddof=1) / predicted_plain - 1) < 0.06)
    assert np.all(predicted_plain > 1.1 * bound)                                # eq. 5.4 is not efficient here
    assert np.all(np.abs(wls.bias.mean(0) - b) < 4 * bound / np.sqrt(N) + 2 * sa**2 * 0.5)
    with pytest.raises(ValueError, match="must agree"):
        lsq.estimate_bias_attitude_weighted(m, A_hat[0], M, s, J_hat, sa)


def test_twostep_weighted_centring_is_unbiased_and_reduces_to_the_plain_form():
    M, angles, _ = _measured_geometry(n=600, seed=9)
    B = np.einsum("kij,kj->ki", lsq.euler_321_dcm(*np.column_stack([angles[:, 0], angles[:, 1], 6 * angles[:, 2]]).T), M)
    H = np.linalg.norm(B, axis=1)
    b = np.array([0.0227, 0.0065, 0.0016])
    s = 0.004
    m = B + b + np.random.default_rng(10).normal(0, s, (2000,) + B.shape)
    weighted = scalar_calibration.centred_bias(m, H, s, weighted=True)
    plain = scalar_calibration.centred_bias(m, H, s)
    se = weighted.std(0, ddof=1) / np.sqrt(len(m))
    assert np.all(np.abs(weighted.mean(0) - b) < 4 * se)                          # corrected: unbiased
    w = scalar_calibration.twostep_weights(H, s)
    np.testing.assert_allclose(w, 1 / (4 * s**2 * H**2 + 6 * s**4))
    same_H = scalar_calibration.centred_bias(m[:5], np.full(600, H.mean()), s, weighted=True)
    np.testing.assert_allclose(same_H, scalar_calibration.centred_bias(m[:5], np.full(600, H.mean()), s), rtol=1e-10)
    assert plain.shape == weighted.shape == (2000, 3)
    with pytest.raises(ValueError, match="reference_norm"):
        scalar_calibration.twostep_weights(-H, s)


def test_moved_names_stay_importable_from_lsq():
    from magcal_lite.lsq import centred_bias, estimate_full_calibration

    assert centred_bias is scalar_calibration.centred_bias
    assert estimate_full_calibration is full_calibration.estimate_full_calibration
    assert scalar_calibration.estimate_full_calibration is full_calibration.estimate_full_calibration
    assert lsq.UnobservableWarning is scalar_calibration.UnobservableWarning
    assert lsq.levenberg_marquardt is scalar_calibration.levenberg_marquardt
    for module, names in lsq._MOVED.items():
        assert all(getattr(lsq, name) is getattr(importlib.import_module(module), name) for name in names)
    assert set(full_calibration.__all__) <= set(scalar_calibration.__all__) & set(dir(scalar_calibration))
    with pytest.raises(AttributeError, match="no attribute"):
        scalar_calibration.not_a_function
    with pytest.raises(AttributeError, match="no attribute"):
        lsq.not_a_function
