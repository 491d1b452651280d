"""The main job end to end: `mrctrl paper` writes an index whose every link resolves, with all sections."""

import re

import pytest


@pytest.mark.slow
def test_paper_job_end_to_end(paper_dir):
    out = paper_dir
    index = (out / "index.md").read_text()
    headings = re.findall(r"^## (\d+)\. (.*)$", index, flags=re.M)
    assert [int(n) for n, _ in headings] == [1, 2, 3, 4]
    titles = " ".join(t for _, t in headings).lower()
    for word in ("model", "controllability", "allocation", "mpc"):
        assert word in titles
    links = re.findall(r"\]\(([^)#]+)\)", index)
    assert len([link for link in links if link.endswith(".png")]) >= 10
    missing = [link for link in links if not link.startswith("http") and not (out / link).exists()]
    assert not missing, missing
    assert "3480" in index and "Table 2" in index
