"""The exhaustive search over a discrete design space, reduced by the ring's symmetries.

:func:`search` (space, vehicle) -> :class:`DesignSearchResult`:

1. the labelled designs of the space are grouped into orbits of the ring's symmetry group
   (:class:`~analysis.design.symmetry.SymmetryGroup`: rotations and mirrors; 12 for a hexarotor ring) - the
   members of an orbit are one vehicle seen from different body frames;
2. for each orbit, the lateral authority (axis-dependent) is computed for each of its distinct orientations
   (one per coset of the axis-preserving subgroup: 3 for the Hexa X ring) and the orbit is reported in the
   orientation with the **largest lateral authority**; among orientations within 1e-7 of the weight of it, the
   one with the smallest key (a design that cannot hover level - in no orientation - is reported in its
   canonical orientation). That design, as oriented, gets the full evaluation
   (:func:`~analysis.design.objectives.evaluate_design`: the rotor-failure study, hover power, volumes);
3. the feasible evaluations give the Pareto front and the recommended design
   (:func:`~analysis.design.objectives.choose`).

``reduce=False`` is the unreduced exhaustive search: every labelled design of the orbits is evaluated as it is
(failure study included) and the same orientation rule is applied by looking the orientations up among them;
on a space closed under the symmetries (all spin orders x all cant signs) it must give the same front
(the tests and ``bench/bench_design.py`` check it). Every orbit is evaluated independently of the others: with
``client`` (a Dask ``distributed.Client``: an embedded ``LocalCluster`` or any running cluster) the reduced
search maps :func:`evaluate_orbit` over the orbits' representatives in chunks on the cluster's workers (the
unreduced one, a check of the reduction, stays in this process); the answer is the same as in-process, orbit
for orbit, in the same order.
"""

from __future__ import annotations

import collections
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from tqdm.auto import tqdm

from mrctrl.capability import DEFAULT_AUTHORITY_THRESHOLD, capability, check_authority_threshold
from mrctrl.errors import InputError
from mrctrl.results import Result, Severity, Status, json_safe

from .objectives import (
    Constraints,
    DesignEvaluation,
    DesignStatus,
    check_objectives,
    choose,
    evaluate_design,
    pareto_front,
)
from .space import Design, DesignSpace, Vehicle
from .symmetry import SymmetryGroup

AUTHORITY_TIE: float = 1e-7
"""Lateral authorities (fractions of the weight) closer than this are equal when choosing the orientation."""


class SearchStatus(Status):
    """Outcome of a search (severities as in :mod:`mrctrl.results`)."""

    FOUND = ("found", Severity.OK)  # at least one feasible design
    NO_FEASIBLE = ("no feasible design", Severity.FAILED)  # every design violates a constraint or cannot hover


@dataclass
class _Counter:
    capabilities: int = 0
    failure_studies: int = 0


@dataclass(frozen=True, eq=False)
class DesignSearchResult(Result):
    """The result of :func:`search` (a :class:`~mrctrl.results.Result`).

    Attributes
        status: :class:`SearchStatus`; space, vehicle, constraints, objectives: the inputs;
        evaluations: one :class:`~analysis.design.objectives.DesignEvaluation` per orbit (sorted by key),
            each standing for ``orbit_size`` labelled designs of the space (``orbit``);
        pareto: the non-dominated feasible evaluations; chosen: the recommended one (None if none feasible);
        reduced: whether the symmetry reduction was used; group_order: symmetries of the ring;
        n_labelled: labelled designs in the space; n_capabilities, n_failure_studies: core computations done;
        elapsed_s: wall time [s]; authority_threshold: of the verdict;
        labelled: (unreduced search only) the as-is evaluation of every labelled design.
    """

    status: SearchStatus
    space: DesignSpace
    vehicle: Vehicle
    constraints: Constraints
    objectives: tuple[str, ...]
    evaluations: tuple[DesignEvaluation, ...]
    pareto: tuple[DesignEvaluation, ...]
    chosen: DesignEvaluation | None
    reduced: bool
    group_order: int
    n_labelled: int
    n_capabilities: int
    n_failure_studies: int
    elapsed_s: float
    authority_threshold: float
    labelled: tuple[DesignEvaluation, ...] = field(default=(), repr=False)

    @property
    def message(self) -> str:
        """The outcome in words."""
        feasible = sum(1 for e in self.evaluations if e.feasible)
        head = (f"{self.n_labelled} designs in {len(self.evaluations)} symmetry classes, {feasible} feasible, "
                f"{len(self.pareto)} on the Pareto front")
        if self.chosen is None:
            return head + "; no feasible design"
        return head + f"; recommended: {self.chosen.design.label}"

    @property
    def feasible(self) -> tuple[DesignEvaluation, ...]:
        """The feasible evaluations."""
        return tuple(e for e in self.evaluations if e.feasible)

    def losses_histogram(self, where: Callable[[Design], bool] | None = None, *,
                         level_hover_only: bool = False) -> dict[int, int]:
        """{losses survived: number of labelled designs} over the whole space (every orbit member counted),
        optionally only members for which ``where(design)`` holds, or designs that hover level."""
        out: collections.Counter[int] = collections.Counter()
        for e in self.evaluations:
            if e.losses_survived is None or (level_hover_only and e.status is DesignStatus.NO_LEVEL_HOVER):
                continue
            members = e.orbit if where is None else [d for d in e.orbit if where(d)]
            if members:
                out[e.losses_survived] += len(members)
        return dict(sorted(out.items()))

    def best_losses(self, *, feasible_only: bool = False) -> int:
        """The most single rotor losses survived by any design (feasible ones only if asked)."""
        pool = self.feasible if feasible_only else self.evaluations
        return max((e.losses_survived or 0 for e in pool), default=0)

    def to_dict(self) -> dict[str, Any]:
        """Strict-JSON summary (without the per-orbit list)."""
        return json_safe({
            "status": self.status, "message": self.message, "space": self.space.to_dict(),
            "vehicle": self.vehicle.to_dict(), "constraints": self.constraints.to_dict(),
            "objectives": list(self.objectives), "reduced": self.reduced, "group_order": self.group_order,
            "n_labelled": self.n_labelled, "n_orbits": len(self.evaluations), "n_feasible": len(self.feasible),
            "n_pareto": len(self.pareto), "n_capabilities": self.n_capabilities,
            "n_failure_studies": self.n_failure_studies, "elapsed_s": self.elapsed_s,
            "authority_threshold": self.authority_threshold,
            "losses_histogram": self.losses_histogram(),
            "chosen": None if self.chosen is None else self.chosen.to_dict(),
        })


def _pick(candidates: Sequence[DesignEvaluation]) -> DesignEvaluation:
    """The orientation rule among evaluations of one orbit's orientations (module docstring)."""
    hovering = [e for e in candidates if e.status is not DesignStatus.NO_LEVEL_HOVER]
    if not hovering:
        return min(candidates, key=lambda e: e.design.key)
    best = max(e.lateral_authority for e in hovering)
    return min((e for e in hovering if e.lateral_authority >= best - AUTHORITY_TIE), key=lambda e: e.design.key)


FAILURE_MODES: tuple[str, ...] = ("all", "hovering", "none")
"""Which designs get the rotor-failure study: every one (the landscape over the whole space), only those that
hover level (the only ones that can be feasible), or none."""


def check_failure_mode(mode: str | bool) -> str:
    """``True`` -> "all", ``False`` -> "none", or one of :data:`FAILURE_MODES`; InputError otherwise."""
    if mode is True:
        return "all"
    if mode is False:
        return "none"
    if mode not in FAILURE_MODES:
        raise InputError(f"failures must be one of {FAILURE_MODES} (or True / False), got {mode!r}")
    return str(mode)


def evaluate_orbit(design: Design, group: SymmetryGroup, vehicle: Vehicle, constraints: Constraints,
                   *, authority_threshold: float | None = None, failures: str | bool = "all",
                   counter: Any = None) -> DesignEvaluation:
    """The evaluation of ``design``'s orbit in its best orientation (module docstring, step 2): the capability of
    each orientation (only the first when it cannot hover level: that does not depend on the orientation),
    then the full evaluation of the chosen one."""
    count = counter if counter is not None else _Counter()
    mode = check_failure_mode(failures)
    orients = group.orientations(design)
    caps = [capability(orients[0].airframe(vehicle), authority_threshold)]
    count.capabilities += 1
    if caps[0].can_hover_level:
        for o in orients[1:]:
            caps.append(capability(o.airframe(vehicle), authority_threshold))
            count.capabilities += 1
        best = max(c.lateral_authority for c in caps)
        pick = min((i for i, c in enumerate(caps) if c.lateral_authority >= best - AUTHORITY_TIE),
                   key=lambda i: orients[i].key)
    else:
        pick = 0
    study = mode == "all" or (mode == "hovering" and caps[0].can_hover_level)
    count.failure_studies += int(study)
    return evaluate_design(orients[pick], vehicle, constraints, failures=study,
                           authority_threshold=authority_threshold)


def _evaluate_chunk(representatives: Sequence[Design], group: SymmetryGroup, vehicle: Vehicle,
                    constraints: Constraints, authority_threshold: float, failures: str
                    ) -> tuple[list[DesignEvaluation], int, int]:
    """:func:`evaluate_orbit` of each representative (a task on a Dask worker): the evaluations and the
    numbers of capability objects and failure studies they took."""
    count = _Counter()
    out = [evaluate_orbit(d, group, vehicle, constraints, authority_threshold=authority_threshold,
                          failures=failures, counter=count) for d in representatives]
    return out, count.capabilities, count.failure_studies


def _evaluate_on_cluster(client: Any, representatives: list[Design], group: SymmetryGroup, vehicle: Vehicle,
                         constraints: Constraints, threshold: float, mode: str, count: _Counter,
                         bar: Any) -> list[DesignEvaluation]:
    """The orbits' evaluations by :func:`_evaluate_chunk` tasks on ``client``'s workers (about four chunks per
    worker, so that a slow chunk does not hold the others), in the order of ``representatives``."""
    from distributed import as_completed

    workers = max(1, len(client.scheduler_info().get("workers", {})))
    size = max(1, -(-len(representatives) // (4 * workers)))
    chunks = [representatives[i:i + size] for i in range(0, len(representatives), size)]
    futures = [client.submit(_evaluate_chunk, c, group, vehicle, constraints, threshold, mode, pure=False)
               for c in chunks]
    where = {f.key: i for i, f in enumerate(futures)}
    results: list[list[DesignEvaluation] | None] = [None] * len(chunks)
    try:
        for fut in as_completed(futures):
            evals, caps, studies = fut.result()
            results[where[fut.key]] = evals
            count.capabilities += caps
            count.failure_studies += studies
            bar.update(len(evals))
    finally:
        client.cancel([f for f in futures if not f.done()])
    return [e for chunk in results for e in (chunk or [])]


def _orbits(space: DesignSpace, group: SymmetryGroup) -> dict[tuple, list[Design]]:
    orbits: dict[tuple, list[Design]] = {}
    for d in space.designs():
        orbits.setdefault(group.canonical(d).key, []).append(d)
    return dict(sorted(orbits.items()))


def search(space: DesignSpace, vehicle: Vehicle | None = None, *, constraints: Constraints | None = None,
           objectives: str | Iterable[str] | None = None, reduce: bool = True, failures: str | bool = "all",
           authority_threshold: float | None = None, progress: bool = False,
           client: Any = None) -> DesignSearchResult:
    """Exhaustive search of ``space`` on ``vehicle`` (default: the default vehicle's parameters); see the module
    docstring. ``failures`` (:data:`FAILURE_MODES`): which designs get the rotor-failure study ("none": then
    "losses" and "margin" cannot be objectives). ``progress`` shows a tqdm bar on stderr (when it is a
    terminal). ``client``: a Dask ``distributed.Client`` whose workers evaluate the orbits of the reduced
    search (None: this process)."""
    if client is not None and not callable(getattr(client, "submit", None)):
        raise InputError(f"client must be a Dask distributed.Client, got {type(client).__name__}")
    if not isinstance(space, DesignSpace):
        raise InputError(f"space must be a DesignSpace, got {type(space).__name__}")
    veh = Vehicle.from_airframe() if vehicle is None else vehicle
    if not isinstance(veh, Vehicle):
        raise InputError(f"vehicle must be a Vehicle, got {type(veh).__name__}")
    cons = Constraints(max_tilt_deg=space.max_tilt_deg) if constraints is None else constraints
    if not isinstance(cons, Constraints):
        raise InputError(f"constraints must be a Constraints, got {type(cons).__name__}")
    objs = check_objectives(objectives)
    mode = check_failure_mode(failures)
    if mode == "none" and ("losses" in objs or "margin" in objs):
        raise InputError(f"objectives {objs} need the rotor-failure study: pass failures=True")
    threshold = DEFAULT_AUTHORITY_THRESHOLD if authority_threshold is None else \
        check_authority_threshold(authority_threshold)
    if cons.max_tilt_deg is not None and space.max_tilt_deg is None:
        space = replace(space, max_tilt_deg=cons.max_tilt_deg)
    group = SymmetryGroup.of_ring(space.chi_deg)
    t0 = time.perf_counter()
    orbits = _orbits(space, group)
    n_labelled = sum(len(m) for m in orbits.values())
    count = _Counter()
    evaluations: list[DesignEvaluation] = []
    labelled: list[DesignEvaluation] = []
    desc = "design search" if reduce else "design search (unreduced)"
    total = len(orbits) if reduce else sum(len(group.orbit(m[0])) for m in orbits.values())
    show = bool(progress) and sys.stderr.isatty()  # a bar only on a terminal
    with tqdm(total=total, disable=not show, desc=desc, unit="design" if not reduce else "class") as bar:
        if reduce and client is not None:
            reps = [members[0] for members in orbits.values()]
            found = _evaluate_on_cluster(client, reps, group, veh, cons, threshold, mode, count, bar)
            evaluations = [replace(e, orbit=tuple(members), orbit_size=len(members))
                           for e, members in zip(found, orbits.values(), strict=True)]
        for members in orbits.values() if client is None or not reduce else ():
            if reduce:
                e = evaluate_orbit(members[0], group, veh, cons, authority_threshold=threshold,
                                   failures=mode, counter=count)
                bar.update(1)
            else:
                closure = group.orbit(members[0])
                as_is = {}
                for d in closure:
                    hovers = mode == "all" or (mode == "hovering" and
                                               capability(d.airframe(veh), threshold).can_hover_level)
                    as_is[d.key] = evaluate_design(d, veh, cons, failures=hovers, authority_threshold=threshold)
                    count.capabilities += 1
                    count.failure_studies += int(hovers)
                    bar.update(1)
                labelled.extend(as_is.values())
                classes = {group.oriented_canonical(d).key for d in closure}
                e = _pick([as_is[k] for k in sorted(classes)])
            evaluations.append(replace(e, orbit=tuple(members), orbit_size=len(members)))
    pareto = pareto_front(evaluations, objs)
    chosen = choose(pareto, threshold)
    status = SearchStatus.FOUND if chosen is not None else SearchStatus.NO_FEASIBLE
    return DesignSearchResult(status=status, space=space, vehicle=veh, constraints=cons, objectives=objs,
                              evaluations=tuple(evaluations), pareto=pareto, chosen=chosen, reduced=reduce,
                              group_order=group.order, n_labelled=n_labelled, n_capabilities=count.capabilities,
                              n_failure_studies=count.failure_studies, elapsed_s=time.perf_counter() - t0,
                              authority_threshold=threshold, labelled=tuple(labelled))
