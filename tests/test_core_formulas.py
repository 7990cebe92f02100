"""Formulas and branches of the core modules that a mutation run (benchmarks/mutation.py, recorded
in benchmarks/mutation.md) changed without any other test failing: each test here fails on the
mutant it names."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter as FilterPyKF
from scipy.stats import chi2

from magcal_lite.kalman import nees_bounds, nis_bounds, run_filter_batch


def _spd(rng, n, scale=1.0):
    L = rng.normal(size=(n, n))
    return scale * (L @ L.T + 0.5 * np.eye(n))


@pytest.mark.parametrize("backend", ["numpy", "auto"])
@pytest.mark.parametrize("gaps", ["shared", "per trial"])
def test_every_batch_path_is_filterpy_trial_by_trial(backend, gaps):
    """The NumPy paths (one covariance for all trials when they share P0 and their gaps, one per
    trial otherwise) and the compiled one, against filterpy run trial by trial, with a 2 x 4 H and
    a control input (mutants that multiplied H and P elementwise, subtracted the control, or took
    the shared path with gaps that differ passed every other test: the default backend is the
    compiled kernel)."""
    rng = np.random.default_rng(5)
    n, m, trials, steps = 4, 2, 3, 40
    F = 0.9 * np.eye(n) + 0.05 * rng.normal(size=(n, n))
    H, Q, R, B = rng.normal(size=(m, n)), _spd(rng, n, 0.01), _spd(rng, m, 0.5), rng.normal(size=(n, 1))
    zs, us = rng.normal(size=(trials, steps, m)), rng.normal(size=(trials, steps, 1))
    for k in range(trials):
        start = 10 if gaps == "shared" else 5 + 9 * k
        zs[k, start:start + 4] = np.nan
    x0, P0 = rng.normal(size=n), _spd(rng, n)
    run = run_filter_batch(F, H, Q, R, x0, P0, zs, us, B, backend=backend)
    for k in range(trials):
        fp = FilterPyKF(dim_x=n, dim_z=m, dim_u=1)
        fp.x, fp.P, fp.F, fp.H, fp.Q, fp.R, fp.B = x0.copy(), P0.copy(), F, H, Q, R, B
        for j in range(steps):
            fp.predict(u=us[k, j])
            fp.update(None if np.isnan(zs[k, j]).any() else zs[k, j])
            assert np.abs(run.x[k, j] - fp.x).max() < 1e-9 and np.abs(run.P[k, j] - fp.P).max() < 1e-9


def test_the_bounds_of_one_value_are_the_default():
    """nees_bounds(n) and nis_bounds(m) bound a single value: the chi-square quantiles of n dof."""
    for bounds, dof in ((nees_bounds(3), 3), (nis_bounds(2), 2)):
        assert bounds.trials == 1
        assert bounds.lower == pytest.approx(chi2.ppf(0.025, dof)) and bounds.upper == pytest.approx(chi2.ppf(0.975, dof))


def test_the_bounds_hold_their_own_ends():
    b = nis_bounds(3, 20)
    assert b.contains([b.lower, b.upper]).tolist() == [True, True]
    assert b.contains([np.nextafter(b.lower, 0), np.nextafter(b.upper, np.inf)]).tolist() == [False, False]


def _linear_batch(n: int, trials: int, rng):
    from magcal_lite.ekf import BatchExtendedKalmanFilter

    F = 0.95 * np.eye(n) + 0.02 * rng.normal(size=(n, n))
    H = rng.normal(size=(1, n))
    return BatchExtendedKalmanFilter(lambda x: x @ F.T, lambda x: np.broadcast_to(F, (len(x), n, n)),
                                     lambda x: x @ H.T, lambda x: np.broadcast_to(H, (len(x), 1, n)),
                                     0.01 * np.eye(n), [[0.3]], rng.normal(size=(trials, n)), np.eye(n))


def test_a_batch_ekf_trial_in_a_gap_keeps_its_prediction_and_the_others_update():
    """A NaN measurement leaves its trial's x and P as predicted (a mutant that gave the gap a
    gain of 1 instead of 0 moved P and passed every other test)."""
    kf = _linear_batch(3, 4, np.random.default_rng(2))
    kf.predict()
    x_pred, P_pred = kf.x.copy(), kf.P.copy()
    z = np.array([[0.5], [np.nan], [-0.2], [1.0]])
    kf.update(z)
    np.testing.assert_array_equal(kf.x[1], x_pred[1])
    np.testing.assert_allclose(kf.P[1], P_pred[1], rtol=0, atol=1e-15)
    assert np.all(np.trace(kf.P[[0, 2, 3]], axis1=-2, axis2=-1) < np.trace(P_pred[[0, 2, 3]], axis1=-2, axis2=-1))


def test_a_batch_ekf_of_one_state_runs():
    """n = 1 is a state (a mutant refused it as empty)."""
    kf = _linear_batch(1, 2, np.random.default_rng(4))
    kf.predict()
    kf.update(np.array([[0.1], [0.2]]))
    assert kf.x.shape == (2, 1) and kf.P.shape == (2, 1, 1)


@pytest.mark.parametrize("measured", [(0, 1, 2, 3, 4, 5), (3, 4, 5)])
def test_the_bias_models_jacobians_of_one_state_are_its_finite_differences(measured):
    """For one state (9,), F is (9, 9) and H (dim_z, 9), the derivatives of f and h (mutants that
    sliced shape[:1] for shape[:-1] built them (9, ...) deep and passed: only batches were tried)."""
    from magcal_lite import attitude, field
    from magcal_lite.ekf import BiasEKFModel

    model = BiasEKFModel(attitude.AttitudeParams(), field.dipole_field(np.arange(5.0)), measured)
    x = np.array([0.2, -0.1, 0.7, 1e-3, -2e-3, 5e-3, 0.02, -0.01, 0.005])
    h = 1e-6
    steps = np.eye(9) * h
    F_fd = np.stack([(model.f(x + d) - model.f(x - d)) / (2 * h) for d in steps], axis=-1)
    H_fd = np.stack([(model.h(x + d, 2) - model.h(x - d, 2)) / (2 * h) for d in steps], axis=-1)
    F, H = model.F_jacobian(x), model.H_jacobian(x, 2)
    assert F.shape == (9, 9) and H.shape == (len(measured) + 3, 9)
    np.testing.assert_allclose(F, F_fd, atol=1e-7)
    np.testing.assert_allclose(H, H_fd, atol=1e-7)


def test_the_attitude_weighted_bias_of_one_pass_is_that_pass_of_a_batch():
    """One pass (n, 3) is accepted and gives what the same pass does in a batch (a mutant that
    refused two-dimensional readings passed: only batches were tried)."""
    from magcal_lite import field, lsq

    rng = np.random.default_rng(12)
    M = field.dipole_field(np.linspace(10.0, 100.0, 80))
    angles = rng.normal(0.0, 0.3, size=(2, 80, 3))
    A = lsq.euler_321_dcm(*np.moveaxis(angles, -1, 0))
    J = lsq.field_attitude_jacobian(M, *np.moveaxis(angles, -1, 0))
    m = np.einsum("nkij,kj->nki", A, M) + [0.02, 0.006, 0.0015] + rng.normal(0.0, 0.005, (2, 80, 3))
    batch = lsq.estimate_bias_attitude_weighted(m, A, M, 0.005, J, 0.03)
    one = lsq.estimate_bias_attitude_weighted(m[1], A[1], M, 0.005, J[1], 0.03)
    assert one.bias.shape == (3,)
    np.testing.assert_allclose(one.bias, batch.bias[1], rtol=1e-12, atol=1e-15)


def test_ellipsoid_fit_takes_ten_readings_and_refuses_a_curve_on_two_quadrics():
    """Ten readings are the documented minimum; readings on Viviani's curve (a sphere cut by a
    cylinder: on two quadrics at once, yet not on a plane) determine no single quadric (mutants
    that asked for eleven, or refused only when both tests failed, passed)."""
    from magcal_lite import scalar_calibration

    rng = np.random.default_rng(3)
    u = rng.normal(size=(10, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    fit = scalar_calibration.fit_ellipsoid(u * [1.2, 1.0, 0.9] + [0.1, -0.2, 0.05])
    np.testing.assert_allclose(fit.centre, [0.1, -0.2, 0.05], atol=1e-9)
    with pytest.raises(ValueError, match="n >= 10"):
        scalar_calibration.fit_ellipsoid(u[:9])
    t = np.linspace(0.0, 2 * np.pi, 200, endpoint=False)
    viviani = np.column_stack([np.cos(t) ** 2, np.cos(t) * np.sin(t), np.sin(t)])
    with pytest.raises(ValueError, match="do not determine a quadric"):
        scalar_calibration.fit_ellipsoid(viviani)


@pytest.mark.parametrize("noise", [0.7, 3.0])
def test_the_bias_estimator_uses_three_sigma_squared_at_any_noise(noise):
    """On readings whose |m - b|^2 is exactly H^2 + 3 sigma^2 the estimate is b. The test of the
    same name in test_scalar_calibration.py runs at sigma = 2, where sigma**2 == sigma*2: a mutant
    that wrote 3 * s * 2 passed it."""
    from magcal_lite import lsq, sensors

    rng = np.random.default_rng(11)
    u = sensors.sphere_directions(60, rng)
    H = np.where(np.arange(60) % 2, 30.0, 3.0)
    b = np.array([4.0, -2.0, 1.0])
    shell = u * np.sqrt(H**2 + 3 * noise**2)[:, None] + b
    est = lsq.estimate_bias_attitude_independent(shell, H, noise, initial_bias=b + 0.5)
    np.testing.assert_allclose(est.bias, b, atol=1e-7)


def test_the_full_models_variance_jacobian_matches_finite_differences_where_sigma_matters():
    """d var / d theta of the nine-parameter model, at a noise comparable with the field, where
    the 2 sigma^4 tr P^4 term counts (a mutant with 9 P3[i, j] for 8 P3[i, j] passed the test of
    the weighted residuals at 90 nT on 30 000 nT); and D's six entries fill a batch of matrices."""
    from magcal_lite import full_calibration as fc

    rng = np.random.default_rng(6)
    m = rng.normal(size=(40, 3)) * 2.0 + [0.3, -0.1, 0.2]
    H = np.linalg.norm(m, axis=1)
    theta = np.r_[0.2, -0.1, 0.1, 0.05, -0.03, 0.04, 0.02, -0.01, 0.03]
    _, _, var, dvar = fc._full_model(theta, m, H, 1.0)
    for k in range(9):
        e = np.eye(9)[k] * 1e-6
        fd = (fc._full_model(theta + e, m, H, 1.0)[2] - fc._full_model(theta - e, m, H, 1.0)[2]) / 2e-6
        np.testing.assert_allclose(dvar[:, k], fd, rtol=1e-6, atol=1e-8 * np.abs(var).max())
    v = rng.normal(size=(4, 2, 6))
    D = fc.symmetric_from_vector(v)
    assert D.shape == (4, 2, 3, 3)
    np.testing.assert_array_equal(D[1, 0], fc.symmetric_from_vector(v[1, 0]))


def test_nis_marks_only_the_innovations_with_a_gap_over_any_leading_axes():
    """NaN in one S of a (trials, steps) stack gives NaN there and y^T S^-1 y elsewhere (a mutant
    that looked for NaN along the wrong axes passed: only one leading axis was tried)."""
    from magcal_lite.kalman import nis

    rng = np.random.default_rng(8)
    y = rng.normal(size=(2, 3, 2))
    S = np.broadcast_to(_spd(rng, 2), (2, 3, 2, 2)).copy()
    S[1, 2, 0, 1] = np.nan
    got = nis(y, S, allow_nan=True)
    want = np.einsum("...i,...i->...", y, np.linalg.solve(np.where(np.isnan(S), 0.0, S), y[..., None])[..., 0])
    assert np.isnan(got[1, 2]) and np.isfinite(np.delete(got.ravel(), 5)).all()
    np.testing.assert_allclose(np.delete(got.ravel(), 5), np.delete(want.ravel(), 5), rtol=1e-12)


def test_the_igrf_reference_follows_the_runs_dipole_sample_by_sample():
    """IGRF-14 along the run's orbit stays within a fifth of the field's size of the tilted dipole
    at the same instants, and follows its x and z components (a mutant that divided the time step
    into the step numbers passed: only the shape was checked)."""
    from magcal_lite import comparison

    setup = comparison.EstimationSetup.table("5.2")
    igrf = comparison.igrf_reference_field(setup)
    dipole = comparison.simulate_estimation(setup, 2, np.random.default_rng(0)).reference_field_G
    assert np.abs(igrf - dipole).max() < 0.2 * np.abs(dipole).max()
    for axis in (0, 2):
        assert np.corrcoef(igrf[:, axis], dipole[:, axis])[0, 1] > 0.98


def test_a_paired_difference_of_two_trials_is_accepted():
    from magcal_lite import comparison

    a = np.array([[0.02, 0.006, 0.0015], [0.021, 0.0062, 0.0013]])
    out = comparison.paired_difference(a, a[::-1] + 1e-4, np.array([0.02, 0.006, 0.0015]))
    assert np.all(np.isfinite(out.z))
