"""The command line's plumbing: run the tables it asks for, and write their results as JSON.

Defined in the chapter "The comparison, rerun" (``book/comparison.md``); ``python -m magcal_lite
compare`` (``magcal_lite.__main__``) parses the arguments and calls :func:`compare`. The names
are importable from ``magcal_lite.comparison`` as well.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from magcal_lite import __version__, ann_calibration, attitude
from magcal_lite import constants as C
from magcal_lite._validation import as_count, check_choice
from magcal_lite.comparison import AnnTableResult, Progress, TableResult, run_ann_table, run_estimation_table
from magcal_lite.estimation import (
    _MEASURED,
    NOISE_METHODS,
    TABLE_NOISE_G,
    TABLES,
    EstimationSetup,
    simulate_tables,
    thesis_noise_estimate,
)

__all__ = ["setup_record", "to_json", "ComparisonRun", "compare", "total_work", "memory_estimate", "dumps"]


def setup_record(setup: EstimationSetup) -> dict[str, Any]:
    """Every assumption ``setup`` runs under, as a JSON-ready dict (the ``setup`` entry of the CLI's JSON)."""
    if not isinstance(setup, EstimationSetup):
        raise TypeError(f"setup must be an EstimationSetup; got {type(setup).__name__}")
    source = next((f"estimated from Table {t}'s {' and '.join(NOISE_METHODS)} trials" for t, v in TABLE_NOISE_G.items()
                   if v == setup.magnetometer_std_G), "given")
    p = setup.params
    return {
        "package_version": __version__,
        "sigma_unit": setup.sigma_unit,
        "state_sigma": attitude.thesis_measurement_std(setup.sigma_unit).tolist(),
        "magnetometer_std_G": setup.magnetometer_std_G,
        "magnetometer_std_source": source,
        "gyro_noise_deg": setup.gyro_noise_deg,
        "n_steps": setup.n_steps,
        "time_step_s": p.time_step_s,
        "wheel_momentum_nms": p.wheel_momentum_nms,
        "orbit_rate_rad_s": p.orbit_rate_rad_s,
        "inertia_kg_m2": list(p.inertia_kg_m2),
        "u0_deg": setup.u0_deg,
        "true_bias_G": list(setup.true_bias_G),
        "reference_field": "tilted dipole, eq. 2.1",
        "wheel": p.wheel,
        "dcm_form": p.dcm_form,
        "gravity_gradient": p.gravity_gradient,
        "torque_nm": list(p.torque_nm),
        "initial_state": list(p.initial_state),
        "ekf": {"P0": C.EKF_P0_SCALE, "Q": C.EKF_Q_SCALE, "R_sigma": "state_sigma of the measured states",
                "measured_states": {m: list(idx) for m, idx in _MEASURED.items()}},
        "common_random_numbers": True,
    }


def _list(a: ArrayLike) -> list:
    return np.asarray(a, dtype=float).tolist()


def to_json(seed: int, trials: int, *, table_5_1: AnnTableResult | None = None,
            table_5_1_random: AnnTableResult | None = None, table_5_2: TableResult | None = None,
            table_5_3: TableResult | None = None) -> dict:
    """The results as a JSON-ready dict in the shape the command line writes.

    Keys: ``package_version`` (of magcal_lite), ``seed``, ``trials``; ``table_5_1`` and ``table_5_1_random`` ({"mean_deg", "rms_deg",
    "per_trial": [{"mean_deg", "rms_deg"}, ...], "seconds"}); ``table_5_2`` and ``table_5_3``
    ({method: {"mean": [3], "sd": [3], "se": [3], "per_trial": [[3], ...]}} for the three
    methods, plus "attitude known", "seconds", "setup" (every assumption of the run,
    :func:`setup_record`), "crlb_sd" and "crlb_measured_sd" (G, attitude known and measured));
    ``true_bias`` (G) and ``noise_estimates`` (sigma_m per table with its interval, G) whenever
    Table 5.2 or 5.3 ran. Tables not run are left out.
    """
    as_count(trials, "trials")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be an integer; got {type(seed).__name__}")
    out: dict[str, Any] = {"package_version": __version__, "seed": int(seed), "trials": int(trials)}
    for key, res in (("table_5_1", table_5_1), ("table_5_1_random", table_5_1_random)):
        if res is None:
            continue
        if not isinstance(res, AnnTableResult):
            raise TypeError(f"{key} must be an AnnTableResult; got {type(res).__name__}")
        out[key] = {"mean_deg": res.mean_deg, "rms_deg": res.rms_deg, "seconds": res.seconds,
                    "per_trial": [{"mean_deg": float(m), "rms_deg": float(r)}
                                  for m, r in zip(res.per_trial_mean_deg, res.per_trial_rms_deg)]}
    for key, res in (("table_5_2", table_5_2), ("table_5_3", table_5_3)):
        if res is None:
            continue
        if not isinstance(res, TableResult):
            raise TypeError(f"{key} must be a TableResult; got {type(res).__name__}")
        out["true_bias"] = list(res.setup.true_bias_G)
        out["noise_estimates"] = {f"table_{t.replace('.', '_')}": {"sigma_G": e.sigma_G, "interval_G": list(e.interval_G),
                                                                 "level": e.level, "dof": e.dof, "rows": list(e.methods)}
                                  for t, e in ((t, thesis_noise_estimate(t)) for t in ("5.2", "5.3"))}
        block: dict[str, Any] = {"setup": setup_record(res.setup), "crlb_sd": _list(res.crlb_sd),
                                 "crlb_measured_sd": _list(res.crlb_measured_sd)}
        for m, s in res.methods.items():
            block["attitude known" if m == "truth" else m] = {"mean": _list(s.mean), "sd": _list(s.sd), "se": _list(s.se),
                                                             "per_trial": _list(s.per_trial)}
        block["seconds"] = {("attitude known" if m == "truth" else m): float(v) for m, v in res.seconds.items()}
        out[key] = block
    return out


@dataclass(frozen=True)
class ComparisonRun:
    """What :func:`compare` ran: the results of each table (None if not run) and the JSON dict."""

    table_5_1: AnnTableResult | None
    table_5_1_random: AnnTableResult | None
    table_5_2: TableResult | None
    table_5_3: TableResult | None
    json: dict


def compare(trials: int, seed: int, table: str | Sequence[str] = "all", *,
            progress: Progress | None = None, chunk: int = 100) -> ComparisonRun:
    """Run the tables the command line asks for, from one seed.

    ``table``: ``"5.1"``, ``"5.2"``, ``"5.3"``, ``"all"`` or a sequence of them,
    such as ``("5.2", "5.3")``. Each table draws from its own generator,
    ``numpy.random.default_rng([seed, k])``: k = 1 (5.1), 2 (5.1 random) and 3
    (5.2 and 5.3: the same draws for both, ``simulate_tables``, so that their
    trials share the state noise and the magnetometer's standard normals; Table 5.3
    then reuses Table 5.2's EKF2, whose rate measurements are the same). A table's
    numbers do not depend on which other tables ran with it.
    """
    n = as_count(trials, "trials", minimum=2)
    wanted = _tables(table)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer; got {seed!r}")
    t51 = t51r = None
    if "5.1" in wanted:
        rows = ann_calibration.table_5_1_parameters()
        rng = np.random.default_rng([seed, 1])
        t51 = run_ann_table(rows, rng, progress=progress)
        rng = np.random.default_rng([seed, 2])
        drawn = ann_calibration.draw_parameters(n, rng)
        t51r = run_ann_table(drawn, rng, progress=progress)
    names = [t for t in ("5.2", "5.3") if t in wanted]
    setups = [EstimationSetup.table(t) for t in names]
    rng = np.random.default_rng([seed, 3])
    data = simulate_tables(setups, n, rng) if names else []      # one draw for both
    done: dict[str, TableResult] = {}
    for name, setup, sim in zip(names, setups, data):
        done[name] = run_estimation_table(setup, n, None, chunk=chunk, data=sim,
                                          progress=progress, reuse=done.get("5.2"))
    t52, t53 = done.get("5.2"), done.get("5.3")
    result = to_json(seed, n, table_5_1=t51, table_5_1_random=t51r, table_5_2=t52,
                     table_5_3=t53)
    return ComparisonRun(t51, t51r, t52, t53, result)


def _tables(table: str | Sequence[str]) -> frozenset[str]:
    """The tables that ``table`` names ("all", one table, or a sequence of them)."""
    names = (table,) if isinstance(table, str) else tuple(table)
    if not names:
        raise ValueError("table must name at least one table")
    for name in names:
        check_choice(name, "table", TABLES + ("all",))
    return frozenset(TABLES if "all" in names else names)


def total_work(trials: int, table: str | Sequence[str]) -> int:
    """How many progress units :func:`compare` reports for ``trials`` and ``table``."""
    n = as_count(trials, "trials", minimum=2)
    wanted = _tables(table)
    work = 0
    if "5.1" in wanted:
        work += C.TRIALS_PER_TABLE + n
    work += n * len(wanted & {"5.2", "5.3"})
    return work


#: What a run holds per trial at its peak, bytes, measured with tracemalloc on 600-step runs: the
#: simulated states and their measurements, the readings and the direction cosine matrices of every
#: trial at once (Tables 5.2-5.3; the filters run in blocks of ``chunk`` trials), and what Table
#: 5.1's fresh draws keep. Beside them, the interpreter and its libraries (about 100 MB resident).
_BYTES_PER_TRIAL = {"estimation": 270_000, "ann": 35_000}
_BASE_BYTES = 120_000_000


def memory_estimate(trials: int, table: str | Sequence[str] = "all") -> int:
    """The memory :func:`compare` needs at its peak for ``trials`` trials of ``table``, bytes (about).

    Linear in the trials: the simulation of Tables 5.2-5.3 draws every trial at once, about
    270 kB each for 600 steps, so that a run's random numbers do not depend on how it is
    blocked; the command line refuses a run that does not fit before it starts.
    """
    n = as_count(trials, "trials", minimum=0)
    kind = "ann" if _tables(table) == {"5.1"} else "estimation"
    return _BASE_BYTES + _BYTES_PER_TRIAL[kind] * n


def dumps(result: Mapping[str, Any]) -> str:
    """The JSON text of :func:`to_json`'s dict."""
    return json.dumps(result, indent=1)
