"""The NMPC's switch to a rotor loss by parameters (issue 20): what a flight with the failure detector costs to set
up, and what the controller computes at the switch.

    python bench/bench_reconfiguration.py [--repeats 3]

The recommended design of ``mrctrl design --rotors 6 --max-tilt 30`` (the stored one), NMPC, failure detection
``detect``: the flight needs a controller for every single loss the design survives (5), built before the flight.

* **Set-up**, each in a fresh process: the CPU time of building the failover controller, and of a whole 2 s
  hover with motor 2 lost at 1 s (the compile cache on disk warm, as after a first run; and, once, from an empty
  cache: the CPU time with the compilers', and the libraries compiled), two ways in the same run:
  - ``parametric``: today's :meth:`controllers.mpc.nmpc.NMPC.for_failed_rotors`, which runs the healthy NMPC's
    compiled step with the damaged vehicle's configuration;
  - ``per-loss build``: the NMPC built for each damaged airframe on its own (each generates its step's code,
    which the cache key needs, and loads the library). Before the configuration was a parameter, each loss also
    had code of its own, so a library of its own: on 9a5c783 (a worktree, the same script's flight) the empty
    cache cost 30.8 s CPU and 11 libraries, against 8.5 s and 6 now, and a warm one 3.6-3.7 s against 3.1-3.3 s;
* **At the switch** (ideal plant, parametric): the controller's CPU time per step (``time.thread_time``) at the
  step that switches and the next ones, against the median healthy step and the 20 ms period.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

_CHILD = r"""
import json, statistics, sys, time
t_process = time.process_time()
from controllers.mpc import NMPC
from controllers.tracking import TrackingScenario, run_scenario
from controllers.tracking.paper import stored_design
from mrctrl.plant import parse_fail_rotor

mode = sys.argv[1]
if mode == "per-loss build":  # the failover before: an NMPC built for each damaged airframe on its own
    def separately(self, failed):
        return NMPC(self.airframe.with_failed_rotors(list(failed)), config=self.config, reference=self.reference,
                    observer=self._observer_setting, wind=self.wind, latency=self._latency_setting)
    NMPC.for_failed_rotors = separately
sc = TrackingScenario(airframe=stored_design(), controller="mpc", trajectory="hover", duration=2.0,
                      failures=(parse_fail_rotor("2@1"),), failure_detection="detect", seed=4)
start = time.process_time()
controller = sc.build_controller(sc.reference())
build = time.process_time() - start
res = run_scenario(sc)
log = res.simulation.controller_log
json.dump({"build": build, "process": time.process_time() - t_process, "outcome": res.metrics.outcome,
           "detection": res.metrics.detection_time,
           "healthy_step": statistics.median(e["solve_time"] for e in log if e["t"] < 0.9),
           "around_switch": [(round(e["t"], 3), e["solve_time"]) for e in log if 0.95 <= e["t"] <= 1.25]},
          sys.stdout)
"""


def _child(mode: str, cache: str | None = None) -> dict:
    env = dict(os.environ, **({} if cache is None else {"MRCTRL_CACHE_DIR": cache}))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    out = subprocess.run([sys.executable, "-c", _CHILD, mode], check=True, capture_output=True, text=True, env=env)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    result["with_compilers"] = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    if cache is not None:
        result["libraries"] = len(list(Path(cache).rglob("*.so")))
    return result


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    modes = ("parametric", "per-loss build")
    cold = {mode: _child(mode, tempfile.mkdtemp(prefix="mrctrl-cold-")) for mode in modes}
    for mode in modes:  # warm the disk cache of both forms first
        _child(mode)
    runs: dict[str, list[dict]] = {m: [] for m in modes}
    for _ in range(args.repeats):  # alternating, so that the machine's load falls on both
        for mode in modes:
            runs[mode].append(_child(mode))
    print(f"Set-up of a detecting NMPC failover on the stored design (5 single-loss controllers), fresh process, "
          f"median of {args.repeats} (CPU s):\n")
    print("| | build the failover | whole 2 s run (process) | empty cache: run with compilers | libraries | outcome |")
    print("|---|---|---|---|---|---|")
    for mode in modes:
        b = statistics.median(r["build"] for r in runs[mode])
        w = statistics.median(r["process"] for r in runs[mode])
        print(f"| {mode} | {b:.2f} | {w:.2f} | {cold[mode]['with_compilers']:.1f} | {cold[mode]['libraries']} | "
              f"{runs[mode][0]['outcome']} |")
    ratio = statistics.median(r["build"] for r in runs["parametric"]) / statistics.median(
        r["build"] for r in runs["per-loss build"])
    print(f"\nbuild ratio parametric / per-loss build: {ratio:.3f}")
    r = runs["parametric"][0]
    print(f"\nAt the switch (parametric, detection {1e3 * (r['detection'] or float('nan')):.0f} ms after the loss): "
          f"median healthy step {1e3 * r['healthy_step']:.2f} ms CPU; steps from 0.95 s to 1.25 s (ms CPU):")
    print("  " + ", ".join(f"{t:.2f} s: {1e3 * s:.2f}" for t, s in r["around_switch"]))
    worst = max(s for _, s in r["around_switch"])
    print(f"  worst {1e3 * worst:.2f} ms against the 20 ms period")
    return 0 if worst < 0.02 else 1


if __name__ == "__main__":
    sys.exit(main())
