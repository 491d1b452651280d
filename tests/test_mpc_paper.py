"""The NMPC section of ``mrctrl paper`` (from the session's paper run, ``paper_dir``): its runs, figures and
per-run metrics, the ideal-against-realistic comparison and the spread campaign, read back right."""

from __future__ import annotations

import json
import re

import pandas as pd
import pytest

from controllers.mpc.paper import CAMPAIGN_SEEDS, REALISM_ARMS, REALISM_CONTROLLERS
from mrctrl.outcome import Outcome


def _section(paper_dir) -> str:
    index = (paper_dir / "index.md").read_text()
    m = re.search(r"^## \d+\. Nonlinear MPC.*?$(.*?)(?=^## \d+\.|^---$|\Z)", index, flags=re.M | re.S)
    assert m, "no MPC section in index.md"
    return m.group(1)


@pytest.mark.slow
def test_paper_section_compares_airframes_and_controllers(paper_dir):
    md, folder = _section(paper_dir), paper_dir / "mpc"
    table_rows = [line for line in md.splitlines() if line.startswith("| figure-eight") or
                  line.startswith("| lateral")]
    assert len(table_rows) == 12  # 2 scenarios x 2 airframes x 3 controllers
    for fig in ("mpc_figure8.png", "mpc_lateral.png", "mpc_observer.png", "mpc_realism.png", "mpc_campaign.png"):
        assert (folder / fig).stat().st_size > 5000 and f"](mpc/{fig})" in md
    summary = json.loads((folder / "mpc_summary.json").read_text())
    assert len(summary) == 14
    tilted, flat = summary["lateral_tilted_mpc"], summary["lateral_flat_mpc"]
    assert tilted["reference_attitude_rmse"] < 0.2 * flat["reference_attitude_rmse"]  # the section's full-pose point
    assert flat["attitude_rmse"] < 0.5 * flat["reference_attitude_rmse"]  # the flat one flies its banked target
    no_obs, obs = summary["hover_steady_no_observer"], summary["hover_steady_observer"]
    assert obs["position_rmse"] < no_obs["position_rmse"]
    assert all(m["completed"] and m["fallbacks"] == 0 for m in summary.values())


@pytest.mark.slow
def test_paper_section_ideal_against_realistic_plant(paper_dir):
    md, folder = _section(paper_dir), paper_dir / "mpc"
    doc = json.loads((folder / "mpc_campaigns.json").read_text())
    assert doc["kind"] == "mrctrl-paper-mpc-campaigns" and doc["schema"] == 1
    rows = pd.DataFrame(doc["realism"])
    assert len(rows) == len(REALISM_CONTROLLERS) * len(REALISM_ARMS) and set(rows["status"]) == {"ok"}
    assert set(rows["outcome"]) <= {o.value for o in Outcome}
    table = pd.read_parquet(folder / "campaigns" / "realism" / "results.parquet")
    for ctrl, label in REALISM_CONTROLLERS:
        sel = rows[rows["controller"] == ctrl].set_index(["plant", "delay"])
        ideal, real = sel.loc[("ideal", "none")], sel.loc[("realistic", "measured")]
        assert ideal["outcome"] == "completed"
        assert real["max_position_error"] > 3 * ideal["max_position_error"]  # the ideal plant flatters everyone
        assert len([line for line in md.splitlines() if line.startswith(f"| {label} |")]) == len(REALISM_ARMS)
        assert re.search(rf"^\*\*{re.escape(label)}\*\*: .*(flattered it by a factor|hid the loss)", md, re.M), label
        same = table[(table["controller"] == ctrl) & (table["plant"] == "realistic")]
        assert same["max_position_error"].iloc[0] == pytest.approx(real["max_position_error"], rel=1e-12)
    assert "mrctrl campaign run campaigns/realism.toml --out campaigns/realism" in md
    assert (folder / "campaigns" / "realism.toml").is_file()


@pytest.mark.slow
def test_paper_section_shows_the_spread_of_a_campaign(paper_dir):
    md, folder = _section(paper_dir), paper_dir / "mpc"
    df = pd.read_parquet(folder / "campaigns" / "spread" / "results.parquet")
    assert len(df) == CAMPAIGN_SEEDS * 2 * 3 * 2 and set(df["status"]) == {"ok"}
    groups = json.loads((folder / "mpc_campaigns.json").read_text())["spread"]
    assert len(groups) == 12
    for g in groups:
        sel = df[(df["airframe"] == g["airframe"]) & (df["controller"] == g["controller"]) &
                 (df["plant"] == g["plant"])]
        assert g["runs"] == len(sel) == CAMPAIGN_SEEDS
        assert g["rmse_median"] == pytest.approx(sel["position_rmse"].median(), rel=1e-12)
        assert g["completed"] == int((sel["outcome"] == "completed").sum())
        assert 0 <= g["completed_ci"][0] <= g["completed"] / g["runs"] <= g["completed_ci"][1] <= 1
    rows = [line for line in md.splitlines() if line.startswith("| flat Hexa X |") or
            line.startswith("| tangential 20° |")]
    assert len(rows) == 12 and f"/{CAMPAIGN_SEEDS} [" in rows[0]
    assert "ranks" in md and "mrctrl campaign report campaigns/spread" in md


@pytest.mark.parametrize("custom", [False, True])
def test_the_sections_campaign_specs_load_and_name_the_sections_airframes(tmp_path, custom):
    """Cheap: the two specs the section writes (presets for the paper's Hexa X, airframe files otherwise)."""
    from controllers.campaign import load_spec
    from controllers.mpc.paper import _airframes, _campaign_specs
    from mrctrl import airframes

    base = airframes.get("hexa_x", tilt_deg=10, scheme="radial", mass=2.0) if custom else None
    paths = _campaign_specs(base, tmp_path)
    realism, spread = load_spec(paths["realism"]), load_spec(paths["spread"])
    expected = [af for _, af in _airframes(base)]
    assert [a.airframe for a in spread.airframes] == expected
    assert [a.airframe for a in realism.airframes] == expected[-1:]
    assert len(realism.runs()) == len(REALISM_CONTROLLERS) * len(REALISM_ARMS)
    assert len(spread.runs()) == CAMPAIGN_SEEDS * len(expected) * 3 * 2
    uses_files = all(a.file is not None for a in spread.airframes)
    assert uses_files == custom and (tmp_path / "airframes").is_dir() == custom
