"""
QP allocation against pinv + clip, saturating
=============================================

Ask the 20° tangential Hexa X for hover plus a growing sideways force. Until the rotors saturate both
allocators give the request exactly. Beyond it, the pseudo-inverse followed by clipping each rotor to its limits
(``PseudoInverseAllocator``) gives away what it happens to give away: here 7 N of the thrust that holds the
weight, for 1 N more sideways. :class:`controllers.QPAllocator` solves the bounded least-squares problem
exactly instead: the closest attainable wrench (with ``priorities="default"``, lexicographically: roll and
pitch torques first, then the force, then the yaw torque).
Frames, units and signs: :doc:`/conventions`.
"""

import matplotlib.pyplot as plt
import numpy as np

from controllers import PseudoInverseAllocator, QPAllocator
from mrctrl import airframes
from mrctrl.trim import hover_wrench

af = airframes.default(tilt_deg=20, scheme="tangential")
hover = hover_wrench(af)  # [0, 0, m g, 0, 0, 0] in B [N, N m]
requests = np.linspace(0.0, 12.0, 49)
allocators = {"pinv + clip": PseudoInverseAllocator(af), "QP": QPAllocator(af)}
achieved = {name: np.array([a.allocate(hover + [fx, 0, 0, 0, 0, 0]).achieved_wrench for fx in requests])
            for name, a in allocators.items()}
res = allocators["QP"].allocate(hover + [12.0, 0, 0, 0, 0, 0])
print(res.status, res.saturated, f"{res.solve_time * 1e6:.0f} us")

fig, (ax_fx, ax_fz) = plt.subplots(1, 2, figsize=(10, 3.8), layout="constrained")
for (name, w), style in zip(achieved.items(), ("-", "--"), strict=True):
    ax_fx.plot(requests, w[:, 0], style, lw=2, label=name)
    ax_fz.plot(requests, w[:, 2], style, lw=2, label=name)
ax_fx.plot(requests, requests, color="0.6", lw=1, label="requested")
ax_fz.axhline(hover[2], color="0.6", lw=1, label="weight m g")
ax_fx.set(xlabel="requested F_x [N]", ylabel="achieved F_x [N]", title="Sideways force")
ax_fz.set(xlabel="requested F_x [N]", ylabel="achieved F_z [N]", title="Thrust")
for ax in (ax_fx, ax_fz):
    ax.grid(alpha=0.3)
    ax.legend()
plt.show()
