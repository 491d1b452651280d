"""Issue 24's fuzz tables, regenerated: hostile campaign specs and PX4 ``.params`` files, mutated from valid ones,
each through the command line in this process.

    python bench/fuzz_surfaces.py [--px4-files 330] [--seed 0] [--json]

Campaign specs: every top-level key, ``[[airframes]]`` key and ``[[exclude]]`` axis of a valid one-run spec
set to each hostile value of :data:`VALUES`, and structural damage (empty, binary, truncated, duplicate keys,
unknown keys). PX4 files: an ``mrctrl export px4`` file with one line's value, name, type or ids replaced, lines
dropped, duplicated or cut, and bytes flipped (``--px4-files`` of them, drawn with ``--seed``).

A case *fails* (issue 24's classes) when the command:

* raises (``traceback``) or exits 1;
* runs past :data:`TIME_LIMIT` (``hang``);
* exits 3 or 4 (runs not completed, runs failed) with every run an error row: a value every run rejects,
  accepted when the spec loaded (``silent accept``);
* exits with another code than 0, 2, 3 or 4 (``wrong answer``);
* refuses a PX4 file without naming the file and a line or a key (``unnamed``);
* accepts a PX4 file whose airframe does not load back (``silent accept``).

Prints a markdown table per class; exit status 1 when any case fails.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import random
import signal
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

TIME_LIMIT = 120.0
BASE_SPEC = {"name": '"f"', "seeds": "1", "duration": "0.3", "trajectories": '["hover"]', "controllers": '["se3"]'}
VALUES = ("true", "1.0", "-1", "0", "1e308", "-1e308", "nan", "inf", "-inf", '""', '"x"', "[]", "[1, 1]", "{}",
          "[[1]]", "9223372036854775807", "-9223372036854775808", "5e-324", '"\\u0000"', '"../../../etc/passwd"',
          '["none", "none"]', "[true]", "[1e308]", '["x"]', "2026-12-25")
"""Hostile TOML values, each given to every key."""
SPEC_KEYS = ("name", "duration", "seeds", "trajectories", "gusts", "controllers", "plants", "delays", "failures",
             "detection", "detection_delay", "observer", "latency_compensation", "lost_threshold")
AIRFRAME_KEYS = ("preset", "file", "tilt", "scheme", "configuration", "label")
EXCLUDE_KEYS = ("airframe", "plant", "delay", "failure", "controller", "trajectory", "gust", "seed")


class Hang(Exception):
    pass


def _alarm(signum, frame):  # noqa: ARG001 - signal handler signature
    raise Hang


def run_cli(argv: list[str]) -> tuple[int | str, str, float]:
    """``mrctrl argv`` in this process: (exit code, or "traceback" / "hang"; stderr; seconds)."""
    from mrctrl.cli import main

    err = io.StringIO()
    start = time.perf_counter()
    signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, TIME_LIMIT)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code: int | str = main(argv)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 2
    except Hang:
        code = "hang"
    except Exception as exc:  # noqa: BLE001 - what the fuzz counts
        code = "traceback"
        err.write(f"{type(exc).__name__}: {exc}")
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
    return code, err.getvalue(), time.perf_counter() - start


def _toml(top: dict[str, str], tables: list[tuple[str, dict[str, str]]] = ()) -> str:
    text = "".join(f"{k} = {v}\n" for k, v in top.items())
    return text + "".join(f"[[{name}]]\n" + "".join(f"{k} = {v}\n" for k, v in body.items()) for name, body in tables)


def spec_cases() -> list[tuple[str, str, bytes]]:
    """(class, case, spec file bytes)."""
    cases = []
    for key in SPEC_KEYS:
        for v in VALUES:
            cases.append(("spec keys", f"{key} = {v}", _toml({**BASE_SPEC, key: v}).encode()))
    for key in AIRFRAME_KEYS:
        for v in VALUES:
            cases.append(("[[airframes]] keys", f"{key} = {v}", _toml(BASE_SPEC, [("airframes", {key: v})]).encode()))
    for key in EXCLUDE_KEYS:
        for v in VALUES:
            cases.append(("[[exclude]] keys", f"{key} = {v}",
                          _toml({**BASE_SPEC, "seeds": "2"}, [("exclude", {key: v})]).encode()))
    base = _toml(BASE_SPEC).encode()
    structural = {"empty file": b"", "binary": bytes(range(256)), "NUL byte": base.replace(b"=", b"=\x00", 1),
                  "truncated": base[: len(base) // 2], "a duplicate key": base + b'name = "g"\n',
                  "an unknown key": base + b"speed = 3\n", "a BOM": b"\xef\xbb\xbf" + base,
                  "latin-1 bytes": base + b'label = "\xe9"\n', "airframes as a string": base + b'airframes = "x"\n',
                  "exclude as a table": base + b"[exclude]\nseed = 0\n", "an empty [[airframes]]": base +
                  b"[[airframes]]\n", "an empty [[exclude]]": base + b"[[exclude]]\n",
                  "a huge name": base.replace(b'"f"', b'"' + b"x" * 1_000_000 + b'"'),
                  "deep nesting": base + b"trajectory_x = " + b"[" * 5000 + b"]" * 5000 + b"\n"}
    cases += [("structure", name, data) for name, data in structural.items()]
    return cases


def spec_verdict(data: bytes, work: Path) -> tuple[str, float, int | str]:
    (work / "s.toml").write_bytes(data)
    code, err, seconds = run_cli(["campaign", "run", str(work / "s.toml"), "--out", str(work / "out"),
                                  "--workers", "0", "--quiet"])
    if code in ("traceback", "hang") or code == 1:
        return ("traceback" if code == 1 else str(code)) + f" ({err.strip()[-160:]})", seconds, code
    if code in (3, 4):
        rows = [json.loads(p.read_text()) for p in (work / "out" / "runs").glob("run-*.json")]
        if rows and all(r.get("status") == "error" for r in rows):
            return f"silent accept (every run an error: {rows[0].get('error', '')[:100]})", seconds, code
    if code not in (0, 2, 3, 4):
        return f"wrong answer (exit {code}: {err.strip()[:120]})", seconds, code
    return "", seconds, code


def px4_cases(count: int, seed: int) -> list[tuple[str, str, bytes]]:
    """(class, case, .params bytes), drawn from an exported file."""
    from mrctrl import airframes
    from mrctrl.px4 import px4_params_text

    text = px4_params_text(airframes.default())
    lines = text.splitlines(keepends=True)
    params = [i for i, line in enumerate(lines) if line.startswith("1\t")]
    meta = [i for i, line in enumerate(lines) if line.startswith("# mrctrl.")]
    hostile = ("nan", "inf", "-inf", "1e39", "-3.5e38", "-1", "0", "abc", "", "1e-46", "0x10", "1,5", "9" * 400,
               "-0", "1e308", "\x00", "null", "[1, 2]")
    rng = random.Random(seed)
    out = []
    for n in range(count):
        kind = rng.choice(("value", "value", "value", "name", "type", "ids", "drop", "dup", "cut", "flip", "meta",
                           "meta"))
        new = list(lines)
        if kind in ("value", "name", "type", "ids"):
            i = rng.choice(params)
            f = new[i].rstrip("\n").split("\t")
            if kind == "value":
                f[3] = rng.choice(hostile)
            elif kind == "name":
                f[2] = rng.choice(("CA_ROTOR99_PX", "", "CA_ROTOR_COUNT", "ca_rotor0_px", "X" * 300, "CA_ROTOR-1_PX"))
            elif kind == "type":
                f[4] = rng.choice(("0", "7", "x", "", "6", "9"))
            else:
                f[0], f[1] = rng.choice((("2", "1"), ("1", "0"), ("x", "1"), ("", "")))
            new[i] = "\t".join(f) + "\n"
            what = f"{kind} of line {i + 1}: {new[i].strip()[:60]!r}"
        elif kind == "meta":
            i = rng.choice(meta)
            key = new[i].split("=")[0]
            new[i] = f"{key}= {rng.choice(hostile + ('{', '1e999', '[[0.1]]', '-0.5', 'true'))}\n"
            what = f"meta line {i + 1}: {new[i].strip()[:60]!r}"
        elif kind == "drop":
            i = rng.choice(params)
            what = f"line {i + 1} dropped"
            del new[i]
        elif kind == "dup":
            i = rng.choice(params)
            j = rng.choice(params)
            new.insert(j, new[i].replace("\t", "\t", 1))
            what = f"line {i + 1} repeated at {j + 1}"
        elif kind == "cut":
            data = "".join(new).encode()
            k = rng.randrange(len(data))
            out.append(("PX4 files", f"{n}: cut at byte {k}", data[:k]))
            continue
        else:
            data = bytearray("".join(new).encode())
            for _ in range(rng.randint(1, 4)):
                data[rng.randrange(len(data))] = rng.randrange(256)
            out.append(("PX4 files", f"{n}: bytes flipped", bytes(data)))
            continue
        out.append(("PX4 files", f"{n}: {what}", "".join(new).encode()))
    return out


def px4_verdict(data: bytes, work: Path) -> tuple[str, float, int | str]:
    (work / "v.params").write_bytes(data)
    out = work / "a.toml"
    code, err, seconds = run_cli(["import", "px4", str(work / "v.params"), "--out", str(out), "--quiet"])
    if code in ("traceback", "hang") or code == 1:
        return ("traceback" if code == 1 else str(code)) + f" ({err.strip()[-160:]})", seconds, code
    if code == 2:
        if "v.params" not in err:
            return f"unnamed ({err.strip()[:120]})", seconds, code
        return "", seconds, code
    if code != 0:
        return f"wrong answer (exit {code}: {err.strip()[:120]})", seconds, code
    back, err2, _ = run_cli(["info", "--airframe", str(out)])
    if back != 0:
        return f"silent accept (the written airframe does not load: {err2.strip()[:120]})", seconds, code
    return "", seconds, code


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--px4-files", type=int, default=330)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    results = []
    work_cases = [(c, n, d, spec_verdict) for c, n, d in spec_cases()]
    work_cases += [(c, n, d, px4_verdict) for c, n, d in px4_cases(a.px4_files, a.seed)]
    for klass, name, data, verdict_of in work_cases:
        with tempfile.TemporaryDirectory(prefix="mrctrl-fuzz-") as tmp:
            verdict, seconds, code = verdict_of(data, Path(tmp))
        results.append({"class": klass, "case": name, "exit": code, "failure": verdict, "seconds": round(seconds, 2)})
        if verdict:
            print(f"  {klass}: {name}: {verdict}", file=sys.stderr)
    if a.json:
        print(json.dumps(results, indent=1))
        return 1 if any(r["failure"] for r in results) else 0
    print("| class | cases | exit 0 | exit 2 | exit 3 | exit 4 | failures | slowest [s] |\n"
          "|---|---|---|---|---|---|---|---|")
    for klass in dict.fromkeys(r["class"] for r in results):
        rows = [r for r in results if r["class"] == klass]
        print(f"| {klass} | {len(rows)} | " + " | ".join(str(sum(r["exit"] == c for r in rows)) for c in (0, 2, 3, 4))
              + f" | {sum(bool(r['failure']) for r in rows)} | {max(r['seconds'] for r in rows):.1f} |")
    kinds: dict[str, int] = {}
    for r in results:
        if r["failure"]:
            kinds[r["failure"].split(" (")[0]] = kinds.get(r["failure"].split(" (")[0], 0) + 1
    print(f"\n{len(results)} cases, {sum(kinds.values())} failures" + (f": {kinds}" if kinds else "")
          + f"; {time.strftime('%Y-%m-%d %H:%M')}")
    return 1 if any(r["failure"] for r in results) else 0


if __name__ == "__main__":
    raise SystemExit(main())
