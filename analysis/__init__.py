"""analysis: explanations of what a design can do -- controllability reports, sweeps against the tilt angle,
figures, ellipsoids, the linearisation as ``control.StateSpace``.

Built on :mod:`mrctrl` only: every rank, attainable wrench set, actuation verdict and rotor-failure answer
comes from :func:`mrctrl.capability.capability` (computed once per airframe); this package adds what only a
report needs. Main entry points:

* :func:`controllability` (airframe) -> :class:`ControllabilityReport` - the capability's numbers plus Kalman
  rank, Gramian, hover trim and a plain-language verdict; ``.to_dict()`` is a ``summary.json`` object.
* :func:`sweep` (factory, tilts, schemes) -> :class:`SweepResult` (``to_csv`` / ``to_json``).
* :func:`linearize` (airframe) -> ``control.StateSpace`` at hover (exact CasADi Jacobians).
* :func:`force_ellipsoid`, :func:`torque_ellipsoid` - the paper's Figs. 7-8.
* :func:`write_report` (the ``mrctrl report controllability`` command).
* :func:`load_campaign` (a campaign folder) -> pandas DataFrame of its runs; :func:`campaign_statistics`,
  :func:`write_campaign_report` (the ``mrctrl campaign report`` command): :mod:`.campaign_report`.

For convenience it re-exports the core's :class:`~mrctrl.capability.WrenchSet`, the static-hover functions of
:mod:`mrctrl.capability.hover` and :func:`mrctrl.trim.hover_trim` (they live in :mod:`mrctrl`).
"""

from mrctrl.capability import (
    CouplingClass,
    HoverStatus,
    StaticHover,
    WrenchSet,
    coupling_analysis,
    hover_level,
    hover_possible,
    static_hover,
)
from mrctrl.trim import HoverTrim, hover_trim

from .campaign_report import CampaignReport, campaign_statistics, load_campaign, worst_runs, write_campaign_report
from .controllability import ControllabilityReport, controllability
from .ellipsoids import Ellipsoid, force_ellipsoid, torque_ellipsoid
from .gramian import controllability_gramian, kalman_rank
from .linearize import HoverLinearization, linearize, linearize_hover
from .report import ReportFiles, write_report
from .sweep import TABLE1_TILTS_DEG, SweepResult, load_summary, sweep

__all__ = [
    "CouplingClass", "HoverStatus", "StaticHover", "WrenchSet", "coupling_analysis", "hover_level",
    "hover_possible", "static_hover", "HoverTrim", "hover_trim",
    "CampaignReport", "campaign_statistics", "load_campaign", "worst_runs", "write_campaign_report",
    "ControllabilityReport", "Ellipsoid", "HoverLinearization", "ReportFiles", "SweepResult", "TABLE1_TILTS_DEG",
    "controllability", "controllability_gramian", "force_ellipsoid", "kalman_rank", "linearize",
    "linearize_hover", "load_summary", "sweep", "torque_ellipsoid", "write_report",
]
