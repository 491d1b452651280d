"""Incremental nonlinear dynamic inversion (INDI) of the attitude, as an inner loop under the LQR or the
SE(3) controller (Smeur, Chu & de Croon, JGCD 2016; Tal & Karaman, T-CST 2021; Sun et al., T-RO 2022).

Instead of trusting the model's torque, the loop measures what the rotors produce and corrects it by the
increment that the measured angular acceleration says is missing. Every control period T:

1. the outer controller (:class:`~controllers.lqr.LQRController` or
   :class:`~controllers.geometric.GeometricController`, built without a torque estimate in its observer: INDI
   measures the disturbance torque instead) gives its body wrench ``[F, tau_outer]``; its angular-acceleration
   demand is ``alpha_des = J^-1 (tau_outer - w x J w)``;
2. the gyro ``w`` and the squared rotor speeds of the telemetry (:class:`mrctrl.protocols.Telemetry`, the same
   sample) pass through the same second-order Butterworth low-pass (cutoff :attr:`INDIConfig.cutoff`), so that
   both lag alike;
3. the filtered angular acceleration is the difference of the filtered gyro, ``alpha_f = (w_f,k - w_f,k-1) / T``,
   and the torque the rotors gave is ``tau_f = E_tau omega_f^2`` (the torque rows of E_B);
4. the torque command is ``tau = tau_f + J (alpha_des - alpha_f)``: whatever torque the vehicle felt that the
   rotors did not make (a centre-of-gravity offset, a spread of the propellers, a gust's moment) is in
   ``J alpha_f - tau_f`` and is cancelled;
5. ``[F, tau]`` goes to the outer controller's allocator (the QP allocator by default), and the outer
   controller is told the command that was applied (its observer and latency predictor use it).

Frames and units: :mod:`mrctrl.conventions` (torques in B [N m], rates [rad/s], omega^2 [rad^2/s^2]).
Without telemetry (before the first sample, or a plant that reports none), with rotor speeds that are not
finite or more than ten times omega_max, or when the filters' output is not finite (they start again), the
outer controller's command is applied as it is. Python loop only (:func:`mrctrl.simulation.simulate` runs a
controller with ``observe_telemetry`` there).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from mrctrl.conventions import N_QUATERNION_STATES, Q_RATES
from mrctrl.errors import InputError
from mrctrl.protocols import Telemetry
from mrctrl.validation import positive

from .common import ControlOutput, ControlStatus, allocate_wrench


@dataclass(frozen=True)
class INDIConfig:
    """``cutoff`` [rad/s] of the Butterworth filter on the gyro and the rotor speeds; None = twice the
    airframe's motor bandwidth, ``2 / tau_m`` (tau_m the slower nominal time constant; 30 rad/s when the
    airframe gives none), at most a quarter of the sampling frequency. ``gain`` scales the increment (1 = full
    inversion)."""

    cutoff: float | None = None
    gain: float = 1.0

    def __post_init__(self) -> None:
        if self.cutoff is not None:
            object.__setattr__(self, "cutoff", positive("INDIConfig.cutoff [rad/s]", self.cutoff))
        gain = positive("INDIConfig.gain", self.gain)
        if gain > 1.0:
            raise InputError(f"INDIConfig.gain must be in (0, 1], got {self.gain!r}")
        object.__setattr__(self, "gain", gain)


class Butterworth2:
    """A discrete second-order Butterworth low-pass (Tustin, pre-warped at the cutoff) on vectors, started at
    steady state on its first sample."""

    def __init__(self, cutoff: float, period: float) -> None:
        k = math.tan(cutoff * period / 2.0)
        norm = 1.0 / (1.0 + math.sqrt(2.0) * k + k * k)
        self.b = np.array([k * k, 2 * k * k, k * k]) * norm
        self.a = np.array([2.0 * (k * k - 1.0), 1.0 - math.sqrt(2.0) * k + k * k]) * norm
        self._x: list[np.ndarray] | None = None
        self._y: list[np.ndarray] | None = None

    def reset(self) -> None:
        """Forget the past samples."""
        self._x = self._y = None

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self._x is None or self._y is None:
            self._x, self._y = [x.copy(), x.copy()], [x.copy(), x.copy()]
        y = self.b[0] * x + self.b[1] * self._x[0] + self.b[2] * self._x[1] - self.a[0] * self._y[0] \
            - self.a[1] * self._y[1]
        self._x = [x.copy(), self._x[0]]
        self._y = [y.copy(), self._y[0]]
        return y


class INDIController:
    """The INDI attitude inner loop under ``outer`` (module docstring), a :class:`~mrctrl.protocols.Controller`
    that also takes :meth:`observe_telemetry`.

    Parameters
        outer: an :class:`~controllers.lqr.LQRController` or :class:`~controllers.geometric.GeometricController`
            (built with ``observer=ObserverConfig(estimate_torque=False)`` or none: INDI is the torque estimate).
        config: :class:`INDIConfig`.
    """

    def __init__(self, outer: Any, config: INDIConfig | None = None) -> None:
        for attr in ("airframe", "period", "allocator", "hover_command", "_step"):
            if not hasattr(outer, attr):
                raise InputError(f"INDIController needs an LQRController or GeometricController, got "
                                 f"{type(outer).__name__}")
        if outer.observer is not None and outer.observer.config.estimate_torque:
            raise InputError("INDIController: the outer controller's observer estimates the torque too; build it "
                             "with observer=ObserverConfig(estimate_torque=False) (INDI measures the torque)")
        self.outer = outer
        self.config = INDIConfig() if config is None else config
        if not isinstance(self.config, INDIConfig):
            raise InputError(f"config must be an INDIConfig, got {self.config!r}")
        af = outer.airframe
        self.airframe = af
        self.period = float(outer.period)
        motor = af.motor
        default = 30.0 if motor is None or motor.ideal else 2.0 / motor.time_constant
        cutoff = self.config.cutoff if self.config.cutoff is not None else default
        self.cutoff = min(cutoff, 0.25 * 2.0 * math.pi / self.period)
        self._inertia = af.inertia_matrix
        self._inertia_inv = np.linalg.inv(self._inertia)
        self._torque_map = af.movement_matrix()[3:6]
        self._gyro = Butterworth2(self.cutoff, self.period)
        self._speeds = Butterworth2(self.cutoff, self.period)
        self._rates_prev: np.ndarray | None = None
        self._telemetry: Telemetry | None = None

    @property
    def hover_command(self) -> np.ndarray:
        """The outer controller's hover trim omega^2 (n,) [rad^2/s^2]."""
        return self.outer.hover_command

    @property
    def notes(self) -> tuple[str, ...]:
        return tuple(getattr(self.outer, "notes", ()))

    def reset(self) -> None:
        """Forget the filters, the telemetry and the outer controller's state."""
        self._gyro.reset()
        self._speeds.reset()
        self._rates_prev = None
        self._telemetry = None
        self.outer.reset()

    def observe_telemetry(self, t: float, telemetry: Telemetry) -> None:
        """The latest telemetry sample (rotor speeds, specific force); used by the next :meth:`step`."""
        if isinstance(telemetry, Telemetry) and np.all(np.isfinite(telemetry.rotor_speed)):
            self._telemetry = telemetry

    def step(self, t: float, state: Any) -> ControlOutput:
        """The outer law's wrench with its torque replaced by the INDI torque, allocated (module docstring)."""
        cpu = time.thread_time()
        start = time.perf_counter()
        outer = self.outer
        out = outer._step(t, state)
        arr = np.asarray(state, dtype=float).ravel()
        telemetry = self._telemetry
        speeds = None if telemetry is None else np.asarray(telemetry.rotor_speed, dtype=float)
        usable = out.status in (ControlStatus.OK, ControlStatus.SATURATED) and speeds is not None and \
            arr.shape == (N_QUATERNION_STATES,) and np.all(np.isfinite(arr)) and \
            speeds.shape == (self.airframe.n_rotors,) and np.all(np.abs(speeds) <= 10.0 * self.airframe.omega_max)
        if not usable:
            result = out
        else:
            w = arr[Q_RATES]
            w_f = self._gyro(w)
            u_f = self._speeds(speeds**2)
            alpha_f = np.zeros(3) if self._rates_prev is None else (w_f - self._rates_prev) / self.period
            self._rates_prev = w_f
            J = self._inertia
            wrench = np.asarray(out.wrench_command, dtype=float).copy()
            alpha_des = self._inertia_inv @ (wrench[3:6] - np.cross(w, J @ w))
            tau_f = self._torque_map @ u_f
            wrench[3:6] = tau_f + self.config.gain * (J @ (alpha_des - alpha_f)) + \
                (1.0 - self.config.gain) * wrench[3:6]
            if np.all(np.isfinite(wrench)):
                u, status, solver, message, allocation = allocate_wrench(outer.allocator, wrench,
                                                                         outer.hover_command)
                result = ControlOutput(u, wrench, status, time.perf_counter() - start, f"indi+{solver}",
                                       message, allocation)
            else:  # a measurement the filters could not take: start them again, apply the outer law
                self._gyro.reset()
                self._speeds.reset()
                self._rates_prev = None
                result = out
        outer._last_command = np.asarray(result.omega_squared, dtype=float).copy()
        if outer.predictor is not None:
            outer.predictor.record(t, result.omega_squared, time.thread_time() - cpu)
        return result
