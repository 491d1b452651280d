"""``mrctrl paper``: reproduce the paper on the default airframe (or ``--airframe``), every section, into
``DIR/index.md``.

    mrctrl paper [--out DIR] [--only model,analysis,...] [--airframe NAME|FILE.toml] [--tilt DEG]
                 [--scheme ...] [--jobs N] [--overwrite] [--quiet]

Each package contributes sections (:class:`mrctrl.sections.Section`: a title and a body); the paper numbers
them by their order here. The folder is written in one piece (staged, ``manifest.json`` last): a killed run
leaves an earlier paper untouched. The sections are independent and run in ``--jobs`` processes (default 2).
With ``--airframe`` every section runs on that airframe (its layout untilted
as the flat design, re-tilted for the tilted ones).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..errors import InputError
from .common import add_airframe_arguments, airframe_from_args

SECTION_NAMES: tuple[str, ...] = ("model", "analysis", "design", "allocation", "mpc", "faults", "ground", "export")
"""The sections of the paper, in order."""


def _section_functions() -> dict[str, Callable[..., Any]]:
    from analysis.design.paper import paper_section as design_section
    from analysis.paper import paper_section as analysis_section
    from controllers.allocation.paper import paper_section as allocation_section
    from controllers.export_paper import paper_section as export_section
    from controllers.mpc.paper import paper_section as mpc_section
    from controllers.tracking.ground_paper import paper_section as ground_section
    from controllers.tracking.paper import paper_section as faults_section

    from ..paper import core_section

    return {"model": core_section, "analysis": analysis_section, "design": design_section,
            "allocation": allocation_section, "mpc": mpc_section, "faults": faults_section, "ground": ground_section,
            "export": export_section}


def parse_only(text: str | None) -> tuple[str, ...]:
    """``--only a,b`` -> the named sections in paper order; InputError naming an unknown one."""
    if text is None:
        return SECTION_NAMES
    names = [n.strip() for n in str(text).split(",") if n.strip()]
    unknown = [n for n in names if n not in SECTION_NAMES]
    if unknown or not names:
        raise InputError(f"--only must name sections among {', '.join(SECTION_NAMES)}, got {text!r}")
    return tuple(n for n in SECTION_NAMES if n in names)


LONGEST_FIRST: tuple[str, ...] = ("design", "mpc", "faults", "analysis", "ground", "export", "model", "allocation")
"""The order in which sections are handed to parallel workers (roughly their run time, longest first)."""


def _run_section(name: str, out_dir: Path, progress: bool, airframe: Any) -> tuple[str, Any, float]:
    """One section (in this process or a worker): (name, Section, seconds)."""
    t0 = time.perf_counter()
    if progress:
        print(f"[mrctrl paper] section {name} ...", file=sys.stderr, flush=True)
    section = _section_functions()[name](out_dir, progress=progress, airframe=airframe)
    seconds = time.perf_counter() - t0
    if progress:
        print(f"[mrctrl paper] section {name} done in {seconds:.1f} s", file=sys.stderr, flush=True)
    return name, section, seconds


def parse_jobs(value: Any) -> int:
    """``--jobs``: a positive integer (default: up to 2, the cores there are)."""
    import os

    if value is None:
        return max(1, min(2, os.cpu_count() or 1))
    try:
        jobs = int(value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"--jobs must be a positive integer, got {value!r}") from exc
    if jobs < 1 or jobs != float(value):
        raise InputError(f"--jobs must be a positive integer, got {value!r}")
    return jobs


def run(args: argparse.Namespace) -> int:
    """Execute ``mrctrl paper``: the sections run in up to ``--jobs`` processes (they are independent: each
    writes its own folder), the index is written when all are done."""
    from ..output import RunFolder, write_text
    from ..sections import render_paper

    names = parse_only(args.only)
    jobs = min(parse_jobs(args.jobs), len(names))
    given = args.airframe is not None or args.tilt is not None or args.scheme is not None
    airframe = airframe_from_args(args) if given else None
    done: dict[str, tuple[Any, float]] = {}
    with RunFolder(Path(args.out), overwrite=args.overwrite, command="paper",
                   details={"sections": list(names), "airframe": None if airframe is None else airframe.name}
                   ) as run:
        if jobs == 1:
            for name in names:
                _, section, seconds = _run_section(name, run.dir / name, not args.quiet, airframe)
                done[name] = (section, seconds)
        else:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            order = sorted(names, key=lambda n: LONGEST_FIRST.index(n) if n in LONGEST_FIRST else len(LONGEST_FIRST))
            with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
                futures = [pool.submit(_run_section, name, run.dir / name, not args.quiet, airframe)
                           for name in order]
                for future in futures:
                    name, section, seconds = future.result()
                    done[name] = (section, seconds)
        sections = [(name, done[name][0]) for name in names]
        timings = [(name, done[name][1]) for name in names]
        write_text(run.dir / "index.md", render_paper(sections, timings, None if airframe is None else airframe.name))
    print(f"wrote {run.path / 'index.md'}")
    return 0


def add_subparser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``paper``."""
    p = subparsers.add_parser("paper", help="reproduce the paper on the default airframe (all sections)")
    p.add_argument("--out", default="paper", help="output folder (default: ./paper)")
    p.add_argument("--only", default=None, help="comma-separated sections: " + ",".join(SECTION_NAMES))
    add_airframe_arguments(p)
    p.add_argument("--jobs", default=None, help="sections run in this many processes (default: 2, or 1 on a "
                                                "single core)")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier paper in --out")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=run)
    return p
