"""The main job end to end: `mrctrl paper` writes an index whose every link resolves, with all sections."""

import re
from pathlib import Path

import pytest

README_MAIN_COMMAND = "pip install . && mrctrl paper --out paper"
"""The README's first set-up command; tests/test_readme.py leaves its run to this test (the session's paper run,
the ``paper_dir`` fixture of conftest.py, is that command with ``--quiet``)."""


@pytest.mark.slow
def test_paper_job_end_to_end(paper_dir):
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    assert f"```bash\n{README_MAIN_COMMAND}\n```" in readme
    out = paper_dir
    index = (out / "index.md").read_text()
    headings = re.findall(r"^## (\d+)\. (.*)$", index, flags=re.M)
    assert [int(n) for n, _ in headings] == [1, 2, 3, 4, 5, 6, 7, 8]
    titles = " ".join(t for _, t in headings).lower()
    for word in ("model", "controllability", "design", "allocation", "mpc", "rotor loss", "landing", "px4"):
        assert word in titles
    links = re.findall(r"\]\(([^)#]+)\)", index)
    assert len([link for link in links if link.endswith(".png")]) >= 10
    missing = [link for link in links if not link.startswith("http") and not (out / link).exists()]
    assert not missing, missing
    assert "3480" in index and "Table 2" in index
    # issue 19's campaigns, shown from the stored summary and said to be one (controllers.mpc.evidence)
    assert "Real-vehicle control: 20-seed campaigns" in index and "A stored measurement" in index
    # issue 20: the flat Hexa X certifies no loss, so the stored recommended design is flown through its five
    assert "certifies none of the single rotor losses" in index and "5/5 certified losses flight-verified" in index
    # issue 26: every controller lands and flies the mission on the realistic plant; the battery's endurance
    landings = re.findall(r"^\| (land|mission) \| (mpc|lqr|se3) \| (\w+) \|", index, flags=re.M)
    assert len(landings) == 6 and {o for _, _, o in landings} == {"landed"}, landings
    assert "| battery_empty |" in index
