"""The documentation site's sources (docs/), checked without building it: every public name has an API entry,
every page points to the conventions, the gallery holds the issue's examples, the README is a landing page whose
figure comes from a gallery script. The build itself (``sphinx-build -W``, which executes the gallery and fails
on any broken reference) is a step of ``.ci/run``; the code blocks of the pages run in tests/test_readme.py."""

from __future__ import annotations

import ast
import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PACKAGES = ("mrctrl", "controllers", "analysis")

GALLERY = {
    "plot_01_paper_movement_matrix.py": "the paper's E_B and Table 2",
    "plot_02_rank_and_authority.py": "rank against authority over the tilt",
    "plot_03_zero_moment_polytope.py": "the zero-moment polytope",
    "plot_04_qp_vs_pinv.py": "QP allocation against pinv + clip, saturating",
    "plot_05_rotor_failure.py": "allocation after a rotor failure",
    "plot_06_nmpc_gust.py": "NMPC through a gust",
    "plot_07_ideal_vs_realistic.py": "ideal against realistic plant",
    "plot_08_campaign_ecdf.py": "a small campaign with its ECDF",
    "plot_09_design_pareto.py": "a design search and its Pareto front",
    "plot_10_px4_roundtrip.py": "PX4 export and re-import",
    "plot_11_c_allocator.py": "the C allocator built and called",
}
"""The gallery of issue 25, one script per item."""

TUTORIALS = ("fully-actuated", "own-loop", "choose-controller", "design-to-firmware")


def _api_entries() -> set[str]:
    """Public paths the API pages name: autosummary rows under their ``currentmodule``, and ``py:`` directives."""
    names = set()
    for page in (DOCS / "api").glob("*.rst"):
        module = None
        for line in page.read_text().splitlines():
            m = re.match(r"\.\. (?:py:)?currentmodule:: (\S+)", line)
            if m:
                module = m.group(1)
            m = re.match(r"   ([A-Za-z_]\w*)$", line) or re.match(r"\.\. py:\w+:: ([A-Za-z_]\w*)", line)
            if m and module:
                names.add(f"{module}.{m.group(1)}")
    return names


@pytest.mark.parametrize("package", PACKAGES)
def test_every_public_name_has_an_api_entry(package):
    """``sphinx-build`` fails on the same condition (docs/_ext/mrctrl_docs.py, check_public_api); this finds it
    without a build."""
    missing = sorted(f"{package}.{n}" for n in importlib.import_module(package).__all__
                     if f"{package}.{n}" not in _api_entries())
    assert not missing, f"add to docs/api/{package}.rst: {missing}"


def _pages() -> list[Path]:
    return [p for p in sorted(DOCS.rglob("*.md")) if not str(p.relative_to(DOCS)).startswith(
        ("_build", "auto_examples", "api/generated", "api/modules"))]


def test_every_page_points_to_the_conventions():
    pages = [p for p in _pages() if p.name != "conventions.md"]
    assert len(pages) >= 20, pages
    missing = [str(p.relative_to(ROOT)) for p in pages if "conventions.md" not in p.read_text()]
    missing += [str(p.relative_to(ROOT)) for p in (DOCS / "examples").glob("plot_*.py")
                if ":doc:`/conventions`" not in p.read_text()]
    missing += [str(p.relative_to(ROOT)) for p in (DOCS / "api").glob("*.rst") if "conventions" not in p.read_text()]
    assert not missing, f"pages without a link to the conventions page: {missing}"


def test_every_page_is_in_a_table_of_contents():
    index = (DOCS / "index.md").read_text()
    guide = (DOCS / "guide" / "index.md").read_text()
    tutorials = (DOCS / "tutorials" / "index.md").read_text()
    assert all(re.search(rf"^{t}$", tutorials, flags=re.M) for t in TUTORIALS)
    assert all(p.stem in guide for p in (DOCS / "guide").glob("*.md") if p.stem != "index")
    assert {"tutorials/index", "conventions", "guide/index", "auto_examples/index", "api/index", "contributing"} <= set(
        re.findall(r"^([\w/]+)$", index, flags=re.M))


def test_the_tutorials_exist_one_per_job():
    for name in TUTORIALS:
        text = (DOCS / "tutorials" / f"{name}.md").read_text()
        assert text.startswith("# ") and text.count("```python") >= 1, name


@pytest.mark.parametrize(("script", "topic"), GALLERY.items())
def test_the_gallery_example_exists(script, topic):
    """Each example is a sphinx-gallery script: a title in its docstring, code that draws one figure."""
    path = DOCS / "examples" / script
    tree = ast.parse(path.read_text())
    doc = ast.get_docstring(tree)
    assert doc and re.match(r".+\n=+\n", doc), f"{script}: the docstring starts with a title and its underline"
    source = path.read_text()
    assert "plt.show()" in source or "Figure" in source or "plot_zero_moment_polytope" in source, script
    assert len(source.splitlines()) <= 80, f"{script}: keep the example short"


def test_no_other_gallery_scripts():
    assert {p.name for p in (DOCS / "examples").glob("plot_*.py")} == set(GALLERY)


def test_the_readme_is_a_landing_page():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 250
    assert "## Set-up: two commands" in readme
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", readme)
    assert images == ["docs/_static/readme_figure.png"], images
    assert (ROOT / images[0]).is_file()
    assert "docs/examples/plot_02_rank_and_authority.py" in readme, "the README names its figure's gallery script"
    for link in re.findall(r"\]\((docs/[^)#]+)\)", readme):
        assert (ROOT / link).is_file(), link


def test_the_docs_extra_and_the_build_command():
    import tomllib

    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    names = {re.split(r"[<>=\[ ]", d)[0] for d in extras["docs"]}
    assert {"sphinx", "pydata-sphinx-theme", "myst-parser", "sphinx-gallery"} <= names, names
    assert all(">=" in d for d in extras["docs"]), "every docs requirement has a lower bound"
    command = 'pip install ".[docs]" && sphinx-build -W'
    assert command in (ROOT / "README.md").read_text()
    assert command in (DOCS / "contributing.md").read_text()
    assert "sphinx-build -W" in (ROOT / ".ci" / "run").read_text()
