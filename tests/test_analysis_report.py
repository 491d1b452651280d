"""Sweeps, the report command end to end (files, JSON, numbers equal to the library's), airframe files,
figures readable without the text, the paper section, and bad input."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from analysis import controllability, load_summary, sweep
from analysis.paper import paper_section
from analysis.plots import plot_force_ellipsoids, plot_force_maps, plot_lateral_authority
from analysis.sweep import CSV_COLUMNS
from mrctrl import airframes
from mrctrl.airframe_io import save_airframe
from mrctrl.cli import main as mrctrl_main
from mrctrl.cli import report as cli
from mrctrl.errors import AirframeError, InputError, NoHoverError, UnknownPresetError


@pytest.fixture(scope="module")
def small_sweep():
    return sweep(airframes.hexa_x, (0.0, 20.0), ("radial", "tangential"))


def test_sweep_orders_designs_and_exports_csv_and_json(small_sweep, tmp_path):
    assert len(small_sweep) == 4
    assert [(r.scheme, r.tilt_deg) for r in small_sweep.reports] == [
        ("radial", 0.0), ("radial", 20.0), ("tangential", 0.0), ("tangential", 20.0)]
    np.testing.assert_allclose(small_sweep.series("tangential", "tilt_deg"), [0.0, 20.0])
    doc = json.loads(small_sweep.to_json(tmp_path / "s.json"))
    assert json.loads((tmp_path / "s.json").read_text()) == doc
    assert doc["schema"] == 1 and doc["kind"] == "mrctrl-controllability-summary" and doc["mrctrl_version"]
    records = doc["rows"]
    assert load_summary(tmp_path / "s.json") == records
    assert [r["sweep_scheme"] for r in records] == ["radial", "radial", "tangential", "tangential"]
    rows = list(csv.DictReader(small_sweep.to_csv(tmp_path / "s.csv").splitlines()))
    assert list(rows[0]) == list(CSV_COLUMNS) and len(rows) == 4
    for row, rep in zip(rows, small_sweep.reports, strict=True):
        assert float(row["lateral_authority"]) == pytest.approx(rep.lateral_authority, rel=1e-9, abs=1e-15)
        assert float(row["fzm_+z"]) == pytest.approx(rep.max_force_zero_moment["+z"], rel=1e-9)
        assert int(row["rank"]) == rep.rank


def test_sweep_radial_outward_option():
    res = sweep(airframes.hexa_x, (10.0,), ("radial-outward", "radial-inward"), rotor_failures=False)
    assert [r.configuration for r in res.reports] == ["outward", "inward"]
    assert res.reports[0].rank == 6
    direct = controllability(airframes.hexa_x(tilt_deg=10.0, configuration="outward"), rotor_failures=False)
    assert res.reports[0].lateral_authority == pytest.approx(direct.lateral_authority)


def test_sweep_bad_input_names_the_value():
    with pytest.raises(InputError, match="nan"):
        sweep(tilts=[0.0, float("nan")])
    with pytest.raises(InputError, match="'diagonal'"):
        sweep(tilts=[5.0], schemes=("diagonal",))
    with pytest.raises(InputError, match="'sideways'"):
        sweep(tilts=[5.0], configuration="sideways")
    with pytest.raises(InputError, match="empty"):
        sweep(tilts=[])
    with pytest.raises(InputError, match="95"):
        sweep(tilts=[95.0])
    with pytest.raises(NoHoverError, match="tilt 10 deg"):
        sweep(lambda **kw: airframes.hexa_x(mass=50.0, **kw), tilts=[10.0], schemes=("tangential",))
    with pytest.raises(InputError, match="must return an Airframe"):
        sweep(lambda **kw: None, tilts=[10.0])


def test_report_command_end_to_end(tmp_path):
    out = tmp_path / "rep"
    code = mrctrl_main(["report", "controllability", "--airframe", "hexa_x", "--tilts", "0,10,20", "--scheme", "both",
                     "--out", str(out), "--quiet"])
    assert code == 0
    for name in ("report.md", "summary.json", "summary.csv", "force_maps.png", "torque_maps.png",
                 "lateral_authority.png", "zero_moment_polytope.png", "force_ellipsoids_radial.png",
                 "force_ellipsoids_tangential.png", "torque_ellipsoids.png"):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "summary.json").read_text())["rows"]
    assert [(d["scheme"], d["tilt_deg"]) for d in summary] == [
        (s, t) for s in ("radial", "tangential") for t in (0.0, 10.0, 20.0)]
    for d in summary:
        ref = controllability(airframes.hexa_x(tilt_deg=d["tilt_deg"], scheme=d["scheme"])).to_dict()
        for key in ("rank", "kalman_rank", "actuation", "lateral_authority", "max_force_zero_moment",
                    "force_zonotope_volume", "zero_moment_force_polytope_volume", "rotor_failure"):
            assert d[key] == ref[key], key
    text = (out / "report.md").read_text()
    assert "## Verdict per design" in text and "rank 6 but only" in text and "fully actuated with" in text
    for link in ("force_maps.png", "torque_ellipsoids.png"):
        assert f"]({link})" in text
    assert imread(out / "force_maps.png").shape[1] > 800


def test_report_command_errors(tmp_path, capsys):
    assert mrctrl_main(["report", "controllability", "--tilts", "0,nan", "--out", str(tmp_path), "--quiet"]) == 2
    assert "nan" in capsys.readouterr().err
    assert mrctrl_main(["report", "controllability", "--airframe", "nope", "--out", str(tmp_path), "--quiet"]) == 2
    assert "known presets" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        mrctrl_main(["report", "controllability", "--scheme", "diagonal", "--out", str(tmp_path)])
    with pytest.raises(InputError, match="'x'"):
        cli.parse_tilts("1,x")
    with pytest.raises(UnknownPresetError):
        cli.build_sweep("nope", (0.0,), ("radial",), "inward", progress=False)


def test_report_from_airframe_files(tmp_path):
    layout_file = save_airframe(airframes.hexa_x(tilt_deg=5.0, name="mine"), tmp_path / "mine.toml")
    res, notes = cli.build_sweep(str(layout_file), (0.0, 12.0), ("tangential",), "inward", progress=False)
    assert [r.tilt_deg for r in res.reports] == [0.0, 12.0] and res.reports[1].scheme == "tangential"
    ref = controllability(airframes.hexa_x(tilt_deg=12.0, scheme="tangential"))
    assert res.reports[1].lateral_authority == pytest.approx(ref.lateral_authority, rel=1e-12)
    # explicit rotors: analysed as is, the tilt list does not apply
    explicit = airframes.hexa_x(tilt_deg=9.0, scheme="tangential").replace(layout=None, name="explicit")
    rotor_file = save_airframe(explicit, tmp_path / "explicit.toml")
    out = tmp_path / "rep"
    assert mrctrl_main(["report", "controllability", "--airframe", str(rotor_file), "--tilts", "0,5",
                     "--out", str(out), "--quiet", "--no-figures"]) == 0
    summary = json.loads((out / "summary.json").read_text())["rows"]
    assert len(summary) == 1 and summary[0]["scheme"] == "custom" and summary[0]["rank"] == 6
    assert "do not apply" in (out / "report.md").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text("mass = 1.0\nwings = 2\n")
    with pytest.raises(AirframeError, match="wings"):
        cli.build_sweep(str(bad), (0.0,), ("radial",), "inward", progress=False)


def _has_text(ax):
    return bool(ax.get_title()) and bool(ax.get_xlabel()) and bool(ax.get_ylabel())


def test_figures_have_titles_labels_and_legends(small_sweep):
    for fig in (plot_force_maps(small_sweep), plot_lateral_authority(small_sweep)):
        for ax in fig.axes:
            assert _has_text(ax)
            assert "[" in ax.get_ylabel()  # a unit
        assert any(ax.get_legend() is not None for ax in fig.axes)
    fig = plot_force_ellipsoids([r.airframe for r in small_sweep.by_scheme("tangential")])
    assert len(fig.axes) == 2 and all(ax.get_zlabel() == "$F_z$ [N]" for ax in fig.axes)
    assert fig.get_suptitle()


@pytest.mark.slow
def test_paper_section_default_sweep(tmp_path):
    section = paper_section(tmp_path, progress=False)
    assert section.title == "Controllability against the tilt angle"
    md = section.body
    assert md.startswith("Designs:") and "### Verdict per design" in md
    links = [part.split(")")[0] for part in md.split("](")[1:]]
    assert links and all((tmp_path / link).is_file() for link in links)
    assert "| tangential | 20 |" in md and "| radial (inward) | 20 |" in md
    summary_rows = [line for line in md.splitlines() if line.startswith(("| radial (inward) |", "| tangential |"))]
    assert len(summary_rows) >= 20  # every design of the Table 1 sweep appears in the tables
    assert Path(tmp_path / "force_ellipsoids_radial.png").stat().st_size > 10_000
