"""What the ground terms of the plant cost (issue 26), as ratios measured in one run (CPU time, best of --repeat).

    python bench/plant_realism.py [--repeat 5]

Rows: the 22 s figure-eight in moderate Dryden turbulence, seed 1, with SE(3) and the LQR, on the ideal plant
(the compiled closed loop) and the realistic one (the Python loop), each without a ground, with the default ground
1 m below (contact and, on the realistic plant, ground effect: the vehicle is then never far enough for the
plant without ground terms to be exact), and 20 m below (far: the cheaper plant runs and is checked block by
block). Then one call of ``mrctrl.body_wrench`` and of ``Battery.hover_endurance``. Prints a table for
bench/README.md.
"""

from __future__ import annotations

import argparse
import time


def _cpu(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()

    import numpy as np

    import mrctrl
    from controllers.tracking import TrackingScenario, run_scenario
    from mrctrl import airframes
    from mrctrl.battery import Battery

    print("| controller | plant | no ground [s] | ground 1 m below | ground 20 m below |")
    print("|---|---|---|---|---|")
    for controller in ("se3", "lqr"):
        for plant in ("ideal", "realistic"):
            times = []
            for ground in (None, "default", -20.0):
                sc = TrackingScenario(trajectory="figure8", gust="dryden:moderate", seed=1, controller=controller,
                                      plant=plant, ground=ground)
                run_scenario(sc)  # compile and cache first
                times.append(_cpu(lambda sc=sc: run_scenario(sc), args.repeat))
            print(f"| {controller} | {plant} | {times[0]:.3f} | {times[1] / times[0]:.2f}x | "
                  f"{times[2] / times[0]:.2f}x |")
    af = airframes.default()
    x = np.array([0, 0, 0.2, 1, 0, 0, 0, 4.0, 0, 0, 0, 0, 0])
    omega = np.full(6, 364.4)
    mrctrl.body_wrench(af, "realistic", x, omega, ground=0.0)
    n = 200
    per = _cpu(lambda: [mrctrl.body_wrench(af, "realistic", x, omega, ground=0.0) for _ in range(n)], 3) / n
    print(f"\nbody_wrench: {1e6 * per:.0f} us per call (realistic plant, with the ground)")
    per = _cpu(lambda: Battery(capacity=5.0).hover_endurance(217.8), 3)
    print(f"Battery.hover_endurance: {1e3 * per:.1f} ms")


if __name__ == "__main__":
    main()
