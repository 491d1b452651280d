"""Closed-loop metrics users compare (:class:`TrackingMetrics`, written to ``metrics.json``).

::

    position_rmse [m], max_position_error [m]: |p - p_ref| over every plant sample;
    attitude_rmse [rad], max_attitude_error [rad]: the rotation angle of R_target^T R (frame independent) over
        every plant sample, against the attitude the controllers target
        (:func:`controllers.targets.attitude_target`): the reference attitude on a full-pose vehicle, the
        banked attitude that vectors the thrust along the required force on one that cannot hold it (a flat
        hexarotor in a turn or in wind);
    reference_attitude_rmse [rad], max_reference_attitude_error [rad]: the same angle against the reference's
        own attitude (level at the reference yaw): how far from level a vehicle flew (equal to the two above on
        a full-pose vehicle; None in a metrics file written before they existed);
    saturation_time [s], saturation_fraction: time with at least one working rotor at its speed limit
        (within 0.1 % of the omega^2 range; a rotor that failed mid-flight is not working from its failure on);
    solve_time_median / _p95 / _p99 / _max [s]: CPU time of the controller steps (the simulating thread's,
        :attr:`mrctrl.simulation.SimulationResult.controller_log`): what the controller computed, the same on
        a loaded machine as on a quiet one;
    step_wall_time_median / _p99 [s]: the same steps' wall-clock time, which machine load lengthens (kept for
        comparison; no outcome depends on it);
    deadline_misses: control steps whose solve time exceeded the control period (with the ``measured`` delay:
        the solves the simulator found late, whose command was dropped); deadline_miss_fraction;
    fallbacks: control steps that applied a fallback command; fallback_fraction; control_steps;
    outcome, outcome_reason: how the run ended (:mod:`mrctrl.outcome`: completed, landed, degraded,
    tracking_lost, crashed, lost, diverged, controller_error, battery_empty), with the thresholds of the scenario;
    detection_time [s]: with a failure detector (``failure_detection = "detect"``), the time from the first
        rotor failure to its declaration (None: no detector, no failure, or never declared);
    false_detections: the detector's declarations of a rotor that had not failed, or before it failed
        (:func:`detection_metrics`);
    rotor_rate_rms [1/s]: RMS over the run and the working rotors of d omega / dt / omega_max (actual speeds, one
        control period apart),
        rotor_oscillation_hz [Hz]: the dominant frequency (>= 0.5 Hz) of their speed fluctuations
        (:func:`actuator_activity`); above the outcome rules' limit the run is degraded (a limit cycle).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from mrctrl.airframe import Airframe
from mrctrl.conventions import euler_to_quaternion
from mrctrl.outcome import Outcome, OutcomeRules, run_outcome
from mrctrl.results import json_safe
from mrctrl.simulation import SimulationResult

SATURATION_MARGIN = 1e-3  # fraction of the omega^2 range counted as "at the limit"

METRIC_UNITS: dict[str, str] = {
    "position_rmse": "m", "max_position_error": "m", "attitude_rmse": "rad", "max_attitude_error": "rad",
    "saturation_time": "s", "saturation_fraction": "1", "solve_time_median": "s", "solve_time_p95": "s",
    "solve_time_p99": "s", "solve_time_max": "s", "step_wall_time_median": "s", "step_wall_time_p99": "s",
    "deadline_misses": "count", "deadline_miss_fraction": "1",
    "fallbacks": "count", "fallback_fraction": "1", "control_steps": "count", "duration": "s", "control_period": "s",
    "detection_time": "s", "false_detections": "count", "rotor_rate_rms": "1/s", "rotor_oscillation_hz": "Hz",
    "reference_attitude_rmse": "rad", "max_reference_attitude_error": "rad",
}
"""The unit of every metric of :class:`TrackingMetrics` (and of ``metrics.json``), by name ("1": a fraction)."""
TIMING_METRICS: frozenset[str] = frozenset({"solve_time_median", "solve_time_p95", "solve_time_p99", "solve_time_max",
                                            "step_wall_time_median", "step_wall_time_p99"})
"""The metrics that are timings of this machine (they differ between two runs of the same scenario; every other
metric, the deadline misses included, is the same on a loaded machine, :mod:`mrctrl.simulation`)."""


@dataclass(frozen=True)
class TrackingMetrics:
    """Closed-loop metrics (units in :data:`METRIC_UNITS`)."""

    position_rmse: float
    max_position_error: float
    attitude_rmse: float
    max_attitude_error: float
    saturation_time: float
    saturation_fraction: float
    solve_time_median: float
    solve_time_p95: float
    solve_time_p99: float
    solve_time_max: float
    step_wall_time_median: float
    step_wall_time_p99: float
    deadline_misses: int
    deadline_miss_fraction: float
    fallbacks: int
    fallback_fraction: float
    control_steps: int
    duration: float
    control_period: float
    completed: bool
    exit_status: str
    outcome: str
    outcome_reason: str
    detection_time: float | None = None
    false_detections: int = 0
    rotor_rate_rms: float = 0.0
    rotor_oscillation_hz: float | None = None
    reference_attitude_rmse: float | None = None
    max_reference_attitude_error: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """Strict-JSON dict (the ``metrics`` of ``metrics.json``; NaN solve times, e.g. of a run without control
        steps, become null)."""
        return json_safe(dataclasses.asdict(self))

    @property
    def run_outcome(self) -> Outcome:
        """The outcome as an :class:`~mrctrl.outcome.Outcome`."""
        return Outcome(self.outcome)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrackingMetrics:
        """The inverse of :meth:`to_dict` (null solve times become NaN); InputError naming a missing field."""
        from mrctrl.errors import InputError

        names = [f.name for f in dataclasses.fields(cls)]
        optional = {f.name for f in dataclasses.fields(cls) if f.default is not dataclasses.MISSING}
        missing = [n for n in names if n not in data and n not in optional]
        if missing:
            raise InputError(f"tracking metrics lack the field(s) {missing}")
        nullable = {f.name for f in dataclasses.fields(cls) if f.default is None}  # None stays None
        return cls(**{n: (float("nan") if data[n] is None and n not in nullable else data[n]) for n in names
                      if n in data})


def detection_metrics(detections: Any, failures: Any) -> tuple[float | None, int]:
    """(detection_time [s], false_detections) of a detector's declarations (objects with ``time``, ``index``)
    against the run's failures (``time``, ``index``): the first failure's delay to its declaration, None when it
    has none (or there is no failure); and the declarations that match no failure that had happened."""
    failed_at = {}
    for ev in failures:
        failed_at.setdefault(int(ev.index), float(ev.time))
    false = sum(1 for d in detections if int(d.index) not in failed_at or d.time < failed_at[int(d.index)] - 1e-9)
    if not failed_at:
        return None, false
    first = min(failed_at, key=lambda i: failed_at[i])
    start = failed_at[first]
    hits = [d.time - start for d in detections if int(d.index) == first and d.time >= start - 1e-9]
    return (float(min(hits)) if hits else None), false


def attitude_error_angle(quaternions: np.ndarray, reference_euler: np.ndarray) -> np.ndarray:
    """Rotation angle [rad] of R_ref^T R for quaternions (M, 4) [qw, qx, qy, qz] and reference ZYX angles (M, 3)."""
    q = np.asarray(quaternions, dtype=float)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    qr = euler_to_quaternion(reference_euler)
    dot = np.abs(np.sum(q * qr, axis=1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def saturation_mask(omega_squared: np.ndarray, airframe: Airframe, failed: np.ndarray | None = None) -> np.ndarray:
    """(M,) True where at least one working rotor is within SATURATION_MARGIN of a speed limit. ``failed``:
    (M, n) True where a rotor has failed mid-flight (it is not working from then on: a stopped rotor that has
    failed is not a saturated one)."""
    lo, hi = airframe.rotor_limits()
    working = np.broadcast_to(hi > 0, omega_squared.shape)
    if failed is not None:
        working = working & ~np.asarray(failed, dtype=bool)
    span = hi - lo
    u = omega_squared
    at_limit = (u >= hi - SATURATION_MARGIN * span) | (u <= lo + SATURATION_MARGIN * span)
    return np.any(at_limit & working, axis=1)


def actuator_activity(sim: SimulationResult, period: float | None = None) -> tuple[float, float | None]:
    """(RMS rate [1/s], dominant frequency [Hz] or None) of the rotor speeds of ``sim`` over omega_max, over the
    rotors that work for the whole run (a failing rotor's stop is not activity): the RMS of the rate between
    samples ``period`` [s] apart (the control period: on a plant without motor lag the speed steps at every
    command, and its plant-step difference would measure the step size, not the motion; None: every sample),
    and the peak at or above 0.5 Hz of the Hann-windowed power spectrum of the speeds less their means, summed
    over the rotors."""
    lo, hi = sim.airframe.rotor_limits()
    failing = {ev.index for ev in sim.failures}
    keep = [i for i in range(len(hi)) if hi[i] > 0 and i not in failing]
    w = np.asarray(sim.rotor_speed, dtype=float)[:, keep] / sim.airframe.omega_max
    t = np.asarray(sim.t, dtype=float)
    if w.shape[0] < 3 or not keep:
        return 0.0, None
    stride = 1 if period is None else max(int(round(float(period) / float(np.median(np.diff(t))))), 1)
    ws, ts = w[::stride], t[::stride]
    rms = float(np.sqrt(np.mean((np.diff(ws, axis=0) / np.diff(ts)[:, None]) ** 2))) if ws.shape[0] > 1 else 0.0
    x = w - w.mean(axis=0)
    spectrum = np.sum(np.abs(np.fft.rfft(x * np.hanning(x.shape[0])[:, None], axis=0)) ** 2, axis=1)
    freq = np.fft.rfftfreq(x.shape[0], d=float(np.median(np.diff(t))))
    band = freq >= 0.5
    if not band.any() or not np.any(spectrum[band] > 0):
        return rms, None
    return rms, float(freq[band][int(np.argmax(spectrum[band]))])


def failed_rotor_mask(sim: SimulationResult) -> np.ndarray:
    """(M, n) True where a rotor of ``sim`` has failed (from its failure time on)."""
    failed = np.zeros(np.shape(sim.omega_squared), dtype=bool)
    for ev in sim.failures:
        failed[np.asarray(sim.t) >= ev.time - 1e-12, ev.index] = True
    return failed


def compute_metrics(sim: SimulationResult, reference_position: np.ndarray, reference_euler: np.ndarray,
                    control_period: float, rules: OutcomeRules | None = None,
                    target_euler: np.ndarray | None = None
                    ) -> tuple[TrackingMetrics, np.ndarray, np.ndarray, np.ndarray]:
    """Metrics of a closed-loop run against the reference sampled on ``sim.t``, and its outcome by ``rules``.
    ``target_euler`` (M, 3) [rad]: the attitude the controllers target there
    (:func:`controllers.targets.attitude_target`); None: the reference's own.

    Returns (metrics, position error (M,) [m], attitude error (M,) against the target [rad], solve times (K,)
    [s]).
    """
    pos_err = np.linalg.norm(sim.position - reference_position, axis=1)
    ref_att_err = attitude_error_angle(sim.quaternion, reference_euler)
    att_err = ref_att_err if target_euler is None else attitude_error_angle(sim.quaternion, target_euler)
    dt = np.diff(sim.t)
    sat = saturation_mask(sim.omega_squared, sim.airframe, failed_rotor_mask(sim))[:-1]
    duration = float(sim.t[-1] - sim.t[0])
    sat_time = float(np.sum(dt[sat]))
    log = sim.controller_log
    solve = np.array([float(e["solve_time"]) for e in log if "solve_time" in e], dtype=float)
    wall = np.array([float(e["wall_time"]) for e in log if "wall_time" in e], dtype=float)
    fallbacks = int(sum(bool(e.get("fallback", False)) for e in log))
    if sim.delay.kind == "measured":
        misses = int(sum(bool(e.get("late", False)) for e in log))
    else:
        misses = int(np.sum(solve > control_period))
    steps = len(log)
    miss_fraction = misses / steps if steps else 0.0
    fallback_fraction = fallbacks / steps if steps else 0.0
    rate_rms, tone = actuator_activity(sim, control_period)
    saturation = sat_time / duration if duration > 0 else 0.0
    outcome, reason = run_outcome(sim, pos_err, fallback_fraction=fallback_fraction,
                                  deadline_miss_fraction=miss_fraction, rules=rules, saturation_fraction=saturation,
                                  rotor_rate_rms=rate_rms, oscillation_hz=tone)
    pct = (lambda p: float(np.percentile(solve, p))) if solve.size else (lambda p: float("nan"))
    metrics = TrackingMetrics(
        position_rmse=float(np.sqrt(np.mean(pos_err**2))),
        max_position_error=float(np.max(pos_err)),
        attitude_rmse=float(np.sqrt(np.mean(att_err**2))),
        max_attitude_error=float(np.max(att_err)),
        saturation_time=sat_time,
        saturation_fraction=saturation,
        solve_time_median=pct(50), solve_time_p95=pct(95), solve_time_p99=pct(99),
        solve_time_max=float(np.max(solve)) if solve.size else float("nan"),
        step_wall_time_median=float(np.percentile(wall, 50)) if wall.size else float("nan"),
        step_wall_time_p99=float(np.percentile(wall, 99)) if wall.size else float("nan"),
        deadline_misses=misses,
        deadline_miss_fraction=miss_fraction,
        fallbacks=fallbacks,
        fallback_fraction=fallback_fraction,
        control_steps=steps,
        duration=duration,
        control_period=float(control_period),
        completed=bool(sim.completed),
        exit_status=sim.status.value,
        outcome=outcome.value,
        outcome_reason=reason,
        rotor_rate_rms=rate_rms,
        rotor_oscillation_hz=tone,
        reference_attitude_rmse=float(np.sqrt(np.mean(ref_att_err**2))),
        max_reference_attitude_error=float(np.max(ref_att_err)),
    )
    return metrics, pos_err, att_err, solve
