"""
Ideal against realistic plant
=============================

A closed-loop result is only evidence when the simulated vehicle is not the controller's own model. The
same tracking scenario (a circle in moderate Dryden turbulence, seed 1) flown on the ``ideal`` plant (the
paper's rigid body) and on the ``realistic`` one: motor lag, rotor drag, inflow, translational lift, frame
drag, dispersed mass and thrust, sensor noise and latency (``mrctrl.plant``). Both runs share the turbulence.
Frames, units and signs: :doc:`/conventions`.
"""

import matplotlib.pyplot as plt

from controllers.tracking import TrackingScenario, run_scenario
from mrctrl import airframes

af = airframes.default(tilt_deg=20, scheme="tangential")
runs = {plant: run_scenario(TrackingScenario(trajectory="circle", duration=5.0, airframe=af, plant=plant,
                                             controller="lqr", gust="dryden:moderate", seed=1))
        for plant in ("ideal", "realistic")}

fig, (ax_xy, ax_e) = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
first = runs["ideal"]
ax_xy.plot(first.reference_position[:, 0], first.reference_position[:, 1], color="0.6", lw=3, label="reference")
for plant, res in runs.items():
    m = res.metrics
    print(f"{plant:9s} {m.outcome:10s} RMSE {100 * m.position_rmse:.2f} cm, max {100 * m.max_position_error:.2f} cm")
    p = res.simulation.position
    ax_xy.plot(p[:, 0], p[:, 1], label=plant)
    ax_e.plot(res.simulation.t, 100 * res.position_error, label=f"{plant}: RMSE {100 * m.position_rmse:.1f} cm")
ax_xy.set(xlabel="x [m]", ylabel="y [m]", title="Circle, moderate turbulence", aspect="equal")
ax_e.set(xlabel="t [s]", ylabel="position error [cm]", title="LQR on two plants")
for ax in (ax_xy, ax_e):
    ax.grid(alpha=0.3)
    ax.legend()
plt.show()
