"""Exceptions of mrctrl. Each subclasses a built-in so that callers can catch ``ValueError`` without
knowing the library, and the narrow type when they do."""

from __future__ import annotations


class MrctrlError(Exception):
    """Base class of every mrctrl exception."""


class AirframeError(MrctrlError, ValueError):
    """An airframe, rotor or airframe file is invalid; the message names the field and the value."""


class UnknownPresetError(AirframeError, KeyError):
    """An airframe preset name is not known; the message lists the known ones."""

    def __str__(self) -> str:  # KeyError would otherwise repr() the message
        return str(self.args[0]) if self.args else ""


class InputError(MrctrlError, ValueError):
    """A call argument (state, input, wrench, time grid, option) is invalid."""


class NoHoverError(MrctrlError, ValueError):
    """The airframe cannot hover within its rotor limits."""


class ResultError(MrctrlError, RuntimeError):
    """A result was asked to raise for its status (``raise_for_status()``) and did not succeed."""


class SolverError(ResultError):
    """A numerical solver failed and the caller asked for an exception instead of a fallback."""


def did_you_mean(value: object, choices: object) -> str:
    """``" (did you mean 'x'?)"`` for the choice closest to ``value`` (difflib, cutoff 0.6), or ``""``: the hint
    that the one-line errors of a typo carry."""
    import difflib

    names = [str(c) for c in choices]  # type: ignore[attr-defined]
    match = difflib.get_close_matches(str(value), names, n=1, cutoff=0.6)
    return f" (did you mean {match[0]!r}?)" if match and match[0] != str(value) else ""
