"""Tests of magcal_lite.ekf: the extended Kalman filter, its batched twin and the bias EKF."""

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter as FilterpyKF

from magcal_lite import attitude, field, kalman
from magcal_lite import constants as C
from magcal_lite.ekf import (
    BatchExtendedKalmanFilter,
    BiasEKFModel,
    ExtendedKalmanFilter,
    filterpy_run,
    observability_rank,
    bias_filter,
    run_filter,
    thesis_filter,
)

P_ = attitude.AttitudeParams()
I6 = np.eye(6)
R_RAD = np.diag(attitude.thesis_measurement_std("rad") ** 2)


def _thesis_filter_args(rates_only=False, params=P_):
    H = I6[3:] if rates_only else I6
    R = R_RAD[3:, 3:] if rates_only else R_RAD
    return (lambda x: attitude.step(x, params), lambda x: attitude.jacobian(x, params),
            lambda x: x @ H.T, lambda x: H, C.EKF_Q_SCALE * I6, R, np.array(params.initial_state), C.EKF_P0_SCALE * I6)


@pytest.fixture(scope="module")
def trajectory():
    return attitude.simulate(600, P_, np.random.default_rng(2026))


# --- agreement with other implementations ---------------------------------------------------------

def test_linear_model_equals_the_kalman_filter():
    """f(x) = F x and h(x) = H x: the EKF is the linear Kalman filter (the course's and filterpy's)."""
    rng = np.random.default_rng(4)
    F = np.array([[1.0, 0.1, 0.0], [0.0, 1.0, 0.1], [0.0, 0.0, 0.98]])
    H = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    Q, R = 0.01 * np.eye(3), np.diag([0.5, 0.2])
    x0, P0 = np.array([1.0, -1.0, 0.5]), 4.0 * np.eye(3)
    ours = ExtendedKalmanFilter(lambda x: F @ x, lambda x: F, lambda x: H @ x, lambda x: H, Q, R, x0, P0)
    ref = FilterpyKF(dim_x=3, dim_z=2)
    ref.x, ref.P, ref.F, ref.H, ref.Q, ref.R = x0.reshape(3, 1).copy(), P0.copy(), F, H, Q, R
    course = kalman.KalmanFilter(F, H, Q, R, x0, P0)
    for _ in range(200):
        z = rng.normal(size=2)
        ours.predict()
        ours.update(z)
        ref.predict()
        ref.update(z.reshape(2, 1))
        course.predict()
        course.update(z)
        np.testing.assert_allclose(ours.x, course.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ours.P, course.P, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ours.x, ref.x[:, 0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(ours.P, ref.P, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ours.y, ref.y[:, 0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(ours.S, ref.S, rtol=0, atol=1e-12)


@pytest.mark.parametrize("rates_only", [False, True])
def test_thesis_filters_agree_with_filterpy(trajectory, rates_only):
    args = _thesis_filter_args(rates_only)
    z = trajectory.measurements[1:, 3:] if rates_only else trajectory.measurements[1:]
    ours = run_filter(ExtendedKalmanFilter(*args), z)
    theirs = filterpy_run(*args, z)
    np.testing.assert_allclose(ours.x, theirs, rtol=0, atol=1e-8)


def test_batch_filter_equals_single_filters(trajectory):
    trials = attitude.simulate(100, P_, np.random.default_rng(9), n_trials=3)
    args = list(_thesis_filter_args())
    batch = BatchExtendedKalmanFilter(*args[:6], np.tile(args[6], (3, 1)), args[7])
    hb = run_filter(batch, trials.measurements[:, 1:], truth=trials.states)
    for k in range(3):
        hs = run_filter(ExtendedKalmanFilter(*args), trials.measurements[k, 1:], truth=trials.states[k])
        np.testing.assert_allclose(hb.x[k], hs.x, rtol=0, atol=1e-13)
        np.testing.assert_allclose(hb.P_diag[k], hs.P_diag, rtol=1e-10, atol=1e-16)
        np.testing.assert_allclose(hb.nis[k], hs.nis, rtol=1e-9)
        np.testing.assert_allclose(hb.nees[k], hs.nees, rtol=1e-9)


def test_covariance_stays_symmetric_positive_definite_over_a_long_run():
    p = attitude.AttitudeParams(wheel="pitch")
    traj = attitude.simulate(3000, p, np.random.default_rng(1), n_trials=4)
    args = list(_thesis_filter_args(rates_only=True, params=p))
    kf = BatchExtendedKalmanFilter(*args[:6], np.tile(args[6], (4, 1)), args[7])
    for k in range(1, 3001):
        kf.predict()
        kf.update(traj.measurements[:, k, 3:])
        if k % 250 == 0:
            assert np.array_equal(kf.P, np.swapaxes(kf.P, -1, -2))
            assert np.linalg.eigvalsh(kf.P).min() > 0
    assert np.all(np.isfinite(kf.P))


def test_ekf1_is_consistent_in_its_errors_and_its_nis_exposes_the_large_q():
    traj = attitude.simulate(600, P_, np.random.default_rng(3), sigma=attitude.thesis_measurement_std("rad"),
                             n_trials=200)
    args = list(_thesis_filter_args())
    kf = BatchExtendedKalmanFilter(*args[:6], np.tile(args[6], (200, 1)), args[7])
    hist = run_filter(kf, traj.measurements[:, 1:], truth=traj.states)
    assert 4.5 < hist.nees[:, 100:].mean() < 6.5     # chi-square(6) mean is 6
    assert hist.nis[:, 100:].mean() < 3.0             # chi-square(6) mean is 6: Q is too large


def test_observability_of_the_two_measurement_sets():
    F = attitude.jacobian(np.array(P_.initial_state), P_)
    assert observability_rank(F, I6) == 6
    assert observability_rank(F, I6[3:]) == 3
    with pytest.raises(ValueError, match="H must"):
        observability_rank(F, np.eye(5))
    with pytest.raises(ValueError, match="F must"):
        observability_rank(np.ones((2, 3)), np.eye(3))


# --- bad input -----------------------------------------------------------------------------------

@pytest.mark.parametrize(
    "change, error, match",
    [
        (dict(f=3), TypeError, "f must be a function"),
        (dict(Q=np.ones((6, 5))), ValueError, "Q must be a square matrix of shape"),
        (dict(Q=np.triu(np.ones((6, 6)))), ValueError, "Q must be symmetric"),
        (dict(Q=-np.eye(6)), ValueError, "Q must be positive semi-definite"),
        (dict(R=np.zeros((6, 6))), ValueError, "R must be positive definite"),
        (dict(x0=np.zeros((2, 3))), ValueError, "x0"),
        (dict(P0=np.eye(5)), ValueError, "P0"),
        (dict(x0=[np.nan] * 6), ValueError, "x0 must be finite"),
    ],
)
def test_filter_rejects_bad_construction(change, error, match):
    names = ["f", "F_jacobian", "h", "H_jacobian", "Q", "R", "x0", "P0"]
    kwargs = dict(zip(names, _thesis_filter_args()))
    kwargs.update(change)
    with pytest.raises(error, match=match):
        ExtendedKalmanFilter(**kwargs)


def test_filter_rejects_bad_functions_and_measurements():
    args = list(_thesis_filter_args())
    kf = ExtendedKalmanFilter(args[0], lambda x: np.eye(5), *args[2:])
    with pytest.raises(ValueError, match=r"F_jacobian\(x\) must return shape \(6, 6\)"):
        kf.predict()
    kf = ExtendedKalmanFilter(*args)
    with pytest.raises(ValueError, match=r"z must have shape \(6,\)"):
        kf.update(np.zeros(3))
    with pytest.raises(ValueError, match="z must be finite"):
        kf.update(np.full(6, np.inf))
    kf = ExtendedKalmanFilter(args[0], args[1], lambda x: x[:3], *args[3:])
    with pytest.raises(ValueError, match=r"h\(x\) must return shape \(6,\)"):
        kf.update(np.zeros(6))
    bad = ExtendedKalmanFilter(lambda x: x * np.nan, *args[1:])
    with pytest.raises(ValueError, match="f\\(x\\) must be finite"):
        bad.predict()


def test_batch_filter_rejects_bad_input():
    args = list(_thesis_filter_args())
    with pytest.raises(ValueError, match=r"x0 must have shape \(N, n\)"):
        BatchExtendedKalmanFilter(*args)
    kf = BatchExtendedKalmanFilter(*args[:6], np.zeros((4, 6)), args[7])
    with pytest.raises(ValueError, match=r"z must have shape \(4, 6\)"):
        kf.update(np.zeros((3, 6)))
    with pytest.raises(ValueError, match="P0 must have shape"):
        BatchExtendedKalmanFilter(*args[:6], np.zeros((4, 6)), np.eye(3))
    kf = BatchExtendedKalmanFilter(args[0], lambda x: np.eye(4), *args[2:6], np.zeros((4, 6)), args[7])
    with pytest.raises(ValueError, match="F_jacobian"):
        kf.predict()


def test_run_filter_rejects_bad_input(trajectory):
    kf = ExtendedKalmanFilter(*_thesis_filter_args())
    with pytest.raises(TypeError, match="kf must be"):
        run_filter("filter", trajectory.measurements[1:])
    with pytest.raises(ValueError, match="measurements must have shape"):
        run_filter(kf, trajectory.measurements[1:, :3])
    with pytest.raises(ValueError, match="truth must have shape"):
        run_filter(kf, trajectory.measurements[1:], truth=trajectory.states[1:])
    with pytest.raises(TypeError, match="measurement_model"):
        run_filter(kf, trajectory.measurements[1:], measurement_model=5)


def _one():
    return ExtendedKalmanFilter(*_thesis_filter_args())


@pytest.mark.parametrize("call, error, match", [
    (lambda: BatchExtendedKalmanFilter(*_thesis_filter_args()[:6], np.zeros((0, 6)), I6), ValueError,
     r"x0 must have shape \(N, n\).*N >= 1.*got shape \(0, 6\)"),
    (lambda: run_filter(_one(), np.zeros((0, 6))), ValueError, "measurements must hold at least one step"),
    (lambda: run_filter(thesis_filter(n_trials=2), np.zeros((2, 0, 6))), ValueError, "at least one step"),
    (lambda: run_filter(_one(), np.zeros((3, 6)), measurement_model=lambda k: 5), TypeError,
     r"measurement_model\(k\) must return a pair \(h, H_jacobian\).* at k = 1 it returned int"),
    (lambda: run_filter(_one(), np.zeros((3, 6)), measurement_model=lambda k: (1, 2)), TypeError, "a pair"),
    (lambda: thesis_filter(sigma_unit="grad"), ValueError, "sigma_unit must be one of 'deg', 'rad'"),
    (lambda: bias_filter(_bias_model(), 0.01, 2, sigma_unit="x"), ValueError, "sigma_unit must be one of"),
    (lambda: thesis_filter(q_scale=-1), ValueError, "q_scale must be >= 0; got -1"),
    (lambda: thesis_filter(p0_scale=0.0), ValueError, "p0_scale must be positive"),
    # each shape once, and a named dimension without quotes
    (lambda: ExtendedKalmanFilter(_one().f, lambda x: np.eye(5), *_thesis_filter_args()[2:]).predict(),
     ValueError, r"F_jacobian\(x\) must return shape \(6, 6\); got"),
    (lambda: run_filter(_one(), np.zeros((3, 5))), ValueError, r"must have shape \(n_steps, 6\); got"),
    (lambda: run_filter(thesis_filter(n_trials=2), np.zeros((2, 3, 5))), ValueError,
     r"must have shape \(2, n_steps, 6\); got"),
])
def test_bad_input_fails_naming_the_argument(call, error, match):
    with pytest.raises(error, match=match):
        call()


def test_zero_steps_are_refused_as_by_the_linear_run():
    with pytest.raises(ValueError, match="zs must hold at least one step"):
        kalman.run_filter(np.eye(1), [[1.0]], [[0.0]], [[1.0]], [0.0], [[1.0]], np.zeros((0, 1)))


def test_filterpy_run_rejects_bad_measurements():
    with pytest.raises(ValueError, match="measurements must have shape"):
        filterpy_run(*_thesis_filter_args(), np.zeros((10, 3)))


# --- the bias EKF --------------------------------------------------------------------------------

def _bias_model(measured=(3, 4, 5), form="printed"):
    u = field.argument_of_latitude_deg(np.arange(11) * P_.time_step_s, u0_deg=1.0)
    return BiasEKFModel(attitude.AttitudeParams(dcm_form=form), field.dipole_field(u), measured)


@pytest.mark.parametrize("form", list(attitude.DCM_FORMS))
def test_bias_model_jacobians_match_finite_differences(form):
    model = _bias_model(form=form)
    rng = np.random.default_rng(8)
    x = np.concatenate([rng.normal(size=(5, 6)) * [0.3, 0.3, 1, 1e-3, 1e-3, 1e-3], rng.normal(size=(5, 3)) * 0.02], 1)
    eps = 1e-6
    for fn, jac in [(model.f, model.F_jacobian), (lambda v: model.h(v, 4), lambda v: model.H_jacobian(v, 4))]:
        fd = np.stack([(fn(x + eps * e) - fn(x - eps * e)) / (2 * eps) for e in np.eye(9)], -1)
        np.testing.assert_allclose(jac(x), fd, rtol=0, atol=1e-8)


def test_bias_model_measures_field_plus_bias():
    model = _bias_model(measured=())
    x = np.r_[0.1, -0.2, 0.3, 0, 0, 0, 0.01, 0.02, 0.03]
    want = attitude.dcm(0.1, -0.2, 0.3) @ model.reference_field[2] + [0.01, 0.02, 0.03]
    np.testing.assert_allclose(model.h(x, 2), want, rtol=1e-14)
    assert model.dim_z == 3


def test_bias_model_rejects_bad_input():
    with pytest.raises(ValueError, match="measured_states"):
        _bias_model(measured=(1, 7))
    with pytest.raises(ValueError, match="measured_states"):
        _bias_model(measured=(1, 1))
    with pytest.raises(ValueError, match="reference_field"):
        BiasEKFModel(P_, np.zeros((5, 2)))
    with pytest.raises(TypeError, match="AttitudeParams"):
        BiasEKFModel("thesis", np.zeros((5, 3)))
    model = _bias_model()
    with pytest.raises(ValueError, match="k must be a step index"):
        model.h(np.zeros(9), 11)
    with pytest.raises(ValueError, match=r"\(\.\.\., 9\)"):
        model.f(np.zeros(6))


def test_thesis_filter_has_the_thesis_matrices():
    kf = thesis_filter(sigma_unit="rad")
    np.testing.assert_array_equal(kf.Q, 0.001 * I6)
    np.testing.assert_array_equal(kf.P, 10 * I6)
    np.testing.assert_array_equal(kf.R, R_RAD)
    np.testing.assert_array_equal(kf.x, P_.initial_state)
    np.testing.assert_allclose(thesis_filter().R, np.diag(np.radians([0.0289] * 3 + [0.0069] * 3) ** 2))  # degrees by default
    kf2 = thesis_filter(measured_states=(3, 4, 5), n_trials=5)
    assert kf2.x.shape == (5, 6)
    np.testing.assert_allclose(np.diag(kf2.R), np.radians(0.0069) ** 2 * np.ones(3))
    with pytest.raises(ValueError, match="measured_states"):
        thesis_filter(measured_states=())
    with pytest.raises(ValueError, match="n_trials"):
        thesis_filter(n_trials=0)
    with pytest.raises(TypeError, match="AttitudeParams"):
        thesis_filter(params="thesis")


# --- the chapter's figures -----------------------------------------------------------------------

def test_figures_label_their_axes_with_units_and_reject_bad_input():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from magcal_lite.plotting import ekf as plots

    t = np.arange(20) * 2.5
    x = np.random.default_rng(0).normal(size=(20, 6))
    figures = [
        plots.plot_attitude_runs(t, {"a": x, "b": 2 * x}),
        plots.plot_filter_states(t, x, x, x, x[:, 3:], measured_states=(3, 4, 5)),
        plots.plot_covariance_diagonal(t, {"EKF1": x**2}),
        plots.plot_consistency(t, {"NEES": x[:, 0] ** 2 + 1}, {"NEES": 6}, 10),
        plots.plot_bias_estimates({"LS": x[:, :3], "EKF": x[:, 3:]}, np.zeros(3)),
    ]
    for fig in figures:            # shared time axes are labelled on the bottom row only
        assert any(ax.get_xlabel() for ax in fig.axes)
        for ax in fig.axes:
            assert "[" in ax.get_ylabel() and "]" in ax.get_ylabel(), f"y label {ax.get_ylabel()!r} has no unit"
            assert not ax.get_xlabel() or ("[" in ax.get_xlabel() and "]" in ax.get_xlabel())
        assert fig.legends or any(ax.get_legend() is not None for ax in fig.axes)
    bad = [
        (lambda: plots.plot_attitude_runs(t, {}), "runs"),
        (lambda: plots.plot_attitude_runs(t, {"a": x[:, :5]}), "runs"),
        (lambda: plots.plot_filter_states(t, x, x, x, x, measured_states=(3, 4, 5)), "innovations"),
        (lambda: plots.plot_covariance_diagonal(t[:1], {"a": x[:1]}), "t_s"),
        (lambda: plots.plot_consistency(t, {"a": t}, {"b": 6}, 10), "same labels"),
        (lambda: plots.plot_consistency(t, {"a": t}, {"a": 6}, 0), "n_trials"),
        (lambda: plots.plot_bias_estimates({"a": x}, np.zeros(3)), "estimates"),
        (lambda: plots.plot_bias_estimates({"a": x[:, :3]}, np.zeros(2)), "true_bias"),
    ]
    for call, match in bad:
        with pytest.raises(ValueError, match=match):
            call()
    plt.close("all")


# --- telemetry gaps, roll crossings, state indices -------------------------------------------------

def test_nan_measurement_skips_the_update_single_and_batch():
    rng = np.random.default_rng(5)
    tr = attitude.simulate(40, P_, rng, n_trials=3)
    z = tr.measurements[:, 1:].copy()
    z[1, 10, 2] = np.nan                   # one gap in trial 1 at step 11
    z[:, 20] = np.nan                      # every trial misses step 21
    batch = run_filter(thesis_filter(n_trials=3), z, truth=tr.states)
    assert np.isnan(batch.nis[1, 10]) and np.isnan(batch.y[1, 10]).all()
    assert np.isfinite(batch.nis[0, 10]) and np.isfinite(batch.nis[2, 10])
    assert np.isnan(batch.nis[:, 20]).all() and np.isfinite(batch.x).all()
    for j in range(3):
        kf = thesis_filter()
        single = run_filter(kf, z[j], truth=tr.states[j])
        np.testing.assert_allclose(single.x, batch.x[j], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(single.P_diag, batch.P_diag[j], rtol=1e-12, atol=1e-15)
        assert np.array_equal(np.isnan(single.nis), np.isnan(batch.nis[j]))
    # a skipped step is a bare prediction: x and P are the predicted ones
    kf = thesis_filter()
    run_filter(kf, z[0, :20])
    kf.predict()
    x_pred, P_pred = kf.x.copy(), kf.P.copy()
    kf.update(z[0, 20])
    np.testing.assert_array_equal(kf.x, x_pred)
    np.testing.assert_array_equal(kf.P, P_pred)
    assert np.isnan(kf.y).all() and not kf.K.any()


def test_roll_crossings_are_counted():
    rng = np.random.default_rng(2)
    tr = attitude.simulate(30, P_, rng, n_trials=2)
    h = run_filter(thesis_filter(n_trials=2), tr.measurements[:, 1:])
    np.testing.assert_array_equal(h.roll_crossings, [0, 0])
    # measurements whose roll walks from 80 deg to 100 deg: the estimate crosses +90 deg once
    z = tr.measurements[0, 1:].copy()
    z[:, 0] = np.radians(np.linspace(80.0, 100.0, 30) + 0.3)     # never exactly 90 deg
    single = run_filter(thesis_filter(), z)
    assert single.roll_crossings == 1
    plain = ExtendedKalmanFilter(*_thesis_filter_args())
    assert run_filter(plain, z).roll_crossings is None
    with pytest.raises(ValueError, match="roll_index"):
        ExtendedKalmanFilter(*_thesis_filter_args(), roll_index=6)


def test_state_indices_accept_arrays_and_name_the_problem():
    kf = thesis_filter(measured_states=np.array([3, 4, 5]))
    assert kf.R.shape == (3, 3)
    model = BiasEKFModel(P_, np.zeros((5, 3)), measured_states=np.arange(6))
    assert model.measured_states == (0, 1, 2, 3, 4, 5)
    with pytest.raises(ValueError, match="integer state indices"):
        thesis_filter(measured_states=np.array([3.0, 4.0]))
    with pytest.raises(TypeError, match="sequence of state indices"):
        thesis_filter(measured_states=3)
    with pytest.raises(ValueError, match="distinct"):
        thesis_filter(measured_states=[3, 3])
    with pytest.raises(ValueError, match="indices 0-5"):
        BiasEKFModel(P_, np.zeros((5, 3)), measured_states=np.array([0, 9]))


def test_stacked_spd_solve_matches_numpy():
    from magcal_lite.kalman import _solve

    rng = np.random.default_rng(44)
    A = rng.normal(size=(50, 6, 6))
    S = A @ np.swapaxes(A, 1, 2) + 1e-3 * np.eye(6)
    B = rng.normal(size=(50, 6, 7))
    np.testing.assert_allclose(_solve(S, B), np.linalg.solve(S, B), rtol=1e-9, atol=1e-9)


# --- one API for the linear and the extended filter ------------------------------------------------

def _linear_pair():
    F = np.array([[1.0, 0.1], [0.0, 1.0]])
    H = np.array([[1.0, 0.0]])
    args = (0.01 * np.eye(2), np.array([[0.5]]), np.array([0.0, 1.0]), 2.0 * np.eye(2))
    return (kalman.KalmanFilter(F, H, *args),
            ExtendedKalmanFilter(lambda x: F @ x, lambda x: F, lambda x: H @ x, lambda x: H, *args))


def test_linear_and_extended_filters_share_methods_attributes_and_returns():
    linear, extended = _linear_pair()
    for kf in (linear, extended):
        assert kf.y is None and kf.S is None and kf.K is None and kf.nis is None
        assert (kf.dim_x, kf.dim_z) == (2, 1)
    for z in ([0.3], [np.nan], [0.1]):
        linear.predict()
        extended.predict()
        applied = linear.update(z)
        assert extended.update(z) is applied is (not np.isnan(z[0]))
        for name in ("x", "P", "y", "S", "K", "nis"):
            np.testing.assert_array_equal(getattr(extended, name), getattr(linear, name), err_msg=name)
    assert np.isnan(linear.nis) == (not applied)


def test_batch_update_returns_whether_any_trial_was_updated():
    kf = thesis_filter(n_trials=2)
    kf.predict()
    assert kf.update(np.full((2, 6), np.nan)) is False
    kf.predict()
    assert kf.update(np.vstack([np.full(6, np.nan), kf.x[1]])) is True
    assert np.isnan(kf.nis[0]) and np.isfinite(kf.nis[1])


@pytest.mark.parametrize("P0", [np.diag([1.0, 0.0]), np.zeros((2, 2))])
def test_every_filter_rejects_a_semi_definite_p0_by_the_same_rule(P0):
    F, H = np.eye(2), np.eye(2)[:1]
    makers = [lambda: kalman.KalmanFilter(F, H, np.eye(2), np.eye(1), np.zeros(2), P0),
              lambda: kalman.run_filter(F, H, np.eye(2), np.eye(1), np.zeros(2), P0, np.zeros((3, 1))),
              lambda: ExtendedKalmanFilter(lambda x: x, lambda x: F, lambda x: x[:1], lambda x: H, np.eye(2), np.eye(1),
                                           np.zeros(2), P0),
              lambda: BatchExtendedKalmanFilter(lambda x: x, lambda x: F, lambda x: x[:, :1], lambda x: H, np.eye(2),
                                                np.eye(1), np.zeros((3, 2)), P0)]
    for make in makers:
        with pytest.raises(ValueError, match="P0 must be positive definite"):
            make()


def test_every_run_returns_the_one_history_type(trajectory):
    from magcal_lite import ekf

    assert ekf.FilterHistory is kalman.FilterRun
    hist = run_filter(thesis_filter(), trajectory.measurements[1:], truth=trajectory.states)
    assert isinstance(hist, kalman.FilterRun) and hist.updated.all() and hist.P is None
    linear, _ = _linear_pair()
    run = kalman.run_filter(linear.F, linear.H, linear.Q, linear.R, linear.x, linear.P, np.zeros((4, 1)))
    assert isinstance(run, kalman.FilterRun) and run.nees is None
    np.testing.assert_array_equal(run.P_diag, np.diagonal(run.P, axis1=-2, axis2=-1))


# --- the one nine-state bias filter ----------------------------------------------------------------

def test_bias_filter_is_the_constructions_it_replaced():
    from magcal_lite.ekf import bias_filter

    model = BiasEKFModel(P_, np.ones((11, 3)), measured_states=(3, 4, 5))
    kf = bias_filter(model, 0.01, 4, sigma_unit="rad", p0_diag=[10.0] * 9, q_state=[1e-8] * 3 + [1e-12] * 3,
                     q_bias=1e-6)
    np.testing.assert_array_equal(kf.Q, np.diag([1e-8] * 3 + [1e-12] * 3 + [1e-6] * 3))
    np.testing.assert_array_equal(kf.R, np.diag(list(attitude.thesis_measurement_std("rad")[3:] ** 2) + [1e-4] * 3))
    np.testing.assert_array_equal(kf.P, np.broadcast_to(10.0 * np.eye(9), (4, 9, 9)))
    np.testing.assert_array_equal(kf.x, np.tile(list(P_.initial_state) + [0.0] * 3, (4, 1)))
    assert kf.roll_index == 0
    default = bias_filter(model, 0.01, 2)
    np.testing.assert_array_equal(default.P[0], np.diag(C.BIAS_EKF_P0_DIAG))
    np.testing.assert_array_equal(default.Q, np.diag([C.EKF_Q_SCALE] * 6 + [0.0] * 3))
    np.testing.assert_array_equal(default.R[:3, :3], np.diag(attitude.thesis_measurement_std("deg")[3:] ** 2))
    with pytest.raises(TypeError, match="BiasEKFModel"):
        bias_filter("model", 0.01, 2)
    with pytest.raises(ValueError, match="nine positive variances"):
        bias_filter(model, 0.01, 2, p0_diag=[1.0] * 8)
    with pytest.raises(ValueError, match="q_state"):
        bias_filter(model, 0.01, 2, q_state=-1.0)
