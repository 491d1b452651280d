"""The ground: a plane the vehicle can rest on, take off from and land on (:class:`Ground`), the ground effect on
each rotor (:func:`ground_effect_factor`), and the touchdown rules that tell a landing from a crash
(:class:`GroundCheck`).

Frames and signs: :mod:`mrctrl.conventions` (E Z up, B FLU). Units: SI.

Contact: compliant and unilateral (the ground only pushes), as MuJoCo's soft constraints or Gazebo's ODE contacts
    The vehicle touches the ground at its feet: one under each rotor hub, at ``(p_x, p_y, -gear_height)`` in B
    (``p`` the hub position from the centre of gravity). A foot at depth ``delta = -(height of the foot above the
    plane) > 0`` with vertical velocity ``v_z`` gets the normal force
    ``F_n = max(k delta - c v_z, 0)`` and the regularised Coulomb friction ``F_t = -mu F_n v_t / sqrt(|v_t|^2 +
    v_s^2)`` (``v_t`` the foot's horizontal velocity, ``v_s = slip_speed``). ``k`` and ``c`` follow from the
    vehicle's mass: its vertical mode on its ``n`` feet has the natural frequency ``natural_frequency`` [Hz] and the
    damping ratio ``damping_ratio`` (1: critically damped, it does not bounce). With the defaults (25 Hz, 1) the
    default hexarotor sinks 0.4 mm under its weight. Both are stiff: :meth:`Ground.check_step` refuses a plant
    step ``dt`` that RK4 cannot integrate stably with them.

Touchdown (:class:`GroundCheck`)
    A foot that reaches the ground after the vehicle was clear of it is a touchdown. It is soft when the vertical
    speed is at most ``touchdown_vertical_speed`` (0.5 m/s), the horizontal speed at most
    ``touchdown_horizontal_speed`` (0.3 m/s) and the tilt (angle between Z_B and Z_E) at most
    ``touchdown_tilt_deg`` (15 deg); otherwise, or when the vehicle tilts beyond that limit while it touches the
    ground (it tips over), the run ends ``crashed``. A run that ends with the vehicle on the ground after soft
    touchdowns ends ``landed``.

Ground effect (:func:`ground_effect_factor`)
    Cheeseman and Bennett (1955), from the method of images: ``T / T_inf = 1 / (1 - (R / 4 z)^2)`` with ``R`` the
    rotor radius and ``z`` the hub's height above the ground. The formula is singular at ``z / R = 0.25``; below
    ``z / R = GROUND_EFFECT_MIN_HEIGHT`` (0.5, a gain of 4/3, about the largest that Sanchez-Cuevas et al. 2017
    measured on a multirotor) it is held at its value there. Above ``GROUND_EFFECT_MAX_HEIGHT`` (10 R, a gain of
    1.0006) it is 1: far from the ground the simulator then integrates the cheaper plant without ground terms,
    exactly the same dynamics (:class:`GroundCheck.far`).

``ground=Ground(contact=False)`` keeps the earlier rule: the ground is only a boundary, and z below it ends the run
as ``crashed``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .errors import InputError
from .propulsion import checked_number

GROUND_EFFECT_MIN_HEIGHT: float = 0.5
"""z / R below which the ground-effect gain is held (the formula is singular at 0.25; module docstring)."""

GROUND_EFFECT_MAX_HEIGHT: float = 10.0
"""z / R above which the ground effect is left out (a gain of 1.0006 there): above it, and with every foot clear,
the simulator integrates the plant without its ground terms, which are then exactly zero (module docstring)."""

_RK4_LIMIT = 2.0  # |lambda dt| kept below this (RK4's real stability bound is 2.785)


def ground_effect_factor(height: Any, rotor_radius: Any) -> Any:
    """Cheeseman-Bennett thrust gain ``1 / (1 - (R / 4 z)^2)`` at hub height ``height`` [m] above the ground for
    rotor radius ``rotor_radius`` [m], held below z / R = :data:`GROUND_EFFECT_MIN_HEIGHT` (numpy or CasADi)."""
    if isinstance(height, (ca.SX, ca.MX, ca.DM)) or isinstance(rotor_radius, (ca.SX, ca.MX, ca.DM)):
        ratio = ca.fmax(height / rotor_radius, GROUND_EFFECT_MIN_HEIGHT)
        return ca.if_else(ratio > GROUND_EFFECT_MAX_HEIGHT, 1.0, 1.0 / (1.0 - 1.0 / (16.0 * ratio**2)))
    ratio = np.maximum(np.asarray(height, dtype=float) / rotor_radius, GROUND_EFFECT_MIN_HEIGHT)
    return np.where(ratio > GROUND_EFFECT_MAX_HEIGHT, 1.0, 1.0 / (1.0 - 1.0 / (16.0 * ratio**2)))


@dataclass(frozen=True)
class Ground:
    """A horizontal ground plane at ``height`` [m] in E (module docstring).

    ``contact``: the vehicle rests on it (False: z below it ends the run, the earlier rule). ``natural_frequency``
    [Hz] and ``damping_ratio``: the vertical mode of the vehicle on its feet, from which the per-foot stiffness and
    damping follow. ``friction``: Coulomb coefficient mu. ``slip_speed`` [m/s]: the friction's regularisation.
    ``gear_height`` [m]: the feet's depth below the centre of gravity along -Z_B. ``touchdown_*``: the limits of a
    soft touchdown (speeds [m/s], tilt [deg])."""

    height: float = 0.0
    contact: bool = True
    natural_frequency: float = 25.0
    damping_ratio: float = 1.0
    friction: float = 0.6
    slip_speed: float = 0.02
    gear_height: float = 0.0
    touchdown_vertical_speed: float = 0.5
    touchdown_horizontal_speed: float = 0.3
    touchdown_tilt_deg: float = 15.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        h = self.height
        if isinstance(h, bool) or not isinstance(h, (int, float, np.integer, np.floating)) or not math.isfinite(h):
            raise InputError(f"Ground.height must be a finite number [m], got {h!r}")
        set_(self, "height", float(h))
        if not isinstance(self.contact, (bool, np.bool_)):
            raise InputError(f"Ground.contact must be true or false, got {self.contact!r}")
        set_(self, "contact", bool(self.contact))
        for name, unit, strict in (("natural_frequency", "Hz", True), ("damping_ratio", "", True),
                                   ("friction", "", False), ("slip_speed", "m/s", True), ("gear_height", "m", False),
                                   ("touchdown_vertical_speed", "m/s", True),
                                   ("touchdown_horizontal_speed", "m/s", True), ("touchdown_tilt_deg", "deg", True)):
            label = f"{name} [{unit}]" if unit else name
            set_(self, name, checked_number("Ground", label, getattr(self, name), strict=strict))
        if self.touchdown_tilt_deg >= 90:
            raise InputError(f"Ground.touchdown_tilt_deg must be below 90, got {self.touchdown_tilt_deg!r}")

    def feet(self, positions: np.ndarray) -> np.ndarray:
        """The feet (3, n) in B [m]: under each rotor hub of ``positions`` (3, n), ``gear_height`` below the
        centre of gravity."""
        pos = np.asarray(positions, dtype=float)
        return np.vstack([pos[0:2], np.full((1, pos.shape[1]), -self.gear_height)])

    def contact_gains(self, mass: float, n_feet: int) -> tuple[float, float]:
        """Per-foot stiffness [N/m] and damping [N s/m] for a vehicle of ``mass`` [kg] on ``n_feet`` feet."""
        w = 2.0 * math.pi * self.natural_frequency
        return mass * w**2 / n_feet, 2.0 * self.damping_ratio * mass * w / n_feet

    def check_step(self, dt: float, mass: float, inertia: np.ndarray, feet: np.ndarray) -> None:
        """InputError when the plant step ``dt`` [s] is too long for RK4 to integrate the contact stably on this
        vehicle (the fastest of its vertical, tilt and friction modes)."""
        if not self.contact:
            return
        n = feet.shape[1]
        k, c = self.contact_gains(mass, n)
        J = np.asarray(inertia, dtype=float)
        x2, y2 = float(np.sum(feet[0] ** 2)), float(np.sum(feet[1] ** 2))
        rates = [math.sqrt(n * k / mass), n * c / mass, self.friction * 9.81 / self.slip_speed]
        for arm2, j in ((y2, J[0, 0]), (x2, J[1, 1])):  # roll and pitch on the feet
            rates += [math.sqrt(k * arm2 / j), c * arm2 / j]
        # yaw against the friction (its slope at rest: mu F_n / v_s per foot)
        rates.append(self.friction * mass * 9.81 / (n * self.slip_speed) * (x2 + y2) / J[2, 2])
        rate = max(rates)
        if rate * dt > _RK4_LIMIT:
            raise InputError(f"plant step dt = {dt:g} s is too long for the ground contact on this vehicle (its "
                             f"fastest contact mode is {rate:.4g} /s; RK4 needs dt <= {_RK4_LIMIT / rate:.3g} s): use "
                             "a shorter dt, or a lower Ground.natural_frequency or a higher Ground.slip_speed")

    def parameters(self, mass: float, n_feet: int) -> list[float]:
        """The plant's ground parameters [height, k, c, mu, v_s, gear_height] (:func:`contact_wrench`)."""
        k, c = self.contact_gains(mass, n_feet)
        return [self.height, k, c, self.friction, self.slip_speed, self.gear_height]


N_GROUND_PARAMETERS = 6


def get_ground(spec: Any) -> Ground | None:
    """A :class:`Ground` from None (no ground), a height [m] (a contact ground there) or a Ground."""
    if spec is None or isinstance(spec, Ground):
        return spec
    if isinstance(spec, bool) or not isinstance(spec, (int, float, np.integer, np.floating)):
        raise InputError(f"ground must be a height [m], a Ground or None, got {spec!r}")
    if not math.isfinite(float(spec)):
        raise InputError(f"ground [m] must be finite, got {spec!r}")
    return Ground(height=float(spec))


def contact_wrench(position: Any, velocity: Any, rotation: Any, rates: Any, feet: Any, params: Any
                   ) -> tuple[Any, Any]:
    """The ground's force on the vehicle in E (3) [N] and its moment about the centre of gravity in B (3) [N m]
    (CasADi): ``position``, ``velocity`` in E, ``rotation`` R (B to E), body ``rates``, ``feet`` (3, n) in B and
    ``params`` the 6 entries of :meth:`Ground.parameters` (module docstring)."""
    height, k, c, mu, v_s = params[0], params[1], params[2], params[3], params[4]
    force = ca.SX.zeros(3) if isinstance(position, ca.SX) else ca.MX.zeros(3)
    torque = force * 0
    for i in range(feet.shape[1]):
        f_b = feet[:, i]
        depth = height - (position[2] + ca.dot(rotation[2, :].T, f_b))
        v_foot = velocity + rotation @ ca.cross(rates, f_b)
        normal = ca.if_else(depth > 0, ca.fmax(k * depth - c * v_foot[2], 0), 0)
        tangent = -mu * normal * v_foot[0:2] / ca.sqrt(ca.sumsqr(v_foot[0:2]) + v_s**2)
        f_e = ca.vertcat(tangent, normal)
        force = force + f_e
        torque = torque + ca.cross(f_b, rotation.T @ f_e)
    return force, torque


@dataclass
class GroundCheck:
    """The touchdown rules of a run (module docstring) for the feet (3, n) in B of one vehicle; ``last_reason``:
    why the last crash found was one."""

    ground: Ground
    feet: np.ndarray
    last_reason: str = ""

    def reach(self) -> float:
        """The largest distance of a foot from the centre of gravity [m] (no foot touches while the centre is
        higher than this above the ground)."""
        return float(np.max(np.linalg.norm(self.feet, axis=0)))

    def in_contact(self, xs: np.ndarray) -> np.ndarray:
        """(k,) whether a foot touches the ground at each of the quaternion states ``xs`` (k, >= 13)."""
        q = xs[:, 3:7]
        w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
        row = np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1)  # R[2, :]
        heights = xs[:, 2:3] + row @ self.feet - self.ground.height
        return np.any(heights <= 0.0, axis=1)

    def clear(self, xs: np.ndarray) -> bool:
        """True when no foot can touch the ground in ``xs`` (a cheap bound)."""
        return float(xs[:, 2].min()) > self.ground.height + self.reach()

    def far(self, xs: np.ndarray, hubs: np.ndarray, rotor_radius: float, dt: float) -> bool:
        """True when every state of ``xs`` (k, >= 13), and every RK4 stage between them over ``dt`` [s], is so
        high that the plant's ground terms are exactly zero: each foot above the ground and each hub (``hubs``
        (3, n) in B) above :data:`GROUND_EFFECT_MAX_HEIGHT` rotor radii (``rotor_radius`` 0: no ground effect)."""
        reach = max(self.reach(), float(np.max(np.linalg.norm(hubs, axis=0))) + GROUND_EFFECT_MAX_HEIGHT * rotor_radius)
        margin = 0.01 + float(np.max(np.abs(xs[:, 9]))) * dt + 50.0 * dt * dt
        return float(xs[:, 2].min()) > self.ground.height + reach + margin

    def first_crash(self, xs: np.ndarray, previous: np.ndarray) -> tuple[int, str]:
        """(index of the first state of ``xs`` that ends the run as crashed, why) or (-1, ""): ``previous`` is the
        state before ``xs[0]``."""
        g = self.ground
        if not g.contact:
            below = xs[:, 2] < g.height
            return (int(np.argmax(below)), "below the ground") if below.any() else (-1, "")
        touching = self.in_contact(xs)
        if not touching.any():
            return -1, ""
        before = np.concatenate([self.in_contact(previous[None, :]), touching[:-1]])
        q = xs[:, 3:7]
        cos_tilt = 1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2)
        tilted = touching & (cos_tilt < math.cos(math.radians(g.touchdown_tilt_deg)))
        down = touching & ~before
        # the approach speed: the last state before the contact (the ground's damper brakes within the step)
        approach = np.vstack([previous[None, 7:10], xs[:-1, 7:10]])
        sink = np.maximum(-approach[:, 2], -xs[:, 9])
        across = np.maximum(np.hypot(approach[:, 0], approach[:, 1]), np.hypot(xs[:, 7], xs[:, 8]))
        hard = down & ((sink > g.touchdown_vertical_speed) | (across > g.touchdown_horizontal_speed))
        bad = tilted | hard
        if not bad.any():
            return -1, ""
        i = int(np.argmax(bad))
        if hard[i]:
            return i, (f"touchdown at {sink[i]:.3g} m/s down and {across[i]:.3g} m/s across (limits "
                       f"{g.touchdown_vertical_speed:g} / {g.touchdown_horizontal_speed:g} m/s)")
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, float(cos_tilt[i])))))
        return i, f"tilted {tilt:.3g} deg on the ground (limit {g.touchdown_tilt_deg:g} deg)"


__all__ = ["Ground", "GroundCheck", "get_ground", "ground_effect_factor", "contact_wrench",
           "GROUND_EFFECT_MIN_HEIGHT", "N_GROUND_PARAMETERS"]
