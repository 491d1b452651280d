"""A user's own reference (issue 21, 'bring your own reference'): tabulated arrays or a CSV file get the metrics,
the outcomes and the plots of a built-in one, in ``TrackingScenario``, ``mrctrl track`` and campaigns."""

from __future__ import annotations

import json

import numpy as np
import pytest

from controllers.campaign import load_spec, run_campaign
from controllers.tracking import TrackingScenario, run_scenario
from mrctrl.cli import main
from mrctrl.errors import InputError
from mrctrl.references import Circle
from mrctrl.tabulated import TabulatedReference, load_reference_csv


def _csv(path, t, xyz, yaw=None, extra=""):
    cols = ["t [s]", "x [m]", "y [m]", "z [m]"] + (["yaw [rad]"] if yaw is not None else [])
    rows = [",".join(cols)]
    for i, ti in enumerate(t):
        vals = [ti, *xyz[i]] + ([yaw[i]] if yaw is not None else [])
        rows.append(",".join(f"{v:.12g}" for v in vals))
    path.write_text("\n".join(rows) + "\n" + extra)
    return path


def test_a_tabulated_circle_is_the_circle_between_its_rows():
    circle = Circle(radius=1.0, period=8.0, ramp=2.0)
    t = np.linspace(0.0, 10.0, 201)
    table = TabulatedReference(t, circle.sample(t).position, yaw=np.zeros(t.size))
    fine = np.linspace(0.5, 9.5, 977)  # between the rows
    a, b = table.sample(fine), circle.sample(fine)
    np.testing.assert_allclose(a.position, b.position, atol=2e-6)
    np.testing.assert_allclose(a.velocity, b.velocity, atol=2e-4)  # the spline's derivative
    np.testing.assert_allclose(a.acceleration, b.acceleration, atol=2e-2)
    after = table.sample(np.array([12.0]))
    np.testing.assert_allclose(after.position[0], circle.sample(np.array([10.0])).position[0], atol=1e-12)
    assert np.all(after.velocity == 0) and table.suggested_duration == 10.0


def test_the_csv_reader_names_the_row_and_column(tmp_path):
    t = np.linspace(0, 2, 5)
    good = _csv(tmp_path / "ok.csv", t, np.zeros((5, 3)), yaw=0.1 * t)
    ref = load_reference_csv(good)
    assert ref.label == "ok.csv" and ref.sample(np.array([1.0])).euler[0, 2] == pytest.approx(0.1)
    with pytest.raises(InputError, match=r"bad\.csv:4: column 'x': 'oops' is not a number"):
        (tmp_path / "bad.csv").write_text("t,x,y,z\n0,0,0,0\n1,0,0,0\n2,oops,0,0\n")
        load_reference_csv(tmp_path / "bad.csv")
    with pytest.raises(InputError, match=r"unknown column\(s\) \['yw'\] \(did you mean 'yaw'\?\)"):
        (tmp_path / "col.csv").write_text("t,x,y,z,yw\n0,0,0,0,0\n1,0,0,0,0\n")
        load_reference_csv(tmp_path / "col.csv")
    with pytest.raises(InputError, match="strictly increasing; row 2"):
        (tmp_path / "back.csv").write_text("t,x,y,z\n0,0,0,0\n1,0,0,0\n0.5,0,0,0\n")
        load_reference_csv(tmp_path / "back.csv")
    with pytest.raises(InputError, match="give all of vx, vy, vz or none"):
        (tmp_path / "v.csv").write_text("t,x,y,z,vx\n0,0,0,0,0\n1,0,0,0,0\n")
        load_reference_csv(tmp_path / "v.csv")


def test_an_own_reference_gets_metrics_and_an_honest_outcome(tmp_path):
    t = np.linspace(0.0, 4.0, 41)
    smooth = TabulatedReference(t, np.column_stack([0.5 * (1 - np.cos(np.pi * t / 4)), 0 * t, 0 * t]),
                                label="my move")
    m = run_scenario(TrackingScenario(trajectory=smooth, controller="lqr")).metrics
    assert m.outcome == "completed" and m.position_rmse < 0.02 and m.duration == pytest.approx(4.0)
    # the reference jumps 190 m away: plain simulate would say "completed"; the scenario says tracking lost
    jump = TabulatedReference([0.0, 1.0, 1.001, 3.0], [[0, 0, 0], [0, 0, 0], [190, 0, 0], [190, 0, 0]])
    lost = run_scenario(TrackingScenario(trajectory=jump, controller="se3", lost_threshold=5.0)).metrics
    assert lost.outcome in ("tracking_lost", "diverged", "crashed") and lost.run_outcome.severity.value == "failed"
    with pytest.raises(InputError, match="object with sample"):
        TrackingScenario(trajectory=42)


def test_track_and_campaigns_take_a_reference_file(tmp_path, capsys):
    t = np.linspace(0.0, 3.0, 31)
    path = _csv(tmp_path / "move.csv", t, np.column_stack([0.3 * t / 3, 0 * t, 0.1 * t / 3]))
    out = tmp_path / "run"
    assert main(["track", "--trajectory", str(path), "--controller", "se3", "--quiet", "--out", str(out)]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["scenario"]["trajectory"] == str(path) and doc["outcome"] == "completed"
    assert (out / "position.png").is_file()
    spec = tmp_path / "s.toml"
    spec.write_text('seeds = 1\ntrajectories = ["move.csv", "hover"]\ncontrollers = ["lqr"]\nduration = 1.0\n')
    runs = load_spec(spec).runs()
    assert [r.axes["trajectory"] for r in runs] == ["move.csv", "hover"]
    assert "trajectory_sha256" in runs[0].params and "--trajectory move.csv" in runs[0].command
    done = run_campaign(spec, tmp_path / "camp", workers=0, progress=False)
    assert done.ok and done.executed == 2
    _csv(path, t, np.column_stack([0.3 * t / 3, 0 * t, 0.2 * t / 3]))  # an edited reference file re-runs its runs
    assert load_spec(spec).runs()[0].params_sha256 != runs[0].params_sha256
    spec.write_text('seeds = 1\ntrajectories = ["nope.csv"]\n')
    with pytest.raises(InputError, match=r"trajectories\[0\]: cannot read the reference file"):
        load_spec(spec)
