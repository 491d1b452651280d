"""Latency and delay compensation, written once for every controller (:class:`LatencyPredictor`).

A controller acting at time t sees a measurement that is ``sensor_latency`` (L) old, and its command reaches the
motors ``computation_delay`` (D) after t. Without compensation it corrects an error the vehicle had L ago with a
command that acts D from now. The predictor takes the measured state x(t - L) forward to x(t + D) through the
commands already sent: each command is applied from its control instant plus D (zero-order hold), exactly as
:func:`mrctrl.simulation.simulate` applies a fixed delay.

Model of the prediction
    The controllers' rigid body (the parametric plant of :mod:`mrctrl.plant` with the airframe's nominal
    parameters, no dispersion, still air) under the disturbance estimate the controller holds (the observer's),
    with the airframe's nominal motor dynamics (:attr:`mrctrl.airframe.Airframe.motor`) when it gives them: the
    rotor speeds are then states of the prediction, kept by the predictor between calls from the commands it
    was told (the first-order lag solved exactly over each zero-order-hold interval, :func:`motor_response`).
    On a plant identical to that model the prediction is exact to the integration error of RK4 over steps of at
    most ``max_step`` (the test: 1e-9 m at 1 ms steps).

Configuration (:class:`LatencyConfig`): L and D [s] are configured; ``computation_delay="measured"`` takes D as
the controller's previous compute time (CPU time of its thread), which is what a ``delay = "measured"`` run
applies. L = D = 0 switches the predictor off (the state passes through unchanged).

Compiled closed loops (:mod:`controllers.compiled_loop`, :class:`~controllers.compiled_loop.SymbolicPredictor`)
carry the same prediction inside the control law when D = 0 and 0 < L <= one control period (the realistic
preset's 10 ms at 100 Hz): the commands it needs are then the last two, and the results agree with this class to
rounding (tests/test_compiled_loop.py).
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from mrctrl.airframe import Airframe
from mrctrl.codegen import compile_function
from mrctrl.conventions import (
    N_EULER_STATES,
    N_QUATERNION_STATES,
    euler_state_to_quaternion_state,
    quaternion_state_to_euler_state,
)
from mrctrl.errors import InputError
from mrctrl.plant import PlantModel, parameter_vector, plant_rk4_step
from mrctrl.propulsion import MotorDynamics
from mrctrl.validation import positive

MEASURED = "measured"


@dataclass(frozen=True)
class LatencyConfig:
    """What to compensate: ``sensor_latency`` [s] (the age of a measurement), ``computation_delay`` [s] or
    ``"measured"`` (the previous step's compute time), ``max_step`` [s] (the prediction's largest RK4 step)."""

    sensor_latency: float = 0.0
    computation_delay: float | str = 0.0
    max_step: float = 0.002

    def __post_init__(self) -> None:
        object.__setattr__(self, "sensor_latency",
                           positive("LatencyConfig.sensor_latency [s]", self.sensor_latency, allow_zero=True))
        if self.computation_delay != MEASURED:
            if isinstance(self.computation_delay, str):
                raise InputError(f"LatencyConfig.computation_delay must be seconds >= 0 or {MEASURED!r}, got "
                                 f"{self.computation_delay!r}")
            object.__setattr__(self, "computation_delay", positive("LatencyConfig.computation_delay [s]",
                                                                   self.computation_delay, allow_zero=True))
        object.__setattr__(self, "max_step", positive("LatencyConfig.max_step [s]", self.max_step))

    @property
    def active(self) -> bool:
        """False when there is nothing to compensate."""
        return self.sensor_latency > 0 or self.computation_delay != 0.0


def motor_response(omega: np.ndarray, omega_command: np.ndarray, h: float, motor: MotorDynamics) -> np.ndarray:
    """Rotor speeds [rad/s] after ``h`` [s] of the first-order lag of :class:`~mrctrl.propulsion.MotorDynamics`
    toward the constant command ``omega_command`` (the exact solution ``w_c + (w - w_c) exp(-h / tau)``, tau
    the up or down constant by the direction; a slew limit, if any, is applied as the ramp it is while the lag
    would exceed it, which is exact for a rotor that stays on the ramp or off it over ``h``)."""
    omega = np.asarray(omega, dtype=float)
    target = np.asarray(omega_command, dtype=float)
    if motor.ideal:
        return target.copy()
    tau = np.where(target > omega, motor.time_constant_up, motor.time_constant_down)
    out = target + (omega - target) * np.exp(-h / tau)
    if motor.slew_limit is not None:
        ramp = omega + np.clip(out - omega, -motor.slew_limit * h, motor.slew_limit * h)
        out = np.where(np.abs(target - omega) / tau > motor.slew_limit, ramp, out)
    return out


class LatencyPredictor:
    """The state at ``t + D`` from the measurement of ``t - L`` and the commands already sent (module docstring).

    Use: ``x = predictor.predict(t, measured, disturbance)`` before the control law, then
    ``predictor.record(t, command, compute_time)`` with the command the law produced."""

    def __init__(self, airframe: Airframe, period: float, config: LatencyConfig) -> None:
        if not isinstance(config, LatencyConfig):
            raise InputError(f"latency must be a LatencyConfig, got {config!r}")
        self.airframe = airframe
        self.config = config
        self.period = positive("period [s]", period)
        self.motor = airframe.motor if airframe.motor is not None and not airframe.motor.ideal else None
        n = airframe.n_rotors
        plant = PlantModel(name="nominal", motors=self.motor or MotorDynamics())
        self._params = ca.DM(parameter_vector(plant.vehicle(airframe, 0), plant))
        step = plant_rk4_step(n, None, motors=self.motor is not None, aerodynamics=False,
                              slew=self.motor is not None and self.motor.slew_limit is not None)
        self._step = compile_function(step)
        self._wind = np.zeros(3)  # still air: the observer's estimate holds the wind's force
        self._history: deque[tuple[float, np.ndarray]] = deque()
        self._omega: np.ndarray | None = None  # rotor speeds at _omega_time (motor model only)
        self._omega_time = 0.0
        self._last_compute = 0.0

    def reset(self) -> None:
        """Forget the commands sent and the rotor-speed estimate."""
        self._history.clear()
        self._omega = None
        self._last_compute = 0.0

    @property
    def computation_delay(self) -> float:
        """D [s] in force: the configured one, or the previous compute time for ``"measured"``."""
        d = self.config.computation_delay
        return self._last_compute if d == MEASURED else float(d)

    def record(self, t: float, command: Any, compute_time: float = 0.0) -> None:
        """The command omega^2 (n,) [rad^2/s^2] decided at ``t`` [s] (applied from ``t + D``); ``compute_time``
        [s] is what ``"measured"`` uses as D for it and the next step."""
        if self.config.computation_delay == MEASURED:
            self._last_compute = max(0.0, float(compute_time))
        u = np.asarray(command, dtype=float).reshape(-1)
        if not np.all(np.isfinite(u)):
            return
        self._history.append((float(t) + self.computation_delay, u.copy()))
        # the next prediction starts at t + period - L and the motor estimate at the previous one's start: the
        # commands applied before t - L - period are not needed (the last of them is kept: it is in force then)
        horizon = float(t) - self.config.sensor_latency - 2 * self.period
        while len(self._history) > 2 and self._history[1][0] <= horizon:
            self._history.popleft()

    def _command_at(self, tau: float) -> np.ndarray | None:
        """The command applied at time ``tau`` (the last one whose application time is <= tau)."""
        chosen = None
        for t_apply, u in self._history:
            if t_apply <= tau + 1e-12:
                chosen = u
            else:
                break
        return chosen

    def _segments(self, a: float, b: float, first: np.ndarray) -> list[tuple[float, np.ndarray]]:
        """Zero-order-hold pieces (duration, command) covering [a, b]; before any recorded command, ``first``."""
        cuts = [a] + [t for t, _ in self._history if a < t < b] + [b]
        out = []
        for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
            u = self._command_at(lo)
            out.append((hi - lo, first if u is None else u))
        return out

    def _advance_motors(self, until: float, first: np.ndarray) -> np.ndarray:
        """The rotor-speed estimate moved to time ``until`` through the recorded commands."""
        assert self.motor is not None
        if self._omega is None:
            u0 = self._command_at(until)
            self._omega = np.sqrt(np.maximum(first if u0 is None else u0, 0.0))
            self._omega_time = until
        elif until > self._omega_time:
            for h, u in self._segments(self._omega_time, until, first):
                self._omega = motor_response(self._omega, np.sqrt(np.maximum(u, 0.0)), h, self.motor)
            self._omega_time = until
        return self._omega.copy()

    def predict(self, t: float, state: Any, disturbance: Any = None, hover_command: Any = None) -> np.ndarray:
        """The state at ``t + D`` (13 quaternion, or 12 Euler if ``state`` is Euler: returned in the form given)
        from ``state`` measured at ``t - L``; ``disturbance`` (6,) [force in E N, torque in B N m] the estimate
        the controller holds; ``hover_command`` the command assumed before the first one recorded (None: the
        first recorded one; before any command is recorded the state is returned unchanged)."""
        arr = np.asarray(state, dtype=float).reshape(-1)
        if not self.config.active or not np.all(np.isfinite(arr)):
            return arr.copy()
        euler = arr.size == N_EULER_STATES
        if euler:
            x = euler_state_to_quaternion_state(arr)
        elif arr.size == N_QUATERNION_STATES:
            x = arr
        else:
            raise InputError(f"state must have 13 (quaternion) or 12 (Euler) elements, got shape {arr.shape}")
        first = None if hover_command is None else np.asarray(hover_command, dtype=float).reshape(-1)
        if first is None:
            if not self._history:
                return arr.copy()
            first = self._history[0][1]
        d = np.zeros(6) if disturbance is None else np.asarray(disturbance, dtype=float).reshape(6)
        if not np.all(np.isfinite(d)):
            d = np.zeros(6)
        a, b = float(t) - self.config.sensor_latency, float(t) + self.computation_delay
        xs = np.array(x, dtype=float)
        if self.motor is not None:
            xs = np.concatenate([xs, self._advance_motors(a, first)])
        for h, u in self._segments(a, b, first):
            k = max(1, int(math.ceil(h / self.config.max_step - 1e-9)))
            for _ in range(k):
                xs = np.asarray(self._step(xs, u, self._wind, d, self._params, h / k)).reshape(-1)
        out = xs[:N_QUATERNION_STATES]
        if not np.all(np.isfinite(out)):
            return arr.copy()
        return quaternion_state_to_euler_state(out) if euler else out


def recorded_step(law: Any, predictor: LatencyPredictor | None, t: float, state: Any) -> Any:
    """``law(t, state)`` (a controller's step without the predictor's bookkeeping), then the command it gave
    recorded in ``predictor`` with the step's CPU time (nothing to record without a predictor)."""
    cpu = time.thread_time()
    out = law(t, state)
    if predictor is not None:
        predictor.record(t, out.omega_squared, time.thread_time() - cpu)
    return out


def make_predictor(airframe: Airframe, period: float, latency: Any) -> LatencyPredictor | None:
    """The predictor a controller was asked for: None (none), a :class:`LatencyConfig`, or a ready
    :class:`LatencyPredictor`; None also when the configuration has nothing to compensate."""
    if latency is None or latency is False:
        return None
    if isinstance(latency, LatencyPredictor):
        return latency
    if isinstance(latency, LatencyConfig):
        return LatencyPredictor(airframe, period, latency) if latency.active else None
    raise InputError(f"latency must be a LatencyConfig, a LatencyPredictor or None, got {latency!r}")
