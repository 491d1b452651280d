"""Geometric tracking controller on SE(3) (Lee, Leok & McClamroch, "Geometric tracking control of a quadrotor
UAV on SE(3)", IEEE CDC 2010) commanding a body wrench, followed by the control allocator: a nonlinear
baseline next to the LQR and the NMPC, for flat and for fully actuated (tilted-rotor) multirotors.

Frames and signs follow :mod:`mrctrl.conventions` (E: Z up, B: FLU, e3 = [0, 0, 1]); the paper's Z axis points
down, so its ``-m g e3`` becomes ``+m g e3`` here.

Force law (in E, every ``period``)
    ``e_x = x - x_ref``, ``e_v = v - v_ref``;
    ``f = m (a_ref - k_x e_x - k_v e_v + g e3) - F_hat + R_ref diag(body_drag) R_ref^T v_ref``,
    the core's :func:`mrctrl.flatness.required_force` for the acceleration ``a_ref - k_x e_x - k_v e_v``, with
    ``F_hat`` the observer's external-force estimate (zero without an observer) and the last term the body-drag
    feed-forward on the reference velocity (the same law the NMPC's and the LQR's targets use). Gains are per
    unit mass (``k_x`` [1/s^2], ``k_v`` [1/s], per E axis); the vertical component of ``f`` is floored at 10 %
    of the weight (never ask for free fall).

Attitude law (in B)
    ``e_R = 1/2 vee(R_d^T R - R^T R_d)``, ``e_w = w - R^T R_d w_d``,
    ``tau = J (-k_R e_R - k_w e_w) + w x J w - J (hat(w) R^T R_d w_d - R^T R_d w_d_dot) - tau_hat``.
    This is the paper's law with its gain matrices ``K_R = J k_R``, ``K_Omega = J k_w`` (so ``k_R`` [1/s^2] and
    ``k_w`` [1/s] set per-axis natural frequencies and carry over between airframes); ``tau_hat`` is the
    observer's external-torque estimate.

Which law, and the rule that decides (``mode="auto"``): the core's actuation verdict
(:attr:`mrctrl.capability.Capability.full_pose`)

    * **full pose** when the airframe is fully actuated (rank 6 *and* lateral authority above the verdict's
      threshold, e.g. a tangentially tilted hexarotor). The desired attitude is the reference's (level at the
      reference yaw for every reference of :mod:`mrctrl.references`), ``w_d`` its body rates (``w_d_dot``
      taken as 0: the references here have constant rates), and the body force is commanded directly:
      ``wrench = [R^T f, tau]``. The vehicle translates without tilting -- as long as it can: the rotors give
      only the core's ``Capability.lateral_force`` sideways at level attitude (18 % of the weight on the 20 deg
      tangential Hexa X), and a larger demand (a strong gust's drag) would saturate them. When the lateral part
      ``h`` of ``f`` in the reference attitude exceeds ``L = lateral_force_share * lateral_force``, the desired
      attitude tilts its body Z axis toward ``h`` (at most ``max_tilt``) by just the angle that brings the
      lateral part back to ``L``: ``theta = atan2(|h|, f_z) - asin(L / |f|)``, continuous in the demand and zero
      below ``L`` (:func:`controllers.targets.relieved_attitude`, shared with the LQR's targets); the rest of
      the force is vectored, as a flat vehicle would.
    * **thrust vectoring** otherwise (flat multirotors, tilted quadrotors, the paper's radial tilt, whose
      lateral force at zero moment is a fraction of a percent of the weight): the classic law. The desired
      body Z axis is ``b3_d = f / |f|`` (its tilt limited to ``max_tilt``) at the reference heading, the
      core's :func:`mrctrl.flatness.thrust_attitude` (ZYX: the yaw of ``R_d`` is the reference yaw; Lee's
      construction projects the heading instead, the two agree to second order in the tilt); the thrust is
      the projection of ``f`` on the actual body Z axis: ``wrench = [0, 0, f . R e3, tau]``. About a tilted
      trim (:attr:`mrctrl.capability.Capability.flight_trim`: a tilted design after a rotor loss, whose hover
      force points along a body axis ``n`` off +Z_B) ``n`` takes the place of e3: ``R_d = R_thrust R_trim``
      turns ``n`` along f, and ``wrench = [(f . R n) n, tau]``. ``w_d`` and
      ``w_d_dot`` are the rate and acceleration of the feed-forward part of ``R_d`` (built from the reference
      alone, without the feedback terms, so no noise is differentiated), by central differences of the
      reference over +-``period``.

    ``mode="full_pose"`` or ``"thrust_vectoring"`` forces one of them (``full_pose`` needs rank 6).

Allocation: :func:`controllers.common.default_allocator` (the exact, loop-safe QP allocator) by default.
Safety: a non-finite measured state gives the hover trim with status ``invalid_state`` (fallback); an
allocator answer that is not a finite (n,) command gives the hover trim with status ``allocation_failed``
(statuses in :mod:`controllers.common`). No NaN reaches a rotor and nothing raises inside the loop for bad
measurements.

Compiled form: :meth:`GeometricController.compiled_law`, the same step as one CasADi Function
(:mod:`controllers.compiled_loop`) for :func:`mrctrl.simulation.simulate`'s compiled closed loop.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, ClassVar

import casadi as ca
import numpy as np

from mrctrl.airframe import Airframe
from mrctrl.capability import capability
from mrctrl.closed_loop import CompiledLaw
from mrctrl.conventions import (
    N_EULER_STATES,
    N_QUATERNION_STATES,
    Q_POS,
    Q_QUAT,
    Q_RATES,
    Q_VEL,
    euler_state_to_quaternion_state,
    quaternion_to_rotation,
    rotation_matrices,
    rotation_matrix,
)
from mrctrl.errors import InputError
from mrctrl.flatness import required_force, thrust_attitude
from mrctrl.validation import axis_triple

from .common import (
    Allocator,
    ControlOutput,
    ControlStatus,
    allocate_wrench,
    check_controller_arguments,
    default_allocator,
)
from .compiled_loop import all_finite, build_law
from .latency import LatencyConfig, LatencyPredictor, make_predictor, recorded_step
from .observer import DisturbanceObserver, ObserverConfig, make_observer
from .targets import TRANSITION_TIME, TrimBlend, relieved_attitude

MODES: tuple[str, ...] = ("auto", "full_pose", "thrust_vectoring")


# --------------------------------------------------------------------------------------------- SO(3) maps
def hat(v: Any) -> np.ndarray:
    """The skew-symmetric matrix of a 3-vector: ``hat(a) @ b == cross(a, b)``."""
    x, y, z = np.asarray(v, dtype=float).reshape(3)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def vee(m: Any) -> np.ndarray:
    """The inverse of :func:`hat`: the 3-vector of a skew-symmetric (3, 3) matrix; for any matrix, the vector of
    its skew-symmetric part (m - m^T) / 2."""
    a = np.asarray(m, dtype=float)
    return 0.5 * np.array([a[2, 1] - a[1, 2], a[0, 2] - a[2, 0], a[1, 0] - a[0, 1]])


def attitude_error(rotation: np.ndarray, desired: np.ndarray) -> np.ndarray:
    """Lee's attitude error ``e_R = 1/2 vee(R_d^T R - R^T R_d)`` (3,) in B, for B->E rotations R, R_d.

    For ``R = R_d exp(hat(theta n))`` it equals ``sin(theta) n``: the rotation vector for small errors."""
    return 0.5 * vee(desired.T @ rotation - rotation.T @ desired)


def rotation_log(rotation: np.ndarray) -> np.ndarray:
    """The rotation vector ``theta n`` (3,) [rad] of a rotation matrix (``theta`` < pi)."""
    cos_theta = float(np.clip(0.5 * (np.trace(rotation) - 1.0), -1.0, 1.0))
    theta = math.acos(cos_theta)
    axis_sin = vee(rotation)  # sin(theta) n
    if theta < 1e-8:
        return axis_sin
    return axis_sin * (theta / math.sin(theta))


# --------------------------------------------------------------------------------------------- gains

@dataclass(frozen=True)
class GeometricGains:
    """Gains of :class:`GeometricController` (a scalar or one value per axis; all finite and > 0).

    Attributes
        position: k_x per E axis [1/s^2] (force per unit mass per metre of position error).
        velocity: k_v per E axis [1/s].
        attitude: k_R per B axis [1/s^2] (torque = J k_R e_R).
        angular_rate: k_w per B axis [1/s] (torque = J k_w e_w).
        max_tilt: largest angle between the desired body Z axis and Z_E in thrust vectoring, and largest tilt
            of the full-pose law's lateral relief [rad], in (0, pi/2).
        lateral_force_share: full pose only: the share of the airframe's lateral force at zero moment
            (:attr:`mrctrl.capability.Capability.lateral_force`) the law asks of the rotors at the reference
            attitude before it tilts toward the demand (module docstring), > 0; ``math.inf`` never tilts.
    The defaults match the LQR baseline's translational bandwidth (about 3 rad/s, damping 0.9) with an
    attitude loop about four times faster (12 rad/s, damping 1).
    """

    position: Any = (9.0, 9.0, 9.0)
    velocity: Any = (5.4, 5.4, 5.4)
    attitude: Any = (144.0, 144.0, 144.0)
    angular_rate: Any = (24.0, 24.0, 24.0)
    max_tilt: float = math.radians(45.0)
    lateral_force_share: float = 0.8

    def __post_init__(self) -> None:
        for name in ("position", "velocity", "attitude", "angular_rate"):
            object.__setattr__(self, name, axis_triple(f"GeometricGains.{name}", getattr(self, name)))
        tilt = self.max_tilt
        if isinstance(tilt, bool) or not isinstance(tilt, (int, float)) or not (0.0 < tilt < math.pi / 2):
            raise InputError(f"GeometricGains.max_tilt must be in (0, pi/2) rad, got {tilt!r}")
        object.__setattr__(self, "max_tilt", float(tilt))
        share = self.lateral_force_share
        if isinstance(share, bool) or not isinstance(share, (int, float)) or not share > 0:
            raise InputError(f"GeometricGains.lateral_force_share must be a number > 0 (math.inf: never tilt), "
                             f"got {share!r}")
        object.__setattr__(self, "lateral_force_share", float(share))


# --------------------------------------------------------------------------------------------- output
@dataclass(frozen=True)
class GeometricOutput(ControlOutput):
    """One controller step: a :class:`~controllers.common.ControlOutput` plus what the law aimed at.

    Attributes (besides those of ControlOutput)
        desired_rotation: (3, 3) R_d (B->E) this step aimed at; desired_rates: (3,) w_d [rad/s] in the desired
        body frame; force_command: (3,) the force f in E [N] (all three None on an invalid state).
    """

    desired_rotation: np.ndarray | None = field(default=None, repr=False)
    desired_rates: np.ndarray | None = field(default=None, repr=False)
    force_command: np.ndarray | None = field(default=None, repr=False)
    _dict_fields: ClassVar[tuple[str, ...]] = ControlOutput._dict_fields + ("force_command",)


# --------------------------------------------------------------------------------------------- controller
class GeometricController:
    """Geometric SE(3) tracking + allocator, a :class:`~mrctrl.protocols.Controller` (see the module docstring).

    Parameters
        airframe: the vehicle.  reference: object with ``sample(t)`` (default: hold the origin, level).
        period: control period [s].  gains: :class:`GeometricGains`.
        allocator: wrench -> omega^2 (default :func:`controllers.common.default_allocator`).
        observer: :class:`~controllers.observer.DisturbanceObserver`, ObserverConfig, True (default: the
            default observer, as in ``mrctrl track``) or None/False (none).
        mode: ``"auto"`` (full pose when the core's verdict says fully actuated), ``"full_pose"`` (needs rank 6)
            or ``"thrust_vectoring"``.
        authority_threshold: the actuation verdict's threshold (:func:`mrctrl.capability.capability`).
        latency: a :class:`~controllers.latency.LatencyConfig` (or a ready predictor): the law acts on the
            measured state predicted over the sensor latency and the computation delay
            (:mod:`controllers.latency`); None: on the measurement as it is.
        motor_model: as for :class:`~controllers.lqr.LQRController` (the observer of
            :func:`controllers.observer.fast_torque_observer`).
    """

    def __init__(self, airframe: Airframe, reference: Any = None, period: float = 0.01,
                 gains: GeometricGains | None = None, allocator: Allocator | None = None,
                 observer: DisturbanceObserver | ObserverConfig | bool | None = True, mode: str = "auto",
                 authority_threshold: float | None = None, latency: LatencyConfig | LatencyPredictor | None = None,
                 motor_model: bool = False) -> None:
        self.period, self.reference = check_controller_arguments(airframe, period, reference)
        self.airframe = airframe
        self.gains = GeometricGains() if gains is None else gains
        if not isinstance(self.gains, GeometricGains):
            raise InputError(f"gains must be a GeometricGains, got {type(self.gains).__name__}")
        if mode not in MODES:
            raise InputError(f"mode must be one of {MODES}, got {mode!r}")
        cap = capability(airframe, authority_threshold)
        self.verdict = cap.verdict
        if mode == "full_pose" and cap.rank < 6:
            raise InputError(f"mode 'full_pose' needs a rank-6 E_B; {airframe.name!r} is {cap.explain()}")
        self.mode = ("full_pose" if cap.full_pose else "thrust_vectoring") if mode == "auto" else mode
        self.allocator = default_allocator(airframe) if allocator is None else allocator
        if not callable(getattr(self.allocator, "allocate", None)):
            raise InputError(f"allocator must have an allocate(wrench) method, got {type(self.allocator).__name__}")
        self.observer = make_observer(airframe, self.period, observer, motor_model)
        self.predictor = make_predictor(airframe, self.period, latency)

        self.trim = cap.flight_trim  # level, or the least-tilted hover after a rotor loss (raises when none)
        self.hover_command = self.trim.omega_squared.copy()
        self._trims = TrimBlend(self.trim)
        self._trim_rotation, self._axis = self._trims.rotation, self._trims.axis
        self._inertia = airframe.inertia_matrix
        self._kx, self._kv = np.array(self.gains.position), np.array(self.gains.velocity)
        self._kR, self._kw = np.array(self.gains.attitude), np.array(self.gains.angular_rate)
        self._w_hover = self.trim.wrench_required.copy()
        self.lateral_limit = self.gains.lateral_force_share * cap.lateral_force
        """L [N]: the full-pose law's lateral force at the reference attitude before it tilts (module docstring)."""
        self._last_command: np.ndarray | None = None
        self.transition_time = TRANSITION_TIME
        """How long the trim attitude takes to blend in after a rotor loss [s] (:meth:`start_transition`)."""

    def start_transition(self, t: float, duration: float | None = None) -> None:
        """Blend the trim attitude in from level from time ``t`` [s] over ``duration`` [s] (default
        :attr:`transition_time`): a controller taking over after a rotor loss (:mod:`controllers.targets`)."""
        self._trims.start(t, self.transition_time if duration is None else duration)

    def reset(self) -> None:
        """Forget the previous command, the observer state and the predictor's command history."""
        self._last_command = None
        if self.observer is not None:
            self.observer.reset()
        if self.predictor is not None:
            self.predictor.reset()

    # ------------------------------------------------------------------------------------------ pieces
    def _desired_attitudes(self, f: np.ndarray, yaw: np.ndarray, trim: np.ndarray | None = None) -> np.ndarray:
        """R_d (M, 3, 3) with the trim's force axis (body Z when level) along the rows of f (M, 3) at the
        headings ``yaw`` (M,) [rad]; ``trim``: the trim rotation to use (default the trim's)."""
        R = rotation_matrices(thrust_attitude(f, yaw, self.gains.max_tilt))
        trim = self._trim_rotation if trim is None else trim
        return R if trim is None else R @ trim

    # ------------------------------------------------------------------------------------------ step
    def step(self, t: float, state: Any) -> GeometricOutput:
        """Rotor command at time ``t`` [s] for the measured ``state`` (13 quaternion or 12 Euler)."""
        return recorded_step(self._step, self.predictor, t, state)

    def _step(self, t: float, state: Any) -> GeometricOutput:
        start = time.perf_counter()
        arr = np.asarray(state, dtype=float).ravel()
        if arr.shape not in ((N_QUATERNION_STATES,), (N_EULER_STATES,)):
            raise InputError(f"state must have 13 (quaternion) or 12 (Euler) elements, got shape {arr.shape}")
        x = euler_state_to_quaternion_state(arr) if arr.size == N_EULER_STATES and np.all(np.isfinite(arr)) else arr
        norm = float(np.linalg.norm(x[Q_QUAT])) if x.size == N_QUATERNION_STATES else 0.0
        if not np.all(np.isfinite(arr)) or not norm > 1e-9:
            u = self.hover_command.copy()
            self._last_command = u.copy()
            return GeometricOutput(u, self._w_hover.copy(), ControlStatus.INVALID_STATE,
                                   time.perf_counter() - start, "hover trim",
                                   "the measured state is not finite (or has a zero quaternion); applied the "
                                   "hover trim")
        d_hat = np.zeros(6)
        if self.observer is not None:
            d_hat = self.observer.update(t, x, self._last_command)
        if self.predictor is not None:
            x = self.predictor.predict(t, x, d_hat)
            norm = float(np.linalg.norm(x[Q_QUAT]))
        R = quaternion_to_rotation(x[Q_QUAT] / norm)
        w = x[Q_RATES]

        h = self.period
        vectoring = self.mode == "thrust_vectoring"
        times = np.array([t - h, t, t + h]) if vectoring else np.array([float(t)])
        ref = self.reference.sample(times)
        k = 1 if vectoring else 0
        acc = np.asarray(ref.acceleration, dtype=float)
        vel = np.asarray(ref.velocity, dtype=float)
        eul = np.asarray(ref.euler, dtype=float)
        feedback = -self._kx * (x[Q_POS] - ref.position[k]) - self._kv * (x[Q_VEL] - vel[k])
        f = required_force(self.airframe, acc[k] + feedback, vel[k], eul[k], d_hat[0:3])[0]

        if not vectoring:
            R_d = rotation_matrix(*(eul[0] if math.isinf(self.lateral_limit) else
                                    relieved_attitude(eul[0:1], f[None, :], self.lateral_limit,
                                                      self.gains.max_tilt)[0]))
            w_d = np.asarray(ref.body_rates[0], dtype=float)
            w_d_dot = np.zeros(3)  # every reference here has constant body rates
            body_force = R.T @ f
        else:
            yaws = np.unwrap(eul[:, 2])
            trim, axis = self._trims.at(float(t))
            R_d = self._desired_attitudes(f[None, :], yaws[1:2], trim)[0]
            # w_d, w_d_dot: of the feed-forward desired attitude (reference only), by central differences
            R_ff = self._desired_attitudes(required_force(self.airframe, acc, vel, eul, d_hat[0:3]), yaws, trim)
            w_minus = rotation_log(R_ff[0].T @ R_ff[1]) / h
            w_plus = rotation_log(R_ff[1].T @ R_ff[2]) / h
            w_d = 0.5 * (w_minus + w_plus)
            w_d_dot = (w_plus - w_minus) / h
            body_force = float(f @ (R @ axis)) * axis

        e_R = attitude_error(R, R_d)
        R_rel = R.T @ R_d
        e_w = w - R_rel @ w_d
        J = self._inertia
        tau = (J @ (-self._kR * e_R - self._kw * e_w) + np.cross(w, J @ w)
               - J @ (np.cross(w, R_rel @ w_d) - R_rel @ w_d_dot) - d_hat[3:6])
        wrench = np.concatenate([body_force, tau])
        u, status, solver, message, allocation = allocate_wrench(self.allocator, wrench, self.hover_command)
        self._last_command = u.copy()
        return GeometricOutput(u, wrench, status, time.perf_counter() - start, solver, message, allocation,
                               R_d, w_d, f)

    # ------------------------------------------------------------------------------------------ compiled form
    def compiled_law(self) -> CompiledLaw:
        """This controller's step as one CasADi Function (:mod:`controllers.compiled_loop`), from its present
        state, for :func:`mrctrl.simulation.simulate`'s compiled closed loop; raises
        :class:`mrctrl.closed_loop.NotCompilable` when the allocator or the observer has no compiled form.

        Reference rows: full pose (15): position, velocity, acceleration, ZYX angles and body rates at t;
        thrust vectoring (39): position, velocity, acceleration and ZYX angles at t - period, t, t + period
        (9 each, sample by sample) and the three yaws unwrapped, as the step samples them."""
        vectoring = self.mode == "thrust_vectoring"
        h = self.period
        af, J = self.airframe, ca.DM(self._inertia)
        kx, kv, kR, kw = (ca.DM(g) for g in (self._kx, self._kv, self._kR, self._kw))
        max_tilt = self.gains.max_tilt
        limit = self.lateral_limit

        trim_rotation = None if self._trim_rotation is None else ca.DM(self._trim_rotation)
        axis = ca.DM(self._axis)

        def desired(force_rows: Any, yaw: Any) -> list[Any]:
            eul = thrust_attitude(force_rows, yaw, max_tilt)
            rots = [rotation_matrix(eul[i, 0], eul[i, 1], eul[i, 2]) for i in range(eul.shape[0])]
            return rots if trim_rotation is None else [ca.mtimes(r, trim_rotation) for r in rots]

        def wrench_law(t: Any, y: Any, d_hat: Any, r: Any) -> Any:
            q = y[3:7]
            R = quaternion_to_rotation(q / ca.norm_2(q))
            w = y[10:13]
            if vectoring:
                pos, vel, acc, eul = (ca.reshape(r[9 * i:9 * i + 9], 3, 3).T for i in range(4))
                yaws = r[36:39]
                k = 1
            else:
                pos, vel, acc, eul, rates = (r[3 * i:3 * i + 3].T for i in range(5))
                k = 0
            feedback = -kx * (y[0:3] - pos[k, :].T) - kv * (y[7:10] - vel[k, :].T)
            f = required_force(af, acc[k, :] + feedback.T, vel[k, :], eul[k, :], d_hat[0:3])[0, :].T
            if not vectoring:
                att = eul[0:1, :] if math.isinf(limit) else relieved_attitude(eul[0:1, :], f.T, limit, max_tilt)
                R_d = rotation_matrix(att[0, 0], att[0, 1], att[0, 2])
                w_d, w_d_dot = rates.T, ca.DM.zeros(3)
                body_force = ca.mtimes(R.T, f)
            else:
                R_d = desired(f.T, yaws[1])[0]
                R_ff = desired(required_force(af, acc, vel, eul, d_hat[0:3]), yaws)
                w_minus = _rotation_log(ca.mtimes(R_ff[0].T, R_ff[1])) / h
                w_plus = _rotation_log(ca.mtimes(R_ff[1].T, R_ff[2])) / h
                w_d = 0.5 * (w_minus + w_plus)
                w_d_dot = (w_plus - w_minus) / h
                body_force = ca.dot(f, ca.mtimes(R, axis)) * axis
            e_R = 0.5 * _vee(ca.mtimes(R_d.T, R) - ca.mtimes(R.T, R_d))
            R_rel = ca.mtimes(R.T, R_d)
            e_w = w - ca.mtimes(R_rel, w_d)
            tau = (ca.mtimes(J, -kR * e_R - kw * e_w) + ca.cross(w, ca.mtimes(J, w))
                   - ca.mtimes(J, ca.cross(w, ca.mtimes(R_rel, w_d)) - ca.mtimes(R_rel, w_d_dot)) - d_hat[3:6])
            return ca.vertcat(body_force, tau)

        def reference(times: np.ndarray) -> np.ndarray:
            tk = np.asarray(times, dtype=float)
            m = tk.size
            if vectoring:
                ref = self.reference.sample((tk[:, None] + np.array([-h, 0.0, h])).reshape(-1))
                parts = [np.asarray(a, dtype=float).reshape(m, 9)
                         for a in (ref.position, ref.velocity, ref.acceleration, ref.euler)]
                yaws = np.unwrap(np.asarray(ref.euler, dtype=float)[:, 2].reshape(m, 3), axis=1)
                return np.hstack([*parts, yaws])
            ref = self.reference.sample(tk)
            return np.hstack([np.asarray(a, dtype=float).reshape(m, 3) for a in
                              (ref.position, ref.velocity, ref.acceleration, ref.euler, ref.body_rates)])

        def valid_state(y: Any) -> Any:
            return ca.logic_and(all_finite(y), ca.norm_2(y[3:7]) > 1e-9)

        name = "se3_" + ("vectoring" if vectoring else "full_pose")
        key = (self.airframe, h, self.mode, self.gains, self._inertia.tobytes(), self.lateral_limit,
               self._axis.tobytes())
        return build_law(self, name, key, wrench_law, 39 if vectoring else 15, reference, valid_state)


def _vee(m: Any) -> Any:
    """:func:`vee` of a CasADi (3, 3) matrix."""
    return 0.5 * ca.vertcat(m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1])


def _rotation_log(rotation: Any) -> Any:
    """:func:`rotation_log` of a CasADi (3, 3) rotation matrix."""
    cos_theta = ca.fmin(ca.fmax(0.5 * (ca.trace(rotation) - 1.0), -1.0), 1.0)
    theta = ca.acos(cos_theta)
    axis_sin = _vee(rotation)
    small = theta < 1e-8
    return ca.if_else(small, axis_sin, axis_sin * (ca.if_else(small, 1.0, theta) / ca.sin(ca.if_else(small, 1.0,
                                                                                                    theta))))
