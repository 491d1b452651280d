"""The choices the command line offers, as plain literals so that building the parser (``mrctrl --help``)
imports no numerical library. ``tests/test_cli_core.py`` checks each against the library constant it mirrors
(named beside it), so they cannot drift apart."""

from __future__ import annotations

PRESETS: tuple[str, ...] = ("default", "hexa_x", "hexa_plus", "quad_x", "quad_plus", "octo_x", "micro_quad",
                            "heavy_octo")
"""mrctrl.airframes.PRESETS"""

TRAJECTORIES: tuple[str, ...] = ("hover", "step", "circle", "figure8", "lateral", "takeoff", "land", "mission")
"""controllers.tracking.TRAJECTORIES (mrctrl.references.REFERENCES)"""

CONTROLLERS: tuple[str, ...] = ("mpc", "lqr", "se3", "lqr+indi", "se3+indi")
"""controllers.tracking.CONTROLLERS"""

SOLVER_NAMES: tuple[str, ...] = ("fast", "rti", "rti-dense", "ipopt", "sqp", "fatrop")
"""controllers.mpc.config.SOLVER_NAMES"""

WIND_SPEC_FORMS: tuple[str, ...] = (
    "none",
    "steady:VX,VY,VZ",
    "1cos:AMPLITUDE,DURATION,START[,DX,DY,DZ]",
    "dryden:light|moderate|severe[,ALTITUDE[,AIRSPEED]]",
)
"""mrctrl.wind.SPEC_FORMS"""
