"""
Allocation after a rotor failure
================================

When a rotor stops, build the allocator for ``airframe.with_failed_rotors([i])``: its bounds become [0, 0]
and its command is exactly zero. The design here is the fault-tolerant hexarotor that ``mrctrl design``
recommends for the default vehicle (per-rotor cant and dihedral; it survives 5 of 6 single losses). Without
motor 1 no *level* hover remains (:func:`controllers.attainability_report` says so), but a hover tilted by
3.9° does: :attr:`mrctrl.capability.Capability.flight_trim` gives its attitude and body force, and the QP
allocator attains that force on the five rotors left. Frames, units and signs: :doc:`/conventions`.
"""

import matplotlib.pyplot as plt
import numpy as np

from controllers import QPAllocator, attainability_report
from controllers.tracking.paper import stored_design
from mrctrl.capability import capability
from mrctrl.trim import hover_wrench

af = stored_design()  # what `mrctrl design --rotors 6 --max-tilt 30` recommends
failed = af.with_failed_rotors([0])  # motor 1 (0-based index 0)
healthy = QPAllocator(af).allocate(hover_wrench(af))

level = attainability_report(failed).checks[0]  # the level hover wrench [0, 0, m g, 0, 0, 0]
print(f"level hover after the loss: attainable={level.attainable} ({level.status.value})")
trim = capability(failed).flight_trim
print(trim.describe())
after = QPAllocator(failed).allocate(trim.wrench_required)  # the tilted hover's body force, zero moment
print("post-failure trim:", after.status.value, "achieved", after.achieved_wrench.round(3))

fig, ax = plt.subplots(figsize=(7, 3.6), layout="constrained")
motors = np.arange(1, af.n_rotors + 1)
ax.bar(motors - 0.2, healthy.rpm, width=0.4, label="all rotors, level hover")
ax.bar(motors + 0.2, after.rpm, width=0.4, label=f"motor 1 failed, hover tilted {trim.tilt_deg:.1f}°")
ax.axhline(af.max_rpm, color="k", ls="--", lw=1, label="rotor limit")
ax.set(xlabel="motor", ylabel="rotor speed [rpm]", title="Hover command before and after a rotor loss")
ax.legend(loc="lower right", fontsize=8)
plt.show()
