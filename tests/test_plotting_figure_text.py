"""The figures' text as the book's reader sees it: each PNG the pages show records the size of its
smallest text of any kind (ticks, labels, titles, legends, annotations), the layout rule reads
that record (and fails a figure shown too small or without one), no figure of the book has more
than four panels, and no legend sits on the data."""

from __future__ import annotations

import base64
import io
import pathlib

import matplotlib

matplotlib.use("Agg")

import layout_audit
import matplotlib.pyplot as plt
import numpy as np
import PIL.Image
import pytest

from magcal_lite import ann
from magcal_lite.plotting import _display
from magcal_lite.plotting import ann as ann_plots
from magcal_lite.plotting import attitude_determination as ad_plots
from magcal_lite.plotting import comparison as comparison_plots
from magcal_lite.plotting import ekf as ekf_plots
from magcal_lite.plotting import kalman as kalman_plots
from magcal_lite.plotting import least_squares as lsq_plots
from magcal_lite.plotting import sensors_field
from magcal_lite.plotting import ukf as ukf_plots
from magcal_lite.plotting._common import COLUMN_IN, MAX_PANELS


@pytest.fixture(autouse=True)
def _close():
    yield
    plt.close("all")


def test_the_smallest_tick_label_is_measured_on_the_drawn_axes():
    fig, (a, b) = plt.subplots(1, 2)
    a.plot([0, 1], [0, 1])
    b.plot([0, 1], [0, 1])
    b.tick_params(axis="y", labelsize=6.5)
    assert _display.smallest_text_pt(fig) == 6.5
    b.set_yticks([])                                   # a label that is not drawn does not count
    assert _display.smallest_text_pt(fig) == pytest.approx(plt.rcParams["font.size"])


def test_a_figure_without_ticks_records_its_smallest_text():
    fig, ax = plt.subplots()
    ax.set_axis_off()
    ax.text(0.5, 0.5, "box", fontsize=8.5)
    ax.text(0.5, 0.2, "", fontsize=3)                  # empty text is not shown
    assert _display.smallest_text_pt(fig) == 8.5
    with pytest.raises(TypeError, match="fig"):
        _display.smallest_text_pt(ax)


def test_every_kind_of_visible_text_counts():
    fig, (a, b) = plt.subplots(1, 2)
    a.plot([0, 1], [0, 1], label="curve")
    assert _display.smallest_text_pt(fig) == pytest.approx(plt.rcParams["font.size"])
    for sized, pt in ((lambda: a.set_xlabel("x [m]", fontsize=8.5), 8.5),
                      (lambda: b.set_title("panel", fontsize=8), 8.0),
                      (lambda: a.annotate("peak", (0.5, 0.5), fontsize=7.5), 7.5),
                      (lambda: a.legend(fontsize=7), 7.0),
                      (lambda: fig.suptitle("figure", fontsize=6.5), 6.5)):
        sized()
        assert _display.smallest_text_pt(fig) == pt
    b.legend(*a.get_legend_handles_labels(), fontsize=4)
    b.text(0.5, 0.5, "hidden", fontsize=3)
    b.set_visible(False)                                     # an invisible panel shows nothing
    a.text(0.2, 0.2, "  ", fontsize=2)                       # nor does blank text
    a.text(0.2, 0.8, "transparent", fontsize=2, alpha=0)
    assert _display.smallest_text_pt(fig) == 6.5


def test_a_3d_axes_counts_its_ticks_and_an_axes_turned_off_only_its_texts():
    fig = plt.figure()
    ax = fig.add_subplot(projection="3d")
    ax.scatter([0, 1], [0, 1], [0, 1])
    ax.zaxis.set_tick_params(labelsize=7)
    assert _display.smallest_text_pt(fig) == 7
    ax.set_axis_off()
    assert _display.smallest_text_pt(fig) is None
    ax.set_title("cloud", fontsize=9)
    assert _display.smallest_text_pt(fig) == 9


def test_the_png_records_the_smallest_text():
    fig, ax = plt.subplots(dpi=80)
    ax.plot([0, 1], [0, 1], label="line")
    ax.tick_params(labelsize=9)
    ax.legend(fontsize=7)
    png = base64.b64decode(_display.figure_png(fig))
    assert _display.png_text(png)[_display.TEXT_PT_KEY] == "7"
    assert _display.register(shell=None) is False     # not inside IPython: nothing registered
    # The record is a well-formed chunk (Pillow checks its CRC) of the same picture that the
    # figure prints without it, at its resolution.
    plain = io.BytesIO()
    fig.canvas.print_figure(plain, format="png", dpi=fig.dpi, facecolor=fig.get_facecolor(),
                            edgecolor=fig.get_edgecolor(), bbox_inches="tight")
    with PIL.Image.open(io.BytesIO(png)) as ours, PIL.Image.open(plain) as theirs:
        ours.load()
        assert ours.size == theirs.size and ours.tobytes() == theirs.convert(ours.mode).tobytes()
        assert round(ours.info["dpi"][0]) == 80


def _synthetic_png(tmp_path: pathlib.Path, text_pt: float | None, dpi: float = 100.0,
                   name: str = "figure.png") -> pathlib.Path:
    """A figure's PNG where the built book keeps them (``_images/`` beside the page)."""
    fig, ax = plt.subplots(figsize=(4, 3), dpi=dpi)
    ax.plot([0, 1], [0, 1])
    metadata = {layout_audit.TEXT_PT_KEY: f"{text_pt:g}"} if text_pt is not None else {}
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi, metadata=metadata)
    path = tmp_path / "_images" / name
    path.parent.mkdir(exist_ok=True)
    path.write_bytes(buffer.getvalue())
    return path


def test_a_figure_with_5_pt_ticks_shown_at_half_size_is_a_finding(tmp_path):
    path = _synthetic_png(tmp_path, 5.0)
    page = tmp_path / "page.html"
    dpi, text_pt = layout_audit.png_facts(path)
    assert dpi == pytest.approx(100.0, rel=1e-3) and text_pt == 5.0
    shown = {"src": f"_images/{path.name}", "natural": 400, "shown": 200, "alt": "synthetic"}
    (finding,) = layout_audit.figure_findings([shown], page)
    assert finding.rule == "small-figure-text" and "3.5 px" in finding.detail   # 5 * 100/72 / 2
    readable = dict(shown, shown=400)                                         # 6.9 px: still small
    assert layout_audit.figure_findings([readable], page)
    big = _synthetic_png(tmp_path, 10.0, name="big.png")  # 13.9 px at 100 %
    assert not layout_audit.figure_findings([dict(readable, src=f"_images/{big.name}")], page)


def test_a_figure_with_a_6_pt_legend_fails_the_record_check(tmp_path):
    # Ticks of 10 pt pass at full size (13.9 px); the legend's 6 pt (8.3 px) does not, and the
    # record is what the page's figure carries, written by the pages' PNG formatter.
    fig, ax = plt.subplots(figsize=(4, 3), dpi=100)
    ax.plot([0, 1], [0, 1], label="a curve")
    ax.tick_params(labelsize=10)
    ax.legend(fontsize=6)
    path = tmp_path / "_images" / "legend.png"
    path.parent.mkdir()
    path.write_bytes(base64.b64decode(_display.figure_png(fig)))
    with PIL.Image.open(path) as image:
        natural = image.size[0]
    shown = {"src": "_images/legend.png", "natural": natural, "shown": natural, "alt": "legend"}
    (finding,) = layout_audit.figure_findings([shown], tmp_path / "page.html")
    assert finding.rule == "small-figure-text" and "8.3 px" in finding.detail and "6 pt" in finding.detail
    ax.legend(fontsize=7)                                  # 9.7 px: readable
    path.write_bytes(base64.b64decode(_display.figure_png(fig)))
    assert not layout_audit.figure_findings([shown], tmp_path / "page.html")


def test_a_figure_without_a_record_is_a_finding(tmp_path):
    path = _synthetic_png(tmp_path, None)
    shown = {"src": f"_images/{path.name}", "natural": 400, "shown": 400, "alt": "synthetic"}
    (finding,) = layout_audit.figure_findings([shown], tmp_path / "page.html")
    assert layout_audit.TEXT_PT_KEY in finding.detail
    icon = tmp_path / "_static" / "minus.png"                 # a theme's icon is not a figure
    icon.parent.mkdir()
    icon.write_bytes(path.read_bytes())
    assert not layout_audit.figure_findings([dict(shown, src="_static/minus.png")], tmp_path / "page.html")


T = np.arange(20) * 2.5
X = np.random.default_rng(0).normal(size=(20, 6))
V3 = np.column_stack([np.cos(T), np.sin(T), np.ones_like(T)])


@pytest.mark.parametrize("draw", [
    lambda: ekf_plots.plot_attitude_runs(T, {"a": X, "b": 2 * X}, states=(0, 1, 2)),
    lambda: ekf_plots.plot_attitude_runs(T, {"a": X}, states=(3, 4, 5)),
    lambda: ekf_plots.plot_filter_states(T, X, X, X, X[:, 3:], measured_states=(3, 4, 5), state=0),
    lambda: ekf_plots.plot_filter_states(T, X, X, X, X, state=5),
    lambda: sensors_field.plot_point_clouds({str(k): V3 for k in range(4)}, unit="nT", view="3d"),
    lambda: sensors_field.plot_point_clouds({str(k): V3 for k in range(4)}, unit="nT", view="xy"),
], ids=["runs-angles", "runs-rates", "ekf2-phi", "ekf1-omega-z", "clouds-3d", "clouds-xy"])
def test_split_figures_have_at_most_four_panels(draw):
    fig = draw()
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert 1 <= len(panels) <= 4
    assert _display.smallest_text_pt(fig) >= 9.0      # drawn for the column: 1366 px shows them >= 9 px


def test_the_split_figures_reject_what_does_not_fit():
    with pytest.raises(ValueError, match="states"):
        ekf_plots.plot_attitude_runs(T, {"a": X}, states=range(6))
    with pytest.raises(ValueError, match="state must be a state index"):
        ekf_plots.plot_filter_states(T, X, X, X, X, state=6)


def test_the_split_figures_name_a_bad_state_argument():
    t = np.arange(5.0)
    x = np.zeros((5, 6))
    run = (t, x, x, x, np.zeros((5, 6)))
    for state, error, named in ((1.7, TypeError, "state"), (True, TypeError, "state"),
                                ("2", TypeError, "state"), (None, TypeError, "state"),
                                (6, ValueError, "state"), (-1, ValueError, "state")):
        with pytest.raises(error, match=named):
            ekf_plots.plot_filter_states(*run, state=state)
    for bad, error in (((7,), ValueError), ((0, 0), ValueError), ("012", TypeError)):
        with pytest.raises(error, match="measured_states"):
            ekf_plots.plot_filter_states(*run, measured_states=bad, state=0)
    for states, error in (("012", TypeError), ((0.5, 1.2), TypeError), ([2.9], TypeError),
                          (3, TypeError), (None, TypeError), ((0, 1, 2, 3, 4), ValueError)):
        with pytest.raises(error, match="states"):
            ekf_plots.plot_attitude_runs(t, {"run": x}, states=states)
    plt.close("all")


# --- at most four panels, whatever the input -------------------------------------------------

def _five(value):
    return {f"panel {k}": value for k in range(MAX_PANELS + 1)}


@pytest.mark.parametrize("draw, named", [
    (lambda: ekf_plots.plot_covariance_diagonal(T, _five(np.abs(X) + 1e-3)), "p_diags"),
    (lambda: ekf_plots.plot_consistency(T, _five(T + 1.0), dict.fromkeys(_five(0), 3), 10), "averages"),
    (lambda: ann_plots.plot_activations(T, [ann.Activation("tanh")] * 5), "activations"),
    (lambda: ukf_plots.plot_calibration_run(
        T, {"UKF": (np.ones((T.size, 6)), np.ones((T.size, 6)))}, np.zeros(6), np.ones(6),
        [f"b_{k}" for k in range(6)], range(5)), "panels"),
    (lambda: ukf_plots.plot_consistency_runs(T, _five({"a": T + 1.0}), _five((0.5, 2.0))), "panels"),
    (lambda: kalman_plots.plot_consistency(T, _five({"a": T + 1.0}), _five((0.5, 2.0))), "panels"),
    (lambda: ad_plots.plot_attitude_error_orbit(T, _five({"a": T + 1.0}), np.ones(T.size, bool)),
     "panels"),
    (lambda: sensors_field.plot_point_clouds(_five(V3), unit="nT"), "clouds"),
], ids=["covariance", "ekf-consistency", "activations", "ukf-run", "ukf-consistency",
        "kalman-consistency", "attitude-orbit", "clouds"])
def test_a_figure_that_would_need_more_than_four_panels_is_refused(draw, named):
    with pytest.raises(ValueError, match=named):
        draw()


def test_up_to_four_panels_are_drawn_two_a_row():
    fig = ekf_plots.plot_covariance_diagonal(T, {f"f{k}": np.abs(X) + 1e-3 for k in range(3)})
    shown = [ax for ax in fig.axes if ax.get_visible()]
    assert len(shown) == 3 and len({round(ax.get_position().x0, 3) for ax in shown}) == 2
    fig = ann_plots.plot_activations(T, [ann.Activation("tanh")] * 4)
    assert len(fig.axes) == 4
    with pytest.raises(ValueError, match="panels must hold parameter indices"):
        ukf_plots.plot_calibration_run(T, {"UKF": (np.ones((T.size, 3)), np.ones((T.size, 3)))},
                                       np.zeros(3), np.ones(3), ["a", "b", "c"], [0, 3])


# --- drawn for the column, legends beside the data, never on it -------------------------------

_ROWS = {"plain": {"bias": np.array([0.5, 0.4, 0.6]), "sd": np.array([1.4, 1.5, 1.3])},
         "Gauss-Newton": {"bias": np.zeros(3), "sd": np.ones(3)}}
_REDRAWN = {
    "covariance": lambda: ekf_plots.plot_covariance_diagonal(
        T, {"EKF1": np.abs(X) + 1e-3, "EKF2": np.abs(X) + 1e-2}),
    "error-bound": lambda: lsq_plots.plot_error_against_bound(_ROWS),
    "directions": lambda: lsq_plots.plot_field_directions(
        {"orbit": V3 / np.linalg.norm(V3, axis=1, keepdims=True)}, {"orbit": np.array([0.0, 1.0, 0.0])}),
    "cycle": kalman_plots.plot_kalman_cycle,
    "kalman-consistency": lambda: kalman_plots.plot_consistency(
        T, {"NEES": {"true": T + 1.0, "Q/100": T + 3.0}, "NIS": {"true": T + 2.0}},
        {"NEES": (0.5, 2.0), "NIS": (0.5, 2.0)}),
    "dipole": lambda: sensors_field.plot_dipole_components(T, V3, unit="G"),
    "filter-states": lambda: ekf_plots.plot_filter_states(T, X, X, X, X, state=3),
}


def _width_and_text_px(fig) -> tuple[int, float]:
    """The width in pixels of the PNG the book shows of ``fig``, and its smallest text in pixels
    at that natural size (the size its PNG records, in pt, at the figure's dpi)."""
    png = base64.b64decode(_display.figure_png(fig))
    with PIL.Image.open(io.BytesIO(png)) as image:
        width = image.size[0]
    return width, float(_display.png_text(png)[_display.TEXT_PT_KEY]) * fig.dpi / 72


@pytest.mark.parametrize("name", list(_REDRAWN))
def test_a_redrawn_figure_fits_the_column_with_readable_text(name):
    fig = _REDRAWN[name]()
    natural, text_px = _width_and_text_px(fig)
    assert fig.get_figwidth() == COLUMN_IN and fig.dpi == 100
    # The tight bounding box (what the page shows) stays within the column's 740 px at 1366 px:
    # shown at its natural size, so its smallest text is pt * 100 / 72 px on screen.
    assert natural <= COLUMN_IN * fig.dpi + 20
    assert text_px >= layout_audit.MIN_TEXT_PX
    legends = [*fig.legends, *(ax.get_legend() for ax in fig.axes if ax.get_legend())]
    renderer = fig.canvas.get_renderer()
    for legend in legends:
        box = legend.get_window_extent(renderer)
        for ax in fig.axes:
            if ax.get_visible() and ax.axison:
                assert not box.overlaps(ax.get_window_extent(renderer)), f"{name}: legend on a panel"


def test_the_bias_summary_legend_sits_above_the_panels():
    class Summary:
        mean = np.array([1.0, 2.0, 3.0])
        sd = np.array([0.1, 0.1, 0.1])

    fig = comparison_plots.plot_bias_summary({"truth": Summary(), "EKF1+LS": Summary()},
                                             np.array([1.0, 2.0, 3.0]), np.ones(3))
    fig.draw_without_rendering()
    (legend,) = fig.legends
    box = legend.get_window_extent()
    assert all(box.y0 >= ax.get_window_extent().y1 - 1 for ax in fig.axes)


# Figures with their own font sizes (legends and tick labels set in points): each one's
# smallest text, as its PNG records it, is readable at its natural size, and it fits the column.
_SIZED = {
    "ukf-run": lambda: ukf_plots.plot_calibration_run(
        T, {"UKF": (np.ones((T.size, 3)), np.full((T.size, 3), 0.5))}, np.zeros(3), np.ones(3),
        ["b_x", "b_y", "b_z"], [0, 1, 2], batch=np.zeros(3)),
    "ukf-bounds": lambda: ukf_plots.plot_bounds(
        ["b_x", "b_y", "b_z"], {"1 h": np.ones(3), "10 h": np.full(3, 0.3)}, np.full(3, 2.0)),
    "residuals": lambda: sensors_field.plot_correction_residuals(
        T, {"hard iron": T + 1.0, "full": T + 2.0}, unit="nT"),
    "rmse-ratio": lambda: comparison_plots.plot_rmse_ratio(
        {"GYRO+LS": [1.0, 2.0, 3.0], "EKF1+LS": [1.1, 1.2, 1.3]}),
    "stream": lambda: ann_plots.plot_stream_positions(np.array([5.0, 25.0, 65.0]), 5, 20),
}


@pytest.mark.parametrize("name", list(_SIZED))
def test_a_figure_with_its_own_font_sizes_is_readable_in_the_column(name):
    fig = _SIZED[name]()
    natural, text_px = _width_and_text_px(fig)
    assert natural <= COLUMN_IN * 100 + 20, f"{name}: {natural} px wide"
    shown_px = text_px * min(1, 740 / natural)
    assert shown_px >= layout_audit.MIN_TEXT_PX, f"{name}: smallest text {shown_px:.1f} px"


def test_side_by_side_consistency_panels_stop_at_two():
    three = {k: {"a": T + 1.0} for k in ("NEES", "NIS", "NEES/3")}
    with pytest.raises(ValueError, match="panels gives 3 panels"):
        ukf_plots.plot_consistency_runs(T, three, dict.fromkeys(three, (0.5, 2.0)))


def test_bad_input_names_the_argument():
    with pytest.raises(TypeError, match="activations must be a sequence"):
        ann_plots.plot_activations(T, ann.Activation("tanh"))
    with pytest.raises(ValueError, match="t_h must be 1-D"):
        ukf_plots.plot_consistency_runs(T[:, None], {"NEES": {"a": T}}, {"NEES": (0.5, 2.0)})
