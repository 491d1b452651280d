"""Closed-loop simulation speed: the LQR and the geometric SE(3) controller (QP allocator, disturbance observer)
on the 1 kHz plant, 10 s of the figure-eight in moderate Dryden turbulence (seed 1), as Python loop (one
``controller.step`` per 10 ms control period) and as compiled loop (blocks of 100 control periods, law and
plant steps in one compiled call, :mod:`mrctrl.closed_loop`), against the open-loop ``simulate`` of the same
duration (an RpmSchedule: the paper's Table 2 run), all in interleaved rounds of one run.

Times: ``simulate()`` wall time of the whole call (wind sampling included; the controller built beforehand, as
``run_scenario`` does), and ``SimulationResult.wall_time`` (the loop alone); x real time = simulated time /
the whole call. Also: the compile time of a block (a fresh cache folder), the first call in a new process
with a warm cache (the law built and the library loaded), where the compiled run's time goes, and the
agreement of the two loops (largest state difference relative to each state's range).

    python bench/bench_closed_loop.py [--rounds 5] [--airframes flat,tangential,radial] [--duration 10]
                                      [--no-compile-time]

Last: the whole ``run_scenario`` of the issue (controller construction, simulate, metrics) on the default
airframe, both loops.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from controllers import compiled_loop  # noqa: E402
from controllers.geometric import GeometricController  # noqa: E402
from controllers.lqr import LQRController  # noqa: E402
from controllers.tracking import TrackingScenario, run_scenario  # noqa: E402
from mrctrl import airframes, closed_loop  # noqa: E402
from mrctrl.scenarios import paper_table2_schedule  # noqa: E402
from mrctrl.simulation import simulate  # noqa: E402

AIRFRAMES = {"flat": lambda: airframes.default(), "tangential": lambda: airframes.default(tilt_deg=20,
                                                                                          scheme="tangential"),
             "radial": lambda: airframes.default(tilt_deg=20)}
CONTROLLERS = {"lqr": LQRController, "se3": GeometricController}


def closed_run(af, kind: str, loop: str, duration: float, plant: str = "ideal"):
    """(whole simulate() time [s], result, controller) of one run of the scenario's settings. On the ideal plant
    the controller with its defaults; on another, the one ``run_scenario`` builds (latency compensation on) and
    the scenario's plant, delay and ground, as ``run_scenario`` calls ``simulate``."""
    scenario = TrackingScenario(trajectory="figure8", controller=kind, duration=duration, gust="dryden:moderate",
                                seed=1, airframe=af, plant=plant)
    reference = scenario.reference()
    wind = scenario.wind()
    if plant == "ideal":
        ctrl = CONTROLLERS[kind](af, reference)
        kwargs = {"ground": scenario.ground_height()}
    else:
        ctrl = scenario.build_controller(reference)
        kwargs = {"plant": scenario.effective_plant(), "delay": scenario.delay, "ground": scenario.ground_model()}
    t0 = time.perf_counter()
    res = simulate(af, scenario.simulated_duration(), x0=reference.initial_state(), controller=ctrl, wind=wind,
                   seed=1, loop=loop, **kwargs)
    return time.perf_counter() - t0, res, ctrl


def open_run(af, duration: float):
    sched = paper_table2_schedule()
    t0 = time.perf_counter()
    res = simulate(af, duration, rpm_schedule=sched)
    return time.perf_counter() - t0, res


def agreement(a, b) -> float:
    scale = np.maximum(np.abs(a.states).max(axis=0), 1e-3)
    return float(np.max(np.abs(a.states - b.states) / scale))


def compile_times(af, kind: str) -> tuple[float, float]:
    """(first compiled run in a fresh cache folder minus a warm run, first run with a warm disk cache but cold
    in-process caches minus a warm run) [s], over 1 s runs."""
    warm, _, _ = closed_run(af, kind, "compiled", 1.0)
    warm, _, _ = closed_run(af, kind, "compiled", 1.0)
    old = os.environ.get("MRCTRL_CACHE_DIR")
    with tempfile.TemporaryDirectory(prefix="mrctrl-bench-cache-") as tmp:
        os.environ["MRCTRL_CACHE_DIR"] = tmp
        closed_loop._blocks.clear()
        compiled_loop._LAWS.clear()
        try:
            cold, _, _ = closed_run(af, kind, "compiled", 1.0)
        finally:
            if old is None:
                os.environ.pop("MRCTRL_CACHE_DIR")
            else:
                os.environ["MRCTRL_CACHE_DIR"] = old
    closed_loop._blocks.clear()
    compiled_loop._LAWS.clear()
    first, _, _ = closed_run(af, kind, "compiled", 1.0)
    return cold - warm, first - warm


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rounds", type=int, default=5, help="interleaved rounds (median and best kept)")
    p.add_argument("--airframes", default="flat,tangential,radial", help="comma-separated: flat, tangential, radial")
    p.add_argument("--duration", type=float, default=10.0, help="simulated time [s] per run")
    p.add_argument("--no-compile-time", action="store_true", help="skip the compile-time measurement")
    p.add_argument("--plant", default="ideal", help="ideal (default) or realistic: the closed loops' plant (the "
                                                     "open loop stays the ideal one, the issue's baseline)")
    args = p.parse_args()
    names = [a for a in args.airframes.split(",") if a]
    print(f"# closed-loop bench: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, load "
          f"{os.getloadavg()[0]:.2f}; {args.duration:g} s figure-eight, dryden:moderate seed 1, {args.rounds} rounds, "
          f"{args.plant} plant")
    af0 = AIRFRAMES["flat"]()
    for name in names:  # build, compile and load everything once
        for kind in CONTROLLERS:
            closed_run(AIRFRAMES[name](), kind, "compiled", 1.0, args.plant)
    open_run(af0, args.duration)

    times: dict[tuple[str, str, str], list[float]] = {}
    loops: dict[tuple[str, str, str], list[float]] = {}
    blocks: dict[tuple[str, str], list[float]] = {}
    agree: dict[tuple[str, str], float] = {}
    opened: list[float] = []
    for _ in range(args.rounds):
        dt, _ = open_run(af0, args.duration)
        opened.append(dt)
        for name in names:
            af = AIRFRAMES[name]()
            for kind in CONTROLLERS:
                results = {}
                for loop in ("python", "compiled"):
                    dt, res, _ = closed_run(af, kind, loop, args.duration, args.plant)
                    times.setdefault((name, kind, loop), []).append(dt)
                    loops.setdefault((name, kind, loop), []).append(res.wall_time)
                    results[loop] = res
                    assert res.loop == loop, res.loop_note
                blocks.setdefault((name, kind), []).append(
                    sum(e["solve_time"] for e in results["compiled"].controller_log))
                agree[(name, kind)] = max(agree.get((name, kind), 0.0), agreement(results["python"],
                                                                                   results["compiled"]))
    t_open = statistics.median(opened)
    print(f"\nopen loop (RpmSchedule, Table 2 schedule), {args.duration:g} s: median {t_open * 1e3:.2f} ms "
          f"(best {min(opened) * 1e3:.2f} ms) = {args.duration / t_open:.0f}x real time\n")
    print("| airframe | controller | loop | simulate() median [ms] | best [ms] | x real time (median) | "
          "loop only [ms] | vs open loop | speed-up | compiled blocks [ms] | agreement |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name in names:
        for kind in CONTROLLERS:
            med_py = statistics.median(times[(name, kind, "python")])
            for loop in ("python", "compiled"):
                ts = times[(name, kind, loop)]
                med = statistics.median(ts)
                extra = (f"{statistics.median(blocks[(name, kind)]) * 1e3:.2f}", f"{agree[(name, kind)]:.1e}") \
                    if loop == "compiled" else ("", "")
                print(f"| {name} | {kind} | {loop} | {med * 1e3:.1f} | {min(ts) * 1e3:.1f} | "
                      f"{args.duration / med:.0f} | {statistics.median(loops[(name, kind, loop)]) * 1e3:.1f} | "
                      f"{med / t_open:.1f}x | {med_py / med:.1f}x | {extra[0]} | {extra[1]} |")
    # the whole tracking run of the issue (controller construction, simulate, metrics), default airframe
    print("\n| run_scenario (default airframe) | loop | median [ms] | x real time |")
    print("|---|---|---|---|")
    for kind in CONTROLLERS:
        scenario = TrackingScenario(trajectory="figure8", controller=kind, duration=args.duration,
                                    gust="dryden:moderate", seed=1)
        whole: dict[str, list[float]] = {"python": [], "compiled": []}
        for _ in range(args.rounds):
            for loop in whole:
                t0 = time.perf_counter()
                run_scenario(scenario, loop=loop)
                whole[loop].append(time.perf_counter() - t0)
        for loop, ts in whole.items():
            med = statistics.median(ts)
            print(f"| {kind} | {loop} | {med * 1e3:.1f} | {args.duration / med:.0f} |")
    if not args.no_compile_time:
        print("\n| airframe | controller | compile (fresh cache) [s] | first call, warm disk cache [s] |")
        print("|---|---|---|---|")
        for name in names:
            for kind in CONTROLLERS:
                cold, first = compile_times(AIRFRAMES[name](), kind)
                print(f"| {name} | {kind} | {cold:.2f} | {first:.3f} |")


if __name__ == "__main__":
    main()
