"""analysis: linearisation, controllability against the tilt angle, exact wrench sets, ellipsoids, reports.

Built on :mod:`mrctrl` (one symbolic model, never re-derived here). Main entry points:

* :func:`controllability` (airframe) -> :class:`ControllabilityReport` - rank, MRF coupling class, Kalman
  rank, decoupled lateral authority, attainable wrench set (LPs), zonotope / zero-moment polytope volumes,
  Gramian, hover rpm, single-rotor-failure robustness; ``.to_dict()`` is a ``summary.json`` object.
* :func:`sweep` (factory, tilts, schemes) -> :class:`SweepResult` (``to_csv`` / ``to_json``).
* :func:`linearize` (airframe) -> ``control.StateSpace`` at hover (exact CasADi Jacobians).
* :func:`hover_trim`, :func:`static_hover`, :func:`hover_possible`, :func:`hover_level` - trims.
* :class:`WrenchSet` - the exact attainable wrench sets; :func:`force_ellipsoid`, :func:`torque_ellipsoid`.
* :func:`write_report` and the ``mrctrl report controllability`` command (:mod:`analysis.cli`).
"""

from .controllability import ControllabilityReport, RotorFailure, controllability
from .coupling import ActuationClass, CouplingClass, ThrustClass, coupling_analysis
from .ellipsoids import Ellipsoid, force_ellipsoid, torque_ellipsoid
from .gramian import controllability_gramian, kalman_rank
from .linearize import HoverLinearization, linearize, linearize_hover
from .report import ReportFiles, write_report
from .sweep import TABLE1_TILTS_DEG, SweepResult, sweep
from .trim import HoverStatus, HoverTrim, StaticHover, hover_level, hover_possible, hover_trim, static_hover
from .wrench_set import LPResult, LPStatus, WrenchSet

__all__ = [
    "ActuationClass", "ControllabilityReport", "CouplingClass", "Ellipsoid", "HoverLinearization", "HoverStatus",
    "HoverTrim", "LPResult", "LPStatus", "ReportFiles", "RotorFailure", "StaticHover", "SweepResult",
    "TABLE1_TILTS_DEG", "ThrustClass", "WrenchSet", "controllability", "controllability_gramian",
    "coupling_analysis", "force_ellipsoid", "hover_level", "hover_possible", "hover_trim", "kalman_rank",
    "linearize", "linearize_hover", "static_hover", "sweep", "torque_ellipsoid", "trim", "write_report",
]

from . import trim  # noqa: E402  (the module, also reachable as analysis.trim)
