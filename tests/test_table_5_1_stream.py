"""Tests of magcal_lite.table_5_1_stream: Table 5.1's parameters are MATLAB's default stream."""

import numpy as np
import pytest

from magcal_lite import ann_calibration as cal
from magcal_lite import constants as C
from magcal_lite import table_5_1_stream as T
from magcal_lite.matlab_random import matlab_uniform_stream

PRINTED = C.thesis_tables()["table_5_1"]["rows"]


def test_draws_0_to_3_are_the_worked_example():
    got = T.parameters_from_draws(matlab_uniform_stream(4))
    want = [C.ANN_EXAMPLE[k] for k in T.PARAMETER_KEYS]
    assert np.all(np.abs(got - want) <= [5e-9, 5e-9, 5e-5, 5e-5])


def test_every_printed_row_is_found_once_and_the_blocks_are_977_draws():
    matches = T.locate_rows(PRINTED, 50_000)
    assert all(len(m.positions) == 1 for m in matches)
    structure = T.block_structure([m.positions[0] for m in matches])
    assert structure.draws_per_trial == T.DRAWS_PER_TRIAL == 977
    assert structure.first_trial_draw == T.FIRST_TRIAL_DRAW == 29_576
    assert structure.trials == T.PRINTED_TRIALS == (0, 1, 2, 3, 4, 5, 6, 7, 10, 14)
    assert structure.missing == (8, 9, 11, 12, 13)
    misprints = {m.row: m.misprinted for m in matches if m.misprinted}
    assert misprints == {5: ("bias_x", "bias_y"), 9: ("bias_x",)}


def test_table_5_1_parameters_equal_the_stream_to_the_printed_rounding():
    drawn = cal.table_5_1_parameters()
    printed = cal.table_5_1_parameters(printed=True)
    stream = T.trial_parameters(list(T.PRINTED_TRIALS))
    for j, key in enumerate(T.PARAMETER_KEYS):
        np.testing.assert_allclose(getattr(drawn, key), stream[:, j], rtol=1e-15, atol=0)   # as drawn
    np.testing.assert_allclose(np.round(drawn.scale_x, 4), printed.scale_x, atol=1e-12)
    np.testing.assert_allclose(np.round(drawn.scale_y, 4), printed.scale_y, atol=1e-12)
    ten = np.ones(10)
    ten[[4, 8]] = 10.0                                                  # rows 5 and 9, bias x
    np.testing.assert_allclose(np.round(drawn.bias_x * ten * 1e4, 4), printed.bias_x * 1e4, atol=1e-9)
    ten_y = np.ones(10)
    ten_y[4] = 10.0                                                     # row 5, bias y
    np.testing.assert_allclose(np.round(drawn.bias_y * ten_y * 1e4, 4), printed.bias_y * 1e4, atol=1e-9)
    np.testing.assert_array_equal(drawn.declination_deg, printed.declination_deg)


def test_printed_parameters_are_the_thesis_table_unchanged():
    p = cal.table_5_1_parameters(printed=True)
    assert p.bias_x[4] == pytest.approx(8.6427e-4) and p.bias_x[8] == pytest.approx(-8.2829e-4)
    assert p.bias_y[0] == pytest.approx(1.678e-4)


def test_data_file_records_the_stream_and_the_misprints():
    rec = T.stream_record()
    assert rec["stream"] == {"generator": "MT19937", "seed": 5489, "double": "53-bit (genrand_res53)",
                             "first_trial_draw": 29576, "draws_per_trial": 977, "worked_example_first_draw": 0}
    assert [r["trial"] for r in rec["rows"]] == list(T.PRINTED_TRIALS)
    for r in rec["rows"]:
        np.testing.assert_array_equal(r["draws"], matlab_uniform_stream(4, start=r["first_draw"]))
        assert r["first_draw"] == T.FIRST_TRIAL_DRAW + T.DRAWS_PER_TRIAL * r["trial"]
    assert [r["misprinted"] for r in rec["rows"]][4] == ["bias_x", "bias_y"]
    assert "mantissa" in rec["note"]


def test_parameter_map_is_the_thesis_scaling():
    r = np.array([[0.1, 0.5, 0.9, 0.25]])
    np.testing.assert_allclose(T.parameters_from_draws(r), [[-8e-4, 0.0, 0.95, 0.625]], rtol=1e-14)


def test_a_row_that_is_not_in_the_stream_is_not_found():
    fake = dict(PRINTED[0], scale_x=0.5072)
    assert T.locate_rows([fake], 50_000)[0].positions == ()


def test_noise_built_from_the_stream_does_not_reproduce_the_rms_column():
    printed = np.array([r["rms_error_deg"] for r in PRINTED])
    scan = T.noise_from_stream_scan("uniform")
    assert scan.rms_error_deg.shape == (T.DRAWS_PER_TRIAL - 360 - 3, 10)
    assert scan.worst_relative_deviation(printed, [0, 2, 3, 4, 6, 7, 8]).min() > 0.05
    pairs = T.noise_from_stream_scan("box-muller")                      # two draws a normal
    assert pairs.offsets[-1] == T.DRAWS_PER_TRIAL - 720
    assert pairs.worst_relative_deviation(printed, [0, 2, 3, 4, 6, 7, 8]).min() > 0.05


def test_noise_scan_would_find_noise_that_was_made_of_the_stream():
    # plant the hypothesis independently of the scan: noise = inverse-normal of draws 100.. of
    # each block, a least-squares correction scored on the same turn; the scan must find it
    from scipy.special import ndtri

    params = cal.table_5_1_parameters()
    stream = matlab_uniform_stream(T.DRAWS_PER_TRIAL * 15, start=T.FIRST_TRIAL_DRAW)
    alpha = np.arange(360.0)
    target = np.stack(cal.heading.horizontal_field(alpha, cal.HORIZONTAL_FIELD_G), -1)
    planted = []
    for k, trial in enumerate(T.PRINTED_TRIALS):
        noise = ndtri(stream[T.DRAWS_PER_TRIAL * trial + 100: T.DRAWS_PER_TRIAL * trial + 460])
        p = params.trial(k)
        x, y = cal.heading.apply_horizontal_errors(target[:, 0], target[:, 1], (p.scale_x[0], p.scale_y[0]), (p.bias_x[0], p.bias_y[0]))
        x = x + 0.035 * cal.HORIZONTAL_FIELD_G * noise
        z = (x + 1j * y) * np.exp(-1j * np.radians(p.declination_deg[0]))
        inputs = np.stack([z.real, z.imag], -1)
        a, c = cal.affine_lstsq(inputs, target)
        err = cal.heading_errors_deg(cal.apply_affine(inputs, a, c), alpha)
        planted.append(np.sqrt(np.mean(err**2)))
    dev = T.noise_from_stream_scan("normal").worst_relative_deviation(planted, range(10))
    assert dev.argmin() == 100 - 4 and dev.min() < 1e-10 and np.median(dev) > 0.05


@pytest.mark.parametrize("call, exc, match", [
    (lambda: T.parameters_from_draws([0.5, 0.5, 0.5]), ValueError, r"draws must have shape \(\.\.\., 4\)"),
    (lambda: T.parameters_from_draws([0.5, 0.5, 0.5, 1.5]), ValueError, "draws must lie in"),
    (lambda: T.trial_parameters([-1]), ValueError, "trials must be non-negative integers"),
    (lambda: T.trial_parameters([1.5]), ValueError, "trials must be"),
    (lambda: T.locate_rows([{"bias_x": 0.0}]), ValueError, r"printed_rows\[0\]"),
    (lambda: T.locate_rows(PRINTED, 2), ValueError, "n_draws"),
    (lambda: T.block_structure([5]), ValueError, "positions must be two or more"),
    (lambda: T.block_structure([5, 3]), ValueError, "increasing"),
    (lambda: T.noise_from_stream_scan("pink"), ValueError, "transform must be one of"),
    (lambda: T.noise_from_stream_scan(n_headings=2000), ValueError, "n_headings"),
    (lambda: T.noise_from_stream_scan(noise_fraction=-0.1), ValueError, "noise_fraction"),
    (lambda: T.noise_from_stream_scan(noise_fraction=float("nan")), ValueError, "noise_fraction"),
])
def test_bad_input_names_argument(call, exc, match):
    with pytest.raises(exc, match=match):
        call()


def test_block_structure_takes_the_greatest_common_divisor_of_the_gaps():
    s = T.block_structure([100, 106, 110])                              # gaps 6 and 4: blocks of 2
    assert (s.draws_per_trial, s.first_trial_draw, s.trials, s.missing) == (2, 100, (0, 3, 5), (1, 2, 4))


def test_a_bias_printed_ten_times_too_large_must_match_to_a_tenth_of_the_rounding():
    # row 5's bias x is drawn 0.864272...e-4 G and printed 8.6427e-4; printed 8.6429e-4, its tenth
    # is 1.8e-9 G off the draw: within the printed rounding of the column, not within its tenth
    fake = dict(PRINTED[4], bias_x=8.6429e-4)
    assert T.locate_rows([fake], 50_000)[0].positions == ()
    assert T.locate_rows([PRINTED[4]], 50_000)[0].positions == (T.FIRST_TRIAL_DRAW + 4 * T.DRAWS_PER_TRIAL,)
