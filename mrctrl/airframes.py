"""Airframe presets, numbered as in the PixHawk / PX4 motor layout (the paper's Fig. 1).

Each motor is placed by its heading angle a (deg clockwise from the nose, as in the PX4/ArduPilot
motor tables); the paper's arm angle is chi = 90 deg - a (CCW from the right arm, eq. 8).

========= ============================================================================================
preset    motors (number: position, spin)
========= ============================================================================================
hexa_x    1 right CW, 2 left CCW, 3 front-left CW, 4 rear-right CCW, 5 front-right CCW, 6 rear-left CW
hexa_plus 1 front CW, 2 rear CCW, 3 rear-left CW, 4 front-right CCW, 5 front-left CCW, 6 rear-right CW
quad_x    1 front-right CCW, 2 rear-left CCW, 3 front-left CW, 4 rear-right CW
quad_plus 1 right CCW, 2 left CCW, 3 front CW, 4 rear CW
octo_x    1 front-right(22.5) CW, 2 rear-left CW, 3 right-front(67.5) CCW, 4 rear-right CCW,
          5 front-left(-22.5) CCW, 6 left-rear(-112.5) CCW, 7 left-front(-67.5) CW, 8 right-rear(112.5) CW
========= ============================================================================================

Default vehicle parameters (all presets share them unless overridden) and their provenance
---------------------------------------------------------------------------------------------
* b = 3.13e-5 N s^2, d = 7.5e-7 N m s^2, J_r = 6e-5 kg m^2: the widely reused propeller identification
  of T. Bresciani, "Modelling, Identification and Control of a Quadrotor Helicopter", MSc thesis,
  Lund University, 2008 (also in Bouabdallah's OS4 papers), as the issue suggests.
* mass: chosen so that six rotors at exactly 3480 rpm (the paper's Table 2) carry the weight of the flat
  Hexa X: m = 6 b (3480 pi / 30)^2 / g = 2.5433 kg. It is derived, not typed, in :func:`default`.
* arm length l = 0.275 m: a 550 mm-class hexarotor frame (e.g. DJI F550), motor to centre.
* inertia diag(0.0358, 0.0358, 0.0686) kg m^2: six 0.125 kg motor/arm point masses at l plus a
  1.79 kg 0.2 x 0.2 x 0.1 m central box (Ixx = 6 m_m l^2 / 2 + m_b (0.2^2 + 0.1^2) / 12, Izz = 6 m_m l^2
  + m_b (0.2^2 + 0.2^2) / 12).
* rotor speed limits 0..5200 rpm: thrust-to-weight 2.2 for the flat Hexa X, a common design rule (~2).
* body drag (0.25, 0.25, 0.35) N s/m: linear drag of the order identified for 2-3 kg multirotors
  (translational drag ~0.1 N s/m per kg); it is what wind acts through in the plant.
* motor time constants 30 ms up / 60 ms down: the MRS UAV system's F550 hexarotor model (``f550.yaml``, 30 ms),
  the up/down ratio 2 of the PX4/RotorS Gazebo motor model (12.5 / 25 ms).
* rotor drag k_d = 2.5e-4 kg/rad and inflow k_z = 4.5e-4 kg/rad for the default propeller (RotorPy's rotor
  model scaled to it and PX4's EKF2_MCOEF; blade-element momentum theory and the Gazebo motor model's
  ``1 - v/25`` thrust law); an override of ``thrust_coefficient`` drops them, and the airframe then scales them
  from the new b and the rotor radius (:mod:`mrctrl.propulsion`).

Two fixed vehicles complete the zoo the controllers are tested on (:func:`zoo`):

* ``micro_quad``: a 30 g Crazyflie 2.x-class quad X (RotorPy's ``crazyflie_params``: mass, inertia
  diag(1.43e-5, 1.43e-5, 2.89e-5) kg m^2, arm 43 mm, b = 2.3e-8 N s^2, rotor drag 1.025e-6 and inflow
  7.55e-7 kg/rad, 0..2500 rad/s; yaw-moment coefficient 7.8e-10 N m s^2; motor time constant 72 ms, Eschmann
  et al. 2024, arXiv 2404.07837; 23 mm propellers; body drag 0.1 N s/m per kg, as the default's).
* ``heavy_octo``: an 8 kg octorotor of the S1000 class (engineering: arm 0.52 m, 15-inch propellers,
  b = 3.65e-5 N s^2 for a thrust-to-weight of 2 at 7000 rpm, d/b as the default's, inertia of eight 0.3 kg
  motor arms and a 5.6 kg body, motor lag 50 ms up / 100 ms down, body drag 0.1 N s/m per kg).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

import numpy as np

from .airframe import Airframe, airframe_from_layout
from .conventions import CCW, CW, GRAVITY, rpm_to_rad_s
from .errors import UnknownPresetError, did_you_mean
from .geometry import Layout
from .propulsion import MotorDynamics, RotorAerodynamics

PAPER_HOVER_RPM: float = 3480.0
"""Table 2 of the paper: the rpm at which the default Hexa X hovers."""

THRUST_COEFFICIENT: float = 3.13e-5
DRAG_COEFFICIENT: float = 7.5e-7
ROTOR_INERTIA: float = 6e-5
ARM_LENGTH: float = 0.275
INERTIA: tuple[float, float, float] = (0.0358, 0.0358, 0.0686)
MAX_RPM: float = 5200.0
BODY_DRAG: tuple[float, float, float] = (0.25, 0.25, 0.35)
MOTOR: MotorDynamics = MotorDynamics(time_constant_up=0.030, time_constant_down=0.060)
ROTOR_AERODYNAMICS: RotorAerodynamics = RotorAerodynamics(rotor_drag=2.5e-4, inflow=4.5e-4)
DEFAULT_MASS: float = 6 * THRUST_COEFFICIENT * float(rpm_to_rad_s(PAPER_HOVER_RPM)) ** 2 / GRAVITY

# (heading angle a [deg, clockwise from nose], spin) per motor number, PX4 / ArduPilot tables.
_MOTOR_TABLES: dict[str, tuple[tuple[float, int], ...]] = {
    "hexa_x": ((90, CW), (-90, CCW), (-30, CW), (150, CCW), (30, CCW), (-150, CW)),
    "hexa_plus": ((0, CW), (180, CCW), (-120, CW), (60, CCW), (-60, CCW), (120, CW)),
    "quad_x": ((45, CCW), (-135, CCW), (-45, CW), (135, CW)),
    "quad_plus": ((90, CCW), (-90, CCW), (0, CW), (180, CW)),
    "octo_x": ((22.5, CW), (-157.5, CW), (67.5, CCW), (157.5, CCW), (-22.5, CCW), (-112.5, CCW),
               (-67.5, CW), (112.5, CW)),
}


def _vehicle_params(**overrides: Any) -> dict[str, Any]:
    """The default vehicle parameters with ``overrides`` (Airframe fields, or ``max_rpm`` / ``min_rpm`` in rpm
    as in airframe files); AirframeError naming an unknown one."""
    from .airframe import is_real_number
    from .errors import AirframeError

    for key, target in (("max_rpm", "omega_max"), ("min_rpm", "omega_min")):
        if key in overrides:
            if target in overrides:
                raise AirframeError(f"give {target} or {key}, not both")
            value = overrides.pop(key)
            if not is_real_number(value):
                raise AirframeError(f"{key} must be a number [rpm], got {value!r}")
            overrides[target] = float(rpm_to_rad_s(value))
    allowed = {"mass", "inertia", "thrust_coefficient", "drag_coefficient", "rotor_inertia", "omega_min",
               "omega_max", "body_drag", "failed_rotors", "name", "motor", "rotor_aerodynamics", "rotor_radius"}
    unknown = sorted(set(overrides) - allowed)
    if unknown:
        known = sorted(allowed | {"max_rpm", "min_rpm"})
        raise AirframeError(f"unknown airframe parameter(s) {unknown}; known: {known}")
    params: dict[str, Any] = dict(
        mass=DEFAULT_MASS,
        inertia=np.diag(INERTIA),
        thrust_coefficient=THRUST_COEFFICIENT,
        drag_coefficient=DRAG_COEFFICIENT,
        rotor_inertia=ROTOR_INERTIA,
        omega_min=0.0,
        omega_max=float(rpm_to_rad_s(MAX_RPM)),
        body_drag=BODY_DRAG,
        motor=MOTOR,
        rotor_aerodynamics=None if "thrust_coefficient" in overrides else ROTOR_AERODYNAMICS,
    )
    params.update(overrides)
    return params


def from_motor_table(
    preset: str,
    tilt_deg: float = 0.0,
    scheme: str = "radial",
    configuration: str = "inward",
    arm_length: float = ARM_LENGTH,
    tilt_signs: tuple[float, ...] | None = None,
    name: str | None = None,
    **overrides: Any,
) -> Airframe:
    """Build a preset layout with any tilt; ``overrides`` replace the default vehicle parameters."""
    table = _MOTOR_TABLES[preset]
    layout = Layout(
        chi_deg=tuple(90.0 - a for a, _ in table),
        arm_length=arm_length,
        spins=tuple(s for _, s in table),
        tilt_deg=float(tilt_deg),
        scheme=scheme,
        configuration=configuration,
        tilt_signs=tilt_signs,
    )
    if name is None:
        name = preset if tilt_deg == 0 else f"{preset}-{scheme}{'-' + configuration if scheme == 'radial' else ''}" \
                                             f"-{tilt_deg:g}deg"
    return airframe_from_layout(layout, name=name, **_vehicle_params(**overrides))


def hexa_x(tilt_deg: float = 0.0, scheme: str = "radial", configuration: str = "inward", **kw: Any) -> Airframe:
    """The paper's Hexa X (Fig. 3), PX4 numbering; tilted by ``tilt_deg`` with the given scheme."""
    return from_motor_table("hexa_x", tilt_deg, scheme, configuration, **kw)


def hexa_plus(tilt_deg: float = 0.0, scheme: str = "radial", configuration: str = "inward", **kw: Any) -> Airframe:
    """Hexa + (a motor on the nose), PX4 numbering."""
    return from_motor_table("hexa_plus", tilt_deg, scheme, configuration, **kw)


def quad_x(tilt_deg: float = 0.0, scheme: str = "radial", configuration: str = "inward", **kw: Any) -> Airframe:
    """Quad X, PX4 numbering."""
    return from_motor_table("quad_x", tilt_deg, scheme, configuration, **kw)


def quad_plus(tilt_deg: float = 0.0, scheme: str = "radial", configuration: str = "inward", **kw: Any) -> Airframe:
    """Quad +, PX4 numbering."""
    return from_motor_table("quad_plus", tilt_deg, scheme, configuration, **kw)


def octo_x(tilt_deg: float = 0.0, scheme: str = "radial", configuration: str = "inward", **kw: Any) -> Airframe:
    """Octo X, PX4 numbering."""
    return from_motor_table("octo_x", tilt_deg, scheme, configuration, **kw)


def default(tilt_deg: float = 0.0, scheme: str = "radial", configuration: str = "inward", **kw: Any) -> Airframe:
    """The paper's Hexa X with documented parameters; flat, it hovers at exactly 3480 rpm (Table 2).

    ``default(tilt_deg=g)`` is the same vehicle with the rotors tilted as in the paper's analysed case
    (eq. 9 with CR of eq. 11), so it needs more than 3480 rpm to hover.
    """
    if "name" not in kw:
        kw["name"] = "default" if tilt_deg == 0 else \
            f"default-{scheme}{'-' + configuration if scheme == 'radial' else ''}-{tilt_deg:g}deg"
    return hexa_x(tilt_deg, scheme, configuration, **kw)


def micro_quad(tilt_deg: float = 0.0, scheme: str = "radial", configuration: str = "inward", **kw: Any) -> Airframe:
    """A 30 g Crazyflie 2.x-class quad X with 72 ms motors (module docstring); keyword arguments override."""
    params: dict[str, Any] = dict(
        mass=0.03, inertia=np.diag([1.43e-5, 1.43e-5, 2.89e-5]), thrust_coefficient=2.3e-8,
        drag_coefficient=7.8e-10, rotor_inertia=0.0, omega_min=0.0, omega_max=2500.0, body_drag=(0.003, 0.003, 0.003),
        motor=MotorDynamics(time_constant_up=0.072, time_constant_down=0.072),
        rotor_aerodynamics=RotorAerodynamics(rotor_drag=1.025e-6, inflow=7.55e-7), rotor_radius=0.023,
        arm_length=0.043, name="micro_quad" if tilt_deg == 0 else f"micro_quad-{scheme}-{tilt_deg:g}deg")
    params.update(kw)
    return from_motor_table("quad_x", tilt_deg, scheme, configuration, **params)


def heavy_octo(tilt_deg: float = 0.0, scheme: str = "radial", configuration: str = "inward", **kw: Any) -> Airframe:
    """An 8 kg S1000-class Octo X (module docstring); keyword arguments override."""
    b = 3.65e-5
    params: dict[str, Any] = dict(
        mass=8.0, inertia=np.diag([0.40, 0.40, 0.75]), thrust_coefficient=b,
        drag_coefficient=b * DRAG_COEFFICIENT / THRUST_COEFFICIENT, rotor_inertia=3e-4, omega_min=0.0,
        omega_max=float(rpm_to_rad_s(7000.0)), body_drag=(0.8, 0.8, 1.1),
        motor=MotorDynamics(time_constant_up=0.050, time_constant_down=0.100), rotor_radius=0.19, arm_length=0.52,
        name="heavy_octo" if tilt_deg == 0 else f"heavy_octo-{scheme}-{tilt_deg:g}deg")
    params.update(kw)
    return from_motor_table("octo_x", tilt_deg, scheme, configuration, **params)


PRESETS: dict[str, Callable[..., Airframe]] = {
    "default": default,
    "hexa_x": hexa_x,
    "hexa_plus": hexa_plus,
    "quad_x": quad_x,
    "quad_plus": quad_plus,
    "octo_x": octo_x,
    "micro_quad": micro_quad,
    "heavy_octo": heavy_octo,
}


def zoo() -> dict[str, Airframe]:
    """The vehicles every controller is tested on with its airframe-derived defaults, by label: the 30 g
    quadrotor with 72 ms motors, a 2 kg quad X, the paper's hexarotor flat, tangentially and radially tilted by
    20 deg, and the 8 kg octorotor."""
    return {
        "micro_quad": micro_quad(),
        "quad_x_2kg": quad_x(mass=2.0, name="quad_x_2kg"),
        "hexa_flat": default(),
        "hexa_tangential_20": default(20.0, "tangential"),
        "hexa_radial_20": default(20.0, "radial"),
        "heavy_octo": heavy_octo(),
    }


def get(name: str, **kw: Any) -> Airframe:
    """A preset by name (``tilt_deg``, ``scheme``, ... passed on); a clear error lists the known names."""
    key = name.replace("-", "_").lower()
    if key not in PRESETS:
        raise UnknownPresetError(f"unknown airframe preset {name!r}{did_you_mean(name, PRESETS)}; known presets: "
                                 f"{', '.join(PRESETS)}")
    return PRESETS[key](**kw)


def retilt(airframe: Airframe, tilt_deg: float, scheme: str | None = None, configuration: str | None = None,
           name: str | None = None) -> Airframe:
    """The same vehicle with its paper layout re-tilted (``tilt_deg``, ``scheme``, ``configuration`` replaced,
    every other parameter kept; the name gets the design as a suffix unless ``name`` is given). AirframeError
    for an airframe that lists its rotors explicitly (it has no layout to tilt)."""
    import dataclasses

    from .errors import AirframeError

    lay = airframe.layout
    if lay is None:
        raise AirframeError(f"airframe {airframe.name!r} has no paper layout to re-tilt (it lists its rotors "
                            "explicitly)")
    new = dataclasses.replace(lay, tilt_deg=float(tilt_deg), scheme=scheme or lay.scheme,
                              configuration=configuration or lay.configuration)
    base = re.sub(r"-(radial-(inward|outward)|tangential)-[-0-9.e+]+deg$", "", airframe.name)
    suffix = f"{new.scheme}{'-' + new.configuration if new.scheme == 'radial' else ''}-{new.tilt_deg:g}deg"
    params = {f.name: getattr(airframe, f.name) for f in dataclasses.fields(airframe)
              if f.name not in ("rotors", "layout", "name")}
    return airframe_from_layout(new, name=name or (base if new.tilt_deg == 0 else f"{base}-{suffix}"), **params)
