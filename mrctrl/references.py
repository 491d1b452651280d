"""Reference trajectories in E (Z up): hover, step, circle, figure-eight, the lateral full-pose manoeuvre, and
take-off, landing and a mission (take-off, figure-eight, landing) from and to the ground (:mod:`mrctrl.ground`).

Each reference is a frozen, validated dataclass with a ``name`` and

* ``sample(t)`` -> :class:`ReferenceSample` for t scalar or (N,) [s]: always 2-D arrays, (N, 3) per
  signal (N = 1 for a scalar t);
* ``at(t)`` -> :class:`ReferencePoint` for one time: 1-D arrays, (3,) per signal.

Signals: position [m], velocity [m/s], acceleration [m/s^2] in E; ZYX Euler angles [roll, pitch, yaw]
[rad] and their time derivatives [rad/s]. Velocities and accelerations are the exact analytic derivatives.
Every reference here keeps the attitude level (roll = pitch = 0) at a constant yaw, so the Euler rates
and body rates are zero; a flat multirotor can only follow the translation approximately (it has to
tilt to accelerate), a fully actuated one can follow the full pose.

Smooth starts: the circle and the figure-eight ramp their phase rate up from zero over ``ramp`` seconds
with a quintic smooth step, so velocity and acceleration start at zero and are continuous (no infinite
acceleration at t = 0); before t = 0 they hold the starting point. The lateral manoeuvre is a
minimum-jerk (quintic) profile, at rest at both ends. The step is a true position step (velocity zero,
the Dirac impulse at the step is not represented).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from .arrays import clip, is_symbolic, namespace
from .conventions import body_rates_from_euler_rates, euler_to_quaternion
from .errors import InputError
from .validation import finite as _finite
from .validation import positive as _positive
from .validation import vector3 as _vector3

# ----------------------------------------------------------------------------------------- helpers



def _times(t: Any) -> np.ndarray:
    try:
        arr = np.asarray(t, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"t must be a time or an array of times [s], got {t!r}") from exc
    if arr.ndim > 1:
        raise InputError(f"t must be a scalar or a 1-D array of times [s], got shape {arr.shape}")
    arr = arr.reshape(-1)
    if not np.all(np.isfinite(arr)):
        raise InputError("t must be finite, got non-finite times")
    return arr


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _smooth_step(x: Any) -> tuple[Any, Any, Any]:
    """Quintic minimum-jerk step s(x) = 10x^3 - 15x^4 + 6x^5 on x clipped to [0, 1], with s' and s''
    (numpy or CasADi, :mod:`mrctrl.arrays`)."""
    x = clip(namespace(x), x, 0.0, 1.0)
    s = x**3 * (10.0 - 15.0 * x + 6.0 * x**2)
    ds = 30.0 * x**2 * (1.0 - x) ** 2
    dds = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x)
    return s, ds, dds


def _ramped_phase(t: Any, rate: float, ramp: float) -> tuple[Any, Any, Any]:
    """Phase phi(t) [rad] with phi(t<=0) = 0 whose rate rises from 0 to ``rate`` [rad/s] over ``ramp`` [s]
    as the quintic smooth step, then stays constant: phi = rate (t - ramp / 2) after the ramp. Returns
    (phi, phi', phi'')."""
    xp = namespace(t)
    if ramp == 0.0:
        on = t > 0.0
        return xp.where(on, rate * t, 0.0), xp.where(on, rate, 0.0), xp.zeros_like(t)
    x = clip(xp, t / ramp, 0.0, 1.0)
    s, ds, _ = _smooth_step(x)
    during = rate * ramp * x**4 * (2.5 - 3.0 * x + x**2)  # rate * ramp * int_0^x s
    phi = xp.where(t >= ramp, rate * (t - 0.5 * ramp), during)
    return phi, rate * s, rate * ds / ramp


# ----------------------------------------------------------------------------------------- samples
@dataclass(frozen=True, eq=False)
class ReferencePoint:
    """The reference at one time t [s]: position, velocity, acceleration in E (3,) [m, m/s, m/s^2];
    euler [roll, pitch, yaw] (3,) [rad], ZYX; euler_rate (3,) [rad/s]."""

    t: float
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    euler: np.ndarray
    euler_rate: np.ndarray

    @property
    def body_rates(self) -> np.ndarray:
        """Body rates omega^B [p, q, r] (3,) [rad/s] from the Euler rates."""
        return body_rates_from_euler_rates(self.euler, self.euler_rate)

    def euler_state(self) -> np.ndarray:
        """12-state [x, y, z, roll, pitch, yaw, vx, vy, vz, p, q, r] (see mrctrl.conventions)."""
        return np.concatenate([self.position, self.euler, self.velocity, self.body_rates])

    def quaternion_state(self) -> np.ndarray:
        """13-state [x, y, z, qw, qx, qy, qz, vx, vy, vz, p, q, r]."""
        return np.concatenate([self.position, euler_to_quaternion(self.euler), self.velocity, self.body_rates])


@dataclass(frozen=True, eq=False)
class ReferenceSample:
    """The reference on a time grid: t (N,) [s]; position, velocity, acceleration (N, 3) in E
    [m, m/s, m/s^2]; euler (N, 3) [roll, pitch, yaw] [rad], ZYX; euler_rate (N, 3) [rad/s].
    Arrays are read-only."""

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    euler: np.ndarray
    euler_rate: np.ndarray

    def __post_init__(self) -> None:
        t = _frozen(self.t).reshape(-1)
        object.__setattr__(self, "t", t)
        for name in ("position", "velocity", "acceleration", "euler", "euler_rate"):
            arr = _frozen(getattr(self, name))
            if arr.shape != (t.size, 3):
                raise InputError(f"ReferenceSample.{name} must have shape ({t.size}, 3), got {arr.shape}")
            object.__setattr__(self, name, arr)

    def __len__(self) -> int:
        return int(self.t.size)

    @property
    def body_rates(self) -> np.ndarray:
        """Body rates omega^B [p, q, r] (N, 3) [rad/s] from the Euler rates."""
        return body_rates_from_euler_rates(self.euler, self.euler_rate)

    def euler_state(self) -> np.ndarray:
        """(N, 12) states [x, y, z, roll, pitch, yaw, vx, vy, vz, p, q, r]."""
        return np.hstack([self.position, self.euler, self.velocity, self.body_rates])

    def quaternion_state(self) -> np.ndarray:
        """(N, 13) states [x, y, z, qw, qx, qy, qz, vx, vy, vz, p, q, r]."""
        return np.hstack([self.position, euler_to_quaternion(self.euler), self.velocity, self.body_rates])

    def point(self, index: int) -> ReferencePoint:
        """The sample at one grid index as a :class:`ReferencePoint`."""
        if not -len(self) <= index < len(self):
            raise InputError(f"index must be in [-{len(self)}, {len(self) - 1}], got {index!r}")
        return ReferencePoint(float(self.t[index]), self.position[index], self.velocity[index],
                              self.acceleration[index], self.euler[index], self.euler_rate[index])


# ----------------------------------------------------------------------------------------- references
class Reference:
    """Base of every reference: ``name``, ``sample(t)``, ``at(t)``, ``initial_state()``,
    ``suggested_duration`` [s], ``describe()``. Subclasses give the translation and a constant ``yaw`` [rad]."""

    name: ClassVar[str]
    yaw: float

    def _translation(self, t: Any) -> tuple[Any, Any, Any]:
        """Position, velocity, acceleration (M, 3) in E at times ``t``: (M,) numpy or an (M, 1) CasADi
        matrix (the same formula for both, :mod:`mrctrl.arrays`)."""
        raise NotImplementedError  # pragma: no cover

    def sample(self, t: Any) -> ReferenceSample:
        """The reference at times t, scalar or (N,) [s]; always (N, 3) arrays (N = 1 for a scalar)."""
        times = _times(t)
        p, v, a = self._translation(times)
        euler, euler_rate = self._attitude(times)
        return ReferenceSample(times, p, v, a, euler, euler_rate)

    def _attitude(self, t: Any) -> tuple[Any, Any]:
        """ZYX angles and their rates (M, 3) at times ``t`` (numpy (M,) or CasADi (M, 1)): level at ``yaw``."""
        xp = namespace(t)
        zero = xp.zeros_like(t)
        return xp.columns(zero, zero, zero + self.yaw), xp.columns(zero, zero, zero)

    def at(self, t: float) -> ReferencePoint:
        """The reference at one time t [s], as (3,) arrays."""
        times = _times(t)
        if times.size != 1:
            raise InputError(f"at(t) takes one time [s], got {times.size} (use sample(t) for a grid)")
        return self.sample(times).point(0)

    def initial_state(self) -> np.ndarray:
        """13-state quaternion state at rest on the reference at t = 0 (the consistent simulation x0)."""
        return self.at(0.0).quaternion_state()

    @property
    def suggested_duration(self) -> float:  # pragma: no cover - overridden
        """A simulation length [s] that shows the whole reference."""
        raise NotImplementedError

    def describe(self) -> str:  # pragma: no cover - overridden
        """A one-line description of the reference for reports."""
        raise NotImplementedError


def _check_yaw(ref: Any) -> None:
    object.__setattr__(ref, "yaw", _finite(f"{type(ref).__name__}.yaw [rad]", ref.yaw))


@dataclass(frozen=True)
class Hover(Reference):
    """Hold ``position`` in E [m] at heading ``yaw`` [rad], level."""

    name: ClassVar[str] = "hover"
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vector3("Hover.position [m]", self.position))
        _check_yaw(self)

    def _translation(self, t: Any) -> tuple[Any, Any, Any]:
        xp = namespace(t)
        zero = xp.zeros_like(t)
        p = xp.columns(*[zero + c for c in self.position])
        return p, xp.columns(zero, zero, zero), xp.columns(zero, zero, zero)

    @property
    def suggested_duration(self) -> float:
        return 10.0

    def describe(self) -> str:
        """A one-line description of the reference for reports."""
        return "hover at ({:g}, {:g}, {:g}) m".format(*self.position)


@dataclass(frozen=True)
class Step(Reference):
    """Position step from ``start`` to ``target`` (E, [m]) at ``time`` [s] (target from t >= time on);
    velocity and acceleration are zero (the impulse at the step is not represented); level, ``yaw``."""

    name: ClassVar[str] = "step"
    target: tuple[float, float, float] = (1.0, 0.0, 0.0)
    time: float = 1.0
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "target", _vector3("Step.target [m]", self.target))
        object.__setattr__(self, "start", _vector3("Step.start [m]", self.start))
        object.__setattr__(self, "time", _finite("Step.time [s]", self.time))
        _check_yaw(self)

    def _translation(self, t: Any) -> tuple[Any, Any, Any]:
        xp = namespace(t)
        zero = xp.zeros_like(t)
        after = t >= self.time
        p = xp.columns(*[xp.where(after, zero + self.target[i], zero + self.start[i]) for i in range(3)])
        return p, xp.columns(zero, zero, zero), xp.columns(zero, zero, zero)

    @property
    def suggested_duration(self) -> float:
        return max(self.time, 0.0) + 5.0

    def describe(self) -> str:
        """A one-line description of the reference for reports."""
        return ("step from ({:g}, {:g}, {:g}) to ({:g}, {:g}, {:g}) m".format(*self.start, *self.target)
                + f" at t = {self.time:g} s")


@dataclass(frozen=True)
class Circle(Reference):
    """Horizontal circle of ``radius`` [m] about ``center`` (E, [m]), counter-clockwise seen from above
    (about +Z_E), one lap per ``period`` [s] once the phase rate has ramped up over ``ramp`` [s]
    (quintic smooth step; ramp = 0: the speed jumps at t = 0).

    Start point (t <= 0): the point of the circle nearest the origin of E; when the centre is above or
    at the origin (every point equally near) the +X point, center + (radius, 0, 0). Start the vehicle at
    rest there (:meth:`initial_state`). Periodic with ``period`` after the ramp.
    """

    name: ClassVar[str] = "circle"
    radius: float = 1.0
    period: float = 8.0
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    ramp: float = 2.0
    yaw: float = 0.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "radius", _positive("Circle.radius [m]", self.radius))
        set_(self, "period", _positive("Circle.period [s]", self.period))
        set_(self, "center", _vector3("Circle.center [m]", self.center))
        set_(self, "ramp", _positive("Circle.ramp [s]", self.ramp, allow_zero=True))
        _check_yaw(self)

    @property
    def start_angle(self) -> float:
        """Angle [rad] about +Z_E of the start point seen from the centre."""
        cx, cy, _ = self.center
        return math.atan2(-cy, -cx) if math.hypot(cx, cy) > 1e-12 else 0.0

    def _translation(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        xp = namespace(t)
        phi, dphi, ddphi = _ramped_phase(t, 2.0 * np.pi / self.period, self.ramp)
        ang = self.start_angle + phi
        c, s = xp.cos(ang), xp.sin(ang)
        r = self.radius
        zeros = xp.zeros_like(t)
        cx, cy, cz = self.center
        p = xp.columns(r * c + cx, r * s + cy, zeros + cz)
        v = xp.columns(-r * s * dphi, r * c * dphi, zeros)
        a = xp.columns(-r * s * ddphi - r * c * dphi**2, r * c * ddphi - r * s * dphi**2, zeros)
        return p, v, a

    @property
    def speed(self) -> float:
        """Speed after the ramp [m/s]: 2 pi radius / period."""
        return 2.0 * np.pi * self.radius / self.period

    @property
    def suggested_duration(self) -> float:
        return self.ramp + 2.0 * self.period

    def describe(self) -> str:
        """A one-line description of the reference for reports."""
        return (f"circle r = {self.radius:g} m, period {self.period:g} s ({self.speed:.3g} m/s), centre "
                "({:g}, {:g}, {:g}) m".format(*self.center) + f", ramp {self.ramp:g} s")


@dataclass(frozen=True)
class FigureEight(Reference):
    """Horizontal figure-eight (a lemniscate of Gerono) through ``center`` (E, [m]) at t = 0:
    x = center_x + size_x / 2 sin(phi), y = center_y + size_y / 2 sin(2 phi), z = center_z, so it spans
    ``size_x`` by ``size_y`` [m]; one figure per ``period`` [s] once the phase rate has ramped up over
    ``ramp`` [s] (quintic smooth step; ramp = 0: the speed jumps at t = 0). It starts at rest at the
    centre (the origin by default), so a vehicle at rest there is consistent; periodic after the ramp.
    """

    name: ClassVar[str] = "figure8"
    size_x: float = 2.0
    size_y: float = 1.0
    period: float = 10.0
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    ramp: float = 2.0
    yaw: float = 0.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "size_x", _positive("FigureEight.size_x [m]", self.size_x))
        set_(self, "size_y", _positive("FigureEight.size_y [m]", self.size_y))
        set_(self, "period", _positive("FigureEight.period [s]", self.period))
        set_(self, "center", _vector3("FigureEight.center [m]", self.center))
        set_(self, "ramp", _positive("FigureEight.ramp [s]", self.ramp, allow_zero=True))
        _check_yaw(self)

    def _translation(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        xp = namespace(t)
        phi, dphi, ddphi = _ramped_phase(t, 2.0 * np.pi / self.period, self.ramp)
        ax, ay = 0.5 * self.size_x, 0.5 * self.size_y
        s1, c1, s2, c2 = xp.sin(phi), xp.cos(phi), xp.sin(2 * phi), xp.cos(2 * phi)
        zeros = xp.zeros_like(t)
        cx, cy, cz = self.center
        p = xp.columns(ax * s1 + cx, ay * s2 + cy, zeros + cz)
        v = xp.columns(ax * c1 * dphi, 2 * ay * c2 * dphi, zeros)
        a = xp.columns(ax * (c1 * ddphi - s1 * dphi**2), ay * (2 * c2 * ddphi - 4 * s2 * dphi**2), zeros)
        return p, v, a

    @property
    def suggested_duration(self) -> float:
        return self.ramp + 2.0 * self.period

    def describe(self) -> str:
        """A one-line description of the reference for reports."""
        return (f"figure-eight {self.size_x:g} x {self.size_y:g} m, period {self.period:g} s, centre "
                "({:g}, {:g}, {:g}) m".format(*self.center) + f", ramp {self.ramp:g} s")


_AXES = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class Lateral(Reference):
    """The full-pose manoeuvre: translate by ``distance`` [m] along ``axis`` of E ('x', 'y' or 'z';
    sideways +Y_E by default) from ``start`` [m], with a minimum-jerk (quintic) profile over ``duration``
    [s] beginning at ``start_time`` [s], while holding roll = pitch = 0 and yaw = ``yaw``. At rest at
    both ends; peak speed 15/8 distance / duration at mid-manoeuvre. A flat multirotor must tilt to
    accelerate sideways, so only a fully actuated (e.g. tilted-rotor) design can follow it exactly.
    """

    name: ClassVar[str] = "lateral"
    distance: float = 1.0
    duration: float = 3.0
    start_time: float = 1.0
    axis: str = "y"
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "distance", _finite("Lateral.distance [m]", self.distance))
        set_(self, "duration", _positive("Lateral.duration [s]", self.duration))
        set_(self, "start_time", _finite("Lateral.start_time [s]", self.start_time))
        axis = self.axis.strip().lower() if isinstance(self.axis, str) else self.axis
        if axis not in _AXES:
            raise InputError(f"Lateral.axis must be one of {list(_AXES)}, got {self.axis!r}")
        set_(self, "axis", axis)
        set_(self, "start", _vector3("Lateral.start [m]", self.start))
        _check_yaw(self)

    @property
    def direction(self) -> np.ndarray:
        """Unit vector of the translation axis in E (3,)."""
        return np.eye(3)[_AXES[self.axis]]

    def _translation(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        xp = namespace(t)
        s, ds, dds = _smooth_step((t - self.start_time) / self.duration)
        e = self.direction * self.distance
        p = xp.columns(*[self.start[i] + s * e[i] for i in range(3)])
        v = xp.columns(*[(ds / self.duration) * e[i] for i in range(3)])
        a = xp.columns(*[(dds / self.duration**2) * e[i] for i in range(3)])
        return p, v, a

    @property
    def suggested_duration(self) -> float:
        return max(self.start_time, 0.0) + self.duration + 2.0

    def describe(self) -> str:
        """A one-line description of the reference for reports."""
        return (f"lateral {self.distance:g} m along {self.axis.upper()}_E in {self.duration:g} s from "
                f"t = {self.start_time:g} s, level attitude")


def _vertical(t: Any, start_time: float, duration: float, rise: float) -> tuple[Any, Any, Any]:
    """Height change, vertical speed and acceleration of a minimum-jerk climb by ``rise`` [m] over ``duration``
    [s] from ``start_time`` [s] (numpy or CasADi)."""
    s, ds, dds = _smooth_step((t - start_time) / duration)
    return rise * s, rise * ds / duration, rise * dds / duration**2


class _VerticalMove(Reference):
    """A minimum-jerk vertical move by ``_rise`` [m] from ``start`` over ``duration`` [s] from ``start_time`` [s]
    (the fields of :class:`Takeoff` and :class:`Land`); level, ``yaw``."""

    height: float
    duration: float
    start_time: float
    start: tuple[float, float, float]

    @property
    def _rise(self) -> float:  # pragma: no cover - overridden
        raise NotImplementedError

    def __post_init__(self) -> None:
        set_, name = object.__setattr__, type(self).__name__
        set_(self, "height", _positive(f"{name}.height [m]", self.height))
        set_(self, "duration", _positive(f"{name}.duration [s]", self.duration))
        set_(self, "start_time", _positive(f"{name}.start_time [s]", self.start_time, allow_zero=True))
        set_(self, "start", _vector3(f"{name}.start [m]", self.start))
        _check_yaw(self)

    def _translation(self, t: Any) -> tuple[Any, Any, Any]:
        xp = namespace(t)
        zero = xp.zeros_like(t)
        dz, vz, az = _vertical(t, self.start_time, self.duration, self._rise)
        x, y, z = self.start
        return xp.columns(zero + x, zero + y, z + dz), xp.columns(zero, zero, vz), xp.columns(zero, zero, az)

    @property
    def suggested_duration(self) -> float:
        return self.start_time + self.duration + 2.0


@dataclass(frozen=True)
class Takeoff(_VerticalMove):
    """From rest on the ground at ``start`` (E, [m]: the default ground of ``mrctrl track`` is there) to hover
    ``height`` [m] above it: a minimum-jerk climb over ``duration`` [s] beginning at ``start_time`` [s]; level,
    ``yaw``."""

    name: ClassVar[str] = "takeoff"
    height: float = 1.0
    duration: float = 3.0
    start_time: float = 1.0
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0

    @property
    def _rise(self) -> float:
        return self.height

    @property
    def ground_level(self) -> float:
        """The height of the ground the vehicle starts on [m] in E."""
        return self.start[2]

    def describe(self) -> str:
        """A one-line description of the reference for reports."""
        return (f"take-off from ({self.start[0]:g}, {self.start[1]:g}, {self.start[2]:g}) m to {self.height:g} m "
                f"in {self.duration:g} s from t = {self.start_time:g} s")


LANDING_SINK: float = 0.05
"""How far below the ground [m] the landing references aim, so that the vehicle settles on it instead of
hovering just above (a touchdown at about 0.1 m/s with the defaults; an autopilot's land detector would then cut
the motors)."""


@dataclass(frozen=True)
class Land(_VerticalMove):
    """From hover at ``start`` (E, [m]) down to rest on the ground ``height`` [m] below it: a minimum-jerk descent
    over ``duration`` [s] beginning at ``start_time`` [s] to :data:`LANDING_SINK` below the ground (module
    docstring of :mod:`mrctrl.ground`); level, ``yaw``."""

    name: ClassVar[str] = "land"
    height: float = 1.0
    duration: float = 4.0
    start_time: float = 1.0
    start: tuple[float, float, float] = (0.0, 0.0, 1.0)
    yaw: float = 0.0

    @property
    def _rise(self) -> float:
        return -(self.height + LANDING_SINK)

    @property
    def ground_level(self) -> float:
        """The height of the ground it lands on [m] in E."""
        return self.start[2] - self.height

    def describe(self) -> str:
        """A one-line description of the reference for reports."""
        return (f"landing from ({self.start[0]:g}, {self.start[1]:g}, {self.start[2]:g}) m to the ground "
                f"{self.height:g} m below in {self.duration:g} s from t = {self.start_time:g} s")


@dataclass(frozen=True)
class Mission(Reference):
    """Take-off, figure-eight, landing: from rest on the ground at ``start`` (E, [m]) a minimum-jerk climb to
    ``height`` [m] over ``climb`` [s] from t = 1 s; after 1 s of hover, ``laps`` figure-eights of ``size_x`` by
    ``size_y`` [m] around the point above the start, one per ``period`` [s], whose phase rate ramps up and down
    over ``ramp`` [s] (at rest at both ends); after 1 s of hover, a minimum-jerk descent over ``descent`` [s] to
    :data:`LANDING_SINK` below the ground; level, ``yaw``."""

    name: ClassVar[str] = "mission"
    height: float = 1.0
    climb: float = 3.0
    size_x: float = 2.0
    size_y: float = 1.0
    period: float = 10.0
    laps: int = 1
    ramp: float = 2.0
    descent: float = 4.0
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for name in ("height", "climb", "size_x", "size_y", "period", "ramp", "descent"):
            set_(self, name, _positive(f"Mission.{name}", getattr(self, name)))
        if isinstance(self.laps, bool) or not isinstance(self.laps, (int, np.integer)) or self.laps < 1:
            raise InputError(f"Mission.laps must be an integer >= 1, got {self.laps!r}")
        set_(self, "start", _vector3("Mission.start [m]", self.start))
        _check_yaw(self)

    @property
    def ground_level(self) -> float:
        """The height of the ground it starts and lands on [m] in E."""
        return self.start[2]

    @property
    def _times(self) -> tuple[float, float, float]:
        """(start of the figure-eights, their length, start of the descent) [s]."""
        eight = 1.0 + self.climb + 1.0
        length = self.laps * self.period + self.ramp
        return eight, length, eight + length + 1.0

    def _translation(self, t: Any) -> tuple[Any, Any, Any]:
        xp = namespace(t)
        zero = xp.zeros_like(t)
        eight, length, descent = self._times
        up = _vertical(t, 1.0, self.climb, self.height)
        down = _vertical(t, descent, self.descent, -(self.height + LANDING_SINK))
        rate = 2.0 * np.pi / self.period
        phi_a, dphi_a, ddphi_a = _ramped_phase(t - eight, rate, self.ramp)
        phi_b, dphi_b, ddphi_b = _ramped_phase(t - eight - length + self.ramp, rate, self.ramp)
        phi, dphi, ddphi = phi_a - phi_b, dphi_a - dphi_b, ddphi_a - ddphi_b  # the rate ramps up, then down
        ax, ay = 0.5 * self.size_x, 0.5 * self.size_y
        s1, c1, s2, c2 = xp.sin(phi), xp.cos(phi), xp.sin(2 * phi), xp.cos(2 * phi)
        x0, y0, z0 = self.start
        p = xp.columns(x0 + ax * s1, y0 + ay * s2, z0 + up[0] + down[0])
        v = xp.columns(ax * c1 * dphi, 2 * ay * c2 * dphi, zero + up[1] + down[1])
        a = xp.columns(ax * (c1 * ddphi - s1 * dphi**2), ay * (2 * c2 * ddphi - 4 * s2 * dphi**2),
                       zero + up[2] + down[2])
        return p, v, a

    @property
    def suggested_duration(self) -> float:
        return self._times[2] + self.descent + 2.0

    def describe(self) -> str:
        """A one-line description of the reference for reports."""
        return (f"mission: take-off to {self.height:g} m, {self.laps} figure-eight(s) {self.size_x:g} x "
                f"{self.size_y:g} m of {self.period:g} s, landing")


def _stack_states(position: Any, velocity: Any, euler: Any, euler_rate: Any) -> Any:
    """The (M, 12) Euler states [position, euler, velocity, body rates] of stacked signals (M, 3)."""
    xp = namespace(position, velocity, euler, euler_rate)
    rates = body_rates_from_euler_rates(euler, euler_rate)
    return xp.columns(*[xp.col(a, i) for a in (position, euler, velocity, rates) for i in range(3)])


def reference_states(reference: Any, times: Any) -> tuple[np.ndarray, np.ndarray]:
    """Euler states (M, 12) and accelerations in E (M, 3) [m/s^2] of ``reference`` at ``times`` (M,) [s].

    ``reference`` is any object whose ``sample(t)`` returns position, velocity, acceleration, euler and
    euler_rate arrays (M, 3) (a :class:`ReferenceSample`); the body rates are ``T(eta)^-1 eta_dot``; the yaw
    is unwrapped to a continuous branch. What every controller samples its reference with.
    """
    sample = reference.sample(np.asarray(times, dtype=float))
    pos = np.asarray(sample.position, dtype=float).reshape(-1, 3)
    vel = np.asarray(sample.velocity, dtype=float).reshape(-1, 3)
    eul = np.asarray(sample.euler, dtype=float).reshape(-1, 3).copy()
    eul_rate = np.asarray(sample.euler_rate, dtype=float).reshape(-1, 3)
    if eul.shape[0] > 1:
        eul[:, 2] = np.unwrap(eul[:, 2])
    return _stack_states(pos, vel, eul, eul_rate), np.asarray(sample.acceleration, dtype=float).reshape(-1, 3)


def has_symbolic_form(reference: Any) -> bool:
    """Whether ``reference`` is one of the built-in analytic references (exactly :data:`REFERENCES`' classes,
    not a subclass), whose formulas :func:`symbolic_reference_states` also gives as CasADi expressions."""
    return type(reference) in REFERENCES.values()


def symbolic_reference_states(reference: Reference, times: Any) -> tuple[Any, Any]:
    """:func:`reference_states` as CasADi expressions: Euler states (M, 12) and accelerations (M, 3) of a
    built-in reference at the symbolic ``times`` (an (M, 1) SX or MX matrix) - the same formulas
    (:mod:`mrctrl.arrays`); the yaw of a built-in reference is constant, so there is nothing to unwrap.
    Raises InputError for a reference without a symbolic form (:func:`has_symbolic_form`)."""
    if not has_symbolic_form(reference):
        raise InputError(f"reference {type(reference).__name__} has no symbolic form (only the built-in "
                         f"{', '.join(c.__name__ for c in REFERENCES.values())} have)")
    if not is_symbolic(times):
        raise InputError(f"times must be a CasADi (M, 1) matrix, got {type(times).__name__}")
    p, v, a = reference._translation(times)
    euler, euler_rate = reference._attitude(times)
    return _stack_states(p, v, euler, euler_rate), a


# ----------------------------------------------------------------------------------------- registry
REFERENCES: dict[str, type[Reference]] = {
    "hover": Hover,
    "step": Step,
    "circle": Circle,
    "figure8": FigureEight,
    "lateral": Lateral,
    "takeoff": Takeoff,
    "land": Land,
    "mission": Mission,
}
"""Reference classes by name (the names of ``mrctrl track --trajectory``)."""

ALIASES: dict[str, str] = {"figure-eight": "figure8"}


def get_reference(name: str, **kwargs: Any) -> Reference:
    """The reference ``name`` ('hover', 'step', 'circle', 'figure8' or 'figure-eight', 'lateral') built with
    ``kwargs`` (its dataclass fields). Unknown names or keywords raise InputError listing the valid ones."""
    key = name.strip().lower() if isinstance(name, str) else name
    key = ALIASES.get(key, key)
    if key not in REFERENCES:
        known = list(REFERENCES) + list(ALIASES)
        raise InputError(f"unknown reference {name!r}; known: {', '.join(known)}")
    cls = REFERENCES[key]
    accepted = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(kwargs) - set(accepted))
    if unknown:
        raise InputError(f"unknown parameter(s) {unknown} for reference {key!r}; accepted: {', '.join(accepted)}")
    return cls(**kwargs)


__all__ = [
    "Reference", "ReferencePoint", "ReferenceSample", "Hover", "Step", "Circle", "FigureEight", "Lateral",
    "Takeoff", "Land", "Mission", "LANDING_SINK",
    "REFERENCES", "ALIASES", "get_reference", "reference_states", "has_symbolic_form",
    "symbolic_reference_states",
]
