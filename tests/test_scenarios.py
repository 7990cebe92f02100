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


def test_the_dcm_form_is_used_by_the_readings_and_by_eq_5_4():
    trials = scenarios.thesis_trials("deg", 2)
    M = scenarios.orbit_reference_field(trials.t_s)
    angles = trials.states[..., :3]
    read = {form: scenarios.magnetometer_readings(trials, 0.0, rng=np.random.default_rng(0), form=form)
            for form in ("213", "321")}
    assert not np.allclose(read["213"].readings_G, read["321"].readings_G)
    for form, r in read.items():
        A = attitude.dcm(*np.moveaxis(angles, -1, 0), form=form)
        assert np.array_equal(r.true_dcm, A)
        np.testing.assert_allclose(r.readings_G, np.einsum("nkij,kj->nki", A, M) + C.TRUE_BIAS_G, atol=1e-15)
        b = scenarios.bias_from_attitude(angles, r.readings_G, M, form=form)
        np.testing.assert_allclose(b, np.broadcast_to(C.TRUE_BIAS_G, b.shape), atol=1e-12)   # matching form: exact
        other = "321" if form == "213" else "213"
        wrong = scenarios.bias_from_attitude(angles, r.readings_G, M, form=other)
        A_other = attitude.dcm(*np.moveaxis(angles[0, 1:], -1, 0), form=other)
        assert np.allclose(wrong[0], lsq.estimate_bias(r.readings_G[0, 1:], A_other, M[1:]).bias)
        assert np.abs(wrong - C.TRUE_BIAS_G).max() > 1e-3                # eq. 5.4 with the other DCM


@pytest.mark.parametrize("call, error, match", [
    (lambda: scenarios.nadir_run(angle_std_rad=-1), ValueError, "angle_std_rad must be >= 0; got -1"),
    (lambda: scenarios.nadir_run(angle_std_rad="0.02"), TypeError, "angle_std_rad must be a real number"),
    (lambda: scenarios.magnetometer_readings("tr", 0.01, rng=np.random.default_rng(0)), TypeError,
     "trials must be an attitude.Trajectory"),
    (lambda: scenarios.orbit_reference_field(np.zeros((2, 3))), ValueError,
     r"t_s must be a 1-D sequence of times \(n,\), s; got shape \(2, 3\)"),
])
def test_bad_input_fails_naming_the_argument(call, error, match):
    with pytest.raises(error, match=match):
        call()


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


def test_nadir_run_is_the_same_on_every_call_and_follows_eq_5_2():
    run, again = scenarios.nadir_run(), scenarios.nadir_run()
    assert np.array_equal(run.angles_rad, again.angles_rad) and run.t_s.shape == (C.STEPS_PER_TRIAL,)
    assert np.allclose(run.u_deg[0], 1.0) and np.allclose(np.diff(run.t_s), C.TIME_STEP_S)
    assert np.allclose(run.dcm, lsq.euler_321_dcm(*run.angles_rad.T))
    assert np.allclose(run.body_field_G, np.einsum("kij,kj->ki", run.dcm, run.reference_field_G))
    assert 0.015 < run.angles_rad.std() < 0.025                           # 0.02 rad of wander
    other = scenarios.nadir_run(50, rng=np.random.default_rng(1))
    assert other.angles_rad.shape == (50, 3) and not np.allclose(other.angles_rad, run.angles_rad[:50])
    t = scenarios.whole_orbit_times_s()
    assert abs(t[-1] + C.TIME_STEP_S - field.orbital_period_s()) <= C.TIME_STEP_S
    assert np.allclose(scenarios.orbit_reference_field(t[:5], unit="nT"), 1e5 * scenarios.orbit_reference_field(t[:5]))


def test_thesis_table_5_1_is_the_printed_table():
    printed = scenarios.thesis_table_5_1()
    assert printed.rms_error_deg.shape == printed.mean_error_deg.shape == (10,)
    assert np.isclose(printed.rms_error_deg.mean(), C.TABLE_5_1_RMS_ERROR_DEG)
    assert np.isclose(printed.mean_error_deg.mean(), C.TABLE_5_1_MEAN_ERROR_DEG)
