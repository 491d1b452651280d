"""What a vehicle can do: attainable wrenches within the rotor limits, the actuation verdict, rotor failures.

Start with :func:`capability` (airframe) -> :class:`Capability`, computed once per airframe and cached; every
consumer in mrctrl (controllers, allocators, reports, the command line) asks it instead of deriving its own
answer. Modules:

* :mod:`.actuation` -- :class:`Capability`, :func:`capability`, :class:`ActuationVerdict` and its threshold;
* :mod:`.scaling` -- the units every solver works in (:class:`Scaling`);
* :mod:`.wrench_set` -- the attainable wrench set by LP (scipy's HiGHS) and exact polytopes (:class:`WrenchSet`);
* :mod:`.polytope` -- vertex enumeration, zonotopes, convex sets (:class:`ConvexSet`);
* :mod:`.coupling` -- algebraic classes (force-moment coupling of Michieletto, Ryll & Franchi 2018);
* :mod:`.hover` -- static hover at some attitude, the single-rotor-failure study and the trim the controllers
  fly about (:func:`flight_trim`: level, or the least-tilted hover after a rotor loss).
"""

from .actuation import (
    DEFAULT_AUTHORITY_THRESHOLD,
    ActuationVerdict,
    Capability,
    capability,
    check_authority_threshold,
    clear_cache,
)
from .coupling import CouplingAnalysis, CouplingClass, ThrustClass, coupling_analysis
from .hover import (
    FlightTrim,
    HoverStatus,
    RotorFailure,
    StaticHover,
    euler_for_body_force,
    flight_trim,
    hover_level,
    hover_possible,
    rotor_failure_study,
    static_hover,
    static_hover_of_set,
)
from .polytope import ConvexSet, section_polytope, section_vertices, zonotope, zonotope_volume
from .scaling import Scaling
from .wrench_set import FORCE_DIRECTIONS, TORQUE_DIRECTIONS, LPResult, LPStatus, WrenchSet

__all__ = [
    "DEFAULT_AUTHORITY_THRESHOLD", "ActuationVerdict", "Capability", "capability", "check_authority_threshold",
    "clear_cache",
    "CouplingAnalysis", "CouplingClass", "ThrustClass", "coupling_analysis",
    "FlightTrim", "HoverStatus", "RotorFailure", "StaticHover", "euler_for_body_force", "flight_trim", "hover_level",
    "hover_possible",
    "rotor_failure_study", "static_hover", "static_hover_of_set",
    "ConvexSet", "section_polytope", "section_vertices", "zonotope", "zonotope_volume",
    "Scaling", "FORCE_DIRECTIONS", "TORQUE_DIRECTIONS", "LPResult", "LPStatus", "WrenchSet",
]
