"""``mrctrl design``: search for the best fault-tolerant, fully actuated rotor layout of a vehicle.

    mrctrl design [--rotors N | --arms DEG,DEG,...] [--spins balanced|all|PNPNPN,...]
                  [--cant-signs all|spins|alternating|+-+-+-,...] [--cant DEG,...] [--dihedral DEG,...]
                  [--combine product|separate] [--max-tilt DEG] [--min-authority F] [--min-thrust-to-weight X]
                  [--min-losses K] [--margin-threshold F]
                  [--objective authority,losses,power,...] [--airframe BASE] [--thrust-to-weight X | --max-rpm RPM]
                  [--refine condition,authority,power|none] [--refine-max-tilt DEG] [--refine-starts N]
                  [--no-sensitivity]
                  [--sensitivity-thrust-to-weight X] [--authority-threshold F] [--no-figure] [--json] [--quiet]
                  [--fly recommended|pareto|none] [--fly-seeds N] --out DIR

The vehicle parameters (mass, inertia, b, d, rotor limits, arm length) come from ``--airframe`` (default: the
paper's Hexa X), ``--thrust-to-weight`` rescales omega_max so that the flat design has that ratio. The search
enumerates every spin order x cant-sign pattern x cant angle x dihedral of the ring, reduced by its rotations
and mirrors, refines the Pareto designs' per-rotor angles, repeats the search without the upper rotor limit and
with a higher thrust-to-weight ratio, and writes ``DIR/pareto.csv``, ``DIR/classes.csv``, ``DIR/pareto.png``,
``DIR/designs/*.toml`` (airframe files every command loads), ``DIR/report.md`` and ``DIR/manifest.json``
(:mod:`analysis.design.files`). ``--fly`` then flies the recommended design (default), one design per group of
the front that is equal in every objective (``pareto``), or none, through every single loss the analysis
certifies, on the ideal and the realistic plant with the NMPC, SE(3) and the LQR
(:func:`controllers.tracking.flight_check.fly_losses`); the report, ``pareto.csv`` and the verdict line give
the flight-verified losses beside the analytic count, and say so when a certified loss did not fly. Exit code 0
when a feasible design was found, 1 when none is (the files are written either way), 2 on bad input.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from typing import Any

from ..errors import InputError
from .common import PRESET_HELP, add_authority_threshold, print_json


def add_subparser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``design`` on an argparse sub-parser collection; returns the new parser."""
    p = subparsers.add_parser("design", help="search the best fault-tolerant, fully actuated rotor layout",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rotors", type=int, default=None,
                   help="rotors on an equally spaced ring, no arm on the nose (default: the base airframe's arms)")
    p.add_argument("--arms", default=None, help="explicit arm angles chi [deg], comma-separated (CCW from -Y_B)")
    p.add_argument("--spins", default="balanced",
                   help="spin orders: balanced (default), all, or comma-separated patterns like PNPNPN (P = CW)")
    p.add_argument("--cant-signs", default="all",
                   help="cant-sign patterns: all (default), spins, alternating, or patterns like +-+-+-")
    p.add_argument("--cant", default="0,10,20,30", help="cant angles [deg], one per design (default 0,10,20,30)")
    p.add_argument("--dihedral", default="0", help="dihedral angles [deg], + outward, one per design (default 0)")
    p.add_argument("--combine", choices=("product", "separate"), default="product",
                   help="every cant with every dihedral on the same rotors (product, default) or the tangential and "
                        "radial families separately (separate)")
    p.add_argument("--max-tilt", type=float, default=None, help="largest rotor tilt from +Z_B [deg]")
    p.add_argument("--min-authority", type=float, default=None,
                   help="minimum lateral authority (fraction of the weight) of a feasible design")
    p.add_argument("--min-thrust-to-weight", type=float, default=None, help="minimum thrust-to-weight ratio")
    p.add_argument("--min-losses", type=int, default=None, help="minimum single rotor losses survived")
    p.add_argument("--margin-threshold", type=float, default=0.01,
                   help="torque margin (fraction of m g L) from which a survived loss counts for the recommendation "
                        "(default 0.01)")
    p.add_argument("--objective", default=None,
                   help="Pareto objectives among authority, losses, margin, power, effort, condition, volume, "
                        "thrust (default authority,losses,power)")
    p.add_argument("--airframe", default=None, help=PRESET_HELP + " whose vehicle parameters are used")
    p.add_argument("--thrust-to-weight", type=float, default=None,
                   help="rescale omega_max so that the flat design has this thrust-to-weight ratio")
    p.add_argument("--max-rpm", type=float, default=None, help="set the rotor speed limit [rpm]")
    p.add_argument("--refine", default="condition,authority,power",
                   help="refinement objectives in order (condition, authority, power) or none")
    p.add_argument("--refine-max-tilt", type=float, default=None, help="tilt bound of the refinement [deg]")
    p.add_argument("--refine-starts", type=int, default=8,
                   help="discrete Pareto designs refined (the most losses survived first; default 8)")
    p.add_argument("--no-sensitivity", action="store_true",
                   help="skip the searches without the upper rotor limit and at a higher thrust-to-weight")
    p.add_argument("--sensitivity-thrust-to-weight", type=float, default=None,
                   help="the higher thrust-to-weight ratio of the sensitivity search (default 3)")
    add_authority_threshold(p)
    p.add_argument("--no-figure", action="store_true", help="skip pareto.png")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=0, metavar="N",
                       help="evaluate the design classes on an embedded Dask cluster of N worker processes "
                            "(default 0: in this process; worth it for spaces of many thousand designs)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="evaluate them on the running Dask cluster whose scheduler is at ADDRESS "
                            "(tcp://HOST:PORT; its workers run the same mrctrl)")
    p.add_argument("--fly", choices=("recommended", "pareto", "none"), default="recommended",
                   help="fly the recommended design (default), one design per equal-objective group of the front, "
                        "or none through every single loss the analysis certifies (ideal and realistic plant, "
                        "NMPC, SE(3), LQR): the flight-verified losses")
    p.add_argument("--fly-seeds", type=int, default=1, metavar="N",
                   help="seeds per plant and controller of the flights (default 1)")
    p.add_argument("--json", action="store_true", help="print the study summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=run)
    return p


def _floats(text: str, option: str) -> tuple[float, ...]:
    parts = [p.strip() for p in str(text).split(",") if p.strip()]
    if not parts:
        raise InputError(f"{option} must be comma-separated numbers [deg], got {text!r}")
    out = []
    for p in parts:
        try:
            v = float(p)
        except ValueError as exc:
            raise InputError(f"{option} must be comma-separated numbers [deg], got {p!r} in {text!r}") from exc
        if not math.isfinite(v):
            raise InputError(f"{option} values must be finite, got {p!r}")
        out.append(v)
    return tuple(out)


def build_study_inputs(args: argparse.Namespace) -> dict[str, Any]:
    """The :func:`analysis.design.design_study` arguments described by parsed ``design`` options."""
    from analysis.design import Constraints, Design, DesignSpace, Vehicle, ring_arm_angles

    from ..airframe_io import resolve_airframe
    from ..conventions import rpm_to_rad_s

    if args.rotors is not None and args.arms is not None:
        raise InputError("give --rotors or --arms, not both")
    base = resolve_airframe(args.airframe)
    if args.arms is not None:
        chi = _floats(args.arms, "--arms")
    elif args.rotors is not None:
        chi = ring_arm_angles(args.rotors)
    else:
        chi = tuple(sorted(Design.from_airframe(base).chi_deg))
    if args.thrust_to_weight is not None and args.max_rpm is not None:
        raise InputError("give --thrust-to-weight or --max-rpm, not both")
    omega_max = None
    if args.max_rpm is not None:
        if not (math.isfinite(args.max_rpm) and args.max_rpm > 0):
            raise InputError(f"--max-rpm must be > 0 rpm, got {args.max_rpm!r}")
        omega_max = float(rpm_to_rad_s(args.max_rpm))
    vehicle = Vehicle.from_airframe(base, n_rotors=len(chi), thrust_to_weight=args.thrust_to_weight,
                                    omega_max=omega_max)
    space = DesignSpace.ring(len(chi), spins=args.spins, cant_signs=args.cant_signs,
                             cant_deg=_floats(args.cant, "--cant"), dihedral_deg=_floats(args.dihedral, "--dihedral"),
                             max_tilt_deg=args.max_tilt, chi_deg=chi, combine=args.combine)
    if not any(True for _ in space.designs()):
        raise InputError(f"the design space is empty: every design exceeds --max-tilt {args.max_tilt!r}")
    constraints = Constraints(max_tilt_deg=args.max_tilt, min_thrust_to_weight=args.min_thrust_to_weight,
                              min_authority=args.min_authority, min_losses_survived=args.min_losses,
                              margin_threshold=args.margin_threshold)
    refine_text = str(args.refine).strip()
    refine = () if refine_text in ("none", "") else tuple(p.strip() for p in refine_text.split(",") if p.strip())
    from analysis.design.refine import REFINE_OBJECTIVES

    bad = [r for r in refine if r not in REFINE_OBJECTIVES]
    if bad:
        raise InputError(f"--refine must be 'none' or objectives among {', '.join(REFINE_OBJECTIVES)}, "
                         f"got {args.refine!r}")
    if args.refine_starts < 0:
        raise InputError(f"--refine-starts must be >= 0, got {args.refine_starts!r}")
    if args.refine_max_tilt is not None and not (math.isfinite(args.refine_max_tilt) and 0 < args.refine_max_tilt < 90):
        raise InputError(f"--refine-max-tilt must be in (0, 90) deg, got {args.refine_max_tilt!r}")
    if args.sensitivity_thrust_to_weight is not None and not (
            math.isfinite(args.sensitivity_thrust_to_weight) and args.sensitivity_thrust_to_weight > 1):
        raise InputError(f"--sensitivity-thrust-to-weight must be > 1, got {args.sensitivity_thrust_to_weight!r}")
    base_ref = base.name if base.n_rotors == len(chi) else None
    return dict(space=space, vehicle=vehicle, constraints=constraints, objectives=args.objective, refine=refine,
                refine_max_tilt_deg=args.refine_max_tilt, refine_starts=args.refine_starts,
                sensitivity=not args.no_sensitivity,
                sensitivity_thrust_to_weight=args.sensitivity_thrust_to_weight,
                references=((f"base airframe {base_ref} as it is", base),) if base_ref else (),
                authority_threshold=args.authority_threshold)


def fly_designs(study: Any, which: str, seeds: int, client: Any = None, progress: bool = False
                ) -> list[tuple[str, dict[str, Any]]]:
    """(label, flight check dict) of the designs ``which`` names ("recommended" or "pareto": the first of each
    group of front designs equal in every objective that claims a loss), flown by
    :func:`controllers.tracking.flight_check.fly_losses`."""
    from analysis.design.objectives import equivalence_groups
    from controllers.tracking.flight_check import fly_losses

    chosen = study.chosen
    designs = [chosen] if which == "recommended" else \
        [g[0] for g in equivalence_groups(study.pareto, study.objectives) if (g[0].losses_survived or 0) > 0]
    if which == "pareto" and chosen is not None and all(d is not chosen for d in designs):
        designs.insert(0, chosen)
    out = []
    for i, e in enumerate(designs):
        name = f"{i + 1:02d}-{e.design.spin_string}"
        af = e.design.airframe(study.vehicle, name)
        plants = ("ideal", "realistic") if af.motor is not None else ("ideal",)  # realistic needs motor dynamics
        check = fly_losses(af, plants=plants, seeds=tuple(range(seeds)), client=client, progress=progress)
        out.append((e.design.label, check.to_dict()))
    return out


def run(args: argparse.Namespace) -> int:
    """Execute ``mrctrl design``."""
    from analysis.design import design_study
    from analysis.design.files import prepare_output_dir, write_study

    inputs = build_study_inputs(args)  # every option checked before --out is created (a refused call leaves nothing)
    if isinstance(args.workers, bool) or args.workers < 0:
        raise InputError(f"--workers must be an integer >= 0 (0: in this process), got {args.workers!r}")
    if isinstance(args.fly_seeds, bool) or args.fly_seeds < 1:
        raise InputError(f"--fly-seeds must be an integer >= 1, got {args.fly_seeds!r}")
    out = prepare_output_dir(args.out)  # before the long work
    cluster: Any = contextlib.nullcontext(None)
    if args.scheduler is not None or args.workers > 0:
        from controllers.campaign import local_client, remote_client

        cluster = remote_client(args.scheduler) if args.scheduler is not None else local_client(args.workers)
    with cluster as client:
        study = design_study(**inputs, progress=not args.quiet and sys.stderr.isatty(), client=client)
        if args.fly != "none" and study.chosen is not None:
            study = study.with_flights(fly_designs(study, args.fly, args.fly_seeds, client,
                                                   progress=not args.quiet and sys.stderr.isatty()))
    files = write_study(study, out, figure=not args.no_figure,
                        cli_options={k: v for k, v in vars(args).items() if k != "func"})
    if args.json:
        print_json(study.to_dict())
    else:
        print(study.message)
        print(f"wrote {files.report_md}, {files.pareto_csv}, {len(files.designs)} design file(s)"
              + (f" and {files.figure}" if files.figure else ""))
    return 0 if study.ok else 1
