"""The figures and tables of the attitude-determination chapter: units, legends, the column's width."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest

from magcal_lite.plotting import attitude_determination as adplot
from magcal_lite.plotting._common import COLUMN_IN

U = np.arange(0.5, 360.0, 1.0)
LIT = (U < 200) | (U > 330)


def _figures():
    return {
        "orbit": adplot.plot_attitude_error_orbit(U, {"a": {"x": 1 + np.sin(np.radians(U)) ** 2, "y": 2 + 0 * U},
                                                      "b": {"z": 0.5 + 0 * U}}, LIT),
        "cloud": adplot.plot_error_cloud(np.random.default_rng(0).normal(size=(100, 3)) * 1e-3,
                                         np.diag([1e-6, 2e-6, 4e-6])),
        "boom": adplot.plot_dipole_falloff(np.geomspace(0.1, 2, 20), {"m": 1 / np.geomspace(0.1, 2, 20) ** 3},
                                           goal_nT=10.0),
        "filters": adplot.plot_filter_attitude_errors(np.arange(1.0, 11.0), {"a": np.ones(10), "b": np.arange(1.0, 11.0)}),
    }


@pytest.fixture(scope="module")
def figures():
    figs = _figures()
    yield figs
    plt.close("all")


@pytest.mark.parametrize("name", ["orbit", "cloud", "boom", "filters"])
def test_axes_have_units_legends_and_the_column_width(figures, name):
    fig = figures[name]
    assert np.isclose(fig.get_figwidth(), COLUMN_IN) and fig.dpi == 100
    for ax in fig.axes:
        for label in (ax.get_ylabel(),) + ((ax.get_xlabel(),) if ax.get_xlabel() or ax is fig.axes[-1] else ()):
            assert "[" in label and "]" in label, f"{name}: axis label {label!r} has no unit"
        for tick in ax.get_xticklabels() + ax.get_yticklabels():
            assert tick.get_fontsize() * fig.dpi / 72 >= 9
    assert any(ax.get_legend() is not None for ax in fig.axes)


@pytest.mark.parametrize("call, match", [
    (lambda: adplot.plot_attitude_error_orbit(U, {}, LIT), "panels"),
    (lambda: adplot.plot_attitude_error_orbit(U, {"a": {"x": U[:-1]}}, LIT), "panels"),
    (lambda: adplot.plot_attitude_error_orbit(U, {"a": {"x": U}}, LIT[:-1]), "sunlit"),
    (lambda: adplot.plot_error_cloud(np.ones((4, 2)), np.eye(3)), "errors_rad"),
    (lambda: adplot.plot_error_cloud(np.ones((4, 3)), np.eye(2)), "covariance_rad2"),
    (lambda: adplot.plot_dipole_falloff(np.array([0.0, 1.0]), {"m": np.ones(2)}, goal_nT=1.0), "positive"),
    (lambda: adplot.plot_filter_attitude_errors(np.arange(3.0), {"a": np.zeros(3)}), "positive"),
])
def test_bad_input_is_rejected(call, match):
    with pytest.raises(ValueError, match=match):
        call()
    plt.close("all")
