"""The ``mrctrl`` command line: one module per command, argparse and printing only.

This package sits on top of the three packages: it is the only place that imports from ``mrctrl``,
``controllers`` and ``analysis`` alike.

    mrctrl info [--airframe NAME|FILE.toml] [--tilt DEG] [--scheme radial|tangential] [--json]
    mrctrl simulate --scenario paper-table2 --out DIR
    mrctrl paper --out DIR
    mrctrl report controllability ...
    mrctrl allocate --wrench ...
    mrctrl track --trajectory ...
    mrctrl design --rotors 6 --out DIR
    mrctrl export px4 --out FILE.params | mrctrl export c --allocator --out DIR
    mrctrl import px4 FILE.params --out AIRFRAME.toml
    mrctrl campaign run SPEC.toml --out DIR | mrctrl campaign report DIR
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from ..errors import MrctrlError
from . import allocate, campaign, design, export, import_px4, info, paper, report, simulate, track

COMMANDS = (info, simulate, paper, report, allocate, track, campaign, design, export, import_px4)
"""The command modules, in the order of ``mrctrl --help``."""


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser of ``mrctrl`` with every sub-command registered."""
    from ..version import mrctrl_version

    parser = argparse.ArgumentParser(prog="mrctrl", description="Multirotor modelling, analysis and control.")
    parser.add_argument("--version", action="version", version=f"mrctrl {mrctrl_version()}")
    sub = parser.add_subparsers(dest="command", required=True)
    for module in COMMANDS:
        module.add_subparser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mrctrl`` console script; returns the exit code (2 on a usage/input error)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except MrctrlError as exc:
        print(f"mrctrl: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `mrctrl ... | head`: the reader left; no traceback (the Python docs' recipe)
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
