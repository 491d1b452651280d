"""C export of the NMPC step vs the Python NMPC (run by hand: ``python bench/bench_export_mpc_c.py [--quick]``).

Hexa X (the flat default airframe), figure-eight, N = 20 (``--horizons``), dt = 0.05 s, 50 Hz control period,
disturbance observer, moderate Dryden turbulence. The export's check data are a 12 s closed loop of the Python
NMPC on the plant (600 steps; 4 s with ``--quick``), and every timing replays exactly those measurements from a
reset controller, in interleaved rounds of the same run:

* C: ``mpc_bench`` -- a C loop calling ``<prefix>_step`` (observer, RTI, fallback logic) on every measurement,
  5 repeats, each call timed (median over all calls);
* C through ctypes: :class:`controllers.export_mpc_c.CompiledMPC.step` (the same library called from Python,
  the per-call time of the ctypes call and of the whole Python method);
* Python: :meth:`controllers.mpc.NMPC.step` (observer, checks, the compiled step, the result object) and the
  compiled call inside it alone (``MPCResult.solver_time``).

The C and Python commands are compared on the replay (max |u_c - u_py| / omega_max^2). Per figure the best
round's median is kept. Prints a markdown table (``--json`` for machine output).
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from controllers.export_c import missing_build_tools  # noqa: E402
from controllers.export_mpc_c import export_mpc_c  # noqa: E402
from controllers.mpc import NMPC  # noqa: E402
from mrctrl import airframes  # noqa: E402
from mrctrl.references import FigureEight  # noqa: E402

PERIOD, DT = 0.02, 0.05
GUST = "dryden:moderate"


def _rows(export) -> list[tuple[float, np.ndarray]]:
    rows = []
    for line in (export.out_dir / "check" / "inputs.txt").read_text().splitlines():
        v = np.array([float(s) for s in line.split()])
        rows.append((float(v[0]), v[1:14]))
    return rows


def c_times(export, repeats: int) -> dict:
    with (export.out_dir / "check" / "inputs.txt").open() as fh:
        proc = subprocess.run([str(export.bench_program), str(repeats)], stdin=fh, capture_output=True, text=True,
                              check=True)
    return json.loads(proc.stdout)


def ctypes_times(export, rows) -> tuple[float, float, np.ndarray]:
    """(median ctypes call [s], median CompiledMPC.step [s], commands (steps, n))."""
    c = export.load()
    c.reset()
    call, whole, U = np.empty(len(rows)), np.empty(len(rows)), []
    clock = time.perf_counter
    for i, (t, x) in enumerate(rows):
        t0 = clock()
        r = c.step(t, x)
        whole[i] = clock() - t0
        call[i] = r.solve_time
        U.append(r.omega_squared)
    return float(np.median(call)), float(np.median(whole)), np.array(U)


def python_times(mpc: NMPC, rows) -> tuple[float, float, np.ndarray]:
    """(median NMPC.step [s], median compiled call inside it [s], commands (steps, n))."""
    mpc.reset()
    whole, inner, U = np.empty(len(rows)), np.empty(len(rows)), []
    clock = time.perf_counter
    for i, (t, x) in enumerate(rows):
        t0 = clock()
        r = mpc.step(t, x)
        whole[i] = clock() - t0
        inner[i] = r.solver_time
        U.append(r.omega_squared)
    mpc.reset()
    return float(np.median(whole)), float(np.median(inner)), np.array(U)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="a 4 s closed loop and 2 rounds")
    parser.add_argument("--horizons", default="20", help="comma-separated horizons N (default 20)")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved timing rounds (best kept)")
    parser.add_argument("--cflags", default="-O2", help="CFLAGS of the C build (default -O2)")
    parser.add_argument("--out", type=Path, default=None, help="folder for the exports (default: a temp folder)")
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--motor-model", action="store_true",
                        help="the NMPC with motor states (MPCConfig.motor_model: 18 states on the hexarotor)")
    args = parser.parse_args()
    missing = missing_build_tools()
    if missing:
        sys.exit(f"bench_export_mpc_c: {missing}")
    duration = 4.0 if args.quick else 12.0
    rounds = 2 if args.quick else args.rounds
    af = airframes.default()
    tmp = tempfile.TemporaryDirectory() if args.out is None else None
    root = Path(tmp.name) if tmp else args.out
    results = []
    for N in (int(h) for h in args.horizons.split(",")):
        t0 = time.perf_counter()
        mpc = NMPC(af, horizon=N, dt=DT, reference=FigureEight(), control_period=PERIOD, observer=True, recovery=(),
                   motor_model=args.motor_model)
        nmpc_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        export = export_mpc_c(mpc, root / f"N{N}", check_duration=duration, check_wind=GUST)
        export_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        export.build(bench=True, cflags=args.cflags)
        build_s = time.perf_counter() - t0
        check = export.check(cflags=args.cflags)
        rows = _rows(export)
        best = {"c": np.inf, "ctypes_call": np.inf, "ctypes_step": np.inf, "py_step": np.inf, "py_call": np.inf}
        c_report: dict = {}
        err = 0.0
        for _ in range(rounds):
            c_report = c_times(export, 5)
            best["c"] = min(best["c"], c_report["us_per_call_median"] * 1e-6)
            call, whole, U_c = ctypes_times(export, rows)
            best["ctypes_call"], best["ctypes_step"] = min(best["ctypes_call"], call), min(best["ctypes_step"], whole)
            py, inner, U_py = python_times(mpc, rows)
            best["py_step"], best["py_call"] = min(best["py_step"], py), min(best["py_call"], inner)
            err = max(err, float(np.max(np.abs(U_c - U_py))) / export.omega_max_squared)
        results.append({
            "horizon": N, "steps": len(rows), "c_step_us": best["c"] * 1e6,
            "c_step_p99_us": c_report["us_per_call_p99"], "ctypes_call_us": best["ctypes_call"] * 1e6,
            "ctypes_step_us": best["ctypes_step"] * 1e6, "python_nmpc_step_us": best["py_step"] * 1e6,
            "python_compiled_call_us": best["py_call"] * 1e6, "ratio_python_step_over_c": best["py_step"] / best["c"],
            "ratio_python_call_over_c": best["py_call"] / best["c"], "max_error_of_omega_max_squared": err,
            "status_counts_c": {k: v for k, v in c_report["status_counts"].items() if v},
            "workspace_bytes": export.workspace_bytes, "workspace_peak": c_report["workspace_peak"],
            "nmpc_build_s": nmpc_s, "export_s": export_s, "make_s": build_s, "make_check": check,
            "cflags": args.cflags})
    if args.json:
        print(json.dumps({"machine": platform.platform(), "python": platform.python_version(), "rows": results},
                         indent=2))
    else:
        print(f"C export of the NMPC step vs the Python NMPC, {af.name}, figure-eight, {GUST}, dt = {DT} s, "
              f"period {PERIOD} s, {results[0]['steps']} steps replayed, {rounds} interleaved rounds, CFLAGS "
              f"{args.cflags}, {platform.machine()}\n")
        print("| N | C step [us] | C p99 [us] | ctypes call [us] | Python NMPC.step [us] | Python compiled call [us] | "
              "NMPC.step / C | compiled call / C | max abs(u_c - u_py) / omega_max^2 | HPIPM workspace [KiB] | "
              "export [s] | make [s] |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|")
        for r in results:
            print(f"| {r['horizon']} | {r['c_step_us']:.0f} | {r['c_step_p99_us']:.0f} | {r['ctypes_call_us']:.0f} | "
                  f"{r['python_nmpc_step_us']:.0f} | {r['python_compiled_call_us']:.0f} | "
                  f"{r['ratio_python_step_over_c']:.2f}x | {r['ratio_python_call_over_c']:.2f}x | "
                  f"{r['max_error_of_omega_max_squared']:.2g} | {r['workspace_bytes'] / 1024:.0f} | "
                  f"{r['export_s']:.1f} | {r['make_s']:.1f} |")
        for r in results:
            print(f"\nN = {r['horizon']}: C statuses {r['status_counts_c']}; HPIPM workspace peak "
                  f"{r['workspace_peak']} of {r['workspace_bytes']} bytes; {r['make_check']}")
    if tmp:
        tmp.cleanup()


if __name__ == "__main__":
    main()
