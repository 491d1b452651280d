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
    * **Motor time constant**: no rule. It depends on the motor, the ESC and its filters more than on the size
      (72 ms on a Crazyflie 2.x, Eschmann et al. 2024; 30 ms on an F550, MRS UAV system), so an airframe that
      does not give one has none, and what needs one (the realistic plant) refuses with a message.
"""

from __future__ import annotations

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
    """RotorPy's rotor drag ``k_d`` and axial-inflow coefficient ``k_z`` [kg/rad = N/((rad/s)(m/s))]."""

    rotor_drag: float = 0.0
    inflow: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "rotor_drag",
                           checked_number("RotorAerodynamics", "rotor_drag [kg/rad]", self.rotor_drag))
        object.__setattr__(self, "inflow", checked_number("RotorAerodynamics", "inflow [kg/rad]", self.inflow))

    @property
    def ideal(self) -> bool:
        """True when both coefficients are zero."""
        return self.rotor_drag == 0 and self.inflow == 0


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


def scaled_rotor_aerodynamics(thrust_coefficient: float, rotor_radius: float) -> RotorAerodynamics:
    """Rotor drag and inflow from the thrust coefficient b [N s^2] and the rotor radius R [m]:
    ``k_d = c_d b / R``, ``k_z = c_z b / R`` (module docstring)."""
    b = checked_number("scaled_rotor_aerodynamics", "thrust_coefficient [N s^2]", thrust_coefficient, strict=True)
    r = checked_number("scaled_rotor_aerodynamics", "rotor_radius [m]", rotor_radius, strict=True)
    return RotorAerodynamics(rotor_drag=ROTOR_DRAG_FACTOR * b / r, inflow=INFLOW_FACTOR * b / r)
