"""Issue 24's hostile inputs, re-run: every case as a user (or an attacker) would give it, through the command
line, with the answer it must get (by hand: ``python bench/hostile_inputs.py [--json]``).

Classes: run options and outcomes (P), campaign specs (S), campaign folders (C), PX4 import and design (X), the
exported C (E). A case *fails* when the command:

* prints a Python traceback or exits 1 (``traceback``);
* runs past its time limit (``hang``);
* exits 0 where the input must be refused (``silent accept``);
* reports a lost vehicle as completed (``lost as completed``);
* gives another exit code or message than the documented one (``wrong answer``);
* leaves an output folder behind after refusing its options (``left a folder``).

Prints a markdown table of the cases per class and their failures; exit status 1 when any case fails.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

TIME_LIMIT = 120.0


@dataclass
class Case:
    klass: str
    name: str
    argv: list[str]
    code: int
    says: str = ""
    setup: Callable[[Path], None] | None = None
    no_folder: str | None = None  # a path (relative to the work folder) that must not exist afterwards
    input: bytes | None = None
    preload: bool = False  # run with the foreign HPIPM / BLASFEO of tests/test_private_hpipm.py in LD_PRELOAD
    check: Callable[[subprocess.CompletedProcess[bytes], Path], str] | None = field(default=None, repr=False)


def _mrctrl(argv: list[str], cwd: Path, stdin: bytes | None = None, preload: list[str] | None = None
            ) -> tuple[subprocess.CompletedProcess[bytes] | None, float]:
    env = {**os.environ, "LD_PRELOAD": " ".join(preload)} if preload else None
    start = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, "-m", "mrctrl", *argv], cwd=cwd, input=stdin, capture_output=True,
                              timeout=TIME_LIMIT, env=env)
    except subprocess.TimeoutExpired:
        return None, time.perf_counter() - start
    return proc, time.perf_counter() - start


HOVER_SPEC = 'name = "h"\nseeds = 1\nduration = 0.3\ntrajectories = ["hover"]\ncontrollers = ["se3"]\n'


def _spec(text: str) -> Callable[[Path], None]:
    def make(work: Path) -> None:
        (work / "s.toml").write_text(textwrap.dedent(text))
    return make


def _campaign_with(hostile: Callable[[Path], None]) -> Callable[[Path], None]:
    """A finished one-run campaign in work/out, then ``hostile(run file path)``."""
    def make(work: Path) -> None:
        (work / "s.toml").write_text(HOVER_SPEC)
        proc, _ = _mrctrl(["campaign", "run", "s.toml", "--out", "out", "--workers", "0", "--quiet"], work)
        assert proc is not None and proc.returncode == 0, proc
        run_file = next((work / "out" / "runs").glob("run-*.json"))
        run_file.unlink()
        hostile(run_file)
    return make


def _runs_as_file(work: Path) -> None:
    _campaign_with(lambda f: None)(work)
    import shutil

    shutil.rmtree(work / "out" / "runs")
    (work / "out" / "runs").write_text("not a folder")


def _others_files(work: Path) -> None:
    (work / "s.toml").write_text(HOVER_SPEC)
    (work / "out").mkdir()
    (work / "out" / "notes.txt").write_text("mine")


def _no_overwrite_advice(proc: subprocess.CompletedProcess[bytes], work: Path) -> str:
    if "--overwrite" in proc.stderr.decode(errors="replace"):
        return "wrong answer (advises --overwrite, which campaign run does not have)"
    return "" if (work / "out" / "notes.txt").read_text() == "mine" else "wrong answer (touched the user's file)"


def _px4(edit: tuple[str, str] | None = None) -> Callable[[Path], None]:
    def make(work: Path) -> None:
        proc, _ = _mrctrl(["export", "px4", "--out", "v.params", "--quiet"], work)
        assert proc is not None and proc.returncode == 0, proc
        if edit is not None:
            name, value = edit
            lines = (work / "v.params").read_text().splitlines()
            lines = [f"1\t1\t{name}\t{value}\t9" if line.startswith(f"1\t1\t{name}\t") else line for line in lines]
            (work / "v.params").write_text("\n".join(lines) + "\n")
    return make


def _lost(proc: subprocess.CompletedProcess[bytes], work: Path) -> str:
    out = work / "o"
    doc = json.loads(((out / "metrics.json") if (out / "metrics.json").exists() else out / "summary.json").read_text())
    if doc["outcome"] == "completed":
        return "lost as completed"
    return "" if doc["outcome"] == "lost" else f"wrong answer (outcome {doc['outcome']})"


def _nul_lines(proc: subprocess.CompletedProcess[bytes], work: Path) -> str:
    cli = work / "c" / "allocate_cli"
    build = subprocess.run(["make", "-s", "-C", str(work / "c"), "CFLAGS=-O1 -Wall -Wextra -Werror"],
                           capture_output=True, text=True)
    if build.returncode != 0:
        return f"wrong answer (does not build with -Werror: {build.stderr.count('warning')} warnings)"
    ans = subprocess.run([str(cli)], input=b"0 0 25\x00 0 0 0\n0 0 25 0 0 0\n", capture_output=True, timeout=60)
    words = [line.split()[-1] for line in ans.stdout.decode().splitlines()]
    return "" if words == ["invalid_input", "optimal"] else f"wrong answer (answers {words})"


def _foreign_hpipm(work: Path) -> list[str]:
    """acados-like libhpipm.so / libblasfeo.so(.0) whose every function exits the process with code 86."""
    sys.path.insert(0, str(ROOT / "tests"))
    from test_private_hpipm import foreign_libraries

    return foreign_libraries(work)


def _no_foreign_call(proc: subprocess.CompletedProcess[bytes], work: Path) -> str:
    return "wrong answer (called the foreign HPIPM)" if b"foreign" in proc.stderr else ""


def cases() -> list[Case]:
    every = [a for m in range(1, 7) for a in ("--fail-rotor", f"{m}@1")]
    track = ["track", "--trajectory", "hover", "--controller", "se3", "--quiet", "--out", "o"]
    run = ["campaign", "run", "s.toml", "--out", "out", "--workers", "0", "--quiet"]
    return [
        # run options and outcomes
        Case("P run options", "--duration 1e308", [*track, "--duration", "1e308"], 2, "plant steps", no_folder="o"),
        Case("P run options", "--duration 5e-324", [*track, "--duration", "5e-324"], 2, "half a plant step",
             no_folder="o"),
        Case("P run options", "--period 1e308", [*track, "--period", "1e308"], 2, "longer than the run", no_folder="o"),
        Case("P run options", "--fail-rotor 1@1e308", [*track, "--fail-rotor", "1@1e308"], 2, "end of the run",
             no_folder="o"),
        Case("P run options", "a motor failing twice", [*track, "--fail-rotor", "1@1", "--fail-rotor", "1@2"], 2,
             "fails twice", no_folder="o"),
        Case("P run options", "a delay longer than the run", [*track, "--duration", "2", "--delay", "20"], 2,
             "not shorter than the run", no_folder="o"),
        Case("P outcomes", "track: every rotor failed, --lost-threshold 1e308 --ground none",
             [*track, "--duration", "3", *every, "--lost-threshold", "1e308", "--ground", "none"], 4, "run lost",
             check=_lost),
        Case("P outcomes", "simulate paper-table2: every rotor failed",
             ["simulate", "--scenario", "paper-table2", *[a.replace("@1", "@0.5") for a in every], "--quiet",
              "--out", "o"], 4, "run lost", check=_lost),
        # campaign specs
        *[Case("S campaign specs", f"duration = {v}", run, 2, "s.toml: duration", setup=_spec(HOVER_SPEC.replace(
            "duration = 0.3", f"duration = {v}")), no_folder="out") for v in ("1e308", "1e30", "1e6", "5e-324")],
        Case("S campaign specs", "delays = [1e308]", run, 2, "s.toml: delays",
             setup=_spec(HOVER_SPEC + "delays = [1e308]\n"), no_folder="out"),
        *[Case("S campaign specs", f"[[exclude]] seed = {v}", run, 2, "exclude[0].seed",
               setup=_spec(HOVER_SPEC.replace("seeds = 1", "seeds = 3") + f"[[exclude]]\nseed = {v}\n"),
               no_folder="out") for v in ("true", "1.0", "[]", "[0, 0]")],
        *[Case("S campaign specs", f"seeds = {v}", run, 2, "runs a campaign may hold",
               setup=_spec(HOVER_SPEC.replace("seeds = 1", f"seeds = {v}")), no_folder="out")
          for v in ("9223372036854775807", "100000000")],
        # campaign folders
        Case("C campaign folders", "a folder where a run file belongs", run, 2, "a folder, not a run file",
             setup=_campaign_with(lambda f: f.mkdir())),
        Case("C campaign folders", "a link to /dev/zero as a run file", run, 2, "a symbolic link",
             setup=_campaign_with(lambda f: f.symlink_to("/dev/zero"))),
        Case("C campaign folders", "a FIFO as a run file", run, 2, "a named pipe",
             setup=_campaign_with(lambda f: os.mkfifo(f))),
        Case("C campaign folders", "runs/ as a file", run, 2, "is not a folder", setup=_runs_as_file),
        Case("C campaign folders", "a folder of other files (no --overwrite advice)", run, 2, "choose another folder",
             setup=_others_files, check=_no_overwrite_advice),
        # PX4 import and design
        Case("X PX4 and design", "CA_ROTOR0_AX = 1e308", ["import", "px4", "v.params", "--out", "a.toml", "--quiet"],
             2, "REAL32 range", setup=_px4(("CA_ROTOR0_AX", "1e308"))),
        Case("X PX4 and design", "CA_ROTOR0_CT = 3.5e38", ["import", "px4", "v.params", "--out", "a.toml", "--quiet"],
             2, "REAL32 range", setup=_px4(("CA_ROTOR0_CT", "3.5e38"))),
        Case("X PX4 and design", "import px4 --out /proc/nope/x.toml",
             ["import", "px4", "v.params", "--out", "/proc/mrctrl-nope/x.toml", "--quiet"], 5,
             "refused a file operation", setup=_px4()),
        *[Case("X PX4 and design", f"design {' '.join(bad)}", ["design", "--rotors", "6", *bad, "--quiet", "--out",
                                                               "d"], 2, "", no_folder="d")
          for bad in (["--max-tilt", "-5"], ["--workers", "-1"], ["--fly-seeds", "0"])],
        # the exported C
        Case("E exported C", "a NUL byte in an allocate_cli line (built with -Werror)",
             ["export", "c", "--allocator", "--out", "c", "--quiet"], 0, check=_nul_lines),
        # another HPIPM in the process
        *[Case("H another HPIPM", f"track --controller mpc --solver {solver}, a foreign HPIPM preloaded",
               ["track", "--trajectory", "figure8", "--controller", "mpc", "--solver", solver, "--duration", "1",
                "--quiet", "--out", "o"], 0, preload=True, check=_no_foreign_call) for solver in ("fast", "sqp")],
    ]


def run_case(case: Case, work: Path) -> tuple[str, float]:
    if case.setup is not None:
        case.setup(work)
    proc, seconds = _mrctrl(case.argv, work, case.input, _foreign_hpipm(work) if case.preload else None)
    if proc is None:
        return "hang", seconds
    err = proc.stderr.decode(errors="replace")
    if "Traceback (most recent call last)" in err or proc.returncode == 1:
        return "traceback", seconds
    if proc.returncode == 0 and case.code != 0:
        return "silent accept", seconds
    if proc.returncode != case.code or (case.says and case.says not in err):
        return f"wrong answer (exit {proc.returncode}: {err.strip()[:120]})", seconds
    if case.no_folder is not None and (work / case.no_folder).exists():
        return "left a folder", seconds
    if case.check is not None:
        try:
            verdict = case.check(proc, work)
        except Exception as exc:  # noqa: BLE001 - a file the check needs is missing or malformed: a wrong answer
            verdict = f"wrong answer ({type(exc).__name__}: {exc})"
        if verdict:
            return verdict, seconds
    return "", seconds


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    results = []
    for case in cases():
        with tempfile.TemporaryDirectory(prefix="mrctrl-hostile-") as tmp:
            verdict, seconds = run_case(case, Path(tmp))
            with contextlib.suppress(OSError):  # a FIFO or a link left in the folder
                for f in Path(tmp).rglob("run-*.json"):
                    f.unlink()
        results.append({"class": case.klass, "case": case.name, "failure": verdict, "seconds": round(seconds, 2)})
        if verdict:
            print(f"  {case.klass}: {case.name}: {verdict}", file=sys.stderr)
    if a.json:
        print(json.dumps(results, indent=1))
    else:
        print("| class | cases | failures | slowest [s] |\n|---|---|---|---|")
        for klass in dict.fromkeys(r["class"] for r in results):
            rows = [r for r in results if r["class"] == klass]
            print(f"| {klass} | {len(rows)} | {sum(bool(r['failure']) for r in rows)} | "
                  f"{max(r['seconds'] for r in rows):.1f} |")
        kinds: dict[str, int] = {}
        for r in results:
            if r["failure"]:
                kind = r["failure"].split(" (")[0]
                kinds[kind] = kinds.get(kind, 0) + 1
        print(f"\n{len(results)} cases, {sum(kinds.values())} failures" + (f": {kinds}" if kinds else "")
              + f"; {time.strftime('%Y-%m-%d %H:%M')}")
    return 1 if any(r["failure"] for r in results) else 0


if __name__ == "__main__":
    raise SystemExit(main())
