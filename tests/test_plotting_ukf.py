"""The figures of the unscented-filter chapter: units, legends, the column's width, bad input."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest

from magcal_lite.plotting import ukf as ukf_plots
from magcal_lite.plotting._common import COLUMN_IN

T = np.linspace(0.0, 24.0, 50)
NAMES = ["b_x", "b_y", "D_xx"]


def _figures():
    r = np.array([0.02, 0.1, 0.5])
    errors = {"unscented": {"mean": r**3, "sd": r**2}, "linearised": {"mean": r, "sd": r / 2}}
    runs = {"UKF": (np.ones((T.size, 3)), np.full((T.size, 3), 0.5))}
    return {
        "transform": ukf_plots.plot_transform_check(r, errors, {"mean": r / 100, "sd": r / 100}),
        "run": ukf_plots.plot_calibration_run(T, runs, np.zeros(3), np.array([1.0, 2.0, 1e-3]), NAMES, [0, 1, 2],
                                              np.full(3, 0.1), ["nT", "nT", "-"]),
        "consistency": ukf_plots.plot_consistency_runs(T, {"NEES": {"a": 9 + 0 * T}, "NIS": {"a": 1 + 0 * T}},
                                                       {"NEES": (7.0, 11.0), "NIS": (0.9, 1.1)}),
        "bounds": ukf_plots.plot_bounds(NAMES, {"day": np.array([1.0, 2.0, 1e-4])}, np.array([10.0, 10.0, 0.01])),
    }


@pytest.fixture(scope="module")
def figures():
    figs = _figures()
    yield figs
    plt.close("all")


@pytest.mark.parametrize("name", ["transform", "run", "consistency", "bounds"])
def test_axes_have_units_legends_and_the_column_width(figures, name):
    fig = figures[name]
    assert np.isclose(fig.get_figwidth(), COLUMN_IN) and fig.dpi == 100
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        assert "[" in ax.get_ylabel() and "]" in ax.get_ylabel(), f"{name}: {ax.get_ylabel()!r} has no unit"
        if ax.get_xlabel():
            assert "[" in ax.get_xlabel(), f"{name}: {ax.get_xlabel()!r} has no unit"
        for tick in ax.get_xticklabels() + ax.get_yticklabels():
            assert tick.get_fontsize() * fig.dpi / 72 >= 9
    assert fig.legends or any(ax.get_legend() is not None for ax in fig.axes)


@pytest.mark.parametrize("call, match", [
    (lambda: ukf_plots.plot_transform_check([0.0, 1.0], {"a": {}}, {}), "ratio"),
    (lambda: ukf_plots.plot_transform_check([0.1, 1.0], {}, {}), "errors"),
    (lambda: ukf_plots.plot_calibration_run(T, {}, np.zeros(3), np.ones(3), NAMES, [0]), "runs"),
    (lambda: ukf_plots.plot_calibration_run(T, {"a": (np.ones((T.size, 3)), np.ones((T.size, 3)))}, np.zeros(3),
                                            np.ones(2), NAMES, [0]), "bound_sd"),
    (lambda: ukf_plots.plot_consistency_runs(T, {"NEES": {"a": T}}, {}), "bounds"),
    (lambda: ukf_plots.plot_consistency_runs(T, {"NEES": {"a": T[:-1]}}, {"NEES": (1, 2)}), "shape"),
    (lambda: ukf_plots.plot_bounds(NAMES, {"a": np.ones(3)}, np.array([1.0, 0.0, 1.0])), "prior_sd"),
])
def test_bad_input_is_rejected(call, match):
    with pytest.raises(ValueError, match=match):
        call()
    plt.close("all")
