"""The batched filters against filterpy, and against their physical bound.

Usage: ``python benchmarks/ekf.py [--runs N] [--trials N] [--compile]``. Results are recorded in
``benchmarks/ekf.md``; nothing here asserts a time. Three filters, 600 steps of the thesis's
setting each:

* EKF1 (eq. 5.1, all six states measured, §5.2.2's tuning);
* the nine-state bias EKF (``ekf.BiasEKFModel``: attitude and magnetometer bias, the comparison's
  0.05 G);
* the linear filter of the Kalman chapter (a drifting bias, n = m = 3).

The yardstick is filterpy run as its users run it: ``ExtendedKalmanFilter`` (with ``predict_x``
overridden by the model's f, as filterpy's documentation asks) and ``KalmanFilter``, fed by plain
NumPy functions of the same model, one trial at a time. It is first shown to give the same
numbers as ours, to 1e-12 of their scale. Then every case runs ``--runs`` rounds, interleaved
(``timing.interleaved``); the table gives medians per trial-step and ratios of medians, all from
this one run. The physical bound is the floating-point work of one EKF1 step (counted in the
kernel's written-out step, and in the same step with no structure exploited) at the core's peak,
measured with a numba loop of fused multiply-adds. ``--compile`` also times the kernels' first
compilation and their load from numba's cache, each in a fresh interpreter.
"""

from __future__ import annotations

import argparse
import ast
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter, KalmanFilter

import timing
from magcal_lite import attitude, comparison, ekf, kalman
from magcal_lite import constants as C
from magcal_lite._kernel_source import StepSource

STEPS = C.STEPS_PER_TRIAL


# --- the model as plain NumPy functions, for filterpy ---------------------------------------------

def plain_attitude(p: attitude.AttitudeParams):
    """f and F of eq. 5.1 for one state of shape (6,), without input checks."""
    dt, orb, hm = p.time_step_s, p.orbit_rate_rad_s, p.wheel_momentum_nms
    (jx, jy, jz), (mx, my, mz), (sx, sz) = p.inertia_kg_m2, p.torque_nm, p.wheel_signs

    def f(x):
        phi, _, psi, wx, wy, wz = x
        c, s, cp, tp = math.cos(psi), math.sin(psi), math.cos(phi), math.tan(phi)
        across = wx * s + wy * c
        return x + dt * np.array([wx * c - wy * s, across / cp - orb, tp * across + wz,
                                  ((jy - jz) * wy * wz + mx + sx * hm * wz) / jx, ((jz - jx) * wx * wz + my) / jy,
                                  ((jx - jy) * wx * wy + mz + sz * hm * wx) / jz])

    def F(x):
        phi, _, psi, wx, wy, wz = x
        c, s, cp, tp = math.cos(psi), math.sin(psi), math.cos(phi), math.tan(phi)
        across, along = wx * s + wy * c, wx * c - wy * s
        return np.eye(6) + dt * np.array([
            [0, 0, -across, c, -s, 0],
            [across * tp / cp, 0, along / cp, s / cp, c / cp, 0],
            [across / cp**2, 0, tp * along, tp * s, tp * c, 1],
            [0, 0, 0, 0, (jy - jz) * wz / jx, ((jy - jz) * wy + sx * hm) / jx],
            [0, 0, 0, (jz - jx) * wz / jy, 0, (jz - jx) * wx / jy],
            [0, 0, 0, ((jx - jy) * wy + sz * hm) / jz, (jx - jy) * wx / jz, 0]])
    return f, F


def _rotations(phi, theta, psi):
    """The printed DCM's factors R1(psi), R2(theta), R3(phi) and their derivatives."""
    def r(axis, a):
        c, s = math.cos(a), math.sin(a)
        i, j = [(1, 2), (2, 0), (0, 1)][axis - 1]
        R, D = np.zeros((3, 3)), np.zeros((3, 3))
        R[axis - 1, axis - 1] = 1.0
        R[i, i] = R[j, j] = c
        R[i, j], R[j, i] = s, -s
        D[i, i] = D[j, j] = -s
        D[i, j], D[j, i] = c, -c
        return R, D
    return r(1, psi), r(2, theta), r(3, phi)


def plain_bias(p: attitude.AttitudeParams):
    """f, F, h, H of the nine-state bias EKF (printed DCM), for one state of shape (9,)."""
    f6, F6 = plain_attitude(p)

    def f(x):
        return np.concatenate([f6(x[:6]), x[6:]])

    def F(x):
        out = np.eye(9)
        out[:6, :6] = F6(x[:6])
        return out

    def h(x, M):
        (R1, _), (R2, _), (R3, _) = _rotations(x[0], x[1], x[2])
        return np.concatenate([x[:6], R1 @ R2 @ R3 @ M + x[6:]])

    def H(x, M):
        (R1, D1), (R2, D2), (R3, D3) = _rotations(x[0], x[1], x[2])
        out = np.zeros((9, 9))
        out[:6, :6] = np.eye(6)
        out[6:, 0] = R1 @ R2 @ D3 @ M                      # d/d phi
        out[6:, 1] = R1 @ D2 @ R3 @ M                      # d/d theta
        out[6:, 2] = D1 @ R2 @ R3 @ M                      # d/d psi
        out[6:, 6:] = np.eye(3)
        return out
    return f, F, h, H


class _ModelEKF(ExtendedKalmanFilter):
    """filterpy's EKF whose prediction is the model's f, F taken at the state before it."""

    def __init__(self, f, F, dim_x, dim_z):
        super().__init__(dim_x, dim_z)
        self.f, self.F_of = f, F

    def predict_x(self, u=0):
        x = self.x[:, 0]
        self.F = self.F_of(x)
        self.x = self.f(x).reshape(-1, 1)


def filterpy_ekf(f, F, h, H, Q, R, x0, P0, zs, fields=None):
    """filterpy's EKF over one trial; ``fields`` (steps + 1, 3) makes h and H time-varying."""
    n, m = len(x0), zs.shape[1]
    kf = _ModelEKF(f, F, n, m)
    kf.x, kf.P, kf.Q, kf.R = x0.reshape(n, 1).copy(), P0.copy(), Q, R
    out = np.empty((len(zs) + 1, n))
    out[0] = x0
    for k, z in enumerate(zs, start=1):
        kf.predict()
        args = () if fields is None else (fields[k],)
        kf.update(z.reshape(m, 1), lambda x, *a: H(x[:, 0], *a), lambda x, *a: h(x[:, 0], *a).reshape(m, 1),
                  args=args, hx_args=args)
        out[k] = kf.x[:, 0]
    return out


def filterpy_linear(F, H, Q, R, x0, P0, zs):
    kf = KalmanFilter(dim_x=len(x0), dim_z=zs.shape[1])
    kf.x, kf.P, kf.F, kf.H, kf.Q, kf.R = x0.copy(), P0.copy(), F, H, Q, R
    out = np.empty(zs.shape[:1] + x0.shape)
    for k, z in enumerate(zs):
        kf.predict()
        kf.update(z)
        out[k] = kf.x
    return out


# --- the floating-point work of one step ----------------------------------------------------------

#: The parts of the step, and the names the generator gives the variables of each.
PARTS = {"f(x), F(x)": ("across", "along", "f", "tphi", "x", "xp", "store"), "F P F^T + Q": ("t", "pp"),
         "S = H P H^T + R, y": ("hx", "hp", "sm", "y"), "LDL^T of S": ("u", "dd", "d", "di", "v", "l"),
         "S^-1 [H P | y]": ("z", "s"), "K, x = x- + K y, NIS": ("k", "xn", "nis", "keep"),
         "Joseph: A = I - K H, A P A^T + K R K^T": ("kh", "ia", "mm", "kr", "krk", "pn")}


def _operations(node: ast.AST) -> int:
    """+, -, * and / in an expression, not counting the index arithmetic of ``w[k + t]``."""
    if isinstance(node, ast.Subscript):
        return 0
    return isinstance(node, ast.BinOp) + sum(_operations(child) for child in ast.iter_child_nodes(node))


def flops(source: StepSource) -> dict[str, int]:
    """Floating-point operations (+, -, *, /) of a written-out predict and update, by part."""
    part_of = {prefix: name for name, prefixes in PARTS.items() for prefix in prefixes}
    counts = dict.fromkeys(PARTS, 0)
    for part in ("predict", "update"):
        for node in ast.parse(source.parts[part]).body[0].body:
            target = node.targets[0]
            label = target.id.rstrip("0123456789_") if isinstance(target, ast.Name) else "store"
            ops = _operations(node.value)
            if ops:                                           # not a load or a renaming
                counts[part_of[label]] += ops
    return counts


def bound_table(peak: float, peak_wide: float) -> None:
    sparse = flops(StepSource("attitude", 6, 6, tuple(range(6)), q_diagonal=True, r_diagonal=True, stride=68))
    dense = flops(StepSource("linear", 6, 6, (), q_diagonal=False, r_diagonal=False, pattern=("x" * 36, "x" * 36), stride=68))
    dense["f(x), F(x)"] = sparse["f(x), F(x)"]                 # the model's own arithmetic, either way
    print("\nFloating-point work of one EKF1 step (n = m = 6), counted in the written-out code")
    print(f"{'part':<42}{'structure used':>16}{'none used':>12}")
    for name in PARTS:
        print(f"{name:<42}{sparse[name]:>16}{dense[name]:>12}")
    total_s, total_d = sum(sparse.values()), sum(dense.values())
    print(f"{'total':<42}{total_s:>16}{total_d:>12}")
    for label, p in (("256-bit vectors (the kernel's)", peak), ("512-bit vectors", peak_wide)):
        print(f"at the measured peak with {label}, {p:.0f} GFLOP/s: {total_s / p:.0f} ns and {total_d / p:.0f} ns per trial-step")


# --- the benchmark ----------------------------------------------------------------------------------

def _data(trials: int):
    setup = comparison.EstimationSetup()
    data = comparison.simulate_estimation(setup, trials, np.random.default_rng(2027))
    rng = np.random.default_rng(2028)
    return setup, data, rng.normal(0.0, 50.0, size=(trials, STEPS, 3))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="interleaved rounds (default 5)")
    parser.add_argument("--trials", type=int, default=1000, help="trials of the batched filters (default 1000)")
    parser.add_argument("--compile", action="store_true", help="also time the kernels' compilation and cached load")
    parser.add_argument("--compile-only", action="store_true", help="only time the compilation and cached load")
    args = parser.parse_args()
    if args.compile_only:
        print(timing.processor())
        compile_times()
        return
    if args.runs < 1 or args.trials < 20:
        parser.error("--runs must be at least 1 and --trials at least 20")
    N = args.trials
    print(timing.processor())
    print(f"Python {sys.version.split()[0]}, NumPy {np.__version__}; {timing.load()}")
    setup, data, zs_lin = _data(N)
    p = setup.params
    z1 = np.ascontiguousarray(data.measured_states[:, 1:])
    thesis = ekf.thesis_filter(p)
    Q6, R6, x6, P6 = thesis.Q, thesis.R, thesis.x, thesis.P
    model = ekf.BiasEKFModel(p, data.reference_field_G)
    sm = setup.magnetometer_std_G
    R9 = np.diag(list(np.diag(R6)) + [sm**2] * 3)
    Q9 = np.diag([C.EKF_Q_SCALE] * 6 + [0.0] * 3)
    P9 = np.diag([C.EKF_P0_SCALE] * 6 + [sm**2] * 3)
    x9 = np.array(list(p.initial_state) + [0.0] * 3)
    z9 = np.concatenate([z1, data.magnetometer_G[:, 1:]], axis=-1)
    lin = dict(F=np.eye(3), H=np.eye(3), Q=10.0 * np.eye(3), R=2500.0 * np.eye(3))
    P3 = 9e6 * np.eye(3)

    def ours_ekf1(n=N, backend="auto"):
        return ekf.run_filter(ekf.thesis_filter(p, n_trials=n), z1[:n], backend=backend)

    def ours_bias(n=N, backend="auto"):
        kf = ekf.BatchExtendedKalmanFilter(model.f, model.F_jacobian, lambda x: model.h(x, 0),
                                           lambda x: model.H_jacobian(x, 0), Q9, R9, np.tile(x9, (n, 1)), P9)
        return ekf.run_filter(kf, z9[:n], measurement_model=model.measurement_model, backend=backend)

    def ours_linear(n=N, backend="auto"):
        return kalman.run_filter_batch(x0=np.zeros(3), P0=P3, zs=zs_lin[:n], backend=backend, **lin)

    f6, F6 = plain_attitude(p)
    f9, F9, h9, H9 = plain_bias(p)
    sel = np.eye(6)
    fp = {"EKF1": lambda t: filterpy_ekf(f6, F6, lambda x: x, lambda x: sel, Q6, R6, x6, P6, z1[t]),
          "bias EKF": lambda t: filterpy_ekf(f9, F9, h9, H9, Q9, R9, x9, P9, z9[t], data.reference_field_G),
          "linear KF": lambda t: filterpy_linear(lin["F"], lin["H"], lin["Q"], lin["R"], np.zeros(3), P3, zs_lin[t])}

    print("\nfilterpy on plain NumPy functions against ours, the same trials (largest difference / scale):")
    ours = {"EKF1": ours_ekf1(5).x, "bias EKF": ours_bias(5).x, "linear KF": ours_linear(5).x}
    for name, run in fp.items():
        gaps = [timing.relative_gap(run(t), ours[name][t]) for t in range(5)]
        print(f"  {name:<10} {max(gaps):.1e} over 5 trials of {STEPS} steps")
        assert max(gaps) < 1e-12, name

    fp_trials = {"EKF1": 10, "bias EKF": 5, "linear KF": 20}
    numpy_trials = {"EKF1": N, "bias EKF": min(N, 200), "linear KF": N}
    ours_fn = {"EKF1": ours_ekf1, "bias EKF": ours_bias, "linear KF": ours_linear}
    cases, per = {}, {}
    for name in fp:
        cases[f"{name}: filterpy"] = (lambda name=name: [fp[name](t) for t in range(fp_trials[name])])
        per[f"{name}: filterpy"] = fp_trials[name] * STEPS
        cases[f"{name}: ours, compiled kernel"] = (lambda name=name: ours_fn[name](N, "auto"))
        per[f"{name}: ours, compiled kernel"] = N * STEPS
        cases[f"{name}: ours, NumPy reference"] = (lambda name=name: ours_fn[name](numpy_trials[name], "numpy"))
        per[f"{name}: ours, NumPy reference"] = numpy_trials[name] * STEPS
    history = {"EKF1": [(N, STEPS + 1, 6)] * 2 + [(N, STEPS, 6), (N, STEPS)],
               "bias EKF": [(N, STEPS + 1, 9)] * 2 + [(N, STEPS, 9), (N, STEPS)],
               "linear KF": [(STEPS, N, 3)] * 3 + [(STEPS, N)]}
    for name, shapes in history.items():      # allocating and writing the returned history alone
        cases[f"{name}: memory the size of its history"] = (lambda shapes=shapes: [np.empty(s).fill(0.0) for s in shapes])
        per[f"{name}: memory the size of its history"] = N * STEPS
    print(f"\nInterleaved timing: {args.runs} rounds; {timing.load()}")
    times = timing.interleaved(cases, args.runs)
    print(f"{'case':<40}{'trials':>7}{'us per trial-step':>19}{'min-max/median':>16}{'filterpy / this':>17}")
    for name in fp:
        base = timing.median(times[f"{name}: filterpy"]) / per[f"{name}: filterpy"]
        for case in (f"{name}: filterpy", f"{name}: ours, compiled kernel", f"{name}: ours, NumPy reference",
                     f"{name}: memory the size of its history"):
            t = timing.median(times[case]) / per[case]
            print(f"{case:<40}{per[case] // STEPS:>7}{t * 1e6:>19.3f}{timing.spread(times[case]):>16}{base / t:>16.0f}x")
    print(timing.load())

    bound_table(timing.peak_gflops(), timing.peak_gflops(wide=True))
    if args.compile:
        compile_times()


_FIRST_RUN = """
import time
start = time.perf_counter()
import numpy as np
from magcal_lite import attitude, comparison, ekf, kalman
case = {case!r}
if case == "EKF1" or case == "EKF2":
    ekf.run_filter(ekf.thesis_filter(measured_states=(0, 1, 2, 3, 4, 5) if case == "EKF1" else (3, 4, 5), n_trials=2),
                   np.zeros((2, 3, 6 if case == "EKF1" else 3)), backend="numba")
elif case == "bias EKF":
    data = comparison.simulate_estimation(comparison.EstimationSetup(n_steps=3), 2, np.random.default_rng(0))
    comparison.augmented_ekf_bias(data)
else:
    z = np.zeros((2, 3, 3)); z[0, 1] = np.nan
    kalman.run_filter_batch(np.eye(3), np.eye(3), np.eye(3), np.eye(3), np.zeros(3), np.eye(3), z, backend="numba")
print(time.perf_counter() - start)
"""


def compile_times() -> None:
    """Seconds from a fresh interpreter to the first run: with an empty numba cache, and again."""
    print(f"\nFirst run in a fresh interpreter (imports included), a new numba cache; {timing.load()}")
    print(f"{'kernel':<34}{'compiling [s]':>14}{'from the cache [s]':>20}")
    for case in ("EKF1", "EKF2", "bias EKF", "linear, per-trial P"):
        with tempfile.TemporaryDirectory() as cache:
            env = dict(os.environ, NUMBA_CACHE_DIR=cache)
            run = [sys.executable, "-c", _FIRST_RUN.format(case=case)]
            cold = float(subprocess.run(run, env=env, capture_output=True, text=True, check=True).stdout)
            warm = float(subprocess.run(run, env=env, capture_output=True, text=True, check=True).stdout)
        print(f"{case:<34}{cold:>14.1f}{warm:>20.2f}")
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import numpy, magcal_lite.ekf, magcal_lite.comparison"], check=True)
    print(f"{'(the imports alone, no kernel)':<34}{'':>14}{time.perf_counter() - start:>20.2f}")


if __name__ == "__main__":
    main()
