"""Nominal propulsion parameters of an airframe beyond the paper's ``b omega^2`` / ``d omega^2``: motor dynamics
(:class:`MotorDynamics`) and rotor aerodynamics (:class:`RotorAerodynamics`), and the scaling rules that derive
what a vehicle does not give from what it does (:func:`estimated_rotor_radius`, :func:`scaled_rotor_aerodynamics`).

They belong to the airframe (:class:`mrctrl.airframe.Airframe` ``motor``, ``rotor_aerodynamics``,
``rotor_radius``): the realistic plant (:mod:`mrctrl.plant`) flies the airframe's nominal values, and the
controllers' defaults (filter and observer bandwidths, the latency predictor) are derived from them.

Units: SI (s, rad/s, rad/s^2, kg/rad, m). Frames and signs: :mod:`mrctrl.conventions`.

Scaling (used only where the airframe gives no value; sources below)
    * **Rotor radius** R: 0.45 of the smallest distance between two rotor hubs (propellers must not overlap: a
      550 mm hexarotor with 0.275 m arms gets 0.124 m, a 10-inch propeller; a Crazyflie-class quadrotor with
      43 mm arms 27 mm against its 23 mm).
    * **Rotor drag** (H-force) and **axial inflow** in RotorPy's model (``F_i = -omega_i (k_d v_inplane + k_z
      v_axial)``): blade-element theory gives both coefficients proportional to ``rho a c N_b R^2`` and the thrust
      coefficient to ``rho a c N_b R^3``, so ``k = c b / R`` with a dimensionless c. ``c_d = 1.0``: RotorPy's
      Crazyflie (k_d = 1.025e-6 kg/rad, b = 2.3e-8 N s^2, R = 23 mm: 1.03) and the default hexarotor's
      2.5e-4 kg/rad (:mod:`mrctrl.plant`'s provenance; 0.99 with R = 0.124 m). ``c_z = 1.3``: the geometric
      mean of the Crazyflie's 0.76 (k_z = 7.55e-7) and the default hexarotor's 1.78 (k_z = 4.5e-4, blade-element
      momentum theory); expect +-40 %.
    * **Translational lift** (RotorPy's ``k_h``: thrust ``k_h |v_inplane|^2``): momentum theory gives the extra
      thrust proportional to ``rho A = rho pi R^2`` while ``b`` goes as ``rho R^4``, so ``k_h = c_h b / R^2``.
      ``c_h = 6.09`` from RotorPy's Hummingbird (k_h = 3.39e-3 kg/m, b = 5.57e-6 N s^2, R = 0.10 m: 6.9 % of the
      weight at 5 m/s); the default hexarotor gets 0.0124 kg/m (7.5 % of its weight at 5 m/s).
    * **Parasitic drag** (quadratic, ``-|v| diag(c_D) v``): ``c_D = rho C_D A / 2`` with a frame area that goes
      as the arm length squared: ``c_Dxy = 0.173 L^2``, ``c_Dz = 0.346 L^2`` from RotorPy's Hummingbird
      (0.5e-2 / 1e-2 N/(m/s)^2 on 0.17 m arms); the default hexarotor gets 0.013 / 0.026 N/(m/s)^2 (1.3 N at
      10 m/s against its 25 N weight).
    * **Ground effect**: on wherever the airframe's aerodynamics are scaled (Cheeseman and Bennett, 1955; it
      needs only the rotor radius, :mod:`mrctrl.ground`).
    * **Motor time constant**: no rule. It depends on the motor, the ESC and its filters more than on the size
      (72 ms on a Crazyflie 2.x, Eschmann et al. 2024; 30 ms on an F550, MRS UAV system), so an airframe that
      does not give one has none, and what needs one (the realistic plant) refuses with a message.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import InputError

ROTOR_RADIUS_FRACTION: float = 0.45
"""Estimated rotor radius as a fraction of the smallest hub-to-hub distance (module docstring)."""

ROTOR_DRAG_FACTOR: float = 1.0
"""c_d of ``k_d = c_d b / R`` (module docstring)."""

INFLOW_FACTOR: float = 1.3
"""c_z of ``k_z = c_z b / R`` (module docstring)."""

TRANSLATIONAL_LIFT_FACTOR: float = 6.09
"""c_h of ``k_h = c_h b / R^2`` (module docstring)."""

PARASITIC_DRAG_FACTORS: tuple[float, float] = (0.173, 0.346)
"""(c_Dxy, c_Dz) [N/(m/s)^2 per m^2 of arm length squared] of the frame's quadratic drag (module docstring)."""


def checked_number(owner: str, name: str, value: Any, *, allow_none: bool = False, minimum: float = 0.0,
                   strict: bool = False) -> Any:
    """``value`` as a float ``>= minimum`` (``>`` with ``strict``; None passes with ``allow_none``), else
    InputError naming ``owner.name`` and the value (shared by the propulsion and plant dataclasses)."""
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(f"{owner}.{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v < minimum or (strict and v == minimum):
        bound = f"> {minimum:g}" if strict else f">= {minimum:g}"
        raise InputError(f"{owner}.{name} must be finite and {bound}, got {value!r}")
    return v


@dataclass(frozen=True)
class MotorDynamics:
    """First-order rotor-speed lag: each rotor speed omega [rad/s] follows the commanded ``omega_c = sqrt(u_c)``
    as ``d omega / dt = (omega_c - omega) / tau``, ``tau = time_constant_up`` when speeding up and
    ``time_constant_down`` when slowing down, with ``|d omega / dt| <= slew_limit`` [rad/s^2] (None: no limit).
    Time constants [s]; both 0 = the speed follows the command at once."""

    time_constant_up: float = 0.0
    time_constant_down: float = 0.0
    slew_limit: float | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "time_constant_up", checked_number("MotorDynamics", "time_constant_up [s]", self.time_constant_up))
        set_(self, "time_constant_down",
             checked_number("MotorDynamics", "time_constant_down [s]", self.time_constant_down))
        set_(self, "slew_limit", checked_number("MotorDynamics", "slew_limit [rad/s^2]", self.slew_limit,
                                                allow_none=True, strict=True))
        if (self.time_constant_up == 0) != (self.time_constant_down == 0):
            raise InputError("MotorDynamics: time_constant_up and time_constant_down must both be 0 (ideal motors) "
                             f"or both > 0, got {self.time_constant_up!r} and {self.time_constant_down!r}")
        if self.slew_limit is not None and self.time_constant_up == 0:
            raise InputError("MotorDynamics.slew_limit needs motor dynamics (time constants > 0)")

    @property
    def ideal(self) -> bool:
        """True when the rotor speed follows the command at once."""
        return self.time_constant_up == 0

    @property
    def time_constant(self) -> float:
        """The slower of the two time constants [s] (0 for ideal motors): what bandwidths are derived from."""
        return max(self.time_constant_up, self.time_constant_down)


@dataclass(frozen=True)
class RotorAerodynamics:
    """The rotor and frame aerodynamics of RotorPy's multirotor model (Folk et al. 2023,
    ``rotorpy/vehicles/multirotor.py`` ``compute_body_wrench``), generalised to tilted rotors (each effect along
    or across the rotor's own axis n_i). With ``v_i`` the air-relative velocity of rotor i's hub in B:

    * ``rotor_drag`` k_d and ``inflow`` k_z [kg/rad]: the force ``-omega_i (k_d v_inplane + k_z v_axial)``;
    * ``translational_lift`` k_h [kg/m = N/(m/s)^2]: extra thrust ``k_h |v_inplane|^2`` along n_i;
    * ``flapping`` k_flap [kg m/rad = N m/((rad/s)(m/s))]: the blade-flapping moment ``-k_flap omega_i (v_i x n_i)``;
    * ``parasitic_drag`` (c_Dx, c_Dy, c_Dz) [N/(m/s)^2]: the frame's quadratic drag ``-|v| diag(c_D) v`` at the
      centre of gravity (``v`` the body's air-relative velocity in B), on top of the airframe's linear
      ``body_drag`` that the controllers' model has;
    * ``ground_effect``: each rotor's thrust times Cheeseman and Bennett's ``1 / (1 - (R / 4 z)^2)`` at its hub's
      height z above the ground (:mod:`mrctrl.ground`; needs a ground and the airframe's rotor radius R).

    ``translational_lift``, ``parasitic_drag`` and ``ground_effect`` None mean "not given": the plant uses 0 / off,
    and :meth:`mrctrl.airframe.Airframe.nominal_rotor_aerodynamics` fills them with the values scaled to the
    vehicle (:func:`scaled_rotor_aerodynamics`)."""

    rotor_drag: float = 0.0
    inflow: float = 0.0
    translational_lift: float | None = None
    parasitic_drag: tuple[float, float, float] | None = None
    flapping: float = 0.0
    ground_effect: bool | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "rotor_drag", checked_number("RotorAerodynamics", "rotor_drag [kg/rad]", self.rotor_drag))
        set_(self, "inflow", checked_number("RotorAerodynamics", "inflow [kg/rad]", self.inflow))
        set_(self, "translational_lift", checked_number("RotorAerodynamics", "translational_lift [kg/m]",
                                                        self.translational_lift, allow_none=True))
        set_(self, "flapping", checked_number("RotorAerodynamics", "flapping [kg m/rad]", self.flapping))
        if self.parasitic_drag is not None:
            value = self.parasitic_drag
            if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 3:
                raise InputError("RotorAerodynamics.parasitic_drag must be three numbers [c_Dx, c_Dy, c_Dz] "
                                 f"[N/(m/s)^2], got {value!r}")
            set_(self, "parasitic_drag", tuple(checked_number("RotorAerodynamics", f"parasitic_drag[{i}] [N/(m/s)^2]",
                                                              v) for i, v in enumerate(value)))
        if self.ground_effect is not None and not isinstance(self.ground_effect, (bool, np.bool_)):
            raise InputError(f"RotorAerodynamics.ground_effect must be true or false, got {self.ground_effect!r}")
        if self.ground_effect is not None:
            set_(self, "ground_effect", bool(self.ground_effect))

    @property
    def ideal(self) -> bool:
        """True when no effect is on (the controllers' model)."""
        return (self.rotor_drag == 0 and self.inflow == 0 and not self.translational_lift and not self.flapping
                and not any(self.parasitic_drag or ()) and not self.ground_effect)

    @property
    def drag_coefficients(self) -> tuple[float, float, float]:
        """``parasitic_drag``, (0, 0, 0) when not given [N/(m/s)^2]."""
        return self.parasitic_drag if self.parasitic_drag is not None else (0.0, 0.0, 0.0)

    def completed_with(self, other: RotorAerodynamics) -> RotorAerodynamics:
        """This with the fields it does not give (None) taken from ``other``."""
        changes = {name: getattr(other, name) for name in ("translational_lift", "parasitic_drag", "ground_effect")
                   if getattr(self, name) is None}
        return dataclasses.replace(self, **changes) if changes else self


def first_order_step(value: Any, target: Any, h: float, tau: float) -> Any:
    """``value`` after ``h`` [s] of the first-order lag ``d value / dt = (target - value) / tau`` toward a constant
    ``target`` (the exact solution; numpy arrays or CasADi expressions): the motor states of the NMPC's model."""
    return target + (value - target) * math.exp(-float(h) / float(tau))


def estimated_rotor_radius(positions: np.ndarray) -> float:
    """Rotor radius [m] estimated from the rotor hub positions (3, n) in B [m]: ``ROTOR_RADIUS_FRACTION`` of the
    smallest hub-to-hub distance (module docstring)."""
    pos = np.asarray(positions, dtype=float)
    n = pos.shape[1]
    d = min(float(np.linalg.norm(pos[:, i] - pos[:, j])) for i in range(n) for j in range(i + 1, n))
    return ROTOR_RADIUS_FRACTION * d


def scaled_rotor_aerodynamics(thrust_coefficient: float, rotor_radius: float, arm_length: float | None = None
                              ) -> RotorAerodynamics:
    """Rotor aerodynamics from the thrust coefficient b [N s^2], the rotor radius R [m] and the arm length L [m]
    (module docstring): ``k_d = c_d b / R``, ``k_z = c_z b / R``, ``k_h = c_h b / R^2``, the frame's
    ``parasitic_drag = (c_Dxy, c_Dxy, c_Dz) L^2`` (None without ``arm_length``) and ground effect on."""
    b = checked_number("scaled_rotor_aerodynamics", "thrust_coefficient [N s^2]", thrust_coefficient, strict=True)
    r = checked_number("scaled_rotor_aerodynamics", "rotor_radius [m]", rotor_radius, strict=True)
    drag = None
    if arm_length is not None:
        arm = checked_number("scaled_rotor_aerodynamics", "arm_length [m]", arm_length, strict=True)
        drag = (PARASITIC_DRAG_FACTORS[0] * arm**2, PARASITIC_DRAG_FACTORS[0] * arm**2,
                PARASITIC_DRAG_FACTORS[1] * arm**2)
    return RotorAerodynamics(rotor_drag=ROTOR_DRAG_FACTOR * b / r, inflow=INFLOW_FACTOR * b / r,
                             translational_lift=TRANSLATIONAL_LIFT_FACTOR * b / r**2, parasitic_drag=drag,
                             ground_effect=True)
