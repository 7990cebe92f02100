"""The figures: each draws labelled axes with units, a legend where lines differ, and rejects
input that does not fit."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest

from magcal_lite import plotting

U = np.linspace(0.0, 360.0, 37)
V3 = np.column_stack([np.cos(np.radians(U)), np.sin(np.radians(U)), np.ones_like(U)])


def _figures():
    return {
        "clouds": plotting.plot_point_clouds({"a": V3, "b": 2 * V3}, unit="nT", radius=1.0, view="xy"),
        "clouds-3d": plotting.plot_point_clouds({"a": V3, "b": 2 * V3}, unit="nT", view="3d"),
        "residuals": plotting.plot_correction_residuals(U, {"x": 1 + U, "y": 2 + U}, unit="nT"),
        "dipole": plotting.plot_dipole_components(U, V3, unit="G"),
        "comparison": plotting.plot_field_comparison(U, {"a": V3, "b": V3 * 2}, {"b": U / 10}),
        "heading": plotting.plot_heading_errors(U, {"bias": np.sin(U), "scale": np.cos(U)}),
    }


@pytest.fixture(scope="module")
def figures():
    figs = _figures()
    yield figs
    plt.close("all")


@pytest.mark.parametrize("name", ["clouds", "clouds-3d", "residuals", "dipole", "comparison", "heading"])
def test_every_axis_is_labelled_with_a_unit(figures, name):
    for ax in figures[name].axes:
        for label in (ax.get_xlabel(), ax.get_ylabel()):
            assert label and "[" in label and "]" in label, f"{name}: axis label {label!r} has no unit"


@pytest.mark.parametrize("name", ["residuals", "comparison", "heading"])
def test_figures_with_several_lines_have_a_legend(figures, name):
    fig = figures[name]
    assert fig.legends or any(ax.get_legend() is not None for ax in fig.axes)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: plotting.plot_point_clouds({}, unit="nT"), "clouds"),
        (lambda: plotting.plot_point_clouds({"a": np.ones((4, 2))}, unit="nT"), "clouds"),
        (lambda: plotting.plot_point_clouds({str(k): V3 for k in range(5)}, unit="nT"), "one to four"),
        (lambda: plotting.plot_point_clouds({"a": V3}, unit="nT", view="xz"), "view"),
        (lambda: plotting.plot_correction_residuals(U, {"x": U[:-1]}, unit="nT"), "residuals"),
        (lambda: plotting.plot_dipole_components(U, V3[:, :2], unit="G"), "field"),
        (lambda: plotting.plot_dipole_components(U, V3 * np.nan, unit="G"), "field"),
        (lambda: plotting.plot_field_comparison(U, {"a": V3}, {"a": U[:3]}), "direction_error_deg"),
        (lambda: plotting.plot_heading_errors(U, "not a mapping"), "errors"),
        (lambda: plotting.plot_heading_errors(np.ones((2, 2)), {"a": U}), "1-D"),
    ],
)
def test_bad_input_is_rejected(call, match):
    with pytest.raises(ValueError, match=match):
        call()
    plt.close("all")


def test_stream_positions_figure_marks_the_missing_trials():
    from magcal_lite.plotting import ann as annplot

    fig = annplot.plot_stream_positions([10, 20, 50], 10, 10)
    ax = fig.axes[0]
    crosses = [line for line in ax.get_lines() if line.get_marker() == "x"][0]
    assert list(crosses.get_xdata()) == [2, 3]
    assert ax.get_xlabel() and ax.get_ylabel() and ax.get_legend() is not None
    with pytest.raises(ValueError, match="positions"):
        annplot.plot_stream_positions([10], 10, 10)
    with pytest.raises(ValueError, match="draws_per_trial"):
        annplot.plot_stream_positions([10, 20], 10, 0)
    plt.close("all")
