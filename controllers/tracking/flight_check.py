"""Flight verification of rotor-loss tolerance: :func:`fly_losses` flies an airframe through every single loss the
analysis says it survives, and reports which losses fly (:class:`FlightCheck`).

The analysis certifies a loss when a static hover strictly inside the rotor limits remains
(:attr:`mrctrl.capability.Capability.rotor_failures`, status ``level`` or ``tilted``); a ``marginal`` or
``none`` loss is never flown and never verified. Each certified loss is flown: hover, the rotor stops at
``failure_time`` and the controller is told ``detection_delay`` later, light Dryden turbulence, on every plant of
``plants``, with every controller of ``controllers`` and every seed of ``seeds``. A loss is *flight-verified*
when every one of its runs completes with a maximum position error within the plant's limit (``limits``, by
default 0.3 m on the ideal plant and 0.5 m on the realistic one, the acceptance lines of issue 20); otherwise
``problems`` lists the runs that did not, with their outcome.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from mrctrl.airframe import Airframe
from mrctrl.capability import capability
from mrctrl.errors import InputError
from mrctrl.plant import RotorFailureEvent
from mrctrl.progress import progress as progress_bar

DEFAULT_LIMITS: dict[str, float] = {"ideal": 0.3, "realistic": 0.5}
"""Largest maximum position error [m] of a verified loss's runs, per plant."""


@dataclass(frozen=True)
class LossFlights:
    """The flights of one loss: ``motor`` (1-based), ``status`` (the analysis' HoverStatus value), ``runs``,
    ``completed`` (within the limit), ``worst_max_error`` [m] (NaN when not flown), ``verified`` and ``problems``
    (one phrase per run that did not complete within its limit)."""

    motor: int
    status: str
    runs: int
    completed: int
    worst_max_error: float
    verified: bool
    problems: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (a NaN error becomes None)."""
        return {"motor": self.motor, "status": self.status, "runs": self.runs, "completed": self.completed,
                "worst_max_error_m": None if math.isnan(self.worst_max_error) else self.worst_max_error,
                "verified": self.verified, "problems": list(self.problems)}


@dataclass(frozen=True)
class FlightCheck:
    """What :func:`fly_losses` found: ``airframe`` (name), ``losses`` (one :class:`LossFlights` per rotor, in
    motor order) and the ``settings`` flown."""

    airframe: str
    losses: tuple[LossFlights, ...]
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def claimed(self) -> tuple[int, ...]:
        """The motors whose loss the analysis says the vehicle survives."""
        return tuple(f.motor for f in self.losses if f.status in ("level", "tilted"))

    @property
    def verified(self) -> tuple[int, ...]:
        """The motors whose loss flew (a subset of :attr:`claimed`)."""
        return tuple(f.motor for f in self.losses if f.verified)

    @property
    def summary(self) -> str:
        """``"k/m flight-verified"`` and the losses that did not fly."""
        missing = [m for m in self.claimed if m not in self.verified]
        text = f"{len(self.verified)}/{len(self.claimed)} certified losses flight-verified"
        return text + (f" (motors {missing} did not fly)" if missing else "")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {"airframe": self.airframe, "claimed": list(self.claimed), "verified": list(self.verified),
                "summary": self.summary, "losses": [f.to_dict() for f in self.losses], "settings": self.settings}


def _fly(job: tuple[Any, ...]) -> tuple[float, str, float]:
    """One run: (max position error [m], outcome, limit) of the scenario built from ``job``."""
    from .run import run_scenario
    from .scenario import TrackingScenario

    airframe, plant, controller, motor, seed, duration, failure_time, delay = job
    sc = TrackingScenario(trajectory="hover", duration=duration, gust="dryden:light", seed=seed,
                          controller=controller, airframe=airframe, plant=plant,
                          failures=(RotorFailureEvent(motor, failure_time, delay),))
    m = run_scenario(sc).metrics
    return m.max_position_error, m.outcome, m.outcome_reason


def fly_losses(airframe: Airframe, *, plants: Sequence[str] = ("ideal", "realistic"),
               controllers: Sequence[str] = ("mpc", "se3", "lqr"), seeds: Sequence[int] = (0,),
               duration: float = 4.0, failure_time: float = 1.0, detection_delay: float = 0.05,
               limits: Mapping[str, float] | None = None, client: Any = None, progress: bool = False) -> FlightCheck:
    """Fly ``airframe`` through every loss the analysis certifies (module docstring). ``client``: a Dask
    ``distributed.Client`` to spread the runs (None: in this process, one after the other)."""
    if not isinstance(airframe, Airframe):
        raise InputError(f"airframe must be an Airframe, got {type(airframe).__name__}")
    lim = dict(DEFAULT_LIMITS if limits is None else limits)
    missing = [p for p in plants if p not in lim]
    if missing:
        raise InputError(f"fly_losses: no error limit for plant(s) {missing}; give limits={{plant: metres}}")
    if not (0 < failure_time < duration):
        raise InputError(f"fly_losses: failure_time must lie inside the run (0, {duration:g}) s, got {failure_time!r}")
    study = capability(airframe).rotor_failures
    jobs = [(airframe, p, c, f.rotor, int(s), float(duration), float(failure_time), float(detection_delay))
            for f in study if f.hover_possible for p in plants for c in controllers for s in seeds]
    if client is not None:
        results = client.gather(client.map(_fly, jobs, pure=False))
    else:
        bar = progress_bar(len(jobs), f"flying the losses of {airframe.name}", enabled=progress, unit="run") \
            if progress else None
        results = []
        for job in jobs:
            results.append(_fly(job))
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
    losses = []
    for f in study:
        rows = [(job, r) for job, r in zip(jobs, results, strict=True) if job[3] == f.rotor]
        problems = tuple(f"{job[2]} on the {job[1]} plant, seed {job[4]}: {r[1]}, max error {100 * r[0]:.1f} cm"
                         + (f" ({r[2]})" if r[1] != "completed" else "")
                         for job, r in rows if r[1] != "completed" or not r[0] <= lim[job[1]])
        worst = max((r[0] for _, r in rows), default=float("nan"))
        good = len(rows) - len(problems)
        losses.append(LossFlights(f.rotor, f.status.value, len(rows), good, float(worst),
                                  bool(rows) and not problems and f.hover_possible, problems))
    settings = {"plants": list(plants), "controllers": list(controllers), "seeds": [int(s) for s in seeds],
                "duration_s": duration, "failure_time_s": failure_time, "detection_delay_s": detection_delay,
                "gust": "dryden:light", "trajectory": "hover", "limits_m": lim}
    return FlightCheck(airframe.name, tuple(losses), settings)
