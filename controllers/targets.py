"""Disturbance-consistent tracking targets, shared by the NMPC, the LQR and the geometric SE(3) controller.

A quadratic cost around the raw reference (level attitude, hover input) is not minimised at the reference
once a constant external force acts: holding position then needs either a tilt (thrust vectoring) or
non-hover rotor speeds (full pose), both penalised, so the optimum settles at a position offset. The classic
cure (offset-free control) is a target consistent with the estimated disturbance; here, per sample, from
the reference acceleration, velocity and the disturbance estimate d = [F (E), tau (B)], the rotor force
``f`` of :func:`mrctrl.flatness.required_force`, and then, by the core's actuation verdict
(:attr:`mrctrl.capability.Capability.full_pose`):

* **full pose** (fully actuated): keep the reference attitude; the wrench target is [R_ref^T f, -tau]. With a
  finite ``lateral_limit`` L [N] (the LQR's and the SE(3) law's: a share of the core's
  ``Capability.lateral_force``), a sample whose lateral force in the reference attitude exceeds L gets the
  attitude of :func:`relieved_attitude` instead, tilted toward the demand just enough to bring the lateral
  part back to L (a strong gust's drag would otherwise saturate the rotors at level attitude);
* **thrust vectoring** (under-actuated or effectively under-actuated, e.g. a flat hexarotor or the paper's
  radial tilt): the attitude target turns the body Z axis along f at the reference yaw
  (:func:`mrctrl.flatness.thrust_attitude`, tilt limited to ``max_tilt``), its body rates follow by
  differencing along the samples, and the wrench target is [0, 0, |f|, -tau]. A vehicle whose trim is tilted
  (:attr:`mrctrl.capability.Capability.flight_trim`: a tilted design after a rotor loss, whose hover force
  points along a body axis ``n`` off +Z_B) turns ``n`` instead of Z_B along f: the attitude is the
  thrust-vectoring one composed with the trim attitude, ``R = R_thrust(f, yaw) R_trim``
  (:func:`mrctrl.conventions.compose_attitude`), and the wrench target [|f| n, -tau]; at rest this is the
  trim. After :meth:`TargetGenerator.start_transition` (a controller taking over after a rotor loss) the trim
  attitude is blended in from level over the transition time, ``R_trim^s`` with a smoothstep ``s`` from 0 to 1
  (:func:`mrctrl.conventions.partial_rotation`; numeric targets only, the compiled forms use the trim itself).

Input targets: the core's pseudo-inverse allocation of the wrench target (:attr:`Capability.pseudo_inverse`),
clipped to the given input bounds. At rest without disturbance this gives the hover trim and the level
attitude, i.e. the plain tracking problem.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from mrctrl.airframe import Airframe
from mrctrl.arrays import CASADI, clip, gradient_rows, is_symbolic, namespace
from mrctrl.capability import capability
from mrctrl.conventions import body_rates_from_euler_rates, compose_attitude, partial_rotation, rotate
from mrctrl.errors import InputError, NoHoverError
from mrctrl.flatness import limit_tilt, required_force, thrust_attitude

DEFAULT_MAX_TILT: float = float(np.radians(45.0))
"""Largest tilt of a thrust-vectoring attitude target [rad] unless a controller sets its own."""

TRANSITION_TIME: float = 0.0
"""How long a controller that takes over after a rotor loss blends its tilted trim attitude in [s]
(:meth:`TargetGenerator.start_transition`). 0: the trim at once. Measured on the recommended design of
``mrctrl design --rotors 6 --max-tilt 30`` (realistic plant, losses of motors 2 and 3, 6 seeds, told after
50 ms): a blend over 0.2 s and 0.5 s raises the median maximum error from 9.3 to 10.2 and 11.5 cm (SE(3)) and
from 8.1 to 8.5 and 10.2 cm (LQR). The vehicle is already leaving its attitude when the controller takes over,
and reaching the new equilibrium at once is what holds it; ``controller.transition_time`` sets another value."""

_TINY = 1e-12


class TrimBlend:
    """The trim attitude a controller aims at: ``rotation`` (the tilted trim's, None when level) and ``axis``
    (the body direction of the hover force), blended in from level after :meth:`start` (module docstring)."""

    def __init__(self, trim: Any) -> None:
        self.rotation: np.ndarray | None = None if trim is None or trim.level else trim.rotation
        self.axis = np.array([0.0, 0.0, 1.0]) if self.rotation is None else np.array(trim.thrust_axis, dtype=float)
        self._transition: tuple[float, float] | None = None

    def start(self, t0: float, duration: float) -> None:
        """Blend the trim in from level over ``duration`` [s] from time ``t0`` [s]; 0 takes it at once."""
        if not (math.isfinite(t0) and math.isfinite(duration) and duration >= 0):
            raise InputError(f"a trim transition needs a finite start time and a duration >= 0 s, got {t0!r}, "
                             f"{duration!r}")
        self._transition = (float(t0), float(duration)) if duration > 0 and self.rotation is not None else None

    def at(self, t: float | None) -> tuple[np.ndarray | None, np.ndarray]:
        """(rotation or None when level, force axis in B) at time ``t`` [s] (None: the trim itself)."""
        if self._transition is None or t is None or self.rotation is None:
            return self.rotation, self.axis
        t0, duration = self._transition
        x = min(max((float(t) - t0) / duration, 0.0), 1.0)
        if x >= 1.0:
            return self.rotation, self.axis
        R = partial_rotation(self.rotation, x * x * (3.0 - 2.0 * x))
        return R, np.array(R[2, :], dtype=float)


def relieved_attitude(euler: Any, force: Any, lateral_limit: float, max_tilt: float) -> Any:
    """ZYX angles (M, 3) [rad] of the full-pose attitude that asks at most ``lateral_limit`` [N] of lateral
    force: for each row, the reference attitude ``euler`` (M, 3) where the lateral part ``h`` of ``force``
    (M, 3) [N, in E] expressed in that attitude is at most the limit; beyond it, the body Z axis tilted from
    the reference's toward ``h`` by ``theta = atan2(|h|, f_z) - asin(L / |f|)`` (at most ``max_tilt`` [rad]),
    the angle after which the lateral part in the tilted attitude is L, at the reference heading
    (:func:`mrctrl.flatness.thrust_attitude`). ``theta`` is continuous in the demand and zero up to L.
    numpy arrays or CasADi matrices (:mod:`mrctrl.arrays`)."""
    xp = namespace(euler, force)
    fb = rotate(euler, force, transpose=True)
    fx, fy, fz = (xp.col(fb, i) for i in range(3))
    lateral = xp.sqrt(fx * fx + fy * fy)
    norm = xp.sqrt(lateral * lateral + fz * fz)
    theta = xp.atan2(lateral, fz) - xp.asin(xp.fmin(1.0, lateral_limit / xp.fmax(norm, _TINY)))
    theta = xp.where(lateral > lateral_limit, clip(xp, theta, 0.0, max_tilt), 0.0 * theta)
    scale = xp.sin(theta) / xp.fmax(lateral, _TINY)
    axis = rotate(euler, xp.columns(fx * scale, fy * scale, xp.cos(theta)))
    return thrust_attitude(axis, xp.col(euler, 2), max_tilt)


class TargetGenerator:
    """Targets (states, inputs) along samples of a reference; see the module docstring.

    Parameters
        airframe: the vehicle.  dt: time between consecutive samples [s] (to difference the attitude target).
        u_lower, u_upper: (n,) bounds of the input targets, in the units of ``u_scale``; default: the rotor
            limits.  u_scale: the input targets are returned in units of u_scale (1: rad^2/s^2).
        max_tilt: largest tilt of a thrust-vectoring attitude target (and of a relieved full-pose one) [rad].
        authority_threshold: the verdict's threshold (:func:`mrctrl.capability.capability`).
        lateral_limit: full pose only: the lateral force [N] above which the attitude target tilts
            (:func:`relieved_attitude`); ``math.inf`` (default) keeps the reference attitude.
    """

    def __init__(self, airframe: Airframe, dt: float, *, u_lower: np.ndarray | None = None,
                 u_upper: np.ndarray | None = None, u_scale: float = 1.0, max_tilt: float = DEFAULT_MAX_TILT,
                 authority_threshold: float | None = None, lateral_limit: float = math.inf) -> None:
        cap = capability(airframe, authority_threshold)
        if isinstance(lateral_limit, bool) or not isinstance(lateral_limit, (int, float)) or not lateral_limit > 0:
            raise InputError(f"lateral_limit must be a force > 0 [N] (math.inf: never tilt), got {lateral_limit!r}")
        self.lateral_limit = float(lateral_limit)
        self.airframe = airframe
        self.full_pose = cap.full_pose
        self._alloc = cap.pseudo_inverse / u_scale  # wrench -> input in units of u_scale
        lo, hi = airframe.rotor_limits()
        self._lo = lo / u_scale if u_lower is None else np.asarray(u_lower, dtype=float)
        self._hi = hi / u_scale if u_upper is None else np.asarray(u_upper, dtype=float)
        self._dt = float(dt)
        self._max_tilt = float(max_tilt)
        try:
            trim = cap.flight_trim
        except NoHoverError:  # nothing holds this vehicle still: its controller says so when it is built
            trim = None
        self.trim = TrimBlend(trim)
        self.trim_rotation, self.thrust_axis = self.trim.rotation, self.trim.axis

    def start_transition(self, t0: float, duration: float) -> None:
        """Blend the trim attitude in from level over ``duration`` [s] from ``t0`` [s] (:meth:`TrimBlend.start`)."""
        self.trim.start(t0, duration)

    def __call__(self, refs: Any, acc: Any, disturbance: Any, parameters: Any = None) -> tuple[Any, Any]:
        """refs (M, 12) Euler reference states, acc (M, 3) reference accelerations (E) [m/s^2], disturbance (6,).

        Returns (target states (M, 12), target inputs (M - 1, n); (1, n) when M = 1). CasADi matrices
        (refs (M, 12), acc (M, 3), disturbance (6, 1)) give the same formulas as expressions
        (:mod:`mrctrl.arrays`), for the compiled NMPC step; with ``parameters`` (a CasADi vector laid out as
        :meth:`parameter_vector`) the numbers that a rotor loss changes are read from it instead of this
        generator's own (:meth:`parametric_targets`)."""
        if parameters is not None:
            return self.parametric_targets(refs, acc, disturbance, parameters)
        out, wrench = self.wrench_targets(refs, acc, disturbance)
        w = wrench[:-1, :] if refs.shape[0] > 1 else wrench
        if is_symbolic(w):
            rows = w.shape[0]
            lo, hi = (ca.repmat(ca.DM(b).T, rows, 1) for b in (self._lo, self._hi))
            return out, clip(CASADI, ca.mtimes(w, ca.DM(self._alloc.T)), lo, hi)
        return out, np.clip(w @ self._alloc.T, self._lo, self._hi)

    # ------------------------------------------------------------------ the parametric form
    @property
    def parameter_size(self) -> int:
        """The length of :meth:`parameter_vector`: 8 n + 15 for n rotors."""
        return 8 * self.airframe.n_rotors + 15

    def parameter_vector(self) -> np.ndarray:
        """The numbers of these targets that a rotor loss changes, as one vector (the configuration of a
        compiled step, :meth:`parametric_targets`): the allocation (n, 6) column by column, the input bounds
        (n, n), the trim rotation (3, 3) column by column (the identity when level), the force axis in B (3),
        then 1 when the trim is tilted, 1 when the vehicle is full pose, and the lateral limit [N] (0: none; every
        entry finite, so that a C export can hold it)."""
        rotation = np.eye(3) if self.trim_rotation is None else np.asarray(self.trim_rotation, dtype=float)
        limit = self.lateral_limit if math.isfinite(self.lateral_limit) else 0.0
        flags = [float(self.trim_rotation is not None), float(self.full_pose), limit]
        return np.concatenate([self._alloc.ravel(order="F"), self._lo, self._hi, rotation.ravel(order="F"),
                               self.thrust_axis, flags])

    def serves(self, other: TargetGenerator) -> str:
        """Why the parametric targets built by this generator cannot take ``other``'s :meth:`parameter_vector`
        ('' when they can): another rotor count, mass or tilt limit, or a full-pose vehicle (or a lateral relief)
        where this one built the thrust-vectoring form alone. A rotor loss never makes a vehicle full pose."""
        if other.airframe.n_rotors != self.airframe.n_rotors:
            return f"{other.airframe.n_rotors} rotors, not {self.airframe.n_rotors}"
        if other.airframe.mass != self.airframe.mass or other._max_tilt != self._max_tilt or other._dt != self._dt:
            return "another mass, tilt limit or sample time"
        if other.full_pose and not self.full_pose:
            return "a full-pose vehicle, and these targets have the thrust-vectoring form only"
        if other.full_pose and math.isfinite(other.lateral_limit) and math.isinf(self.lateral_limit):
            return "a lateral relief, and these targets have none"
        return ""

    def parametric_targets(self, refs: Any, acc: Any, disturbance: Any, parameters: Any) -> tuple[Any, Any]:
        """:meth:`__call__` in CasADi with the numbers of :meth:`parameter_vector` read from ``parameters``, so
        that one compiled step serves the vehicle and every set of its failed rotors. The forms built are those
        this generator needs and those a loss may bring (:meth:`serves`): the thrust-vectoring form always (with
        the trim rotation composed when the flag says tilted), the full-pose form (with its relief when the
        limit is positive) when this vehicle is full pose; the flags select among them, exactly and evaluating
        only the selected form (short-circuit ``if_else``), so the vehicle's own targets are those of the
        constant form."""
        n = self.airframe.n_rotors
        p = parameters
        alloc = ca.reshape(p[0:6 * n], n, 6)
        lo, hi = p[6 * n:7 * n], p[7 * n:8 * n]
        rotation = ca.reshape(p[8 * n:8 * n + 9], 3, 3)
        axis = [p[8 * n + 9 + i] for i in range(3)]
        tilted, full_pose, limit = p[8 * n + 12], p[8 * n + 13], p[8 * n + 14]
        xp = namespace(refs, acc, disturbance)
        f, torque = self._force_and_torque(xp, refs, acc, disturbance)
        # short-circuit selections (CasADi switches): only the form the configuration names is evaluated
        states, wrench = self._thrust_vectoring(xp, refs, f, torque, axis, lambda level: ca.if_else(
            tilted > 0.5, compose_attitude(level, rotation), level, True))
        if self.full_pose:
            fp_states, fp_wrench = self._full_pose(xp, refs, f, torque)
            if math.isfinite(self.lateral_limit):
                r_states, r_wrench = self._full_pose(xp, refs, f, torque, limit)
                relief = limit > 0
                fp_states = ca.if_else(relief, r_states, fp_states, True)
                fp_wrench = ca.if_else(relief, r_wrench, fp_wrench, True)
            states = ca.if_else(full_pose > 0.5, fp_states, states, True)
            wrench = ca.if_else(full_pose > 0.5, fp_wrench, wrench, True)
        w = wrench[:-1, :] if refs.shape[0] > 1 else wrench
        rows = w.shape[0]
        return states, clip(CASADI, ca.mtimes(w, alloc.T), ca.repmat(lo.T, rows, 1), ca.repmat(hi.T, rows, 1))

    def wrench_targets(self, refs: Any, acc: Any, disturbance: Any, t: float | None = None) -> tuple[Any, Any]:
        """Target states (M, 12) and the body wrench (M, 6) [N, N m] that holds them; ``t`` [s]: the time of the
        first sample, for a trim transition (:meth:`start_transition`; numeric targets only)."""
        xp = namespace(refs, acc, disturbance)
        rotation, n = (self.trim_rotation, self.thrust_axis) if xp.symbolic else self.trim.at(t)
        f, torque = self._force_and_torque(xp, refs, acc, disturbance)
        if self.full_pose:
            return self._full_pose(xp, refs, f, torque, None if math.isinf(self.lateral_limit) else self.lateral_limit)
        return self._thrust_vectoring(xp, refs, f, torque, [float(n[i]) for i in range(3)],
                                      lambda level: level if rotation is None else compose_attitude(level, rotation))

    # ------------------------------------------------------------------ the forms, written once
    def _force_and_torque(self, xp: Any, refs: Any, acc: Any, disturbance: Any) -> tuple[Any, list[Any]]:
        """The rotor force (M, 3) in E that the samples need and the torque columns (-tau_ext per sample)."""
        f = required_force(self.airframe, acc, refs[:, 6:9], refs[:, 3:6], disturbance[0:3])
        ones = np.ones(refs.shape[0]) if not xp.symbolic else ca.DM.ones(refs.shape[0], 1)
        return f, [-disturbance[3 + i] * ones for i in range(3)]

    def _full_pose(self, xp: Any, refs: Any, f: Any, torque: list[Any], limit: Any = None) -> tuple[Any, Any]:
        """Full pose: the reference attitude, or with a lateral ``limit`` [N] the relieved one
        (:func:`relieved_attitude`); the body-rate targets stay the reference's (the relief's own rate is not fed
        forward). (states, wrench)."""
        if limit is None:
            force_b = rotate(refs[:, 3:6], f, transpose=True)
            states = refs if xp.symbolic else np.array(refs, dtype=float)
            return states, xp.columns(*[xp.col(force_b, i) for i in range(3)], *torque)
        attitude = relieved_attitude(refs[:, 3:6], f, limit, self._max_tilt)
        force_b = rotate(attitude, f, transpose=True)
        states = xp.columns(*[xp.col(refs, i) for i in range(3)], *[xp.col(attitude, i) for i in range(3)],
                            *[xp.col(refs, i) for i in range(6, 12)])
        return states, xp.columns(*[xp.col(force_b, i) for i in range(3)], *torque)

    def _thrust_vectoring(self, xp: Any, refs: Any, f: Any, torque: list[Any], axis: list[Any],
                          trim: Any) -> tuple[Any, Any]:
        """Thrust vectoring: the attitude turning body Z along ``f`` at the reference yaw, then ``trim`` (a function
        of that attitude: the trim rotation composed, or not), its body rates by differencing, and the wrench
        [|f| axis, torque] (``axis``: the force axis in B, three scalars). (states, wrench)."""
        attitude = trim(thrust_attitude(f, xp.col(refs, 5), self._max_tilt))
        rates = gradient_rows(xp, attitude, self._dt) if refs.shape[0] > 1 else xp.zeros_like(attitude)
        body_rates = body_rates_from_euler_rates(attitude, rates)
        thrust = limit_tilt(f, self._max_tilt)
        norm = xp.sqrt(xp.col(thrust, 0) ** 2 + xp.col(thrust, 1) ** 2 + xp.col(thrust, 2) ** 2)
        states = xp.columns(*[xp.col(refs, i) for i in range(3)], *[xp.col(attitude, i) for i in range(3)],
                            *[xp.col(refs, i) for i in range(6, 9)], *[xp.col(body_rates, i) for i in range(3)])
        return states, xp.columns(*[axis[i] * norm for i in range(3)], *torque)

def attitude_target(airframe: Airframe, sample: Any, wind: Any = None, failures: Any = (),
                    max_tilt: float = DEFAULT_MAX_TILT, authority_threshold: float | None = None) -> np.ndarray:
    """ZYX angles (M, 3) [rad] of the attitude the controllers target along a reference ``sample``
    (:class:`mrctrl.references.ReferenceSample`): :class:`TargetGenerator`'s attitude with the disturbance the
    air applies in the model, i.e. the reference velocity taken relative to ``wind`` ((M, 3) or (3,) air
    velocity in E [m/s]; None: still air), which is what the controllers' observers estimate.

    By the core's verdict: a full-pose vehicle's target is the reference attitude itself (the lateral relief
    of a strong gust is a controller's choice, not asked of the vehicle); a thrust-vectoring one's turns its
    hover-force axis along the required force at the reference yaw (a flat hexarotor banks into a turn). After
    each of ``failures`` (objects with ``time`` [s] and a 0-based ``index``, e.g.
    :class:`mrctrl.plant.RotorFailureEvent`) the samples from its time on take the target of the airframe
    without that rotor (its tilted trim included). This is what the run metrics and ``attitude.png`` compare
    the flown attitude with."""
    t = np.asarray(sample.t, dtype=float)
    m = t.size
    air = np.zeros((m, 3)) if wind is None else np.broadcast_to(np.asarray(wind, dtype=float), (m, 3))
    refs = np.column_stack([sample.position, sample.euler, np.asarray(sample.velocity) - air, sample.body_rates])
    acc = np.asarray(sample.acceleration, dtype=float)
    dt = float(np.median(np.diff(t))) if m > 1 else 1.0
    out = np.array(sample.euler, dtype=float)
    stages = sorted(((float(ev.time), int(ev.index)) for ev in failures), key=lambda e: e[0])
    starts, vehicles = [-np.inf], [airframe]
    for time, index in stages:
        starts.append(time)
        vehicles.append(vehicles[-1].with_failed_rotors([index]))
    for k, vehicle in enumerate(vehicles):
        rows = (t >= starts[k] - 1e-12) & (t < (starts[k + 1] - 1e-12 if k + 1 < len(starts) else np.inf))
        if not rows.any():
            continue
        gen = TargetGenerator(vehicle, dt, max_tilt=max_tilt, authority_threshold=authority_threshold)
        if gen.full_pose:
            continue
        states, _ = gen.wrench_targets(refs[rows], acc[rows], np.zeros(6))
        out[rows] = states[:, 3:6]
    return out
