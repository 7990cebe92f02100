"""Time the pieces of the neural-network chapter and print the results.

Usage: ``python benchmarks/ann.py [--runs N]`` (``--repeat N``, its old name, still works).
Results are recorded in ``benchmarks/ann.md``; nothing here asserts a time. Measures: one backward pass of the 2-5-2 network on a 360-heading
turn; training it (200 epochs, NumPy, and the torch twin); the closed-form least-squares fit of
the same affine map; one correction by each; Table 5.1's ten trials by network and by least
squares; 1000 affine fits by ``affine_lstsq`` and, for comparison, by the normal equations it
avoids; and the chapter's execution as a script (``book/ann.md`` through jupytext).
"""

from __future__ import annotations

import argparse
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable

import numpy as np

from magcal_lite import ann, ann_calibration as cal
from magcal_lite.constants import ANN_EXAMPLE

ROOT = pathlib.Path(__file__).resolve().parent.parent


def median_seconds(fn: Callable[[], object], repeat: int, number: int = 1) -> float:
    """Median over ``repeat`` runs of the mean time of ``number`` calls of ``fn``."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - start) / number)
    return statistics.median(times)


def chapter_seconds() -> float:
    """Wall time of the chapter's code cells run as one script in a fresh interpreter."""
    import jupytext

    nb = jupytext.read(ROOT / "book" / "ann.md")
    code = "import matplotlib\nmatplotlib.use('Agg')\n" + "\n".join(c.source for c in nb.cells if c.cell_type == "code")
    with tempfile.TemporaryDirectory() as tmp:
        script = pathlib.Path(tmp) / "ann_chapter.py"
        script.write_text(code, encoding="utf-8")
        start = time.perf_counter()
        subprocess.run([sys.executable, str(script)], cwd=tmp, check=True, stdout=subprocess.DEVNULL)
        return time.perf_counter() - start


def normal_equations(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The batched normal-equation solve that ``affine_lstsq`` avoids, for comparison of cost only."""
    design = np.concatenate([x, np.ones(x.shape[:-1] + (1,))], axis=-1)
    return np.linalg.solve(np.swapaxes(design, -1, -2) @ design, np.swapaxes(design, -1, -2) @ t)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    # --runs, as every benchmark names it; --repeat, its old name, is what benchmarks/ann.md records
    parser.add_argument("--runs", "--repeat", dest="runs", type=int, default=5, help="runs per measurement (default 5)")
    args = parser.parse_args()
    if args.runs < 1:
        parser.error("--runs must be at least 1")
    rng = np.random.default_rng(0)
    example = cal.TrialParameters(*(ANN_EXAMPLE[k] for k in ("bias_x", "bias_y", "scale_x", "scale_y", "declination_deg")))
    data = cal.make_heading_data(example, rng)
    sx, st = cal.MinMaxScaling.fit(data.measured), cal.MinMaxScaling.fit(data.target)
    u, v = sx.apply(data.measured), st.apply(data.target)
    net = ann.init_mlp((2, 5, 2), "linear", rng)
    trained = ann.train(net, u, v, epochs=200, learning_rate=0.05, momentum=0.9).net
    a, c = cal.affine_lstsq(data.measured, data.target)
    one = data.measured[:1]
    many_x, many_t = rng.normal(size=(1000, 360, 2)), rng.normal(size=(1000, 360, 2))
    import torch  # noqa: F401  (imported once here, so the twin's time excludes the import)

    rows = {
        "backward pass, 2-5-2, 360 samples": median_seconds(lambda: ann.backward(net, u, v), args.runs, 200),
        "train 2-5-2, 200 epochs (NumPy)": median_seconds(lambda: ann.train(net, u, v, epochs=200, learning_rate=0.05, momentum=0.9), args.runs),
        "train 2-5-2, 200 epochs (torch twin)": median_seconds(
            lambda: ann.train_torch(net, u, v, epochs=200, learning_rate=0.05, momentum=0.9), args.runs),
        "least-squares affine fit, 360 samples": median_seconds(lambda: cal.affine_lstsq(data.measured, data.target), args.runs, 200),
        "one correction, trained network": median_seconds(lambda: st.invert(ann.forward(trained, sx.apply(one))), args.runs, 2000),
        "one correction, affine map": median_seconds(lambda: cal.apply_affine(one, a, c), args.runs, 2000),
        "Table 5.1, 10 trials, network": median_seconds(lambda: cal.run_trials(cal.table_5_1_parameters(), np.random.default_rng(1)), args.runs),
        "Table 5.1, 10 trials, least squares": median_seconds(
            lambda: cal.run_trials(cal.table_5_1_parameters(), np.random.default_rng(1), method="lsq"), args.runs),
        "1000 trials, least squares (run_trials)": median_seconds(
            lambda: cal.run_trials(cal.draw_parameters(1000, np.random.default_rng(2)), np.random.default_rng(3), method="lsq"), args.runs),
        "1000 affine fits, affine_lstsq (lstsq each)": median_seconds(lambda: cal.affine_lstsq(many_x, many_t), args.runs),
        "1000 affine fits, normal equations (batched)": median_seconds(lambda: normal_equations(many_x, many_t), args.runs),
    }
    for name, seconds in rows.items():
        print(f"{name:<46} {seconds * 1e3:12.3f} ms")
    print(f"{'chapter code cells as one script (1 run)':<46} {chapter_seconds():12.1f} s")


if __name__ == "__main__":
    main()
