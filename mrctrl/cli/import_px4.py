"""``mrctrl import px4``: an mrctrl airframe file from PX4 control-allocation parameters.

    mrctrl import px4 FILE.params [--mass KG] [--inertia IXX,IYY,IZZ] [--max-rpm RPM] [--min-rpm RPM]
                      [--rotor-inertia KG_M2] [--body-drag DX,DY,DZ] [--name NAME] [--overwrite] --out AIRFRAME.toml

Reads a QGroundControl ``.params`` file (one written by ``mrctrl export px4``, or a parameter dump saved from a
vehicle): the geometry from CA_ROTORi_* (FRD -> FLU; b = CT / omega_max^2, d = |KM| b, spin CW for KM < 0),
what PX4 does not hold from the options, else from the file's ``# mrctrl.*`` lines, else from the default
vehicle (2.5433 kg, diag(0.0358, 0.0358, 0.0686) kg m^2, 0..5200 rpm): give at least ``--max-rpm`` for a
vehicle's dump, since b follows from it. Writes the airframe as TOML (``[[rotors]]``) atomically; an existing
file is replaced only with ``--overwrite``. Exit code 0, 2 for a malformed file or bad option (the message
names the file, line and value).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..errors import InputError
from .common import add_quiet


def _floats(text: str | None, option: str, sizes: tuple[int, ...]) -> list[float] | None:
    if text is None:
        return None
    try:
        values = [float(v) for v in str(text).split(",") if v.strip()]
    except ValueError as exc:
        raise InputError(f"{option} must be comma-separated numbers, got {text!r}") from exc
    if len(values) not in sizes:
        raise InputError(f"{option} takes {' or '.join(map(str, sizes))} numbers, got {len(values)} in {text!r}")
    return values


def add_subparser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``import`` with its source ``px4``."""
    p = subparsers.add_parser("import", help="import an airframe from PX4 parameters", description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    sources = p.add_subparsers(dest="source", required=True)
    px4 = sources.add_parser("px4", help="PX4 control-allocation parameters (.params)", description=__doc__,
                             formatter_class=argparse.RawDescriptionHelpFormatter)
    px4.add_argument("params", help="the .params file")
    px4.add_argument("--mass", type=float, default=None, help="mass [kg]")
    px4.add_argument("--inertia", default=None, help="inertia [kg m^2]: IXX,IYY,IZZ or the 9 entries row by row")
    px4.add_argument("--max-rpm", type=float, default=None, help="maximum rotor speed [rpm] (fixes b = CT / w^2)")
    px4.add_argument("--min-rpm", type=float, default=None, help="minimum rotor speed [rpm]")
    px4.add_argument("--rotor-inertia", type=float, default=None, help="rotor inertia J_r [kg m^2]")
    px4.add_argument("--body-drag", default=None, help="linear body drag DX,DY,DZ [N s/m]")
    px4.add_argument("--name", default=None, help="airframe name (default: the file's, else its stem)")
    px4.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    add_quiet(px4)
    px4.add_argument("--out", required=True, help="the airframe .toml file to write")
    px4.set_defaults(func=run_px4)
    return p


def run_px4(args: argparse.Namespace) -> int:
    """``mrctrl import px4``."""
    from ..airframe_io import save_airframe
    from ..capability import capability
    from ..px4 import airframe_from_px4
    from .export import _check_file_target

    out = Path(args.out)
    _check_file_target(out, args.overwrite)
    inertia = _floats(args.inertia, "--inertia", (3, 9))
    if inertia is not None and len(inertia) == 9:
        inertia = [inertia[0:3], inertia[3:6], inertia[6:9]]
    overridden = args.mass is not None or args.max_rpm is not None
    # a vehicle changed by the options is a new airframe: it is named after its file, not after the one exported
    name = args.name if args.name is not None else (out.stem if overridden else None)
    af = airframe_from_px4(args.params, mass=args.mass, inertia=inertia, max_rpm=args.max_rpm,
                           min_rpm=args.min_rpm, rotor_inertia=args.rotor_inertia,
                           body_drag=_floats(args.body_drag, "--body-drag", (3,)), name=name)
    path = save_airframe(af, out)
    cap = capability(af)
    notes = []
    if args.max_rpm is not None:
        notes.append(f"--max-rpm {args.max_rpm:g} sets b = CT / omega_max^2 = {af.thrust_coefficient:.4g} N s^2 and "
                     f"d = |KM| b = {af.drag_coefficient:.4g} N m s^2 (the thrust at full speed stays CT)")
    if overridden:
        ttw = float(af.movement_matrix()[2] @ af.rotor_limits()[1]) / af.weight
        notes.append(f"thrust-to-weight {ttw:.3g} with {af.mass:.4g} kg")
    print(f"wrote {path}: {af.name}, {af.n_rotors} rotors, {af.mass:.4g} kg, 0..{af.max_rpm:.0f} rpm; "
          f"{cap.explain()}" + "".join(f"; {n}" for n in notes))
    return 0
