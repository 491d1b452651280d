"""Solver backends by name.

======== ===================================================================================== =========
name     what it is                                                                            rate limit
======== ===================================================================================== =========
fast     real-time iteration: one Gauss-Newton SQP step per control step, the shooting          yes
         constraints linearised by a compiled CasADi Function and condensed into a dense QP
         solved by DAQP (:mod:`controllers.mpc.rti`). ``"rti"`` is an alias.
ipopt    CasADi ``nlpsol`` IPOPT, exact Hessian, primal warm start (the reference)              yes
sqp      CasADi ``sqpmethod`` + HPIPM on the OCP structure, Gauss-Newton Hessian, primal+dual   no
         warm start
fatrop   CasADi ``nlpsol`` fatrop with automatic structure detection                           no
======== ===================================================================================== =========
"""

from __future__ import annotations

import casadi as ca

from mrctrl.errors import InputError

from .backend import Backend
from .config import SOLVER_NAMES
from .nlp import NLPBackend
from .ocp import TrackingOCP
from .rti import RealTimeIteration


def available_solvers() -> tuple[str, ...]:
    """The solver names usable with this CasADi build."""
    names = ["fast", "ipopt"]
    if ca.has_conic("hpipm"):
        names.append("sqp")
    if ca.has_nlpsol("fatrop"):
        names.append("fatrop")
    return tuple(names)


def make_backend(ocp: TrackingOCP) -> Backend:
    """The backend named by ``ocp.config.solver``; a clear error lists the usable names."""
    name = ocp.config.solver
    if name not in SOLVER_NAMES or name not in available_solvers() + ("rti",):
        raise InputError(f"unknown or unavailable MPC solver {name!r}; available: {', '.join(available_solvers())}"
                         " (sqp needs CasADi's hpipm plugin, fatrop its fatrop plugin)")
    if name in ("fast", "rti"):
        return RealTimeIteration(ocp)
    return NLPBackend(ocp, {"ipopt": "ipopt", "sqp": "sqpmethod", "fatrop": "fatrop"}[name])
