"""
PX4 export and re-import
========================

:func:`mrctrl.px4.write_px4_params` writes an airframe's control-allocation geometry as a QGroundControl
``.params`` file (``CA_ROTORi_PX/PY/PZ/AX/AY/AZ/CT/KM`` in PX4's FRD body frame), with what PX4 does not hold
(mass, inertia, rotor limits) in ``#`` comment lines; :func:`mrctrl.px4.airframe_from_px4` reads it back. The
round trip reproduces E_B to 1e-12. The figure draws the same top view (forward up, right to the right) twice:
from mrctrl's rotor positions and axes (FLU: X forward, Y left, Z up) and from the PX4 parameters (FRD: X
forward, Y right, Z down). The pictures agree, the numbers differ in the signs of Y and Z. Frames, units and
signs: :doc:`/conventions`.
"""

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from mrctrl import airframes
from mrctrl.px4 import airframe_from_px4, read_px4_params, write_px4_params

af = airframes.hexa_x(tilt_deg=20, scheme="tangential")
with tempfile.TemporaryDirectory() as folder:
    path = Path(folder) / "hexa_x_tilted.params"
    write_px4_params(af, path)  # QGroundControl: Parameters > Tools > Load from file
    params = read_px4_params(path)  # the CA_* parameters as a dict
    back = airframe_from_px4(path)
E, E_back = af.movement_matrix(), back.movement_matrix()
print(f"largest E_B difference after the round trip: {np.abs(E_back - E).max() / np.abs(E).max():.1e} (relative)")

fig, (ax_flu, ax_frd) = plt.subplots(1, 2, figsize=(10, 4.6), layout="constrained")
for i, rotor in enumerate(af.rotors):
    p, n = np.asarray(rotor.position), np.asarray(rotor.axis)
    ax_flu.annotate(str(i + 1), (-p[1], p[0]), fontsize=11, ha="center", va="center")  # right = -y, up = x
    ax_flu.quiver(-p[1], p[0], -n[1], n[0], color="tab:red" if rotor.spin > 0 else "tab:blue", scale=2.5)
    px, py = params[f"CA_ROTOR{i}_PX"], params[f"CA_ROTOR{i}_PY"]
    ax_, ay = params[f"CA_ROTOR{i}_AX"], params[f"CA_ROTOR{i}_AY"]
    ax_frd.annotate(str(i + 1), (py, px), fontsize=11, ha="center", va="center")
    ax_frd.quiver(py, px, ay, ax_, color="tab:red" if params[f"CA_ROTOR{i}_KM"] < 0 else "tab:blue", scale=2.5)
ax_flu.set(xlabel="-y [m]", ylabel="x [m]", title="mrctrl Rotor.position, Rotor.axis (FLU)")
ax_frd.set(xlabel="CA_ROTORi_PY [m]", ylabel="CA_ROTORi_PX [m]", title="PX4 CA_ROTORi_P*, A* (FRD)")
for ax in (ax_flu, ax_frd):
    ax.set_aspect("equal")
    ax.set(xlim=(-0.4, 0.4), ylim=(-0.4, 0.4))
    ax.grid(alpha=0.3)
fig.suptitle("Top view, forward up; arrows: tilt of the thrust axis; red: clockwise (PX4 KM < 0), blue: CCW")
plt.show()
