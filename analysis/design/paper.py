"""The design section of ``mrctrl paper``: the design search on the default vehicle, its Pareto front and the
recommended design beside the paper's radial design."""

from __future__ import annotations

from pathlib import Path

from mrctrl import airframes
from mrctrl.airframe import Airframe
from mrctrl.sections import Section, paper_airframes

from .files import design_file_names, render_report, write_study
from .space import DesignSpace, Vehicle
from .study import design_study

PAPER_CANT_DEG: tuple[float, ...] = (0.0, 10.0, 20.0, 30.0)
"""Cant angles [deg] of the paper's search (every balanced spin order x cant-sign pattern at each)."""
PAPER_DIHEDRAL_DEG: tuple[float, ...] = (-20.0, -10.0, 10.0, 20.0)
"""Dihedrals [deg] of the paper's search (the radial family, every balanced spin order, no cant)."""


def paper_section(out_dir: Path, progress: bool = True, airframe: Airframe | None = None) -> Section:
    """Run the design study on the default vehicle, or on the vehicle of ``airframe`` (its mass, inertia,
    propellers, rotor limits and arm length; its rotor count), write its files into ``out_dir`` and return the
    :class:`~mrctrl.sections.Section` (links relative to ``out_dir``).

    The space: a ring of the airframe's rotor count; for a hexarotor every balanced spin order x cant-sign
    pattern at 0, 10, 20, 30 deg and every balanced spin order at the dihedrals -20, -10, 10, 20 deg (max tilt
    30 deg), refinement and sensitivity; for other rotor counts the cant sign follows the spin (the space of
    every sign pattern grows as 2^n)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pa = paper_airframes(airframe)
    base = pa.flat
    n = base.n_rotors
    radial = pa.retilt(20.0, "radial") if base.layout is not None else None
    refs = tuple((label, af) for label, af in (
        (f"{pa.name}, flat" + (" (PX4 spins)" if pa.is_default else ""), base),
        ("the paper's radial design (inward, 20°)" if pa.is_default else f"{pa.name}, radial 20° (inward)", radial),
        ("PX4 Hexa X, tangential 20° (cant sign = spin)" if pa.is_default else f"{pa.name}, tangential 20°",
         airframes.hexa_x(20, "tangential") if pa.is_default else pa.tilted)) if af is not None)
    space = DesignSpace.ring(n, cant_deg=PAPER_CANT_DEG, dihedral_deg=PAPER_DIHEDRAL_DEG, combine="separate",
                             max_tilt_deg=30.0, cant_signs="all" if n == 6 else "spins")
    study = design_study(space, Vehicle.from_airframe(base),
                         references=refs, progress=progress)
    write_study(study, out)
    names = design_file_names(study)
    c = study.chosen
    ref_radial = study.references[1][1] if len(study.references) > 1 else None
    signs = "every pattern of cant signs" if n == 6 else "the cant sign of each spin"
    intro = ("The controllability section asks whether a given layout is good; this one asks which layout is best "
             f"for the same vehicle ({pa.name}: mass, inertia, propellers, rotor limits, arm length held). Every "
             f"balanced spin order and {signs} of the {n}-rotor ring is searched at each cant angle (symmetric "
             "designs evaluated once), the Pareto designs are refined with per-rotor cant and dihedral angles, and "
             "each design is written as an airframe file.")
    if c is not None:
        intro += (f" The recommended design survives {c.losses_survived} of {n} single rotor losses with "
                  f"{100 * c.lateral_authority:.3g} % of the weight of lateral authority ({c.verdict})")
        if ref_radial is not None:
            intro += (f"; {'the paper' + chr(39) + 's' if pa.is_default else 'its'} radial 20° design survives "
                      f"{ref_radial.losses_survived} of {n} with {100 * ref_radial.lateral_authority:.2g} % "
                      f"({ref_radial.verdict})")
        intro += (". The section 'Flying through a rotor loss' flies the recommended design of the 30° search "
                  "through every loss it certifies.")
    body = intro + "\n\n" + render_report(study, names, figure="pareto.png", heading_level=2, with_title=False)
    return Section("Design search: the best fault-tolerant, fully actuated layout", body)
