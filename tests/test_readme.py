"""Every code block of README.md runs, in document order of its kind, in a fresh folder.

* ```python blocks are executed (each on its own);
* ```bash blocks are run line by line: ``mrctrl ...`` through the console script's ``main`` (exit code 0, or the
  code named by a trailing ``# exit N`` comment), ``pip install ...`` is what CI itself does and is skipped,
  ``python -m pytest`` is the suite itself (``test_repository`` checks it is what ``.ci/run`` runs) and the main
  job ``mrctrl paper --out paper`` is run and checked by ``tests/test_paper.py``;
* ```toml blocks whose first line is ``# FILE.toml`` are written to that file before every block runs (so a
  command can use them), and must load: an airframe file with ``load_airframe``, a plant file with ``load_plant``,
  a campaign spec (it has ``seeds``) with ``controllers.campaign.load_spec``;
* ```text blocks are synopses and output, not run.

Any other fence (or a bare one) fails, so nothing in the README escapes this test.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
FENCE = re.compile(r"^```([^\n`]*)\n(.*?)^```\s*$", flags=re.M | re.S)
SLOW_COMMANDS = ("mrctrl paper", "mrctrl campaign", "mrctrl design")


def _blocks() -> list[tuple[int, str, str]]:
    """(line number, language, body) of every fenced block."""
    return [(README[: m.start()].count("\n") + 1, m.group(1).strip(), m.group(2)) for m in FENCE.finditer(README)]


BLOCKS = _blocks()


def _toml_files() -> dict[str, str]:
    files = {}
    for _, lang, body in BLOCKS:
        first = body.splitlines()[0].strip() if body.strip() else ""
        if lang == "toml" and re.fullmatch(r"#\s*[\w.-]+\.toml", first):
            files[first.lstrip("#").strip()] = body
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
    for lineno, lang, body in BLOCKS:
        slow = lang == "bash" and any(c in body for c in SLOW_COMMANDS)
        marks = [pytest.mark.slow] if slow else []
        params.append(pytest.param(lineno, lang, body, id=f"README.md:{lineno}:{lang or 'bare'}", marks=marks))
    return params


def test_the_readme_has_blocks_of_every_kind():
    kinds = {lang for _, lang, _ in BLOCKS}
    assert {"python", "bash"} <= kinds, kinds
    assert len(_toml_files()) >= 2, "the README shows an airframe file and a plant file"


@pytest.mark.parametrize(("lineno", "lang", "body"), _params())
def test_readme_block_runs(tmp_path, monkeypatch, capsys, lineno, lang, body):
    assert lang in ("python", "bash", "toml", "text"), (
        f"README.md:{lineno}: fence language {lang!r}; use python, bash, toml (tested) or text (not run)")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    for name, text in _toml_files().items():
        (tmp_path / name).write_text(text, encoding="utf-8")
    if lang == "python":
        exec(compile(body, f"<README.md:{lineno}>", "exec"), {"__name__": "__readme__"})
    elif lang == "bash":
        _run_bash(lineno, body)
    elif lang == "toml":
        _check_toml(lineno, body, tmp_path)


def _run_bash(lineno: int, body: str) -> None:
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
        assert argv[0] == "mrctrl", f"README.md:{lineno}: only mrctrl commands are run here, got {argv}"
        try:
            code = main(argv[1:])
        except SystemExit as exc:  # argparse: --help, --version, usage errors
            code = exc.code if isinstance(exc.code, int) else 2
        assert code == expected, f"README.md:{lineno}: {shlex.join(argv)} exited {code}, expected {expected}"
        ran += 1
    return None if ran or "pytest" in body else pytest.fail(f"README.md:{lineno}: a bash block with no command")


def _check_toml(lineno: int, body: str, folder: Path) -> None:
    import tomllib

    data = tomllib.loads(body)
    first = body.splitlines()[0].strip()
    assert re.fullmatch(r"#\s*[\w.-]+\.toml", first), f"README.md:{lineno}: a toml block starts with '# FILE.toml'"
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
