"""Tests of magcal_lite.kalman: the linear Kalman filter, its batched form, NEES and NIS."""

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter as FilterPyKF
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib.figure import Figure
from scipy.linalg import solve_discrete_are
from scipy.stats import chi2

from magcal_lite.kalman import (
    KalmanFilter,
    initial_covariance,
    predict,
    update,
    chi2_mean_bounds,
    joseph_update,
    kalman_gain,
    nees,
    nees_bounds,
    nis,
    nis_bounds,
    run_filter,
    run_filter_batch,
    short_form_update,
)
from magcal_lite.plotting import kalman as kplot

PROPERTY = settings(deadline=None, max_examples=40, derandomize=True)


def _spd(rng, n, scale=1.0):
    L = rng.normal(size=(n, n))
    return scale * (L @ L.T + 0.5 * np.eye(n))


def _random_model(rng, n=4, m=2, l=1):
    F = 0.9 * np.eye(n) + 0.05 * rng.normal(size=(n, n))      # stable: P stays bounded
    H = rng.normal(size=(m, n))
    return dict(F=F, H=H, Q=_spd(rng, n, 0.01), R=_spd(rng, m, 0.5), B=rng.normal(size=(n, l)))


def _cv_model():
    F = np.array([[1.0, 1.0], [0.0, 1.0]])
    H = np.array([[1.0, 0.0]])
    Q = 1e-3 * np.array([[1 / 3, 1 / 2], [1 / 2, 1.0]])
    return F, H, Q, np.array([[0.25]])


# --- the equations --------------------------------------------------------------------------------

def test_plain_functions_are_the_filter_cycle_and_broadcast_over_trials():
    rng = np.random.default_rng(12)
    model = _random_model(rng)
    F, H, Q, R, B = (model[k] for k in "FHQRB")
    x0, P0 = rng.normal(size=4), _spd(rng, 4)
    kf = KalmanFilter(F, H, Q, R, x0, P0, B=B)
    xs, Ps = np.stack([x0, x0 + 1.0]), np.stack([P0, 2 * P0])
    for z in (rng.normal(size=2), np.array([np.nan, 1.0]), rng.normal(size=2)):
        u = rng.normal(size=1)
        x1, P1 = predict(kf.x, kf.P, F, Q, Bu=B @ u)           # one trial: the filter's very numbers
        kf.predict(u)
        np.testing.assert_array_equal(x1, kf.x)
        np.testing.assert_array_equal(P1, kf.P)
        xs, Ps = predict(xs, Ps, F, Q, Bu=B @ u)               # a stack: the same to rounding
        applied = kf.update(z)
        one = update(x1, P1, z, H, R)
        out = update(xs, Ps, np.stack([z, z]), H, R)
        np.testing.assert_array_equal(out.applied, [applied, applied])
        for name in ("x", "P", "y", "S", "K", "nis"):
            np.testing.assert_array_equal(getattr(one, name), getattr(kf, name), err_msg=name)
            np.testing.assert_allclose(getattr(out, name)[0], getattr(kf, name), rtol=1e-12, atol=1e-14, err_msg=name)
        xs, Ps = out.x, out.P
    with pytest.raises(ValueError, match="same leading axes"):
        predict(np.zeros((2, 4)), np.eye(4), F, Q)
    with pytest.raises(ValueError, match=r"z must have shape \(2, 2\)"):
        update(xs, Ps, np.zeros(2), H, R)
    with pytest.raises(ValueError, match="R must be positive definite"):
        update(xs, Ps, np.zeros((2, 2)), H, np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"Bu must have shape \(\.\.\., 4\)"):
        predict(xs, Ps, F, Q, Bu=np.zeros(3))


def test_scalar_update_by_hand():
    kf = KalmanFilter([[1.0]], [[1.0]], [[0.5]], [[2.0]], [1.0], [[1.5]])
    kf.predict()
    assert kf.P[0, 0] == pytest.approx(2.0)
    assert kf.update([4.0]) is True
    assert kf.K[0, 0] == pytest.approx(0.5) and kf.y[0] == pytest.approx(3.0) and kf.S[0, 0] == pytest.approx(4.0)
    assert kf.x[0] == pytest.approx(2.5) and kf.P[0, 0] == pytest.approx(1.0)


@PROPERTY
@given(st.integers(0, 2**32 - 1))
def test_gain_minimises_the_trace_and_forms_agree_at_it(seed):
    rng = np.random.default_rng(seed)
    P, H, R = _spd(rng, 3), rng.normal(size=(2, 3)), _spd(rng, 2)
    K = kalman_gain(P, H, R)
    best = np.trace(joseph_update(P, K, H, R))
    for _ in range(5):
        assert np.trace(joseph_update(P, K + 1e-3 * rng.normal(size=K.shape), H, R)) > best
    np.testing.assert_allclose(short_form_update(P, K, H), joseph_update(P, K, H, R), rtol=1e-9, atol=1e-12)


@PROPERTY
@given(st.integers(0, 2**32 - 1))
def test_joseph_form_is_positive_semidefinite_for_any_gain(seed):
    rng = np.random.default_rng(seed)
    P, H, R = _spd(rng, 3), rng.normal(size=(2, 3)), _spd(rng, 2)
    K = 10 * rng.normal(size=(3, 2))
    assert np.linalg.eigvalsh(joseph_update(P, K, H, R)).min() > -1e-9


def test_joseph_form_matches_monte_carlo_for_a_suboptimal_gain():
    rng = np.random.default_rng(5)
    P, H, R = _spd(rng, 2), rng.normal(size=(1, 2)), np.array([[0.3]])
    K = np.array([[0.2], [-0.4]])
    e = rng.multivariate_normal(np.zeros(2), P, 200_000)
    v = rng.normal(0.0, np.sqrt(0.3), (200_000, 1))
    post = e @ (np.eye(2) - K @ H).T - v @ K.T
    np.testing.assert_allclose(np.cov(post, rowvar=False), joseph_update(P, K, H, R), rtol=0.03, atol=0.01)


def test_short_form_breaks_where_joseph_holds():
    F, H = np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[1.0, 0.0]])
    R = np.array([[1e-8]])
    Ps = Pj = 1e6 * np.eye(2)
    worst_short, worst_joseph = np.inf, np.inf
    for _ in range(300):
        Ps, Pj = F @ Ps @ F.T, F @ Pj @ F.T
        Ps = short_form_update(Ps, kalman_gain(Ps, H, R), H)
        Pj = joseph_update(Pj, kalman_gain(Pj, H, R), H, R)
        worst_short = min(worst_short, Ps[1, 1])
        worst_joseph = min(worst_joseph, np.linalg.eigvalsh(Pj).min())
    assert worst_short < 0 < worst_joseph


# --- telemetry gaps -------------------------------------------------------------------------------

def test_nan_measurement_skips_the_update():
    F, H, Q, R = _cv_model()
    kf = KalmanFilter(F, H, Q, R, [0.0, 1.0], np.eye(2))
    kf.predict()
    x, P = kf.x.copy(), kf.P.copy()
    assert kf.update([np.nan]) is False
    np.testing.assert_array_equal(kf.x, x)
    np.testing.assert_array_equal(kf.P, P)
    assert np.isnan(kf.y).all() and not kf.K.any()
    np.testing.assert_allclose(kf.S, H @ P @ H.T + R)


def test_gap_in_one_trial_leaves_the_others_alone():
    F, H, Q, R = _cv_model()
    rng = np.random.default_rng(2)
    zs = rng.normal(size=(3, 50, 1))
    gapped = zs.copy()
    gapped[1, 10:20] = np.nan
    full, mixed = run_filter_batch(F, H, Q, R, [0, 0], np.eye(2), zs), run_filter_batch(F, H, Q, R, [0, 0], np.eye(2), gapped)
    for t in (0, 2):
        np.testing.assert_allclose(mixed.x[t], full.x[t], rtol=0, atol=1e-12)
        np.testing.assert_allclose(mixed.P[t], full.P[t], rtol=0, atol=1e-12)
    assert not mixed.updated[1, 10:20].any() and mixed.updated[[0, 2]].all()
    assert np.isnan(mixed.nis[1, 10:20]).all() and np.isfinite(mixed.nis[[0, 2]]).all()
    np.testing.assert_array_equal(mixed.x[1, 10:20], mixed.x_prior[1, 10:20])
    alone = run_filter(F, H, Q, R, [0, 0], np.eye(2), gapped[1])
    np.testing.assert_allclose(alone.x, mixed.x[1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(alone.nis, mixed.nis[1], rtol=0, atol=1e-12, equal_nan=True)


# --- against filterpy and against itself ----------------------------------------------------------

def test_matches_filterpy_with_control_and_gaps():
    """filterpy's update is the Joseph form too: compared as is, to 1e-10."""
    rng = np.random.default_rng(11)
    model = _random_model(rng)
    n, m = model["H"].shape[1], model["H"].shape[0]
    steps = 300
    zs, us = rng.normal(size=(steps, m)), rng.normal(size=(steps, 1))
    zs[100:130] = np.nan
    x0, P0 = rng.normal(size=n), _spd(rng, n)
    fp = FilterPyKF(dim_x=n, dim_z=m, dim_u=1)
    fp.x, fp.P, fp.F, fp.H, fp.Q, fp.R, fp.B = x0.copy(), P0.copy(), model["F"], model["H"], model["Q"], model["R"], model["B"]
    ours = KalmanFilter(x0=x0, P0=P0, **model)
    run = run_filter(x0=x0, P0=P0, zs=zs, us=us, **model)
    for k in range(steps):
        fp.predict(u=us[k])
        fp.update(None if np.isnan(zs[k]).any() else zs[k])
        ours.predict(us[k])
        ours.update(zs[k])
        for x, P in [(ours.x, ours.P), (run.x[k], run.P[k])]:
            assert np.abs(x - fp.x).max() < 1e-10 and np.abs(P - fp.P).max() < 1e-10
        if not np.isnan(zs[k]).any():
            np.testing.assert_allclose(ours.y, fp.y, atol=1e-10)
            np.testing.assert_allclose(ours.S, fp.S, atol=1e-10)


def test_batch_equals_trial_by_trial_with_per_trial_starts():
    rng = np.random.default_rng(12)
    model = _random_model(rng)
    n, m = model["H"].shape[1], model["H"].shape[0]
    trials, steps = 4, 40
    zs = rng.normal(size=(trials, steps, m))
    us = rng.normal(size=(trials, steps, 1))
    x0 = rng.normal(size=(trials, n))
    P0 = np.stack([_spd(rng, n) for _ in range(trials)])
    batch = run_filter_batch(x0=x0, P0=P0, zs=zs, us=us, **model)
    assert batch.x.shape == (trials, steps, n) and batch.P.shape == (trials, steps, n, n)
    assert batch.nis.shape == (trials, steps) and batch.S.shape == (trials, steps, m, m)
    for t in range(trials):
        one = run_filter(x0=x0[t], P0=P0[t], zs=zs[t], us=us[t], **model)
        for name in ["x", "P", "x_prior", "P_prior", "y", "S", "nis"]:
            np.testing.assert_allclose(getattr(batch, name)[t], getattr(one, name), rtol=1e-12, atol=1e-12)


def test_shared_covariance_path_equals_the_general_path():
    rng = np.random.default_rng(13)
    model = _random_model(rng)
    n, m = model["H"].shape[1], model["H"].shape[0]
    zs = rng.normal(size=(5, 60, m))
    zs[:, 20:25] = np.nan                                   # the same gap in every trial
    P0 = _spd(rng, n)
    shared = run_filter_batch(x0=np.zeros(n), P0=P0, zs=zs, **model)
    general = run_filter_batch(x0=np.zeros(n), P0=np.broadcast_to(P0, (5, n, n)), zs=zs, **model)
    for name in ["x", "P", "x_prior", "P_prior", "y", "S", "nis"]:
        np.testing.assert_allclose(getattr(shared, name), getattr(general, name), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(shared.updated, general.updated)
    assert not shared.P.flags.writeable                     # a documented read-only view


def test_long_run_keeps_p_symmetric_positive_definite_and_reaches_the_riccati_solution():
    F, H, Q, R = _cv_model()
    rng = np.random.default_rng(3)
    steps = 100_000
    truth = np.cumsum(rng.normal(size=steps)) * 0.01
    run = run_filter(F, H, Q, R, [0.0, 0.0], 100.0 * np.eye(2), (truth + rng.normal(0, 0.5, steps))[:, None])
    P = run.P
    asym = np.abs(P - np.swapaxes(P, -1, -2)).max(axis=(-1, -2)) / np.abs(P).max(axis=(-1, -2))
    assert asym.max() < 1e-12
    assert np.linalg.eigvalsh(P).min() > 0
    P_inf = solve_discrete_are(F.T, H.T, Q, R)              # the steady-state a priori covariance
    np.testing.assert_allclose(run.P_prior[-1], P_inf, rtol=1e-9)


def test_every_path_returns_exactly_symmetric_covariances():
    """The documented choice: P is symmetrised after each predict and update, in every path."""
    rng = np.random.default_rng(21)
    model = _random_model(rng)
    n, m = model["H"].shape[1], model["H"].shape[0]
    zs = rng.normal(size=(3, 80, m))
    zs[:, 30:35] = np.nan
    P0 = _spd(rng, n)
    kf = KalmanFilter(x0=np.zeros(n), P0=P0, **model)
    for z in zs[0]:
        kf.predict()
        np.testing.assert_array_equal(kf.P, kf.P.T)
        kf.update(z)
        np.testing.assert_array_equal(kf.P, kf.P.T)
    shared = run_filter_batch(x0=np.zeros(n), P0=P0, zs=zs, **model)
    general = run_filter_batch(x0=np.zeros(n), P0=np.broadcast_to(P0, (3, n, n)), zs=zs, **model)
    for run in (shared, general, run_filter(x0=np.zeros(n), P0=P0, zs=zs[0], **model)):
        for P in (run.P, run.P_prior):
            np.testing.assert_array_equal(P, np.swapaxes(P, -1, -2))
    # without the symmetrisation the Joseph form leaves a rounding-level asymmetry: the test can fail
    raw = [joseph_update(P, kalman_gain(P, model["H"], model["R"]), model["H"], model["R"])
           for P in general.P_prior[0]]
    assert any(np.any(J != J.T) for J in raw)


def test_nis_of_the_runs_is_y_s_inverse_y():
    """Both batch paths take the NIS from the gain's solve; it must equal y^T S^-1 y."""
    rng = np.random.default_rng(22)
    model = _random_model(rng)
    n, m = model["H"].shape[1], model["H"].shape[0]
    zs = rng.normal(size=(4, 50, m))
    zs[:, 10:12] = np.nan
    zs[2, 40] = np.nan                                       # a gap in one trial: the general path
    P0 = _spd(rng, n)
    for run in (run_filter_batch(x0=np.zeros(n), P0=P0, zs=zs[:, :30], **model),
                run_filter_batch(x0=np.zeros(n), P0=P0, zs=zs, **model)):
        want = np.einsum("...i,...ij,...j->...", run.y, np.linalg.inv(run.S), run.y)
        np.testing.assert_allclose(run.nis, want, rtol=1e-12, equal_nan=True)
        np.testing.assert_array_equal(np.isnan(run.nis), ~run.updated)


def test_static_filter_is_the_batch_mean():
    rng = np.random.default_rng(4)
    b, sigma = np.array([2270.0, 650.0, 160.0]), 50.0
    z = b + rng.normal(0, sigma, (600, 3))
    R = sigma**2 * np.eye(3)
    run = run_filter(np.eye(3), np.eye(3), np.zeros((3, 3)), R, z[0], R, z[1:])
    np.testing.assert_allclose(run.x[-1], z.mean(axis=0), rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.P[-1], R / 600, rtol=1e-12)


# --- NEES, NIS and their bounds -------------------------------------------------------------------

def test_nees_and_nis_by_hand_and_broadcasting():
    P = np.diag([4.0, 1.0])
    assert nees([2.0, 1.0], [0.0, 0.0], P) == pytest.approx(2.0)
    assert nis([3.0], [[9.0]]) == pytest.approx(1.0)
    many = nees(np.zeros((5, 7, 2)), np.ones((7, 2)), P)
    assert many.shape == (5, 7) and np.allclose(many, 1.25)
    assert np.isnan(nis([np.nan, 1.0], np.eye(2), allow_nan=True))


def test_consistent_filter_has_chi_square_nees_and_nis():
    F, H, Q, R = _cv_model()
    rng = np.random.default_rng(8)
    trials, steps = 400, 60
    P0 = np.eye(2)
    x = rng.multivariate_normal([0, 0], P0, trials)
    xs, zs = np.empty((trials, steps, 2)), np.empty((trials, steps, 1))
    for k in range(steps):
        x = x @ F.T + rng.multivariate_normal([0, 0], Q, trials)
        xs[:, k], zs[:, k] = x, x @ H.T + rng.normal(0, 0.5, (trials, 1))
    run = run_filter_batch(F, H, Q, R, [0, 0], P0, zs)
    avg_nees, avg_nis = nees(xs, run.x, run.P).mean(axis=0), run.nis.mean(axis=0)
    assert nees_bounds(2, trials).contains(avg_nees).mean() > 0.85
    assert nis_bounds(1, trials).contains(avg_nis).mean() > 0.85
    assert abs(nees(xs, run.x, run.P).mean() - 2) < 0.1


def test_bounds_are_chi_square_quantiles():
    b = chi2_mean_bounds(3, 50, 0.9)
    assert b.lower == pytest.approx(chi2.ppf(0.05, 150) / 50) and b.upper == pytest.approx(chi2.ppf(0.95, 150) / 50)
    assert nees_bounds(3, 50, 0.9) == b and nis_bounds(3, 50, 0.9) == b
    assert b.contains([3.0, 0.1, 10.0]).tolist() == [True, False, False]


# --- bad input ------------------------------------------------------------------------------------

GOOD = dict(F=np.eye(2), H=[[1.0, 0.0]], Q=0.1 * np.eye(2), R=[[1.0]], x0=[0.0, 0.0], P0=np.eye(2))


@pytest.mark.parametrize("name, value, message", [
    ("F", np.ones((2, 3)), "F must be a square matrix"),
    ("H", [[1.0, 0.0, 0.0]], r"H must have shape \(m, 2\)"),
    ("Q", [[1.0, 0.5], [0.0, 1.0]], "Q must be symmetric"),
    ("Q", np.eye(3), r"Q must have shape \(2, 2\)"),
    ("Q", -np.eye(2), "Q must be positive semi-definite"),
    ("R", [[0.0]], "R must be positive definite"),
    ("R", np.eye(2), r"R must have shape \(1, 1\)"),
    ("x0", [0.0], r"x0 must have shape \(2,\)"),
    ("P0", [[1.0, 2.0], [2.0, 1.0]], "P0 must be positive definite"),
    ("P0", [[1.0, 0.1], [0.0, 1.0]], "P0 must be symmetric"),
    ("P0", [[np.nan, 0.0], [0.0, 1.0]], "P0 must be finite"),
    ("B", np.ones((3, 1)), r"B must have shape \(2, l\)"),
])
def test_filter_rejects_bad_matrices(name, value, message):
    with pytest.raises(ValueError, match=message):
        KalmanFilter(**{**GOOD, name: value})


def test_filter_rejects_bad_calls():
    kf = KalmanFilter(**GOOD)
    with pytest.raises(ValueError, match="no control matrix B"):
        kf.predict(u=[1.0])
    with pytest.raises(ValueError, match=r"z must have shape \(1,\)"):
        kf.update([1.0, 2.0])
    with pytest.raises(ValueError, match="z must be finite"):
        kf.update([np.inf])
    with pytest.raises(TypeError, match="z must be a real numeric array"):
        kf.update(["a"])
    with_b = KalmanFilter(**GOOD, B=np.ones((2, 1)))
    with pytest.raises(ValueError, match=r"u must have shape \(..., 1\)"):
        with_b.predict(u=[1.0, 2.0])


def test_runs_reject_bad_sequences():
    args = [GOOD[k] for k in ("F", "H", "Q", "R", "x0", "P0")]
    with pytest.raises(ValueError, match=r"zs must have shape \(steps, m\)"):
        run_filter(*args, np.zeros(5))
    with pytest.raises(ValueError, match=r"zs must have shape \(trials, steps, 1\)"):
        run_filter_batch(*args, np.zeros((2, 5, 2)))
    with pytest.raises(ValueError, match="at least one trial and one step"):
        run_filter_batch(*args, np.zeros((2, 0, 1)))
    with pytest.raises(ValueError, match=r"x0 must have shape \(2,\) or \(3, 2\)"):
        run_filter_batch(*args[:4], np.zeros((2, 2)), args[5], np.zeros((3, 5, 1)))
    with pytest.raises(ValueError, match=r"P0\[1\] must be positive definite"):
        run_filter_batch(*args[:5], np.stack([np.eye(2), -np.eye(2)]), np.zeros((2, 5, 1)))
    with pytest.raises(ValueError, match="us was given but B is None"):
        run_filter_batch(*args, np.zeros((2, 5, 1)), us=np.zeros((5, 1)))
    with pytest.raises(ValueError, match=r"us must have shape \(5, 1\)"):
        run_filter_batch(*args, np.zeros((2, 5, 1)), us=np.zeros((4, 1)), B=np.ones((2, 1)))


def test_equation_helpers_reject_shapes_that_do_not_chain():
    with pytest.raises(ValueError, match="do not chain"):
        kalman_gain(np.eye(2), np.ones((1, 3)), np.eye(1))
    with pytest.raises(ValueError, match=r"K must have shape \(n, m\)"):
        joseph_update(np.eye(2), np.ones((2, 2)), np.ones((1, 2)), np.eye(1))
    with pytest.raises(ValueError, match=r"K must have shape \(n, m\)"):
        short_form_update(np.eye(2), np.ones((3, 1)), np.ones((1, 2)))


def test_consistency_helpers_reject_bad_input():
    with pytest.raises(ValueError, match=r"P must have shape \(..., 2, 2\)"):
        nees([0.0, 0.0], [1.0, 1.0], np.eye(3))
    with pytest.raises(ValueError, match="must both have shape"):
        nees([0.0, 0.0], [1.0, 1.0, 0.0], np.eye(2))
    with pytest.raises(ValueError, match="do not broadcast"):
        nees(np.zeros((4, 2)), np.zeros((3, 2)), np.eye(2))
    with pytest.raises(ValueError, match=r"S must have shape \(..., 2, 2\)"):
        nis([1.0, 2.0], np.eye(1))
    with pytest.raises(ValueError, match="y must be finite"):
        nis([np.nan], [[1.0]])
    with pytest.raises(ValueError, match="dof must be a positive integer"):
        chi2_mean_bounds(0)
    with pytest.raises(ValueError, match="trials must be a positive integer"):
        nees_bounds(3, 2.5)
    with pytest.raises(ValueError, match="confidence must lie strictly between 0 and 1"):
        nis_bounds(3, 10, 1.0)
    with pytest.raises(ValueError, match="n_meas must be a positive integer"):
        nis_bounds(True)


I2, SINGULAR, X2, Z1, H1 = np.eye(2), np.array([[1.0, 1.0], [1.0, 1.0]]), np.zeros(2), [0.5], [[1.0, 0.0]]


@pytest.mark.parametrize("call, match", [
    (lambda: update(X2, -5 * I2, Z1, H1, [[1.0]]), r"P must be positive semi-definite; .*diagonal"),
    (lambda: update(X2, [[1.0, 0.5], [0.0, 1.0]], Z1, H1, [[1.0]]), "P must be symmetric"),
    (lambda: predict(X2, -5 * I2, I2, 0 * I2), "P must be positive semi-definite"),
    (lambda: predict(X2, [[1.0, 2.0], [2.0, 1.0]], I2, 0 * I2), r"exceeds sqrt\(P_ii P_jj\)"),
    (lambda: predict(np.zeros((3, 2)), np.stack([I2, I2, -I2]), I2, 0 * I2), r"P\[2\] must be positive"),
    (lambda: nis([1.0, 0.0], -I2), "S must be positive definite; its smallest eigenvalue is -1"),
    (lambda: nees(X2, X2, -I2), "P must be positive definite"),
    (lambda: nees(X2, [1.0, 0.0], np.diag([1.0, 0.0])), "P must be positive definite; it is singular"),
    (lambda: nis([1.0, 2.0], SINGULAR), "S .*singular"),
    (lambda: kalman_gain(np.diag([1.0, 0.0]), [[0.0, 1.0]], [[0.0]]), r"S = H P_prior H\^T \+ R is singular"),
    (lambda: initial_covariance(I2, 2, n_trials=-3), "n_trials must be a positive integer; got -3"),
    (lambda: initial_covariance(I2, 2, n_trials=0), "n_trials must be a positive integer; got 0"),
    (lambda: initial_covariance(I2, -1), "n must be a positive integer; got -1"),
])
def test_plain_functions_refuse_what_is_not_a_covariance_or_a_count(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_the_light_check_of_p_accepts_what_a_filter_produces():
    rng = np.random.default_rng(3)
    P = np.stack([_spd(rng, 3) for _ in range(4)])
    P[0] = np.outer([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])             # semi-definite, rank 1
    x, Pp = predict(np.zeros((4, 3)), P, np.eye(3), np.zeros((3, 3)))
    assert np.array_equal(Pp, P) and update(x, Pp, np.ones((4, 1)), [[1.0, 0, 0]], [[1.0]]).P.shape == (4, 3, 3)


# --- the chapter's figures ------------------------------------------------------------------------

def test_figures_draw_and_check_their_input():
    t = np.arange(10.0)
    assert isinstance(kplot.plot_kalman_cycle(), Figure)
    assert isinstance(kplot.plot_bias_tracking(t, np.zeros((10, 3)), np.ones((10, 3)), np.ones((10, 3)), "nT",
                                               gap=(2.0, 4.0)), Figure)
    assert isinstance(kplot.plot_covariance_forms(t, {"a": t + 1}, "err [-]"), Figure)
    assert isinstance(kplot.plot_consistency(t, {"NEES": {"a": t + 1}}, {"NEES": (1.0, 2.0)}), Figure)
    with pytest.raises(ValueError, match=r"estimate must have shape \(10, 3\)"):
        kplot.plot_bias_tracking(t, np.zeros((10, 3)), np.ones((9, 3)), np.ones((10, 3)), "nT")
    with pytest.raises(ValueError, match="t_s must be a non-empty 1-D array"):
        kplot.plot_bias_tracking(np.zeros((2, 2)), np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), "nT")
    with pytest.raises(ValueError, match=r"curves\['a'\] must have shape"):
        kplot.plot_covariance_forms(t, {"a": t[:3]}, "err")
    with pytest.raises(ValueError, match="curves must be a non-empty mapping"):
        kplot.plot_covariance_forms(t, {}, "err")
    with pytest.raises(ValueError, match="bounds must give"):
        kplot.plot_consistency(t, {"NEES": {"a": t}}, {"NIS": (1.0, 2.0)})
    import matplotlib.pyplot as plt
    plt.close("all")


# --- the Joseph form, pinned by behaviour in every path ----------------------------------------------
# The computed gain is optimal only to rounding. Where a measurement is far better than the prior
# (here R = 1e-20 against a prior variance of 7), that rounding is all of 1 - K: the computed K is
# exactly 1. The short form (I - KH)P- then returns a zero variance, while the Joseph form, stationary
# in K (its error is second order in the gain's), still returns the right one, about R. A suboptimal
# gain in the update, through the public API of each path: the single filter, the batched runs with a
# shared covariance and with one per trial (or gaps that differ), and the single run.

JOSEPH_F = np.array([[1.0, 1.0], [0.0, 1.0]])
JOSEPH_H = np.array([[1.0, 0.0]])
JOSEPH_P0 = np.array([[4.0, 1.0], [1.0, 1.0]])
JOSEPH_R = 1e-20


def exact_posterior():
    """P after one predict (Q = 0) and one update, in exact rational arithmetic."""
    from fractions import Fraction

    r = Fraction(1, 10**20)
    p00, p01, p11 = Fraction(7), Fraction(2), Fraction(1)          # F P0 F^T
    s = p00 + r
    return np.array([[float(p00 * r / s), float(p01 * r / s)], [float(p01 * r / s), float(p11 - p01 * p01 / s)]])


def test_every_linear_filter_path_keeps_the_joseph_form_where_the_gain_is_rounded():
    want = exact_posterior()
    assert want[0, 0] == pytest.approx(1e-20, rel=1e-15)
    check = lambda P: np.testing.assert_allclose(P, want, rtol=1e-9, atol=0)
    z = np.array([[3.0]])
    kf = KalmanFilter(JOSEPH_F, JOSEPH_H, np.zeros((2, 2)), [[JOSEPH_R]], [0.0, 0.0], JOSEPH_P0)
    kf.predict()
    kf.update(z[0])
    check(kf.P)
    np.testing.assert_allclose(kf.K[:, 0], [1.0, 2 / 7], rtol=1e-15)
    args = (JOSEPH_F, JOSEPH_H, np.zeros((2, 2)), [[JOSEPH_R]])
    check(run_filter(*args, [0.0, 0.0], JOSEPH_P0, z).P[0])
    shared = run_filter_batch(*args, [0.0, 0.0], JOSEPH_P0, np.tile(z, (3, 1, 1)))
    per_trial = run_filter_batch(*args, [0.0, 0.0], np.tile(JOSEPH_P0, (3, 1, 1)), np.tile(z, (3, 1, 1)))
    gaps = run_filter_batch(*args, [0.0, 0.0], JOSEPH_P0, np.array([[[3.0], [np.nan]], [[3.0], [3.0]]]))
    for run in (shared, per_trial):
        for k in range(3):
            check(run.P[k, 0])
    check(gaps.P[0, 0])
    check(gaps.P[1, 0])
    np.testing.assert_allclose(gaps.P[0, 1], JOSEPH_F @ gaps.P[0, 0] @ JOSEPH_F.T, rtol=1e-12)   # the gap keeps P-
    # and the second update of the other trial is again about R on the measured state
    assert gaps.P[1, 1][0, 0] == pytest.approx(JOSEPH_R, rel=1e-6)
