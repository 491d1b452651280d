"""Geometric tracking controller on SE(3) (Lee, Leok & McClamroch, "Geometric tracking control of a quadrotor
UAV on SE(3)", IEEE CDC 2010) commanding a body wrench, followed by the control allocator: a nonlinear
baseline next to the LQR and the NMPC, for flat and for fully actuated (tilted-rotor) multirotors.

Frames and signs follow :mod:`mrctrl.conventions` (E: Z up, B: FLU, e3 = [0, 0, 1]); the paper's Z axis points
down, so its ``-m g e3`` becomes ``+m g e3`` here.

Force law (in E, every ``period``)
    ``e_x = x - x_ref``, ``e_v = v - v_ref``;
    ``f = m (a_ref - k_x e_x - k_v e_v + g e3) - F_hat + R_ref diag(body_drag) R_ref^T v_ref``,
    with ``F_hat`` the observer's external-force estimate (zero without an observer) and the last term the
    body-drag feed-forward on the reference velocity (as in :mod:`controllers.mpc.target`, which the LQR uses).
    Gains are per unit mass (``k_x`` [1/s^2], ``k_v`` [1/s], per E axis); the vertical component of ``f`` is
    floored at 10 % of the weight (never ask for free fall).

Attitude law (in B)
    ``e_R = 1/2 vee(R_d^T R - R^T R_d)``, ``e_w = w - R^T R_d w_d``,
    ``tau = J (-k_R e_R - k_w e_w) + w x J w - J (hat(w) R^T R_d w_d - R^T R_d w_d_dot) - tau_hat``.
    This is the paper's law with its gain matrices ``K_R = J k_R``, ``K_Omega = J k_w`` (so ``k_R`` [1/s^2] and
    ``k_w`` [1/s] set per-axis natural frequencies and carry over between airframes); ``tau_hat`` is the
    observer's external-torque estimate.

Which law, and the rule that decides (``mode="auto"``)
    * **full pose** when the airframe is fully actuated: the movement matrix E_B (scaled: forces / weight,
      torques / (weight x mean arm length)) has rank 6, its smallest singular value above 1e-6 of the largest
      (tilted hexarotors: the force rows then have rank 3 too). The desired attitude is the reference's
      (level at the reference yaw for every reference of :mod:`mrctrl.references`), ``w_d`` its body rates
      (``w_d_dot`` taken as 0: the references here have constant rates), and the body force is commanded
      directly: ``wrench = [R^T f, tau]``. The vehicle translates without tilting.
    * **thrust vectoring** otherwise (flat multirotors, tilted quadrotors: rank < 6): the classic law. The
      desired body Z axis is ``b3_d = f / |f|`` (its tilt limited to ``max_tilt``), the heading comes from
      the reference yaw, ``b1_c = [cos psi, sin psi, 0]``, ``b2_d = b3_d x b1_c / |.|``, ``b1_d = b2_d x b3_d``,
      ``R_d = [b1_d, b2_d, b3_d]``; the thrust is the projection of ``f`` on the actual body Z axis:
      ``wrench = [0, 0, f . R e3, tau]``. ``w_d`` and ``w_d_dot`` are the rate and acceleration of the
      feed-forward part of ``R_d`` (built from the reference alone, without the feedback terms, so no noise is
      differentiated), by central differences of the reference over +-``period``.
    ``mode="full_pose"`` or ``"thrust_vectoring"`` forces one of them (``full_pose`` needs rank 6).

Allocation: :func:`controllers.lqr.default_allocator` (the exact, loop-safe QP allocator) by default.
Safety: a non-finite measured state gives the hover trim with status ``"invalid_state"`` and
``fallback=True``; an allocator answer that is not a finite (n,) command gives the hover trim with status
``"allocation_failed"``. No NaN reaches a rotor and nothing raises inside the loop for bad measurements.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mrctrl.airframe import Airframe
from mrctrl.conventions import (
    GRAVITY,
    N_EULER_STATES,
    N_QUATERNION_STATES,
    Q_POS,
    Q_QUAT,
    Q_RATES,
    Q_VEL,
    euler_state_to_quaternion_state,
    quaternion_to_rotation,
    rotation_matrix,
)
from mrctrl.errors import InputError
from mrctrl.trim import hover_trim
from mrctrl.validation import axis_triple

from .lqr import Allocator, check_controller_arguments, default_allocator
from .mpc.observer import DisturbanceObserver, ObserverConfig, make_observer
from .mpc.target import MIN_THRUST_FRACTION

MODES: tuple[str, ...] = ("auto", "full_pose", "thrust_vectoring")
FULL_RANK_TOLERANCE = 1e-6  # smallest / largest singular value of the scaled E_B counted as full rank
_E3 = np.array([0.0, 0.0, 1.0])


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
        max_tilt: largest angle between the desired body Z axis and Z_E in thrust vectoring [rad],
            in (0, pi/2).
    The defaults match the LQR baseline's translational bandwidth (about 3 rad/s, damping 0.9) with an
    attitude loop about four times faster (12 rad/s, damping 1).
    """

    position: Any = (9.0, 9.0, 9.0)
    velocity: Any = (5.4, 5.4, 5.4)
    attitude: Any = (144.0, 144.0, 144.0)
    angular_rate: Any = (24.0, 24.0, 24.0)
    max_tilt: float = math.radians(45.0)

    def __post_init__(self) -> None:
        for name in ("position", "velocity", "attitude", "angular_rate"):
            object.__setattr__(self, name, axis_triple(f"GeometricGains.{name}", getattr(self, name)))
        tilt = self.max_tilt
        if isinstance(tilt, bool) or not isinstance(tilt, (int, float)) or not (0.0 < tilt < math.pi / 2):
            raise InputError(f"GeometricGains.max_tilt must be in (0, pi/2) rad, got {tilt!r}")
        object.__setattr__(self, "max_tilt", float(tilt))


# --------------------------------------------------------------------------------------------- output
@dataclass(frozen=True)
class GeometricOutput:
    """One controller step (a :class:`~mrctrl.protocols.ControlOutput`).

    Attributes
        omega_squared: (n,) rotor command [rad^2/s^2]; wrench_command: (6,) requested body wrench [N, N m];
        status: the allocator's status (e.g. ``"optimal"``), ``"invalid_state"`` or ``"allocation_failed"``;
        fallback: True when the hover trim was applied or the allocator fell back; solve_time: wall time of
        the step [s]; desired_rotation: (3, 3) R_d (B->E) this step aimed at; desired_rates: (3,) w_d [rad/s]
        in the desired body frame; force_command: (3,) the force f in E [N] (these three are None on an
        invalid state); allocation: the allocator's result.
    """

    omega_squared: np.ndarray
    wrench_command: np.ndarray
    status: str
    fallback: bool
    solve_time: float
    desired_rotation: np.ndarray | None = field(default=None, repr=False)
    desired_rates: np.ndarray | None = field(default=None, repr=False)
    force_command: np.ndarray | None = field(default=None, repr=False)
    allocation: Any = field(default=None, repr=False)


# --------------------------------------------------------------------------------------------- controller
def is_fully_actuated(airframe: Airframe) -> bool:
    """True when the scaled movement matrix has rank 6 (independent force and torque in every direction)."""
    E = airframe.movement_matrix()
    arm = float(np.mean([np.linalg.norm(r.position) for r in airframe.rotors])) or 1.0
    scale = np.concatenate([np.full(3, 1.0 / airframe.weight), np.full(3, 1.0 / (airframe.weight * arm))])
    sv = np.linalg.svd(scale[:, None] * E, compute_uv=False)
    return bool(sv.size == 6 and sv[-1] > FULL_RANK_TOLERANCE * sv[0])


class GeometricController:
    """Geometric SE(3) tracking + allocator, a :class:`~mrctrl.protocols.Controller` (see the module docstring).

    Parameters
        airframe: the vehicle.  reference: object with ``sample(t)`` (default: hold the origin, level).
        period: control period [s].  gains: :class:`GeometricGains`.
        allocator: wrench -> omega^2 (default :func:`controllers.lqr.default_allocator`).
        observer: :class:`~controllers.mpc.observer.DisturbanceObserver`, ObserverConfig, True or None.
        mode: ``"auto"`` (full pose when the airframe is fully actuated), ``"full_pose"`` or
            ``"thrust_vectoring"``.
    """

    def __init__(self, airframe: Airframe, reference: Any = None, period: float = 0.01,
                 gains: GeometricGains | None = None, allocator: Allocator | None = None,
                 observer: DisturbanceObserver | ObserverConfig | bool | None = None, mode: str = "auto") -> None:
        self.period, self.reference = check_controller_arguments(airframe, period, reference)
        self.airframe = airframe
        self.gains = GeometricGains() if gains is None else gains
        if not isinstance(self.gains, GeometricGains):
            raise InputError(f"gains must be a GeometricGains, got {type(self.gains).__name__}")
        if mode not in MODES:
            raise InputError(f"mode must be one of {MODES}, got {mode!r}")
        self.fully_actuated = is_fully_actuated(airframe)
        if mode == "full_pose" and not self.fully_actuated:
            raise InputError(f"mode 'full_pose' needs a fully actuated airframe (rank-6 E_B); {airframe.name!r} "
                             "is not")
        self.mode = ("full_pose" if self.fully_actuated else "thrust_vectoring") if mode == "auto" else mode
        self.allocator = default_allocator(airframe) if allocator is None else allocator
        if not callable(getattr(self.allocator, "allocate", None)):
            raise InputError(f"allocator must have an allocate(wrench) method, got {type(self.allocator).__name__}")
        self.observer = make_observer(airframe, self.period, observer)

        self.hover_command = hover_trim(airframe).omega_squared.copy()
        self._mass = airframe.mass
        self._inertia = airframe.inertia_matrix
        self._drag = np.asarray(airframe.body_drag, dtype=float)
        self._kx, self._kv = np.array(self.gains.position), np.array(self.gains.velocity)
        self._kR, self._kw = np.array(self.gains.attitude), np.array(self.gains.angular_rate)
        self._w_hover = np.array([0.0, 0.0, airframe.weight, 0.0, 0.0, 0.0])
        self._last_command: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the previous command and the observer state."""
        self._last_command = None
        if self.observer is not None:
            self.observer.reset()

    # ------------------------------------------------------------------------------------------ pieces
    def _force(self, position_error: np.ndarray, velocity_error: np.ndarray, acceleration: np.ndarray,
               feed_forward: np.ndarray) -> np.ndarray:
        """f in E [N]: m (a_ref - k_x e_x - k_v e_v + g e3) + feed_forward, vertical part floored."""
        f = self._mass * (acceleration - self._kx * position_error - self._kv * velocity_error + GRAVITY * _E3)
        f = f + feed_forward
        f[2] = max(f[2], MIN_THRUST_FRACTION * self._mass * GRAVITY)
        return f

    def _thrust_attitude(self, f: np.ndarray, yaw: float) -> np.ndarray:
        """R_d with body Z along f (tilt limited to max_tilt) at the heading ``yaw`` [rad] (Lee's construction)."""
        horizontal = math.hypot(f[0], f[1])
        limit = f[2] * math.tan(self.gains.max_tilt)
        if horizontal > limit:
            f = np.array([f[0] * limit / horizontal, f[1] * limit / horizontal, f[2]])
        b3 = f / np.linalg.norm(f)
        b1c = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        b2 = np.cross(b3, b1c)
        b2 /= np.linalg.norm(b2)  # |b3 x b1c| >= cos(max_tilt) > 0: b3 is never horizontal
        return np.column_stack([np.cross(b2, b3), b2, b3])

    def _feed_forward(self, sample: Any, index: int, d_force: np.ndarray) -> np.ndarray:
        """Drag feed-forward on the reference velocity minus the estimated external force (E) [N]."""
        R_ref = rotation_matrix(*sample.euler[index])
        return R_ref @ (self._drag * (R_ref.T @ sample.velocity[index])) - d_force

    # ------------------------------------------------------------------------------------------ step
    def step(self, t: float, state: Any) -> GeometricOutput:
        """Rotor command at time ``t`` [s] for the measured ``state`` (13 quaternion or 12 Euler)."""
        start = time.perf_counter()
        arr = np.asarray(state, dtype=float).ravel()
        if arr.shape not in ((N_QUATERNION_STATES,), (N_EULER_STATES,)):
            raise InputError(f"state must have 13 (quaternion) or 12 (Euler) elements, got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            u = self.hover_command
            self._last_command = u.copy()
            return GeometricOutput(u.copy(), self._w_hover.copy(), "invalid_state", True,
                                   time.perf_counter() - start)
        x = euler_state_to_quaternion_state(arr) if arr.size == N_EULER_STATES else arr
        quat = x[Q_QUAT]
        norm = float(np.linalg.norm(quat))
        if norm < 1e-9:
            u = self.hover_command
            self._last_command = u.copy()
            return GeometricOutput(u.copy(), self._w_hover.copy(), "invalid_state", True,
                                   time.perf_counter() - start)
        d_hat = np.zeros(6)
        if self.observer is not None:
            d_hat = self.observer.update(t, x, self._last_command)
        R = quaternion_to_rotation(quat / norm)
        w = x[Q_RATES]

        h = self.period
        times = np.array([t - h, t, t + h]) if self.mode == "thrust_vectoring" else np.array([float(t)])
        ref = self.reference.sample(times)
        k = 1 if self.mode == "thrust_vectoring" else 0
        e_x = x[Q_POS] - ref.position[k]
        e_v = x[Q_VEL] - ref.velocity[k]
        f = self._force(e_x, e_v, ref.acceleration[k], self._feed_forward(ref, k, d_hat[0:3]))

        if self.mode == "full_pose":
            R_d = rotation_matrix(*ref.euler[0])
            w_d = np.asarray(ref.body_rates[0], dtype=float)
            w_d_dot = np.zeros(3)  # every reference here has constant body rates
            body_force = R.T @ f
        else:
            yaws = np.unwrap(ref.euler[:, 2])
            R_d = self._thrust_attitude(f, float(yaws[1]))
            # w_d, w_d_dot: of the feed-forward desired attitude (reference only), by central differences
            zero = np.zeros(3)
            R_ff = [self._thrust_attitude(self._force(zero, zero, ref.acceleration[i],
                                                      self._feed_forward(ref, i, d_hat[0:3])), float(yaws[i]))
                    for i in range(3)]
            w_minus = rotation_log(R_ff[0].T @ R_ff[1]) / h
            w_plus = rotation_log(R_ff[1].T @ R_ff[2]) / h
            w_d = 0.5 * (w_minus + w_plus)
            w_d_dot = (w_plus - w_minus) / h
            body_force = np.array([0.0, 0.0, float(f @ R[:, 2])])

        e_R = attitude_error(R, R_d)
        R_rel = R.T @ R_d
        e_w = w - R_rel @ w_d
        J = self._inertia
        tau = (J @ (-self._kR * e_R - self._kw * e_w) + np.cross(w, J @ w)
               - J @ (np.cross(w, R_rel @ w_d) - R_rel @ w_d_dot) - d_hat[3:6])
        wrench = np.concatenate([body_force, tau])

        out = self.allocator.allocate(wrench)
        u = np.asarray(getattr(out, "omega_squared", out), dtype=float).ravel()
        status_obj = getattr(out, "status", "ok")
        status = getattr(status_obj, "value", status_obj)
        fallback = bool(getattr(out, "fallback", False))
        allocation = out
        if u.shape != self.hover_command.shape or not np.all(np.isfinite(u)):
            u, status, fallback, allocation = self.hover_command.copy(), "allocation_failed", True, None
        self._last_command = u.copy()
        return GeometricOutput(u, wrench, str(status), fallback, time.perf_counter() - start, R_d, w_d, f,
                               allocation)
