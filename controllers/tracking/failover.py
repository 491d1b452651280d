"""Telling a controller about a rotor failure: :class:`FailoverController` switches, at given times, from the
controller built for the healthy airframe to controllers built for the airframe with the failed rotors."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from mrctrl.errors import InputError


class FailoverController:
    """A :class:`~mrctrl.protocols.Controller` that runs ``healthy`` until the first switch time [s], then each
    controller of ``switches`` ((time, controller), increasing times) from its time on. ``notes``: failures
    that could not be acted on (no controller could be built), reported in the run's message, followed by the
    ``notes`` of the controllers themselves (what they do differently from their configuration)."""

    def __init__(self, healthy: Any, switches: Sequence[tuple[float, Any]], notes: Sequence[str] = ()) -> None:
        self.stages = [(float("-inf"), healthy), *((float(t), c) for t, c in switches)]
        times = [t for t, _ in self.stages]
        if times != sorted(times):
            raise InputError(f"FailoverController: switch times must increase, got {times[1:]}")
        for _, c in self.stages:
            if abs(float(c.period) - float(healthy.period)) > 1e-12:
                raise InputError("FailoverController: every controller must have the healthy one's period")
        self.period = float(healthy.period)
        own = [n for _, c in self.stages for n in getattr(c, "notes", ())]  # e.g. an NMPC's terminal weight
        self.notes = tuple(dict.fromkeys([*notes, *own]))
        self.active = healthy

    def observe_telemetry(self, t: float, telemetry: Any) -> None:
        """Hand the telemetry to every controller that takes it (the one active next needs its filters warm)."""
        for _, controller in self.stages:
            observe = getattr(controller, "observe_telemetry", None)
            if observe is not None:
                observe(t, telemetry)

    def step(self, t: float, state: Any) -> Any:
        """The step of the controller active at ``t`` (the last whose switch time has come)."""
        for start, controller in self.stages:
            if t >= start - 1e-12:
                self.active = controller
        return self.active.step(t, state)
