"""What a vehicle can do, computed once per airframe: :func:`capability` -> :class:`Capability`.

One object answers every question the rest of mrctrl asks about actuation: the rank and singular values
of E_B (working rotors only), the force-moment coupling class, the attainable wrenches within the rotor
limits (LPs, exact polytopes), the rotor-failure study, and **the actuation verdict**, which every
consumer uses -- the controllers to choose between holding the full pose and vectoring the thrust, the
allocation baselines, ``mrctrl info``, the reports. Nothing outside :mod:`mrctrl` re-derives any of it.

The verdict (one rule, one threshold)
    * ``under-actuated``: E_B of the working rotors has rank < 6 (:func:`mrctrl.linalg.numerical_rank`):
      some wrench direction cannot be produced at all (a flat multirotor has no lateral force);
    * ``effectively under-actuated``: rank 6, but the *lateral authority* -- the smallest force along
      +-X_B, +-Y_B available at zero moment with the weight supported, within the rotor limits, divided by
      the weight -- is below ``authority_threshold`` (default :data:`DEFAULT_AUTHORITY_THRESHOLD` = 5 %):
      holding the attitude level while translating would saturate the rotors at once (the paper's radial
      tilt: 0.58 % of the weight at 20 deg);
    * ``fully actuated``: rank 6 and lateral authority at least the threshold: the vehicle can translate
      with its attitude held. Controllers hold the full pose only then.

Units: N, N m, rad^2/s^2, in the body frame B (:mod:`mrctrl.conventions`). Results are cached per airframe
(and threshold): calling :func:`capability` again is free.
"""

from __future__ import annotations

import enum
import functools
import math
import types
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from ..airframe import Airframe
from ..conventions import WRENCH_LABELS
from ..errors import InputError
from ..linalg import numerical_rank, pseudo_inverse, singular_values
from .coupling import CouplingClass, ThrustClass, coupling_analysis
from .hover import FlightTrim, RotorFailure, flight_trim, rotor_failure_study
from .polytope import ConvexSet
from .scaling import Scaling
from .wrench_set import FORCE_DIRECTIONS, WrenchSet

DEFAULT_AUTHORITY_THRESHOLD: float = 0.05
"""Lateral authority (fraction of the weight) below which a rank-6 vehicle is *effectively* under-actuated:
with less than 5 % it cannot hold the equivalent of a 3 deg lateral acceleration without tilting."""


class ActuationVerdict(enum.Enum):
    """The actuation verdict (see the module docstring for the rule)."""

    UNDER_ACTUATED = "under-actuated"
    EFFECTIVELY_UNDER_ACTUATED = "effectively under-actuated"
    FULLY_ACTUATED = "fully actuated"

    @property
    def full_pose(self) -> bool:
        """True when controllers should hold the full pose (position and attitude independently)."""
        return self is ActuationVerdict.FULLY_ACTUATED


def check_authority_threshold(value: Any) -> float:
    """``value`` as a threshold in (0, 1) (a fraction of the weight), else InputError naming it."""
    try:
        t = float(value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"authority_threshold must be a number in (0, 1) (fraction of the weight), "
                         f"got {value!r}") from exc
    if isinstance(value, bool) or not (math.isfinite(t) and 0.0 < t < 1.0):
        raise InputError(f"authority_threshold must be in (0, 1) (fraction of the weight), got {value!r}")
    return t


def _frozen_map(d: Mapping[str, float]) -> Mapping[str, float]:
    return types.MappingProxyType({k: float(v) for k, v in d.items()})


@dataclass(frozen=True, eq=False)
class Capability:
    """What one airframe can do (build with :func:`capability`, which caches it).

    Attributes (computed on construction; the rest are computed when first asked and cached)
        airframe: the vehicle (failed rotors are stopped: their bounds are [0, 0]).
        authority_threshold: the verdict's threshold (fraction of the weight).
        scaling: the units of the scaled wrench map (:class:`~mrctrl.capability.scaling.Scaling`).
        singular_values: of E_B restricted to the working rotors, SI units, descending.
        rank, rank_force, rank_moment, decoupled_force_dimension: ranks of E_B, its force and moment rows,
            and dim E_f ker(E_tau) (:mod:`mrctrl.capability.coupling`), working rotors only.
        thrust_class, coupling_class: the algebraic classes (rotor limits ignored).
        condition_number: largest / smallest singular value (inf below rank 6).
        can_hover_level: the level hover wrench is attainable within the limits (an LP).
        max_force_zero_moment: largest force [N] along +x, -x, +y, -y (weight supported) and +z (no lateral
            force), at zero moment, within the limits; magnitudes, 0 where unattainable.
        lateral_force: min over +-x, +-y of ``max_force_zero_moment`` [N]; lateral_authority: it / weight.
    """

    airframe: Airframe
    authority_threshold: float
    scaling: Scaling
    singular_values: tuple[float, ...]
    rank: int
    rank_force: int
    rank_moment: int
    decoupled_force_dimension: int
    thrust_class: ThrustClass
    coupling_class: CouplingClass
    condition_number: float
    can_hover_level: bool
    max_force_zero_moment: Mapping[str, float]
    lateral_force: float
    lateral_authority: float
    wrench_set: WrenchSet = field(repr=False)

    # ------------------------------------------------------------------ the verdict
    @property
    def verdict(self) -> ActuationVerdict:
        """The actuation verdict (module docstring)."""
        if self.rank < 6:
            return ActuationVerdict.UNDER_ACTUATED
        if self.lateral_authority < self.authority_threshold:
            return ActuationVerdict.EFFECTIVELY_UNDER_ACTUATED
        return ActuationVerdict.FULLY_ACTUATED

    @property
    def full_pose(self) -> bool:
        """True when the vehicle is fully actuated: controllers hold position and attitude independently;
        otherwise they vector the thrust (tilt to translate)."""
        return self.verdict.full_pose

    def explain(self) -> str:
        """The verdict with the numbers that decide it, in one clause."""
        lat, pct = self.lateral_force, 100 * self.lateral_authority
        if self.verdict is ActuationVerdict.UNDER_ACTUATED:
            return (f"under-actuated (rank {self.rank}): no lateral force at zero moment, it must tilt to move "
                    "sideways")
        if self.verdict is ActuationVerdict.EFFECTIVELY_UNDER_ACTUATED:
            return (f"rank 6 but only {pct:.2g} % of weight laterally ({lat:.3g} N) at zero moment, below the "
                    f"{100 * self.authority_threshold:g} % threshold: effectively under-actuated")
        return f"fully actuated with {lat:.3g} N lateral force at hover ({pct:.0f} % of weight)"

    # ------------------------------------------------------------------ attainable wrenches
    @cached_property
    def max_force_unconstrained(self) -> Mapping[str, float]:
        """Largest force [N] along each signed axis, the other five components free (zonotope support)."""
        return _frozen_map(self.wrench_set.max_unconstrained("force"))

    @cached_property
    def max_torque_unconstrained(self) -> Mapping[str, float]:
        """Largest torque [N m] about each signed axis, the other five components free."""
        return _frozen_map(self.wrench_set.max_unconstrained("torque"))

    @cached_property
    def max_torque_decoupled(self) -> Mapping[str, float]:
        """Largest torque [N m] about each signed axis with the hover force held and the other two torques
        zero (LPs); 0 where unattainable."""
        return _frozen_map(self.wrench_set.max_torque_decoupled())

    @property
    def torque_margin(self) -> float:
        """The smallest of :attr:`max_torque_decoupled` [N m]."""
        return float(min(self.max_torque_decoupled.values()))

    @cached_property
    def flight_trim(self) -> FlightTrim:
        """The trim the controllers fly about (:func:`mrctrl.capability.hover.flight_trim`): level hover when
        the airframe has one, else the least-tilted static hover; raises NoHoverError when there is none."""
        return flight_trim(self.airframe, self.wrench_set)

    @cached_property
    def zero_moment_force_polytope(self) -> ConvexSet:
        """``{E_f u : E_tau u = 0, u in box}`` [N] by exact vertex enumeration."""
        return self.wrench_set.zero_moment_force_polytope()

    @property
    def force_zonotope_volume(self) -> float:
        """Volume [N^3] of ``{E_f u : u in box}`` (exact zonotope formula)."""
        return self.wrench_set.force_zonotope_volume()

    @property
    def torque_zonotope_volume(self) -> float:
        """Volume [(N m)^3] of ``{E_tau u : u in box}``."""
        return self.wrench_set.torque_zonotope_volume()

    def hover_margins(self, components: Sequence[str] = ("tau_x", "tau_y", "tau_z")
                      ) -> dict[str, tuple[float, float]] | None:
        """For each wrench component k (names of :data:`mrctrl.conventions.WRENCH_LABELS`): the range
        (min, max) of w_k [N or N m] with every other component held at its level-hover value and the rotors
        within their limits (two LPs each). None when level hover itself is not attainable."""
        if not self.can_hover_level:
            return None
        hover = self.wrench_set.hover_wrench
        margins: dict[str, tuple[float, float]] = {}
        for name in components:
            if name not in WRENCH_LABELS:
                raise InputError(f"components: unknown wrench component {name!r}; known: {', '.join(WRENCH_LABELS)}")
            k = WRENCH_LABELS.index(name)
            fixed = {i: float(hover[i]) for i in range(6) if i != k}
            e = np.eye(6)[k]
            hi = self.wrench_set.maximize(e, fixed)
            lo = self.wrench_set.maximize(-e, fixed)
            if not (hi.ok and lo.ok):
                return None
            margins[name] = (float(-lo.value) + 0.0, float(hi.value) + 0.0)
        return margins

    @cached_property
    def rotor_failures(self) -> tuple[RotorFailure, ...]:
        """Static-hover robustness to the loss of each rotor in turn (:mod:`mrctrl.capability.hover`)."""
        return rotor_failure_study(self.wrench_set)

    @property
    def rotor_failures_survived(self) -> int:
        """How many single rotor losses leave a controllable static hover (strictly inside the limits)."""
        return sum(1 for f in self.rotor_failures if f.hover_possible)

    # ------------------------------------------------------------------ linear maps for the allocators
    @cached_property
    def pseudo_inverse(self) -> np.ndarray:
        """(n, 6) minimum-norm map wrench [N, N m] -> u = omega^2 [rad^2/s^2] of the working rotors (failed
        rotors' rows are zero), computed on the scaled matrix so that its cut-off means the same for forces
        and torques. Exact for attainable wrenches when no limit is active; read-only."""
        s = self.scaling
        A = s.scaled_matrix(self.airframe.movement_matrix()) * self.working[None, :]
        m = s.u_scale * pseudo_inverse(A) / s.wrench[None, :]
        m.flags.writeable = False
        return m

    @cached_property
    def working(self) -> np.ndarray:
        """(n,) True for rotors that are not failed (read-only)."""
        lo, hi = self.airframe.rotor_limits()
        w = hi > lo
        w.flags.writeable = False
        return w

    def inverse(self) -> np.ndarray:
        """E_B^-1 (6, 6) of the paper's eq. 17; InputError naming the shape or the rank when E_B is not
        square and invertible (failed rotors, not six rotors, or a flat layout of rank 4)."""
        af = self.airframe
        if af.failed_rotors:
            raise InputError(
                f"eq. 17 (E_B^-1) needs a square E_B, but airframe {af.name!r} has failed motors "
                f"{[i + 1 for i in af.failed_rotors]}: E_B of its working rotors is "
                f"6x{af.n_rotors - len(af.failed_rotors)}")
        if af.n_rotors != 6:
            raise InputError(f"eq. 17 (E_B^-1) needs a square E_B, but airframe {af.name!r} has E_B of shape "
                             f"6x{af.n_rotors} ({af.n_rotors} rotors)")
        if self.rank < 6:
            raise InputError(
                f"eq. 17 (E_B^-1) needs an invertible E_B, but airframe {af.name!r} has a 6x6 E_B of rank "
                f"{self.rank} (singular values {', '.join(f'{v:.3g}' for v in self.singular_values)}"
                f"{'; a flat layout has no Fx, Fy authority' if self.rank == 4 else ''})")
        return np.linalg.inv(af.movement_matrix())

    # ------------------------------------------------------------------ output
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready summary (``mrctrl info --json`` embeds it); infinities become None."""
        return {
            "verdict": self.verdict.value,
            "authority_threshold": self.authority_threshold,
            "rank": self.rank,
            "rank_force": self.rank_force,
            "rank_moment": self.rank_moment,
            "singular_values": list(self.singular_values),
            "condition_number": self.condition_number if math.isfinite(self.condition_number) else None,
            "thrust_class": self.thrust_class.value,
            "coupling_class": self.coupling_class.value,
            "can_hover_level": self.can_hover_level,
            "lateral_force": self.lateral_force,
            "lateral_authority": self.lateral_authority,
            "max_force_zero_moment": dict(self.max_force_zero_moment),
        }


def _compute(airframe: Airframe, threshold: float) -> Capability:
    E = airframe.movement_matrix()
    lo, hi = airframe.rotor_limits()
    working = hi > lo
    scaling = Scaling.from_airframe(airframe)
    wset = WrenchSet(E, lo, hi, airframe.weight, airframe.name, arm=scaling.arm)
    E_w = E[:, working]
    sv = singular_values(E_w)
    classes = coupling_analysis(E, active=working)
    rank = numerical_rank(E_w)
    cond = float(sv[0] / sv[-1]) if rank == 6 and sv.size == 6 and sv[-1] > 0 else math.inf
    hover = wset.feasible(wset.hover_wrench)
    f_zm = wset.max_force_zero_moment() if hover.ok else {k: 0.0 for k in FORCE_DIRECTIONS}
    lateral = float(min(f_zm[k] for k in FORCE_DIRECTIONS[:4]))
    return Capability(
        airframe=airframe, authority_threshold=threshold, scaling=scaling,
        singular_values=tuple(float(s) for s in sv), rank=rank, rank_force=classes.rank_force,
        rank_moment=classes.rank_moment, decoupled_force_dimension=classes.decoupled_force_dimension,
        thrust_class=classes.thrust_class, coupling_class=classes.coupling_class, condition_number=cond,
        can_hover_level=bool(hover.ok), max_force_zero_moment=_frozen_map(f_zm), lateral_force=lateral,
        lateral_authority=lateral / airframe.weight, wrench_set=wset)


@functools.lru_cache(maxsize=256)
def _cached(airframe: Airframe, layout: Any, threshold: float) -> Capability:
    return _compute(airframe, threshold)


def clear_cache() -> None:
    """Forget every cached :class:`Capability` (benchmarks use it to time a cold computation)."""
    _cached.cache_clear()


def capability(airframe: Airframe, authority_threshold: float | None = None) -> Capability:
    """The :class:`Capability` of ``airframe`` (cached per airframe and threshold).

    ``authority_threshold``: the verdict's lateral-authority threshold, a fraction of the weight in (0, 1);
    None is :data:`DEFAULT_AUTHORITY_THRESHOLD`.
    """
    if not isinstance(airframe, Airframe):
        raise InputError(f"airframe must be an mrctrl Airframe, got {type(airframe).__name__}")
    threshold = DEFAULT_AUTHORITY_THRESHOLD if authority_threshold is None else \
        check_authority_threshold(authority_threshold)
    return _cached(airframe, airframe.layout, threshold)
