"""
The paper's movement matrix E_B and its Table 2 run
===================================================

The movement matrix E_B maps the squared rotor speeds u = ω² [rad²/s²] to the wrench on the body,
``[Fx, Fy, Fz, τx, τy, τz]`` in B [N, N m] (eq. 16). For the paper's flat Hexa X it has rank 4: the rows
Fx and Fy are zero, so the vehicle must tilt to translate. Table 2 of the paper flies the rotor speeds of
its Fig. 9: six rotors at 3480 rpm hover, then a small speed difference yaws and tilts the vehicle.
Frames, units and signs: :doc:`/conventions`.
"""

import matplotlib.pyplot as plt
import numpy as np

from mrctrl import airframes
from mrctrl.capability import capability
from mrctrl.scenarios import run_paper_table2

af = airframes.default()  # the paper's Hexa X, flat
E = af.movement_matrix()  # (6, 6): rows [Fx, Fy, Fz, tau_x, tau_y, tau_z], one column per rotor
print(np.array2string(E, precision=3, suppress_small=True))
print("rank", capability(af).rank)

# %%
# The Table 2 run (Fig. 9 of the paper): an open-loop rpm schedule on the paper's rigid body.
res = run_paper_table2()
fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), layout="constrained")
labels = ["Fx", "Fy", "Fz", "τx", "τy", "τz"]
im = axes[0].imshow(E / np.abs(E).max(axis=1, keepdims=True).clip(1e-30), cmap="RdBu_r", vmin=-1, vmax=1)
axes[0].set(xticks=range(6), xticklabels=[f"{i + 1}" for i in range(6)], yticks=range(6), yticklabels=labels,
            xlabel="motor", title="E_B, each row scaled to its largest entry")
fig.colorbar(im, ax=axes[0], shrink=0.8)
axes[1].plot(res.t, res.position, label=["x", "y", "z"])
axes[1].set(xlabel="t [s]", ylabel="position in E [m]", title="Table 2 run: position")
axes[1].legend()
axes[2].plot(res.t, np.degrees(res.euler), label=["roll", "pitch", "yaw"])
axes[2].set(xlabel="t [s]", ylabel="angle [deg]", title="Table 2 run: attitude (ZYX)")
axes[2].legend()
plt.show()
