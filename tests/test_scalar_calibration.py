"""The damped solvers of the attitude-independent calibration: Levenberg-Marquardt, the full
calibration on partial coverage, observability judged at the solution, the ellipsoid fit's
limits, and the formulas of the scalar model (its 3 sigma^2 mean and 6 sigma^4 variance terms)."""

import warnings

import numpy as np
import pytest
from scipy.optimize import least_squares

from magcal_lite import full_calibration, lsq, scalar_calibration, sensors

D_INDEX = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]
SENSOR = dict(bias=[2270.0, 650.0, 160.0], scale=[1.02, 0.98, 1.01], misalignment_rad=[0.01, -0.005, 0.008])


def pass_geometry(n, roll_deg, pitch_deg, turns, *, magnitude_swing=0.05, field_nT=30000.0):
    """Body-frame field (n, 3) and its magnitude (n,) for a pass: `turns` heading turns while roll and
    pitch wobble by the given amplitudes (deg), in a field of inclination 60 deg whose magnitude
    swings by `magnitude_swing` (a fraction) over the pass."""
    t = np.linspace(0.0, 1.0, n, endpoint=False)
    A = lsq.euler_321_dcm(np.radians(roll_deg) * np.sin(6 * np.pi * t), np.radians(pitch_deg) * np.sin(4 * np.pi * t + 0.4),
                          2 * np.pi * turns * t)
    H = field_nT * (1 + magnitude_swing * np.sin(2 * np.pi * t))
    direction = np.array([np.cos(np.radians(60.0)), 0.0, np.sin(np.radians(60.0))])
    return (A @ direction) * H[:, None], H


def sensor(noise_nT):
    model = sensors.SensorModel(noise_std=noise_nT, **SENSOR)
    w, V = np.linalg.eigh(model.matrix @ model.matrix.T)
    D = (V / np.sqrt(w)) @ V.T - np.eye(3)
    return model, np.r_[model.bias, [D[i, j] for i, j in D_INDEX]]


def as_theta(fc):
    return np.r_[fc.bias, [fc.D[i, j] for i, j in D_INDEX]]


# --- Levenberg-Marquardt ------------------------------------------------------------------------

def rosenbrock(x):
    return np.array([10 * (x[1] - x[0] ** 2), 1 - x[0]]), np.array([[-20 * x[0], 10.0], [-1.0, 0.0]])


def test_levenberg_marquardt_never_raises_the_cost_and_finds_the_valley_floor():
    fit = lsq.levenberg_marquardt(rosenbrock, [-1.2, 1.0], tolerance=1e-12)
    assert fit.converged and np.allclose(fit.x, [1.0, 1.0], atol=1e-10)
    assert np.all(np.diff(fit.cost_history) < 0) and fit.cost_history[0] == pytest.approx(12.1)  # (4.4^2 + 2.2^2) / 2
    assert fit.iterations >= len(fit.cost_history) - 1 and fit.cost == fit.cost_history[-1]
    # Undamped Gauss-Newton's first step from the same start raises the cost almost a hundredfold
    rho, J = rosenbrock(np.array([-1.2, 1.0]))
    step = np.linalg.solve(J, -rho)
    assert 0.5 * np.sum(rosenbrock(np.array([-1.2, 1.0]) + step)[0] ** 2) > 90 * fit.cost_history[0]


def test_levenberg_marquardt_stops_and_says_so():
    fit = lsq.levenberg_marquardt(rosenbrock, [-1.2, 1.0], max_iterations=3)
    assert not fit.converged and fit.iterations == 3
    # at a minimum with a non-zero residual it converges at once
    const = lsq.levenberg_marquardt(lambda x: (np.array([x[0] - 1, x[0] + 1]), np.array([[1.0], [1.0]])), [0.0])
    assert const.converged and const.iterations == 0 and const.cost == 1.0


@pytest.mark.parametrize("fn, x0, match", [
    (lambda x: (np.zeros(3), np.zeros((3, 1))), [0.0, 0.0], r"shapes \(n,\) and \(n, 2\)"),
    (lambda x: (np.full(2, np.nan), np.zeros((2, 2))), [0.0, 0.0], "not finite at x0"),
    (rosenbrock, [[0.0, 0.0]], "x0 must have shape"),
])
def test_levenberg_marquardt_rejects_bad_input(fn, x0, match):
    with pytest.raises(ValueError, match=match):
        lsq.levenberg_marquardt(fn, x0)
    with pytest.raises(ValueError, match="tolerance"):
        lsq.levenberg_marquardt(rosenbrock, [0.0, 0.0], tolerance=0.0)


# --- the full calibration on partial coverage ------------------------------------------------------

# (samples, roll amplitude deg, pitch amplitude deg, heading turns, swing of |B|): the first is the
# case that sent undamped Gauss-Newton to thousands of gauss; all cover the sphere partially.
PARTIAL = [(600, 5, 20, 1, 0.05), (600, 5, 20, 1, 0.0), (600, 10, 30, 1, 0.05), (400, 3, 15, 1, 0.05),
           (800, 15, 10, 2, 0.05), (600, 20, 5, 0.5, 0.05)]


@pytest.mark.parametrize("geometry", PARTIAL, ids=[f"{g[0]}-roll{g[1]}-pitch{g[2]}-turns{g[3]}-swing{g[4]}" for g in PARTIAL])
def test_full_calibration_converges_on_partial_coverage(geometry):
    n, roll, pitch, turns, swing = geometry
    B, H = pass_geometry(n, roll, pitch, turns, magnitude_swing=swing)
    model, truth = sensor(90.0)                                 # 0.3 % of |B|
    for seed in range(3):
        m = sensors.measure(B, model, np.random.default_rng(seed))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", lsq.UnobservableWarning)     # weak, and said so: judged below
            warnings.simplefilter("error", RuntimeWarning)               # but it must converge
            fc = lsq.estimate_full_calibration(m, H, 90.0)
        sd = np.sqrt(np.diag(fc.covariance))
        z = (as_theta(fc) - truth) / sd
        # nine z-scores over 18 fits: |z| < 4.5 everywhere fails by chance about once in 800 runs
        assert fc.converged and np.all(np.abs(z) < 4.5), (seed, np.round(z, 2))
        assert abs(fc.cost / (n / 2) - 1) < 0.2                 # only the noise is left
        assert np.all(np.diff(fc.cost_history) < 0)             # the cost never increased
        # scipy's MINPACK Levenberg-Marquardt on the same residuals, from the same start, lands on the same minimum
        weighted = lambda th: full_calibration._full_weighted(th, m, H, 90.0)
        ref = least_squares(lambda th: weighted(th)[0], full_calibration._full_start(m, H, 90.0)[0],
                            jac=lambda th: weighted(th)[1], method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
        assert np.all(np.abs(ref.x - as_theta(fc)) < 1e-3 * sd)


def undamped_gauss_newton_step(theta, m, H, s):
    """The former solver's step: Gauss-Newton with the weights held at theta."""
    r, J, var = full_calibration._full_model(theta, m, H, s)[:3]
    step = np.linalg.lstsq(J / np.sqrt(var)[:, None], -r / np.sqrt(var), rcond=None)[0]
    return theta + step


def weighted_cost(theta, m, H, s):
    r, _, var = full_calibration._full_model(theta, m, H, s)[:3]
    return 0.5 * np.sum(r * r / var)


def test_started_at_the_truth_damping_keeps_what_an_undamped_step_throws_away():
    B, H = pass_geometry(600, 5, 20, 1)
    model, truth = sensor(90.0)
    m = sensors.measure(B, model, np.random.default_rng(0))
    at_truth = weighted_cost(truth, m, H, 90.0)
    assert weighted_cost(undamped_gauss_newton_step(truth, m, H, 90.0), m, H, 90.0) > 40 * at_truth
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", lsq.UnobservableWarning)
        fc = lsq.estimate_full_calibration(m, H, 90.0, initial=truth)
    assert fc.converged and fc.cost_history[0] == pytest.approx(at_truth) and fc.cost <= at_truth
    assert np.all(np.abs(as_theta(fc) - truth) < 4 * np.sqrt(np.diag(fc.covariance)))


def test_weights_held_fixed_would_shrink_the_calibration_matrix():
    """Why the residuals are divided by the deviation the current parameters imply: with the weights
    of the truth held fixed, the cost falls far below n/2 by shrinking I + D."""
    B, H = pass_geometry(600, 5, 20, 1)
    model, truth = sensor(90.0)
    m = sensors.measure(B, model, np.random.default_rng(0))
    sd = np.sqrt(full_calibration._full_model(truth, m, H, 90.0)[2])

    def fixed(th):
        r, J, _ = full_calibration._full_model(th, m, H, 90.0)[:3]
        return r / sd, J / sd[:, None]

    drift = lsq.levenberg_marquardt(fixed, truth, max_iterations=300)
    P = np.eye(3) + lsq.symmetric_from_vector(drift.x[3:])
    assert drift.cost < 0.6 * drift.cost_history[0] and np.linalg.eigvalsh(P)[0] < 0.5


def test_weighted_residual_jacobian_matches_finite_differences():
    B, H = pass_geometry(200, 10, 30, 1)
    model, truth = sensor(90.0)
    m = sensors.measure(B, model, np.random.default_rng(4))
    theta = truth + np.r_[30.0, -20.0, 10.0, 2e-3, -1e-3, 3e-3, 1e-3, -2e-3, 1e-3]
    rho, J = full_calibration._full_weighted(theta, m, H, 90.0)
    for k, h in enumerate(np.r_[np.full(3, 1e-2), np.full(6, 1e-7)]):
        e = np.eye(9)[k] * h
        fd = (full_calibration._full_weighted(theta + e, m, H, 90.0)[0]
              - full_calibration._full_weighted(theta - e, m, H, 90.0)[0]) / (2 * h)
        np.testing.assert_allclose(J[:, k], fd, rtol=1e-6, atol=1e-7 * np.abs(J[:, k]).max())


def test_observability_is_judged_at_the_solution():
    B, H = pass_geometry(800, 15, 10, 2)
    model, truth = sensor(90.0)
    m = sensors.measure(B, model, np.random.default_rng(1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")                      # well enough conditioned: no warning at all
        fc = lsq.estimate_full_calibration(m, H, 90.0)
    _, J, var = full_calibration._full_model(truth, m, H, 90.0)[:3]
    F_truth = J.T @ (J / var[:, None])
    scale = np.sqrt(np.diag(F_truth))
    assert np.abs((fc.fisher_information - F_truth) / np.outer(scale, scale)).max() < 0.05   # near the truth's
    np.testing.assert_allclose(fc.covariance @ fc.fisher_information, np.eye(9), atol=1e-6)
    assert fc.observability.condition == pytest.approx(np.linalg.cond(F_truth / np.outer(scale, scale)), rel=0.1)
    assert fc.observability.condition < 1e4
    # The weak pass: warned, with the condition number of the information at the solution
    B, H = pass_geometry(600, 5, 20, 1)
    m = sensors.measure(B, model, np.random.default_rng(1))
    with pytest.warns(lsq.UnobservableWarning, match="at the solution") as caught:
        fc = lsq.estimate_full_calibration(m, H, 90.0)
    assert f"{fc.observability.condition:.2g}" in str(caught[0].message) and fc.converged


@pytest.mark.parametrize("noise_nT", [0.0, 90.0])
def test_a_single_plane_is_refused_as_unobservable(noise_nT):
    """One heading turn with no tilt: the readings lie in a plane, whatever the noise."""
    B, H = pass_geometry(600, 0, 0, 1)
    model, _ = sensor(max(noise_nT, 1e-9))
    m = sensors.measure(B, model, np.random.default_rng(2)) if noise_nT else B @ model.matrix.T + model.bias
    with pytest.raises(ValueError, match=r"lie in a plane.*unobservable") as info:
        lsq.estimate_full_calibration(m, H, 90.0)
    normal = np.array([float(v) for v in str(info.value).split("[")[1].split("]")[0].split()])
    # the plane's normal is the body z axis turned by the sensor's misalignment and scale
    expect = np.linalg.inv(model.matrix).T @ [0.0, 0.0, 1.0]
    assert abs(normal @ expect / np.linalg.norm(expect)) > 0.99


def test_full_calibration_rejects_a_bad_start():
    B, H = pass_geometry(200, 10, 30, 1)
    with pytest.raises(ValueError, match=r"initial must have shape \(9,\)"):
        lsq.estimate_full_calibration(B, H, 90.0, initial=np.zeros(3))


# --- the ellipsoid fit's limits ----------------------------------------------------------------

def ellipsoid_readings(axes, rng, n=2000):
    R = lsq.euler_321_dcm(0.3, -0.2, 0.7)
    T = R @ np.diag(axes) @ R.T * 30000.0
    centre = np.array([2000.0, -500.0, 300.0])
    return sensors.sphere_directions(n, rng) @ T.T + centre + rng.normal(0.0, 50.0, (n, 3)), T, centre


@pytest.mark.parametrize("axes", [(1, 1, 1), (1.9, 1, 1), (3, 1, 1), (2.5, 1.6, 1)])
def test_ellipsoid_fit_is_silent_and_right_where_its_constraint_admits_the_shape(axes):
    m, T, centre = ellipsoid_readings(axes, np.random.default_rng(3))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fit = lsq.fit_ellipsoid(m)
    assert fit.radial_residual_rms < 0.003 and np.abs(fit.centre - centre).max() < 10


@pytest.mark.parametrize("axes, low, high", [((1, 1, 0.4), 0.08, 0.12), ((1, 1, 1 / 3), 0.12, 0.18), ((1, 0.5, 0.3), 0.04, 0.08)])
def test_ellipsoid_fit_warns_where_its_constraint_bends_the_fit(axes, low, high):
    m, T, centre = ellipsoid_readings(axes, np.random.default_rng(3))
    with pytest.warns(lsq.EllipsoidFitWarning, match=r"axis ratio (\d\.\d\d), beyond the about 2") as caught:
        fit = lsq.fit_ellipsoid(m)
    ratio = max(axes) / min(axes)
    assert f"axis ratio {ratio:.1f}" in str(caught[0].message).replace(f"{ratio:.2f}", f"{ratio:.1f}")
    assert low < fit.radial_residual_rms < high and f"{100 * fit.radial_residual_rms:.1f} %" in str(caught[0].message)
    # the remedy the warning names: the full calibration with the constant magnitude refines it
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fc = lsq.estimate_full_calibration(m, np.full(len(m), 30000.0), 50.0)
    assert fc.converged and np.abs(fc.bias - centre).max() < 10
    PT = (np.eye(3) + fc.D) @ T / 30000.0
    assert np.abs(PT @ PT.T - np.eye(3)).max() < 2e-3                   # P T is a rotation


# --- the bias without attitude: damping, and the formulas of the scalar model -----------------------

def test_bias_estimator_recovers_from_a_far_start_with_a_falling_cost():
    B, H = pass_geometry(600, 10, 30, 1)
    b = np.array([2270.0, 650.0, 160.0])
    rng = np.random.default_rng(7)
    m = B + b + rng.normal(0.0, 50.0, size=(4,) + B.shape)
    starts = b + np.array([[0.0, 0.0, 0.0], [2e4, -1e4, 5e3], [1e4, 1e4, -1e4], [5e4, 0.0, 0.0]])
    undamped = []
    for start, mm in zip(starts, m):                        # one undamped step, for comparison
        d = mm - start
        r = np.sum(d * d, axis=1) - H**2 - 3 * 50.0**2
        w = scalar_calibration.twostep_weights(H, 50.0)
        F, g = 4 * np.einsum("ki,kj,k->ij", d, d, w), 2 * np.einsum("ki,k,k->i", d, r, w)
        d1 = mm - start - np.linalg.solve(F, g)
        undamped.append(0.5 * np.sum(w * (np.sum(d1 * d1, axis=1) - H**2 - 3 * 50.0**2) ** 2) / (0.5 * np.sum(w * r * r)))
    assert max(undamped) > 1.0                              # an undamped step can raise the cost
    est = lsq.estimate_bias_attitude_independent(m, H, 50.0, initial_bias=starts, max_iterations=100)
    assert est.converged.all() and np.all(np.abs(est.cost / 300 - 1) < 0.2)
    sd = np.sqrt(np.diagonal(est.covariance, axis1=-2, axis2=-1))
    assert np.all(np.abs(est.bias - b) < 4.5 * sd)
    # the same trial from its own far start alone gives the same answer as in the batch
    one = lsq.estimate_bias_attitude_independent(m[3], H, 50.0, initial_bias=starts[3], max_iterations=100)
    np.testing.assert_allclose(one.bias, est.bias[3], atol=1e-4 * sd[3].max())


def test_scalar_residual_has_the_3_sigma_squared_mean_term():
    m = np.array([[3.0, 4.0, 12.0], [1.0, 2.0, 2.0]])
    b = np.array([1.0, 0.0, 0.0])
    H = np.array([10.0, 2.5])
    r = lsq.scalar_residuals(b, m, H, 0.5)
    np.testing.assert_allclose(r, [4 + 16 + 144 - 100 - 0.75, 0 + 4 + 4 - 6.25 - 0.75])


def test_twostep_weights_have_the_6_sigma_to_the_4_term():
    np.testing.assert_allclose(scalar_calibration.twostep_weights([1.0, 10.0], 2.0), [1 / (16 + 96), 1 / (1600 + 96)])


def scalar_data(noise):
    """Readings on which the scalar model's own terms decide the estimate: strong and weak fields,
    a noise comparable with the weak ones. Each reading has |m - b|^2 = H^2 + 3 sigma^2 + e_k."""
    rng = np.random.default_rng(11)
    n = 60
    u = sensors.sphere_directions(n, rng)
    H = np.where(np.arange(n) % 2, 30.0, 3.0)
    b = np.array([4.0, -2.0, 1.0])
    e = 0.2 * rng.normal(0.0, 1.0, n) * np.sqrt(4 * noise**2 * H**2 + 6 * noise**4)
    radius = np.sqrt(np.maximum(H**2 + 3 * noise**2 + e, 1.0))
    return u * radius[:, None] + b, H, b


def test_bias_estimator_uses_the_3_sigma_squared_mean_of_the_scalar_noise():
    m, H, b = scalar_data(noise=2.0)
    exact = m - b
    shell = exact / np.linalg.norm(exact, axis=1, keepdims=True) * np.sqrt(H**2 + 3 * 4.0)[:, None] + b
    est = lsq.estimate_bias_attitude_independent(shell, H, 2.0, initial_bias=b + 0.5)
    np.testing.assert_allclose(est.bias, b, atol=1e-7)       # the residuals vanish there, and only there


def test_bias_estimator_weights_by_the_scalar_noise_variance():
    """The estimate is the minimiser of sum r_k^2 / (4 sigma^2 H_k^2 + 6 sigma^4); the 6 sigma^4 term
    decides how much the weak-field samples count."""
    m, H, b = scalar_data(noise=2.0)
    s = 2.0
    w = 1 / (4 * s**2 * H**2 + 6 * s**4)

    def rho(x):
        d = m - x
        return np.sqrt(w) * (np.sum(d * d, axis=1) - H**2 - 3 * s**2)

    ref = least_squares(rho, b, xtol=1e-14, ftol=1e-14, gtol=1e-14).x
    est = lsq.estimate_bias_attitude_independent(m, H, s, initial_bias=b)
    np.testing.assert_allclose(est.bias, ref, atol=1e-6)
    d = m - est.bias
    np.testing.assert_allclose(est.fisher_information, 4 * np.einsum("ki,kj,k->ij", d, d, w), rtol=1e-10)
    np.testing.assert_allclose(est.cost, 0.5 * np.sum(rho(est.bias) ** 2), rtol=1e-10)
    # without the 6 sigma^4 term the answer differs by far more than the tolerance above
    w4 = 1 / (4 * s**2 * H**2)
    ref4 = least_squares(lambda x: np.sqrt(w4 / w) * rho(x), b, xtol=1e-14, ftol=1e-14, gtol=1e-14).x
    assert np.abs(ref4 - ref).max() > 1e-2
