"""Tests of magcal_lite.realtime_calibration: the scalar measurement, its noise, and the filters."""

import numpy as np
import pytest

from magcal_lite import ekf, lsq, sensors, ukf
from magcal_lite import realtime_calibration as rtc

SIGMA = 50.0
THETA = np.array([2270.0, 650.0, 160.0, 0.012, -0.02, 0.005, 0.004, -0.003, 0.002])


def _sensor_matrix(theta):
    return np.linalg.inv(np.eye(3) + lsq.symmetric_from_vector(theta[3:]))      # symmetric T, I + D = T^-1


@pytest.fixture(scope="module")
def tumbling():
    """Readings of a sensor turning through all directions of a field of varying magnitude."""
    rng = np.random.default_rng(17)
    n = 800
    directions = sensors.sphere_directions(n, rng)
    H = 30_000.0 + 8_000.0 * np.sin(np.linspace(0, 6 * np.pi, n))
    B = directions * H[:, None]
    clean = B @ _sensor_matrix(THETA).T + THETA[:3]
    return dict(B=B, H=H, clean=clean, rng=rng)


def test_the_measurement_is_the_least_squares_residual():
    rng = np.random.default_rng(1)
    m = rng.normal(0.0, 3e4, size=(40, 3))
    H = np.linalg.norm(m, axis=1) * 0.98
    r, J = lsq.full_calibration_residuals(THETA, m, H, SIGMA)
    z = rtc.scalar_measurement(m, H)
    np.testing.assert_allclose(z - rtc.predicted_measurement(THETA, m, SIGMA), r, rtol=0, atol=1e-6 * np.abs(z).max())
    np.testing.assert_allclose(rtc.measurement_jacobian(THETA, m, SIGMA), -J, rtol=1e-10, atol=1e-9 * np.abs(J).max())
    # the bias alone is the full model with D = 0, and lsq's scalar residual
    full0 = np.r_[THETA[:3], np.zeros(6)]
    np.testing.assert_allclose(rtc.predicted_measurement(THETA[:3], m, SIGMA), rtc.predicted_measurement(full0, m, SIGMA))
    np.testing.assert_allclose(z - rtc.predicted_measurement(THETA[:3], m, SIGMA),
                               lsq.scalar_residuals(THETA[:3], m, H, SIGMA), rtol=0, atol=1e-6 * np.abs(z).max())
    np.testing.assert_allclose(rtc.measurement_jacobian(THETA[:3], m, SIGMA),
                               rtc.measurement_jacobian(full0, m, SIGMA)[:, :3], rtol=1e-12)


def test_the_jacobian_agrees_with_finite_differences():
    rng = np.random.default_rng(2)
    m = rng.normal(0.0, 3e4, size=(5, 3))
    J = rtc.measurement_jacobian(THETA, m, SIGMA)
    steps = np.r_[np.full(3, 1e-2), np.full(6, 1e-7)]
    fd = np.stack([(rtc.predicted_measurement(THETA + h * e, m, SIGMA) - rtc.predicted_measurement(THETA - h * e, m, SIGMA))
                   / (2 * h) for h, e in zip(steps, np.eye(9))], axis=-1)
    np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-6 * np.abs(J).max())


def test_the_noise_is_centred_and_of_the_modelled_variance():
    rng = np.random.default_rng(3)
    B = np.array([21_000.0, -8_000.0, 30_000.0])
    clean = _sensor_matrix(THETA) @ B + THETA[:3]
    m = clean + rng.normal(0.0, SIGMA, size=(400_000, 3))
    resid = rtc.scalar_measurement(m, np.linalg.norm(B)) - rtc.predicted_measurement(THETA, m, SIGMA)
    var = rtc.measurement_variance(THETA, clean, SIGMA)
    assert abs(resid.mean()) < 4 * resid.std() / np.sqrt(resid.size)
    assert abs(resid.var() / var - 1) < 4 * np.sqrt(2 / resid.size)
    # with D = 0: 4 sigma^2 |m - b|^2 + 6 sigma^4
    np.testing.assert_allclose(rtc.measurement_variance(THETA[:3], clean, SIGMA),
                               4 * SIGMA**2 * np.sum((clean - THETA[:3]) ** 2) + 6 * SIGMA**4, rtol=1e-12)


def test_the_functions_broadcast_over_trials_and_sigma_points():
    rng = np.random.default_rng(4)
    theta = THETA + rng.normal(size=(4, 19, 9)) * np.r_[[10.0] * 3, [1e-3] * 6]
    m = rng.normal(0.0, 3e4, size=(4, 1, 3))
    for fn in (rtc.predicted_measurement, rtc.measurement_variance, rtc.measurement_jacobian):
        got = fn(theta, m, SIGMA)
        want = np.array([[fn(theta[j, l], m[j, 0], SIGMA) for l in range(19)] for j in range(4)])
        np.testing.assert_allclose(got, want, rtol=1e-12)


def test_the_fisher_information_is_the_weighted_jacobian_product(tumbling):
    F = rtc.fisher_information(THETA, tumbling["clean"], tumbling["H"], SIGMA)
    J = rtc.measurement_jacobian(THETA, tumbling["clean"], SIGMA)
    var = rtc.measurement_variance(THETA, tumbling["clean"], SIGMA)
    np.testing.assert_allclose(F, J.T @ (J / var[:, None]), rtol=1e-9)
    Fb = rtc.fisher_information(THETA[:3], tumbling["clean"], tumbling["H"], SIGMA)
    assert Fb.shape == (3, 3) and np.all(np.linalg.eigvalsh(Fb) > 0)


@pytest.mark.parametrize("method", ["ukf", "ekf"])
def test_the_filters_converge_to_the_bound_on_rich_data(tumbling, method):
    rng = np.random.default_rng(5)
    N = 30
    m = tumbling["clean"] + rng.normal(0.0, SIGMA, size=(N,) + tumbling["clean"].shape)
    P0 = np.diag([500.0**2] * 3 + [0.02**2] * 6)
    run = rtc.calibrate_realtime(m, tumbling["H"], SIGMA, method=method, x0=THETA + np.r_[200.0, -100, 50, [0.0] * 6],
                                 P0=P0, truth=THETA)
    bound = np.sqrt(np.diag(np.linalg.inv(rtc.fisher_information(THETA, tumbling["clean"], tumbling["H"], SIGMA))))
    z = (run.x[:, -1] - THETA) / bound
    assert run.x.shape == (N, 801, 9) and run.nis.shape == (N, 800) and run.P.shape == (N, 9, 9)
    assert np.all(np.abs(z.mean(axis=0)) < 4 / np.sqrt(N) + 0.3)
    assert np.all(np.abs(np.sqrt(np.mean(z**2, axis=0)) - 1) < 0.5)
    np.testing.assert_allclose(np.sqrt(run.P_diag[:, -1]).mean(axis=0) / bound, 1, atol=0.05)
    assert 7 < run.nees[:, -1].mean() < 12 and abs(np.nanmean(run.nis) - 1) < 0.05


def test_one_trial_equals_a_batch_of_one_and_the_bias_alone_runs(tumbling):
    rng = np.random.default_rng(6)
    m = tumbling["clean"][:200] + rng.normal(0.0, SIGMA, size=(200, 3))
    H = tumbling["H"][:200]
    one = rtc.calibrate_realtime(m, H, SIGMA, alpha=0.5)
    many = rtc.calibrate_realtime(m[None], H, SIGMA, alpha=0.5)
    assert one.x.shape == (201, 9) and one.P.shape == (9, 9) and one.nees is None
    np.testing.assert_array_equal(one.x, many.x[0])
    bias = rtc.calibrate_realtime(m, H, SIGMA, parameters="bias", method="ekf")
    assert bias.x.shape == (201, 3) and bias.parameter_names == ["b_x", "b_y", "b_z"]
    assert np.array_equal(bias.D, np.zeros((3, 3))) and bias.bias.shape == (3,)
    corrected = one.correct(m)
    want = (m - one.bias) @ (np.eye(3) + one.D)
    np.testing.assert_allclose(corrected, want, rtol=1e-12)


def test_whitening_is_the_same_update_as_the_noise_variance():
    """The batched, whitened UKF against one UnscentedKalmanFilter given R_k = sigma_k^2 and h_k."""
    rng = np.random.default_rng(7)
    B = sensors.sphere_directions(150, rng) * 30_000.0
    H = np.full(150, 30_000.0)
    m = B @ _sensor_matrix(THETA).T + THETA[:3] + rng.normal(0.0, SIGMA, size=(150, 3))
    P0 = np.diag([1000.0**2] * 3 + [0.02**2] * 6)
    run = rtc.calibrate_realtime(m, H, SIGMA, P0=P0, alpha=0.5)
    kf = ukf.UnscentedKalmanFilter(lambda x: x, lambda x: x[:1], np.zeros((9, 9)), np.eye(1), np.zeros(9), P0,
                                   alpha=0.5)
    z = rtc.scalar_measurement(m, H)
    for k in range(150):
        kf.predict()
        var = rtc.measurement_variance(kf.x, m[k], SIGMA)
        kf.update([z[k]], R=[[var]], h=lambda x, k=k: np.atleast_1d(rtc.predicted_measurement(x, m[k], SIGMA)))
        np.testing.assert_allclose(run.nis[k], kf.nis, rtol=1e-6)
    scale = np.r_[[1e3] * 3, [1e-2] * 6]                          # nT, and - for D
    assert np.all(np.abs(run.x[-1] - kf.x) < 1e-9 * scale), np.abs(run.x[-1] - kf.x) / scale


def test_missing_samples_are_skipped(tumbling):
    rng = np.random.default_rng(8)
    m = tumbling["clean"][:100] + rng.normal(0.0, SIGMA, size=(2, 100, 3))
    m[1, 40:60] = np.nan
    run = rtc.calibrate_realtime(m, tumbling["H"][:100], SIGMA, method="ekf")
    assert np.isnan(run.nis[1, 40:60]).all() and np.isfinite(run.nis[0]).all()
    np.testing.assert_array_equal(run.x[1, 40:61], np.broadcast_to(run.x[1, 40], (21, 9)))
    assert np.isfinite(run.x).all()


def test_the_builder_gives_the_two_filters():
    x0 = np.zeros((3, 9))
    P0 = np.eye(9)
    assert isinstance(rtc.realtime_filter("ukf", x0, P0), ukf.BatchUnscentedKalmanFilter)
    kf = rtc.realtime_filter("ekf", x0, P0)
    assert isinstance(kf, ekf.BatchExtendedKalmanFilter)
    with pytest.raises(RuntimeError, match="pass h to update"):
        kf.update(np.zeros((3, 1)))


@pytest.mark.parametrize("kwargs, error, message", [
    (dict(method="pf"), ValueError, "method must be one of"),
    (dict(parameters="scale"), ValueError, "parameters must be one of"),
    (dict(P0=-np.eye(9)), ValueError, "P0 must be positive definite"),
    (dict(P0=np.eye(3)), ValueError, "P0 must have shape"),
    (dict(x0=np.zeros(4)), ValueError, "x0 must have shape"),
    (dict(truth=np.zeros(4)), ValueError, "truth must have shape"),
    (dict(Q=-np.eye(9)), ValueError, "Q must be positive semi-definite"),
    (dict(alpha=0.0), ValueError, "alpha must be positive"),
])
def test_bad_input_is_refused_naming_the_argument(tumbling, kwargs, error, message):
    with pytest.raises(error, match=message):
        rtc.calibrate_realtime(tumbling["clean"][:10], tumbling["H"][:10], SIGMA, **kwargs)


def test_bad_data_are_refused(tumbling):
    m, H = tumbling["clean"][:10], tumbling["H"][:10]
    with pytest.raises(ValueError, match="measured must have shape"):
        rtc.calibrate_realtime(m[:, :2], H, SIGMA)
    with pytest.raises(ValueError, match="reference_norm must hold positive"):
        rtc.calibrate_realtime(m, -H, SIGMA)
    with pytest.raises(ValueError, match="reference_norm must hold positive"):
        rtc.calibrate_realtime(m, H[:5], SIGMA)
    with pytest.raises(ValueError, match="noise_std must be positive"):
        rtc.calibrate_realtime(m, H, 0.0)
    with pytest.raises(ValueError, match="theta must have shape"):
        rtc.predicted_measurement(np.zeros(4), m, SIGMA)
    with pytest.raises(ValueError, match="reference_norm must be positive"):
        rtc.scalar_measurement(m, np.zeros(10))


def test_the_variance_formula_with_a_large_d():
    """eq. rt-variance term by term, with D large enough that (I + D) and (I + D)^2 differ clearly."""
    theta = np.r_[100.0, -50.0, 20.0, 0.3, -0.2, 0.1, 0.15, -0.1, 0.05]
    m = np.array([[21_000.0, -8_000.0, 30_000.0], [-5_000.0, 12_000.0, 1_000.0]])
    P = np.eye(3) + lsq.symmetric_from_vector(theta[3:])
    P2 = P @ P
    want = 4 * SIGMA**2 * np.sum(((m - theta[:3]) @ P2.T) ** 2, axis=1) + 2 * SIGMA**4 * np.trace(P2 @ P2)
    np.testing.assert_allclose(rtc.measurement_variance(theta, m, SIGMA), want, rtol=1e-12)
    h = np.sum(m * m, axis=1) - np.sum(((m - theta[:3]) @ P.T) ** 2, axis=1) + SIGMA**2 * np.trace(P2)
    np.testing.assert_allclose(rtc.predicted_measurement(theta, m, SIGMA), h, rtol=1e-12)


def test_trials_of_a_batch_are_independent(tumbling):
    """Each trial is whitened with its own noise model: a batch equals its trials run one by one."""
    rng = np.random.default_rng(12)
    clean = tumbling["clean"][:150]
    m = np.stack([clean, 2.0 * clean]) + rng.normal(0.0, SIGMA, size=(2, 150, 3))    # fields of two sizes
    H = np.stack([tumbling["H"][:150], 2.0 * tumbling["H"][:150]])
    P0 = np.diag([1000.0**2] * 3 + [0.02**2] * 6)
    for method in ("ukf", "ekf"):
        both = rtc.calibrate_realtime(m, H, SIGMA, method=method, P0=P0, alpha=0.5)
        for j in range(2):
            one = rtc.calibrate_realtime(m[j], H[j], SIGMA, method=method, P0=P0, alpha=0.5)
            np.testing.assert_allclose(both.x[j], one.x, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(both.nis[j], one.nis, rtol=1e-7)


def test_the_nees_is_the_final_error_against_the_final_covariance(tumbling):
    rng = np.random.default_rng(13)
    m = tumbling["clean"][:120] + rng.normal(0.0, SIGMA, size=(3, 120, 3))
    run = rtc.calibrate_realtime(m, tumbling["H"][:120], SIGMA, P0=np.diag([500.0**2] * 3 + [0.02**2] * 6),
                                 truth=THETA)
    e = THETA - run.x[:, -1]
    np.testing.assert_allclose(run.nees[:, -1], np.einsum("ni,ni->n", e, np.linalg.solve(run.P, e[..., None])[..., 0]),
                               rtol=1e-9)
    np.testing.assert_allclose(run.P_diag[:, -1], np.diagonal(run.P, axis1=1, axis2=2), rtol=1e-12)


def test_mismatched_shapes_are_named():
    rng = np.random.default_rng(14)
    m = rng.normal(0.0, 3e4, size=(2, 10, 3))
    H = np.linalg.norm(m[0], axis=1)
    with pytest.raises(ValueError, match="x0 must have 2 rows"):
        rtc.calibrate_realtime(m, H, SIGMA, x0=np.zeros((3, 9)))
    with pytest.raises(ValueError, match=r"measured must have shape .*got \(10, 2\)"):
        rtc.calibrate_realtime(m[0, :, :2], H, SIGMA)
    with pytest.raises(ValueError, match="reference_norm .* must broadcast"):
        rtc.scalar_measurement(m[0], H[:4])


def test_the_comparison_harness_runs_the_realtime_calibration_on_its_trials():
    from magcal_lite import comparison

    setup = comparison.EstimationSetup.table("5.3")
    data = comparison.simulate_estimation(setup, 6, np.random.default_rng(21))
    b = np.array(setup.true_bias_G)
    H = np.linalg.norm(data.reference_field_G[1:], axis=1)
    for method in ("ukf", "ekf"):
        run = comparison.realtime_bias(data, method=method)
        direct = rtc.calibrate_realtime(data.magnetometer_G[:, 1:], H, setup.magnetometer_std_G, method=method,
                                        parameters="bias", truth=b)
        np.testing.assert_array_equal(run.x, direct.x)
        np.testing.assert_array_equal(run.nees, direct.nees)
    full = comparison.realtime_bias(data, method="ekf", parameters="full", n_trials=2, alpha=1.0)
    assert full.x.shape == (2, setup.n_steps + 1, 9) and full.bias.shape == (2, 3)
    e = full.x[:, -1] - np.r_[b, np.zeros(6)]                     # the NEES is against b and D = 0
    np.testing.assert_allclose(full.nees[:, -1], np.einsum("ni,ni->n", e, np.linalg.solve(full.P, e[..., None])[..., 0]),
                               rtol=1e-9)
    with pytest.raises(ValueError, match="parameters"):
        comparison.realtime_bias(data, parameters="scale")
    with pytest.raises(ValueError, match="n_trials"):
        comparison.realtime_bias(data, n_trials=7)
    with pytest.raises(TypeError, match="EstimationData"):
        comparison.realtime_bias(data.magnetometer_G)
    for wrong in ({"truth": b}, {"measured": data.magnetometer_G}, {"sigma": 0.01}):
        with pytest.raises(TypeError, match=f"takes the filter options .*; got {next(iter(wrong))}"):
            comparison.realtime_bias(data, n_trials=1, **wrong)



def test_a_truth_per_trial_gives_each_trial_its_own_nees(tumbling):
    rng = np.random.default_rng(8)
    m = tumbling["clean"][:100] + rng.normal(0.0, SIGMA, size=(3, 100, 3))
    H = tumbling["H"][:100]
    common = rtc.calibrate_realtime(m, H, SIGMA, parameters="bias", method="ekf", truth=THETA[:3])
    per_trial = rtc.calibrate_realtime(m, H, SIGMA, parameters="bias", method="ekf",
                                       truth=np.stack([THETA[:3], THETA[:3], THETA[:3] + 10.0]))
    assert per_trial.nees.shape == (3, 101)
    np.testing.assert_array_equal(per_trial.nees[:2], common.nees[:2])
    assert not np.allclose(per_trial.nees[2], common.nees[2])
