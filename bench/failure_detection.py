"""Failure detector evidence (issue 20): false alarms over no-failure runs and detection times over losses.

    python bench/failure_detection.py [--runs 200] [--workers 2]

No-failure part: ``--runs`` runs on the realistic plant, moderate Dryden turbulence, 6 s, seeds 0.., SE(3) and LQR
alternating, the recommended design of ``mrctrl design --rotors 6 --max-tilt 30`` (rebuilt here) and the flat
default alternating, figure-eight and hover alternating; each run's ``false_detections`` counted.
Loss part: every single loss of that design the analysis calls hoverable, at 2 s, each mode (off, coast, stuck,
efficiency=0.5), seeds 0..4, SE(3), hover, the same plant: detection time and outcome. Prints a summary (for
bench/README.md).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path


def _airframe(name: str):
    from mrctrl import airframes
    from mrctrl.airframe_io import load_airframe

    return load_airframe(name) if name.endswith(".toml") else airframes.get(name)


def _run(job: tuple) -> tuple:
    from controllers.tracking import TrackingScenario, run_scenario
    from mrctrl.plant import parse_fail_rotor

    seed, controller, airframe, trajectory, fail = job
    failures = () if fail is None else (parse_fail_rotor(fail),)
    sc = TrackingScenario(trajectory=trajectory, gust="dryden:moderate", seed=seed, controller=controller,
                          airframe=_airframe(airframe), plant="realistic", duration=6.0, failure_detection="detect",
                          failures=failures)
    m = run_scenario(sc).metrics
    return job, m.outcome, m.false_detections, m.detection_time, m.max_position_error


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=200)
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args()
    out = Path(tempfile.mkdtemp()) / "design"
    subprocess.run([sys.executable, "-m", "mrctrl", "design", "--rotors", "6", "--max-tilt", "30", "--out", str(out)],
                   check=True, capture_output=True)
    design = str(sorted((out / "designs").glob("01-*.toml"))[0])
    healthy = [(s, ("se3", "lqr")[s % 2], (design, "default")[(s // 2) % 2], ("figure8", "hover")[(s // 4) % 2],
                None) for s in range(args.runs)]
    from mrctrl.airframe_io import load_airframe
    from mrctrl.capability import capability

    losses = [f.rotor for f in capability(load_airframe(design)).rotor_failures if f.hover_possible]
    modes = ["", ":coast", ":stuck", ":efficiency=0.5"]
    lossy = [(s, "se3", design, "hover", f"{r}@2{m}") for r in losses for m in modes for s in range(5)]
    with ProcessPoolExecutor(args.workers) as ex:
        results = list(ex.map(_run, healthy + lossy, chunksize=4))
    none = results[:len(healthy)]
    outcomes = {o: sum(1 for r in none if r[1] == o) for o in sorted({r[1] for r in none})}
    print(f"no-failure runs: {len(none)}, false alarms {sum(r[2] for r in none)} (in "
          f"{sum(1 for r in none if r[2])} runs), outcomes {outcomes}")
    for m in modes:
        rows = [r for r in results[len(healthy):] if (r[0][4].endswith(m) if m else ":" not in r[0][4])]
        times = [r[3] for r in rows if r[3] is not None]
        print(f"mode {m[1:] or 'off':16s} runs {len(rows)}: detected {len(times)}, median "
              f"{1000 * statistics.median(times) if times else float('nan'):.0f} ms, max "
              f"{1000 * max(times) if times else float('nan'):.0f} ms; completed "
              f"{sum(1 for r in rows if r[1] == 'completed')}, median max error "
              f"{100 * statistics.median(r[4] for r in rows):.1f} cm, false alarms {sum(r[2] for r in rows)}")


if __name__ == "__main__":
    main()
