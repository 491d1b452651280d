"""The simulated vehicle when it is not the controller's model: motor lag, rotor aerodynamics, parameter
dispersion and sensors (:class:`PlantModel`), plus the computation delay (:class:`Delay`) and rotor failures
mid-flight (:class:`RotorFailureEvent`) that :func:`mrctrl.simulation.simulate` applies.

The controllers in :mod:`controllers` predict with the paper's model (:mod:`mrctrl.model`: a rigid body, thrust
``b omega^2`` along each rotor axis, drag torque ``d omega^2``, linear body drag on the air-relative velocity).
A closed-loop result is only evidence when the plant differs from that model by a known amount; this module
describes how. Every effect is off in the ``"ideal"`` preset (the paper's model: today's behaviour, bit for bit)
and on in ``"realistic"``.

Effects (frames and signs of :mod:`mrctrl.conventions`: E Z-up, B FLU, PR = +1 for a CW rotor)
    * **Motor dynamics** (:class:`MotorDynamics`): each rotor speed omega_i [rad/s] is a state following the
      commanded speed ``omega_c = sqrt(u_c)`` with the first-order lag
      ``d omega / dt = (omega_c - omega) / tau`` (``tau = time_constant_up`` when speeding up, ``_down`` when
      slowing down), limited to ``|d omega / dt| <= slew_limit``; the rotor limits are the airframe's. Thrust and
      drag torque use the actual speed; the gyroscopic torque ``J_r w x sum PR_i omega_i n_i`` and the reaction
      torque of the rotors' acceleration ``J_r sum PR_i (d omega_i / dt) n_i`` act on the body.
    * **Rotor aerodynamics** (:class:`RotorAerodynamics`, the model of RotorPy, Folk et al. 2023,
      ``rotorpy/vehicles/multirotor.py``): with ``v_i = R^T (v - wind) + w x p_i`` the air-relative velocity
      of rotor i's hub in B, each rotor adds the force
      ``F_i = -omega_i (k_d (v_i - (n_i . v_i) n_i) + k_z (n_i . v_i) n_i)`` at ``p_i`` (rotor drag, or H-force,
      in the rotor plane, and the axial-inflow thrust change), and its torque ``p_i x F_i``; the translational
      lift ``k_h |v_inplane|^2`` along n_i, the blade-flapping moment ``-k_flap omega_i (v_i x n_i)`` and the
      frame's quadratic drag ``-|v| diag(c_D) v`` (:class:`~mrctrl.propulsion.RotorAerodynamics`: RotorPy's
      ``compute_body_wrench`` for rotors along body z, which :func:`body_wrench` reproduces).
    * **The ground** (:mod:`mrctrl.ground`, the ``ground`` of :func:`mrctrl.simulation.simulate`): contact forces at
      the feet and, with ``RotorAerodynamics.ground_effect``, each rotor's Cheeseman-Bennett thrust gain.
    * **Battery** (:class:`~mrctrl.battery.Battery`, optional ``battery``): b and d scale with
      ``(V / V_nominal)^2`` of the sagging terminal voltage.
    * **Parameter dispersion** (:class:`Dispersion`, relative standard deviations, seeded): mass, principal
      inertias, a centre-of-gravity offset [m] (the rotors sit at ``p_i - delta`` from the true centre of
      gravity), and per-rotor thrust and drag coefficients b_i, d_i. :meth:`PlantModel.vehicle` draws one
      :class:`TrueVehicle` from a seed; the controllers keep the nominal airframe.
    * **Sensors** (:class:`SensorModel`): the controller sees the state sampled at ``rate`` [Hz] (None: at every
      control step), ``latency`` [s] old, with white noise and a constant per-run bias (drawn from the seed) on
      position [m], attitude (a rotation vector in B [rad]), velocity [m/s] and body rates [rad/s].

The ``realistic`` preset flies the **airframe's own** nominal motor dynamics and rotor aerodynamics
(:class:`mrctrl.airframe.Airframe` ``motor`` and :meth:`~mrctrl.airframe.Airframe.nominal_rotor_aerodynamics`,
scaled from the thrust coefficient and rotor size where the airframe gives none: :mod:`mrctrl.propulsion`), and
its centre-of-gravity offsets are a fraction of the arm length, so that one preset fits a 30 g quadrotor and an
8 kg octorotor. ``motors = "airframe"`` / ``aerodynamics = "airframe"`` in a plant file say the same;
:meth:`PlantModel.for_airframe` resolves a plant for one vehicle (InputError when the airframe gives no motor
time constant: it does not scale with size, see :mod:`mrctrl.propulsion`).

Provenance of the ``realistic`` preset (see :data:`REALISTIC_PROVENANCE`; "engineering" marks a judgement,
no primary source): dispersion mass 2 %, inertia 10 %, centre of gravity 1.8 % (x, y) and 3.6 % (z) of the arm
length (5 / 5 / 10 mm on the default hexarotor's 0.275 m arms), b 5 % (Molchanov et al. 2019's thrust
asymmetry, uniform +-10 %, sigma 5.8 %), d 10 % and the motor time constants 10 % (engineering); sensors of a
good onboard estimate (RTK-GNSS or vision, engineering between PX4 EKF2's GNSS defaults and motion capture):
position 1 cm, attitude 5 mrad, velocity 3 cm/s, rates 0.015 rad/s (PX4 EKF2_GYR_NOISE) with a 0.005 rad/s
bias, at 100 Hz (EKF2's 10 ms prediction period) and 10 ms latency. The default airframe's motor lag
(30 / 60 ms) and rotor aerodynamics (2.5e-4 / 4.5e-4 kg/rad) and their sources are in :mod:`mrctrl.airframes`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from .airframe import Airframe
from .battery import Battery
from .conventions import GRAVITY, N_QUATERNION_STATES, quaternion_to_rotation
from .errors import InputError, did_you_mean
from .geometry import movement_matrix_from_geometry
from .ground import N_GROUND_PARAMETERS, Ground, contact_wrench, get_ground, ground_effect_factor
from .propulsion import MotorDynamics, RotorAerodynamics
from .propulsion import checked_number as _number
from .protocols import Telemetry
from .tomlfile import read_toml

_SQRT_EPS = 1e-3  # rad/s: the model's smoothing of sqrt(u) at a stopped rotor (mrctrl.model)


def _triple(owner: str, name: str, value: Any) -> tuple[float, float, float]:
    arr = value if isinstance(value, (list, tuple, np.ndarray)) else [value] * 3
    if len(arr) != 3:
        raise InputError(f"{owner}.{name} must be one number or 3, got {value!r}")
    return tuple(_number(owner, name, v) for v in arr)  # type: ignore[return-value]


@dataclass(frozen=True)
class Dispersion:
    """One-sigma parameter dispersion: relative for ``mass``, ``inertia`` (each principal inertia), ``thrust`` and
    ``drag`` (each rotor's b_i, d_i) and ``motor_time_constant`` (one factor per vehicle on both time constants
    of the motors the plant flies: its motor and ESC set); per axis for the centre-of-gravity offset, absolute
    [m] in ``cog_offset`` plus ``cog_offset_relative`` times the airframe's arm length
    (:attr:`mrctrl.airframe.Airframe.arm_length`; :meth:`PlantModel.for_airframe` adds the two)."""

    mass: float = 0.0
    inertia: float = 0.0
    cog_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    thrust: float = 0.0
    drag: float = 0.0
    cog_offset_relative: tuple[float, float, float] = (0.0, 0.0, 0.0)
    motor_time_constant: float = 0.0

    def __post_init__(self) -> None:
        for name in ("mass", "inertia", "thrust", "drag", "motor_time_constant"):
            v = _number("Dispersion", name, getattr(self, name))
            if v >= 0.5:
                raise InputError(f"Dispersion.{name} must be a relative sigma below 0.5, got {v!r}")
            object.__setattr__(self, name, v)
        object.__setattr__(self, "cog_offset", _triple("Dispersion", "cog_offset [m]", self.cog_offset))
        object.__setattr__(self, "cog_offset_relative",
                           _triple("Dispersion", "cog_offset_relative [arm lengths]", self.cog_offset_relative))
        if max(self.cog_offset_relative) >= 0.5:
            raise InputError(f"Dispersion.cog_offset_relative must be below 0.5 arm lengths, got "
                             f"{self.cog_offset_relative!r}")

    @property
    def ideal(self) -> bool:
        """True when nothing is dispersed."""
        return not any((self.mass, self.inertia, self.thrust, self.drag, *self.cog_offset,
                        *self.cog_offset_relative, self.motor_time_constant))


@dataclass(frozen=True)
class SensorModel:
    """What the controller sees: noise and bias sigmas per state group, ``rate`` [Hz] (None: sampled at every
    control step) and ``latency`` [s] (module docstring); and the telemetry a controller may ask for
    (:class:`mrctrl.protocols.Telemetry`, sampled like the state): rotor speeds with white noise of
    ``rotor_speed`` times omega_max (an ESC's speed report), the accelerometer's specific force in B with white
    noise of ``accelerometer`` [m/s^2]."""

    position: float = 0.0
    attitude: float = 0.0
    velocity: float = 0.0
    rates: float = 0.0
    position_bias: float = 0.0
    attitude_bias: float = 0.0
    velocity_bias: float = 0.0
    rates_bias: float = 0.0
    rate: float | None = None
    latency: float = 0.0
    rotor_speed: float = 0.0
    accelerometer: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "rotor_speed", _number("SensorModel", "rotor_speed [fraction of omega_max]",
                                                        self.rotor_speed))
        object.__setattr__(self, "accelerometer", _number("SensorModel", "accelerometer [m/s^2]", self.accelerometer))
        units = {"position": "m", "attitude": "rad", "velocity": "m/s", "rates": "rad/s"}
        for group, unit in units.items():
            for name in (group, f"{group}_bias"):
                object.__setattr__(self, name, _number("SensorModel", f"{name} [{unit}]", getattr(self, name)))
        object.__setattr__(self, "rate", _number("SensorModel", "rate [Hz]", self.rate, allow_none=True, strict=True))
        object.__setattr__(self, "latency", _number("SensorModel", "latency [s]", self.latency))

    @property
    def ideal(self) -> bool:
        """True when the controller sees the true state at the control instant."""
        return self.rate is None and self.latency == 0 and not any(
            getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in ("rate", "latency"))


@dataclass(frozen=True)
class PlantModel:
    """The simulated vehicle's deviations from the controllers' model (module docstring).

    ``motors`` and ``aerodynamics`` None: the airframe's nominal values (:meth:`for_airframe` resolves them;
    the plant of a run is always resolved)."""

    name: str = "ideal"
    motors: MotorDynamics | None = field(default_factory=MotorDynamics)
    aerodynamics: RotorAerodynamics | None = field(default_factory=RotorAerodynamics)
    dispersion: Dispersion = field(default_factory=Dispersion)
    sensors: SensorModel = field(default_factory=SensorModel)
    battery: Battery | None = None

    def __post_init__(self) -> None:
        if self.battery is not None and not isinstance(self.battery, Battery):
            raise InputError(f"PlantModel.battery must be a Battery or None, got {self.battery!r}")
        if not isinstance(self.name, str) or not self.name.strip():
            raise InputError(f"PlantModel.name must be a non-empty string, got {self.name!r}")
        for name, cls in (("motors", MotorDynamics), ("aerodynamics", RotorAerodynamics),
                          ("dispersion", Dispersion), ("sensors", SensorModel)):
            value = getattr(self, name)
            if not isinstance(value, cls) and not (value is None and name in _FROM_AIRFRAME):
                raise InputError(f"PlantModel.{name} must be a {cls.__name__}"
                                 f"{' or None (the airframe' + chr(39) + 's)' if name in _FROM_AIRFRAME else ''}, "
                                 f"got {value!r}")

    @property
    def resolved(self) -> bool:
        """True when every value is concrete (no "the airframe's" placeholder)."""
        return self.motors is not None and self.aerodynamics is not None

    def _require_resolved(self, what: str) -> None:
        if not self.resolved:
            raise InputError(f"plant {self.name!r} takes motors/aerodynamics from the airframe; {what} needs "
                             "plant.for_airframe(airframe) first")

    @property
    def ideal(self) -> bool:
        """True when the plant is the controllers' own model with perfect state knowledge."""
        return self.model_ideal and self.sensors.ideal

    @property
    def model_ideal(self) -> bool:
        """True when the dynamics are the paper's model (sensors may still be imperfect); a plant that takes
        motors or aerodynamics from the airframe is not (the airframes that have none are refused)."""
        if not self.resolved:
            return False
        return (self.motors.ideal and self.aerodynamics.ideal  # type: ignore[union-attr]
                and self.dispersion.ideal and self.battery is None)

    def for_airframe(self, airframe: Airframe) -> PlantModel:
        """This plant with the airframe's values filled in: ``motors`` / ``aerodynamics`` None become the
        airframe's nominal ones (:attr:`Airframe.motor`, :meth:`Airframe.nominal_rotor_aerodynamics`), and the
        relative centre-of-gravity offset is added to the absolute one in metres of the airframe's arm length.
        InputError when the airframe gives no motor dynamics and this plant asks for them."""
        motors, aero, disp = self.motors, self.aerodynamics, self.dispersion
        if motors is None:
            if airframe.motor is None:
                raise InputError(
                    f"plant {self.name!r} flies the airframe's motor dynamics, and airframe {airframe.name!r} gives "
                    "none: add a [motor] table (time_constant_up, time_constant_down [s]) to the airframe file, or "
                    "use a plant file with its own [motors]. A motor time constant does not scale with the "
                    "vehicle's size (72 ms on a 30 g Crazyflie, 30 ms on a 2.5 kg F550: mrctrl.propulsion), so "
                    "the plant does not guess one")
            motors = airframe.motor
        if aero is None:
            aero = airframe.nominal_rotor_aerodynamics()
        if any(disp.cog_offset_relative):
            arm = airframe.arm_length
            absolute = tuple(a + r * arm for a, r in zip(disp.cog_offset, disp.cog_offset_relative, strict=True))
            disp = dataclasses.replace(disp, cog_offset=absolute, cog_offset_relative=(0.0, 0.0, 0.0))
        if motors is self.motors and aero is self.aerodynamics and disp is self.dispersion:
            return self
        return dataclasses.replace(self, motors=motors, aerodynamics=aero, dispersion=disp)

    def replace(self, **changes: Any) -> PlantModel:
        """A validated copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def vehicle(self, airframe: Airframe, seed: int = 0) -> TrueVehicle:
        """The dispersed vehicle for ``airframe`` drawn from ``seed`` (the nominal one when nothing is
        dispersed)."""
        return TrueVehicle.draw(airframe, self.for_airframe(airframe).dispersion, seed)

    def to_dict(self) -> dict[str, Any]:
        """The TOML/JSON form (:func:`plant_from_dict` inverts it): a table per part, or ``"airframe"`` for a
        part taken from the airframe."""
        out: dict[str, Any] = {"name": self.name}
        for part in _PARTS:
            value = getattr(self, part)
            out[part] = AIRFRAME_VALUES if value is None else {
                f.name: getattr(value, f.name) for f in dataclasses.fields(value) if getattr(value, f.name) is not None}
        if self.battery is not None:
            out["battery"] = {f.name: getattr(self.battery, f.name) for f in dataclasses.fields(self.battery)}
        return out


_PARTS: dict[str, type] = {"motors": MotorDynamics, "aerodynamics": RotorAerodynamics, "dispersion": Dispersion,
                           "sensors": SensorModel}
_FROM_AIRFRAME = ("motors", "aerodynamics")
AIRFRAME_VALUES = "airframe"
"""The plant-file value of ``motors`` / ``aerodynamics`` that means the airframe's nominal values."""


REALISTIC = PlantModel(
    name="realistic",
    motors=None,
    aerodynamics=None,
    dispersion=Dispersion(mass=0.02, inertia=0.10, cog_offset_relative=(0.005 / 0.275, 0.005 / 0.275, 0.010 / 0.275),
                          thrust=0.05, drag=0.10, motor_time_constant=0.10),
    sensors=SensorModel(position=0.01, attitude=0.005, velocity=0.03, rates=0.015, rates_bias=0.005, rate=100.0,
                        latency=0.010, rotor_speed=0.005, accelerometer=0.35),
)

PLANTS: dict[str, PlantModel] = {"ideal": PlantModel(), "realistic": REALISTIC}
"""The built-in plants by name."""

REALISTIC_PROVENANCE: dict[str, str] = {
    "motors = the airframe's": "Airframe.motor; the presets' values and sources in mrctrl.airframes (default "
                               "30/60 ms: MRS UAV system F550 model, up/down ratio 2 of the PX4/RotorS Gazebo model)",
    "aerodynamics = the airframe's": "Airframe.nominal_rotor_aerodynamics(): given, or k = c b / R from the thrust "
                                     "coefficient and rotor radius (mrctrl.propulsion; RotorPy's rotor model)",
    "dispersion.mass = 2 %": "engineering (a battery swap changes a 2.5 kg vehicle by 1-3 %)",
    "dispersion.inertia = 10 %": "engineering (Molchanov et al. 2019 randomisation 10 %)",
    "dispersion.cog_offset_relative = 1.8, 1.8, 3.6 % of the arm": "engineering (5, 5, 10 mm on a 0.275 m arm)",
    "dispersion.thrust = 5 %": "Molchanov et al. 2019 quad_sim: per-motor thrust uniform +-10 % (sigma 5.8 %)",
    "dispersion.drag = 10 %": "engineering",
    "dispersion.motor_time_constant = 10 %": "engineering (the airframe's nominal lag against the vehicle's motor, "
                                             "ESC and battery: a controller's motor model is never exact)",
    "sensors position/attitude/velocity = 0.01 m / 0.005 rad / 0.03 m/s": "engineering: an RTK-GNSS or vision "
                                                                          "estimate, between PX4 EKF2's GNSS "
                                                                          "defaults (0.5 m) and motion capture (1 mm)",
    "sensors rates = 0.015 rad/s, bias 0.005 rad/s": "PX4 EKF2_GYR_NOISE; residual bias engineering (Gazebo "
                                                     "turn-on bias sigma 0.0087 rad/s before calibration)",
    "sensors rate = 100 Hz, latency = 10 ms": "PX4 EKF2_PREDICT_US = 10 ms",
    "sensors rotor_speed = 0.5 % of omega_max": "engineering (ESC eRPM telemetry: a few rpm of quantisation and "
                                                "jitter at several thousand rpm)",
    "sensors accelerometer = 0.35 m/s^2": "PX4 EKF2_ACC_NOISE",
}
"""Where each value of the ``realistic`` preset comes from (full notes: the module docstring)."""

PLANT_SCHEMA = 1
"""Version of the plant file format (the optional top-level ``schema`` key; files without it are version 1)."""

_PLANT_KEYS = {"name", "schema", "battery", *_PARTS}


def plant_from_dict(data: dict[str, Any], source: str = "plant") -> PlantModel:
    """A PlantModel from the TOML form (unknown keys are errors naming the table and the key; a missing
    table or key takes the ideal value)."""
    if not isinstance(data, dict):
        raise InputError(f"{source}: expected a table, got {type(data).__name__}")
    unknown = sorted(set(data) - _PLANT_KEYS)
    if unknown:
        raise InputError(f"{source}: unknown key(s) {unknown}{did_you_mean(unknown[0], _PLANT_KEYS)}; allowed: "
                         f"{sorted(_PLANT_KEYS)}")
    if "schema" in data and (type(data["schema"]) is not int or data["schema"] != PLANT_SCHEMA):
        raise InputError(f"{source}: schema must be {PLANT_SCHEMA} (the plant file format this mrctrl reads), "
                         f"got {data['schema']!r}")
    parts: dict[str, Any] = {}
    for part, cls in (*_PARTS.items(), ("battery", Battery)):
        if part == "battery" and part not in data:
            continue
        table = data.get(part, {})
        if part in _FROM_AIRFRAME and table == AIRFRAME_VALUES:
            parts[part] = None
            continue
        if not isinstance(table, dict):
            extra = f' or "{AIRFRAME_VALUES}" (the airframe\'s nominal values)' if part in _FROM_AIRFRAME else ""
            raise InputError(f"{source}: [{part}] must be a table{extra}, got {table!r}")
        allowed = {f.name for f in dataclasses.fields(cls)}
        bad = sorted(set(table) - allowed)
        if bad:
            raise InputError(f"{source}: unknown key(s) {bad} in [{part}]{did_you_mean(bad[0], allowed)}; allowed: "
                             f"{sorted(allowed)}")
        try:
            parts[part] = cls(**table)
        except InputError as exc:
            raise InputError(f"{source}: [{part}] {exc}") from exc
    return PlantModel(name=data.get("name", Path(source).stem if source != "plant" else "custom"), **parts)


def load_plant(path: str | Path) -> PlantModel:
    """Read a plant TOML file (the form of :meth:`PlantModel.to_dict`); errors name the file and the key."""
    p = Path(path)
    data = read_toml(p, "plant file")
    data.setdefault("name", p.stem)
    return plant_from_dict(data, str(p))


def save_plant(plant: PlantModel, path: str | Path) -> Path:
    """Write a plant as TOML (:func:`load_plant` reads it back equal), atomically, with the format ``schema``."""
    import tomli_w

    from .output import write_text

    header = f"# mrctrl plant {plant.name!r}: SI units (s, rad/s, kg/rad, m, rad, Hz); see mrctrl/plant.py\n"
    data = {"schema": PLANT_SCHEMA, **plant.to_dict()}
    return write_text(path, header + tomli_w.dumps(_plain(data)))


def _plain(obj: Any) -> Any:
    """Tuples as lists (TOML/JSON-ready)."""
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


def get_plant(spec: str | PlantModel | None) -> PlantModel:
    """A plant by name (``ideal``, ``realistic``), from a ``.toml`` file, or as given; None is ideal."""
    if spec is None:
        return PLANTS["ideal"]
    if isinstance(spec, PlantModel):
        return spec
    if not isinstance(spec, str) or not spec.strip():
        raise InputError(f"plant must be 'ideal', 'realistic' or a plant .toml file, got {spec!r}")
    if spec in PLANTS:
        return PLANTS[spec]
    if spec.endswith(".toml") or Path(spec).is_file():
        return load_plant(spec)
    raise InputError(f"unknown plant {spec!r}{did_you_mean(spec, PLANTS)}; known: {', '.join(PLANTS)} or a plant .toml "
                     "file")


# ---------------------------------------------------------------------------------------------- delay, failures
@dataclass(frozen=True)
class Delay:
    """When a command reaches the motors: ``kind`` ``"none"`` (at the control instant), ``"fixed"`` (``seconds``
    later, rounded up to plant steps) or ``"measured"`` (after the controller's actual solve time, its CPU time,
    rounded up to plant steps; a solve longer than the control period holds the previous command for the
    whole period and its command is dropped)."""

    kind: str = "none"
    seconds: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("none", "fixed", "measured"):
            raise InputError(f"Delay.kind must be 'none', 'fixed' or 'measured', got {self.kind!r}")
        object.__setattr__(self, "seconds", _number("Delay", "seconds", self.seconds))
        if self.kind != "fixed" and self.seconds != 0:
            raise InputError(f"Delay.seconds applies to kind 'fixed' only, got {self.seconds!r} for {self.kind!r}")

    def describe(self) -> str:
        """``none``, ``measured`` or the delay in seconds (the ``--delay`` spelling)."""
        return f"{self.seconds:g}" if self.kind == "fixed" else self.kind


def parse_delay(spec: str | float | Delay | None) -> Delay:
    """``"none"``, ``"measured"`` or a number of seconds >= 0 -> :class:`Delay` (InputError otherwise)."""
    if spec is None:
        return Delay()
    if isinstance(spec, Delay):
        return spec
    text = str(spec).strip().lower()
    if text in ("none", "measured"):
        return Delay(text)
    try:
        seconds = float(text)
    except ValueError as exc:
        raise InputError(f"--delay must be 'none', 'measured' or seconds >= 0, got {spec!r}") from exc
    if not (math.isfinite(seconds) and seconds >= 0):
        raise InputError(f"--delay must be 'none', 'measured' or seconds >= 0, got {spec!r}")
    return Delay("fixed", seconds) if seconds > 0 else Delay()


FAILURE_MODES: tuple[str, ...] = ("off", "coast", "stuck", "efficiency")
"""How a rotor fails (:class:`RotorFailureEvent`)."""


@dataclass(frozen=True)
class RotorFailureEvent:
    """Motor ``motor`` (1-based, the airframe's numbering) fails at ``time`` [s]; the controller is told
    ``detection_delay`` [s] later (None: never).

    ``mode``, what the plant does from ``time`` on:
        * ``"off"``: the propeller comes off: no thrust, no drag torque, the rotor speed 0 at once (its angular
          momentum leaves with it);
        * ``"coast"``: the motor loses power: the command is 0 and, with motor dynamics, the rotor spins down
          through the plant's lag (``time_constant_down``), the reaction torque of its deceleration, i.e. its
          angular momentum, passing to the body; without motor dynamics (the ideal plant has no rotor states) the
          squared speed decays as ``exp(-2 t / time_constant_down)`` of the airframe's motor (InputError when it
          gives none), with no reaction torque;
        * ``"stuck"``: the motor holds the command it had just before the failure;
        * ``"efficiency"``: the motor gives only ``efficiency`` (in (0, 1)) of the commanded omega^2, i.e. of the
          thrust and drag torque (its speed is ``sqrt(efficiency)`` of the command).
    """

    motor: int
    time: float
    detection_delay: float | None = 0.0
    mode: str = "off"
    efficiency: float = 0.5

    def __post_init__(self) -> None:
        if isinstance(self.motor, bool) or not isinstance(self.motor, (int, np.integer)) or self.motor < 1:
            raise InputError(f"RotorFailureEvent.motor must be a motor number >= 1, got {self.motor!r}")
        object.__setattr__(self, "motor", int(self.motor))
        object.__setattr__(self, "time", _number("RotorFailureEvent", "time [s]", self.time))
        object.__setattr__(self, "detection_delay", _number("RotorFailureEvent", "detection_delay [s]",
                                                            self.detection_delay, allow_none=True))
        if self.mode not in FAILURE_MODES:
            raise InputError(f"RotorFailureEvent.mode must be one of {FAILURE_MODES}, got {self.mode!r}")
        k = self.efficiency
        if isinstance(k, bool) or not isinstance(k, (int, float)) or not (0.0 < float(k) < 1.0):
            raise InputError(f"RotorFailureEvent.efficiency must be in (0, 1) (the share of omega^2 the motor still "
                             f"gives), got {k!r}")
        object.__setattr__(self, "efficiency", float(k))

    @property
    def index(self) -> int:
        """The 0-based rotor index."""
        return self.motor - 1

    def describe(self) -> str:
        """The ``--fail-rotor`` spelling ``N@T[:MODE]``."""
        mode = "" if self.mode == "off" else (f":efficiency={self.efficiency:g}" if self.mode == "efficiency"
                                              else f":{self.mode}")
        return f"{self.motor}@{self.time:g}{mode}"


def check_failure_events(events: Any, n_rotors: int, owner: str) -> tuple[RotorFailureEvent, ...]:
    """``events`` as a tuple of :class:`RotorFailureEvent` for an airframe of ``n_rotors``; InputError (naming
    ``owner``) for another object, a motor that does not exist or a motor that fails twice (a second failure of
    the same motor would silently do nothing, or replace the first one's mode)."""
    out = tuple(events)
    first: dict[int, RotorFailureEvent] = {}
    for ev in out:
        if not isinstance(ev, RotorFailureEvent):
            raise InputError(f"{owner} must hold RotorFailureEvent objects, got {ev!r}")
        if ev.motor > n_rotors:
            raise InputError(f"{owner}: motor {ev.motor} does not exist; the airframe has motors 1..{n_rotors}")
        if ev.motor in first:
            raise InputError(f"{owner}: motor {ev.motor} fails twice (at {first[ev.motor].time:g} s and "
                             f"{ev.time:g} s); a motor fails once")
        first[ev.motor] = ev
    return out


_FAIL = re.compile(r"^\s*(\d+)\s*@\s*([^@:]+?)\s*(?::\s*([a-z]+)\s*(?:=\s*([^=]+?))?\s*)?$", re.IGNORECASE)


def parse_fail_rotor(spec: str, n_rotors: int | None = None, detection_delay: float | None = 0.0
                     ) -> RotorFailureEvent:
    """``"3@4.0"`` (1-based motor number @ time [s]), optionally ``:coast``, ``:stuck``, ``:off`` or
    ``:efficiency=K`` (the mode, :class:`RotorFailureEvent`) -> :class:`RotorFailureEvent`; InputError naming
    the text."""
    m = _FAIL.match(str(spec))
    if not m:
        raise InputError(f"--fail-rotor must be MOTOR@TIME[:MODE] (1-based motor number, seconds; MODE one of off, "
                         f"coast, stuck, efficiency=K), got {spec!r}")
    try:
        time_s = float(m.group(2))
    except ValueError as exc:
        raise InputError(f"--fail-rotor {spec!r}: the time must be a number of seconds") from exc
    mode = (m.group(3) or "off").lower()
    if mode not in FAILURE_MODES:
        raise InputError(f"--fail-rotor {spec!r}: the mode must be one of {', '.join(FAILURE_MODES)}, got {mode!r}"
                         f"{did_you_mean(mode, FAILURE_MODES)}")
    extra: dict[str, Any] = {}
    if mode == "efficiency":
        if m.group(4) is None:
            raise InputError(f"--fail-rotor {spec!r}: give the share the motor still gives, e.g. "
                             f"{m.group(1)}@{m.group(2)}:efficiency=0.6")
        try:
            extra["efficiency"] = float(m.group(4))
        except ValueError as exc:
            raise InputError(f"--fail-rotor {spec!r}: efficiency must be a number in (0, 1)") from exc
    elif m.group(4) is not None:
        raise InputError(f"--fail-rotor {spec!r}: mode {mode!r} takes no value")
    try:
        event = RotorFailureEvent(int(m.group(1)), time_s, detection_delay, mode, **extra)
    except InputError as exc:
        raise InputError(f"--fail-rotor {spec!r}: {exc}") from exc
    if n_rotors is not None and event.motor > n_rotors:
        raise InputError(f"--fail-rotor {spec!r}: motor {event.motor} does not exist; this airframe has motors "
                         f"1..{n_rotors}")
    return event


# ---------------------------------------------------------------------------------------------- the true vehicle
@dataclass(frozen=True, eq=False)
class TrueVehicle:
    """The simulated vehicle's parameters (a dispersed copy of an airframe): mass [kg], inertia (3, 3)
    [kg m^2], rotor positions from the true centre of gravity (3, n) [m], axes (3, n), spins (n,), per-rotor
    thrust and drag coefficients (n,) [N s^2, N m s^2], rotor inertia [kg m^2], body drag (3,) [N s/m], the
    centre-of-gravity offset (3,) [m] it was drawn with, and the factor on the plant's motor time constants."""

    airframe: Airframe
    mass: float
    inertia: np.ndarray
    positions: np.ndarray
    axes: np.ndarray
    spins: np.ndarray
    thrust_coefficients: np.ndarray
    drag_coefficients: np.ndarray
    rotor_inertia: float
    body_drag: np.ndarray
    cog_offset: np.ndarray
    motor_time_scale: float = 1.0

    @classmethod
    def draw(cls, airframe: Airframe, dispersion: Dispersion, seed: int) -> TrueVehicle:
        """Draw the vehicle for ``airframe`` with ``dispersion`` from ``seed`` (normal deviates, factors kept
        positive)."""
        n = airframe.n_rotors
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x706C616E74]))  # "plant"
        z = rng.standard_normal(3 + 1 + 3 + 2 * n)
        mass = airframe.mass * max(1.0 + dispersion.mass * z[0], 0.5)
        principal = np.diag(airframe.inertia_matrix) * np.maximum(1.0 + dispersion.inertia * z[1:4], 0.5)
        offset = np.asarray(dispersion.cog_offset) * z[4:7]
        b = airframe.thrust_coefficient * np.maximum(1.0 + dispersion.thrust * z[7:7 + n], 0.5)
        d = airframe.drag_coefficient * np.maximum(1.0 + dispersion.drag * z[7 + n:7 + 2 * n], 0.0)
        inertia = airframe.inertia_matrix.copy()
        if dispersion.inertia:
            inertia = inertia - np.diag(np.diag(inertia)) + np.diag(principal)
        # drawn after the others, so that adding it left every earlier draw of a seed as it was
        motor_scale = max(1.0 + dispersion.motor_time_constant * float(rng.standard_normal()), 0.5)
        return cls(airframe, float(mass), inertia, airframe.positions - offset[:, None], airframe.axes.copy(),
                   airframe.spins.copy(), b, d, float(airframe.rotor_inertia), np.asarray(airframe.body_drag),
                   offset, float(motor_scale))

    def movement_matrix(self) -> np.ndarray:
        """E_B (6, n) of the true vehicle (per-rotor b_i, d_i, positions from the true centre of gravity)."""
        cols = [movement_matrix_from_geometry(self.positions[:, [i]], self.axes[:, [i]], self.spins[[i]],
                                              float(self.thrust_coefficients[i]), float(self.drag_coefficients[i]))
                for i in range(self.spins.size)]
        return np.hstack(cols)


def parameter_vector(vehicle: TrueVehicle, plant: PlantModel, ground: Ground | None = None) -> np.ndarray:
    """The true vehicle, the plant's coefficients and the ground as the parameter vector of
    :func:`plant_dynamics` (one compiled Function serves every dispersed vehicle of the same rotor count and
    effects): [mass, inertia (9, column-major), positions (3n), axes (3n), spins (n), b (n), d (n), J_r, body drag
    (3), k_d, k_z, tau_up, tau_down, slew_limit, k_h, c_D (3), k_flap, the ground's 6
    (:meth:`mrctrl.ground.Ground.parameters`, zeros without a ground), rotor radius, ground effect (1 or 0), the
    battery's factor (V / V_nominal)^2 on b and d (1 here; the simulator sets it, :mod:`mrctrl.battery`)] (the
    time constants times the vehicle's ``motor_time_scale``); ``plant`` resolved (:meth:`PlantModel.for_airframe`)."""
    plant._require_resolved("parameter_vector")
    m, a = plant.motors, plant.aerodynamics
    scale = vehicle.motor_time_scale
    n = vehicle.spins.size
    ground_part = ground.parameters(vehicle.mass, n) if ground is not None and ground.contact \
        else [ground.height if ground is not None else 0.0] + [0.0] * (N_GROUND_PARAMETERS - 1)
    effect = 1.0 if ground is not None and a.ground_effect else 0.0
    return np.concatenate([
        [vehicle.mass], vehicle.inertia.T.ravel(), vehicle.positions.T.ravel(), vehicle.axes.T.ravel(),
        vehicle.spins, vehicle.thrust_coefficients, vehicle.drag_coefficients, [vehicle.rotor_inertia],
        vehicle.body_drag, [a.rotor_drag, a.inflow, scale * m.time_constant_up or 1.0,
                            scale * m.time_constant_down or 1.0, m.slew_limit or 0.0],
        [a.translational_lift or 0.0, *a.drag_coefficients, a.flapping], ground_part,
        [vehicle.airframe.propeller_radius, effect, 1.0]])


_PARAMETER_PARTS: tuple[tuple[str, int | str], ...] = (
    ("mass", 1), ("inertia", 9), ("pos", "3n"), ("axes", "3n"), ("spins", "n"), ("b", "n"), ("d", "n"),
    ("rotor_inertia", 1), ("body_drag", 3), ("k_d", 1), ("k_z", 1), ("tau_up", 1), ("tau_down", 1),
    ("slew_limit", 1), ("k_h", 1), ("c_D", 3), ("k_flap", 1), ("ground", N_GROUND_PARAMETERS), ("rotor_radius", 1),
    ("ground_effect", 1), ("battery_scale", 1))


def parameter_slices(n: int) -> dict[str, slice]:
    """Where each part of :func:`parameter_vector` sits for ``n`` rotors (names as in its docstring: mass,
    inertia, pos, axes, spins, b, d, rotor_inertia, body_drag, k_d, k_z, tau_up, tau_down, slew_limit, k_h, c_D,
    k_flap, ground, rotor_radius, ground_effect, battery_scale)."""
    out, k = {}, 0
    for name, size in _PARAMETER_PARTS:
        m = {"n": n, "3n": 3 * n}.get(size, size) if isinstance(size, str) else size
        out[name] = slice(k, k + int(m))
        k += int(m)
    return out


def _parameter_size(n: int) -> int:
    return parameter_slices(n)["battery_scale"].stop


def _unpack(p: ca.SX, n: int) -> dict[str, Any]:
    """The named parts of a :func:`parameter_vector` (symbolic)."""
    out = {name: p[sl] for name, sl in parameter_slices(n).items()}
    out["inertia"] = ca.reshape(out["inertia"], 3, 3)
    out["pos"], out["axes"] = ca.reshape(out["pos"], 3, n), ca.reshape(out["axes"], 3, n)
    return out


def _body_wrench(x: ca.SX, u_eff: ca.SX, omega_eff: ca.SX, omega_dot: ca.SX | None, wind: ca.SX, q: dict[str, Any],
                 n: int, *, aerodynamics: bool, ground: bool) -> tuple[ca.SX, ca.SX, ca.SX]:
    """(force in B, moment in B, ground force in E) on the true vehicle at state ``x`` with actual rotor speeds
    ``omega_eff`` [rad/s] and their squares ``u_eff`` (the rotors' acceleration torque with ``omega_dot``);
    module docstring."""
    R = quaternion_to_rotation(x[3:7])
    pos_e, vel, rates = x[0:3], x[7:10], x[10:13]
    axes, pos, spins = q["axes"], q["pos"], q["spins"]
    v_air = R.T @ (vel - wind)
    force = -q["body_drag"] * v_air
    torque = ca.SX.zeros(3)
    if aerodynamics:
        force = force - ca.norm_2(v_air) * (q["c_D"] * v_air)
    if ground:
        height = q["ground"][0]
    for i in range(n):
        n_i, p_i = axes[:, i], pos[:, i]
        thrust = q["b"][i] * q["battery_scale"] * u_eff[i]
        if ground:
            hub = pos_e[2] + ca.dot(R[2, :].T, p_i) - height
            thrust = thrust * (1 + q["ground_effect"] * (ground_effect_factor(hub, q["rotor_radius"]) - 1))
        f_i = thrust * n_i
        m_i = q["spins"][i] * (q["d"][i] * q["battery_scale"]) * u_eff[i] * n_i
        if aerodynamics:
            v_i = v_air + ca.cross(rates, p_i)
            axial = ca.dot(n_i, v_i)
            inplane = v_i - axial * n_i
            f_i = f_i + q["k_h"] * ca.sumsqr(inplane) * n_i \
                - omega_eff[i] * (q["k_d"] * inplane + q["k_z"] * axial * n_i)
            m_i = m_i - q["k_flap"] * omega_eff[i] * ca.cross(v_i, n_i)
        force = force + f_i
        torque = torque + ca.cross(p_i, f_i) + m_i
    torque = torque + q["rotor_inertia"] * ca.cross(rates, axes @ (spins * omega_eff))
    if omega_dot is not None:
        torque = torque + q["rotor_inertia"] * (axes @ (spins * omega_dot))
    ground_force = ca.SX.zeros(3)
    if ground:
        feet = ca.vertcat(pos[0:2, :], -q["ground"][5] * ca.DM.ones(1, n))
        ground_force, ground_torque = contact_wrench(pos_e, vel, R, rates, feet, q["ground"])
        torque = torque + ground_torque
    return force, torque, ground_force


def plant_dynamics(n_rotors: int, *, motors: bool, aerodynamics: bool, slew: bool, ground: bool = False
                   ) -> ca.Function:
    """``plant_dynamics(x, u, wind, disturbance, p) -> xdot`` of a true vehicle (module docstring), for
    ``n_rotors`` rotors with or without motor dynamics, rotor aerodynamics, a slew limit and the ground (contact
    and ground effect, :mod:`mrctrl.ground`); ``p`` is :func:`parameter_vector`.

    ``x`` is the 13-state quaternion state (:mod:`mrctrl.conventions`), followed by the n rotor speeds [rad/s]
    when the motors have dynamics; ``u`` the commanded omega^2 (n) [rad^2/s^2]; ``wind`` the air velocity in E
    (3); ``disturbance`` [force in E (3) N, torque in B (3) N m]."""
    n = int(n_rotors)
    nx = N_QUATERNION_STATES + (n if motors else 0)
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", n)
    wind = ca.SX.sym("wind", 3)
    dist = ca.SX.sym("disturbance", 6)
    p = ca.SX.sym("p", _parameter_size(n))
    q = _unpack(p, n)
    if motors:
        omega_c = ca.sqrt(ca.fmax(u, 0))  # the commanded speed, exact (the plant is integrated, not linearised)
        omega = x[13:]
        omega_dot = (omega_c - omega) / ca.if_else(omega_c > omega, q["tau_up"], q["tau_down"])
        if slew:
            omega_dot = ca.fmin(ca.fmax(omega_dot, -q["slew_limit"]), q["slew_limit"])
        omega_eff = ca.fmax(omega, 0)
        u_eff = omega_eff**2
    else:  # the model's smoothed sqrt (mrctrl.model): with ideal motors this plant is the paper's model
        omega_eff = ca.sqrt(ca.fmax(u, 0) + _SQRT_EPS**2) - _SQRT_EPS
        omega_dot, u_eff = None, ca.fmax(u, 0)
    force, torque, ground_force = _body_wrench(x, u_eff, omega_eff, omega_dot, wind, q, n,
                                               aerodynamics=aerodynamics, ground=ground)
    R = quaternion_to_rotation(x[3:7])
    mass, inertia, rates = q["mass"], q["inertia"], x[10:13]
    acc = (R @ force + ground_force + dist[0:3]) / mass + ca.DM([0.0, 0.0, -GRAVITY])
    wdot = ca.solve(inertia, torque - ca.cross(rates, inertia @ rates) + dist[3:6])
    qv = x[3:7]
    qw, qx, qy, qz = qv[0], qv[1], qv[2], qv[3]
    pr, qr, rr = rates[0], rates[1], rates[2]
    dq = 0.5 * ca.vertcat(-qx * pr - qy * qr - qz * rr, qw * pr + qy * rr - qz * qr, qw * qr + qz * pr - qx * rr,
                          qw * rr + qx * qr - qy * pr) + (1 - ca.dot(qv, qv)) * qv
    parts = [x[7:10], dq, acc, wdot] + ([omega_dot] if motors else [])
    return ca.Function("plant_dynamics", [x, u, wind, dist, p], [ca.vertcat(*parts)],
                       ["x", "u", "wind", "disturbance", "p"], ["xdot"], {"cse": True})


@functools.lru_cache(maxsize=64)
def plant_rk4_step(n_rotors: int, dt: float | None, *, motors: bool, aerodynamics: bool, slew: bool,
                   ground: bool = False) -> ca.Function:
    """One RK4 step of :func:`plant_dynamics` over ``dt`` [s] (quaternion re-normalised, rotor speeds kept
    >= 0): ``(x, u, wind, disturbance, p) -> x_next``; with ``dt`` None the step length is a sixth input ``h``
    [s] (the latency predictor's steps, :mod:`controllers.latency`). Built once per process for its arguments
    (60 ms with the motors and aerodynamics: most of a compiled closed loop's run before)."""
    f = plant_dynamics(n_rotors, motors=motors, aerodynamics=aerodynamics, slew=slew, ground=ground)
    nx = f.size1_in(0)
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", f.size1_in(1))
    wind, dist, p = ca.SX.sym("wind", 3), ca.SX.sym("disturbance", 6), ca.SX.sym("p", f.size1_in(4))
    h = ca.SX.sym("h") if dt is None else dt
    k1 = f(x, u, wind, dist, p)
    k2 = f(x + h / 2 * k1, u, wind, dist, p)
    k3 = f(x + h / 2 * k2, u, wind, dist, p)
    k4 = f(x + h * k3, u, wind, dist, p)
    xn = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    q = xn[3:7]
    parts = [xn[0:3], q / ca.norm_2(q), xn[7:N_QUATERNION_STATES]]
    if nx > N_QUATERNION_STATES:
        parts.append(ca.fmax(xn[N_QUATERNION_STATES:], 0))
    ins, names = [x, u, wind, dist, p], ["x", "u", "wind", "disturbance", "p"]
    if dt is None:
        ins, names = [*ins, h], [*names, "h"]
    return ca.Function("plant_rk4_step", ins, [ca.vertcat(*parts)], names, ["x_next"], {"cse": True})


class BodyWrench(NamedTuple):
    """The body force [N] and moment about the centre of gravity [N m], both in B."""

    force: np.ndarray
    moment: np.ndarray


@functools.lru_cache(maxsize=32)
def _wrench_function(n: int, aerodynamics: bool, ground: bool) -> ca.Function:
    x, omega = ca.SX.sym("x", N_QUATERNION_STATES), ca.SX.sym("omega", n)
    wind, p = ca.SX.sym("wind", 3), ca.SX.sym("p", _parameter_size(n))
    q = _unpack(p, n)
    force, torque, ground_force = _body_wrench(x, omega**2, omega, None, wind, q, n, aerodynamics=aerodynamics,
                                               ground=ground)
    R = quaternion_to_rotation(x[3:7])
    return ca.Function("body_wrench", [x, omega, wind, p], [force + R.T @ ground_force, torque])


def body_wrench(airframe: Airframe, plant: PlantModel | str | None, state: Any, rotor_speeds: Any,
                wind: Any = None, ground: Ground | float | None = None, seed: int | None = None) -> BodyWrench:
    """The plant's body force and moment in B at one state: the code :func:`mrctrl.simulation.simulate`
    integrates (:func:`plant_dynamics`), to check mrctrl against another simulator.

    ``state``: the 13-state ``[p (E) m, q (w, x, y, z), v (E) m/s, omega (B) rad/s]``; ``rotor_speeds`` (n,) the
    actual rotor speeds [rad/s] (>= 0); ``wind``: the air velocity in E [m/s] (None: still air); ``ground``: a
    :class:`~mrctrl.ground.Ground` or its height [m] (contact forces and, when the plant has it, ground effect);
    ``seed``: the dispersed vehicle drawn from that seed (None: the nominal airframe). Gravity is not included, nor
    the reaction torque of the rotors' acceleration (it needs the commanded speeds: :func:`plant_dynamics`)."""
    if not isinstance(airframe, Airframe):
        raise InputError(f"airframe must be an mrctrl Airframe, got {type(airframe).__name__}")
    model = get_plant(plant).for_airframe(airframe)
    n = airframe.n_rotors
    x = _finite_array("state", state, N_QUATERNION_STATES)
    if not np.linalg.norm(x[3:7]) > 0:
        raise InputError(f"state: the quaternion x[3:7] must not be zero, got {x[3:7].tolist()}")
    x[3:7] /= np.linalg.norm(x[3:7])
    omega = _finite_array("rotor_speeds [rad/s]", rotor_speeds, n)
    if np.any(omega < 0):
        raise InputError(f"rotor_speeds [rad/s] must be >= 0, got {omega.tolist()}")
    w = np.zeros(3) if wind is None else _finite_array("wind [m/s]", wind, 3)
    g = get_ground(ground)
    if seed is None:
        vehicle = TrueVehicle.draw(airframe, Dispersion(), 0)
    else:
        vehicle = model.vehicle(airframe, seed)
    aero = model.aerodynamics
    f = _wrench_function(n, not aero.ideal, g is not None and (g.contact or bool(aero.ground_effect)))  # type: ignore[union-attr]
    force, moment = f(x, omega, w, parameter_vector(vehicle, model, g))
    return BodyWrench(np.array(force).ravel(), np.array(moment).ravel())


def _finite_array(name: str, value: Any, size: int) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be {size} numbers, got {value!r}") from exc
    if arr.size != size or not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be {size} finite numbers, got {value!r}")
    return arr


# ---------------------------------------------------------------------------------------------- sensors
def _rotvec_quaternion(v: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        return np.array([1.0, *(0.5 * v)])
    axis = v / angle
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


class Sensors:
    """The measurement process of one run (:class:`SensorModel` with its seed). ``measure(states, k, dt)`` gives
    the 13-state the controller sees at plant step k (states (N, >=13) the true trajectory so far)."""

    def __init__(self, model: SensorModel, seed: int) -> None:
        self.model = model
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x73656E73]))  # "sens"
        self._rng = rng
        self.bias = {g: getattr(model, f"{g}_bias") * rng.standard_normal(3)
                     for g in ("position", "attitude", "velocity", "rates")}
        self._sample: tuple[int, np.ndarray] | None = None
        # the telemetry's noise from its own stream: asking for it leaves the state measurements as they were
        self._telemetry_rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x74656C65]))  # "tele"

    def sample_index(self, k: int, dt: float) -> int:
        """The plant step whose state the controller sees at plant step ``k`` (sampling and latency)."""
        m = self.model
        t = k * dt - m.latency
        if m.rate is None:
            j = int(math.floor(t / dt + 1e-9))
        else:
            period = 1.0 / m.rate
            j = int(math.floor(math.floor(t / period + 1e-9) * period / dt + 1e-9))
        return min(max(j, 0), k)

    def telemetry(self, states: np.ndarray, inputs: np.ndarray, k: int, dt: float, omega_max: float) -> Telemetry:
        """The rotor speeds [rad/s] and the specific force in B [m/s^2] of the sample the controller sees at plant
        step ``k`` (:meth:`sample_index`), with their noise: the rotor-speed states of a plant with motor
        dynamics (else the square root of the applied command), and ``R^T (dv/dt + g e3)`` from the velocity
        difference of the step before."""
        m, rng = self.model, self._telemetry_rng
        j = self.sample_index(k, dt)
        x = states[j]
        if states.shape[1] > N_QUATERNION_STATES:
            speeds = np.array(x[N_QUATERNION_STATES:], dtype=float)
        else:
            speeds = np.sqrt(np.maximum(inputs[max(j - 1, 0)], 0.0))
        speeds = np.maximum(speeds + m.rotor_speed * omega_max * rng.standard_normal(speeds.size), 0.0)
        acc = (states[j, 7:10] - states[j - 1, 7:10]) / dt if j > 0 else np.zeros(3)
        R = np.asarray(quaternion_to_rotation(x[3:7]), dtype=float)
        force = R.T @ (acc + np.array([0.0, 0.0, GRAVITY])) + m.accelerometer * rng.standard_normal(3)
        return Telemetry(t=j * dt, rotor_speed=speeds, specific_force=force)

    def measure(self, states: np.ndarray, k: int, dt: float) -> np.ndarray:
        """The measured 13-state at plant step ``k``."""
        m = self.model
        if m.ideal:
            return states[k, :N_QUATERNION_STATES].copy()
        j = self.sample_index(k, dt)
        if self._sample is None or self._sample[0] != j:
            self._sample = (j, self._noisy(states[j, :N_QUATERNION_STATES]))
        return self._sample[1].copy()

    def compiled_offset(self, per: int, dt: float, steps: int) -> int | None:
        """The latency in plant steps ``d`` when the controller sees, at every control instant ``k = i per`` of a
        run of ``steps`` plant steps, the state of step ``max(k - d, 0)`` with ``0 <= d <= per``: what a compiled
        closed loop reproduces (:mod:`mrctrl.closed_loop`). None when the sampling or latency is another (a sensor
        slower than the control period, a latency longer than one)."""
        if self.model.ideal:
            return 0
        per, instants = int(per), range(0, max(int(steps), 1), int(per))
        last = instants[-1]
        d = last - self.sample_index(last, dt)
        if not 0 <= d <= per:
            return None
        return d if all(self.sample_index(k, dt) == max(k - d, 0) for k in instants) else None

    def noise_rows(self, per: int, dt: float, count: int) -> np.ndarray:
        """(count, 13) what :meth:`measure` adds at the first ``count`` control instants ``k = i per``, drawn from
        this object's stream exactly as :meth:`measure` draws (a new draw where the sampled step changes): the
        position offset (3), the attitude noise as a unit quaternion (4, multiplied on the right), the velocity
        (3) and rate (3) offsets. Consumes the stream: use a fresh :class:`Sensors` of the run's seed."""
        m, b = self.model, self.bias
        js = [self.sample_index(i * per, dt) for i in range(count)]
        new = np.array([i == 0 or js[i] != js[i - 1] for i in range(count)], dtype=bool)
        z = self._rng.standard_normal((int(new.sum()), 12))  # the draws of measure(), one (12,) after another
        which = np.cumsum(new) - 1  # the draw each instant's sample came from
        v = m.attitude * z[:, 3:6] + b["attitude"]
        angle = np.linalg.norm(v, axis=1)
        small = angle < 1e-12  # _rotvec_quaternion's rule, vectorised
        safe = np.where(small, 1.0, angle)
        dq = np.where(small[:, None], np.hstack([np.ones((v.shape[0], 1)), 0.5 * v]),
                      np.hstack([np.cos(safe / 2)[:, None], np.sin(safe / 2)[:, None] * (v / safe[:, None])]))
        drawn = np.hstack([m.position * z[:, 0:3] + b["position"], dq, m.velocity * z[:, 6:9] + b["velocity"],
                           m.rates * z[:, 9:12] + b["rates"]])
        return drawn[which] if count else np.zeros((0, 13))

    def _noisy(self, x: np.ndarray) -> np.ndarray:
        m, rng, b = self.model, self._rng, self.bias
        z = rng.standard_normal(12)
        out = x.copy()
        out[0:3] += m.position * z[0:3] + b["position"]
        dq = _rotvec_quaternion(m.attitude * z[3:6] + b["attitude"])
        q = _quat_mul(out[3:7], dq)
        out[3:7] = q / np.linalg.norm(q)
        out[7:10] += m.velocity * z[6:9] + b["velocity"]
        out[10:13] += m.rates * z[9:12] + b["rates"]
        return out
