"""Time the comparison harness of ``magcal_lite.comparison``: the full Tables 5.2 + 5.3 rerun.

Usage: ``python benchmarks/comparison.py [--runs N] [--trials N]``. Prints:

* the full rerun of Tables 5.2 and 5.3, ``--trials`` trials x 3 methods x 600 steps each,
  wall time, each table simulated on its own, and as the command line runs the two together
  (the whole command, imports included, is timed from outside: ``comparison.md``);
* each method's time per sample (one magnetometer sample = one step of one trial), batched
  (the filters through the compiled kernels when numba is installed); the filters' ratios to
  filterpy are measured in ``benchmarks/ekf.py``, where filterpy runs the same model;
* each estimator's sd over the trials divided by the Cramér-Rao bound (attitude known);
* Table 5.1 with the ANN: time per trial.

Medians of ``--runs`` runs after one warm-up, with the processor and the load printed.
Results are recorded in ``benchmarks/comparison.md``; nothing here asserts a time.
:func:`measure` returns the figures for ``benchmarks/run.py``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import timing
from magcal_lite import ann_calibration, cli, comparison
from magcal_lite import constants as C


def _median_time(fn, runs: int) -> float:
    fn()
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def measure(runs: int = 3, trials: int = 1000) -> dict[str, float]:
    """The benchmark's figures: seconds, microseconds per sample, sd/CRLB ratios (keys say which)."""
    out: dict[str, float] = {}
    setups = {t: comparison.EstimationSetup.table(t) for t in ("5.2", "5.3")}

    def full() -> dict:
        return {t: comparison.run_estimation_table(s, trials, np.random.default_rng(0)) for t, s in setups.items()}

    out["tables 5.2 + 5.3, full rerun [s]"] = _median_time(full, runs)
    # As the command line runs them (``--table 5.2 --table 5.3``): one draw for both tables
    # (simulate_tables), Table 5.3 reusing 5.2's EKF2, and the JSON text.
    out["tables 5.2 + 5.3 as cli.compare runs them, JSON included [s]"] = _median_time(
        lambda: cli.dumps(cli.compare(trials, 0, ("5.2", "5.3")).json), runs)
    res = full()["5.2"]
    samples = trials * C.STEPS_PER_TRIAL
    for m, sec in res.seconds.items():
        out[f"{'LS, attitude known' if m == 'truth' else m} per sample [us]"] = 1e6 * sec / samples
    for m, s in res.methods.items():
        out[f"{'LS, attitude known' if m == 'truth' else m} sd / CRLB (max over axes)"] = float((s.sd / res.crlb_sd).max())

    small = comparison.simulate_estimation(setups["5.2"], min(trials, 200), np.random.default_rng(2))
    t_aug = _median_time(lambda: comparison.augmented_ekf_bias(small), max(1, runs // 2))
    out["bias in the EKF state per sample [us]"] = 1e6 * t_aug / (small.n_trials * C.STEPS_PER_TRIAL)
    t_ai = _median_time(lambda: comparison.attitude_independent_bias(small), runs)
    out["attitude-independent LS per sample [us]"] = 1e6 * t_ai / (small.n_trials * C.STEPS_PER_TRIAL)

    params = ann_calibration.table_5_1_parameters()
    t_ann = _median_time(lambda: comparison.run_ann_table(params, np.random.default_rng(3)), runs)
    out["Table 5.1, ANN, per trial [ms]"] = 1e3 * t_ann / len(params)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="timed runs per case (default 3)")
    parser.add_argument("--trials", type=int, default=1000, help="trials per table (default 1000)")
    args = parser.parse_args()
    if args.runs < 1 or args.trials < 2:
        parser.error("--runs must be at least 1 and --trials at least 2")
    print(timing.processor())
    print(timing.load())
    figures = measure(args.runs, args.trials)
    print(f"Comparison harness, {args.trials} trials x 600 steps; medians of {args.runs} runs")
    for name, value in figures.items():
        print(f"{name:<52}{value:12.3f}")
    print(timing.load())


if __name__ == "__main__":
    main()
