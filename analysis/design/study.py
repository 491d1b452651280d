"""The whole design study behind ``mrctrl design``: search, refinement, sensitivity, references.

:func:`design_study` runs

1. the exhaustive, symmetry-reduced search of the discrete space (:func:`~analysis.design.search.search`);
2. the continuous refinement (:func:`~analysis.design.refine.refine_chain`) of the designs on the discrete
   Pareto front (one per group of designs equal in every objective), per-rotor cant and dihedral angles within
   the maximum tilt, holding the Pareto objectives (each refined design dominates or equals its start);
3. the final Pareto front over discrete and refined designs and the recommended design
   (:func:`~analysis.design.objectives.choose`);
4. the sensitivity of the answer to the rotor limits: the same search with the upper rotor limit removed
   (omega_max x 10: thrust-to-weight ~220, the idle limit omega >= 0 kept) and with a higher thrust-to-weight
   ratio (default 3), plus the recommended design evaluated on those vehicles;
5. reference airframes evaluated the same way (the base airframe as it is; the paper section adds the paper's
   radial design).

The result is a :class:`DesignStudy` (a :class:`~mrctrl.results.Result`); :mod:`analysis.design.files` writes
it to disk.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from tqdm.auto import tqdm

from mrctrl.airframe import Airframe
from mrctrl.errors import InputError
from mrctrl.results import Result, Severity, Status, json_safe

from .objectives import (
    Constraints,
    DesignEvaluation,
    check_objectives,
    choose,
    equivalence_groups,
    evaluate_airframe,
    evaluate_design,
)
from .objectives import pareto_front as _front
from .refine import REFINE_OBJECTIVES, RefineResult, refine_chain
from .search import DesignSearchResult, search
from .space import DesignSpace, Vehicle

NO_LIMIT_FACTOR: float = 10.0
"""omega_max multiplier of the "rotor limits removed" case (thrust-to-weight x 100)."""


class StudyStatus(Status):
    """Outcome of :func:`design_study` (severities as in :mod:`mrctrl.results`)."""

    FOUND = ("found", Severity.OK)
    NO_FEASIBLE = ("no feasible design", Severity.FAILED)


@dataclass(frozen=True, eq=False)
class Sensitivity:
    """The search repeated on another vehicle.

    Attributes
        name: what changed, in words; vehicle; search: the :class:`DesignSearchResult` (failure studies of the
        level-hovering designs only); chosen_there: the recommended design of that search; base_chosen: the
        study's recommended design evaluated on that vehicle (None if the study found none).
    """

    name: str
    vehicle: Vehicle
    search: DesignSearchResult
    chosen_there: DesignEvaluation | None
    base_chosen: DesignEvaluation | None

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready summary."""
        fa = [e for e in self.search.feasible if e.full_pose]
        return json_safe({
            "name": self.name, "vehicle": self.vehicle.to_dict(),
            "best_losses_feasible": self.search.best_losses(feasible_only=True),
            "best_losses_fully_actuated": max((e.losses_survived or 0 for e in fa), default=0),
            "best_authority": max((e.lateral_authority for e in self.search.feasible), default=0.0),
            "chosen_there": None if self.chosen_there is None else self.chosen_there.to_dict(),
            "base_chosen": None if self.base_chosen is None else self.base_chosen.to_dict(),
        })


@dataclass(frozen=True, eq=False)
class DesignStudy(Result):
    """Everything :func:`design_study` found (a :class:`~mrctrl.results.Result`).

    Attributes
        status: :class:`StudyStatus`; search: the discrete search; refinements: per refined start, the
        :class:`~analysis.design.refine.RefineResult` steps; refined: the refined evaluations (improved ones);
        pareto: the final front (discrete and refined); chosen: the recommended design; sensitivity: the
        searches on other vehicles; references: (name, evaluation) of reference airframes; options: the inputs;
        elapsed_s: wall time [s]; flights: (design label, flight check as a dict) of the designs flown through
        their certified losses (``controllers.tracking.flight_check.FlightCheck.to_dict``; ``mrctrl design``
        adds them with :meth:`with_flights`), empty when none was flown.
    """

    status: StudyStatus
    search: DesignSearchResult
    refinements: tuple[tuple[RefineResult, ...], ...]
    refined: tuple[DesignEvaluation, ...]
    pareto: tuple[DesignEvaluation, ...]
    chosen: DesignEvaluation | None
    sensitivity: tuple[Sensitivity, ...]
    references: tuple[tuple[str, DesignEvaluation], ...]
    options: dict[str, Any] = field(default_factory=dict)
    elapsed_s: float = 0.0
    flights: tuple[tuple[str, dict[str, Any]], ...] = ()

    def with_flights(self, flights: Iterable[tuple[str, dict[str, Any]]]) -> DesignStudy:
        """This study with the flight checks of some of its designs (by label; see the attributes)."""
        return replace(self, flights=tuple((str(k), dict(v)) for k, v in flights))

    def flight_of(self, e: DesignEvaluation | None) -> dict[str, Any] | None:
        """The flight check of design ``e`` (None when it was not flown)."""
        if e is None:
            return None
        return next((v for k, v in self.flights if k == e.design.label), None)

    @property
    def message(self) -> str:
        """The outcome in words."""
        if self.chosen is None:
            return f"no feasible design among {self.search.n_labelled} ({self.search.message})"
        c = self.chosen
        text = (f"recommended: {c.design.label} - {c.losses_survived}/{c.design.n} single rotor losses survived, "
                f"lateral authority {100 * c.lateral_authority:.3g} % of the weight, hover power "
                f"{c.hover_power:.4g} x flat ({c.verdict})")
        flight = self.flight_of(c)
        if flight is not None:
            claimed, verified = flight["claimed"], flight["verified"]
            missing = [m for m in claimed if m not in verified]
            text += f"; flight-verified losses {len(verified)}/{len(claimed)}" + (
                f" - WARNING: the loss of motor(s) {missing} did not fly (report.md, 'Flight verification')"
                if missing else "")
        return text

    @property
    def vehicle(self) -> Vehicle:
        """The vehicle of the search."""
        return self.search.vehicle

    @property
    def objectives(self) -> tuple[str, ...]:
        """The Pareto objectives."""
        return self.search.objectives

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready summary."""
        return json_safe({
            "status": self.status, "message": self.message, "search": self.search.to_dict(),
            "pareto": [e.to_dict() for e in self.pareto],
            "chosen": None if self.chosen is None else self.chosen.to_dict(),
            "refinements": [[r.to_dict() for r in steps] for steps in self.refinements],
            "sensitivity": [s.to_dict() for s in self.sensitivity],
            "references": [{"name": n, **e.to_dict()} for n, e in self.references],
            "options": self.options, "elapsed_s": self.elapsed_s,
            "flights": [{"design": k, **v} for k, v in self.flights],
        })


def design_study(space: DesignSpace, vehicle: Vehicle | None = None, *, constraints: Constraints | None = None,
                 objectives: str | Iterable[str] | None = None, refine: Sequence[str] = ("condition", "authority",
                                                                                            "power"),
                 refine_max_tilt_deg: float | None = None, refine_starts: int = 8, sensitivity: bool = True,
                 sensitivity_thrust_to_weight: float | None = None,
                 references: Sequence[tuple[str, Airframe]] = (), authority_threshold: float | None = None,
                 progress: bool = False, client: Any = None) -> DesignStudy:
    """Run the study of the module docstring.

    ``refine``: the refinement objectives in order (empty, or fewer than six rotors: no refinement);
    ``refine_max_tilt_deg``: the tilt bound of the refinement (default: the constraints', else the space's, else
    the largest tilt in the space); ``refine_starts``: how many discrete front designs are refined (one per group
    of designs equal in every objective; the most losses survived first, then the most robust losses, the most
    lateral authority); ``sensitivity_thrust_to_weight``: the higher ratio (default 3, or 1.5 x the vehicle's
    flat ratio when that is already above 3). ``client``: a Dask ``distributed.Client`` for the searches
    (:func:`~analysis.design.search.search`).
    """
    t0 = time.perf_counter()
    veh = Vehicle.from_airframe() if vehicle is None else vehicle
    objs = check_objectives(objectives)
    steps_names = tuple(refine)
    bad = [s for s in steps_names if s not in REFINE_OBJECTIVES]
    if bad:
        raise InputError(f"refine objectives must be among {REFINE_OBJECTIVES}, got {list(steps_names)!r}")
    cons = constraints if constraints is not None else Constraints(max_tilt_deg=space.max_tilt_deg)
    result = search(space, veh, constraints=cons, objectives=objs, authority_threshold=authority_threshold,
                    progress=progress, client=client)
    tilt_limit = refine_max_tilt_deg
    if tilt_limit is None:
        tilt_limit = cons.max_tilt_deg if cons.max_tilt_deg is not None else space.max_tilt_deg
    if tilt_limit is None:
        tilt_limit = max(max(space.cant_deg), max(abs(a) for a in space.dihedral_deg), 1.0)
    if isinstance(refine_starts, bool) or not isinstance(refine_starts, int) or refine_starts < 0:
        raise InputError(f"refine_starts must be an integer >= 0, got {refine_starts!r}")
    refinements, refined = [], []
    if space.n_rotors < 6:  # fewer than six rotors cannot be fully actuated: nothing for the refinement to hold
        steps_names = ()
    if steps_names:  # one start per group of designs equal in every objective (they refine alike)
        starts = sorted((g[0] for g in equivalence_groups(result.pareto, objs)),
                        key=lambda e: (-(e.losses_survived or 0), -(e.robust_losses or 0), -e.lateral_authority,
                                       e.hover_power, e.design.key))[:refine_starts]
        show = bool(progress) and sys.stderr.isatty()
        for start in tqdm(starts, disable=not show, desc="refinement", unit="design"):
            final, steps = refine_chain(start, veh, steps_names, max_tilt_deg=tilt_limit, constraints=cons,
                                        hold=objs, authority_threshold=result.authority_threshold)
            refinements.append(steps)
            if final is not start:
                refined.append(replace(final, orbit=(), orbit_size=1))
    final_front = _front(tuple(result.pareto) + tuple(refined), objs)
    chosen = choose(final_front, result.authority_threshold)
    sens: list[Sensitivity] = []
    if sensitivity:
        ttw = sensitivity_thrust_to_weight
        flat = veh.flat_thrust_to_weight(space.n_rotors)
        if ttw is None:
            ttw = 3.0 if flat < 3.0 else 1.5 * flat
        cases = [(f"upper rotor limit removed (omega_max x {NO_LIMIT_FACTOR:g}, flat thrust-to-weight "
                  f"{flat * NO_LIMIT_FACTOR**2:.0f})", veh.scaled(omega_max=veh.omega_max * NO_LIMIT_FACTOR,
                                                                   n_rotors=space.n_rotors)),
                 (f"thrust-to-weight {ttw:g} (flat design; was {flat:.3g})",
                  veh.scaled(thrust_to_weight=ttw, n_rotors=space.n_rotors))]
        for name, v in cases:
            r = search(space, v, constraints=cons, objectives=objs, failures="hovering",
                       authority_threshold=authority_threshold, progress=progress, client=client)
            base = None
            if chosen is not None:
                base = evaluate_design(chosen.design, v, cons, authority_threshold=result.authority_threshold,
                                       method=chosen.method)
            sens.append(Sensitivity(name, v, r, r.chosen, base))
    refs = tuple((name, evaluate_airframe(af, cons, authority_threshold=result.authority_threshold,
                                          method="reference")) for name, af in references)
    status = StudyStatus.FOUND if chosen is not None else StudyStatus.NO_FEASIBLE
    options = {"space": space.to_dict(), "vehicle": veh.to_dict(), "constraints": cons.to_dict(),
               "objectives": list(objs), "refine": list(steps_names), "refine_max_tilt_deg": tilt_limit,
               "refine_starts": refine_starts,
               "sensitivity": sensitivity, "authority_threshold": result.authority_threshold}
    return DesignStudy(status, result, tuple(refinements), tuple(refined), final_front, chosen, tuple(sens), refs,
                       options, time.perf_counter() - t0)


def why_on_front(e: DesignEvaluation, front: Sequence[DesignEvaluation], objectives: Sequence[str]) -> str:
    """Why ``e`` is on the front, in words: the objectives in which it is best on the front (or the trade-off
    it makes)."""
    from .objectives import OBJECTIVES

    best = []
    for name in objectives:
        o = OBJECTIVES[name]
        vals = [o.value(x) for x in front]
        top = max(vals) if o.maximize else min(vals)
        if not o.better(top, o.value(e)):
            best.append(name)
    words = {"authority": "the most lateral authority", "losses": "the most rotor losses survived",
             "power": "the least hover power", "margin": "the largest failure torque margin",
             "effort": "the least hover effort", "condition": "the best-conditioned E_B",
             "volume": "the largest zero-moment force polytope", "thrust": "the most thrust"}
    if best:
        return "best on the front in " + ", ".join(words[b] for b in best)
    return "a trade-off: no other design is at least as good in every objective"
