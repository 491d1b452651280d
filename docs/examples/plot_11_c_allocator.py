"""
The C allocator, built and called
=================================

:func:`controllers.export_c.export_allocator_c` writes the exact QP allocator of an airframe as a self-contained
C99 library (CasADi-generated code and DAQP's sources, no heap allocation inside the call, no Python at run
time). Here it is built with ``make`` and called through its ``allocate_cli`` on a sweep of sideways force
requests, and its commands are compared with the Python :class:`controllers.QPAllocator` that it was generated
from. It needs a C compiler and ``make``; without them the example says so and draws the Python answers only.
Frames, units and signs: :doc:`/conventions`.
"""

import tempfile

import matplotlib.pyplot as plt
import numpy as np

from controllers import QPAllocator
from controllers.export_c import export_allocator_c, missing_build_tools
from mrctrl import airframes
from mrctrl.trim import hover_wrench

af = airframes.default(tilt_deg=20, scheme="tangential")
wrenches = np.array([hover_wrench(af) + [fx, 0, 0, 0, 0, 0] for fx in np.linspace(0.0, 8.0, 33)])
python = QPAllocator(af).allocate_batch(wrenches).omega_squared  # (N, 6) [rad^2/s^2]

missing = missing_build_tools()
with tempfile.TemporaryDirectory() as folder:
    export = export_allocator_c(af, f"{folder}/alloc_c")
    print(f"{len(export.files)} files, API in {export.header.name}")
    if missing is None:
        export.build()
        c_commands, status = export.run_cli(wrenches)
        difference = np.abs(c_commands - python).max() / af.omega_max**2
        print(f"largest difference C - Python: {difference:.1e} of omega_max^2, statuses {sorted(set(status))}")
    else:
        print(f"not built: {missing}")
        c_commands = None

fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
rpm = 30 / np.pi * np.sqrt(python)
for i in range(af.n_rotors):
    ax.plot(wrenches[:, 0], rpm[:, i], color=f"C{i}", lw=3, alpha=0.4, label=f"motor {i + 1}, Python")
    if c_commands is not None:
        ax.plot(wrenches[:, 0], 30 / np.pi * np.sqrt(c_commands[:, i]), "k.", ms=3)
ax.set(xlabel="requested F_x at hover [N]", ylabel="rotor speed [rpm]",
       title="C allocator (dots) against the Python one (lines)")
ax.grid(alpha=0.3)
ax.legend(fontsize=7, ncol=2)
plt.show()
