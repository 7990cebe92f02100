"""The command line, ``python -m magcal_lite compare ...``.

Two tests run it as a reader would, in a subprocess of its own (the full command, and its
numbers against the harness run in this process); one runs the usage errors in a fresh
interpreter, to see what they import. The others call its ``main`` here, with what it prints
captured, which is what the subprocess prints, without starting an interpreter per call.
"""

from __future__ import annotations

import contextlib
import io
import json
import subprocess
import sys
from dataclasses import dataclass

import numpy as np
import pytest

from magcal_lite.__main__ import main


def run_subprocess(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "magcal_lite", *args], capture_output=True, text=True, timeout=300)


@dataclass
class Ran:
    returncode: int
    stdout: str
    stderr: str


def run(*args: str) -> Ran:
    """``main(args)`` in this process: its exit status (argparse's included) and what it printed."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as exc:
            code = exc.code
    return Ran(code, out.getvalue(), err.getvalue())


def test_compare_writes_json_and_figures(tmp_path):
    out = tmp_path / "figs"
    path = tmp_path / "r.json"
    p = run_subprocess("compare", "--trials", "3", "--seed", "4", "--table", "5.2", "--json", str(path), "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "Table 5.2" in p.stdout and "thesis mean" in p.stdout
    assert "compare:" not in p.stderr                     # no progress bar when stderr is not a terminal
    r = json.loads(path.read_text())
    assert r["seed"] == 4 and r["trials"] == 3
    np.testing.assert_allclose(r["true_bias"], [0.0227, 0.0065, 0.0016])
    setup = r["table_5_2"]["setup"]
    assert setup["sigma_unit"] == "deg" and "Table 5.2" in setup["magnetometer_std_source"]
    for key in ("magnetometer_std_G", "gyro_noise_deg", "package_version", "wheel", "dcm_form", "n_steps"):
        assert key in setup
    np.testing.assert_allclose(r["table_5_2"]["crlb_sd"], [setup["magnetometer_std_G"] / np.sqrt(600)] * 3)
    assert r["noise_estimates"]["table_5_2"]["sigma_G"] == setup["magnetometer_std_G"]
    assert "sigma_m = " in p.stdout and "pooled sd" in p.stdout
    for m in ("GYRO+LS", "EKF1+LS", "EKF2+LS"):
        assert np.shape(r["table_5_2"][m]["mean"]) == (3,) and np.shape(r["table_5_2"][m]["sd"]) == (3,)
        assert np.shape(r["table_5_2"][m]["per_trial"]) == (3, 3)
    assert "table_5_3" not in r
    assert (out / "table_5_2.png").stat().st_size > 1000


def test_same_seed_same_numbers(tmp_path):
    paths = [tmp_path / "a.json", tmp_path / "b.json"]
    for path in paths:
        assert run("compare", "--trials", "2", "--seed", "1", "--table", "5.3", "--json", str(path), "--quiet").returncode == 0
    a, b = (json.loads(p.read_text()) for p in paths)
    assert a["table_5_3"]["GYRO+LS"]["per_trial"] == b["table_5_3"]["GYRO+LS"]["per_trial"]


def test_table_5_1(tmp_path):
    path = tmp_path / "r.json"
    p = run("compare", "--trials", "2", "--table", "5.1", "--json", str(path), "--out", str(tmp_path))
    assert p.returncode == 0, p.stderr
    r = json.loads(path.read_text())
    assert len(r["table_5_1"]["per_trial"]) == 10 and len(r["table_5_1_random"]["per_trial"]) == 2
    assert set(r["table_5_1"]["per_trial"][0]) == {"mean_deg", "rms_deg"}
    assert 0 < r["table_5_1"]["rms_deg"] < 10
    assert "true_bias" not in r
    assert (tmp_path / "table_5_1.png").exists()


@pytest.mark.parametrize("args, message", [
    (("compare", "--trials", "-3"), "must be at least 2"),
    (("compare", "--trials", "1"), "at least 2"),
    (("compare", "--trials", "1.5"), "expected an integer"),
    (("compare", "--trials", "x"), "expected an integer"),
    (("compare", "--table", "5.4"), "invalid choice"),
    (("compare", "--seed", "-1"), "must be >= 0"),
    (("frobnicate",), "invalid choice"),
    ((), "required"),
])
def test_bad_arguments_exit_2(args, message):
    p = run(*args)
    assert p.returncode == 2 and message in p.stderr and "usage:" in p.stderr


def test_out_must_be_a_folder(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    p = run("compare", "--trials", "2", "--table", "5.2", "--out", str(f))
    assert p.returncode == 2 and "folder" in p.stderr


# Each usage error of a list, in one fresh interpreter: its exit status, what it wrote to stderr,
# and whether the harness or scipy had been imported by the time it ended.
USAGE_ERRORS = """
import contextlib, io, json, sys
from magcal_lite.__main__ import main
results = []
for args in json.loads(sys.argv[1]):
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        try:
            code = main(args)
        except SystemExit as exc:
            code = exc.code
    results.append([code, err.getvalue(), "magcal_lite.comparison" in sys.modules, "scipy" in sys.modules])
print(json.dumps(results))
"""


def _usage_errors_in_a_fresh_interpreter(cases: list[list[str]], tmp_path) -> list[list]:
    p = subprocess.run([sys.executable, "-c", USAGE_ERRORS, json.dumps(cases)], capture_output=True, text=True,
                       cwd=tmp_path, timeout=300)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout.strip().splitlines()[-1])


def _bad_paths(tmp_path):
    (tmp_path / "a_file").write_text("x")
    (tmp_path / "a_folder").mkdir()
    return [
        (("--json", str(tmp_path / "missing" / "r.json")), "does not exist"),
        (("--json", str(tmp_path / "a_file" / "r.json")), "is a file"),
        (("--json", str(tmp_path / "a_folder")), "must name a file"),
        (("--json", "/proc/r.json"), "cannot write in /proc"),
        (("--out", str(tmp_path / "a_file")), "must be a folder"),
        (("--out", str(tmp_path / "a_file" / "figs")), "is a file, so the folder cannot be made"),
        (("--out", "/proc/figs"), "cannot write in /proc"),
    ]


def test_every_output_path_is_refused_before_anything_runs(tmp_path):
    """A usage error: exit 2 with one line naming the path, before the harness (or scipy) is imported."""
    cases = _bad_paths(tmp_path)
    args = [["compare", "--trials", "2", "--table", "5.2", *extra] for extra, _ in cases]
    results = _usage_errors_in_a_fresh_interpreter(args, tmp_path)
    for (extra, message), (code, stderr, harness, scipy) in zip(cases, results, strict=True):
        assert code == 2 and not harness and not scipy, (extra, code, harness, scipy, stderr)
        errors = [line for line in stderr.splitlines() if "error:" in line]
        assert len(errors) == 1 and message in errors[0] and "Traceback" not in stderr, (extra, stderr)
    # a writable path in an existing folder is accepted, and nothing is left behind by the probe
    (tmp_path / "ok").mkdir()
    p = run("compare", "--trials", "2", "--table", "5.2", "--json", str(tmp_path / "ok" / "r.json"), "--quiet")
    assert p.returncode == 0 and [f.name for f in (tmp_path / "ok").iterdir()] == ["r.json"]


def test_too_many_trials_are_refused_with_the_memory_they_need():
    p = run("compare", "--trials", "1e8")
    line = [x for x in p.stderr.splitlines() if "error:" in x][0]
    assert p.returncode == 2 and "--trials 100000000 needs about 27 TB of memory (270 kB per trial)" in line
    assert "available: at most about" in line


def test_the_memory_check_uses_the_estimate():
    import argparse

    from magcal_lite import __main__ as cli
    from magcal_lite import comparison

    parser = cli.build_parser()
    args = parser.parse_args(["compare", "--trials", "1000", "--table", "5.3"])
    need = comparison.memory_estimate(1000, "5.3")
    cli.check_memory(parser, args, need)                    # just fits: runs
    cli.check_memory(parser, args, None)                    # unknown memory: runs
    with pytest.raises(SystemExit) as exc:
        cli.check_memory(parser, args, need - 1)
    assert exc.value.code == 2
    fit = (need - 1 - comparison.memory_estimate(0, "5.3")) // (comparison.memory_estimate(1, "5.3")
                                                             - comparison.memory_estimate(0, "5.3"))
    assert fit == 999
    assert isinstance(parser, argparse.ArgumentParser) and cli.TABLES == comparison.TABLES


def test_figures_show_their_own_table_titled(tmp_path):
    from PIL import Image

    p = run("compare", "--trials", "2", "--table", "all", "--out", str(tmp_path), "--quiet")
    assert p.returncode == 0, p.stderr
    titles = {name: Image.open(tmp_path / f"{name}.png").text["Title"] for name in ("table_5_1", "table_5_2", "table_5_3")}
    assert titles["table_5_2"].startswith("Table 5.2 rerun") and "no gyro error" in titles["table_5_2"]
    assert titles["table_5_3"].startswith("Table 5.3 rerun") and "gyro error 0.0289 deg" in titles["table_5_3"]
    assert titles["table_5_1"].startswith("Table 5.1 rerun") and "2 fresh draws" in titles["table_5_1"]
    for name in ("5.2", "5.3"):
        assert f"sigma_m = {comparison_noise(name):.4f} G" in titles[f"table_{name.replace('.', '_')}"]
    images = [(tmp_path / f"table_5_{k}.png").read_bytes() for k in (2, 3)]
    assert images[0] != images[1]


def comparison_noise(name):
    from magcal_lite import comparison

    return comparison.TABLE_NOISE_G[name]


def test_json_and_printout_hold_the_right_numbers(tmp_path):
    """The JSON equals the harness run in-process from the same seed; its summaries follow from its
    per-trial values; the printout shows the same numbers, and the package version."""
    from magcal_lite import __version__, comparison

    path = tmp_path / "r.json"
    p = run_subprocess("compare", "--trials", "3", "--seed", "7", "--table", "5.3", "--json", str(path), "--quiet")
    assert p.returncode == 0, p.stderr
    r = json.loads(path.read_text())
    assert r["package_version"] == __version__ == r["table_5_3"]["setup"]["package_version"]
    expected = json.loads(comparison.dumps(comparison.compare(3, 7, "5.3").json))
    for d in (r, expected):
        d["table_5_3"].pop("seconds")                       # wall-clock times: the only thing that may differ
    assert r == expected
    block = r["table_5_3"]
    for m in ("GYRO+LS", "EKF1+LS", "EKF2+LS", "attitude known"):
        per = np.array(block[m]["per_trial"])
        np.testing.assert_allclose(block[m]["mean"], per.mean(0), rtol=1e-12)
        np.testing.assert_allclose(block[m]["sd"], per.std(0, ddof=1), rtol=1e-12)
        np.testing.assert_allclose(block[m]["se"], per.std(0, ddof=1) / np.sqrt(3), rtol=1e-12)
    rows = {tuple(line.split()[:2]): line.split()[2:] for line in p.stdout.splitlines()
            if line.split()[:1] in (["GYRO+LS"], ["EKF1+LS"], ["EKF2+LS"], ["known"])}
    for m in ("GYRO+LS", "EKF1+LS", "EKF2+LS"):
        for i, c in enumerate(("bx", "by", "bz")):
            mean, sd, se = (float(v) for v in rows[(m, c)][:3])
            assert mean == pytest.approx(block[m]["mean"][i], abs=6e-6) and sd == pytest.approx(block[m]["sd"][i], abs=6e-6)
            assert se == pytest.approx(block[m]["se"][i], abs=6e-6)


def test_two_tables_in_one_process_give_each_table_s_own_numbers(tmp_path):
    """--table 5.2 --table 5.3 runs both in one process (Table 5.3 reusing 5.2's EKF2) and writes
    the numbers that each table's own run writes."""
    paths = {name: tmp_path / f"{name}.json" for name in ("5.2", "5.3", "both")}
    for name, tables in (("5.2", ["5.2"]), ("5.3", ["5.3"]), ("both", ["5.2", "5.3"])):
        args = [a for t in tables for a in ("--table", t)]
        p = run("compare", "--trials", "3", "--seed", "2", *args, "--json", str(paths[name]), "--quiet")
        assert p.returncode == 0, p.stderr
    runs = {name: json.loads(path.read_text()) for name, path in paths.items()}
    for r in runs.values():
        for key in ("table_5_2", "table_5_3"):
            if key in r:
                r[key].pop("seconds")
    both = runs["both"]
    assert both["table_5_2"] == runs["5.2"]["table_5_2"] and both["table_5_3"] == runs["5.3"]["table_5_3"]
    assert both["noise_estimates"] == runs["5.2"]["noise_estimates"] and "table_5_1" not in both
    from magcal_lite import cli

    assert cli.total_work(3, ["5.2", "5.3"]) == 6 and cli.total_work(3, "all") > 6
    with pytest.raises(ValueError, match="table"):
        cli.compare(3, 2, ["5.2", "5.4"])


def _drawn_trials(setup, n_trials, rng, truth=None):
    """The trials of one setup drawn step by step as the thesis's experiment is described: the
    attitude of every trial simulated and measured (attitude.simulate), then the gyro error, then
    the magnetometer's reading of the rotated field with its noise."""
    from magcal_lite import attitude, field

    traj = attitude.simulate(setup.n_steps, setup.params, rng, n_trials=n_trials,
                             sigma=attitude.thesis_measurement_std(setup.sigma_unit))
    measured = traj.measurements.copy()
    measured[..., :3] += rng.standard_normal((n_trials, setup.n_steps + 1, 3)) * np.radians(setup.gyro_noise_deg)
    reference = field.dipole_field(field.argument_of_latitude_deg(traj.t_s, u0_deg=setup.u0_deg))
    truth = reference if truth is None else truth
    roll, pitch, yaw = np.moveaxis(traj.states[..., :3], -1, 0)
    body = np.einsum("...kij,kj->...ki", attitude.dcm(roll, pitch, yaw, setup.params.dcm_form), truth)
    mag = body + np.array(setup.true_bias_G) + setup.magnetometer_std_G * rng.standard_normal(body.shape)
    return {"t_s": traj.t_s, "states": traj.states, "measured_states": measured,
            "reference_field_G": reference, "true_field_G": truth, "magnetometer_G": mag}


def test_simulate_tables_draws_each_table_s_trials_as_the_step_by_step_simulation():
    """The command line's one draw for Tables 5.2 and 5.3 (and simulate_estimation, which is that
    draw for one setup) gives, table by table, the trials that the step-by-step simulation draws
    from the same generator state, to rounding; setups that differ in anything but their noise and
    bias are refused."""
    from dataclasses import replace

    from magcal_lite import attitude, estimation

    setups = [estimation.EstimationSetup.table(t, true_bias_G=(0.01, -0.02, 0.03)) for t in ("5.2", "5.3")]
    for params in (attitude.AttitudeParams(), attitude.AttitudeParams(dcm_form="213", gravity_gradient=True)):
        setups = [replace(s, params=params, n_steps=40) for s in setups]
        both = estimation.simulate_tables(setups, 7, np.random.default_rng(11))
        for setup, data in zip(setups, both):
            alone = estimation.simulate_estimation(setup, 7, np.random.default_rng(11))
            drawn = _drawn_trials(setup, 7, np.random.default_rng(11))
            assert data.setup == setup
            for name, expected in drawn.items():
                np.testing.assert_allclose(getattr(data, name), expected, rtol=0, atol=1e-15, err_msg=name)
                np.testing.assert_array_equal(getattr(alone, name), getattr(data, name), err_msg=name)
    truth = 1.1 * both[0].reference_field_G
    igrf_like = estimation.simulate_estimation(setups[0], 3, np.random.default_rng(5), true_field_G=truth)
    drawn = _drawn_trials(setups[0], 3, np.random.default_rng(5), truth)
    np.testing.assert_allclose(igrf_like.magnetometer_G, drawn["magnetometer_G"], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(igrf_like.true_field_G, truth)
    with pytest.raises(ValueError, match="true_field_G"):
        estimation.simulate_estimation(setups[0], 3, np.random.default_rng(5), true_field_G=truth[:-1])
    with pytest.raises(ValueError, match="agree"):
        estimation.simulate_tables([setups[0], replace(setups[1], n_steps=41)], 3, np.random.default_rng(1))
    with pytest.raises(TypeError, match="EstimationSetup"):
        estimation.simulate_tables([], 3, np.random.default_rng(1))
    with pytest.raises(TypeError, match="EstimationSetup"):
        estimation.simulate_estimation("5.2", 3, np.random.default_rng(1))


def test_the_plumbing_lives_in_cli_and_stays_importable_from_comparison():
    from magcal_lite import cli, comparison, estimation

    for name in cli.__all__:
        assert getattr(comparison, name) is getattr(cli, name)
    for name in estimation.__all__:
        assert getattr(comparison, name) is getattr(estimation, name)
    from magcal_lite.comparison import compare, dumps

    assert compare is cli.compare and dumps is cli.dumps
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        comparison.nothing
