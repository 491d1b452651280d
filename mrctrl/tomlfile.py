"""Reading the TOML files users write (airframes, plants, campaign specs): one place for the errors.

:func:`read_toml` returns the parsed table or raises the caller's error class with a message that names the
file and what is wrong with it (unreadable, not UTF-8, invalid TOML, nested too deeply, an integer too long),
never a raw ``OSError``, ``UnicodeDecodeError``, ``TOMLDecodeError`` or ``RecursionError``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from .errors import InputError, MrctrlError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib


def read_toml(path: str | Path, what: str, error: type[MrctrlError] = InputError) -> dict[str, Any]:
    """The table of the TOML file ``path``; ``what`` names the kind of file in the messages ("airframe file",
    "plant file", "campaign spec"); ``error``: the exception class raised (a :class:`~mrctrl.errors.MrctrlError`)."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise error(f"cannot read {what} {str(p)!r}: {exc.strerror or exc}") from exc
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{p}: not UTF-8 text ({exc.reason} at byte {exc.start})") from exc
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{p}: invalid TOML: {exc}") from exc
    except RecursionError as exc:
        raise error(f"{p}: invalid TOML: nested too deeply") from exc
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise error(f"{p}: invalid TOML: {exc}") from exc
