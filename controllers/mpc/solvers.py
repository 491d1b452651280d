"""Solver backends by name.

========== ============================================================================== ========= ==========
name       what it is                                                                     rate      cost in N
           |                                                                              limit
========== ============================================================================== ========= ==========
fast       real-time iteration: one Gauss-Newton SQP step per control step, the whole     yes       linear
           step (reference, targets, shift, linearisation, QP, solve, certificate) one
           compiled CasADi Function called once through ``Function.buffer()``; the
           sparse OCP QP solved on the stage structure by a Riccati active-set method
           over the rotor limits, by HPIPM (Riccati interior point) when that answer is
           not certified (:mod:`controllers.mpc.step`). ``"rti"`` is an alias.
rti-dense  the same iterate from Python: linearisation compiled, the QP condensed by an   yes       quadratic
           O(N^2) numpy recursion and solved by DAQP (exact dual active set) warm-started           (QP: cubic)
           with the previous active set (:mod:`controllers.mpc.rti`); the independent
           reference of ``"fast"`` (same applied inputs to 1e-8 of omega_max^2)
ipopt      CasADi ``nlpsol`` IPOPT, exact Hessian, primal warm start (the reference)      yes       -
sqp        CasADi ``sqpmethod`` + HPIPM on the OCP structure, Gauss-Newton Hessian,       no        linear
           primal+dual warm start
fatrop     CasADi ``nlpsol`` fatrop with automatic structure detection                    no        linear
========== ============================================================================== ========= ==========

Why ``"fast"`` is the structured one at every horizon (``bench/bench_mpc.py``, ratios in one run): it is
faster than ``"rti-dense"`` already at N = 10 (the dense path pays Python glue and numpy calls per step that
the compiled step does not), and from N = 40 on the condensed QP's O(N^2) data and DAQP's dense
factorisations dominate. ``"rti-dense"`` stays selectable as the reference implementation.
Without CasADi's hpipm plugin, ``"fast"`` is ``"rti-dense"``.
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from mrctrl.errors import InputError
from mrctrl.private_hpipm import use_private_hpipm_plugin

from .config import SOLVER_NAMES
from .nlp import NLPBackend
from .ocp import TrackingOCP
from .rti import RealTimeIteration
from .step import StructuredRTI


def available_solvers() -> tuple[str, ...]:
    """The solver names usable with this CasADi build."""
    names = ["fast", "rti-dense", "ipopt"]
    use_private_hpipm_plugin()  # before CasADi loads its hpipm plugin: see mrctrl.private_hpipm
    if ca.has_conic("hpipm"):
        names.append("sqp")
    if ca.has_nlpsol("fatrop"):
        names.append("fatrop")
    return tuple(names)


def make_backend(ocp: TrackingOCP, target: Any = None, reference: Any = None, shared: Any = None) -> Any:
    """The backend named by ``ocp.config.solver``; a clear error lists the usable names. ``"fast"`` needs
    the NMPC's :class:`~controllers.targets.TargetGenerator` and reference (they are built into its Function);
    ``shared``: the backend of the NMPC whose compiled step a ``"fast"`` one runs (the same vehicle with other
    rotors failed), ignored by the others."""
    name = ocp.config.solver
    if name not in SOLVER_NAMES or name not in available_solvers() + ("rti",):
        raise InputError(f"unknown or unavailable MPC solver {name!r}; available: {', '.join(available_solvers())}"
                         " (sqp needs CasADi's hpipm plugin, fatrop its fatrop plugin)")
    if name in ("fast", "rti") and ca.has_conic("hpipm") and target is not None:
        return StructuredRTI(ocp, target, reference, shared=shared if isinstance(shared, StructuredRTI) else None)
    if name in ("fast", "rti", "rti-dense"):
        return RealTimeIteration(ocp)
    return NLPBackend(ocp, {"ipopt": "ipopt", "sqp": "sqpmethod", "fatrop": "fatrop"}[name])
