"""Flying the recommended design through every loss it claims to survive (issue 20's acceptance measurement).

    python bench/fault_tolerance.py [--seeds 20] [--workers 2]

The design ``mrctrl design --rotors 6 --max-tilt 30`` recommends (rebuilt here). For every single loss the
analysis calls hoverable: hover 6 s, the rotor stops at 2 s, light Dryden turbulence;
  * ideal plant, seed 4, the controller told 50 ms later: NMPC, SE(3), LQR (outcome, max error);
  * realistic plant, seeds 0..``--seeds``-1, told 50 ms later and with the detector (``detect``): completed
    runs and median max error per controller.
Prints the tables for bench/README.md and exits 1 when an acceptance line of the issue fails.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

_AIRFRAMES: dict = {}


def _run(job: tuple) -> tuple:
    from controllers.tracking import TrackingScenario, run_scenario
    from mrctrl.airframe_io import load_airframe
    from mrctrl.plant import parse_fail_rotor

    design, plant, controller, motor, seed, detection = job
    af = _AIRFRAMES.setdefault(design, load_airframe(design))
    delay = None if detection == "detect" else 0.05
    sc = TrackingScenario(trajectory="hover", duration=6.0, gust="dryden:light", seed=seed, controller=controller,
                          airframe=af, plant=plant, failure_detection=detection,
                          failures=(parse_fail_rotor(f"{motor}@2", detection_delay=delay),))
    m = run_scenario(sc).metrics
    return job, m.outcome, m.max_position_error, m.detection_time, m.false_detections


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args()
    out = Path(tempfile.mkdtemp()) / "design"
    subprocess.run([sys.executable, "-m", "mrctrl", "design", "--rotors", "6", "--max-tilt", "30", "--out", str(out)],
                   check=True, capture_output=True)
    design = str(sorted((out / "designs").glob("01-*.toml"))[0])
    from mrctrl.airframe_io import load_airframe
    from mrctrl.capability import capability

    losses = [f.rotor for f in capability(load_airframe(design)).rotor_failures if f.hover_possible]
    controllers = ("mpc", "se3", "lqr")
    ideal = [(design, "ideal", c, m, 4, "oracle") for m in losses for c in controllers]
    real = [(design, "realistic", c, m, s, d) for d in ("oracle", "detect") for m in losses for c in controllers
            for s in range(args.seeds)]
    with ProcessPoolExecutor(args.workers) as ex:
        results = list(ex.map(_run, ideal + real, chunksize=5))
    ok = True
    print(f"design {Path(design).name}, losses the analysis certifies: motors {losses}\n")
    print("ideal plant, seed 4, told after 50 ms: outcome / max error [cm]\n")
    print("| motor lost | " + " | ".join(controllers) + " |\n|---|" + "---|" * len(controllers))
    for m in losses:
        cells = []
        for c in controllers:
            (r,) = [r for r in results[:len(ideal)] if r[0][2] == c and r[0][3] == m]
            cells.append(f"{r[1]} {100 * r[2]:.1f}")
            ok &= r[1] == "completed" and r[2] <= 0.30
        print(f"| {m} | " + " | ".join(cells) + " |")
    for d in ("oracle", "detect"):
        print(f"\nrealistic plant, {args.seeds} seeds, {'told after 50 ms' if d == 'oracle' else 'the detector'}: "
              "completed / median max error [cm]" + (" / median detection [ms], false alarms" if d == "detect" else ""))
        print("\n| motor lost | " + " | ".join(controllers) + " |\n|---|" + "---|" * len(controllers))
        for m in losses:
            cells = []
            for c in controllers:
                rows = [r for r in results[len(ideal):] if r[0][5] == d and r[0][2] == c and r[0][3] == m]
                done = sum(1 for r in rows if r[1] == "completed")
                med = statistics.median(r[2] for r in rows)
                cell = f"{done}/{len(rows)} {100 * med:.1f}"
                if d == "detect":
                    times = [r[3] for r in rows if r[3] is not None]
                    cell += f" {1000 * statistics.median(times) if times else float('nan'):.0f} ms " \
                            f"{sum(r[4] for r in rows)} FA"
                if c in ("mpc", "se3"):
                    ok &= done >= 0.95 * len(rows) and med <= 0.50
                cells.append(cell)
            print(f"| {m} | " + " | ".join(cells) + " |")
    print("\nacceptance:", "met" if ok else "NOT met")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
