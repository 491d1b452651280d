"""
A design search and its Pareto front
====================================

Which hexarotor layout is best for a given vehicle? :func:`analysis.design.search` evaluates every design of a
discrete space (here two spin orders × 64 cant-sign patterns at 10° cant, grouped by the ring's symmetries)
with the core's capability object and keeps the non-dominated ones. Lateral authority and single rotor
losses survived pull against each other: the designs that survive most losses are effectively
under-actuated. Frames, units and signs: :doc:`/conventions`.
"""

import matplotlib.pyplot as plt

from analysis.design import DesignSpace, Vehicle, search

space = DesignSpace.ring(6, spins=("PNPNPN", "PPNNPN"), cant_deg=(10.0,))
result = search(space, Vehicle.from_airframe())  # the default vehicle's mass, inertia, rotors and arm
chosen = result.chosen
print(f"{len(result.evaluations)} symmetry classes, {len(result.pareto)} on the front, "
      f"at most {result.best_losses()} of 6 losses survived")
print(f"recommended: spins {chosen.design.spins}, cant {chosen.design.cant_deg} deg: {chosen.verdict}, "
      f"{chosen.losses_survived} losses, {100 * chosen.lateral_authority:.1f} % lateral authority")

fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
ax.scatter([e.losses_survived for e in result.evaluations], [100 * e.lateral_authority for e in result.evaluations],
           color="0.7", label="every class")
ax.scatter([e.losses_survived for e in result.pareto], [100 * e.lateral_authority for e in result.pareto],
           color="tab:red", label="Pareto front")
ax.scatter([chosen.losses_survived], [100 * chosen.lateral_authority], s=160, facecolors="none",
           edgecolors="k", label="recommended")
ax.axhline(5.0, color="k", ls="--", lw=1, label="full-actuation threshold")
ax.set(xlabel="single rotor losses survived", ylabel="lateral authority [% of the weight]",
       title="Hexarotor layouts at 10° cant")
ax.grid(alpha=0.3)
ax.legend()
plt.show()
