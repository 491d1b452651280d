"""The fault-tolerance section of ``mrctrl paper``: a design flown through every rotor loss the analysis says it
survives (:func:`controllers.tracking.flight_check.fly_losses`), with the trim each controller reconfigures to.

The airframe is the one the paper runs on when the analysis certifies one of its single losses; otherwise (the
paper's flat Hexa X certifies none: after any loss the opposite rotor must stop, a marginal equilibrium) the
stored recommended design of ``mrctrl design --rotors 6 --max-tilt 30`` (``data/fault_tolerant_hexa.toml``).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from mrctrl import airframes
from mrctrl.airframe import Airframe
from mrctrl.airframe_io import load_airframe
from mrctrl.capability import capability
from mrctrl.errors import NoHoverError
from mrctrl.sections import Section

from .flight_check import fly_losses

STORED_DESIGN = "data/fault_tolerant_hexa.toml"
"""The recommended design of ``mrctrl design --rotors 6 --max-tilt 30``, in this package."""


def stored_design() -> Airframe:
    """The fault-tolerant design the section flies when the paper's airframe certifies no loss."""
    with resources.as_file(resources.files("controllers.tracking") / STORED_DESIGN) as path:
        return load_airframe(path)


def paper_section(out_dir: Path, progress: bool = True, airframe: Airframe | None = None) -> Section:
    """Fly the losses and return the :class:`~mrctrl.sections.Section` (no files are written in ``out_dir``)."""
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    base = airframes.default() if airframe is None else airframe
    studied = capability(base).rotor_failures
    lines: list[str] = []
    if any(f.hover_possible for f in studied):
        af = base
    else:
        af = stored_design()
        statuses = ", ".join(sorted({f.status.value for f in studied}))
        lines += [f"The analysis certifies none of the single rotor losses of {base.name!r} (status {statuses}: no "
                  "static hover strictly inside the rotor limits remains), so none of them is flown. This section "
                  "flies the design `mrctrl design --rotors 6 --max-tilt 30` recommends instead "
                  f"(`controllers/tracking/{STORED_DESIGN}`).", ""]
    check = fly_losses(af, progress=progress)
    s = check.settings
    lines += ["A loss is *certified* when a static hover strictly inside the rotor limits remains at some attitude "
              "(`mrctrl.capability`, Michieletto, Ryll & Franchi 2018). Told of a loss, every controller switches "
              "to the one built about the analysis' post-failure equilibrium "
              "(`Capability.flight_trim`: the least-tilted static hover, its attitude and rotor speeds): the LQR "
              "linearised there (one gain per loss, computed before the flight), SE(3) turning the hover force's "
              "body axis along the demanded force, the NMPC predicting about that trim with the rotor removed. The "
              "NMPC switches by parameters: the working rotors, bounds, terminal weight and trim targets are an input "
              "of its one compiled step (`NMPC.for_failed_rotors`), so no loss builds code.", "",
              f"Each certified loss of {af.name!r} is flown: {s['trajectory']} {s['duration_s']:g} s, the rotor "
              f"stops at {s['failure_time_s']:g} s, the controller is told {1000 * s['detection_delay_s']:.0f} ms "
              f"later, {s['gust']} turbulence, seed {s['seeds'][0]}, on the ideal plant (the controllers' own model) "
              "and the realistic one (motor lag, rotor aerodynamics, dispersion, sensors). Result: "
              f"**{check.summary}**.", "",
              "| motor lost | analysis | tilt of the trim [°] | hover rpm after the loss | runs | completed | "
              "worst max error [cm] | flight-verified |", "|---|---|---|---|---|---|---|---|"]
    for f, flown in zip(studied if af is base else capability(af).rotor_failures, check.losses, strict=True):
        try:
            trim = capability(af.with_failed_rotors([f.index])).flight_trim
            tilt, rpm = f"{trim.tilt_deg:.2f}", " ".join(f"{r:.0f}" for r in trim.rpm)
        except NoHoverError:
            tilt, rpm = "-", "-"
        err = "-" if np.isnan(flown.worst_max_error) else f"{100 * flown.worst_max_error:.1f}"
        lines.append(f"| {f.rotor} | {f.status.value} | {tilt} | {rpm} | {flown.runs} | {flown.completed} | {err} | "
                     f"{'yes' if flown.verified else 'no'} |")
    problems = [p for f in check.losses for p in f.problems]
    if problems:
        lines += ["", "What did not fly: " + "; ".join(problems) + "."]
    lines += ["", "Twenty seeds per loss and controller, with the failure detector instead of the oracle "
              "(`--detection-delay detect`), and 200 runs without a failure for its false alarms: "
              "`python bench/fault_tolerance.py` and `python bench/failure_detection.py` (bench/README.md, "
              "'Fault-tolerant flight')."]
    return Section("Flying through a rotor loss", "\n".join(lines) + "\n")
