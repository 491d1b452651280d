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
