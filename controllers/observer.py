"""Disturbance observer for offset-free tracking: estimates the external force (E) and torque (B).

Method (a discrete momentum observer)
    Between two measurements ``x_{k-1}``, ``x_k`` taken ``h`` seconds apart under the applied input
    ``u_{k-1}`` (zero-order hold), the model's own quaternion ``rk4_step(h)`` predicts ``x_k`` with the current
    estimate ``d_hat`` as its disturbance input. Whatever the model did not explain is external:

        F_hat   <- F_hat   + L_F  m   (v_k - v_pred) / h          (E, N)
        tau_hat <- tau_hat + L_tau J (w_k - w_pred) / h          (B, N m)

    with ``L = 1 - exp(-h / time_constant)``, so a step in the true disturbance is followed with that first-
    order time constant (a steady-state Kalman filter of a random-walk disturbance has this form). Wind acts
    through drag the model knows only for still air, so a steady wind shows up as a constant external force -
    which is what the MPC's disturbance parameter needs to remove the offset.

The estimate is clamped to ``max_force`` / ``max_torque``; non-finite measurements are skipped.

Motor lag (``motor_model=True``)
    The rotors do not give the commanded ``u`` at once: with the airframe's first-order lag
    (:attr:`mrctrl.airframe.Airframe.motor`) the observer keeps its own rotor-speed estimate from the commands
    it is given and predicts with the exact mean of ``omega^2`` over the interval,
    ``w_c^2 + 2 w_c dw (tau/h)(1 - a) + dw^2 (tau/2h)(1 - a^2)``, ``dw = w_0 - w_c``, ``a = exp(-h/tau)``, and
    the lag's end value ``w_c + dw a`` for the next interval (a slew limit is not modelled here). The lag is
    then no longer taken for a disturbance and the torque estimate can be fast (:class:`ObserverConfig`): small
    vehicles need that, whose dispersion torque is as large a share of their authority as a big one's, and so
    a larger angular acceleration (:func:`fast_torque_observer`; bench/README.md, "Real-vehicle control").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mrctrl.airframe import Airframe
from mrctrl.capability import capability
from mrctrl.codegen import compile_function
from mrctrl.conventions import N_QUATERNION_STATES, Q_RATES, Q_VEL, euler_state_to_quaternion_state
from mrctrl.errors import InputError
from mrctrl.model import build_model


@dataclass(frozen=True)
class ObserverConfig:
    """Settings of :class:`DisturbanceObserver`.

    Attributes
        force_time_constant: response time of the force estimate [s]; None = from the airframe,
            ``max(0.25 s, 4 tau_m)`` with tau_m the slower of its nominal motor time constants (an estimate
            faster than the rotors can act would take the motor lag for a disturbance).
        torque_time_constant: response time of the torque estimate [s]; None = ``max(0.5 s, 8 tau_m)``, or with
            the motor lag in the observer's model (``motor_model``) ``max(0.1 s, 1.5 tau_m)``.
        estimate_torque: estimate the torque too (otherwise it stays 0).
        max_force: clamp of |F_hat| per axis [N]; None = the vehicle weight.
        max_torque: clamp of |tau_hat| per axis [N m]; None = the largest torque the rotors can give about
            any body axis (:attr:`mrctrl.capability.Capability.max_torque_unconstrained`).
    """

    force_time_constant: float | None = None
    torque_time_constant: float | None = None
    estimate_torque: bool = True
    max_force: float | None = None
    max_torque: float | None = None

    def __post_init__(self) -> None:
        for name in ("force_time_constant", "torque_time_constant"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"ObserverConfig.{name} must be > 0 s or None (from the airframe), got {v!r}")
        for name in ("max_force", "max_torque"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"ObserverConfig.{name} must be > 0 or None, got {v!r}")


class DisturbanceObserver:
    """Estimate ``d = [F_ext (E) N, tau_ext (B) N m]`` from measured states and applied inputs.

    ``period`` [s] is the nominal time between updates (the controller period); other intervals are
    handled with their own RK4 step. ``motor_model``: explain the rotors' lag with the airframe's motor dynamics
    (module docstring; InputError when the airframe gives none). ``rotor_aerodynamics``: predict with the
    airframe's nominal rotor drag and inflow (:func:`mrctrl.model.build_model`), so that the estimate holds only
    what that model leaves unexplained.
    """

    def __init__(self, airframe: Airframe, period: float, config: ObserverConfig | None = None,
                 substeps: int = 2, motor_model: bool = False, rotor_aerodynamics: bool = False) -> None:
        if not (math.isfinite(period) and period > 0):
            raise InputError(f"period must be > 0 s, got {period!r}")
        self.airframe = airframe
        self.period = float(period)
        self.config = ObserverConfig() if config is None else config
        self.substeps = int(substeps)
        self._model = build_model(airframe, rotor_aerodynamics)
        self._mass = airframe.mass
        self._inertia = airframe.inertia_matrix
        cfg = self.config
        tau_m = 0.0 if airframe.motor is None else airframe.motor.time_constant
        self.force_time_constant = cfg.force_time_constant if cfg.force_time_constant is not None else \
            max(0.25, 4.0 * tau_m)
        if not isinstance(motor_model, bool):
            raise InputError(f"motor_model must be True or False, got {motor_model!r}")
        motor = airframe.motor
        if motor_model and (motor is None or motor.ideal):
            raise InputError(f"the observer's motor_model needs the airframe's motor dynamics, and airframe "
                             f"{airframe.name!r} gives none (Airframe.motor)")
        self.motor = motor if motor_model else None
        self.torque_time_constant = cfg.torque_time_constant if cfg.torque_time_constant is not None else \
            (max(0.1, 1.5 * tau_m) if motor_model else max(0.5, 8.0 * tau_m))
        self._max_force = cfg.max_force if cfg.max_force is not None else airframe.weight
        self._max_torque = cfg.max_torque if cfg.max_torque is not None else \
            float(max(capability(airframe).max_torque_unconstrained.values()))
        self._steps: dict[float, _BufferedStep] = {}
        self._step(round(self.period, 9))  # build (and compile) the nominal step now, not inside the loop
        self.reset()

    @property
    def rotor_aerodynamics(self) -> bool:
        """Whether the prediction includes the airframe's nominal rotor drag and inflow."""
        return self._model.rotor_aerodynamics is not None

    def reset(self) -> None:
        """Zero the estimate and forget the previous measurement (and the rotor-speed estimate)."""
        self._estimate = np.zeros(6)
        self._x_prev: np.ndarray | None = None
        self._t_prev: float | None = None
        self._omega: np.ndarray | None = None

    @property
    def estimate(self) -> np.ndarray:
        """Current estimate (6,): [F_ext in E (N), tau_ext in B (N m)]."""
        return self._estimate.copy()

    def update(self, t: float, state: Any, omega_squared: Any) -> np.ndarray:
        """Take the measurement ``state`` (13 quaternion or 12 Euler) at ``t`` [s]; ``omega_squared`` (n,) is
        the input applied since the previous update (None before the first command). Returns the estimate."""
        x = np.asarray(state, dtype=float).ravel()
        if x.shape == (12,):
            x = euler_state_to_quaternion_state(x)
        if x.shape != (N_QUATERNION_STATES,):
            raise InputError(f"state must have 13 (quaternion) or 12 (Euler) elements, got shape {x.shape}")
        if not np.all(np.isfinite(x)):
            return self.estimate
        x_prev, t_prev = self._x_prev, self._t_prev
        self._x_prev, self._t_prev = x.copy(), float(t)
        if x_prev is None or t_prev is None or omega_squared is None:
            return self.estimate
        h = float(t) - t_prev
        u = np.asarray(omega_squared, dtype=float).ravel()
        if not (h > 1e-9) or not np.all(np.isfinite(u)):
            return self.estimate
        if self.motor is not None:
            u = self._lagged_input(u, h)
        x_pred = self._step(round(h, 9))(x_prev, u, self._estimate)
        cfg = self.config
        gain_f = 1.0 - math.exp(-h / self.force_time_constant)
        force = self._estimate[:3] + gain_f * self._mass * (x[Q_VEL] - x_pred[Q_VEL]) / h
        self._estimate[:3] = np.clip(force, -self._max_force, self._max_force)
        if cfg.estimate_torque:
            gain_t = 1.0 - math.exp(-h / self.torque_time_constant)
            torque = self._estimate[3:] + gain_t * self._inertia @ (x[Q_RATES] - x_pred[Q_RATES]) / h
            self._estimate[3:] = np.clip(torque, -self._max_torque, self._max_torque)
        return self.estimate

    def _lagged_input(self, u: np.ndarray, h: float) -> np.ndarray:
        """The mean omega^2 over the interval of ``h`` [s] with the rotors following the command ``u`` through the
        airframe's first-order lag from the estimate of the previous update (exact mean of the lag's omega^2)."""
        assert self.motor is not None
        omega_c = np.sqrt(np.maximum(u, 0.0))
        w0 = omega_c if self._omega is None else self._omega
        tau = np.where(omega_c > w0, self.motor.time_constant_up, self.motor.time_constant_down)
        a = np.exp(-h / tau)
        dw = w0 - omega_c
        mean_sq = omega_c**2 + 2 * omega_c * dw * (tau / h) * (1 - a) + dw**2 * (tau / (2 * h)) * (1 - a * a)
        self._omega = omega_c + dw * a
        return mean_sq

    def _step(self, h: float) -> _BufferedStep:
        if h not in self._steps:
            self._steps[h] = _BufferedStep(self._model.rk4_step(h, self.substeps, attitude="quaternion"),
                                           self.airframe.n_rotors)
        return self._steps[h]


AUTHORITY_TIME = 62.0
"""rad/s: the torque estimate's time constant times the roll/pitch angular authority on the paper's hexarotor
(0.5 s at 123 rad/s^2), the reference of :func:`authority_torque_time_constant`."""


def authority_torque_time_constant(airframe: Airframe) -> float:
    """A torque-estimate time constant [s] that scales with the vehicle's angular authority: ``max(0.1 s,
    1.5 tau_m, AUTHORITY_TIME / alpha)``, alpha the smaller of the roll and pitch angular accelerations the
    rotors can give [rad/s^2] (:attr:`mrctrl.capability.Capability.max_torque_unconstrained` over the inertia).

    Why: a dispersed centre of gravity and thrust give every vehicle of the zoo a torque of about the same share
    of its authority (2.6 %), so a vehicle with 5x the hexarotor's authority per inertia (the 30 g quadrotor) has
    5x its angular disturbance, which an attitude loop of fixed natural frequency (SE(3)'s) only holds if the
    estimate converges 5x faster. The floor is the observer with the motor lag in its model."""
    cap = capability(airframe)
    J = airframe.inertia_matrix
    torque = cap.max_torque_unconstrained
    alpha = min(min(torque["+x"], torque["-x"]) / J[0, 0], min(torque["+y"], torque["-y"]) / J[1, 1])
    tau_m = 0.0 if airframe.motor is None else airframe.motor.time_constant
    return max(0.1, 1.5 * tau_m, AUTHORITY_TIME / alpha) if alpha > 0 else math.inf


def fast_torque_observer(airframe: Airframe, period: float, observer: Any, motor_model: bool,
                         rotor_aerodynamics: bool = False) -> Any:
    """The observer the three controllers build (``observer`` as :func:`make_observer` takes it): for the default
    observer (``True``) on rotors that lag (``motor_model``), where the authority-scaled torque estimate
    (:func:`authority_torque_time_constant`) must be faster than an observer that does not model the lag allows
    (``8 tau_m``, :class:`ObserverConfig`), a :class:`DisturbanceObserver` with the lag in its model and that
    time constant (the 30 g quadrotor of the zoo: 0.11 s; ``rotor_aerodynamics`` as in
    :class:`DisturbanceObserver`); otherwise ``observer`` unchanged. The default
    observer stays where it can: the three controllers fly the hexarotor better with it (its estimate of the
    unmodelled lag acts as lag compensation), and it is robust to rotors slower than the airframe says, where a
    fast estimate with the wrong lag is not (the LQR on 50/100 ms motors its airframe calls 30/60 ms: 0.7 cm
    against 17 cm RMSE; bench/README.md)."""
    if not isinstance(motor_model, bool):
        raise InputError(f"motor_model must be True or False, got {motor_model!r}")
    if observer is not True or not motor_model or airframe.motor is None or airframe.motor.ideal:
        return observer
    tau = authority_torque_time_constant(airframe)
    if tau >= 8.0 * airframe.motor.time_constant:
        return observer
    return DisturbanceObserver(airframe, period, ObserverConfig(torque_time_constant=tau), motor_model=True,
                               rotor_aerodynamics=rotor_aerodynamics)


def make_observer(airframe: Airframe, period: float, observer: Any, motor_model: bool = False,
                  rotor_aerodynamics: bool = False) -> DisturbanceObserver | None:
    """The observer a controller was asked for: ``None``/``False`` (none), ``True`` (default settings; where the
    rotors lag, ``motor_model``, the one of :func:`fast_torque_observer`), an :class:`ObserverConfig`, or a ready
    :class:`DisturbanceObserver` (used as is); ``rotor_aerodynamics`` as in :class:`DisturbanceObserver` for the
    ones built here."""
    observer = fast_torque_observer(airframe, period, observer, motor_model, rotor_aerodynamics)
    if observer is None or observer is False:
        return None
    if observer is True:
        return DisturbanceObserver(airframe, period, rotor_aerodynamics=rotor_aerodynamics)
    if isinstance(observer, ObserverConfig):
        return DisturbanceObserver(airframe, period, observer, rotor_aerodynamics=rotor_aerodynamics)
    if isinstance(observer, DisturbanceObserver):
        return observer
    raise InputError(f"observer must be a DisturbanceObserver, ObserverConfig, True or None, got {observer!r}")


class _BufferedStep:
    """The model's RK4 step, compiled (cached) and called through ``Function.buffer()``; the Function is
    kept here because a buffer does not keep its Function alive."""

    def __init__(self, step: Any, n_rotors: int) -> None:
        self.function = compile_function(step)
        self._x = np.zeros(N_QUATERNION_STATES)
        self._u = np.zeros(n_rotors)
        self._wind = np.zeros(3)
        self._dist = np.zeros(6)
        self._out = np.zeros(N_QUATERNION_STATES)
        self._buffer, self._evaluate = self.function.buffer()
        for i, arr in enumerate((self._x, self._u, self._wind, self._dist)):
            self._buffer.set_arg(i, memoryview(arr))
        self._buffer.set_res(0, memoryview(self._out))

    def __call__(self, x: np.ndarray, u: np.ndarray, disturbance: np.ndarray) -> np.ndarray:
        np.copyto(self._x, x)
        np.copyto(self._u, u)
        np.copyto(self._dist, disturbance)
        self._evaluate()
        return self._out.copy()
