"""Every code block of README.md and of the documentation's Markdown pages (docs/**/*.md) runs, each in a fresh
folder.

* ```python blocks are executed (each on its own);
* ```bash blocks are run line by line: ``mrctrl ...`` through the console script's ``main`` (exit code 0, or the
  code named by a trailing ``# exit N`` comment), ``pip install ...`` is what CI itself does and is skipped,
  ``python -m pytest`` is the suite itself (``test_repository`` checks it is what ``.ci/run`` runs) and the main
  job ``mrctrl paper --out paper`` is run and checked by ``tests/test_paper.py``;
* ```toml blocks whose first line is ``# FILE.toml`` are written to that file before every block runs, whatever
  page they are on (so a command can use them), and must load: an airframe file with ``load_airframe``, a plant
  file with ``load_plant``, a campaign spec (it has ``seeds``) with ``controllers.campaign.load_spec``;
* ```text blocks are synopses and output, not run.

Any other fence (or a bare one) fails, so nothing on these pages escapes this test. MyST directives on the docs
pages use ``:::`` fences, which are not code.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FENCE = re.compile(r"^```([^\n`]*)\n(.*?)^```\s*$", flags=re.M | re.S)
SLOW_COMMANDS = ("mrctrl paper", "mrctrl campaign", "mrctrl design")
GENERATED = ("docs/_build", "docs/auto_examples", "docs/api/generated", "docs/api/modules")


def markdown_pages() -> list[Path]:
    """README.md and every Markdown page of the documentation, build output aside."""
    docs = [p for p in sorted((ROOT / "docs").rglob("*.md"))
            if not str(p.relative_to(ROOT)).startswith(GENERATED)]
    return [ROOT / "README.md", *docs]


def _blocks() -> list[tuple[str, int, str, str]]:
    """(page, line number, language, body) of every fenced block of every page."""
    blocks = []
    for page in markdown_pages():
        text = page.read_text(encoding="utf-8")
        name = str(page.relative_to(ROOT))
        blocks += [(name, text[: m.start()].count("\n") + 1, m.group(1).strip(), m.group(2))
                   for m in FENCE.finditer(text)]
    return blocks


BLOCKS = _blocks()


def _toml_files() -> dict[str, str]:
    files: dict[str, str] = {}
    for page, lineno, lang, body in BLOCKS:
        first = body.splitlines()[0].strip() if body.strip() else ""
        if lang == "toml" and re.fullmatch(r"#\s*[\w.-]+\.toml", first):
            name = first.lstrip("#").strip()
            assert name not in files or files[name] == body, f"{page}:{lineno}: a second, different {name}"
            files[name] = body
    return files


def _commands(body: str) -> list[tuple[list[str], int]]:
    """The shell lines of a bash block as argv lists (continuations joined, comments dropped)."""
    commands = []
    for line in body.replace("\\\n", " ").splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        expected = 0
        m = re.search(r"#\s*exit\s+(\d+)\s*$", line)
        if m:
            expected = int(m.group(1))
        argv: list[str] = []
        for token in [*shlex.split(line, comments=True), "&&"]:
            if token == "&&":
                if argv:
                    commands.append((argv, expected))
                argv = []
            else:
                argv.append(token)
    return commands


def _params():
    params = []
    for page, lineno, lang, body in BLOCKS:
        slow = lang == "bash" and any(c in body for c in SLOW_COMMANDS)
        marks = [pytest.mark.slow] if slow else []
        params.append(pytest.param(page, lineno, lang, body, id=f"{page}:{lineno}:{lang or 'bare'}", marks=marks))
    return params


def test_the_readme_has_blocks_of_every_kind():
    kinds = {lang for page, _, lang, _ in BLOCKS if page == "README.md"}
    assert {"python", "bash"} <= kinds, kinds
    names = _toml_files()
    assert len(names) >= 2, "the docs show an airframe file and a plant file"
    assert {"my_hexa.toml", "heavy_lag.toml"} <= set(names), sorted(names)


def test_every_docs_page_is_collected():
    """The pages of the user guide and the tutorials are all here (a page outside docs/ would not be)."""
    pages = {str(p.relative_to(ROOT)) for p in markdown_pages()}
    assert "docs/conventions.md" in pages and "docs/tutorials/own-loop.md" in pages, sorted(pages)
    assert len([p for p in pages if p.startswith("docs/guide/")]) >= 15, sorted(pages)


@pytest.mark.parametrize(("page", "lineno", "lang", "body"), _params())
def test_readme_block_runs(tmp_path, monkeypatch, capsys, page, lineno, lang, body):
    where = f"{page}:{lineno}"
    assert lang in ("python", "bash", "toml", "text"), (
        f"{where}: fence language {lang!r}; use python, bash, toml (tested) or text (not run); MyST directives "
        f"take ':::' fences")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    for name, text in _toml_files().items():
        (tmp_path / name).write_text(text, encoding="utf-8")
    if lang == "python":
        exec(compile(body, f"<{where}>", "exec"), {"__name__": "__readme__"})
    elif lang == "bash":
        _run_bash(where, body)
    elif lang == "toml":
        _check_toml(where, body, tmp_path)


def _run_bash(where: str, body: str) -> None:
    from mrctrl.cli import main

    ran = 0
    for argv, expected in _commands(body):
        if argv[:2] == ["pip", "install"]:
            continue
        if argv[:3] == ["python", "-m", "pytest"]:
            continue
        if argv == ["mrctrl", "paper", "--out", "paper"]:  # the main job: tests/test_paper.py runs and checks it
            from test_paper import README_MAIN_COMMAND

            assert shlex.join(argv) in README_MAIN_COMMAND
            ran += 1
            continue
        assert argv[0] == "mrctrl", f"{where}: only mrctrl commands are run here, got {argv}"
        try:
            code = main(argv[1:])
        except SystemExit as exc:  # argparse: --help, --version, usage errors
            code = exc.code if isinstance(exc.code, int) else 2
        assert code == expected, f"{where}: {shlex.join(argv)} exited {code}, expected {expected}"
        ran += 1
    return None if ran or "pytest" in body else pytest.fail(f"{where}: a bash block with no command")


def _check_toml(where: str, body: str, folder: Path) -> None:
    import tomllib

    data = tomllib.loads(body)
    first = body.splitlines()[0].strip()
    assert re.fullmatch(r"#\s*[\w.-]+\.toml", first), f"{where}: a toml block starts with '# FILE.toml'"
    path = folder / first.lstrip("#").strip()
    if "seeds" in data:
        from controllers.campaign import load_spec

        load_spec(path)
    elif "mass" in data:  # an airframe (it may carry a [motor] table too)
        from mrctrl.airframe_io import load_airframe

        load_airframe(path)
    else:
        from mrctrl.plant import load_plant

        load_plant(path)
