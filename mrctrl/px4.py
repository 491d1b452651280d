"""PX4 control-allocation geometry: export an mrctrl airframe as ``CA_*`` parameters, import it back.

What PX4 holds
    PX4's control allocator (``CA_AIRFRAME`` = 0, multirotor) builds its effectiveness matrix from
    ``CA_ROTOR_COUNT`` and, per rotor ``i`` (0-based), ``CA_ROTORi_PX/PY/PZ`` (position [m]),
    ``CA_ROTORi_AX/AY/AZ`` (thrust axis, normalised by PX4), ``CA_ROTORi_CT`` and ``CA_ROTORi_KM``, all
    in PX4's body frame FRD (X forward, Y right, Z down). In ``ActuatorEffectivenessRotors::
    computeEffectivenessMatrix`` the column of rotor ``i`` is ``thrust = CT a`` and
    ``moment = CT (p x a) - CT KM a`` (a the normalised axis), per unit of the allocator's motor output.

Definitions (PX4 parameter descriptions, control_allocator ``module.yaml``)
    ``CT``: "Thrust = CT * u^2, where u ... is the output signal sent to the motor controller" [N].
    ``KM``: "Torque = KM * Thrust. Use a positive value for a rotor with CCW rotation, negative for CW" [m].

Assumption behind CT
    mrctrl's thrust is ``b omega^2``. We take the normalised motor command ``c`` in [0, 1] to be proportional
    to rotor speed, ``c = omega / omega_max`` (an rpm-controlled or speed-linear ESC); then
    ``b omega^2 = b omega_max^2 c^2``, so ``CT = b omega_max^2`` [N] (the thrust of one rotor at full
    command). PX4's allocator works in relative thrust ``c^2``; it is converted to the signal ``c = sqrt(.)``
    when ``THR_MDL_FAC`` = 1 (``rel_thrust = f rel_signal^2 + (1 - f) rel_signal``), which is the setting
    this export matches. The effectiveness matrix per unit ``c^2`` equals ``omega_max^2`` times mrctrl's E_B
    per unit ``omega^2`` (after the frame change below).

Sign derivation (FLU -> FRD)
    S = diag(1, -1, -1) maps FLU to FRD (a rotation by pi about X, so S (p x n) = (S p) x (S n)).
    mrctrl column i: ``[b n_i; b p_i x n_i + PR_i d n_i]`` with PR = +1 for CW seen from above.
    Position ``p_px4 = S p``, axis ``a = S n``. Matching ``omega_max^2 S [force; torque]`` with PX4's column:
    thrust ``CT a = omega_max^2 b a``  ->  ``CT = b omega_max^2``;
    torque ``-CT KM a = omega_max^2 PR d a``  ->  ``KM = -PR d / b``: negative for CW, positive for CCW,
    which is PX4's documented convention. Import inverts it: ``b = CT / omega_max^2``, ``d = |KM| b``,
    ``PR = -sign(KM)``. With d = 0 the spin survives only in the sign of zero (-0.0 = CW).

Numbering
    mrctrl rotor index i (0-based, motor number i + 1, presets in PX4 motor order) is ``CA_ROTOR{i}``.

QGroundControl ``.params`` files
    Tab-separated lines ``vehicle-id component-id name value type`` with ``type`` a MAV_PARAM_TYPE
    (6 = INT32, 9 = REAL32); lines starting with ``#`` are comments (QGroundControl's
    ``ParameterManager::readParametersFromStream`` skips them and needs the five fields). Values are written
    with Python's ``repr`` (shortest exact decimal), so a file reads back bit for bit; the vehicle keeps REAL32
    (about 1e-7 relative), so a file saved back from the vehicle differs at that level.

    What PX4 does not hold is written into ``#`` comment lines ``# mrctrl.KEY = JSON`` (schema
    :data:`SCHEMA_VERSION`): ``schema``, ``version`` (mrctrl's), ``name``, ``mass`` [kg], ``inertia``
    (3x3 [kg m^2], B frame FLU), ``omega_max`` and ``omega_min`` [rad/s], ``rotor_inertia`` [kg m^2],
    ``body_drag`` [N s/m, FLU axes], ``failed_rotors`` (0-based), and the nominal propulsion
    (:mod:`mrctrl.propulsion`) ``motor`` (time constants [s], slew limit [rad/s^2]), ``rotor_aerodynamics``
    [kg/rad] and ``rotor_radius`` [m], each null when the airframe does not give it. :func:`airframe_from_px4`
    reads them back, so export followed by import without options reproduces the airframe (E_B to ~1e-15
    relative).

Sources (PX4/PX4-Autopilot on GitHub)
    * ``src/modules/control_allocator/VehicleActuatorEffectiveness/ActuatorEffectivenessRotors.cpp``
      (commit 014866564299): ``thrust = ct * axis``, ``moment = ct * position.cross(axis) - ct * km * axis``;
      ``ActuatorEffectivenessRotors.hpp``: ``NUM_ROTORS_MAX = 12``, multirotor axes are configurable.
    * ``src/modules/control_allocator/module.yaml`` (commit 00f285ea45e2): CA_ROTOR*_CT / _KM descriptions above.
    * ``src/lib/mixer_module/motor_params.yaml`` and ``functions/FunctionMotors.hpp``: THR_MDL_FAC model.
    * ``ROMFS/px4fmu_common/init.d/airframes/4001_quad_x``, ``6001_hexa_x``, ``7001_hexa_+``, ``8001_octo_x``:
      PX4's default geometries (motor 1 of Hexa X at PY = +0.5 with KM = -0.05, i.e. right and CW).
    * QGroundControl ``src/FactSystem/ParameterManager.cc`` (mavlink/qgroundcontrol): the ``.params`` format.

Not exported (PX4 has no such parameters): mass, inertia, rotor speed limits, rotor inertia, body drag, motor
time constants (PX4 has none; its per-motor slew parameters limit the output signal, not the speed), rotor
aerodynamics (EKF2_MCOEF lumps rotor drag, speed and mass into one estimator constant), name,
failed rotors (all in the comment lines), the paper ``Layout`` (an imported airframe has explicit rotors).
PX4's multirotor controllers command thrust along body Z only: tilted axes give PX4 the right effectiveness
matrix, but lateral thrust is not commanded by the stock multirotor controllers.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
from collections.abc import Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from .airframe import Airframe, Rotor
from .airframes import BODY_DRAG, DEFAULT_MASS, INERTIA, MAX_RPM, ROTOR_INERTIA
from .conventions import rad_s_to_rpm, rpm_to_rad_s
from .errors import AirframeError
from .output import write_text
from .propulsion import MotorDynamics, RotorAerodynamics

SCHEMA_VERSION: int = 1
"""Version of the ``# mrctrl.KEY = JSON`` comment schema written by :func:`write_px4_params`."""

PX4_MAX_ROTORS: int = 12
"""``ActuatorEffectivenessRotors::NUM_ROTORS_MAX`` (older PX4 releases allow 8)."""

CA_AIRFRAME_MULTIROTOR: int = 0
"""``CA_AIRFRAME`` value of PX4's multirotor effectiveness."""

MAV_PARAM_TYPE_INT32: int = 6
MAV_PARAM_TYPE_REAL32: int = 9
REAL32_MAX: float = 3.4028234663852886e38
"""The largest finite IEEE single: a REAL32 parameter of larger magnitude is refused."""

ROTOR_FIELDS: tuple[str, ...] = ("PX", "PY", "PZ", "AX", "AY", "AZ", "CT", "KM")
"""Per-rotor parameter suffixes, ``CA_ROTOR{i}_{field}``."""

FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])
"""Maps vectors in mrctrl's body frame (FLU) to PX4's (FRD); it is its own inverse."""

_INT_PARAMS = ("CA_AIRFRAME", "CA_ROTOR_COUNT")
_ROTOR_RE = re.compile(r"CA_ROTOR(\d+)_(PX|PY|PZ|AX|AY|AZ|CT|KM)")
_NAME_RE = re.compile(r"[A-Za-z0-9_.\-]{1,16}")
_NUMBER_RE = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_NONFINITE = {"nan", "+nan", "-nan", "inf", "+inf", "-inf", "infinity", "+infinity", "-infinity"}
_META_RE = re.compile(r"#\s*mrctrl\.([A-Za-z_][A-Za-z0-9_]*)\s*=\s*(.*)")
_META_KEYS = ("schema", "version", "name", "mass", "inertia", "omega_max", "omega_min", "rotor_inertia",
              "body_drag", "failed_rotors", "motor", "rotor_aerodynamics", "rotor_radius")
_SAME_COEFFICIENT_RTOL = 1e-6  # REAL32 rounding on the vehicle is ~6e-8


def _mrctrl_version() -> str:
    try:
        return metadata.version("mrctrl")
    except metadata.PackageNotFoundError:
        return "unknown"


def rotor_param(index: int, field: str) -> str:
    """The PX4 parameter name ``CA_ROTOR{index}_{field}`` of a 0-based rotor index (motor number index + 1)."""
    if field not in ROTOR_FIELDS:
        raise AirframeError(f"rotor parameter field must be one of {ROTOR_FIELDS}, got {field!r}")
    return f"CA_ROTOR{int(index)}_{field}"


# ---------------------------------------------------------------------------------------------- export
def px4_parameters(airframe: Airframe) -> dict[str, int | float]:
    """PX4's control-allocation geometry parameters of ``airframe`` (see the module docstring).

    Returns ``{"CA_AIRFRAME": 0, "CA_ROTOR_COUNT": n, "CA_ROTOR0_PX": ..., ...}`` in this order, rotor i
    (0-based, motor number i + 1) as ``CA_ROTORi_*``: position [m] and unit thrust axis in FRD,
    ``CT = b omega_max^2`` [N] and ``KM = -PR d / b`` [m] (> 0 for CCW rotors). Raises AirframeError for
    more than :data:`PX4_MAX_ROTORS` rotors.
    """
    if not isinstance(airframe, Airframe):
        raise AirframeError(f"px4_parameters needs an Airframe, got {type(airframe).__name__}")
    n = airframe.n_rotors
    if n > PX4_MAX_ROTORS:
        raise AirframeError(f"PX4 holds at most {PX4_MAX_ROTORS} rotors (CA_ROTOR_COUNT), airframe "
                            f"{airframe.name!r} has {n}")
    ct = airframe.thrust_coefficient * airframe.omega_max * airframe.omega_max
    km = airframe.drag_coefficient / airframe.thrust_coefficient
    if not (math.isfinite(ct) and math.isfinite(km)):
        raise AirframeError(f"airframe {airframe.name!r}: CT = b omega_max^2 = {ct!r} N and KM = d/b = {km!r} m "
                            f"must be finite")
    params: dict[str, int | float] = {"CA_AIRFRAME": CA_AIRFRAME_MULTIROTOR, "CA_ROTOR_COUNT": n}
    for i, rotor in enumerate(airframe.rotors):
        p = FLU_TO_FRD @ np.asarray(rotor.position)
        a = FLU_TO_FRD @ np.asarray(rotor.axis)
        # + 0.0 turns the -0.0 of a negated zero into 0.0; KM keeps its sign even when d = 0
        values = (*(float(x) + 0.0 for x in (*p, *a)), ct, math.copysign(km, -rotor.spin))
        for field, value in zip(ROTOR_FIELDS, values, strict=True):
            params[rotor_param(i, field)] = value
    return params


def px4_effectiveness(params: Mapping[str, Any]) -> np.ndarray:
    """PX4's effectiveness matrix of the parameters (``ActuatorEffectivenessRotors::computeEffectivenessMatrix``):
    (6, n), rows [Mx, My, Mz, Fx, Fy, Fz] in FRD [N m, N] per unit motor output c^2; column i is
    ``[CT p_i x a_i - CT KM_i a_i; CT a_i]`` with a_i the normalised CA_ROTORi_AX/AY/AZ."""
    n = int(params["CA_ROTOR_COUNT"])
    eff = np.zeros((6, n))
    for i in range(n):
        axis = np.array([float(params[rotor_param(i, f)]) for f in ("AX", "AY", "AZ")])
        axis = axis / np.linalg.norm(axis)
        pos = np.array([float(params[rotor_param(i, f)]) for f in ("PX", "PY", "PZ")])
        ct, km = float(params[rotor_param(i, "CT")]), float(params[rotor_param(i, "KM")])
        eff[0:3, i] = ct * np.cross(pos, axis) - ct * km * axis
        eff[3:6, i] = ct * axis
    return eff


def movement_matrix_from_px4(params: Mapping[str, Any], omega_max: float) -> np.ndarray:
    """mrctrl's E_B (6, n) [per unit omega^2, rows [F; tau] in FLU] from PX4's effectiveness, with the motor
    output c = omega / omega_max (so c^2 = omega^2 / omega_max^2)."""
    eff = px4_effectiveness(params)
    wrench_frd = np.vstack([eff[3:6], eff[0:3]])
    return np.kron(np.eye(2), FLU_TO_FRD) @ wrench_frd / float(omega_max) ** 2


def _metadata(airframe: Airframe) -> dict[str, Any]:
    return {
        "schema": SCHEMA_VERSION,
        "version": _mrctrl_version(),
        "name": airframe.name,
        "mass": airframe.mass,
        "inertia": [list(row) for row in airframe.inertia],
        "omega_max": airframe.omega_max,
        "omega_min": airframe.omega_min,
        "rotor_inertia": airframe.rotor_inertia,
        "body_drag": list(airframe.body_drag),
        "failed_rotors": list(airframe.failed_rotors),
        "motor": None if airframe.motor is None else dataclasses.asdict(airframe.motor),
        "rotor_aerodynamics": None if airframe.rotor_aerodynamics is None else
        dataclasses.asdict(airframe.rotor_aerodynamics),
        "rotor_radius": airframe.rotor_radius,
    }


def _format_value(value: int | float) -> tuple[str, int]:
    if isinstance(value, int) and not isinstance(value, bool):
        return str(value), MAV_PARAM_TYPE_INT32
    return repr(float(value)), MAV_PARAM_TYPE_REAL32


def px4_params_text(airframe: Airframe, vehicle_id: int = 1, component_id: int = 1) -> str:
    """The QGroundControl ``.params`` text :func:`write_px4_params` writes (geometry + ``# mrctrl.`` lines)."""
    for label, value in (("vehicle_id", vehicle_id), ("component_id", component_id)):
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 255:
            raise AirframeError(f"{label} must be a MAVLink id, an integer in 1..255, got {value!r}")
    params = px4_parameters(airframe)
    meta = _metadata(airframe)
    lines = [
        f"# Onboard parameters for Vehicle {vehicle_id}",
        "#",
        "# Stack: PX4 Pro",
        f"# PX4 control-allocation geometry of mrctrl airframe {airframe.name!r}, written by mrctrl "
        f"{meta['version']} (mrctrl.px4, schema {SCHEMA_VERSION}).",
        f"# {airframe.n_rotors} rotors, CA_ROTOR{{i}} = motor i+1; PX4 body frame FRD (X forward, Y right, Z down).",
        "# CT = b omega_max^2 [N] (thrust at full command, command proportional to rotor speed, THR_MDL_FAC 1); "
        "KM = -PR d/b [m], > 0 for CCW.",
        f"# Speed limits {float(rad_s_to_rpm(airframe.omega_min)):.0f}..{airframe.max_rpm:.0f} rpm, "
        f"mass {airframe.mass:.6g} kg.",
        "#",
        "# Lines '# mrctrl.KEY = JSON' hold what PX4 does not (SI units: kg, kg m^2, rad/s, N s/m; body frame FLU).",
        "# airframe_from_px4 (Python module mrctrl.px4) reads them back.",
    ]
    lines += [f"# mrctrl.{key} = {json.dumps(value)}" for key, value in meta.items()]
    lines += ["#", "# Vehicle-Id\tComponent-Id\tName\tValue\tType"]
    for name, value in params.items():
        text, mav_type = _format_value(value)
        lines.append(f"{vehicle_id}\t{component_id}\t{name}\t{text}\t{mav_type}")
    return "\n".join(lines) + "\n"


def write_px4_params(airframe: Airframe, path: str | os.PathLike[str], *, vehicle_id: int = 1,
                     component_id: int = 1) -> Path:
    """Write ``airframe`` as a QGroundControl ``.params`` file, atomically; returns the path.

    The text is built first, then written to a temporary file in the target folder (created if missing),
    flushed to disk and moved over ``path`` with ``os.replace``: readers see the old file or the complete new
    one, never a partial one, and the temporary file is removed if anything fails (the error propagates).
    ``vehicle_id`` must match the vehicle's MAV_SYS_ID for QGroundControl to load the file (PX4 default 1).
    """
    text = px4_params_text(airframe, vehicle_id, component_id)
    path = Path(path)
    mode = path.stat().st_mode & 0o777 if path.exists() else 0o644
    return write_text(path, text, mode=mode)


# ---------------------------------------------------------------------------------------------- import
class _Parsed:
    """Values read from a .params file, with the line each came from (for error messages)."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.values: dict[str, Any] = {}
        self.lines: dict[str, int] = {}

    def where(self, name: str) -> str:
        return f"{self.source}:{self.lines[name]}" if name in self.lines else self.source


def _parse_number(text: str, where: str, name: str) -> float:
    if text.lower() in _NONFINITE:
        raise AirframeError(f"{where}: {name} = {text!r} is not finite")
    if not _NUMBER_RE.fullmatch(text):
        raise AirframeError(f"{where}: {name} = {text!r} is not a number")
    value = float(text)
    if not math.isfinite(value):
        raise AirframeError(f"{where}: {name} = {text!r} is not finite (out of range)")
    return value


def _parse_int(text: str, where: str, what: str) -> int:
    if not re.fullmatch(r"[+-]?\d{1,10}", text):
        raise AirframeError(f"{where}: {what} must be an integer, got {text!r}")
    return int(text)


def _decode(raw: bytes, source: str) -> str:
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise AirframeError(f"{source}:{line}: not UTF-8 text (byte(s) {raw[exc.start:exc.end]!r} at offset "
                            f"{exc.start})") from exc


def _check_meta_value(key: str, value: Any, where: str) -> Any:
    def number(v: Any) -> bool:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return False
        try:
            float(v)  # a JSON integer of hundreds of digits does not fit a float
        except OverflowError:
            return False
        return True

    ok: bool
    if key == "schema":
        ok = isinstance(value, int) and not isinstance(value, bool) and value >= 1
        expected = "an integer >= 1"
    elif key in ("version", "name"):
        ok = isinstance(value, str)
        expected = "a string"
    elif key in ("mass", "omega_max", "omega_min", "rotor_inertia"):
        ok = number(value)
        expected = "a number"
    elif key == "inertia":
        ok = isinstance(value, list) and len(value) == 3 and (
            all(number(v) for v in value)
            or all(isinstance(row, list) and len(row) == 3 and all(number(v) for v in row) for row in value))
        expected = "3 numbers or a 3x3 list of numbers"
    elif key == "body_drag":
        ok = isinstance(value, list) and len(value) == 3 and all(number(v) for v in value)
        expected = "3 numbers"
    elif key in _PROPULSION:
        cls = _PROPULSION[key]
        ok = value is None or (isinstance(value, dict) and set(value) <= set(cls.__dataclass_fields__)
                               and all(v is None or number(v) for v in value.values()))
        expected = f"null or a table of {sorted(cls.__dataclass_fields__)}"
    elif key == "rotor_radius":
        ok = value is None or number(value)
        expected = "null or a number"
    else:  # failed_rotors
        ok = isinstance(value, list) and all(isinstance(v, int) and not isinstance(v, bool) for v in value)
        expected = "a list of 0-based rotor indices"
    if not ok:
        raise AirframeError(f"{where}: mrctrl.{key} must be {expected}, got {value!r}")
    return value


_PROPULSION = {"motor": MotorDynamics, "rotor_aerodynamics": RotorAerodynamics}


def _parse_text(text: str, source: str) -> _Parsed:
    parsed = _Parsed(source)
    for lineno, raw_line in enumerate(text.split("\n"), start=1):
        line = raw_line.rstrip("\r")
        stripped = line.strip()
        where = f"{source}:{lineno}"
        if not stripped:
            continue
        if stripped.startswith("#"):
            match = _META_RE.fullmatch(stripped)
            if match is None:
                if re.match(r"#\s*mrctrl\.", stripped):
                    raise AirframeError(f"{where}: malformed mrctrl comment {stripped!r}; expected "
                                        f"'# mrctrl.KEY = JSON'")
                continue
            key, value_text = match.group(1), match.group(2)
            if key not in _META_KEYS:
                raise AirframeError(f"{where}: unknown key mrctrl.{key}; known: {', '.join(_META_KEYS)}")
            name = f"mrctrl.{key}"
            if name in parsed.values:
                raise AirframeError(f"{where}: {name} given twice (first on line {parsed.lines[name]})")
            try:
                value = json.loads(value_text)
            except (ValueError, RecursionError) as exc:
                raise AirframeError(f"{where}: {name} = {value_text!r} is not valid JSON") from exc
            parsed.values[name] = _check_meta_value(key, value, where)
            parsed.lines[name] = lineno
            continue
        fields = stripped.split()
        if len(fields) != 5:
            raise AirframeError(f"{where}: expected 5 tab-separated fields (vehicle id, component id, name, value, "
                                f"type), got {len(fields)} in {line!r}")
        vehicle, component, name, value_text, type_text = fields
        _parse_int(vehicle, where, "the vehicle id")
        _parse_int(component, where, "the component id")
        mav_type = _parse_int(type_text, where, "the MAV_PARAM_TYPE")
        if not 1 <= mav_type <= 10:
            raise AirframeError(f"{where}: MAV_PARAM_TYPE must be 1..10 (6 = INT32, 9 = REAL32), got {mav_type}")
        if not _NAME_RE.fullmatch(name):
            raise AirframeError(f"{where}: {name!r} is not a parameter name (1-16 letters, digits, '_')")
        is_int_param = name in _INT_PARAMS
        if not (is_int_param or _ROTOR_RE.fullmatch(name)):
            continue  # not geometry (a full vehicle dump holds hundreds of these)
        if name in parsed.values:
            raise AirframeError(f"{where}: {name} given twice (first on line {parsed.lines[name]})")
        if is_int_param:
            if mav_type > 8:
                raise AirframeError(f"{where}: {name} must have an integer MAV_PARAM_TYPE (6 = INT32), got "
                                    f"{mav_type}")
            number = _parse_number(value_text, where, name)
            if number != int(number):
                raise AirframeError(f"{where}: {name} = {value_text!r} must be an integer")
            parsed.values[name] = int(number)
        else:
            if mav_type not in (9, 10):
                raise AirframeError(f"{where}: {name} must have MAV_PARAM_TYPE 9 (REAL32), got {mav_type}")
            number = _parse_number(value_text, where, name)
            if abs(number) > REAL32_MAX:  # the vehicle cannot hold it (and an axis of 1e308 overflowed its norm)
                raise AirframeError(f"{where}: {name} = {value_text!r} is beyond PX4's REAL32 range "
                                    f"(|x| <= {REAL32_MAX:.8g})")
            parsed.values[name] = number
        parsed.lines[name] = lineno
    _check_geometry(parsed)
    return parsed


def _check_geometry(parsed: _Parsed) -> None:
    """Rotor count and completeness; drops CA_ROTORi_* with i >= CA_ROTOR_COUNT (PX4 ignores them)."""
    values = parsed.values
    if "CA_ROTOR_COUNT" not in values:
        raise AirframeError(f"{parsed.source}: CA_ROTOR_COUNT is missing")
    count = values["CA_ROTOR_COUNT"]
    where = parsed.where("CA_ROTOR_COUNT")
    if isinstance(count, bool) or not isinstance(count, int):
        raise AirframeError(f"{where}: CA_ROTOR_COUNT must be an integer, got {count!r}")
    if not 4 <= count <= PX4_MAX_ROTORS:
        raise AirframeError(f"{where}: CA_ROTOR_COUNT = {count} is out of range; mrctrl needs at least 4 rotors and "
                            f"PX4 holds at most {PX4_MAX_ROTORS}")
    missing = [rotor_param(i, f) for i in range(count) for f in ROTOR_FIELDS if rotor_param(i, f) not in values]
    if missing:
        shown = ", ".join(missing[:8]) + (f" and {len(missing) - 8} more" if len(missing) > 8 else "")
        raise AirframeError(f"{parsed.source}: CA_ROTOR_COUNT = {count} (at {where}) but {shown} "
                            f"{'is' if len(missing) == 1 else 'are'} missing")
    for name in list(values):
        match = _ROTOR_RE.fullmatch(name)
        if match and int(match.group(1)) >= count:
            del values[name]
            parsed.lines.pop(name, None)


def _read(path: str | os.PathLike[str]) -> _Parsed:
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise AirframeError(f"cannot read PX4 parameter file {str(path)!r}: {exc.strerror or exc}") from exc
    return _parse_text(_decode(raw, str(path)), str(path))


def read_px4_params(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Parse a QGroundControl ``.params`` file into the geometry it holds.

    Returns ``{"CA_AIRFRAME": int, "CA_ROTOR_COUNT": int, "CA_ROTORi_PX": float, ...}`` for the rotors
    ``0 <= i < CA_ROTOR_COUNT`` plus any ``"mrctrl.KEY": value`` comment metadata. Other parameters (a full
    vehicle dump) are skipped once their line is checked to have the five fields. Fields may be separated by
    tabs or spaces. Raises :class:`~mrctrl.errors.AirframeError` naming the file, line and value for
    malformed lines, non-numeric or non-finite values, duplicates, a missing CA_ROTOR_COUNT or CA_ROTORi_*,
    a count outside 4..12, bad metadata and non-UTF-8 bytes.
    """
    return dict(_read(path).values)


def _parsed_from_mapping(params: Mapping[str, Any]) -> _Parsed:
    parsed = _Parsed("PX4 parameters")
    for name, value in params.items():
        if not isinstance(name, str):
            raise AirframeError(f"PX4 parameter names must be strings, got {name!r}")
        if name.startswith("mrctrl."):
            key = name[len("mrctrl."):]
            if key not in _META_KEYS:
                raise AirframeError(f"unknown key {name}; known: {', '.join(_META_KEYS)}")
            if key == "inertia" or key == "body_drag" or key == "failed_rotors":
                value = np.asarray(value).tolist() if isinstance(value, (tuple, np.ndarray)) else value
            parsed.values[name] = _check_meta_value(key, value, parsed.source)
            continue
        is_int_param = name in _INT_PARAMS
        if not (is_int_param or _ROTOR_RE.fullmatch(name)):
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise AirframeError(f"PX4 parameter {name} must be a number, got {value!r}")
        if not math.isfinite(float(value)):
            raise AirframeError(f"PX4 parameter {name} = {value!r} is not finite")
        if is_int_param:
            if float(value) != int(value):
                raise AirframeError(f"PX4 parameter {name} = {value!r} must be an integer")
            parsed.values[name] = int(value)
        else:
            parsed.values[name] = float(value)
    _check_geometry(parsed)
    return parsed


def _option(name: str, value: Any, minimum_exclusive: bool) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise AirframeError(f"{name} must be a number, got {value!r}") from exc
    if not math.isfinite(v) or (v <= 0 if minimum_exclusive else v < 0):
        raise AirframeError(f"{name} must be {'> 0' if minimum_exclusive else '>= 0'} and finite, got {value!r}")
    return v


def _common_coefficient(parsed: _Parsed, field: str, count: int) -> float:
    names = [rotor_param(i, field) for i in range(count)]
    values = [abs(parsed.values[n]) if field == "KM" else parsed.values[n] for n in names]
    ref = values[0]
    for name, v in zip(names[1:], values[1:], strict=True):
        if abs(v - ref) > _SAME_COEFFICIENT_RTOL * max(abs(ref), abs(v)):
            label = "|KM|" if field == "KM" else "CT"
            raise AirframeError(
                f"{parsed.where(name)}: {name} = {parsed.values[name]!r} differs from {names[0]} = "
                f"{parsed.values[names[0]]!r}; mrctrl airframes have one {label} for all rotors "
                f"(one b and one d)")
    return ref


def airframe_from_px4(
    params_or_path: Mapping[str, Any] | str | os.PathLike[str],
    *,
    mass: float | None = None,
    inertia: Any = None,
    max_rpm: float | None = None,
    min_rpm: float | None = None,
    rotor_inertia: float | None = None,
    body_drag: Any = None,
    name: str | None = None,
) -> Airframe:
    """The mrctrl airframe described by PX4 control-allocation parameters (a ``.params`` path or a dict).

    The geometry comes from the CA_* parameters: positions and axes FRD -> FLU, ``b = CT / omega_max^2``,
    ``d = |KM| b``, spin CW for ``KM < 0`` and CCW for ``KM > 0`` (for ``KM = 0`` the sign of zero; a plain
    0 reads as CCW). All rotors must share CT and |KM| (to 1e-6 relative). ``CA_AIRFRAME`` must be 0
    (multirotor) when present. The result lists its rotors explicitly (no paper ``Layout``).

    The other fields come, in this order of precedence, from the keyword options (``max_rpm``/``min_rpm`` in
    rpm, the rest in SI units as in :class:`~mrctrl.airframe.Airframe`), from the ``mrctrl.*`` metadata of a
    file written by :func:`write_px4_params`, or else from mrctrl's default vehicle (:mod:`mrctrl.airframes`):
    mass ``DEFAULT_MASS`` (2.5433 kg), inertia ``diag(INERTIA)`` (0.0358, 0.0358, 0.0686 kg m^2), max speed
    ``MAX_RPM`` (5200 rpm, which fixes b = CT / omega_max^2), min speed 0 rpm, rotor inertia
    ``ROTOR_INERTIA`` (6e-5 kg m^2), body drag ``BODY_DRAG`` (0.25, 0.25, 0.35 N s/m), no failed rotors, and
    name the file's stem (``"px4"`` for a dict). Errors are :class:`~mrctrl.errors.AirframeError`.
    """
    if isinstance(params_or_path, Mapping):
        parsed = _parsed_from_mapping(params_or_path)
        default_name = "px4"
    elif isinstance(params_or_path, (str, os.PathLike)):
        parsed = _read(params_or_path)
        default_name = Path(params_or_path).stem or "px4"
    else:
        raise AirframeError(f"airframe_from_px4 needs a .params path or a dict of PX4 parameters, got "
                            f"{type(params_or_path).__name__}")
    values = parsed.values
    meta = {k[len("mrctrl."):]: v for k, v in values.items() if k.startswith("mrctrl.")}
    schema = meta.get("schema", SCHEMA_VERSION)
    if schema > SCHEMA_VERSION:
        raise AirframeError(f"{parsed.where('mrctrl.schema')}: mrctrl.schema = {schema} was written by a newer "
                            f"mrctrl; this one reads schema {SCHEMA_VERSION}")
    airframe_type = values.get("CA_AIRFRAME", CA_AIRFRAME_MULTIROTOR)
    if airframe_type != CA_AIRFRAME_MULTIROTOR:
        raise AirframeError(f"{parsed.where('CA_AIRFRAME')}: CA_AIRFRAME = {airframe_type} is not a multirotor; "
                            f"mrctrl imports CA_AIRFRAME = {CA_AIRFRAME_MULTIROTOR} (multirotor)")
    count = values["CA_ROTOR_COUNT"]

    if max_rpm is not None:
        omega_max = float(rpm_to_rad_s(_option("max_rpm [rpm]", max_rpm, True)))
    else:
        omega_max = float(meta.get("omega_max", rpm_to_rad_s(MAX_RPM)))
    if min_rpm is not None:
        omega_min = float(rpm_to_rad_s(_option("min_rpm [rpm]", min_rpm, False)))
    else:
        omega_min = float(meta.get("omega_min", 0.0))
    if not (math.isfinite(omega_max) and omega_max > 0):
        raise AirframeError(f"{parsed.where('mrctrl.omega_max')}: mrctrl.omega_max must be > 0 rad/s, got "
                            f"{omega_max!r}")

    ct = _common_coefficient(parsed, "CT", count)
    km = _common_coefficient(parsed, "KM", count)
    if ct <= 0:
        raise AirframeError(f"{parsed.where(rotor_param(0, 'CT'))}: CA_ROTOR0_CT = {ct!r} must be > 0 (thrust at "
                            f"full command, N)")
    omega_max_squared = omega_max * omega_max  # not ** 2: that raises OverflowError instead of giving inf
    if not (math.isfinite(omega_max_squared) and omega_max_squared > 0):
        origin = f"max_rpm = {max_rpm!r}" if max_rpm is not None else parsed.where("mrctrl.omega_max")
        raise AirframeError(f"{origin}: omega_max = {omega_max!r} rad/s is out of range")
    b = ct / omega_max_squared
    d = km * b

    rotors = []
    for i in range(count):
        v = [values[rotor_param(i, f)] for f in ROTOR_FIELDS]
        position = FLU_TO_FRD @ np.array(v[0:3])
        axis = FLU_TO_FRD @ np.array(v[3:6])
        spin = -int(math.copysign(1.0, v[7]))
        try:
            rotors.append(Rotor(tuple(float(x) + 0.0 for x in position), tuple(float(x) + 0.0 for x in axis), spin))
        except AirframeError as exc:
            raise AirframeError(f"{parsed.where(rotor_param(i, 'AX'))}: rotor CA_ROTOR{i} (motor {i + 1}): "
                                f"{exc}") from exc

    fields: dict[str, Any] = {
        "mass": mass if mass is not None else meta.get("mass", DEFAULT_MASS),
        "inertia": inertia if inertia is not None else meta.get("inertia", np.diag(INERTIA)),
        "rotor_inertia": rotor_inertia if rotor_inertia is not None else meta.get("rotor_inertia", ROTOR_INERTIA),
        "body_drag": body_drag if body_drag is not None else meta.get("body_drag", BODY_DRAG),
        "name": name if name is not None else meta.get("name", default_name),
        "failed_rotors": tuple(meta.get("failed_rotors", ())),
        "rotor_radius": meta.get("rotor_radius"),
    }
    for key, cls in _PROPULSION.items():
        if meta.get(key) is not None:
            try:
                fields[key] = cls(**meta[key])
            except ValueError as exc:
                raise AirframeError(f"{parsed.where('mrctrl.' + key)}: mrctrl.{key}: {exc}") from exc
    try:
        return Airframe(rotors=tuple(rotors), thrust_coefficient=b, drag_coefficient=d, omega_max=omega_max,
                        omega_min=omega_min, **fields)
    except AirframeError as exc:
        raise AirframeError(f"{parsed.source}: {exc}") from exc
