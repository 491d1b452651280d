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
import re
import sys
from collections.abc import Sequence
from typing import NoReturn

from ..errors import MrctrlError, did_you_mean
from . import allocate, campaign, design, export, import_px4, info, paper, report, simulate, track

COMMANDS = (info, simulate, paper, report, allocate, track, campaign, design, export, import_px4)
"""The command modules, in the order of ``mrctrl --help``."""


class _Parser(argparse.ArgumentParser):
    """argparse with a "did you mean" hint on a mistyped choice or option (:func:`mrctrl.errors.did_you_mean`)."""

    def error(self, message: str) -> NoReturn:  # type: ignore[override]
        m = re.search(r"invalid choice: '([^']*)' \(choose from (.*)\)", message)
        if m:
            message += did_you_mean(m.group(1), re.findall(r"'([^']*)'", m.group(2)))
        m = re.search(r"unrecognized arguments: (.*)", message)
        if m:
            options = set(self._option_string_actions)
            for action in self._actions:
                for sub in getattr(action, "choices", None) or {}:
                    parser = action.choices[sub] if isinstance(action.choices, dict) else None
                    if isinstance(parser, argparse.ArgumentParser):
                        options |= set(parser._option_string_actions)
            hints = [did_you_mean(tok.split("=")[0], sorted(options)) for tok in m.group(1).split()
                     if tok.startswith("--")]
            message += "".join(h for h in hints if h)
        super().error(message)


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser of ``mrctrl`` with every sub-command registered."""
    from ..version import mrctrl_version

    parser = _Parser(prog="mrctrl", description="Multirotor modelling, analysis and control.")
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
    except OSError as exc:  # a full disk, a read-only or vanished folder: one line, not a traceback
        print(f"mrctrl: error: {os_error_line(exc)}", file=sys.stderr)
        return EXIT_OS_ERROR


EXIT_OS_ERROR = 5
"""Exit code when the system refused a file operation (README's exit codes); what was written before stays valid
(every output is written atomically)."""


def os_error_line(exc: OSError) -> str:
    """The refused file operation in words: the reason and the file(s)."""
    names = [str(n) for n in (exc.filename, exc.filename2) if n]
    reason = exc.strerror or str(exc) or type(exc).__name__
    where = f" ({' -> '.join(repr(n) for n in names)})" if names else ""
    return f"the system refused a file operation{where}: {reason}"


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
