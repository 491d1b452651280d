"""Benchmark: campaign throughput on 1 and 2 Dask workers, and the scheduling overhead per run.

In one session, alternating 1 / 2 / 1 / 2 workers (paired ratios), each on a warm LocalCluster (started,
warmed up and primed by a small campaign before the clock starts):

* throughput: a campaign of real runs (figure-eight under moderate Dryden, MPC / LQR / SE(3) on the flat and
  the 20 deg tangential Hexa X, ``--duration`` s each, default 4 s as in the issue's example spec; ``--plant
  realistic`` for the realistic plant) in runs per minute, and the ratio 2 workers / 1 worker (target >= 1.7 on
  2 cores);
* overhead: a campaign of trivially short runs (hover, SE(3), 10 ms simulated: the run itself is a few ms)
  on 2 workers; overhead per run = (wall time x workers - sum of the runs' own wall times) / runs, which is
  what the campaign machinery (scheduling, result transfer, the fsynced per-run file, the table) adds to
  each run, compared with the mean wall time of a 4 s run (target < 5 %).

Other processes on the machine slow the 2-worker campaign most (the second worker has no free core): the
foreign CPU time during each measurement is printed (system busy time minus this process tree's).
``--wait-quiet S`` waits up to S seconds before each pair until the machine's CPUs are less than 10 % busy.
Run by hand:  python bench/bench_campaign.py [--duration 4] [--seeds 4] [--repeats 2] [--wait-quiet 300]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout without installing


def _busy() -> tuple[float, float]:
    """(system busy CPU s, this process tree's CPU s) now."""
    import psutil

    t = psutil.cpu_times()
    busy = t.user + t.system + getattr(t, "nice", 0.0) + getattr(t, "irq", 0.0) + getattr(t, "softirq", 0.0)
    me = psutil.Process()
    own = sum(sum(p.cpu_times()[:2]) for p in [me, *me.children(recursive=True)])
    return busy, own


def wait_quiet(limit: float) -> str:
    """Wait up to ``limit`` s until the CPUs are < 10 % busy (over 2 s); returns what was seen."""
    import psutil

    t0 = time.monotonic()
    busy = psutil.cpu_percent(interval=2)
    while busy >= 10 and time.monotonic() - t0 < limit:
        busy = psutil.cpu_percent(interval=2)
    return f"CPU {busy:.0f} % busy before the pair (waited {time.monotonic() - t0:.0f} s)"


def _spec(folder: Path, name: str, text: str) -> Path:
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


def throughput_spec(duration: float, seeds: int, plant: str = "ideal") -> str:
    return f"""
duration = {duration}
seeds = {seeds}
plants = ["{plant}"]
trajectories = ["figure8"]
gusts = ["dryden:moderate"]
controllers = ["mpc", "lqr", "se3"]
[[airframes]]
preset = "default"
[[airframes]]
preset = "default"
tilt = 20
scheme = "tangential"
"""


TRIVIAL = """
duration = 0.01
seeds = {n}
trajectories = ["hover"]
controllers = ["se3"]
"""


def timed_campaign(spec: Path, out: Path, client) -> dict:
    import pandas as pd

    from controllers.campaign import run_campaign

    b0, o0 = _busy()
    t0 = time.perf_counter()
    result = run_campaign(spec, out, client=client, progress=False)
    wall = time.perf_counter() - t0
    b1, o1 = _busy()
    df = pd.read_parquet(result.results)
    assert result.executed == result.total and result.failed_runs == 0, result.message
    return {"runs": result.total, "wall": wall, "run_wall_sum": float(df["wall_time"].sum()),
            "run_wall_mean": float(df["wall_time"].mean()), "foreign_cpu": max(0.0, (b1 - b0) - (o1 - o0)),
            "df": df}


def main(argv=None) -> int:
    from controllers.campaign import local_client

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=4.0, help="simulated seconds per run (default 4)")
    ap.add_argument("--seeds", type=int, default=4, help="seeds of the throughput campaign (x 6 runs; default 4)")
    ap.add_argument("--repeats", type=int, default=2, help="1/2-worker pairs (default 2)")
    ap.add_argument("--trivial", type=int, default=200, help="runs of the overhead campaign (default 200)")
    ap.add_argument("--plant", default="ideal", help="the throughput campaign's plant: ideal (default) or realistic "
                                                     "(issue 22: runs per minute per worker of a realistic spec)")
    ap.add_argument("--wait-quiet", type=float, default=0.0, metavar="S",
                    help="wait up to S s for an idle machine before each 1/2-worker pair (default 0)")
    a = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="bench_campaign_"))
    warm = _spec(tmp, "warm", throughput_spec(0.2, 1, a.plant))
    spec = _spec(tmp, "throughput", throughput_spec(a.duration, a.seeds, a.plant))
    trivial = _spec(tmp, "trivial", TRIVIAL.format(n=a.trivial))
    results: dict[int, list[dict]] = {1: [], 2: []}
    overhead = []
    k = 0
    for _ in range(a.repeats):
        if a.wait_quiet > 0:
            print(wait_quiet(a.wait_quiet), flush=True)
        for workers in (1, 2):
            with local_client(workers) as client:
                timed_campaign(warm, tmp / f"warm{k}", client)  # imports, compiled code, first-call costs
                r = timed_campaign(spec, tmp / f"tp{k}", client)
                r["workers"] = workers
                results[workers].append(r)
                print(f"{workers} worker(s): {r['runs']} runs of {a.duration:g} s in {r['wall']:.2f} s = "
                      f"{60 * r['runs'] / r['wall']:.1f} runs/min; runs' own wall time {r['run_wall_sum']:.2f} s; "
                      f"foreign CPU {r['foreign_cpu']:.2f} s", flush=True)
                if workers == 2:
                    o = timed_campaign(trivial, tmp / f"triv{k}", client)
                    per_run = (o["wall"] * workers - o["run_wall_sum"]) / o["runs"]
                    overhead.append((per_run, o))
                    print(f"   overhead: {o['runs']} trivial runs in {o['wall']:.2f} s (their own mean "
                          f"{1e3 * o['run_wall_mean']:.1f} ms): {1e3 * per_run:.2f} ms per run; foreign CPU "
                          f"{o['foreign_cpu']:.2f} s", flush=True)
                k += 1
    print()
    pairs = []
    for one, two, (per_run, _) in zip(results[1], results[2], overhead, strict=True):
        rate1, rate2 = 60 * one["runs"] / one["wall"], 60 * two["runs"] / two["wall"]
        mean_run = two["run_wall_mean"]
        foreign = one["foreign_cpu"] + two["foreign_cpu"]
        pairs.append((foreign, rate1, rate2, per_run, mean_run))
        print(f"pair: 1 worker {rate1:.1f} runs/min, 2 workers {rate2:.1f} runs/min, ratio {rate2 / rate1:.2f} "
              f"(target >= 1.7); overhead {1e3 * per_run:.2f} ms per run = {100 * per_run / mean_run:.2f} % of the "
              f"mean wall time of a {a.duration:g} s run ({mean_run:.3f} s; target < 5 %); foreign CPU {foreign:.2f} s")
    foreign, rate1, rate2, per_run, mean_run = min(pairs)
    print(f"quietest pair (foreign CPU {foreign:.2f} s): ratio {rate2 / rate1:.2f}, overhead "
          f"{100 * per_run / mean_run:.2f} % of a {a.duration:g} s run, {100 * per_run / 4.0:.3f} % of 4 s of "
          "wall time")
    by = results[2][-1]["df"].groupby("controller")["wall_time"].mean()
    print("mean run wall time by controller (2 workers): " + ", ".join(f"{c} {v:.3f} s" for c, v in by.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
