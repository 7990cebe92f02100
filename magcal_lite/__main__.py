"""The command line: ``python -m magcal_lite compare [--trials N] [--seed S] [--table T] [--json PATH] [--out DIR]``.

Defined in the chapter "The comparison, rerun" (``book/comparison.md``). It reruns the thesis's
Tables 5.1-5.3 (:func:`magcal_lite.cli.compare`), prints them beside the thesis's numbers,
writes the results as JSON and the figures as PNG files, each titled with its table. Bad arguments
exit with status 2 and one line that says why, before anything is computed: an output path that
cannot be written, and a number of trials whose memory the machine does not have, included.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import tempfile
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from magcal_lite import cli, comparison

#: The tables (``comparison.TABLES``), here so that a usage error costs no import of the harness.
TABLES = ("5.1", "5.2", "5.3")
MIN_TRIALS = 2


def _integer(text: str) -> int:
    """An integer, also written as an integral float such as ``1e8``."""
    try:
        return int(text)
    except ValueError:
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        if not value.is_integer():
            raise argparse.ArgumentTypeError(f"expected an integer; got {text!r}") from None
        return int(value)


def _seed(text: str) -> int:
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0; got {value}")
    return value


def _trials(text: str) -> int:
    value = _integer(text)
    if value < MIN_TRIALS:
        raise argparse.ArgumentTypeError(f"must be at least {MIN_TRIALS}, the fewest trials that give a standard "
                                         f"deviation; got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m magcal_lite``."""
    parser = argparse.ArgumentParser(prog="python -m magcal_lite", description="Magnetometer calibration: the thesis's experiments.")
    sub = parser.add_subparsers(dest="command", required=True)
    cmp = sub.add_parser("compare", help="rerun Tables 5.1-5.3 and print them beside the thesis's numbers")
    cmp.add_argument("--trials", type=_trials, default=10, help="trials per table (default 10, the thesis's; at least 2)")
    cmp.add_argument("--seed", type=_seed, default=0, help="seed of the random numbers (default 0)")
    cmp.add_argument("--table", choices=list(TABLES) + ["all"], action="append",
                     help="which table (default all); give it again for more than one, as --table 5.2 --table 5.3, "
                          "which runs both in one process")
    cmp.add_argument("--json", type=pathlib.Path, metavar="PATH", help="write the results as JSON here (its folder must exist)")
    cmp.add_argument("--out", type=pathlib.Path, metavar="DIR", help="write the figures (PNG) into this folder")
    cmp.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def _writable_folder(folder: pathlib.Path) -> bool:
    """Whether a file can be created in ``folder`` (tried, since permissions alone do not tell, e.g. as root)."""
    try:
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False


def check_outputs(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Refuse, as a usage error (exit 2), every output path that the run could not write, before it runs."""
    if args.json is not None:
        path = args.json
        folder = path.parent
        if path.is_dir():
            parser.error(f"--json must name a file; {path} is a folder (try {path / 'results.json'})")
        if not folder.is_dir():
            what = "is a file" if folder.exists() else "does not exist"
            parser.error(f"--json {path}: its folder {folder} {what}; create the folder first")
        if not _writable_folder(folder) or (path.exists() and not os.access(path, os.W_OK)):
            parser.error(f"--json {path}: cannot write in {folder}")
    if args.out is not None:
        out = args.out
        if out.exists() and not out.is_dir():
            parser.error(f"--out must be a folder; {out} is a file")
        existing = next(p for p in (out, *out.parents) if p.exists()) if not out.exists() else out
        if not existing.is_dir():
            parser.error(f"--out {out}: {existing} is a file, so the folder cannot be made")
        if not _writable_folder(existing):
            parser.error(f"--out {out}: cannot write in {existing}")


def _available_memory_bytes() -> int | None:
    """MemAvailable from /proc/meminfo (Linux), else the physical memory; None if neither is known."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def _bytes(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if n < 1000 or unit == "PB":
            return f"{n:.3g} {unit}"
        n /= 1000
    raise AssertionError("unreachable")


def check_memory(parser: argparse.ArgumentParser, args: argparse.Namespace, available: int | None) -> None:
    """Refuse a run whose estimated memory (:func:`magcal_lite.cli.memory_estimate`) exceeds ``available``."""
    from magcal_lite import cli

    tables = args.table or ["all"]
    need = cli.memory_estimate(args.trials, tables)
    if available is None or need <= available:
        return
    base = cli.memory_estimate(0, tables)
    per_trial = cli.memory_estimate(1, tables) - base
    parser.error(f"--trials {args.trials} needs about {_bytes(need)} of memory ({_bytes(per_trial)} per trial), more "
                 f"than the {_bytes(available)} available: at most about {max((available - base) // per_trial, 0)} "
                 "trials fit")


def _print_ann(name: str, res: comparison.AnnTableResult, thesis: tuple[float, float] | None) -> None:
    print(f"\n{name}: ANN heading calibration, {len(res.per_trial_mean_deg)} trials ({res.seconds:.2f} s)")
    print(f"{'':24}{'mean error [deg]':>18}{'RMS error [deg]':>17}")
    print(f"{'this run':24}{res.mean_deg:>18.5f}{res.rms_deg:>17.5f}")
    if thesis is not None:
        print(f"{'thesis':24}{thesis[0]:>18.5f}{thesis[1]:>17.5f}")


def _print_estimation(name: str, res: comparison.TableResult, printed: dict) -> None:
    from magcal_lite import cli, comparison

    setup = cli.setup_record(res.setup)
    print(f"\nTable {name}: bias estimates, {res.n_trials} trials x {res.setup.n_steps} steps, "
          f"sigma read in {res.setup.sigma_unit}, gyro error {res.setup.gyro_noise_deg} deg")
    noise = comparison.thesis_noise_estimate(name)
    print(f"sigma_m = {res.setup.magnetometer_std_G:.4f} G ({setup['magnetometer_std_source']}; Table {name}'s "
          f"estimate {noise.sigma_G:.4f} G, {100 * noise.level:.0f} % interval "
          f"{noise.interval_G[0]:.4f}-{noise.interval_G[1]:.4f} G)")
    print(f"true bias {np.round(res.setup.true_bias_G, 5)} G; Cramer-Rao sd {res.crlb_sd[0]:.5f} G per axis "
          f"(attitude known), {np.round(res.crlb_measured_sd, 5)} G (attitude measured)")
    pooled = _pooled_thesis_sd(printed)
    print(f"{'method':>16}{'axis':>5}{'mean [G]':>11}{'sd [G]':>10}{'se [G]':>10}{'thesis mean':>13}{'thesis sd':>11}"
          f"{'sd / pooled':>13}")
    for m, s in res.methods.items():
        label = "attitude known" if m == "truth" else m
        for i, c in enumerate(("bx", "by", "bz")):
            row = printed.get(m, {}).get(c)
            tm = f"{row['mean']:>13.5f}" if row else f"{'':>13}"
            ts = f"{np.std(row['per_trial'], ddof=1):>11.5f}" if row else f"{'':>11}"
            print(f"{label:>16}{c:>5}{s.mean[i]:>11.5f}{s.sd[i]:>10.5f}{s.se[i]:>10.5f}{tm}{ts}{s.sd[i] / pooled:>13.2f}")
    print(f"the thesis's pooled sd over its nine rows: {pooled:.5f} G")
    print("time per method [s]: " + ", ".join(f"{('attitude known' if m == 'truth' else m)} {t:.2f}" for m, t in res.seconds.items()))


def _pooled_thesis_sd(printed: dict) -> float:
    """The sd of the thesis's per-trial estimates pooled over its methods and axes, each row about its mean, G."""
    from magcal_lite import significance

    rows = [row["per_trial"] for by_axis in printed.values() for row in by_axis.values()]
    return significance.pooled_sd(rows).sd


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (argparse exits with 2 on a usage error).

    Every usage error, the output paths and the memory a run needs included, is found before
    anything is computed.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    args.table = ["all"] if args.table is None else args.table
    check_outputs(parser, args)
    check_memory(parser, args, _available_memory_bytes())
    from magcal_lite import cli
    from magcal_lite.constants import thesis_tables

    total = cli.total_work(args.trials, args.table)
    bar = None
    if not args.quiet and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=total, unit="trial", file=sys.stderr, desc="compare")
    try:
        run = cli.compare(args.trials, args.seed, args.table, progress=bar.update if bar is not None else None)
    finally:
        if bar is not None:
            bar.close()
    printed = thesis_tables()
    if run.table_5_1 is not None:
        _print_ann("Table 5.1", run.table_5_1, (printed["table_5_1"]["mean_error_deg"], printed["table_5_1"]["rms_error_deg"]))
        _print_ann("Table 5.1, fresh random draws", run.table_5_1_random, None)
    for name, res in (("5.2", run.table_5_2), ("5.3", run.table_5_3)):
        if res is not None:
            _print_estimation(name, res, _printed_rows(printed[f"table_5_{name[-1]}"]))
    if args.json is not None:
        args.json.write_text(cli.dumps(run.json), encoding="utf-8")
        print(f"\nwrote {args.json}")
    if args.out is not None:
        for path in _write_figures(run, args.out):
            print(f"wrote {path}")
    return 0


def _printed_rows(table: dict) -> dict:
    """The thesis's rows as {method: {component: {"mean", "per_trial"}}}."""
    out: dict = {}
    for method, rows in table.items():
        if isinstance(rows, dict):
            out[method] = {c: rows[c] for c in ("bx", "by", "bz") if isinstance(rows.get(c), dict)}
    return out


def figure_title(name: str, res: comparison.TableResult) -> str:
    """The title of a table's figure: which table, its trials, its noise and gyro error."""
    gyro = f", gyro error {res.setup.gyro_noise_deg:g} deg" if res.setup.gyro_noise_deg else ", no gyro error"
    return (f"Table {name} rerun: bias error per method, {res.n_trials} trials, "
            f"sigma_m = {res.setup.magnetometer_std_G:.4f} G{gyro}")


def _write_figures(run: cli.ComparisonRun, out: pathlib.Path) -> list[pathlib.Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from magcal_lite import __version__
    from magcal_lite.plotting import comparison as plots

    out.mkdir(parents=True, exist_ok=True)
    figures = []
    for name, res in (("5.2", run.table_5_2), ("5.3", run.table_5_3)):
        if res is not None:
            title = figure_title(name, res)
            figures.append((f"table_{name.replace('.', '_')}", title,
                            plots.plot_bias_summary(res.methods, res.setup.true_bias_G, res.crlb_sd, title=title)))
    if run.table_5_1 is not None:
        title = (f"Table 5.1 rerun: RMS heading error after the ANN, the thesis's 10 rows and "
                 f"{len(run.table_5_1_random.per_trial_rms_deg)} fresh draws")
        figures.append(("table_5_1", title, plots.plot_heading_errors(
            {"Table 5.1 rows": run.table_5_1.per_trial_rms_deg, "fresh draws": run.table_5_1_random.per_trial_rms_deg},
            title=title)))
    paths = []
    for stem, title, fig in figures:
        path = out / f"{stem}.png"
        fig.savefig(path, dpi=100, metadata={"Title": title, "Software": f"magcal_lite {__version__}"})
        plt.close(fig)
        paths.append(path)
    return paths


if __name__ == "__main__":
    sys.exit(main())
