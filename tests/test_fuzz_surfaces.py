"""bench/fuzz_surfaces.py (issue 24's regenerated fuzz tables) on a slice of its cases: the script runs, and its
checks hold on every case of the slice (the full tables: bench/README.md)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import fuzz_surfaces  # noqa: E402


def test_every_kind_of_hostile_spec_gets_a_documented_answer(tmp_path):
    cases = fuzz_surfaces.spec_cases()
    picked = cases[::37] + [c for c in cases if c[0] == "structure"]
    assert len({c[0] for c in picked}) == 4
    for i, (klass, name, data) in enumerate(picked):
        (tmp_path / str(i)).mkdir()
        verdict, _, code = fuzz_surfaces.spec_verdict(data, tmp_path / str(i))
        assert not verdict, (klass, name, verdict)
        assert code in (0, 2, 3, 4)


@pytest.mark.parametrize("seed", [0, 1])
def test_hostile_px4_files_are_refused_by_file_and_line_or_load_back(tmp_path, seed):
    for i, (_, name, data) in enumerate(fuzz_surfaces.px4_cases(25, seed)):
        (tmp_path / str(i)).mkdir()
        verdict, _, code = fuzz_surfaces.px4_verdict(data, tmp_path / str(i))
        assert not verdict, (name, verdict)


def test_the_verdicts_catch_a_silent_accept(tmp_path, monkeypatch):
    """The checks can fail: a PX4 reader that writes an airframe which does not load is a silent accept."""
    real = fuzz_surfaces.run_cli

    def broken_import(argv):
        if argv[0] == "import":
            Path(argv[argv.index("--out") + 1]).write_text("mass = -1\n")
            return 0, "", 0.0
        return real(argv)

    monkeypatch.setattr(fuzz_surfaces, "run_cli", broken_import)
    _, _, data = fuzz_surfaces.px4_cases(1, 0)[0]
    verdict, _, _ = fuzz_surfaces.px4_verdict(data, tmp_path)
    assert verdict.startswith("silent accept")
