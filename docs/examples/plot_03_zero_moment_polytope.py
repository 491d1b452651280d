"""
The zero-moment force polytope
==============================

Which forces can the vehicle produce with zero moment, within its rotor limits? That set is a convex
polytope (computed exactly by :mod:`mrctrl.capability`). Its section at hover, F_z = m g, is the lateral force
the vehicle can push with while it holds its weight and its attitude: a thin sliver for the radially tilted
Hexa X, a wide polygon for the tangentially canted one. :func:`analysis.plots.plot_zero_moment_polytope` draws
the volume against the tilt and the hover section at chosen angles. Frames, units and signs:
:doc:`/conventions`.
"""

import analysis
from analysis.plots import plot_zero_moment_polytope
from mrctrl import airframes

result = analysis.sweep(airframes.hexa_x, tilts=(0, 10, 20, 30), schemes=("radial", "tangential"),
                        rotor_failures=False)
fig = plot_zero_moment_polytope(result, section_tilts=(10, 20, 30))  # a matplotlib Figure (no pyplot)
for report in result.reports:
    print(f"{report.scheme:10s} {report.tilt_deg:4.0f} deg: zero-moment polytope "
          f"{report.zero_moment_force_polytope_volume:8.3g} N^3")
