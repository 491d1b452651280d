"""Airframes as TOML files (and plain dicts).

Two forms are accepted. A *layout* file follows the paper's parametrisation::

    name = "my-hexa"
    mass = 2.5                      # kg
    inertia = [0.0358, 0.0358, 0.0686]   # kg m^2, diagonal, or a 3x3 list
    thrust_coefficient = 3.13e-5    # N s^2
    drag_coefficient = 7.5e-7       # N m s^2
    rotor_inertia = 6e-5            # kg m^2
    omega_max = 544.5               # rad/s   (or max_rpm = 5200)
    body_drag = [0.25, 0.25, 0.35]  # N s/m
    rotor_radius = 0.124            # m (optional; default: estimated from the hub spacing)
    [motor]                         # optional: nominal motor dynamics (the realistic plant needs them)
    time_constant_up = 0.03         # s
    time_constant_down = 0.06       # s
    [rotor_aerodynamics]            # optional: default scaled from b and the rotor radius
    rotor_drag = 2.5e-4             # kg/rad
    inflow = 4.5e-4                 # kg/rad
    [layout]
    chi_deg = [0, 180, 120, 300, 60, 240]
    arm_length = 0.275
    spins = [1, -1, 1, -1, -1, 1]
    tilt_deg = 20.0
    scheme = "tangential"

or lists the rotors explicitly (``[[rotors]]`` tables with ``position``, ``axis``, ``spin``). Unknown keys
raise :class:`~mrctrl.errors.AirframeError` instead of being ignored (a misspelt key must not silently
drop a parameter).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from .airframe import Airframe, Rotor, airframe_from_layout, is_real_number
from .conventions import rad_s_to_rpm, rpm_to_rad_s
from .errors import AirframeError, did_you_mean
from .geometry import Layout
from .propulsion import MotorDynamics, RotorAerodynamics
from .tomlfile import read_toml

_SCALAR_KEYS = {"name", "mass", "inertia", "thrust_coefficient", "drag_coefficient", "rotor_inertia", "omega_min",
                "omega_max", "body_drag", "failed_rotors", "rotor_radius"}
_RPM_KEYS = {"min_rpm", "max_rpm"}
_LAYOUT_KEYS = {"chi_deg", "arm_length", "spins", "tilt_deg", "scheme", "configuration", "tilt_signs"}
_ROTOR_KEYS = {"position", "axis", "spin"}
_TABLES: dict[str, type] = {"motor": MotorDynamics, "rotor_aerodynamics": RotorAerodynamics}
"""Optional tables of nominal propulsion parameters (:mod:`mrctrl.propulsion`), by key."""
AIRFRAME_SCHEMA = 1
"""Version of the airframe file format (the optional top-level ``schema`` key; files without it are version 1)."""


def airframe_to_dict(af: Airframe) -> dict[str, Any]:
    """A plain, TOML-ready dict; :func:`airframe_from_dict` inverts it exactly."""
    d: dict[str, Any] = {
        "schema": AIRFRAME_SCHEMA,
        "name": af.name,
        "mass": af.mass,
        "inertia": [list(row) for row in af.inertia],
        "thrust_coefficient": af.thrust_coefficient,
        "drag_coefficient": af.drag_coefficient,
        "rotor_inertia": af.rotor_inertia,
        "omega_min": af.omega_min,
        "omega_max": af.omega_max,
        "body_drag": list(af.body_drag),
        "failed_rotors": list(af.failed_rotors),
    }
    if af.rotor_radius is not None:
        d["rotor_radius"] = af.rotor_radius
    for key in _TABLES:
        value = getattr(af, key)
        if value is not None:
            d[key] = {k: list(v) if isinstance(v, tuple) else v for k, v in vars(value).items()
                      if v is not None and not (k == "flapping" and v == 0.0)}
    if af.layout is not None:
        lay = af.layout
        d["layout"] = {"chi_deg": list(lay.chi_deg), "arm_length": lay.arm_length, "spins": list(lay.spins),
                       "tilt_deg": lay.tilt_deg, "scheme": lay.scheme, "configuration": lay.configuration}
        if lay.tilt_signs is not None:
            d["layout"]["tilt_signs"] = list(lay.tilt_signs)
    else:
        d["rotors"] = [{"position": list(r.position), "axis": list(r.axis), "spin": r.spin} for r in af.rotors]
    return d


def airframe_from_dict(data: dict[str, Any], source: str = "airframe") -> Airframe:
    """Build and validate an Airframe from a dict of the file format above."""
    if not isinstance(data, dict):
        raise AirframeError(f"{source}: expected a table, got {type(data).__name__}")
    structural = {"layout", "rotors", "schema", *_TABLES}
    unknown = set(data) - _SCALAR_KEYS - _RPM_KEYS - structural
    if unknown:
        allowed = sorted(_SCALAR_KEYS | _RPM_KEYS | structural)
        raise AirframeError(f"{source}: unknown key(s) {sorted(unknown)}{did_you_mean(sorted(unknown)[0], allowed)}; "
                            f"allowed: {allowed}")
    if "schema" in data and (type(data["schema"]) is not int or data["schema"] != AIRFRAME_SCHEMA):
        raise AirframeError(f"{source}: schema must be {AIRFRAME_SCHEMA} (the airframe file format this mrctrl "
                            f"reads), got {data['schema']!r}")
    params = {k: v for k, v in data.items() if k in _SCALAR_KEYS}
    for key, cls in _TABLES.items():
        if key not in data:
            continue
        table = data[key]
        if not isinstance(table, dict):
            raise AirframeError(f"{source}: [{key}] must be a table, got {table!r}")
        allowed = set(cls.__dataclass_fields__)
        bad = sorted(set(table) - allowed)
        if bad:
            raise AirframeError(f"{source}: unknown [{key}] key(s) {bad}; allowed: {sorted(allowed)}")
        try:
            params[key] = cls(**table)
        except ValueError as exc:
            raise AirframeError(f"{source}: [{key}] {exc}") from exc
    if "name" in params and not isinstance(params["name"], str):
        raise AirframeError(f"{source}: name must be a string, got {params['name']!r}")
    for key, target in (("min_rpm", "omega_min"), ("max_rpm", "omega_max")):
        if key in data:
            if target in data:
                raise AirframeError(f"{source}: give {target} or {key}, not both")
            if not is_real_number(data[key]):
                raise AirframeError(f"{source}: {key} must be a number [rpm], got {data[key]!r}")
            params[target] = float(rpm_to_rad_s(data[key]))
    missing = {"mass", "inertia", "thrust_coefficient", "drag_coefficient"} - set(params)
    if missing:
        raise AirframeError(f"{source}: missing required key(s) {sorted(missing)}")
    if ("layout" in data) == ("rotors" in data):
        raise AirframeError(f"{source}: give exactly one of [layout] or [[rotors]]")
    if "layout" in data:
        lay = data["layout"]
        if not isinstance(lay, dict):
            raise AirframeError(f"{source}: [layout] must be a table")
        bad = set(lay) - _LAYOUT_KEYS
        if bad:
            raise AirframeError(f"{source}: unknown [layout] key(s) {sorted(bad)}; allowed: {sorted(_LAYOUT_KEYS)}")
        try:
            for key in ("chi_deg", "spins", "tilt_signs"):
                if key in lay and not isinstance(lay[key], list):
                    raise AirframeError(f"[layout] {key} must be a list, got {lay[key]!r}")
            for key in ("scheme", "configuration"):
                if key in lay and not isinstance(lay[key], str):
                    raise AirframeError(f"[layout] {key} must be a string, got {lay[key]!r}")
            layout = Layout(
                chi_deg=tuple(lay["chi_deg"]),
                arm_length=lay["arm_length"],
                spins=tuple(lay["spins"]),
                tilt_deg=lay.get("tilt_deg", 0.0),
                scheme=lay.get("scheme", "radial"),
                configuration=lay.get("configuration", "inward"),
                tilt_signs=tuple(lay["tilt_signs"]) if "tilt_signs" in lay else None,
            )
            return airframe_from_layout(layout, **params)
        except KeyError as exc:
            raise AirframeError(f"{source}: [layout] is missing {exc.args[0]!r}") from exc
        except AirframeError as exc:
            raise AirframeError(f"{source}: {exc}") from exc
        except (TypeError, ValueError, OverflowError) as exc:
            raise AirframeError(f"{source}: bad [layout] value: {exc}") from exc
    if not isinstance(data["rotors"], list):
        raise AirframeError(f"{source}: [[rotors]] must be an array of tables, got {data['rotors']!r}")
    try:
        rotors = []
        for i, r in enumerate(data["rotors"]):
            if not isinstance(r, dict):
                raise AirframeError(f"rotor {i + 1} must be a table")
            bad = set(r) - _ROTOR_KEYS
            if bad or _ROTOR_KEYS - set(r):
                raise AirframeError(f"rotor {i + 1} needs exactly keys {sorted(_ROTOR_KEYS)}, got {sorted(r)}")
            try:
                rotors.append(Rotor(r["position"], r["axis"], r["spin"]))
            except AirframeError as exc:
                raise AirframeError(f"rotor {i + 1}: {exc}") from exc
        return Airframe(rotors=tuple(rotors), **params)
    except AirframeError as exc:
        raise AirframeError(f"{source}: {exc}") from exc
    except (TypeError, ValueError, OverflowError) as exc:
        raise AirframeError(f"{source}: bad value: {exc}") from exc


def load_airframe(path: str | Path) -> Airframe:
    """Read an airframe TOML file; errors name the file and the offending key or value."""
    path = Path(path)
    data = read_toml(path, "airframe file", AirframeError)
    return airframe_from_dict(data, source=str(path))


def save_airframe(af: Airframe, path: str | Path) -> Path:
    """Write an airframe as TOML (loads back equal), atomically, with the file-format ``schema``."""
    from .output import write_text

    d = airframe_to_dict(af)
    header = (f"# mrctrl airframe {af.name!r}: SI units (kg, m, s, rad); max speed "
              f"{float(rad_s_to_rpm(af.omega_max)):.0f} rpm; conventions in mrctrl/conventions.py\n")
    return write_text(path, header + tomli_w.dumps(_plain(d)))


def _plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def resolve_airframe(spec: str | None, tilt_deg: float | None = None, scheme: str | None = None,
                     configuration: str | None = None) -> Airframe:
    """CLI helper: a preset name (with tilt/scheme) or a path to a .toml file; None is the default."""
    from . import airframes

    if spec is not None and (not isinstance(spec, str) or not spec.strip()):
        raise AirframeError(f"--airframe must name a preset or an airframe .toml file, got {spec!r}")
    if spec is not None and (spec.endswith(".toml") or Path(spec).is_file()):
        if tilt_deg is not None or scheme is not None or configuration is not None:
            af = load_airframe(spec)
            if af.layout is None:
                raise AirframeError(f"{spec}: --tilt/--scheme/--configuration need a [layout] airframe file")
            return airframes.retilt(af, af.layout.tilt_deg if tilt_deg is None else tilt_deg, scheme,
                                    configuration, name=af.name)
        return load_airframe(spec)
    kw: dict[str, Any] = {}
    if tilt_deg is not None:
        kw["tilt_deg"] = tilt_deg
    if scheme is not None:
        kw["scheme"] = scheme
    if configuration is not None:
        kw["configuration"] = configuration
    return airframes.get(spec or "default", **kw)
