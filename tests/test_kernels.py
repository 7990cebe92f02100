"""Tests of magcal_lite._kernels: the compiled kernels equal the NumPy reference to 1e-12.

"Equal to 1e-12" is measured on each output: the largest difference from the reference is at most
1e-12 of that output's scale (its largest absolute value, at least 1), NaN where the reference
has NaN. Runs are the thesis's 600 steps; EKF1 over 1000 trials.
"""

import json
import os
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest

import magcal_lite
from magcal_lite import _kernels as kernels
from magcal_lite import attitude, comparison, ekf, kalman
from magcal_lite import constants as C

pytestmark = pytest.mark.skipif(not kernels.numba_available(), reason="numba is not installed")

THESIS = attitude.AttitudeParams()


def same_shape_and_gaps(ours, reference, name):
    ours, reference = np.asarray(ours), np.asarray(reference)
    assert ours.shape == reference.shape, name
    np.testing.assert_array_equal(np.isnan(ours), np.isnan(reference), err_msg=f"{name}: NaN where the reference has none")
    return ours, reference


def assert_same(ours, reference, name, tol=1e-12):
    ours, reference = same_shape_and_gaps(ours, reference, name)
    if reference.size:
        scale = max(1.0, float(np.nanmax(np.abs(reference))))
        gap = float(np.nanmax(np.abs(ours - reference)))
        assert gap <= tol * scale, f"{name}: differs from the reference by {gap:.2e} (scale {scale:.2e})"


def assert_same_quadratic_form(ours, reference, name, rtol=1e-10):
    """NIS and NEES are quadratic forms in the inverse of S or P, whose condition number reaches 1e9
    at the thesis's degree noise (P's diagonal spans 1e-8 to 10): both implementations lose about
    nine digits there, so they are compared element by element, relative to their own size."""
    ours, reference = same_shape_and_gaps(ours, reference, name)
    np.testing.assert_allclose(ours, reference, rtol=rtol, atol=0, equal_nan=True, err_msg=name)


def assert_same_history(a, b):
    for name in ("x", "P_diag", "y", "nis", "nees"):
        if getattr(b, name) is None:
            assert getattr(a, name) is None, name
        elif name in ("nis", "nees"):
            assert_same_quadratic_form(getattr(a, name), getattr(b, name), name)
        else:
            assert_same(getattr(a, name), getattr(b, name), name)
    np.testing.assert_array_equal(a.updated, b.updated)
    if b.roll_crossings is None:
        assert a.roll_crossings is None
    else:
        np.testing.assert_array_equal(a.roll_crossings, b.roll_crossings)


def assert_same_filter(ka, kb):
    for name in ("x", "P", "y", "S", "nis"):
        assert_same(getattr(ka, name), getattr(kb, name), f"kf.{name}")


def run_both(make, z, **options):
    """The same run through the kernel and through the reference, each from a fresh filter."""
    out = []
    for backend in ("numba", "numpy"):
        kf = make()
        out.append((ekf.run_filter(kf, z, backend=backend, **options), kf))
    return out


@pytest.fixture(scope="module")
def trials():
    return attitude.simulate(C.STEPS_PER_TRIAL, THESIS, np.random.default_rng(14), n_trials=1000)


# --- the thesis's EKF ---------------------------------------------------------------------------

def test_ekf1_equals_the_reference_over_1000_trials_with_gaps_and_nees(trials):
    z = trials.measurements[:, 1:].copy()
    z[3, 100:140] = np.nan                          # a telemetry gap in one trial
    z[7, 5, 0] = np.nan                             # one missing value: the whole update is skipped
    z[:, 300] = np.nan                              # a gap in every trial
    (a, ka), (b, kb) = run_both(lambda: ekf.thesis_filter(THESIS, n_trials=1000), z, truth=trials.states)
    assert_same_history(a, b)
    assert_same_filter(ka, kb)
    assert np.isnan(a.nis[3, 100:140]).all() and np.isnan(a.nis[:, 300]).all()
    assert np.isfinite(np.delete(a.nis[4], 300)).all()


def test_ekf1_with_far_angles_equals_the_reference(trials):
    """Yaw readings far beyond the range of the kernel's own sine and cosine (in some
    trials, 3e5 rad): the kernel turns to libm for those trials' angles, as NumPy does."""
    z = trials.measurements[:8, 1:].copy()
    z[2:5, :, 2] += 3e5
    (a, ka), (b, kb) = run_both(lambda: ekf.thesis_filter(THESIS, n_trials=8), z)
    assert np.abs(b.x[2:5, -1, 2]).min() > 1e5        # the filter followed them
    for name in ("x", "P_diag", "y"):
        assert_same(getattr(a, name), getattr(b, name), name)
    # An innovation of those trials is a difference of numbers of 3e5, each rounded to 6e-11
    # rad: against innovations of about 1e-3 rad their NIS agree to about 1e-7, not 1e-10.
    np.testing.assert_allclose(a.nis, b.nis, rtol=1e-6, atol=0, equal_nan=True)
    np.testing.assert_allclose(a.nis[[0, 1, 5, 6, 7]], b.nis[[0, 1, 5, 6, 7]], rtol=1e-10, atol=0)
    for name in ("x", "P", "S"):
        assert_same(getattr(ka, name), getattr(kb, name), f"kf.{name}")
    assert_same(ka.y, kb.y, "kf.y", tol=1e-9)           # the same rounding of 6e-11 rad


def test_ekf2_rates_only_equals_the_reference(trials):
    z = trials.measurements[:, 1:, 3:].copy()
    z[11, 50:60] = np.nan
    (a, ka), (b, kb) = run_both(lambda: ekf.thesis_filter(THESIS, (3, 4, 5), n_trials=1000), z)
    assert_same_history(a, b)
    assert_same_filter(ka, kb)


@pytest.mark.parametrize("measured, params", [((0, 2, 3, 4, 5), THESIS),
                                               ((0, 1, 2, 3, 4, 5), attitude.AttitudeParams(wheel="pitch", dcm_form="213")),
                                               ((3, 4, 5), attitude.AttitudeParams(wheel="none"))])
def test_other_measured_states_and_models_equal_the_reference(measured, params):
    tr = attitude.simulate(600, params, np.random.default_rng(3), n_trials=40)
    z = tr.measurements[:, 1:, list(measured)]
    (a, ka), (b, kb) = run_both(lambda: ekf.thesis_filter(params, measured, "deg", n_trials=40), z, truth=tr.states)
    assert_same_history(a, b)
    assert_same_filter(ka, kb)


def test_auto_uses_the_kernel_and_numpy_the_reference(trials, monkeypatch):
    z = trials.measurements[:50, 1:]
    auto = ekf.run_filter(ekf.thesis_filter(n_trials=50), z)
    compiled = ekf.run_filter(ekf.thesis_filter(n_trials=50), z, backend="numba")
    np.testing.assert_array_equal(auto.x, compiled.x)            # the same code ran

    def fail():
        raise AssertionError("the NumPy path must not load the kernels")
    monkeypatch.setattr(kernels, "_compiled", fail)
    reference = ekf.run_filter(ekf.thesis_filter(n_trials=50), z, backend="numpy")
    assert not np.array_equal(reference.x, auto.x)                # other rounding, same result
    assert_same(auto.x, reference.x, "x")


def test_a_filter_whose_functions_were_changed_runs_on_the_reference(trials):
    z = trials.measurements[:20, 1:40]
    kf = ekf.thesis_filter(n_trials=20)
    kf.f = lambda x: attitude.step(x, THESIS)                     # the same model, but not known to be
    assert kernels.run_ekf(kf, z, None, None, "auto") is None
    with pytest.raises(ValueError, match="does not know"):
        ekf.run_filter(kf, z, backend="numba")
    assert ekf.run_filter(kf, z).x.shape == (20, 40, 6)


def test_a_diverging_filter_raises_as_the_reference_does(trials):
    z = trials.measurements[:5, 1:20].copy()
    z[2, 10] = 1e200                                             # the state overflows at the next step
    errors = []
    for backend in ("numba", "numpy"):
        with pytest.raises(ValueError) as info, np.errstate(over="ignore", invalid="ignore"):
            ekf.run_filter(ekf.thesis_filter(n_trials=5), z, backend=backend)
        errors.append(str(info.value))
    assert errors[0] == errors[1] and "finite" in errors[0]


def test_backend_is_checked_everywhere(trials):
    z = trials.measurements[:2, 1:5]
    for call in (lambda b: ekf.run_filter(ekf.thesis_filter(n_trials=2), z, backend=b),
                 lambda b: ekf.run_filter(ekf.thesis_filter(), z[0], backend=b),
                 lambda b: kalman.run_filter_batch(np.eye(2), np.eye(2), np.eye(2), np.eye(2), np.zeros(2), np.eye(2),
                                                   np.zeros((2, 3, 2)), backend=b)):
        with pytest.raises(ValueError, match="backend must be one of 'auto', 'numba', 'numpy'"):
            call("fast")


# --- the nine-state bias EKF --------------------------------------------------------------------

def _bias_runs(measured, magnetometer_std_G, p0_bias, n_trials=100, params=THESIS):
    setup = comparison.EstimationSetup(magnetometer_std_G=magnetometer_std_G, params=params)
    data = comparison.simulate_estimation(setup, n_trials, np.random.default_rng(21))
    model = ekf.BiasEKFModel(params, data.reference_field_G, measured_states=measured)
    R = np.diag(list(attitude.thesis_measurement_std()[list(measured)] ** 2) + [magnetometer_std_G**2] * 3)
    Q = np.diag([C.EKF_Q_SCALE] * 6 + [0.0] * 3)
    x0 = np.tile(list(params.initial_state) + [0.0] * 3, (n_trials, 1))
    z = np.concatenate([data.measured_states[:, 1:, list(measured)], data.magnetometer_G[:, 1:]], axis=-1)

    def make():
        P0 = np.diag([C.EKF_P0_SCALE] * 6 + [p0_bias] * 3)
        return ekf.BatchExtendedKalmanFilter(model.f, model.F_jacobian, lambda x: model.h(x, 0),
                                             lambda x: model.H_jacobian(x, 0), Q, R, x0, P0, roll_index=0)
    return make, z, model


@pytest.mark.parametrize("measured, params", [((0, 1, 2, 3, 4, 5), THESIS), ((3, 4, 5), THESIS),
                                               ((0, 1, 2, 3, 4, 5), attitude.AttitudeParams(dcm_form="321"))])
def test_bias_ekf_equals_the_reference(measured, params):
    """The comparison's settings (0.05 G, P0 of the bias (0.05 G)^2), 100 trials of 600 steps."""
    make, z, model = _bias_runs(measured, 0.05, 0.05**2, params=params)
    z[5, 200:230] = np.nan
    (a, ka), (b, kb) = run_both(make, z, measurement_model=model.measurement_model)
    assert_same_history(a, b)
    assert_same_filter(ka, kb)


def test_an_ill_conditioned_bias_ekf_differs_from_the_reference_as_the_reference_from_itself():
    """Rates only, 0.005 G and a bias prior of 10 G^2: this filter amplifies rounding errors, so
    that 1e-12 cannot be asked of it. Changing P0 by one part in 1e15 moves the reference's
    estimates by more than 1e-9; the kernel, whose rounding differs at every operation, stays
    within a hundred times that (a wrong equation would move them by orders of magnitude more)."""
    make, z, model = _bias_runs((3, 4, 5), 0.005, 10.0, n_trials=40)
    reference = ekf.run_filter(make(), z, measurement_model=model.measurement_model, backend="numpy").x
    ours = ekf.run_filter(make(), z, measurement_model=model.measurement_model, backend="numba").x
    nudged = make()
    nudged.P *= 1 + 1e-15
    spread = np.abs(ekf.run_filter(nudged, z, measurement_model=model.measurement_model, backend="numpy").x - reference).max()
    assert 1e-9 < spread < 1e-6
    assert np.abs(ours - reference).max() <= 100 * spread


def test_the_comparison_harness_uses_the_kernel_for_its_bias_ekf(monkeypatch):
    data = comparison.simulate_estimation(comparison.EstimationSetup(), 30, np.random.default_rng(2))
    used = []
    run_ekf = kernels.run_ekf
    monkeypatch.setattr(kernels, "run_ekf", lambda *args: used.append(run_ekf(*args)) or used[-1])
    fast = comparison.augmented_ekf_bias(data)
    assert len(used) == 1 and isinstance(used[0], ekf.FilterHistory)
    monkeypatch.setattr(kernels, "run_ekf", lambda *args: None)   # the NumPy path
    assert_same(fast, comparison.augmented_ekf_bias(data), "bias")


# --- the linear Kalman filter -------------------------------------------------------------------

def _linear_model(rng, n=4, m=2):
    def spd(k, s):
        A = rng.normal(size=(k, k))
        return s * (A @ A.T + k * np.eye(k))
    return dict(F=0.9 * np.eye(n) + 0.05 * rng.normal(size=(n, n)), H=rng.normal(size=(m, n)), Q=spd(n, 0.01),
                R=spd(m, 0.5), B=rng.normal(size=(n, 1))), spd(n, 1.0)


@pytest.mark.parametrize("case", ["chapter, shared P0", "chapter, gaps differ", "random, control, shared",
                                  "random, control, per-trial P0"])
def test_linear_filter_equals_the_reference(case):
    rng = np.random.default_rng(31)
    if case.startswith("chapter"):
        model, P0 = dict(F=np.eye(3), H=np.eye(3), Q=10.0 * np.eye(3), R=2500.0 * np.eye(3)), 9e6 * np.eye(3)
        zs, us = rng.normal(0.0, 50.0, size=(1000 if "shared" in case else 300, 600, 3)), None
    else:
        model, P0 = _linear_model(rng)
        zs, us = rng.normal(size=(200, 600, 2)), rng.normal(size=(200, 600, 1))
    n, trials = model["F"].shape[0], zs.shape[0]
    zs[:, 100:110] = np.nan
    if "gaps differ" in case:
        for t in range(trials):
            start = rng.integers(0, 560)
            zs[t, start:start + 40] = np.nan
    if "per-trial" in case:
        P0 = np.stack([P0 * (1 + 0.1 * t) for t in range(trials)])
    runs = [kalman.run_filter_batch(x0=np.zeros(n), P0=P0, zs=zs, us=us, backend=b, **model) for b in ("numba", "numpy")]
    for name in ("x", "P", "x_prior", "P_prior", "y", "S", "nis"):
        a, b = getattr(runs[0], name), getattr(runs[1], name)
        assert_same(a, b, name)
        assert a.flags.writeable == b.flags.writeable, name
        if name in ("P", "P_prior"):
            np.testing.assert_array_equal(a, np.swapaxes(a, -1, -2))     # symmetric bit for bit
    np.testing.assert_array_equal(runs[0].updated, runs[1].updated)


def test_single_linear_run_and_the_kalman_filter_object_agree():
    rng = np.random.default_rng(32)
    model, P0 = _linear_model(rng)
    zs, us = rng.normal(size=(300, 2)), rng.normal(size=(300, 1))
    run = kalman.run_filter(x0=np.zeros(4), P0=P0, zs=zs, us=us, **model)
    kf = kalman.KalmanFilter(x0=np.zeros(4), P0=P0, **model)
    for k in range(300):
        kf.predict(us[k])
        kf.update(zs[k])
        assert_same(run.x[k], kf.x, "x")
        assert_same(run.P[k], kf.P, "P")


# --- without numba, and the cache ---------------------------------------------------------------

def test_without_numba_the_reference_runs_with_a_one_line_notice(trials, monkeypatch, capsys):
    z = trials.measurements[:10, 1:50]
    expected = ekf.run_filter(ekf.thesis_filter(n_trials=10), z, backend="numpy")
    monkeypatch.setitem(sys.modules, "numba", None)               # import numba raises ImportError
    monkeypatch.delitem(sys.modules, "magcal_lite._kernels_numba")
    monkeypatch.delattr(magcal_lite, "_kernels_numba")
    kernels._compiled.cache_clear()
    try:
        capsys.readouterr()
        assert not kernels.numba_available()
        hist = ekf.run_filter(ekf.thesis_filter(n_trials=10), z)
        run = kalman.run_filter_batch(np.eye(2), np.eye(2), np.eye(2), np.eye(2), np.zeros(2), np.eye(2), np.zeros((2, 3, 2)))
        notice = capsys.readouterr()
        assert notice.err == "" and notice.out.count("\n") == 1 and "numba is not installed" in notice.out
        np.testing.assert_array_equal(hist.x, expected.x)          # the reference, bit for bit
        assert run.x.shape == (2, 3, 2)
        with pytest.raises(ImportError, match="pip install numba"):
            ekf.run_filter(ekf.thesis_filter(n_trials=10), z, backend="numba")
    finally:
        kernels._compiled.cache_clear()


def test_a_fresh_process_loads_the_compiled_kernel_from_the_cache(trials):
    ekf.run_filter(ekf.thesis_filter(n_trials=3), trials.measurements[:3, 1:4])   # compiled here if it was not
    code = ("import numpy as np\n"
            "from magcal_lite import ekf, _kernels_numba as kn\n"
            "ekf.run_filter(ekf.thesis_filter(n_trials=2), np.zeros((2, 3, 6)))\n"
            "print(sum(kn.run_ekf.stats.cache_hits.values()), sum(kn.run_ekf.stats.cache_misses.values()))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    hits, misses = map(int, out.stdout.split())
    assert (hits, misses) == (1, 0) and out.stderr == ""


def _model_without_nees(signature) -> str:
    """The model of an EKF driver's compilation, leaving out whether its NEES step is written."""
    spec = json.loads(signature[0].source_key.split("#")[0])
    del spec[8]                                       # StepSource's key: [..., pattern, nees, stride]
    return json.dumps(spec)


def test_one_compilation_serves_runs_with_and_without_truth_and_read_only_inputs(trials):
    """A fresh clone's book build compiles every model once: giving a truth (NEES) or passing
    read-only arrays must not make numba compile the driver again. Checked over every compilation
    this process has made so far (other tests' too), after runs of each kind."""
    from magcal_lite import _kernels_linear as kl
    from magcal_lite import _kernels_numba as kn

    def frozen(a):
        a = np.array(a)
        a.flags.writeable = False
        return a

    z, truth = trials.measurements[:4, 1:6], trials.states[:4, :6]
    ekf.run_filter(ekf.thesis_filter(n_trials=4), z)
    ekf.run_filter(ekf.thesis_filter(n_trials=4), z, truth)
    ekf.run_filter(ekf.thesis_filter(n_trials=4), frozen(z), frozen(truth))
    models = [_model_without_nees(sig) for sig in kn.run_ekf.signatures]
    assert len(models) == len(set(models)), "a model of the EKF driver was compiled twice"

    F, H, Q, R = np.eye(2), np.eye(2), np.eye(2), np.eye(2)
    u, B = np.ones((3, 5, 1)), np.ones((2, 1))
    kalman.run_filter_batch(F, H, Q, R, np.zeros((3, 2)), np.eye(2), np.zeros((3, 5, 2)), us=u, B=B)
    kalman.run_filter_batch(*map(frozen, (F, H, Q, R)), frozen(np.zeros((3, 2))), frozen(np.eye(2)),
                            frozen(np.zeros((3, 5, 2))), us=frozen(u), B=frozen(B))
    assert len(kl.run_linear_shared.signatures) == 1, "the shared linear driver was compiled twice"


TWO_AT_ONCE = """
import pathlib, sys, time
import numpy as np
from magcal_lite import _kernels, _kernels_field as kf
print("ready", flush=True)
while not pathlib.Path(sys.argv[1]).exists():
    time.sleep(0.01)
_kernels.body_field(np.zeros((2, 3, 3)), np.ones((3, 3)), "321")
print(sum(kf.body_field.stats.cache_hits.values()), sum(kf.body_field.stats.cache_misses.values()))
"""


def test_two_processes_that_need_the_same_new_compilation_compile_it_once(tmp_path):
    """Both start the same kernel at the same moment, with an empty cache: one compiles it, the
    other waits for it and loads it from the cache (without the lock both would compile)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    go = tmp_path / "go"
    runs = [subprocess.Popen([sys.executable, "-c", TWO_AT_ONCE, str(go)], env=env, stdout=subprocess.PIPE,
                             text=True) for _ in range(2)]
    for run in runs:
        assert run.stdout.readline() == "ready\n"
    go.touch()
    hits_misses = sorted(tuple(map(int, run.communicate(timeout=120)[0].split())) for run in runs)
    assert [run.returncode for run in runs] == [0, 0]
    assert hits_misses == [(0, 1), (1, 0)]


def test_kernel_sources_are_regenerated_from_their_keys():
    from magcal_lite._kernel_source import StepSource

    source = StepSource("bias", 9, 6, (3, 4, 5), q_diagonal=True, r_diagonal=False, dcm_form=attitude.DCM_FORMS["213"], stride=68)
    again = StepSource.from_key(source.key)
    assert again.source == source.source and set(again.functions()) == {"predict", "update", "nees", "parameters"}
    with pytest.raises(ValueError, match="does not match"):
        StepSource.from_key(source.key[:-1] + ("0" if source.key[-1] != "0" else "1"))


# --- the estimation harness's body-frame field and eq. 5.4 --------------------------------------


@pytest.mark.parametrize("form", ["printed", "213", "321"])
def test_the_body_field_and_eq_5_4_equal_the_reference(form):
    """The compiled A(angles) M and mean residual equal the NumPy code, for every DCM form, on
    C-ordered angles and on strided views (a filter's history), with angles beyond the range of
    the kernel's own sine and cosine, a NaN and 1e300 rad (then from libm, as NumPy's)."""
    from magcal_lite import estimation

    rng = np.random.default_rng(5)
    angles = rng.uniform(-4.0, 4.0, (40, 601, 3))
    angles[3, 7, 1], angles[5, 9, 2], angles[6, 2, 0], angles[8, 4, 1] = 2.5e5, -1e7, np.nan, 1e300
    M = rng.normal(size=(601, 3))
    for view in (angles, np.moveaxis(np.ascontiguousarray(np.moveaxis(angles, 0, -1)), -1, 0)[:, 1:]):
        K = view.shape[1]
        ours = estimation.rotate_field(view, M[-K:], form)
        reference = estimation.rotate_field(view, M[-K:], form, backend="numpy")
        assert_same(ours, reference, f"A M, {form}")
    setup = comparison.EstimationSetup(params=attitude.AttitudeParams(dcm_form=form))
    data = comparison.simulate_estimation(setup, 30, np.random.default_rng(6))
    for att in (data.measured_states[..., :3], data.states[..., :3] + 0.01):
        assert_same(estimation.ls_bias(data, att), estimation.ls_bias(data, att, backend="numpy"), "eq. 5.4")
    with pytest.raises(ValueError, match="backend"):
        estimation.ls_bias(data, data.states[..., :3], backend="fast")


def test_a_history_s_memory_is_reused_only_once_nothing_refers_to_it(trials):
    """The kernel keeps the memory of recent histories for reuse: two histories alive at once
    never share memory, a block comes back only after every view of it is gone, and a reused
    block gives the same numbers."""
    z = np.ascontiguousarray(trials.measurements[:70, 1:])
    run = (lambda: ekf.run_filter(ekf.thesis_filter(THESIS, n_trials=70), z))
    first, second = run(), run()
    assert not np.shares_memory(first.x, second.x) and not np.shares_memory(first.nis, second.y)
    keep = first.y[:, 3]                                   # a view keeps the block in use
    expected = first.x.copy()
    del first
    third = run()
    assert not np.shares_memory(third.x, keep) and not np.shares_memory(third.x, second.x)
    del keep, third
    fourth = run()
    np.testing.assert_array_equal(fourth.x, expected)
    assert not np.shares_memory(fourth.P_diag, second.P_diag)


@pytest.mark.parametrize("n_trials", [1, 3, 5, 67])
def test_trial_counts_off_the_store_width_equal_the_reference(trials, n_trials):
    """The history is stored four values at a time into rows padded to whole cache lines: a
    chunk's last trials (1, 3, 5 or 67 = 64 + 3 of them, with gaps) come out as the reference's,
    and the padding is not part of the history returned."""
    z = trials.measurements[:n_trials, 1:120].copy()
    z[-1, 7] = np.nan
    (a, ka), (b, kb) = run_both(lambda: ekf.thesis_filter(THESIS, n_trials=n_trials), z, truth=trials.states[:n_trials, :120])
    assert_same_history(a, b)
    assert_same_filter(ka, kb)
    assert a.x.shape == (n_trials, 120, 6) and a.nis.shape == (n_trials, 119)


def test_histories_off_the_store_boundary_are_refused_not_written(trials, monkeypatch):
    """The kernel's stores need each history to start on a 32-byte boundary (a misaligned one
    would fault): memory that does not is refused with an error, before anything is written."""
    make = kernels._histories

    def shifted(shapes):
        out = make({name: (shape[0] + 1,) + shape[1:] for name, shape in shapes.items()})
        return {name: a.reshape(-1)[1:1 + int(np.prod(shapes[name]))].reshape(shapes[name]) for name, a in out.items()}

    monkeypatch.setattr(kernels, "_histories", shifted)
    with pytest.raises(ValueError, match="32-byte boundaries"):
        ekf.run_filter(ekf.thesis_filter(THESIS, n_trials=4), trials.measurements[:4, 1:10], backend="numba")


PER_TRIAL_LINEAR = """import numpy as np
from magcal_lite import kalman
P0 = np.stack([np.eye(2) * (1 + t) for t in range(3)])
run = kalman.run_filter_batch(F=np.eye(2), H=np.eye(2), Q=np.eye(2), R=np.eye(2), x0=np.zeros(2), P0=P0,
                              zs=np.ones((3, 4, 2)), backend="numba")
print(repr(float(run.x[0, 0, 0])))
"""


def test_an_edit_of_the_shared_helpers_compiles_the_other_files_drivers_again(tmp_path):
    """numba's cache of a driver follows only the file that defines it: the per-trial linear
    driver (in _kernels_linear.py) must not keep running the old code of the helpers it calls
    (_kernels_numba.py) after they change. A copy of the package, one cache, an edit of _load."""
    package = tmp_path / "pkg" / "magcal_lite"
    shutil.copytree(pathlib.Path(magcal_lite.__file__).parent, package, ignore=shutil.ignore_patterns("__pycache__"))
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"), PYTHONPATH=str(package.parent))

    def x00() -> float:
        out = subprocess.run([sys.executable, "-c", PER_TRIAL_LINEAR], env=env, capture_output=True, text=True,
                             check=True, cwd=tmp_path)
        return float(out.stdout)

    before = x00()
    helpers = package / "_kernels_numba.py"
    text = helpers.read_text()
    line = "= x0[t0 + t, i]\n"
    assert text.count(line) == 1
    helpers.write_text(text.replace(line, "= x0[t0 + t, i] + 1.0\n"))
    after = x00()
    assert after != before and abs(after - before) > 0.1


def test_the_history_store_refuses_arrays_it_would_write_past():
    """The vector store writes four consecutive doubles: a strided view or another dtype is
    refused when the caller is compiled, rather than written beside its elements."""
    from numba import njit
    from numba.core.errors import TypingError

    from magcal_lite._kernels_numba import _stream

    @njit
    def store(dst, src):
        _stream(dst, 0, src, 0)

    src, raw = np.arange(4.0), np.zeros(24)
    line = raw[(-raw.ctypes.data % 64) // 8:][:16]         # on a cache line: no fault either way
    for dst in (line[::2], line.view(np.float32)[:8]):
        with pytest.raises(TypingError):
            store(dst, src)
