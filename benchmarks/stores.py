"""The EKF history's write pattern alone: plain stores against the kernel's non-temporal ones.

Usage: ``python benchmarks/stores.py [--runs N]``. Recorded in ``benchmarks/ekf.md``; nothing here
asserts a time. EKF1's driver writes, per step of a chunk of 64 trials, 19 rows of 64 numbers
(x, diag P, y: six each; NIS) into histories laid out (steps, slot, trials) for 1000 trials and
600 steps. Two loops write that pattern from a small buffer: with plain stores, which first read
each line of the history from memory (it is far larger than the caches), and with the kernel's
``_kernels_numba._stream`` (four values per aligned non-temporal store, past the caches). A third
writes the same amount in one sequential pass of plain stores. Times are per trial-step, medians
of interleaved rounds in this one run.
"""

from __future__ import annotations

import argparse

import numpy as np
from numba import njit

import timing
from magcal_lite._kernels import _histories
from magcal_lite._kernels_numba import CHUNK, LANES, _stream

TRIALS, STEPS, N_SLOT, ROWS = 1000, 600, 6, 1000         # ROWS: a multiple of 8, as the kernel's


@njit(inline="always")
def _plain_store(out, at, src, start):
    for j in range(LANES):
        out[at + j] = src[start + j]


@njit(inline="always")
def _streamed_store(out, at, src, start):
    _stream(out, at, src, start)


@njit(boundscheck=False)
def _pattern(store, src, xs, pd, ys, nis):
    """The driver's writes of one run, LANES values per ``store``."""
    for t0 in range(0, TRIALS, CHUNK):
        nc = min(CHUNK, TRIALS - t0)
        for k in range(STEPS):
            for i in range(N_SLOT):
                row = (k * N_SLOT + i) * ROWS + t0
                for out in (xs, pd, ys):
                    for t in range(0, nc, LANES):
                        store(out, row + t, src, i * CHUNK + t)
            for t in range(0, nc, LANES):
                store(nis, k * ROWS + t0 + t, src, t)


def plain(src, *histories):
    _pattern(_plain_store, src, *histories)


def streamed(src, *histories):
    _pattern(_streamed_store, src, *histories)


@njit(boundscheck=False)
def sequential(src, xs, pd, ys, nis):
    for out in (xs, pd, ys, nis):
        for j in range(0, out.size, CHUNK):
            for t in range(CHUNK):
                out[j + t] = src[t]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7, help="interleaved rounds (default 7)")
    args = parser.parse_args()
    print(timing.processor())
    src = np.random.default_rng(0).random(N_SLOT * CHUNK)
    # The kernel's own allocation: views of one block, each starting on a cache line.
    shapes = dict(xs=(STEPS * N_SLOT * ROWS,), pd=(STEPS * N_SLOT * ROWS,), ys=(STEPS * N_SLOT * ROWS,), nis=(STEPS * ROWS,))
    histories = list(_histories(shapes).values())
    cases = {f.__name__: (lambda f=f: f(src, *histories)) for f in (plain, streamed, sequential)}
    for run in cases.values():                                 # compile, and map the memory
        run()
    plain(src, *histories)
    reference = [h.copy() for h in histories]
    streamed(src, *histories)
    assert all(np.array_equal(a, b) for a, b in zip(reference, histories)), "the two stores differ"
    print(f"{args.runs} rounds; {timing.load()}")
    times = timing.interleaved(cases, args.runs)
    for name, values in times.items():
        print(f"{name:<12}{timing.median(values) / (TRIALS * STEPS) * 1e9:8.1f} ns per trial-step "
              f"(19 numbers){timing.spread(values):>14}")
    print(timing.load())


if __name__ == "__main__":
    main()
