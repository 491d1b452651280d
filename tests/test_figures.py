"""Figures a reviewer accepts (issue 21): every text artist of the run and campaign figures stays on the canvas,
one colour per controller across the campaign figures, n shown, the control periods and failures labelled."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.text import Text

from analysis.campaign_report import campaign_figures, campaign_statistics, controller_colors, group_by, load_campaign
from controllers.campaign import run_campaign
from controllers.tracking import TrackingScenario, run_scenario
from controllers.tracking.plots import run_figures
from mrctrl.plant import parse_fail_rotor


def texts_off_canvas(fig) -> list[str]:
    """The visible, non-empty text artists of ``fig`` that leave its canvas (by more than a pixel)."""
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    width, height = canvas.get_width_height()
    ticks, drawn = set(), set()  # tick labels outside the view limits exist but are not drawn
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis, *([ax.zaxis] if hasattr(ax, "zaxis") else [])):
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                ticks |= {id(tick.label1), id(tick.label2)}
            for tick in axis._update_ticks():
                drawn |= {id(tick.label1), id(tick.label2)}
    out = []
    for artist in fig.findobj(Text):
        if not artist.get_visible() or not artist.get_text().strip() or (id(artist) in ticks and id(artist)
                                                                             not in drawn):
            continue
        box = artist.get_window_extent(renderer)
        if box.x0 < -1 or box.y0 < -1 or box.x1 > width + 1 or box.y1 > height + 1:
            out.append(artist.get_text())
    return out


def test_the_run_figures_keep_their_text_and_mark_the_failure():
    result = run_scenario(TrackingScenario(trajectory="hover", controller="lqr", duration=1.0, gust="dryden:light",
                                           failures=(parse_fail_rotor("2@0.5:coast"),)))
    figures = run_figures(result)
    assert set(figures) == {"position", "errors", "attitude", "rotors", "wind", "solve_time"}
    for name, fig in figures.items():
        assert texts_off_canvas(fig) == [], name
    labels = [t.get_text() for t in figures["rotors"].axes[0].get_legend().get_texts()]
    assert "rotor limits" in labels and "motor 2 fails (coast)" in labels


@pytest.fixture(scope="module")
def campaign_table(tmp_path_factory):
    folder = tmp_path_factory.mktemp("figs")
    spec = folder / "s.toml"
    spec.write_text('duration = 0.3\nseeds = 2\ntrajectories = ["hover", "circle"]\ncontrollers = ["se3", "lqr"]\n'
                    'plants = ["ideal", "realistic"]\n')
    run_campaign(spec, folder / "out", workers=0, progress=False)
    return load_campaign(folder / "out")


def test_the_campaign_figures_keep_their_text_and_colour_each_controller_once(campaign_table):
    df = campaign_table
    by = group_by(df)
    figures = campaign_figures(df, campaign_statistics(df, by), by)
    for name, fig in figures.items():
        assert texts_off_canvas(fig) == [], name
    colors = controller_colors(df)
    assert colors == {"se3": "C0", "lqr": "C1"}
    ecdf = figures["ecdf_position_rmse"]
    panels = [ax for ax in ecdf.axes if ax.get_visible()]
    assert len(panels) == 2 and {ax.get_title() for ax in panels} == {"default, hover", "default, circle"}
    for ax in panels:
        for line in ax.get_lines():
            controller = line.get_label().split(",")[0].split(" ")[0]
            assert line.get_color() == colors[controller]  # the same controller, the same colour, in every panel
            assert "(n=" in line.get_label()
    ticks = [t.get_text() for t in figures["box_position"].axes[0].get_xticklabels()]
    assert all("(n=2)" in t for t in ticks)
    legend = [t.get_text() for t in figures["solve_times"].axes[0].get_legend().get_texts()]
    assert legend == ["control period 10 ms"]
    assert np.isfinite(df["rotor_rate_rms"]).all()


def test_the_layout_check_finds_a_clipped_label():
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4, 3))
    ax = fig.add_subplot()
    ax.text(1.3, 0.5, "beyond the edge", transform=ax.transAxes)
    assert texts_off_canvas(fig) == ["beyond the edge"]


def test_no_pareto_marker_is_clipped_by_its_axes():
    """pareto.png (issue 21): every marker of the design study's figure lies inside its axes, its whole radius
    included (the flat designs sit at zero lateral authority, on the axis edge before)."""
    from analysis.design.figure import pareto_figure
    from analysis.design.space import DesignSpace
    from analysis.design.study import design_study

    study = design_study(DesignSpace.ring(6, cant_deg=(0.0, 20.0)), refine=(), sensitivity=False)
    assert any(e.lateral_authority == 0 for e in study.pareto)  # a flat design is on the front
    fig = pareto_figure(study)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    clipped = []
    for ax in fig.axes[:2]:
        box = ax.get_window_extent()
        for coll in ax.collections:
            offsets = coll.get_offsets()
            if len(offsets) == 0:
                continue
            points = coll.get_offset_transform().transform(offsets)
            radius = np.sqrt(np.max(coll.get_sizes())) / 2 * fig.dpi / 72  # marker size is an area in pt^2
            for x, y in points:
                if not (box.x0 + radius <= x <= box.x1 - radius and box.y0 + radius <= y <= box.y1 - radius):
                    clipped.append((ax.get_ylabel(), x, y))
    assert not clipped, clipped


def test_the_ellipsoid_panels_key_each_set_in_its_colour_with_mathtext_labels():
    """Issue 21: the multi-tilt ellipsoid figures key every set with its own colour (the zonotope's was hidden
    under the dark-red set in the title's words), label the axes in mathtext, and keep every axis label (the
    rightmost panel's F_z / tau_z too) on the canvas."""
    from matplotlib.colors import to_rgb

    from analysis.plots import plot_force_ellipsoids, plot_torque_ellipsoids
    from mrctrl import airframes

    afs = [airframes.default(t, "radial") for t in (0.0, 20.0, 40.0)]
    expected = {plot_force_ellipsoids: {"tab:blue", "tab:orange", "darkred"},
                plot_torque_ellipsoids: {"tab:green", "tab:purple"}}
    for plot, colours in expected.items():
        fig = plot(afs)
        (legend,) = fig.legends
        keyed = {tuple(np.round(h.get_facecolor()[:3], 6)) for h in legend.legend_handles}
        assert keyed == {tuple(np.round(to_rgb(c), 6)) for c in colours}
        canvas = FigureCanvasAgg(fig)
        canvas.draw()
        width, height = canvas.get_width_height()
        for ax in fig.axes:
            for label in (ax.xaxis.label, ax.yaxis.label, ax.zaxis.label):
                assert label.get_text().count("$") == 2
                box = label.get_window_extent(canvas.get_renderer())
                assert box.x0 >= 0 and box.x1 <= width and box.y0 >= 0 and box.y1 <= height, label.get_text()


def test_the_torque_map_explains_the_held_hover_force_on_the_figure():
    """Issue 21: the torque map's 'hover force held' curve collapses at 2 deg radial; the figure says why, and
    the reason it gives holds: with the force along Z_B held and its sideways part free the torque stays."""
    from analysis.plots import TORQUE_MAP_NOTE, plot_torque_maps
    from analysis.sweep import sweep
    from mrctrl import airframes
    from mrctrl.capability import capability

    res = sweep(airframes.hexa_x, (0.0, 2.0), ("radial",), rotor_failures=False)
    fig = plot_torque_maps(res)
    assert fig._supxlabel is not None and fig._supxlabel.get_text() == TORQUE_MAP_NOTE
    assert not texts_off_canvas(fig)
    flat, tilted = (capability(airframes.hexa_x(t, "radial")).wrench_set for t in (0.0, 2.0))
    weight = airframes.hexa_x().weight
    assert tilted.max_torque_decoupled()["+x"] < 0.01 * flat.max_torque_decoupled()["+x"]
    assert tilted.max_torque_at_thrust([0, 0, 1], weight)["+x"] == pytest.approx(
        flat.max_torque_decoupled()["+x"], rel=0.01)

