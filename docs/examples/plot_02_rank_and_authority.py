"""
Rank against lateral authority over the tilt
============================================

Tilting the rotors makes E_B full rank at any angle above zero, but rank 6 is not full actuation. The
*lateral authority* is the smallest force along ±X_B, ±Y_B that the rotors can give at zero moment with the
weight held, within their speed limits, over the weight. With the paper's radial tilt it stays below 1 %
(the sideways force of a radially tilted rotor comes with a moment that only the small drag torque cancels);
the tangential cant gives 18 % at 20°. :func:`mrctrl.capability.capability` computes both, and the actuation
verdict uses the authority with a 5 % threshold. Frames, units and signs: :doc:`/conventions`.
"""

import matplotlib.pyplot as plt

import analysis
from mrctrl import airframes
from mrctrl.capability import DEFAULT_AUTHORITY_THRESHOLD

tilts = (0, 5, 10, 15, 20, 25, 30)
result = analysis.sweep(airframes.hexa_x, tilts=tilts, schemes=("radial", "tangential"), rotor_failures=False)

fig, (ax_rank, ax_auth) = plt.subplots(1, 2, figsize=(10, 3.8), layout="constrained")
for scheme, color in (("radial", "tab:blue"), ("tangential", "tab:red")):
    reports = result.by_scheme(scheme)
    ax_rank.plot(tilts, [r.rank for r in reports], "o-", color=color, label=scheme)
    ax_auth.plot(tilts, [100 * r.lateral_authority for r in reports], "o-", color=color, label=scheme)
    print(f"{scheme} at {tilts[-1]} deg: {reports[-1].verdict}")
ax_auth.axhline(100 * DEFAULT_AUTHORITY_THRESHOLD, color="k", ls="--", lw=1, label="verdict threshold")
ax_rank.set(xlabel="tilt γ [deg]", ylabel="rank of E_B", ylim=(3.5, 6.5), title="Rank")
ax_auth.set(xlabel="tilt γ [deg]", ylabel="lateral authority [% of the weight]", title="Lateral authority")
for ax in (ax_rank, ax_auth):
    ax.grid(alpha=0.3)
    ax.legend()
plt.show()
