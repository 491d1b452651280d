"""``mrctrl info``: an airframe, its movement matrix, the core's capability (rank, verdict, thrust-to-weight,
single rotor losses survived) and its hover rpm, with a warning where a value looks like a wrong unit.

    mrctrl info [--airframe NAME|FILE.toml] [--tilt DEG] [--scheme radial|tangential] [--authority-threshold F]
                [--json]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from typing import TYPE_CHECKING, Any

from ..errors import MrctrlError
from .common import add_airframe_arguments, add_authority_threshold, add_quiet, airframe_from_args, print_json

if TYPE_CHECKING:  # pragma: no cover
    from ..airframe import Airframe


def info_dict(af: Airframe, authority_threshold: float | None = None) -> dict[str, Any]:
    """What ``mrctrl info --json`` prints: the airframe, E_B, and the core's capability (rank, singular values,
    condition number, lateral authority and **the actuation verdict**), plus the hover rpm."""
    from ..capability import capability
    from ..trim import hover_trim

    cap = capability(af, authority_threshold)
    d: dict[str, Any] = {
        "name": af.name,
        "n_rotors": af.n_rotors,
        "mass": af.mass,
        "weight": af.weight,
        "inertia": [list(r) for r in af.inertia],
        "thrust_coefficient": af.thrust_coefficient,
        "drag_coefficient": af.drag_coefficient,
        "rotor_inertia": af.rotor_inertia,
        "motor": None if af.motor is None else dataclasses.asdict(af.motor),
        "rotor_aerodynamics": dataclasses.asdict(af.nominal_rotor_aerodynamics()),
        "rotor_aerodynamics_scaled": af.rotor_aerodynamics is None,
        "rotor_radius": af.propeller_radius,
        "max_rpm": af.max_rpm,
        "tilt_deg": af.tilt_deg,
        "scheme": af.layout.scheme if af.layout else None,
        "configuration": af.layout.configuration if af.layout else None,
        "failed_motors": [i + 1 for i in af.failed_rotors],
        "rotors": [{"motor": i + 1, "position": list(r.position), "axis": list(r.axis), "spin": r.spin}
                   for i, r in enumerate(af.rotors)],
        "movement_matrix": af.movement_matrix().tolist(),
        "rank": cap.rank,
        "singular_values": list(cap.singular_values),
        "condition_number": cap.condition_number,
        "actuation": cap.verdict.value,
        "actuation_reason": cap.explain(),
        "authority_threshold": cap.authority_threshold,
        "lateral_authority": cap.lateral_authority,
        "lateral_force": cap.lateral_force,
    }
    try:
        trim = hover_trim(af)
        d["hover_rpm"] = trim.rpm.tolist()
        d["hover_omega_squared"] = trim.omega_squared.tolist()
    except MrctrlError as exc:
        d["hover_rpm"] = None
        d["hover_error"] = str(exc)
    _, hi = af.rotor_limits()
    d["thrust_to_weight"] = float(af.movement_matrix()[2] @ hi) / af.weight  # every rotor at full speed
    losses = cap.rotor_failures
    d["single_losses_survived"] = [f.rotor for f in losses if f.hover_possible]
    d["single_loss_statuses"] = [f.status.value for f in losses]
    d["warnings"] = unit_warnings(af, d["thrust_to_weight"])
    return d


def unit_warnings(af: Airframe, thrust_to_weight: float) -> list[str]:
    """Values that look like wrong units: a vehicle that cannot lift itself (mass in grams? ``max_rpm`` in
    rad/s?) and a tilt below 1 degree that is not zero (radians given as degrees?)."""
    out = []
    if thrust_to_weight < 1.0:
        out.append(f"the rotors lift only {thrust_to_weight:.3g} x the weight at full speed ({af.mass:g} kg, "
                   f"{af.max_rpm:.0f} rpm): is the mass in grams, or max_rpm in rad/s?")
    tilt = af.tilt_deg
    if tilt is not None and 0.0 < abs(tilt) < 1.0:
        out.append(f"the tilt is {tilt:g} deg: tilts are in degrees (0.35 rad is 20 deg)")
    return out


def run(args: argparse.Namespace) -> int:
    """Execute ``mrctrl info``."""
    import numpy as np

    af = airframe_from_args(args)
    d = info_dict(af, args.authority_threshold)
    if args.json:
        print_json(d)
        return 0
    print(af.describe())
    print("\nE_B (rows Fx, Fy, Fz, tau_x, tau_y, tau_z; columns motors 1..n; per unit omega^2):")
    print(np.array2string(np.array(d["movement_matrix"]), precision=4, max_line_width=140))
    print(f"rank {d['rank']}, singular values {np.array(d['singular_values']).round(9).tolist()}")
    print(f"actuation: {d['actuation_reason']}")
    print(f"thrust-to-weight: {d['thrust_to_weight']:.3g} (F_z with every rotor at full speed, over the weight)")
    survived = d["single_losses_survived"]
    print(f"single rotor losses survived (a static hover strictly inside the limits remains): "
          f"{len(survived)}/{af.n_rotors}" + (f", motors {survived}" if survived else "") +
          f"; after the loss of motor 1..{af.n_rotors}: {', '.join(d['single_loss_statuses'])}")
    print("hover rpm:", np.round(d["hover_rpm"], 2).tolist() if d["hover_rpm"] else d["hover_error"])
    for w in d["warnings"]:
        print(f"mrctrl: warning: {w}", file=sys.stderr)
    return 0


def add_subparser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``info``."""
    p = subparsers.add_parser("info", help="airframe, E_B, rank, actuation verdict, hover rpm")
    add_airframe_arguments(p)
    add_authority_threshold(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_quiet(p)
    p.set_defaults(func=run)
    return p
