"""Gather every figure of ``benchmarks/`` in one command (``make bench``).

Usage: ``python benchmarks/run.py [--runs N] [--trials N] [--skip-build] [--with-tests] [--with-compile]``. Runs, in
one process and one sitting so that the ratios compare like with like:

1. the comparison harness (``benchmarks/comparison.py``): the full Tables 5.2 + 5.3 rerun with
   ``--trials`` trials x 3 methods x 600 steps, each method's time per sample, the estimators'
   sd / CRLB, Table 5.1's time (the ratios to filterpy are ``ekf.py``'s and ``kalman.py``'s, each
   measured within its own run);
2. the other chapters' benchmark scripts (``ann.py``, ``lsq.py``, ``kalman.py``, ``ekf.py``, ``stores.py``,
   ``ukf.py``), each in a fresh interpreter, their output passed through;
3. a clean strict book build (``make book``), and with ``--with-tests`` a full ``make test``.

Results are recorded in ``benchmarks/*.md``; nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import pathlib
import statistics
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
#: The other benchmark scripts; each takes ``--runs N``.
SCRIPTS = ("ann.py", "lsq.py", "kalman.py", "ekf.py", "stores.py", "ukf.py")


def wall_times(command: list[str], runs: int) -> list[float]:
    """Wall-clock seconds of ``runs`` runs of ``command`` in the repository root."""
    out = []
    for _ in range(runs):
        start = time.perf_counter()
        subprocess.run(command, cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        out.append(time.perf_counter() - start)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="runs per measurement (default 3)")
    parser.add_argument("--trials", type=int, default=1000, help="trials per table in the comparison (default 1000)")
    parser.add_argument("--skip-build", action="store_true", help="do not time make book")
    parser.add_argument("--with-tests", action="store_true", help="also time make test")
    parser.add_argument("--with-compile", action="store_true",
                        help="also time the filter kernels' first compilation and cached load (ekf.py --compile)")
    args = parser.parse_args()
    if args.runs < 1 or args.trials < 2:
        parser.error("--runs must be at least 1 and --trials at least 2")

    sys.path.insert(0, str(ROOT / "benchmarks"))
    import comparison as cmp_bench

    print(cmp_bench.timing.processor())
    print(cmp_bench.timing.load())
    figures = cmp_bench.measure(args.runs, args.trials)
    print(f"== comparison harness: {args.trials} trials x 3 methods x 600 steps, medians of {args.runs} runs ==")
    for name, value in figures.items():
        print(f"{name:<52}{value:>12.3f}")
    goal = figures["tables 5.2 + 5.3, full rerun [s]"]
    print(f"goal for the full rerun: <= 2 s; measured {goal:.1f} s ({'met' if goal <= 2 else 'not met'})")

    for script in SCRIPTS:
        if not (ROOT / "benchmarks" / script).exists():
            continue
        print(f"\n== benchmarks/{script} ==", flush=True)
        extra = ["--runs", str(args.runs)]
        if script == "ekf.py" and args.with_compile:
            extra.append("--compile")
        subprocess.run([sys.executable, str(ROOT / "benchmarks" / script), *extra], cwd=ROOT, check=True)

    commands = {}
    if not args.skip_build:
        commands["clean book build (make book)"] = ["make", "--no-print-directory", "book"]
    if args.with_tests:
        commands["full test run (make test)"] = ["make", "--no-print-directory", "test"]
    if commands:
        print(f"\n{'command':<32}{'min [s]':>9}{'median [s]':>12}{'max [s]':>9}")
        for name, command in commands.items():
            t = wall_times(command, args.runs)
            print(f"{name:<32}{min(t):>9.1f}{statistics.median(t):>12.1f}{max(t):>9.1f}")


if __name__ == "__main__":
    main()
