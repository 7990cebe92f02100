"""Measure the bias estimators of ``magcal_lite.lsq``: their spread against the Cramér-Rao bound
over many trials, and their time per call.

Usage: ``python benchmarks/lsq.py [--trials N] [--seed S] [--runs N]``. Results are recorded in
``benchmarks/lsq.md``; nothing here asserts a time. The geometry is the least-squares chapter's:
the thesis's quarter orbit (600 steps of 2.5 s from u = 1 deg, dipole field of eq. 2.1), a
nadir-pointing body with 0.02 rad random attitude wander, the thesis's bias; eq. 5.4 in gauss
with 0.05 G noise, the attitude-independent estimators in nT with 50 nT noise.
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings

import numpy as np

from magcal_lite import constants as C
from magcal_lite import field, lsq, sensors


def geometry(rng: np.random.Generator, n: int = C.STEPS_PER_TRIAL):
    u = field.argument_of_latitude_deg(C.TIME_STEP_S * np.arange(n), u0_deg=1.0)
    M = field.dipole_field(u)
    A = lsq.euler_321_dcm(*rng.normal(0.0, 0.02, size=(n, 3)).T)
    return A, M, np.einsum("kij,kj->ki", A, M)


def per_call_ms(fn, repeats: int = 7) -> float:
    """Median wall time of one call, ms (after one warm-up call)."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=2027)
    parser.add_argument("--runs", type=int, default=7,
                        help="timed calls per median (default 7; the batched calls get half as many)")
    args = parser.parse_args()
    if args.trials < 2 or args.runs < 1:
        parser.error("--trials must be at least 2 and --runs at least 1")
    batched = max(1, args.runs // 2)
    rng = np.random.default_rng(args.seed)
    A, M_G, B_G = geometry(rng)
    n = M_G.shape[0]

    sigma_G = 0.05
    meas_G = B_G + C.TRUE_BIAS_G + rng.normal(0.0, sigma_G, size=(args.trials, n, 3))
    ls = lsq.estimate_bias(meas_G, A, M_G, sigma_G).bias
    ls_ratio = ls.std(axis=0, ddof=1) / np.sqrt(np.diag(lsq.crlb_bias(sigma_G, n_samples=n)))

    sigma = 50.0
    M, B, b = M_G * 1e5, B_G * 1e5, C.TRUE_BIAS_G * 1e5
    H = np.linalg.norm(M, axis=1)
    meas = B + b + rng.normal(0.0, sigma, size=(args.trials, n, 3))
    bound = np.sqrt(np.diag(lsq.crlb_bias(sigma, field_body=B)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gn = lsq.estimate_bias_attitude_independent(meas, H, sigma)
    centred = lsq.centred_bias(meas, H, sigma)
    plain = lsq.centred_bias(meas, H, sigma, correct=False)

    print(f"{args.trials} trials, {n} samples each (seed {args.seed}); a standard deviation from this many "
          f"trials is itself uncertain by +/- {100 / np.sqrt(2 * (args.trials - 1)):.1f} % (1 sigma)")
    print(f"{'estimator':<34}{'sd/bound x':>11}{'y':>7}{'z':>7}{'pooled':>8}{'|mean err|/bound max':>22}")
    rows = [("eq. 5.4, attitude known", ls, C.TRUE_BIAS_G, np.sqrt(np.diag(lsq.crlb_bias(sigma_G, n_samples=n)))),
            ("Gauss-Newton, attitude-indep.", gn.bias, b, bound),
            ("centred, corrected", centred, b, bound),
            ("centred, plain", plain, b, bound)]
    for name, est, truth, sd in rows:
        r = est.std(axis=0, ddof=1) / sd
        e = np.abs(est.mean(axis=0) - truth) / sd
        pooled = np.sqrt(np.mean(r**2))
        print(f"{name:<34}{r[0]:>11.3f}{r[1]:>7.3f}{r[2]:>7.3f}{pooled:>8.3f}{e.max():>22.3f}")
    print(f"goals: eq. 5.4 sd/bound <= 1.02 (max {ls_ratio.max():.3f}); "
          f"Gauss-Newton <= 1.15 (max {(gn.bias.std(axis=0, ddof=1) / bound).max():.3f})")

    # Time per call: one run of 600 samples, and the batched Monte Carlo per trial.
    one_G, one = meas_G[0], meas[0]
    model = sensors.SensorModel(bias=b, scale=[1.02, 0.98, 1.01], misalignment_rad=[0.01, -0.005, 0.008],
                                noise_std=sigma)
    t = C.TIME_STEP_S * np.arange(2200)
    Mt = field.dipole_field(field.argument_of_latitude_deg(t, u0_deg=1.0), unit="nT")
    Bt = np.einsum("kij,kj->ki", lsq.euler_321_dcm(0.011 * t, 0.007 * t + 0.3, 0.005 * t), Mt)
    mt = sensors.measure(Bt, model, rng)
    Ht = np.linalg.norm(Mt, axis=1)
    timings = {
        "estimate_bias, one run of 600": per_call_ms(lambda: lsq.estimate_bias(one_G, A, M_G, sigma_G), args.runs),
        f"estimate_bias, {args.trials} runs batched (per run)":
            per_call_ms(lambda: lsq.estimate_bias(meas_G, A, M_G, sigma_G), batched) / args.trials,
        "centred_bias, one run of 600": per_call_ms(lambda: lsq.centred_bias(one, H, sigma), args.runs),
        "estimate_bias_attitude_independent, one run":
            per_call_ms(lambda: lsq.estimate_bias_attitude_independent(one, H, sigma), args.runs),
        f"estimate_bias_attitude_independent, {args.trials} batched (per run)":
            per_call_ms(lambda: lsq.estimate_bias_attitude_independent(meas, H, sigma), batched) / args.trials,
        "estimate_full_calibration, 2200 samples": per_call_ms(lambda: lsq.estimate_full_calibration(mt, Ht, sigma), args.runs),
        "fit_ellipsoid, 2200 samples": per_call_ms(lambda: lsq.fit_ellipsoid(mt), args.runs),
    }
    print(f"\n{'call':<62}{'median [ms]':>12}")
    for name, ms in timings.items():
        print(f"{name:<62}{ms:>12.3f}")


if __name__ == "__main__":
    main()
