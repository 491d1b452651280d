"""The vehicle zoo (:func:`mrctrl.airframes.zoo`) under every controller with its airframe-derived defaults:
built-in hover, circle and figure8 in a steady 3 m/s wind, on the ideal plant, on the controllers' model with
the airframe's motor lag alone, and on the realistic plant. Prints one row per run: outcome, position RMSE and
the largest position error after the first second (issue 19's "max position error <= 0.2 m after the first
second").

    python bench/zoo.py [--plants ideal,motors,realistic] [--controllers lqr,se3,mpc] [--vehicles a,b]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from controllers.tracking import TrackingScenario, run_scenario
from mrctrl import airframes
from mrctrl.plant import PlantModel

PLANTS = {"ideal": "ideal", "motors": PlantModel(name="motors", motors=None), "realistic": "realistic"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", default="ideal,motors,realistic")
    ap.add_argument("--controllers", default="lqr,se3,mpc")
    ap.add_argument("--trajectories", default="hover,circle,figure8")
    ap.add_argument("--vehicles", default=",".join(airframes.zoo()))
    ap.add_argument("--wind", default="steady:3,0,0")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    zoo = airframes.zoo()
    worst = 0.0
    fails = 0
    for plant in args.plants.split(","):
        for label in args.vehicles.split(","):
            for ctrl in args.controllers.split(","):
                for traj in args.trajectories.split(","):
                    start = time.process_time()
                    sc = TrackingScenario(trajectory=traj, gust=args.wind, seed=args.seed, controller=ctrl,
                                          airframe=zoo[label], plant=PLANTS[plant])
                    res = run_scenario(sc)
                    t = res.simulation.t
                    err = np.asarray(res.position_error)  # |p - p_ref| [m]
                    late = float(np.max(err[t >= 1.0])) if np.any(t >= 1.0) else float("nan")
                    ok = res.metrics.outcome == "completed" and late <= 0.2
                    fails += not ok
                    worst = max(worst, late if np.isfinite(late) else np.inf)
                    print(f"{plant:9s} {label:20s} {ctrl:4s} {traj:8s} {res.metrics.outcome:14s} "
                          f"rmse {100 * res.metrics.position_rmse:7.2f} cm  max>1s {100 * late:8.2f} cm  "
                          f"{'ok' if ok else 'FAIL'}  cpu {time.process_time() - start:5.1f} s", flush=True)
    print(f"{fails} runs fail the 0.2 m criterion; worst max error after 1 s {100 * worst:.2f} cm")


if __name__ == "__main__":
    main()
