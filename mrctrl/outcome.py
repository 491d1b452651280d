"""How a run ended, told truthfully: :class:`Outcome` and the rules that decide it (:class:`OutcomeRules`).

A run that lost the vehicle, fell back most of the time or missed its deadlines must say so. The outcome of a
closed-loop run (``mrctrl track``, ``mrctrl simulate``, campaigns) is, in this order:

============== ========= =======================================================================================
outcome        severity  when
============== ========= =======================================================================================
crashed        failed    a hard touchdown or tipping over on the ground (:mod:`mrctrl.ground`), or z below a
                         ground without contact
lost           failed    the rotors left after the run's failures (propellers off, motors coasting) cannot hold
                         the vehicle up at any attitude (no static equilibrium within their limits,
                         :func:`mrctrl.capability.static_hover`): it falls, whatever the thresholds and the
                         ground
diverged       failed    a state became non-finite or left the divergence bounds
controller_err failed    the controller raised or returned something that is not a finite command
battery_empty  failed    the battery reached its cut-off voltage (:mod:`mrctrl.battery`)
tracking_lost  failed    the position error exceeded ``lost_threshold`` (default 1 m) at some instant
degraded       degraded  completed, but the controller fell back on more than ``degraded_fraction`` (default 5 %)
                         of its steps, or, with the ``measured`` delay, missed more than that fraction of its
                         deadlines (a solve longer than the control period), or a working rotor sat at a speed
                         limit more than ``saturation_limit`` (75 %) of the time, or the rotor speeds swung
                         faster than ``activity_limit`` (RMS rate over omega_max, :func:`activity_limit`: a
                         limit cycle)
landed         ok        none of the above, and the run ended with the vehicle on the ground after soft touchdowns
completed      ok        none of the above, in the air
============== ========= =======================================================================================

Exit codes of the commands (:data:`EXIT_CODES`): 0 completed, 3 degraded, 4 failed (2 is bad input).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .capability.hover import static_hover
from .errors import InputError
from .results import Severity, Status
from .simulation import ExitStatus, SimulationResult
from .validation import positive


class Outcome(Status):
    """How a run ended (table in :mod:`mrctrl.outcome`)."""

    COMPLETED = ("completed", Severity.OK)
    LANDED = ("landed", Severity.OK)
    DEGRADED = ("degraded", Severity.DEGRADED)
    TRACKING_LOST = ("tracking_lost", Severity.FAILED)
    CRASHED = ("crashed", Severity.FAILED)
    LOST = ("lost", Severity.FAILED)
    DIVERGED = ("diverged", Severity.FAILED)
    CONTROLLER_ERROR = ("controller_error", Severity.FAILED)
    BATTERY_EMPTY = ("battery_empty", Severity.FAILED)


EXIT_CODES: dict[Severity, int] = {Severity.OK: 0, Severity.DEGRADED: 3, Severity.FAILED: 4}
"""Exit code of ``mrctrl track`` / ``simulate`` per outcome severity (2 is reserved for bad input)."""

_FROM_EXIT = {ExitStatus.CRASHED: Outcome.CRASHED, ExitStatus.NON_FINITE: Outcome.DIVERGED,
              ExitStatus.DIVERGED: Outcome.DIVERGED, ExitStatus.CONTROLLER_ERROR: Outcome.CONTROLLER_ERROR,
              ExitStatus.BATTERY_EMPTY: Outcome.BATTERY_EMPTY}


SATURATION_LIMIT: float = 0.75
"""Default share of the run with a working rotor at a speed limit above which a completed run is degraded."""
ACTIVITY_SLEW_SHARE: float = 1.0 / 3.0
"""The default actuator-activity limit is this share of ``1 / tau_m`` (``tau_m`` the airframe's slower motor time
constant, :attr:`mrctrl.propulsion.MotorDynamics.time_constant`): 5.6 /s with the default 30/60 ms motors, between
the 7.3 /s RMS of a full-range bang-bang of every rotor at 3.5 Hz through them and the at most 3.9 /s measured in
flights in moderate turbulence on the realistic plant."""
DEFAULT_ACTIVITY_LIMIT: float = 5.0
"""The actuator-activity limit [1/s] of an airframe that gives no motor dynamics."""


def activity_limit(airframe: Any) -> float:
    """The default limit [1/s] on the rotor-speed RMS rate (normalised by omega_max) of ``airframe``:
    :data:`ACTIVITY_SLEW_SHARE` / tau_m (the slower motor time constant), or :data:`DEFAULT_ACTIVITY_LIMIT` without
    motor dynamics."""
    motor = getattr(airframe, "motor", None)
    if motor is None or motor.ideal:
        return DEFAULT_ACTIVITY_LIMIT
    return ACTIVITY_SLEW_SHARE / motor.time_constant


@dataclass(frozen=True)
class OutcomeRules:
    """The thresholds of the outcome: ``lost_threshold`` [m] on the position error, ``degraded_fraction`` of
    control steps that fell back or (measured delay) missed their deadline, ``saturation_limit`` the share of
    the run with a working rotor at a speed limit and ``activity_limit`` [1/s] the RMS rate of the rotor speeds
    (normalised by omega_max; None: :func:`activity_limit` of the airframe) above which a completed run is
    degraded (the rotors limit-cycle or sit on their limits: the tracking numbers are not those of a
    controller in control)."""

    lost_threshold: float = 1.0
    degraded_fraction: float = 0.05
    saturation_limit: float = SATURATION_LIMIT
    activity_limit: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "lost_threshold", positive("OutcomeRules.lost_threshold [m]", self.lost_threshold))
        frac = positive("OutcomeRules.degraded_fraction", self.degraded_fraction, allow_zero=True)
        if frac >= 1:
            raise InputError(f"OutcomeRules.degraded_fraction must be < 1, got {frac!r}")
        object.__setattr__(self, "degraded_fraction", frac)
        sat = positive("OutcomeRules.saturation_limit", self.saturation_limit)
        if sat > 1:
            raise InputError(f"OutcomeRules.saturation_limit must be a share of the run in (0, 1], got {sat!r}")
        object.__setattr__(self, "saturation_limit", sat)
        if self.activity_limit is not None:
            object.__setattr__(self, "activity_limit", positive("OutcomeRules.activity_limit [1/s]",
                                                                self.activity_limit))


def run_outcome(sim: SimulationResult, position_error: np.ndarray | None = None, *, fallback_fraction: float = 0.0,
                deadline_miss_fraction: float = 0.0, rules: OutcomeRules | None = None,
                saturation_fraction: float = 0.0, rotor_rate_rms: float = 0.0,
                oscillation_hz: float | None = None) -> tuple[Outcome, str]:
    """The outcome of ``sim`` and the reason in words (module docstring). ``position_error`` (N,) [m] against
    the reference, when there is one; the fallback and deadline fractions are of the control steps. Deadline
    misses count only when the run's delay is ``measured`` (otherwise the solve time did not affect the plant).
    ``saturation_fraction`` (of the run) and ``rotor_rate_rms`` [1/s], with its dominant ``oscillation_hz``
    [Hz]: the actuator activity (:class:`OutcomeRules`)."""
    r = rules or OutcomeRules()
    if sim.status in _FROM_EXIT:
        return _FROM_EXIT[sim.status], sim.message
    lost = _cannot_fly(sim)
    if lost:
        return Outcome.LOST, lost
    reasons = []
    if fallback_fraction > r.degraded_fraction:
        reasons.append(f"{100 * fallback_fraction:.3g} % of the control steps fell back")
    if position_error is not None and position_error.size:
        worst = float(np.max(position_error))
        if worst > r.lost_threshold:
            k = int(np.argmax(position_error > r.lost_threshold))
            why = (f"position error reached {worst:.4g} m, above the {r.lost_threshold:g} m threshold first at "
                   f"t = {sim.t[k]:.4g} s")
            return Outcome.TRACKING_LOST, "; ".join([why, *reasons])
    if sim.delay.kind == "measured" and deadline_miss_fraction > r.degraded_fraction:
        reasons.append(f"{100 * deadline_miss_fraction:.3g} % of the solves missed their deadline")
    if reasons:
        reasons[-1] += f" (more than {100 * r.degraded_fraction:g} %)"
    if saturation_fraction > r.saturation_limit:
        reasons.append(f"a rotor was at a speed limit {100 * saturation_fraction:.3g} % of the time (more than "
                       f"{100 * r.saturation_limit:g} %)")
    limit = activity_limit(sim.airframe) if r.activity_limit is None else r.activity_limit
    if rotor_rate_rms > limit:
        tone = "" if oscillation_hz is None else f", dominant {oscillation_hz:.3g} Hz"
        reasons.append(f"the rotor speeds swung at {rotor_rate_rms:.3g} omega_max/s RMS{tone} (more than "
                       f"{limit:.3g}: a limit cycle, not control)")
    if reasons:
        return Outcome.DEGRADED, f"{'landed' if sim.status is ExitStatus.LANDED else 'completed'}, but " \
            + " and ".join(reasons)
    if sim.status is ExitStatus.LANDED:
        return Outcome.LANDED, sim.message
    return Outcome.COMPLETED, sim.message


_THRUSTLESS_MODES = ("off", "coast")  # a stuck or weakened motor still gives thrust: not counted


def _cannot_fly(sim: SimulationResult) -> str:
    """Why the vehicle of ``sim`` was lost by its rotor failures (empty: it was not): the rotors without thrust by
    the end of the run leave no static equilibrium at any attitude (an intrinsic check: no threshold, no ground
    needed)."""
    t_end = float(sim.t[-1]) if len(sim.t) else 0.0
    events = sorted((ev for ev in sim.failures if ev.mode in _THRUSTLESS_MODES and ev.time <= t_end),
                    key=lambda ev: ev.time)
    gone: list[int] = []
    for ev in events:
        idx = ev.motor - 1
        if idx in gone or idx in sim.airframe.failed_rotors:
            continue
        gone.append(idx)
        failed = sim.airframe.with_failed_rotors(gone)
        if len(failed.failed_rotors) >= failed.n_rotors or not static_hover(failed).equilibrium:
            z = sim.position[:, 2] if len(sim.t) else np.zeros(1)
            k = int(np.searchsorted(sim.t, ev.time))
            fall = float(z[min(k, z.size - 1)] - z[-1])
            motors = ", ".join(str(i + 1) for i in gone)
            return (f"the vehicle was lost at t = {ev.time:.4g} s: with rotor(s) {motors} without thrust the others "
                    f"cannot hold it up at any attitude (it fell {fall:.4g} m by the end)")
    return ""


def exit_code(outcome: Outcome) -> int:
    """The command's exit code for ``outcome`` (:data:`EXIT_CODES`)."""
    return EXIT_CODES[outcome.severity]


def warning_line(outcome: Outcome, reason: str) -> str | None:
    """The one-line warning a command prints for an outcome that is not ``completed`` (None otherwise)."""
    if outcome.severity is Severity.OK:
        return None
    return f"mrctrl: warning: run {outcome.value}: {reason}"


def describe(outcome: Outcome, reason: str) -> dict[str, Any]:
    """``{"outcome", "severity", "outcome_reason"}`` for a JSON document."""
    return {"outcome": outcome.value, "severity": outcome.severity.value, "outcome_reason": reason}
