"""Telling a controller about a rotor failure: :class:`FailoverController` switches from the controller built
for the healthy airframe to the one built for the airframe with the failed rotors, when an oracle says so (a
given time) or when its :class:`~controllers.failure_detection.FailureDetector` declares the loss.

The replacements form a schedule built with the controller, before the flight: one controller per set of
failed rotors (every single loss when a detector decides, the told sequence with an oracle). Each is built
about the core's post-failure trim (:attr:`mrctrl.capability.Capability.flight_trim`): the LQR's gains, the
SE(3) law's force axis and the NMPC's model are ready when the failure comes, and the switch itself costs
nothing. The NMPCs of the damaged vehicle share the healthy one's compiled step, each with its own configuration
(:meth:`controllers.mpc.nmpc.NMPC.for_failed_rotors`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from mrctrl.errors import InputError


class FailoverController:
    """A :class:`~mrctrl.protocols.Controller` that runs ``healthy`` until rotors are known failed, then the
    controller ``schedule[failed]`` (failed: the sorted tuple of 0-based rotor indices known so far).

    Parameters
        healthy: the controller of the healthy airframe.
        schedule: {failed rotors (sorted tuple): controller}; a failure set without an entry keeps the
            controller that runs (and says so in ``notes``), as does one whose entry is None (no controller
            could be built; the caller's ``notes`` say why).
        told: (time [s], rotor index) pairs: the oracle's announcements (a failure told ``detection_delay``
            after it happens).
        detector: a :class:`~controllers.failure_detection.FailureDetector` whose declarations count as well.
        notes: failures that could not be acted on, reported in the run's message, followed by the ``notes`` of
            the controllers themselves.
    """

    def __init__(self, healthy: Any, schedule: Mapping[tuple[int, ...], Any] | None = None,
                 told: Sequence[tuple[float, int]] = (), detector: Any = None, notes: Sequence[str] = ()) -> None:
        self.healthy = healthy
        self.schedule = {tuple(sorted(int(i) for i in k)): c for k, c in dict(schedule or {}).items()}
        for c in [c for c in self.schedule.values() if c is not None]:
            if abs(float(c.period) - float(healthy.period)) > 1e-12:
                raise InputError("FailoverController: every controller must have the healthy one's period")
        self.told = tuple(sorted((float(t), int(i)) for t, i in told))
        self.detector = detector
        self.period = float(healthy.period)
        self._controllers = [healthy, *(c for c in self.schedule.values() if c is not None)]
        own = [n for c in self._controllers for n in getattr(c, "notes", ())]
        self._notes = list(dict.fromkeys([*notes, *own]))
        self.active = healthy
        self.known: tuple[int, ...] = ()
        self.switches: list[tuple[float, tuple[int, ...]]] = []
        """(time [s], failed rotors) of every switch made."""
        self._last_command: np.ndarray | None = None

    @property
    def notes(self) -> tuple[str, ...]:
        """What the run should say about the failover (failures not acted on, the controllers' own notes)."""
        return tuple(self._notes)

    @property
    def detections(self) -> list[Any]:
        """The detector's declarations (:class:`~controllers.failure_detection.Detection`), [] without one."""
        return [] if self.detector is None else list(self.detector.detections)

    def reset(self) -> None:
        """Back to the healthy controller (and reset every controller and the detector)."""
        self.active, self.known, self.switches, self._last_command = self.healthy, (), [], None
        for c in self._controllers:
            if callable(getattr(c, "reset", None)):
                c.reset()
        if self.detector is not None:
            self.detector.reset()

    def observe_telemetry(self, t: float, telemetry: Any) -> None:
        """Hand the telemetry to the detector and to every controller that takes it (the one active next needs
        its filters warm)."""
        if self.detector is not None:
            self.detector.observe_telemetry(t, telemetry, self._last_command)
        for controller in self._controllers:
            observe = getattr(controller, "observe_telemetry", None)
            if observe is not None:
                observe(t, telemetry)

    def step(self, t: float, state: Any) -> Any:
        """The step of the controller for the failures known at ``t``."""
        failed = set(self.known)
        failed.update(i for start, i in self.told if t >= start - 1e-12)
        if self.detector is not None:
            failed.update(self.detector.update(t, state, self._last_command))
        known = tuple(sorted(failed))
        if known != self.known:
            self.known = known
            nxt = self.schedule.get(known)
            if nxt is None and known not in self.schedule:
                note = (f"no controller for the loss of motor(s) {[i + 1 for i in known]} in the schedule; the "
                        "failure is not acted on")
                if note not in self._notes:
                    self._notes.append(note)
            elif nxt is not None:
                self.active = nxt
                self.switches.append((float(t), known))
                begin = getattr(nxt, "start_transition", None)
                if callable(begin):  # the tilted trim attitude is blended in, not stepped to
                    begin(float(t))
        out = self.active.step(t, state)
        u = getattr(out, "omega_squared", out)
        self._last_command = np.array(u, dtype=float).ravel() if u is not None else None
        return out
