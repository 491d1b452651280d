"""The ``mrctrl`` command line.

This module sits on top of the three packages: it is the only one that imports from ``mrctrl``,
``controllers`` and ``analysis`` alike (each package registers its own sub-commands).

    mrctrl info [--airframe NAME|FILE.toml] [--tilt DEG] [--scheme radial|tangential] [--json]
    mrctrl simulate --scenario paper-table2 --out DIR
    mrctrl paper --out DIR
    mrctrl report controllability ...     (analysis)
    mrctrl allocate --wrench ...          (controllers.allocation)
    mrctrl track --trajectory ...         (controllers.mpc)
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .errors import MrctrlError


def add_airframe_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--airframe", default=None, help="preset name (default, hexa_x, hexa_plus, quad_x, quad_plus, "
                                                    "octo_x) or an airframe .toml file; default: the paper's Hexa X")
    p.add_argument("--tilt", type=float, default=None, help="tilt angle gamma [deg]")
    p.add_argument("--scheme", choices=("radial", "tangential"), default=None, help="tilt scheme")
    p.add_argument("--configuration", choices=("inward", "outward"), default=None,
                   help="radial tilt: CR of eq. 11 (inward, default) or eq. 10 (outward)")


def airframe_from_args(args: argparse.Namespace):
    from .airframe_io import resolve_airframe

    return resolve_airframe(args.airframe, args.tilt, args.scheme, getattr(args, "configuration", None))


def info_dict(af) -> dict[str, Any]:
    """What ``mrctrl info --json`` prints."""
    from .trim import hover_trim

    E = af.movement_matrix()
    sv = np.linalg.svd(E, compute_uv=False)
    rank = int(np.sum(sv > sv[0] * 1e-9))
    d: dict[str, Any] = {
        "name": af.name,
        "n_rotors": af.n_rotors,
        "mass": af.mass,
        "weight": af.weight,
        "inertia": [list(r) for r in af.inertia],
        "thrust_coefficient": af.thrust_coefficient,
        "drag_coefficient": af.drag_coefficient,
        "rotor_inertia": af.rotor_inertia,
        "max_rpm": af.max_rpm,
        "tilt_deg": af.tilt_deg,
        "scheme": af.layout.scheme if af.layout else None,
        "configuration": af.layout.configuration if af.layout else None,
        "rotors": [{"motor": i + 1, "position": list(r.position), "axis": list(r.axis), "spin": r.spin}
                   for i, r in enumerate(af.rotors)],
        "movement_matrix": E.tolist(),
        "rank": rank,
        "singular_values": sv.tolist(),
        "condition_number": float(sv[0] / sv[-1]) if sv[-1] > 0 else None,
    }
    try:
        trim = hover_trim(af)
        d["hover_rpm"] = trim.rpm.tolist()
        d["hover_omega_squared"] = trim.omega_squared.tolist()
    except MrctrlError as exc:
        d["hover_rpm"] = None
        d["hover_error"] = str(exc)
    return d


def _cmd_info(args: argparse.Namespace) -> int:
    af = airframe_from_args(args)
    d = info_dict(af)
    if args.json:
        print(json.dumps(d, indent=2))
        return 0
    print(af.describe())
    print("\nE_B (rows Fx, Fy, Fz, tau_x, tau_y, tau_z; columns motors 1..n; per unit omega^2):")
    print(np.array2string(np.array(d["movement_matrix"]), precision=4, max_line_width=140))
    print(f"rank {d['rank']}, singular values {np.array(d['singular_values']).round(9).tolist()}")
    print("hover rpm:", np.round(d["hover_rpm"], 2).tolist() if d["hover_rpm"] else d["hover_error"])
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    from .paper import table2_metrics
    from .scenarios import SCENARIOS

    if args.scenario not in SCENARIOS:
        raise MrctrlError(f"unknown scenario {args.scenario!r}; known: {', '.join(SCENARIOS)}")
    af = airframe_from_args(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    res = SCENARIOS[args.scenario](af, dt=args.dt, method=args.method, progress=True)
    res.to_csv(out / "trajectory.csv")
    res.to_npz(out / "trajectory.npz")
    res.plot(out / "position.png", title=f"{args.scenario} on {af.name}")
    summary = {"scenario": args.scenario, "airframe": af.name, "status": res.status.value, "message": res.message,
               "wall_time_s": res.wall_time, **table2_metrics(res)}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))
    return 0 if res.completed else 1


def _sections() -> list[tuple[str, Any]]:
    """(title, paper_section function) for each package, in the order of the paper index."""
    from analysis.paper import paper_section as analysis_section
    from controllers.allocation.paper import paper_section as allocation_section
    from controllers.mpc.paper import paper_section as mpc_section

    from .paper import core_section

    return [("model", core_section), ("analysis", analysis_section), ("allocation", allocation_section),
            ("mpc", mpc_section)]


def _number_section(markdown: str, number: int) -> str:
    """Give the section's first ``## `` heading the number it has in the index (sections are written
    independently, each by its own package)."""
    lines = markdown.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("## "):
            lines[i] = f"## {number}. " + re.sub(r"^\d+\.\s*", "", line[3:])
            break
    return "\n".join(lines)


def _cmd_paper(args: argparse.Namespace) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    parts = ["# mrctrl: the paper \"Mathematical Modelling of Multirotor UAV\" reproduced and extended", "",
             "Generated by `mrctrl paper` on the built-in default airframe (the paper's Hexa X).", ""]
    timings = []
    sections = _sections()
    only = set(args.only.split(",")) if args.only else None
    for name, fn in sections:
        if only and name not in only:
            continue
        t0 = time.perf_counter()
        print(f"[mrctrl paper] section {name} ...", file=sys.stderr)
        text = fn(out / name, progress=not args.quiet)
        parts.append(_number_section(text, len(timings) + 1).replace("](", f"]({name}/").replace(
            f"]({name}/http", "](http"))
        timings.append((name, time.perf_counter() - t0))
    parts += ["", "---", "Section run times: " + ", ".join(f"{n} {s:.1f} s" for n, s in timings)]
    (out / "index.md").write_text("\n".join(parts) + "\n")
    print(f"wrote {out / 'index.md'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mrctrl", description="Multirotor modelling, analysis and control.")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("info", help="airframe, E_B, rank, singular values, hover rpm")
    add_airframe_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_info)

    p = sub.add_parser("simulate", help="run a built-in scenario")
    p.add_argument("--scenario", default="paper-table2", help="scenario name (paper-table2)")
    add_airframe_arguments(p)
    p.add_argument("--dt", type=float, default=1e-3, help="plant step [s]")
    p.add_argument("--method", choices=("rk4", "cvodes"), default="rk4", help="integrator")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("paper", help="reproduce the paper on the default airframe (all sections)")
    p.add_argument("--out", default="paper", help="output folder (default: ./paper)")
    p.add_argument("--only", default=None, help="comma-separated sections: model,analysis,allocation,mpc")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_paper)

    from analysis.cli import add_subparser as add_report
    from controllers.allocation.cli import add_subparser as add_allocate
    from controllers.mpc.cli import add_subparser as add_track

    add_report(sub)
    add_allocate(sub)
    add_track(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except MrctrlError as exc:
        print(f"mrctrl: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
