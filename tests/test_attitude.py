"""Tests of magcal_lite.attitude: the thesis's attitude model (eq. 5.1), its Jacobian and the DCM."""

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from magcal_lite import constants as C
from magcal_lite.attitude import (
    DCM_FORMS,
    WHEEL_CONVENTIONS,
    AttitudeParams,
    dcm,
    derivative,
    gravity_gradient_torque,
    jacobian,
    kinematic_mismatch,
    simulate,
    step,
    step_torch,
    thesis_measurement_std,
)

PROPERTY = settings(deadline=None, max_examples=40, derandomize=True)
SCALE = np.array([0.5, 0.5, 3.0, 2e-3, 2e-3, 2e-2])     # rad and rad/s


def _states(seed, n=20):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 6)) * SCALE
    x[:, 0] = rng.uniform(-1.2, 1.2, size=n)        # roll away from the singularity at +/-90 deg
    return x


def _fd_jacobian(fn, x, eps=1e-6):
    cols = [(fn(x + eps * e) - fn(x - eps * e)) / (2 * eps) for e in np.eye(x.shape[-1])]
    return np.stack(cols, axis=-1)


# --- AttitudeParams ------------------------------------------------------------------------------

def test_defaults_are_the_thesis_constants():
    p = AttitudeParams()
    assert p.wheel_momentum_nms == C.WHEEL_MOMENTUM_NMS == 0.85
    assert p.orbit_rate_rad_s == C.ORBIT_RATE_RAD_S
    assert p.inertia_kg_m2 == C.INERTIA_KG_M2
    assert p.time_step_s == C.TIME_STEP_S
    assert p.torque_nm == C.DISTURBANCE_TORQUE_NM
    assert p.initial_state == C.INITIAL_STATE
    assert (p.wheel, p.dcm_form) == ("printed", "printed")
    assert p.wheel_signs == (1.0, 1.0)


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        (dict(wheel="roll"), ValueError, "wheel"),
        (dict(dcm_form="123"), ValueError, "dcm_form"),
        (dict(inertia_kg_m2=(1.0, -2.0, 3.0)), ValueError, "inertia_kg_m2"),
        (dict(inertia_kg_m2=(1.0, 2.0)), ValueError, "inertia_kg_m2"),
        (dict(time_step_s=0.0), ValueError, "time_step_s"),
        (dict(torque_nm=(0.0, np.nan, 0.0)), ValueError, "torque_nm"),
        (dict(initial_state=(0.0,) * 5), ValueError, "initial_state"),
        (dict(wheel_momentum_nms="big"), TypeError, "wheel_momentum_nms"),
    ],
)
def test_params_reject_bad_values(kwargs, error, match):
    with pytest.raises(error, match=match):
        AttitudeParams(**kwargs)


# --- step, derivative, jacobian ------------------------------------------------------------------

def test_step_is_eq_5_1_as_printed_at_the_initial_state():
    p = AttitudeParams()
    phi, theta, psi, wx, wy, wz = p.initial_state
    dt, (jx, jy, jz), (mx, my, mz), hm = p.time_step_s, p.inertia_kg_m2, p.torque_nm, p.wheel_momentum_nms
    want = [
        phi + dt * (wx * np.cos(psi) - wy * np.sin(psi)),
        theta + dt * ((wx * np.sin(psi) + wy * np.cos(psi)) / np.cos(phi) - p.orbit_rate_rad_s),
        psi + dt * (np.tan(phi) * (wx * np.sin(psi) + wy * np.cos(psi)) + wz),
        wx + dt / jx * ((jy - jz) * wy * wz + mx + hm * wz),
        wy + dt / jy * ((jz - jx) * wx * wz + my),
        wz + dt / jz * ((jx - jy) * wx * wy + mz + hm * wx),
    ]
    np.testing.assert_allclose(step(p.initial_state, p), want, rtol=1e-15, atol=1e-18)


def test_pitch_wheel_flips_only_the_z_wheel_term():
    x = _states(1, 5)
    d_printed = derivative(x, AttitudeParams())
    d_pitch = derivative(x, AttitudeParams(wheel="pitch"))
    np.testing.assert_array_equal(d_printed[:, :5], d_pitch[:, :5])
    np.testing.assert_allclose(d_printed[:, 5] - d_pitch[:, 5], 2 * 0.85 * x[:, 3] / 84.0, rtol=1e-12)


@pytest.mark.parametrize("wheel", list(WHEEL_CONVENTIONS))
@PROPERTY
@given(seed=st.integers(0, 2**32 - 1))
def test_jacobian_matches_finite_differences(wheel, seed):
    p = AttitudeParams(wheel=wheel)
    x = _states(seed)
    fd = _fd_jacobian(lambda v: step(v, p), x)
    np.testing.assert_allclose(jacobian(x, p), fd, rtol=0, atol=1e-8)


def test_jacobian_matches_torch_autograd():
    p = AttitudeParams(wheel="pitch")
    for x in _states(7, 10):
        xt = torch.tensor(x, dtype=torch.float64)
        auto = torch.autograd.functional.jacobian(lambda v: step_torch(v, p), xt).numpy()
        np.testing.assert_allclose(jacobian(x, p), auto, rtol=0, atol=1e-12)
        np.testing.assert_allclose(step_torch(xt, p).numpy(), step(x, p), rtol=1e-15, atol=1e-18)


def test_batched_calls_equal_row_by_row_calls():
    p = AttitudeParams()
    x = _states(3, 12).reshape(3, 4, 6)
    assert step(x, p).shape == (3, 4, 6) and jacobian(x, p).shape == (3, 4, 6, 6)
    np.testing.assert_array_equal(step(x, p)[1, 2], step(x[1, 2], p))
    np.testing.assert_array_equal(jacobian(x, p)[2, 0], jacobian(x[2, 0], p))


def test_linearised_rates_printed_unstable_pitch_wheel_oscillates():
    zero = np.zeros(6)
    for wheel, unstable in [("printed", True), ("pitch", False)]:
        p = AttitudeParams(wheel=wheel)
        block = (jacobian(zero, p)[3:, 3:] - np.eye(3)) / p.time_step_s
        eig = np.linalg.eigvals(block)
        rate = 0.85 / np.sqrt(983.0 * 84.0)
        if unstable:
            assert np.isclose(eig.real.max(), rate, rtol=1e-12)
        else:
            assert np.abs(eig.real).max() < 1e-15 and np.isclose(np.abs(eig.imag).max(), rate, rtol=1e-12)


@pytest.mark.parametrize("fn", [step, jacobian, derivative])
def test_model_functions_reject_bad_input(fn):
    p = AttitudeParams()
    with pytest.raises(ValueError, match=r"\(\.\.\., 6\)"):
        fn(np.zeros(5), p)
    with pytest.raises(ValueError, match="finite"):
        fn(np.full(6, np.nan), p)
    with pytest.raises(ValueError, match="singularity"):
        fn(np.array([np.pi / 2, 0, 0, 0, 0, 0]), p)
    with pytest.raises(TypeError, match="AttitudeParams"):
        fn(np.zeros(6), {"time_step_s": 2.5})


def test_step_torch_rejects_numpy():
    with pytest.raises(TypeError, match="torch.Tensor"):
        step_torch(np.zeros(6), AttitudeParams())


# --- the kinematics of the direction cosine matrix --------------------------------------------

def test_only_the_213_dcm_obeys_the_kinematics():
    x = _states(11)
    assert kinematic_mismatch(x, AttitudeParams(dcm_form="213")).max() < 1e-10
    for form in ("printed", "321"):
        assert kinematic_mismatch(x, AttitudeParams(dcm_form=form)).max() > 1e-4


# --- measurements and simulation -----------------------------------------------------------------

def test_simulate_takes_rng_and_measurement_std_by_keyword_and_the_former_names_alike():
    p = AttitudeParams()
    std = np.full(6, 1e-3)
    new = simulate(4, p, rng=np.random.default_rng(2), measurement_std=std, n_trials=3)
    old = simulate(4, p, np.random.default_rng(2), sigma=std, n_trials=3)
    np.testing.assert_array_equal(new.measurements, old.measurements)
    np.testing.assert_array_equal(old.sigma, new.measurement_std)
    with pytest.raises(TypeError, match="not both"):
        simulate(4, p, rng=np.random.default_rng(2), measurement_std=std, sigma=std)
    with pytest.raises(ValueError, match="measurement_std"):
        simulate(4, p, rng=np.random.default_rng(2), measurement_std=[0.1])


def test_thesis_sigma_in_both_units():
    np.testing.assert_array_equal(thesis_measurement_std("rad"), [0.0289] * 3 + [0.0069] * 3)
    np.testing.assert_allclose(thesis_measurement_std("deg"), np.radians([0.0289] * 3 + [0.0069] * 3))
    with pytest.raises(ValueError, match="unit"):
        thesis_measurement_std("grad")


def test_simulate_shapes_noise_and_determinism():
    p = AttitudeParams()
    a = simulate(50, p, np.random.default_rng(1), n_trials=400)
    b = simulate(50, p, np.random.default_rng(1), n_trials=400)
    np.testing.assert_array_equal(a.measurements, b.measurements)
    assert a.states.shape == a.measurements.shape == (400, 51, 6) and a.t_s.shape == (51,)
    np.testing.assert_array_equal(a.states[0], a.states[1])          # no process noise: one truth
    noise = (a.measurements - a.states).reshape(-1, 6)
    np.testing.assert_allclose(noise.std(axis=0), a.sigma, rtol=0.02)
    single = simulate(50, p, np.random.default_rng(1))
    assert single.states.shape == (51, 6)
    x = np.array(p.initial_state)
    for k in range(50):
        x = step(x, p)
    np.testing.assert_allclose(single.states[-1], x, rtol=1e-14)


def test_simulate_rejects_bad_input():
    p, rng = AttitudeParams(), np.random.default_rng(0)
    with pytest.raises(ValueError, match="n_steps"):
        simulate(0, p, rng)
    with pytest.raises(TypeError, match="rng"):
        simulate(5, p, 42)
    with pytest.raises(ValueError, match="sigma"):
        simulate(5, p, rng, sigma=[0.1, 0.2])
    with pytest.raises(ValueError, match="n_trials"):
        simulate(5, p, rng, n_trials=0)
    with pytest.raises(ValueError, match="process_noise_std"):
        simulate(5, p, rng, process_noise_std=-1.0)


def test_simulate_names_the_process_noise_shape():
    p, rng = AttitudeParams(), np.random.default_rng(0)
    with pytest.raises(ValueError, match=r"process_noise_std must be a number or six numbers.*shape \(3,\)"):
        simulate(5, p, rng, process_noise_std=[0.1, 0.1, 0.1])
    with pytest.raises(ValueError, match="process_noise_std must be >= 0"):
        simulate(5, p, rng, process_noise_std=-1.0)
    noisy = simulate(5, p, rng, sigma=np.zeros(6), process_noise_std=[0, 0, 0, 1e-3, 1e-3, 1e-3])
    quiet = simulate(5, p, rng, sigma=np.zeros(6))
    assert not np.allclose(noisy.states[:, 3:], quiet.states[:, 3:])
    np.testing.assert_allclose(noisy.states[1, :3], quiet.states[1, :3])


def test_gravity_gradient_torque_jacobian_and_observability():
    import torch

    from magcal_lite import ekf

    rng = np.random.default_rng(12)
    X = rng.normal(size=(40, 6)) * [0.5, 0.5, 3.0, 2e-3, 2e-3, 2e-2]
    for form in DCM_FORMS:
        p = AttitudeParams(gravity_gradient=True, dcm_form=form)
        fd = np.stack([(step(X + 1e-6 * e, p) - step(X - 1e-6 * e, p)) / 2e-6 for e in np.eye(6)], -1)
        assert np.abs(jacobian(X, p) - fd).max() < 1e-8
        auto = torch.autograd.functional.jacobian(lambda v: step_torch(v, p), torch.tensor(X[0])).numpy()
        assert np.abs(jacobian(X[0], p) - auto).max() < 1e-12
    p = AttitudeParams(gravity_gradient=True)
    x0 = np.array(p.initial_state)
    tau, _ = gravity_gradient_torque(x0, p)
    r = dcm(*x0[:3])[:, 2]
    np.testing.assert_allclose(tau, 3 * p.orbit_rate_rad_s**2 * np.cross(r, np.array(p.inertia_kg_m2) * r))
    assert ekf.observability_rank(jacobian(x0, p), np.eye(6)[3:]) == 6
    assert ekf.observability_rank(jacobian(x0, AttitudeParams()), np.eye(6)[3:]) == 3
    with pytest.raises(TypeError, match="gravity_gradient"):
        AttitudeParams(gravity_gradient=1)
