"""LQR baseline: a continuous-time LQR on the hover linearisation (``control.lqr``) commanding a body wrench,
followed by a control allocator that maps the wrench to rotor commands within the rotor limits.

Design
    ``A, B_u = build_model(af).linearization(x_trim, u_trim, 0, 0)`` (exact Jacobians of the 12-state Euler
    dynamics at the core's trim, :attr:`mrctrl.capability.Capability.flight_trim`: level hover, or after a
    rotor loss that leaves no level hover the least-tilted one the analysis computes). The inputs enter the
    dynamics only through the wrench ``E_B u`` (the gyroscopic term vanishes at zero body rate), so the
    wrench-input matrix is ``B_w = B_u E_B^+`` with the core's pseudo-inverse
    (:attr:`mrctrl.capability.Capability.pseudo_inverse`). Unless the core's verdict says the airframe is fully
    actuated, the law commands only the thrust along the trim's force axis ``n`` (+Z_B when level) and the
    three torques, ``w = M v`` with ``M = [[n, 0], [0, I3]]`` (6 x 4): the LQR then vectors the thrust (tilts
    to translate) instead of asking for lateral force the rotors cannot give within their limits (a flat
    multirotor has none at all, the paper's radially tilted one has 0.6 % of its weight).
    ``K = M control.lqr(A, B_w M, Q, M^T R M)`` with Q, R diagonal (:class:`LQRWeights`); when level this is
    the LQR on ``B_w`` with its lateral-force columns zeroed.

Control law (every ``period``)
    ``w = w_target - K e`` with ``e = x - x_target`` (Euler 12-state, yaw wrapped; position and velocity
    errors expressed in the reference-yaw frame, in which the linearisation holds). ``x_target`` and
    ``w_target`` are the disturbance-consistent target of :mod:`controllers.targets` (the same the NMPC
    uses): the reference and the wrench that holds it given the reference acceleration, the drag and the
    observer's estimate (a thrust-vectoring target leans along the required force; a full-pose target keeps
    the reference attitude up to ``lateral_force_share`` of the airframe's lateral force and tilts for the
    rest; at rest without disturbance, level hover). Then ``u = allocator(w)``.

Allocator
    :class:`controllers.allocation.QPAllocator` (bounded least squares, loop-safe) by default;
    :class:`controllers.allocation.PseudoInverseAllocator` (pseudo-inverse and clipping) or any object with
    ``allocate(wrench) -> ndarray | result-with-omega_squared`` can be passed. Each step returns a
    :class:`~controllers.common.ControlOutput` (statuses in :mod:`controllers.common`).

Compiled form
    :meth:`LQRController.compiled_law`: the same step (observer, target, law, allocation with its checks) as
    one CasADi Function (:mod:`controllers.compiled_loop`), which :func:`mrctrl.simulation.simulate` runs with
    the plant in compiled blocks of control periods (with the default QP allocator).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import control
import numpy as np

from mrctrl.airframe import Airframe
from mrctrl.capability import capability
from mrctrl.closed_loop import CompiledLaw
from mrctrl.conventions import (
    N_EULER_STATES,
    N_QUATERNION_STATES,
    body_rates_from_euler_rates,
    quaternion_state_to_euler_state,
)
from mrctrl.errors import InputError
from mrctrl.model import build_model
from mrctrl.references import reference_states
from mrctrl.validation import axis_triple

from .common import (
    Allocator,
    ControlOutput,
    ControlStatus,
    allocate_wrench,
    check_controller_arguments,
    default_allocator,
)
from .compiled_loop import all_finite, build_law, yaw_wrap
from .latency import LatencyConfig, LatencyPredictor, make_predictor, recorded_step
from .observer import DisturbanceObserver, ObserverConfig, make_observer
from .targets import TRANSITION_TIME, TargetGenerator


@dataclass(frozen=True)
class LQRWeights:
    """Diagonal LQR weights, in units that carry over between airframes (Bryson's rule: each weight is one over
    the square of the acceptable value).

    State weights on squared errors: position [1/m^2], attitude [1/rad^2], velocity [s^2/m^2], rates
    [s^2/rad^2]. Input weights on what the wrench does to the vehicle: ``force`` on the force per weight
    (F / (m g))^2 per axis, ``torque`` on the angular acceleration it gives, (J^-1 tau)^2 [s^4/rad^2] per body
    axis, so that the closed-loop attitude dynamics are the same on a 30 g quadrotor and an 8 kg octorotor
    (a weight on torque in N m would make a small vehicle's torque free: its gains grow with (J_0 / J)^2).
    The default torque weights (acceptable angular accelerations of 26 rad/s^2 in roll and pitch, 13 rad/s^2 in
    yaw) put the roll and pitch poles of the closed loop at 14 and 22 rad/s on the flat vehicles of the zoo; the
    motor lag, which the LQR does not model, bounds them (at half these weights the 30 g quadrotor's 72 ms
    motors destabilised it). The earlier 0.05 / 0.2 (40 / (N m)^2 on the paper's hexarotor) put them at
    8.7 rad/s, which let the torque of a dispersed centre of gravity and thrust (about 2.6 % of the authority
    on every vehicle of the zoo, 16 rad/s^2 on the 30 g quadrotor) tilt the small vehicle by 42-61 deg in a
    hover on the realistic plant (bench/README.md, "Real-vehicle control").
    """

    position: Any = (40.0, 40.0, 60.0)
    attitude: Any = (20.0, 20.0, 10.0)
    velocity: Any = (6.0, 6.0, 6.0)
    rates: Any = (1.0, 1.0, 1.0)
    force: Any = (40.0, 40.0, 40.0)
    torque: Any = (0.0015, 0.0015, 0.006)

    def __post_init__(self) -> None:
        for name in ("position", "attitude", "velocity", "rates", "force", "torque"):
            object.__setattr__(self, name, axis_triple(f"LQRWeights.{name}", getattr(self, name)))

    def state_matrix(self) -> np.ndarray:
        """Q (12, 12), diagonal."""
        return np.diag(np.array(self.position + self.attitude + self.velocity + self.rates))

    def input_matrix(self, airframe: Airframe) -> np.ndarray:
        """R (6, 6) on the physical wrench [N, N m] of ``airframe``: ``diag(force) / (m g)^2`` on the force and
        ``J^-T diag(torque) J^-1`` on the torque."""
        if not isinstance(airframe, Airframe):
            raise InputError(f"input_matrix needs the Airframe (its weight and inertia), got {airframe!r}")
        J_inv = np.linalg.inv(airframe.inertia_matrix)
        R = np.zeros((6, 6))
        R[0:3, 0:3] = np.diag(np.array(self.force) / airframe.weight**2)
        R[3:6, 3:6] = J_inv.T @ np.diag(self.torque) @ J_inv
        return 0.5 * (R + R.T)


class LQRController:
    """LQR at hover + allocator, a :class:`~mrctrl.protocols.Controller` (see the module docstring).

    Parameters
        airframe: the vehicle.  reference: object with ``sample(t)`` (default: hold the origin).
        period: control period [s].  weights: :class:`LQRWeights`.
        allocator: wrench -> omega^2 (default :func:`controllers.common.default_allocator`).
        observer: :class:`~controllers.observer.DisturbanceObserver`, ObserverConfig, True (default: the
            default observer, as in ``mrctrl track``) or None/False (none).
        authority_threshold: the actuation verdict's threshold (:func:`mrctrl.capability.capability`).
        lateral_force_share: full pose only: the share of the airframe's lateral force at zero moment
            (:attr:`mrctrl.capability.Capability.lateral_force`) the target asks at the reference attitude
            before it tilts toward the demand (:func:`controllers.targets.relieved_attitude`), > 0;
            ``math.inf`` never tilts.
        latency: a :class:`~controllers.latency.LatencyConfig` (or a ready predictor): the law acts on the
            measured state predicted over the sensor latency and the computation delay
            (:mod:`controllers.latency`); None: on the measurement as it is.
        motor_model: the rotors lag as the airframe says (tracking runs:
            :func:`controllers.mpc.config.motor_model_default`): the default observer becomes
            :func:`controllers.observer.fast_torque_observer`'s where the vehicle's authority asks for a torque
            estimate faster than an unmodelled lag allows (the 30 g quadrotor), as for SE(3) and the NMPC.

    ``full_pose`` tells which law the verdict chose (module docstring).
    """

    def __init__(self, airframe: Airframe, reference: Any = None, period: float = 0.01,
                 weights: LQRWeights | None = None, allocator: Allocator | None = None,
                 observer: DisturbanceObserver | ObserverConfig | bool | None = True,
                 authority_threshold: float | None = None, lateral_force_share: float = 0.8,
                 latency: LatencyConfig | LatencyPredictor | None = None, motor_model: bool = False) -> None:
        self.period, self.reference = check_controller_arguments(airframe, period, reference)
        share = lateral_force_share
        if isinstance(share, bool) or not isinstance(share, (int, float)) or not share > 0:
            raise InputError(f"lateral_force_share must be a number > 0 (math.inf: never tilt), got {share!r}")
        self.airframe = airframe
        self.weights = LQRWeights() if weights is None else weights
        if not isinstance(self.weights, LQRWeights):
            raise InputError(f"weights must be an LQRWeights, got {type(self.weights).__name__}")
        self.allocator = default_allocator(airframe) if allocator is None else allocator
        self.observer = make_observer(airframe, self.period, observer, motor_model)
        self.predictor = make_predictor(airframe, self.period, latency)
        cap = capability(airframe, authority_threshold)
        self.full_pose = cap.full_pose

        model = build_model(airframe)
        trim = cap.flight_trim  # level, or the least-tilted hover after a rotor loss (raises when none)
        self.trim = trim
        self.hover_command = trim.omega_squared.copy()
        x_trim = np.zeros(N_EULER_STATES)
        x_trim[3:6] = trim.euler
        A, B_u = (np.array(m) for m in model.linearization(x_trim, trim.omega_squared, np.zeros(3), np.zeros(6)))
        B_w = B_u @ cap.pseudo_inverse
        # the wrench directions the law commands: all six (full pose), or thrust along the trim's force axis
        # and the three torques (vectoring: tilt to translate)
        self.wrench_basis = np.eye(6) if self.full_pose else np.block(
            [[trim.thrust_axis[:, None], np.zeros((3, 3))], [np.zeros((3, 1)), np.eye(3)]])
        B_v = B_w @ self.wrench_basis
        B_v[np.abs(B_v) < 1e-12 * max(1.0, np.abs(B_v).max())] = 0.0
        R_v = self.wrench_basis.T @ self.weights.input_matrix(airframe) @ self.wrench_basis
        K_v, S, _ = control.lqr(A, B_v, self.weights.state_matrix(), R_v)
        self.A, self.B = A, B_w @ self.wrench_basis @ self.wrench_basis.T
        self.K = self.wrench_basis @ np.asarray(K_v)
        self.cost_to_go = np.asarray(S)
        self._w_hover = trim.wrench_required.copy()
        limit = float(share) * cap.lateral_force if self.full_pose else math.inf
        self._target = TargetGenerator(airframe, self.period, authority_threshold=authority_threshold,
                                       lateral_limit=limit if limit > 0 else math.inf)
        self._last_command: np.ndarray | None = None
        self.transition_time = TRANSITION_TIME
        """How long the trim attitude takes to blend in after a rotor loss [s] (:meth:`start_transition`)."""

    def start_transition(self, t: float, duration: float | None = None) -> None:
        """Blend the trim attitude in from level from time ``t`` [s] over ``duration`` [s] (default
        :attr:`transition_time`): a controller taking over after a rotor loss (:mod:`controllers.targets`)."""
        self._target.start_transition(t, self.transition_time if duration is None else duration)

    def reset(self) -> None:
        """Forget the previous command, the observer state and the predictor's command history."""
        self._last_command = None
        if self.observer is not None:
            self.observer.reset()
        if self.predictor is not None:
            self.predictor.reset()

    def step(self, t: float, state: Any) -> ControlOutput:
        """Rotor command at time ``t`` [s] for the measured ``state`` (13 quaternion or 12 Euler)."""
        return recorded_step(self._step, self.predictor, t, state)

    def _step(self, t: float, state: Any) -> ControlOutput:
        start = time.perf_counter()
        arr = np.asarray(state, dtype=float).ravel()
        if arr.shape not in ((N_QUATERNION_STATES,), (N_EULER_STATES,)):
            raise InputError(f"state must have 13 (quaternion) or 12 (Euler) elements, got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            u = self.hover_command.copy()
            self._last_command = u.copy()
            return ControlOutput(u, self._w_hover.copy(), ControlStatus.INVALID_STATE, time.perf_counter() - start,
                                 "hover trim", "the measured state is not finite; applied the hover trim")
        d_hat = np.zeros(6)
        if self.observer is not None:
            d_hat = self.observer.update(t, arr, self._last_command)
        if self.predictor is not None:
            arr = self.predictor.predict(t, arr, d_hat)
        x = quaternion_state_to_euler_state(arr) if arr.size == N_QUATERNION_STATES else arr.copy()
        refs, acc = reference_states(self.reference, np.array([float(t)]))
        target, w_target = self._target.wrench_targets(refs, acc, d_hat, float(t))
        r = target[0]
        x[5] += 2 * math.pi * round((r[5] - x[5]) / (2 * math.pi))
        e = x - r
        cy, sy = math.cos(r[5]), math.sin(r[5])
        Rz_t = np.array([[cy, sy, 0.0], [-sy, cy, 0.0], [0.0, 0.0, 1.0]])
        e[0:3] = Rz_t @ e[0:3]
        e[6:9] = Rz_t @ e[6:9]
        wrench = w_target[0] - self.K @ e
        u, status, solver, message, allocation = allocate_wrench(self.allocator, wrench, self.hover_command)
        self._last_command = u.copy()
        return ControlOutput(u, wrench, status, time.perf_counter() - start, solver, message, allocation)

    # ------------------------------------------------------------------------------------------ compiled form
    def compiled_law(self) -> CompiledLaw:
        """This controller's step as one CasADi Function (:mod:`controllers.compiled_loop`), from its present
        state, for :func:`mrctrl.simulation.simulate`'s compiled closed loop; raises
        :class:`mrctrl.closed_loop.NotCompilable` when the allocator or the observer has no compiled form.

        Reference rows (15): the Euler reference state (12) and the acceleration in E (3) of each control
        instant (:func:`mrctrl.references.reference_states` of one time, as the step samples it)."""
        K = ca.DM(self.K)
        target = self._target

        def wrench_law(t: Any, y: Any, d_hat: Any, r: Any) -> Any:
            x = quaternion_state_to_euler_state(y)
            states, w_target = target.wrench_targets(r[0:12].T, r[12:15].T, d_hat)
            ref = states[0, :].T
            x = ca.vertcat(x[0:5], yaw_wrap(x[5], ref[5]), x[6:12])
            e = x - ref
            cy, sy = ca.cos(ref[5]), ca.sin(ref[5])
            Rz_t = ca.vertcat(ca.horzcat(cy, sy, 0.0), ca.horzcat(-sy, cy, 0.0), ca.horzcat(0.0, 0.0, 1.0))
            e = ca.vertcat(ca.mtimes(Rz_t, e[0:3]), e[3:6], ca.mtimes(Rz_t, e[6:9]), e[9:12])
            return w_target[0, :].T - ca.mtimes(K, e)

        def reference(times: np.ndarray) -> np.ndarray:
            sample = self.reference.sample(np.asarray(times, dtype=float))
            eul = np.asarray(sample.euler, dtype=float).reshape(-1, 3)
            rates = body_rates_from_euler_rates(eul, np.asarray(sample.euler_rate, dtype=float).reshape(-1, 3))
            return np.hstack([np.asarray(sample.position, dtype=float).reshape(-1, 3), eul,
                              np.asarray(sample.velocity, dtype=float).reshape(-1, 3), rates,
                              np.asarray(sample.acceleration, dtype=float).reshape(-1, 3)])

        name = "lqr_" + ("full_pose" if self.full_pose else "vectoring")
        key = (self.airframe, self.period, self.K.tobytes(), self.full_pose, target.full_pose, target._max_tilt,
               target._dt, target.lateral_limit)
        return build_law(self, name, key, wrench_law, 15, reference, all_finite)
