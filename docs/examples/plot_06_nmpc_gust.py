"""
NMPC through a gust
===================

A discrete "1-cosine" gust of 5 m/s along +X (1.5 s long, from t = 1 s) hits the 20° tangential Hexa X in
hover. The NMPC (solver ``"fast"``: one real-time iteration per step, a single compiled call) predicts the
rotor limits over its horizon, and its disturbance observer estimates the drag of the gust; the LQR
baseline flies the same gust. ``simulate`` runs any object with a ``period`` and a ``step(t, state)``
(:class:`mrctrl.protocols.Controller`). Frames, units and signs: :doc:`/conventions`.
"""

import matplotlib.pyplot as plt
import numpy as np

from controllers import NMPC, LQRController
from mrctrl import airframes, get_reference, parse_wind_spec, simulate

af = airframes.default(tilt_deg=20, scheme="tangential")
ref = get_reference("hover")
gust = parse_wind_spec("1cos:5,1.5,1")  # amplitude [m/s], duration [s], start [s]; +X of E
controllers = {"NMPC": NMPC(af, horizon=20, dt=0.05, reference=ref), "LQR": LQRController(af, ref)}
runs = {name: simulate(af, 4.0, x0=ref.initial_state(), controller=c, wind=gust) for name, c in controllers.items()}
mpc = controllers["NMPC"]
print(mpc.last_result.status, f"{1e3 * mpc.last_result.solve_time:.2f} ms per step")

fig, (ax_w, ax_x) = plt.subplots(2, 1, figsize=(7, 5), sharex=True, layout="constrained")
first = next(iter(runs.values()))
ax_w.plot(first.t, first.wind[:, 0], color="0.4")
ax_w.set(ylabel="wind v_x [m/s]", title="1-cosine gust")
for name, res in runs.items():
    error = np.linalg.norm(res.position - ref.sample(res.t).position, axis=1)
    ax_x.plot(res.t, 100 * error, label=f"{name} ({res.status.value})")
ax_x.set(xlabel="t [s]", ylabel="position error [cm]")
ax_x.legend()
for ax in (ax_w, ax_x):
    ax.grid(alpha=0.3)
plt.show()
