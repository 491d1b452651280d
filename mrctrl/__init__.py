"""mrctrl: modelling and control design of multirotor UAVs (the core model).

Start with :mod:`mrctrl.airframes` (presets), :func:`mrctrl.model.build_model` (the symbolic model) and
:func:`mrctrl.simulation.simulate`. Conventions (frames, units, signs): :mod:`mrctrl.conventions`.

The names below are imported on first use (PEP 562), so ``import mrctrl`` and the command line start at once
and a sub-command pays only for the modules it uses.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from .errors import AirframeError, InputError, MrctrlError, NoHoverError, SolverError, UnknownPresetError

_LAZY: dict[str, str] = {
    "Airframe": "airframe", "Rotor": "airframe",
    "Model": "model", "build_model": "model",
    "BodyWrench": "plant", "body_wrench": "plant", "Ground": "ground",
    "REFERENCES": "references", "get_reference": "references",
    "ExitStatus": "simulation", "RpmSchedule": "simulation", "SimulationResult": "simulation",
    "simulate": "simulation",
    "HoverTrim": "trim", "hover_trim": "trim",
    "CompositeWind": "wind", "DrydenTurbulence": "wind", "NoWind": "wind", "OneMinusCosineGust": "wind",
    "SteadyWind": "wind", "parse_wind_spec": "wind",
}

if TYPE_CHECKING:  # pragma: no cover
    from .airframe import Airframe, Rotor
    from .ground import Ground
    from .model import Model, build_model
    from .plant import BodyWrench, body_wrench
    from .references import REFERENCES, get_reference
    from .simulation import ExitStatus, RpmSchedule, SimulationResult, simulate
    from .trim import HoverTrim, hover_trim
    from .wind import CompositeWind, DrydenTurbulence, NoWind, OneMinusCosineGust, SteadyWind, parse_wind_spec

__version__: str
"""The installed mrctrl version."""

__all__ = [
    "Airframe", "Rotor", "Model", "build_model", "body_wrench", "BodyWrench", "Ground",
    "simulate", "SimulationResult", "ExitStatus", "RpmSchedule",
    "HoverTrim", "hover_trim", "get_reference", "REFERENCES", "parse_wind_spec", "NoWind", "SteadyWind",
    "OneMinusCosineGust", "DrydenTurbulence", "CompositeWind",
    "AirframeError", "InputError", "MrctrlError", "NoHoverError", "SolverError", "UnknownPresetError",
]


def __getattr__(name: str) -> Any:
    if name == "__version__":
        from .version import mrctrl_version

        value: Any = mrctrl_version()
    elif name in _LAZY:
        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    else:
        raise AttributeError(f"module 'mrctrl' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY, "__version__"})
