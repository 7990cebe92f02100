"""The chapters' shared set-ups: the same seed gives the same data, and each is what the package builds."""

from __future__ import annotations

import numpy as np
import pytest

from magcal_lite import attitude, ekf, field, lsq, scenarios, sensors
from magcal_lite import constants as C


def test_random_states_are_the_checks_states():
    states = scenarios.random_attitude_states(500, rng=np.random.default_rng(4))
    again = scenarios.random_attitude_states(500, rng=np.random.default_rng(4))
    assert states.shape == (500, 6) and np.array_equal(states, again)
    assert np.abs(states[:, 0]).max() < 1.2                      # the roll stays off +/-90 deg
    with pytest.raises(TypeError, match="rng"):
        scenarios.random_attitude_states(10, rng=4)


def test_thesis_trials_are_seeded_per_reading_and_are_attitude_simulate():
    deg = scenarios.thesis_trials("deg", 3)
    assert np.array_equal(deg.measurements, scenarios.thesis_trials("deg", 3).measurements)
    rad = scenarios.thesis_trials("rad", 3)
    assert np.allclose(rad.sigma, attitude.thesis_measurement_std("rad"))
    assert not np.allclose(rad.measurements, deg.measurements)
    direct = attitude.simulate(600, attitude.AttitudeParams(), np.random.default_rng(scenarios.TRIAL_SEEDS["deg"]),
                               sigma=attitude.thesis_measurement_std("deg"), n_trials=3)
    assert np.array_equal(direct.measurements, deg.measurements)
    with pytest.raises(ValueError, match="sigma_unit"):
        scenarios.thesis_trials("grad", 3)


def test_filter_runs_are_the_thesis_filters_on_the_trials():
    trials = scenarios.thesis_trials("deg", 2)
    runs = scenarios.thesis_filter_runs(trials, "deg")
    kf = ekf.thesis_filter(measured_states=(3, 4, 5), n_trials=2)
    h = ekf.run_filter(kf, trials.measurements[:, 1:, 3:], truth=trials.states)
    assert np.array_equal(h.x, runs.ekf2.x) and np.array_equal(kf.P, runs.ekf2_final_P)
    assert runs.ekf1.x.shape == (2, 601, 6) and runs.ekf1.nees is not None
    with pytest.raises(TypeError, match="Trajectory"):
        scenarios.thesis_filter_runs(trials.states, "deg")


def test_readings_follow_eq_5_2_and_eq_5_4_inverts_them():
    trials = scenarios.thesis_trials("deg", 4)
    quiet = scenarios.magnetometer_readings(trials, 0.0, rng=np.random.default_rng(0))
    M = field.dipole_field(field.argument_of_latitude_deg(trials.t_s, u0_deg=1.0))
    assert np.allclose(quiet.reference_field_G, M)
    A = attitude.dcm(*np.moveaxis(trials.states[..., :3], -1, 0))
    assert np.allclose(quiet.readings_G, np.einsum("nkij,kj->nki", A, M) + C.TRUE_BIAS_G)
    b = scenarios.bias_from_attitude(trials.states[..., :3], quiet.readings_G, M)
    assert np.allclose(b, C.TRUE_BIAS_G, atol=1e-12)                # noise-free, attitude known: exact
    one = lsq.estimate_bias(quiet.readings_G[0, 1:], A[0, 1:], M[1:]).bias
    assert np.allclose(b[0], one)
    noisy = scenarios.magnetometer_readings(trials, 0.01, rng=np.random.default_rng(0))
    assert isinstance(noisy.magnetometer, sensors.SensorModel) and noisy.magnetometer.noise_std == 0.01
    with pytest.raises(ValueError, match="shape"):
        scenarios.bias_from_attitude(trials.states[..., :2], quiet.readings_G, M)


def test_stress_case_is_the_same_on_every_call_and_its_bounds_order():
    case, again = scenarios.stress_case(5), scenarios.stress_case(5)
    assert np.array_equal(case.readings.readings_G, again.readings.readings_G)
    assert case.magnetometer_noise_G == scenarios.STRESS_NOISE_G
    assert np.allclose(case.runs.trials.sigma, attitude.thesis_measurement_std("rad"))
    bounds = scenarios.bias_bounds(case)
    assert np.isclose(bounds.attitude_known, scenarios.STRESS_NOISE_G / np.sqrt(600))
    assert np.all(bounds.attitude_measured > bounds.attitude_known)   # measuring the attitude costs
    with pytest.raises(TypeError, match="StressCase"):
        scenarios.bias_bounds(case.runs)
