"""Nonlinear MPC for multirotor trajectory tracking (:class:`NMPC`).

Problem: see :mod:`controllers.mpc.ocp` (multiple shooting on the model's ``rk4_step``, Euler 12-state
prediction, omega^2 inputs within ``airframe.rotor_limits()``, quadratic full-pose tracking cost around hover
with a terminal cost, a 6-vector disturbance parameter). Solvers: :mod:`controllers.mpc.solvers`.

Each step
    1. checks the measurement (13-state quaternion, or 12-state Euler) and the reference samples;
    2. updates the disturbance observer, if one is attached (:meth:`NMPC.step` only);
    3. warm-starts from the previous usable plan shifted to the current time (interpolated when the
       control period is not a multiple of ``dt``), or from hover;
    4. solves, maps the solver status (:mod:`controllers.mpc.results`), and on failure runs the fallback
       chain: for the real-time iterations the recovery stages of ``MPCConfig.recovery`` (the RTI re-seeded
       at the targets with a few SQP iterations, optionally one time-limited IPOPT solve), then the previous
       usable plan's input for the current time, else the hover trim.

The command is always finite and within the rotor limits; with ``raise_on_failure=True`` a failed step
raises :class:`~mrctrl.errors.SolverError` instead.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from mrctrl.airframe import Airframe
from mrctrl.capability import capability
from mrctrl.conventions import N_EULER_STATES, N_QUATERNION_STATES, quaternion_state_to_euler_state
from mrctrl.errors import InputError, SolverError
from mrctrl.references import Hover

from ..latency import LatencyConfig, LatencyPredictor, make_predictor
from ..observer import DisturbanceObserver, ObserverConfig, make_observer
from ..targets import TargetGenerator
from .backend import BackendSolution, SolveInputs
from .config import MPCConfig, MPCWeights
from .nlp import NLPBackend
from .ocp import TrackingOCP, motor_step
from .results import FallbackSource, MPCResult, MPCStatus
from .solvers import make_backend


@dataclass
class _Plan:
    t0: float
    X: np.ndarray  # (N+1, 12)
    U: np.ndarray  # (N, n) normalised


_RTI_BACKENDS = ("fast", "rti-dense")  # the backends that run the recovery stages of MPCConfig.recovery


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return tuple(a) == tuple(b)
    return bool(a == b)


_CONFIG_DEFAULTS = dict(control_period=None, max_tilt_deg=None, idle_speed_fraction=0.1, max_iterations=None,
                        tolerance=1e-6, max_solve_time=None, compile=True, raise_on_failure=False,
                        authority_threshold=None, lateral_force_share=0.8, recovery=("reseed",),
                        recovery_iterations=3, recovery_time=None, motor_model=False,
                        rotor_aerodynamics=False)


class NMPC:
    """Nonlinear model predictive controller; a :class:`~mrctrl.protocols.Controller`.

    Parameters
        airframe: the vehicle (its ``build_model`` Functions are reused).
        horizon: shooting intervals N.  dt: interval [s].  substeps: RK4 steps per interval.
        weights: :class:`MPCWeights` (default weights when None).
        reference: object with ``sample(t) -> ReferenceSample`` (``mrctrl.references``); default: hold the
            origin, level.
        solver: ``"fast"`` (compiled structured real-time iteration), ``"rti-dense"``, ``"ipopt"``, ``"sqp"``,
            ``"fatrop"`` (:mod:`controllers.mpc.solvers`).
        rate_limit: |d(omega^2)/dt| bound [rad^2/s^3] or None.
        observer: a :class:`DisturbanceObserver`, an :class:`ObserverConfig`, True (default: the default
            observer, as in ``mrctrl track``; with ``motor_model``, :func:`controllers.observer.fast_torque_observer`)
            or None/False (none); its estimate feeds the disturbance parameter in :meth:`step`.
        control_period, max_tilt_deg, idle_speed_fraction, max_iterations, tolerance, max_solve_time,
        compile, raise_on_failure, authority_threshold, recovery, recovery_iterations, recovery_time,
        motor_model, rotor_aerodynamics: see :class:`MPCConfig`.
        wind: air velocity [m/s] in E assumed by the prediction (default 0: the observer absorbs it).
        latency: a :class:`~controllers.latency.LatencyConfig` (or a ready predictor): :meth:`step` solves from
            the measured state predicted over the sensor latency and the computation delay through the commands
            already sent (:mod:`controllers.latency`); None: from the measurement as it is.
        config: a complete :class:`MPCConfig` instead of the individual settings above.
        shared_step: an NMPC of the same vehicle, with other rotors failed or none, whose compiled step this one
            runs with its own configuration (what :meth:`for_failed_rotors` passes; ValueError when that step
            cannot serve this airframe or configuration).

    After a rotor loss, :meth:`for_failed_rotors` gives the controller of the damaged vehicle, which runs this
    one's compiled step with its own configuration (no build at the failure).
    """

    def __init__(
        self,
        airframe: Airframe,
        horizon: int = 20,
        dt: float = 0.05,
        weights: MPCWeights | None = None,
        reference: Any = None,
        substeps: int = 1,
        solver: str = "fast",
        rate_limit: float | None = None,
        observer: DisturbanceObserver | ObserverConfig | bool | None = True,
        *,
        control_period: float | None = None,
        max_tilt_deg: float | None = None,
        idle_speed_fraction: float = 0.1,
        max_iterations: int | None = None,
        tolerance: float = 1e-6,
        max_solve_time: float | None = None,
        compile: bool = True,
        raise_on_failure: bool = False,
        authority_threshold: float | None = None,
        lateral_force_share: float | None = 0.8,
        recovery: Any = ("reseed",),
        recovery_iterations: int = 3,
        recovery_time: float | None = None,
        motor_model: bool = False,
        rotor_aerodynamics: bool = False,
        wind: Any = None,
        latency: LatencyConfig | LatencyPredictor | None = None,
        config: MPCConfig | None = None,
        shared_step: NMPC | None = None,
    ) -> None:
        if not isinstance(airframe, Airframe):
            raise InputError(f"airframe must be an Airframe, got {type(airframe).__name__}")
        if config is None:
            config = MPCConfig(
                horizon=horizon, dt=dt, substeps=substeps, weights=weights if weights is not None else MPCWeights(),
                solver=solver, control_period=control_period, rate_limit=rate_limit, max_tilt_deg=max_tilt_deg,
                idle_speed_fraction=idle_speed_fraction, max_iterations=max_iterations, tolerance=tolerance,
                max_solve_time=max_solve_time, compile=compile, raise_on_failure=raise_on_failure,
                authority_threshold=authority_threshold, lateral_force_share=lateral_force_share, recovery=recovery,
                recovery_iterations=recovery_iterations, recovery_time=recovery_time, motor_model=motor_model,
                rotor_aerodynamics=rotor_aerodynamics)
        else:
            given = dict(horizon=horizon, dt=dt, weights=weights, substeps=substeps, solver=solver,
                         rate_limit=rate_limit, control_period=control_period, max_tilt_deg=max_tilt_deg,
                         idle_speed_fraction=idle_speed_fraction, max_iterations=max_iterations,
                         tolerance=tolerance, max_solve_time=max_solve_time, compile=compile,
                         raise_on_failure=raise_on_failure, authority_threshold=authority_threshold,
                         lateral_force_share=lateral_force_share, recovery=recovery,
                         recovery_iterations=recovery_iterations, recovery_time=recovery_time,
                         motor_model=motor_model, rotor_aerodynamics=rotor_aerodynamics)
            defaults = dict(_CONFIG_DEFAULTS, horizon=20, dt=0.05, weights=None, substeps=1, solver="fast",
                            rate_limit=None)
            clash = sorted(k for k, v in given.items() if not _same(v, defaults[k]))
            if clash:
                raise InputError(f"NMPC: pass either config= or individual settings, not both (got {clash})")
            if not isinstance(config, MPCConfig):
                raise InputError(f"NMPC config must be an MPCConfig, got {type(config).__name__}")
        self.airframe = airframe
        self.config = config
        self.ocp = TrackingOCP(airframe, config)
        b = self.ocp.bounds
        cap = capability(airframe, config.authority_threshold)
        share = config.lateral_force_share
        limit = share * cap.lateral_force if share is not None and cap.full_pose and cap.lateral_force > 0 else None
        self._target = TargetGenerator(airframe, config.dt, u_lower=b.u_lower, u_upper=b.u_upper,
                                       u_scale=self.ocp.u_scale, authority_threshold=config.authority_threshold,
                                       **({} if b.max_tilt is None else {"max_tilt": b.max_tilt}),
                                       **({} if limit is None else {"lateral_limit": limit}))
        self._backend: Any = None
        self.reference = reference
        self._backend = make_backend(self.ocp, self._target, self._reference,
                                     None if shared_step is None else shared_step._backend)
        self._robust: NLPBackend | None = None  # the "ipopt" recovery stage of a real-time iteration
        if "ipopt" in config.recovery and self._backend.name in _RTI_BACKENDS:
            budget = config.period if config.recovery_time is None else config.recovery_time
            robust_cfg = config.replace(solver="ipopt", max_solve_time=budget, max_iterations=None)
            self._robust = NLPBackend(TrackingOCP(airframe, robust_cfg), "ipopt")
        wind_arr = np.zeros(3) if wind is None else np.asarray(wind, dtype=float).reshape(-1)
        if wind_arr.shape != (3,) or not np.all(np.isfinite(wind_arr)):
            raise InputError(f"wind must be 3 finite numbers [m/s], got {wind!r}")
        self.wind = wind_arr
        self.observer = make_observer(self.airframe, self.period, observer, config.motor_model,
                                      config.rotor_aerodynamics)
        self.predictor = make_predictor(self.airframe, self.period, latency)
        # what the controller of the damaged vehicle is built with (for_failed_rotors): settings, not instances
        self._observer_setting = observer.config if isinstance(observer, DisturbanceObserver) else observer
        self._latency_setting = latency.config if isinstance(latency, LatencyPredictor) else latency
        self._motor: tuple[float, np.ndarray, np.ndarray] | None = None  # (t, z(t), command from t), normalised
        self._z = self.ocp.u_hover_n[:self.ocp.n_motor].copy()  # this step's motor-state estimate
        self._lower, self._upper = airframe.rotor_limits()
        self._plan: _Plan | None = None
        self._last_command: np.ndarray | None = None
        self.last_result: MPCResult | None = None

    def for_failed_rotors(self, failed: Any) -> NMPC:
        """The NMPC of this airframe with the rotors ``failed`` (0-based indices, in addition to those already
        failed), with the same settings, reference, wind, observer and latency settings. With the ``"fast"``
        solver it runs this controller's compiled step, passing its own configuration (failed rotors, bounds,
        terminal weight, trim targets: :class:`~controllers.mpc.step.StepConfiguration`): nothing is generated
        or compiled, so the controllers for every single loss cost about a tenth of a second each, and switching
        to one at a failure is a new vector. Raises :class:`~mrctrl.errors.InputError` when the damaged vehicle
        cannot hover (as the constructor does)."""
        damaged = self.airframe.with_failed_rotors(list(failed))
        return NMPC(damaged, config=self.config, reference=self._reference, observer=self._observer_setting,
                    wind=self.wind, latency=self._latency_setting, shared_step=self)

    # ------------------------------------------------------------------ configuration
    @property
    def period(self) -> float:
        """Controller period [s] (Controller protocol)."""
        return self.config.period

    @property
    def solver(self) -> str:
        """Name of the solver backend in use (``"fast"``, ``"rti-dense"``, ``"ipopt"``, ``"sqp"``, ``"fatrop"``)."""
        return self._backend.name

    @property
    def reference(self) -> Any:
        """The reference (an object with ``sample(t)``); assignable between steps."""
        return self._reference

    @reference.setter
    def reference(self, reference: Any) -> None:
        if reference is None:
            reference = Hover()
        if not callable(getattr(reference, "sample", None)):
            raise InputError(f"reference must have a sample(t) method, got {type(reference).__name__}")
        self._reference = reference
        if getattr(self._backend, "whole_step", False):
            self._backend.set_reference(reference)  # a built-in one is compiled into the step

    @property
    def notes(self) -> tuple[str, ...]:
        """What this controller could not do as configured and did instead (e.g. a terminal weight that is not
        the DARE solution because the hover linearisation is not stabilisable); a tracking run appends them to
        its outcome reason."""
        return (self.ocp.terminal_note,) if self.ocp.terminal_note else ()

    @property
    def hover_command(self) -> np.ndarray:
        """Hover trim omega^2 (n,) [rad^2/s^2] (the last-resort fallback)."""
        return self.ocp.u_hover.copy()

    def reset(self) -> None:
        """Forget the warm start, the previous command and the observer state."""
        self._plan = None
        self._last_command = None
        self._motor = None
        self.last_result = None
        self._backend.reset()
        if self._robust is not None:
            self._robust.reset()
        if self.observer is not None:
            self.observer.reset()
        if self.predictor is not None:
            self.predictor.reset()

    def target_trajectory(self, t: float, disturbance: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """The targets the cost tracks at time ``t`` [s]: Euler states (N+1, 12) and inputs omega^2 (N, n)
        [rad^2/s^2], for ``disturbance`` (6,) or the observer's current estimate (see :mod:`controllers.targets`)."""
        refs, acc = self.ocp.reference_trajectory(self._reference, float(t))
        states, u_n = self._target(refs, acc, self._disturbance(disturbance))
        return states, u_n * self.ocp.u_scale

    # ------------------------------------------------------------------ prediction
    def predict(self, state: Any, omega_squared: Any, disturbance: Any = None, wind: Any = None) -> np.ndarray:
        """The prediction model: Euler states (N+1, 12) from ``state`` (12 or 13) under inputs (N, n) omega^2
        (with a motor model, from the rotor speeds of :meth:`motor_estimate` at the last step)."""
        x0 = self._model_state(np.asarray(state, dtype=float).ravel())
        U = np.atleast_2d(np.asarray(omega_squared, dtype=float)) / self.ocp.u_scale
        if U.shape[1] != self.ocp.nu:
            raise InputError(f"omega_squared must have {self.ocp.nu} columns, got shape {U.shape}")
        return self.ocp.rollout(x0, U, self.wind if wind is None else wind, disturbance)[:, :N_EULER_STATES]

    def motor_estimate(self, t: float) -> np.ndarray:
        """With ``MPCConfig.motor_model``: the rotors' normalised squared speeds ``omega^2 / omega_max^2`` (n,) at
        ``t`` [s], from the commands this controller sent through the model's lag (the hover trim before the
        first); an empty array without a motor model."""
        ocp = self.ocp
        if not ocp.n_motor or self._motor is None:
            return ocp.u_hover_n[:ocp.n_motor].copy()
        t0, z0, command = self._motor
        return motor_step(z0, command, max(float(t) - t0, 0.0), ocp.motor_time_constant)

    # ------------------------------------------------------------------ Controller protocol
    def step(self, t: float, state: Any) -> MPCResult:
        """Observer update (when attached), the latency prediction (when configured) and one MPC solve at time
        ``t`` [s] from the measured ``state``."""
        start, cpu = time.perf_counter(), time.thread_time()
        disturbance = None
        if self.observer is not None:
            disturbance = self.observer.update(t, state, self._last_command)
        if self.predictor is None:
            return self._solve(float(t), state, disturbance, start)
        predicted = self.predictor.predict(t, state, self._disturbance(disturbance))
        result = self._solve(float(t), predicted, disturbance, start)
        self.predictor.record(t, result.omega_squared, time.thread_time() - cpu)
        return result

    def solve(self, t: float, state: Any, disturbance: Any = None) -> MPCResult:
        """One MPC solve at time ``t`` [s] from ``state`` (13 quaternion or 12 Euler).

        ``disturbance`` (6,) [N (E), N m (B)] overrides the observer's current estimate.
        """
        return self._solve(float(t), state, disturbance, time.perf_counter())

    # ------------------------------------------------------------------ internals
    def _model_state(self, arr: np.ndarray) -> np.ndarray:
        """The model state (nx,) of a measurement: its Euler states and, with a motor model, this step's motor
        estimate."""
        if arr.shape == (N_QUATERNION_STATES,):
            x = quaternion_state_to_euler_state(arr)
        elif arr.shape == (N_EULER_STATES,):
            x = arr.copy()
        else:
            raise InputError(f"state must have 13 (quaternion) or 12 (Euler) elements, got shape {arr.shape}")
        return np.concatenate([x, self._z]) if self.ocp.n_motor else x

    def _disturbance(self, disturbance: Any) -> np.ndarray:
        if disturbance is None:
            if self.observer is not None:
                return self.observer.estimate
            return np.zeros(6)
        d = np.asarray(disturbance, dtype=float).reshape(-1)
        if d.shape != (6,):
            raise InputError(f"disturbance must be 6 numbers [Fx, Fy, Fz (E) N, tx, ty, tz (B) N m], got {d.shape}")
        return d

    def _solve(self, t: float, state: Any, disturbance: Any, start: float) -> MPCResult:
        ocp = self.ocp
        arr = np.asarray(state, dtype=float).ravel()
        if arr.shape not in ((N_QUATERNION_STATES,), (N_EULER_STATES,)):
            raise InputError(f"state must have 13 (quaternion) or 12 (Euler) elements, got shape {arr.shape}")
        d = self._disturbance(disturbance)
        self._z = self.motor_estimate(t)
        if not np.all(np.isfinite(arr)) or (arr.size == 13 and np.linalg.norm(arr[3:7]) < 1e-6):
            return self._fail(t, start, None, MPCStatus.INVALID_STATE, "invalid state",
                              "measured state is not finite (or has a zero quaternion)", d)
        if self._backend.whole_step:
            return self._solve_compiled(t, arr, d, start)
        x0 = self._model_state(arr)
        try:
            refs, acc = ocp.reference_trajectory(self._reference, t)
        except Exception as exc:  # a user reference object failing must not stop the loop
            return self._fail(t, start, x0, MPCStatus.INVALID_REFERENCE, "reference error",
                              f"reference.sample raised {type(exc).__name__}: {exc}", d)
        if not (np.all(np.isfinite(refs)) and np.all(np.isfinite(acc))):
            return self._fail(t, start, x0, MPCStatus.INVALID_REFERENCE, "non-finite reference",
                              "the reference has non-finite samples over the horizon", d)
        x0[5] += 2 * math.pi * round((refs[0, 5] - x0[5]) / (2 * math.pi))
        if not np.all(np.isfinite(d)):
            d = np.zeros(6)
        refs, u_ref = self._target(refs, acc, d)
        refs = ocp.state_targets(refs, u_ref)
        X_guess, U_guess, shift = self._warm_start(t, x0, u_ref)
        u_prev = None if self._last_command is None else self._last_command / ocp.u_scale
        inputs = SolveInputs(x0, X_guess, U_guess, refs, u_ref, d, self.wind, u_prev, shift)
        try:
            sol = self._backend.solve(inputs)
        except Exception as exc:  # the loop boundary: report, fall back, never propagate (unless asked)
            sol = BackendSolution(X_guess, U_guess, MPCStatus.SOLVER_FAILED, "exception", 0, float("nan"),
                                  time.perf_counter() - start, f"{type(exc).__name__}: {exc}")
        if sol.status.usable and not (np.all(np.isfinite(sol.U)) and np.all(np.isfinite(sol.X))):
            # a backend must never hand a NaN to the rotors, whatever status it reported
            sol = BackendSolution(sol.X, sol.U, MPCStatus.SOLVER_FAILED, sol.raw_status, sol.iterations,
                                  float("nan"), sol.solver_time, "solver returned a non-finite solution")
        if not sol.status.usable:
            return self._recover(t, start, x0, d, sol.status, sol.raw_status, sol.message, sol, (x0, refs, u_ref))
        return self._accept(t, start, sol, d)

    def _solve_compiled(self, t: float, state: np.ndarray, d: np.ndarray, start: float) -> MPCResult:
        """The step of a whole-step backend (``"fast"``): state conversion, reference, targets, warm start and
        QP in one call (``state``: the checked 13 or 12 measured states)."""
        ocp = self.ocp

        def fail(status: MPCStatus, raw: str, message: str, sol: Any = None) -> MPCResult:
            return self._fail(t, start, self._model_state(state), status, raw, message, d, sol)

        refs = acc = None
        if self._backend.external_reference:  # a user reference: sampled here, the rest compiled
            try:
                refs, acc = ocp.reference_trajectory(self._reference, t)
            except Exception as exc:  # a user reference object failing must not stop the loop
                return fail(MPCStatus.INVALID_REFERENCE, "reference error",
                            f"reference.sample raised {type(exc).__name__}: {exc}")
            if not (np.all(np.isfinite(refs)) and np.all(np.isfinite(acc))):
                return fail(MPCStatus.INVALID_REFERENCE, "non-finite reference",
                            "the reference has non-finite samples over the horizon")
        if not np.all(np.isfinite(d)):
            d = np.zeros(6)
        u_prev = None if self._last_command is None else self._last_command / ocp.u_scale
        # the compiled step takes the motor estimate after the measured state
        state_in = np.concatenate([state, self._z]) if ocp.n_motor else state
        try:
            sol = self._backend.step(t, state_in, d, self.wind, u_prev, self._plan, refs, acc)
        except Exception as exc:  # the loop boundary: report, fall back, never propagate (unless asked)
            return self._recover(t, start, self._model_state(state), d, MPCStatus.SOLVER_FAILED, "exception",
                                 f"{type(exc).__name__}: {exc}", None, state_in)
        if not sol.status.usable:
            return self._recover(t, start, self._model_state(state), d, sol.status, sol.raw_status,
                                 f"RTI: {sol.raw_status}", sol, state_in)
        if not (np.all(np.isfinite(sol.U)) and np.all(np.isfinite(sol.X))):
            return self._recover(t, start, self._model_state(state), d, MPCStatus.SOLVER_FAILED, sol.raw_status,
                                 "solver returned a non-finite solution", sol, state_in)
        return self._accept(t, start, sol, d)

    def _accept(self, t: float, start: float, sol: Any, d: np.ndarray, source: FallbackSource = FallbackSource.NONE,
                raw: str | None = None, message: str | None = None, iterations: int = 0,
                solver_time: float = 0.0) -> MPCResult:
        """Apply the plan ``sol`` (the requested solver's, or with ``source`` a recovery stage's: status
        RECOVERED, ``iterations``/``solver_time`` of the stages before it added)."""
        cfg, ocp = self.config, self.ocp
        if message is None:
            message = getattr(sol, "message", "") or f"RTI: {sol.iterations} QP(s), {sol.raw_status}"
        status = sol.status if source is FallbackSource.NONE else MPCStatus.RECOVERED
        U = np.clip(sol.U, ocp.bounds.u_lower, ocp.bounds.u_upper)
        self._plan = _Plan(t, np.array(sol.X), U)
        command = np.clip(U[0] * ocp.u_scale, self._lower, self._upper)
        result = MPCResult(
            omega_squared=command, status=status, fallback_source=source, t=t,
            predicted_times=t + cfg.dt * np.arange(ocp.N + 1), predicted_states=sol.X[:, :N_EULER_STATES],
            predicted_inputs=U * ocp.u_scale, iterations=iterations + sol.iterations,
            solve_time=time.perf_counter() - start, solver_time=solver_time + sol.solver_time, cost=sol.cost,
            solver=self._backend.name, raw_status=sol.raw_status if raw is None else raw, message=message,
            disturbance=d)
        return self._finish(t, result)

    # ------------------------------------------------------------------ the fallback chain
    def _recover(self, t: float, start: float, x0: np.ndarray, d: np.ndarray, status: MPCStatus, raw: str,
                 message: str, sol: Any, problem: Any) -> MPCResult:
        """After a failed real-time iteration: the recovery stages of ``MPCConfig.recovery`` (table in
        :mod:`controllers.mpc.results`), then :meth:`_fail` (previous plan, hover trim).

        ``x0``: the measured Euler state; ``problem``: for the dense RTI the (x0 with the yaw unwrapped, targets,
        target inputs) it solved, for the compiled one the measured state as it was passed in (13 or 12, and the
        motor estimate with a motor model)."""
        cfg = self.config
        iterations = 0 if sol is None else int(sol.iterations)
        solver_time = 0.0 if sol is None else float(sol.solver_time)
        stages = [r for r in cfg.recovery if r == "reseed" or self._robust is not None]
        if self._backend.name not in _RTI_BACKENDS or not stages or cfg.raise_on_failure:
            return self._fail(t, start, x0, status, raw, message, d, sol)
        notes: list[str] = []
        try:
            if self._backend.whole_step:
                refs, acc = self.ocp.reference_trajectory(self._reference, t)
                targets, u_ref = self._target(refs, acc, d)
                targets = self.ocp.state_targets(targets, u_ref)
                x0 = x0.copy()
                x0[5] += 2 * math.pi * round((targets[0, 5] - x0[5]) / (2 * math.pi))
            else:
                x0, targets, u_ref = problem
            X_seed = np.array(targets, dtype=float)
            X_seed[0] = x0
            U_seed = np.array(u_ref, dtype=float)
            u_prev = None if self._last_command is None else self._last_command / self.ocp.u_scale
        except Exception as exc:  # a reference that raises now fails every stage the same way
            notes.append(f"no recovery: the targets raised {type(exc).__name__}: {exc}")
            return self._fail(t, start, x0, status, raw, f"{message}; " + "; ".join(notes), d, sol)

        for stage in stages:
            if stage == "ipopt" and time.perf_counter() - start >= cfg.period:
                notes.append("ipopt recovery skipped: the control period is used up")
                continue
            try:
                if stage == "reseed" and self._backend.whole_step:
                    again = self._backend.step(t, problem, d, self.wind, u_prev, _Plan(t, X_seed, U_seed), refs, acc,
                                               iterations=cfg.recovery_iterations)
                else:
                    inputs = SolveInputs(x0, X_seed, U_seed, targets, u_ref, d, self.wind, u_prev, 0)
                    if stage == "reseed":
                        self._backend.reset()
                        again = self._backend.solve(inputs, iterations=cfg.recovery_iterations)
                    else:
                        again = self._robust.solve(inputs)  # type: ignore[union-attr]
            except Exception as exc:  # the loop boundary
                notes.append(f"{stage} recovery raised {type(exc).__name__}: {exc}")
                continue
            what = (f"the RTI re-seeded at the targets ({again.iterations} QP(s), {again.raw_status})"
                    if stage == "reseed" else again.message)
            if again.status.usable and np.all(np.isfinite(again.X)) and np.all(np.isfinite(again.U)):
                source = FallbackSource.RESEEDED if stage == "reseed" else FallbackSource.ROBUST_SOLVE
                return self._accept(t, start, again, d, source, raw=f"{raw} -> {stage}: {again.raw_status}",
                                    message=f"{message}; " + "; ".join([*notes, f"recovered by {what}"]),
                                    iterations=iterations, solver_time=solver_time)
            notes.append(f"{stage} recovery failed: {what}")
            iterations += int(again.iterations)
            solver_time += float(again.solver_time)
        chain = BackendSolution(np.zeros(0), np.zeros(0), status, raw, iterations, float("nan"), solver_time)
        return self._fail(t, start, x0, status, raw, f"{message}; " + "; ".join(notes), d, chain)

    def _finish(self, t: float, result: MPCResult) -> MPCResult:
        if self.ocp.n_motor:
            self._motor = (t, self._z.copy(), result.omega_squared / self.ocp.u_scale)
        self._last_command = result.omega_squared.copy()
        self.last_result = result
        return result

    def _warm_start(self, t: float, x0: np.ndarray, u_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        ocp = self.ocp
        N = ocp.N
        plan = self._plan
        if plan is None or t - plan.t0 < 0 or t - plan.t0 >= N * ocp.dt:
            X = np.tile(x0, (N + 1, 1))
            X[:, 6:N_EULER_STATES] = 0.0
            X[0] = x0
            return X, u_ref.copy(), 0
        X, U = self._shifted_plan(plan, t)
        tau = (t - plan.t0) / ocp.dt
        shift = int(round(tau)) if abs(tau - round(tau)) < 1e-6 else 0
        X[0] = x0
        return X, U, shift

    def _shifted_plan(self, plan: _Plan, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The plan evaluated at t + k dt: states interpolated linearly, inputs held (ZOH); held at the end."""
        N, dt = self.ocp.N, self.ocp.dt
        tau = (t - plan.t0) / dt + np.arange(N + 1)
        lo = np.clip(np.floor(tau + 1e-9).astype(int), 0, N)
        hi = np.minimum(lo + 1, N)
        frac = np.clip(tau - lo, 0.0, 1.0)[:, None]
        X = plan.X[lo] * (1 - frac) + plan.X[hi] * frac
        U = plan.U[np.clip(lo[:N], 0, N - 1)]
        return X, U

    def _fail(self, t: float, start: float, x0: np.ndarray | None, status: MPCStatus, raw: str, message: str,
              d: np.ndarray, sol: BackendSolution | None = None) -> MPCResult:
        ocp = self.ocp
        if self.config.raise_on_failure:
            raise SolverError(f"NMPC step at t={t:.4g} s failed: {status.value} ({raw}): {message}")
        plan = self._plan
        if plan is not None and 0 <= t - plan.t0 < ocp.N * ocp.dt:
            X, U = self._shifted_plan(plan, t)
            source = FallbackSource.PREVIOUS_PLAN
            detail = f"applied the plan of t={plan.t0:.4g} s"
        else:
            base = np.zeros(ocp.nx) if x0 is None else x0
            X = np.tile(base, (ocp.N + 1, 1))
            U = np.tile(ocp.u_hover_n, (ocp.N, 1))
            source = FallbackSource.HOVER
            detail = "applied the hover trim"
        command = np.clip(U[0] * ocp.u_scale, self._lower, self._upper)
        result = MPCResult(
            omega_squared=command, status=status, fallback_source=source, t=t,
            predicted_times=t + ocp.dt * np.arange(ocp.N + 1), predicted_states=np.nan_to_num(X[:, :N_EULER_STATES]),
            predicted_inputs=U * ocp.u_scale, iterations=0 if sol is None else sol.iterations,
            solve_time=time.perf_counter() - start, solver_time=0.0 if sol is None else sol.solver_time,
            cost=float("nan"), solver=self._backend.name, raw_status=raw, message=f"{message}; {detail}",
            disturbance=d)
        return self._finish(t, result)
