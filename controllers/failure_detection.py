"""Rotor-failure detection from the controller's own measurements: :class:`FailureDetector`.

A controller is told of a rotor loss either by an oracle (``detection_delay`` seconds after it happens, the
simulation knows) or by this detector (``--detection-delay detect``), which sees only what flight code sees:
the measured state, the commands it sent and, where the plant reports them, the rotor speeds.

Two residuals, each normalised by its own noise statistics
    * *Wrench residual* (every plant). A fast :class:`~controllers.observer.DisturbanceObserver` on the healthy
      model (time constants of a few control periods) estimates the external wrench; in B and less a slow
      baseline (the steady part: wind, a dispersed centre of gravity), ``r = [R^T F_hat; tau_hat] - r_0``. A
      rotor ``i`` that stops removes ``s_i = E_B[:, i] u_i`` (``u_i`` its last command): the observer then sees
      ``-k s_i``, ``k`` the share lost. With the force rows scaled by the weight and the torque rows by weight x
      arm, the rotor whose signature explains ``r`` best, ``k_i = -<s_i, r> / |s_i|^2``, is the candidate when
      ``|r|`` exceeds ``sigma_factor`` times the residual's RMS over the healthy flight so far (an EWMA over
      ``statistics_time`` of the samples within ``gate`` RMS, floored at ``floor_share`` of the smallest
      hover signature), ``k_i >= min_share`` and the signature explains ``min_explained`` of ``|r|^2``.
    * *Rotor-speed residual* (plants with telemetry, :class:`mrctrl.protocols.Telemetry`). The speeds the
      commands give through the airframe's motor lag, against the measured ones: a rotor more than
      ``sigma_factor`` times its residual's RMS (floored at ``speed_floor`` of omega_max) off is the candidate.
      This is PX4's ESC-telemetry check; it sees a propeller that comes off or a motor that coasts down at once,
      and nothing of a motor that only lost efficiency, which the wrench residual finds.

A candidate that stands for ``persistence`` consecutive updates is declared failed (and never undeclared);
nothing is declared during the first ``warmup`` seconds, while the statistics settle. ``detections`` lists
(time [s], rotor index, which residual) for the run's metrics (detection time, false alarms).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mrctrl.airframe import Airframe
from mrctrl.conventions import N_QUATERNION_STATES, Q_QUAT, euler_state_to_quaternion_state, quaternion_to_rotation
from mrctrl.errors import InputError
from mrctrl.protocols import Telemetry

from .observer import DisturbanceObserver, ObserverConfig


@dataclass(frozen=True)
class DetectorConfig:
    """Settings of :class:`FailureDetector` (module docstring); all finite and > 0.

    Attributes
        sigma_factor: threshold in residual RMS (both residuals).
        persistence: consecutive updates a candidate must stand (an integer >= 1).
        warmup: seconds after the first update without declarations [s].
        statistics_time: time constant of the residual RMS and of the wrench baseline [s].
        observer_periods: the detector observer's time constants, in control periods.
        min_share: smallest share of a rotor's wrench the fit must find lost (a motor at 30 % efficiency
            loses 70 %).
        min_explained: share of |r|^2 the candidate's signature must explain.
        floor_share: the wrench threshold's floor, a share of the smallest rotor's hover signature.
        speed_floor: the rotor-speed threshold's floor, a share of omega_max.
        gate: after the warm-up, a sample enters the statistics (and the wrench baseline) only within ``gate``
            RMS: a failure building up slowly does not raise its own threshold.
    """

    sigma_factor: float = 8.0
    persistence: int = 3
    warmup: float = 0.5
    statistics_time: float = 1.0
    observer_periods: float = 3.0
    min_share: float = 0.3
    min_explained: float = 0.7
    floor_share: float = 0.25
    speed_floor: float = 0.12
    gate: float = 3.0

    def __post_init__(self) -> None:
        for name in ("sigma_factor", "warmup", "statistics_time", "observer_periods", "min_share", "min_explained",
                     "floor_share", "speed_floor", "gate"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise InputError(f"DetectorConfig.{name} must be a finite number > 0, got {v!r}")
        if isinstance(self.persistence, bool) or not isinstance(self.persistence, int) or self.persistence < 1:
            raise InputError(f"DetectorConfig.persistence must be an integer >= 1, got {self.persistence!r}")


@dataclass(frozen=True)
class Detection:
    """A declared rotor failure: ``time`` [s], ``index`` (0-based rotor), ``source`` ("wrench" or "speed")."""

    time: float
    index: int
    source: str

    @property
    def motor(self) -> int:
        """The motor number (1-based)."""
        return self.index + 1


class FailureDetector:
    """Declares rotor failures from the measurements (module docstring).

    Parameters
        airframe: the healthy vehicle.  period: the controller period [s] (the update interval).
        motor_model: the rotors lag as the airframe says (the observer and the speed residual model the lag).
        config: :class:`DetectorConfig`.
    """

    def __init__(self, airframe: Airframe, period: float, motor_model: bool = False,
                 config: DetectorConfig | None = None) -> None:
        self.airframe = airframe
        self.config = DetectorConfig() if config is None else config
        if not isinstance(self.config, DetectorConfig):
            raise InputError(f"config must be a DetectorConfig, got {type(self.config).__name__}")
        cfg = self.config
        tau = cfg.observer_periods * float(period)
        self.motor = airframe.motor if motor_model and airframe.motor is not None and not airframe.motor.ideal \
            else None
        self._observer = DisturbanceObserver(airframe, period, ObserverConfig(force_time_constant=tau,
                                                                              torque_time_constant=tau),
                                             motor_model=self.motor is not None)
        self._E = airframe.movement_matrix()
        arm = float(np.mean(np.linalg.norm(airframe.positions, axis=0)))
        self._scale = np.concatenate([np.full(3, 1.0 / airframe.weight), np.full(3, 1.0 / (airframe.weight * arm))])
        hover = np.full(airframe.n_rotors, airframe.weight / max(float(np.sum(self._E[2])), 1e-300))
        signatures = np.linalg.norm((self._E * hover) * self._scale[:, None], axis=0)
        self.wrench_floor = cfg.floor_share * float(np.min(signatures[signatures > 0]))
        """The wrench threshold's floor (normalised units, module docstring)."""
        self.reset()

    def reset(self) -> None:
        """Forget the statistics, the candidates and the declarations."""
        self._observer.reset()
        self._t0: float | None = None
        self._baseline = np.zeros(6)
        self._ms = 0.0  # mean square of the normalised wrench residual
        self._speed_ms: np.ndarray | None = None
        self._speed_model: np.ndarray | None = None
        self._speed_t: float | None = None
        self._streak: dict[tuple[str, int], int] = {}
        self._failed: set[int] = set()
        self._last_speed_candidate: int | None = None
        self.detections: list[Detection] = []

    @property
    def failed(self) -> tuple[int, ...]:
        """The rotors declared failed so far (0-based, sorted)."""
        return tuple(sorted(self._failed))

    @property
    def wrench_threshold(self) -> float:
        """The present wrench threshold (normalised units): ``sigma_factor`` x RMS, at least the floor."""
        return max(self.config.sigma_factor * math.sqrt(self._ms), self.wrench_floor)

    # ------------------------------------------------------------------ telemetry residual
    def observe_telemetry(self, t: float, telemetry: Any, command: np.ndarray | None) -> None:
        """Compare the measured rotor speeds with those ``command`` (omega^2, applied since the last call) gives
        through the motor lag."""
        if not isinstance(telemetry, Telemetry) or command is None:
            return
        speeds = np.asarray(telemetry.rotor_speed, dtype=float)
        if speeds.shape != (self.airframe.n_rotors,) or not np.all(np.isfinite(speeds)):
            return
        target = np.sqrt(np.maximum(np.asarray(command, dtype=float), 0.0))
        tt = float(telemetry.t)
        if self._speed_model is None or self._speed_t is None:
            self._speed_model, self._speed_t = speeds.copy(), tt
            return
        h = tt - self._speed_t
        if h <= 0:
            return
        if self.motor is not None:
            tau = np.where(target > self._speed_model, self.motor.time_constant_up, self.motor.time_constant_down)
            self._speed_model = target + (self._speed_model - target) * np.exp(-h / tau)
        else:
            self._speed_model = target
        self._speed_t = tt
        residual = (speeds - self._speed_model) / self.airframe.omega_max
        cfg = self.config
        if self._speed_ms is None:
            self._speed_ms = np.zeros_like(residual)
        threshold = np.maximum(cfg.sigma_factor * np.sqrt(self._speed_ms), cfg.speed_floor)
        off = np.abs(residual) > threshold
        off[list(self._failed)] = False
        candidate = int(np.argmax(np.where(off, np.abs(residual) / threshold, 0.0))) if off.any() else None
        gate = (residual**2 <= (cfg.gate * cfg.gate) * self._speed_ms) | self._warming(tt)
        a = 1.0 - math.exp(-h / cfg.statistics_time)
        self._speed_ms = np.where(gate, self._speed_ms + a * (residual**2 - self._speed_ms), self._speed_ms)
        self._last_speed_candidate = candidate
        self._tally("speed", candidate, tt)

    # ------------------------------------------------------------------ wrench residual
    def update(self, t: float, state: Any, command: np.ndarray | None) -> tuple[int, ...]:
        """Take the measured ``state`` (13 quaternion or 12 Euler) at ``t`` [s], ``command`` the omega^2 applied
        since the previous update; returns the rotors declared failed so far (0-based)."""
        x = np.asarray(state, dtype=float).ravel()
        if x.shape == (12,):
            x = euler_state_to_quaternion_state(x)
        if x.shape != (N_QUATERNION_STATES,) or not np.all(np.isfinite(x)):
            return self.failed
        if self._t0 is None:
            self._t0 = float(t)
        u = None if command is None else np.array(command, dtype=float)
        if u is not None:
            u[list(self._failed)] = 0.0  # a declared loss is explained, so that a second one stands out
        d = self._observer.update(t, x, u)
        if u is None:
            return self.failed
        R = np.asarray(quaternion_to_rotation(x[Q_QUAT] / np.linalg.norm(x[Q_QUAT])), dtype=float)
        r = (np.concatenate([R.T @ d[:3], d[3:]]) - self._baseline) * self._scale
        cfg = self.config
        size = float(r @ r)
        candidate = None
        if size > self.wrench_threshold**2:
            s = (self._E * np.maximum(u, 0.0)) * self._scale[:, None]  # (6, n) normalised signatures
            norms = np.sum(s * s, axis=0)
            share = np.where(norms > 0, -(s.T @ r) / np.maximum(norms, 1e-300), 0.0)
            explained = np.where(share > 0, share**2 * norms / size, 0.0)
            explained[list(self._failed)] = 0.0
            best = int(np.argmax(explained))
            if share[best] >= cfg.min_share and explained[best] >= cfg.min_explained:
                candidate = best
        if size <= cfg.gate * cfg.gate * self._ms or self._warming(float(t)):
            h = self._observer.period
            a = 1.0 - math.exp(-h / cfg.statistics_time)
            self._ms += a * (size - self._ms)
            self._baseline += a * (r / self._scale)
        self._tally("wrench", candidate, float(t))
        return self.failed

    def _warming(self, t: float) -> bool:
        return self._t0 is None or t - self._t0 < self.config.warmup

    def _tally(self, source: str, candidate: int | None, t: float) -> None:
        """Count the candidate's streak and declare it once it has stood ``persistence`` updates."""
        for key in [k for k in self._streak if k[0] == source and k[1] != candidate]:
            del self._streak[key]
        if candidate is None or candidate in self._failed:
            return
        key = (source, candidate)
        self._streak[key] = self._streak.get(key, 0) + 1
        if self._warming(t):
            return
        if self._streak[key] >= self.config.persistence:
            self._failed.add(candidate)
            self.detections.append(Detection(float(t), candidate, source))
            self._streak.clear()
