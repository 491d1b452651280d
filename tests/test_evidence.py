"""The stored evidence of the paper's real-vehicle subsection (controllers.mpc.evidence): the per-cell summary
against hand-computed statistics, its file round trip with schema, and the stored file the paper renders."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from controllers.mpc.evidence import KIND, NMPC, evidence_lines, load_evidence, summarise, write_evidence
from mrctrl.errors import InputError


def _table() -> pd.DataFrame:
    rows = []
    for seed in range(10):
        rows.append(("flat", "hover", NMPC, "completed", 0.01 * (1 + seed)))
        rows.append(("flat", "hover", "lqr", "completed", 0.02 * (1 + seed)))
        rows.append(("flat", "hover", "se3", "crashed" if seed == 9 else "completed",
                     np.nan if seed == 9 else 0.015 * (1 + seed)))
    return pd.DataFrame(rows, columns=["airframe", "trajectory", "controller", "outcome", "position_rmse"])


def test_the_summary_matches_hand_computed_statistics():
    (cell,) = summarise(_table())
    nmpc, se3 = cell["controllers"][NMPC], cell["controllers"]["se3"]
    assert nmpc == {"runs": 10, "completed": 10, "median": pytest.approx(0.055), "p90": pytest.approx(0.091)}
    assert se3["completed"] == 9 and se3["p90"] == np.inf  # the crash's missing RMSE counts as infinite
    assert se3["median"] == pytest.approx(0.0825)
    assert cell["ratio"] == pytest.approx(0.055 / 0.0825) and cell["p90_lowest"] is True
    with pytest.raises(InputError, match=r"no column\(s\) \['outcome'\]"):
        summarise(_table().drop(columns="outcome"))


def test_the_evidence_file_round_trips_with_its_schema_and_renders(tmp_path):
    path = write_evidence(tmp_path / "e.json", summarise(_table()), commit="abc1234", date="2026-12-24",
                          specs=["bench/campaigns/x.toml"], command="mrctrl campaign run x.toml")
    doc = load_evidence(path)
    assert doc["kind"] == KIND and doc["schema"] == 1 and doc["commit"] == "abc1234"
    text = "\n".join(evidence_lines(doc))
    assert "| flat | hover | 5.50 / 9.10 (10/10) |" in text and "abc1234" in text and "stored measurement" in text
    assert "8.25 / inf (9/10)" in text  # the infinite p90 (null in the file) renders as inf
    bad = tmp_path / "other.json"
    bad.write_text(json.dumps({"kind": "something-else", "schema": 1}))
    with pytest.raises(InputError, match="is not an mrctrl"):
        load_evidence(bad)


def test_the_stored_evidence_covers_issue_19s_cells():
    doc = load_evidence()
    cells = {(c["airframe"], c["trajectory"]): c for c in doc["cells"]}
    airframes, trajectories = ("flat", "tangential 20", "radial 20"), ("figure8", "lateral", "hover")
    assert set(cells) == {(a, t) for a in airframes for t in trajectories}
    for cell in cells.values():
        assert set(cell["controllers"]) == {NMPC, "lqr", "se3", "lqr+indi", "se3+indi"}
        assert all(s["runs"] >= 20 for s in cell["controllers"].values())
    assert len([line for line in evidence_lines(doc) if line.startswith("| ") and "---" not in line]) == 1 + 9
