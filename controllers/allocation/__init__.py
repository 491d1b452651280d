"""Control allocation: body wrench -> rotor speeds, replacing the paper's omega^2 = E_B^-1 u_B (eq. 17).

* :class:`QPAllocator` -- weighted least squares with rotor limits, optional slew limits and lexicographic
  priorities, exact (an active-set QP), a few microseconds per call on the ``"fast"`` backend.
* Baselines with the same call and result: :class:`InverseAllocator` (eq. 17),
  :class:`PseudoInverseAllocator` (pinv + clip), :class:`SequentialDesaturationAllocator` (PX4 style).
* :class:`AllocationResult` / :class:`BatchAllocationResult` with an :class:`AllocationStatus`; the command
  is always finite and within the rotor limits.
* Rotor failures: allocators on ``airframe.with_failed_rotors([...])``, and :func:`attainability_report`.

Example::

    import numpy as np
    from mrctrl import airframes
    from controllers.allocation import QPAllocator, attainability_report

    af = airframes.default(tilt_deg=20, scheme="tangential")          # the paper's Hexa X, tilted
    alloc = QPAllocator(af)                                             # backend "fast": CasADi + DAQP
    res = alloc.allocate([1.0, 0.0, af.weight, 0.0, 0.3, 0.0])          # [Fx, Fy, Fz, tau_x, tau_y, tau_z]
    res.status, res.rpm, res.wrench_error, res.saturated, res.solver
    u = res.omega_squared                                               # always finite, within limits

    # inside a loop: slew limits around the last command, never an exception for a NaN sample
    alloc = QPAllocator(af, slew_rate=2e4, priorities="default")
    res = alloc.allocate(w, previous=u, on_invalid="fallback")

    # rotor failures
    broken = af.with_failed_rotors([0])                                 # motor 1 (0-based index 0)
    QPAllocator(broken).allocate(w).omega_squared[0] == 0.0
    print(attainability_report(broken))

Modules: ``problem`` (scaling, regularisation, priorities), ``exact`` (the formulation of the fast path, huge
requests), ``backends``, ``base``, ``qp``, ``baselines``,
``results`` (status table), ``failures``, ``paper`` (the ``mrctrl paper`` section); the command
``mrctrl allocate`` is ``mrctrl.cli.allocate``. Measured speed and exactness: ``bench/README.md``
(section "Allocation").
"""

from .backends import EXACT_OPTIONS, available_backends
from .baselines import InverseAllocator, PseudoInverseAllocator, SequentialDesaturationAllocator
from .failures import AttainabilityReport, WrenchCheck, attainability_report, hover_margins, standard_wrenches
from .problem import DEFAULT_PRIORITIES, AllocationProblem
from .qp import QPAllocator
from .results import AllocationResult, AllocationStatus, BatchAllocationResult

__all__ = [
    "QPAllocator", "InverseAllocator", "PseudoInverseAllocator", "SequentialDesaturationAllocator",
    "AllocationResult", "AllocationStatus", "BatchAllocationResult", "AllocationProblem", "DEFAULT_PRIORITIES",
    "AttainabilityReport", "WrenchCheck", "attainability_report", "hover_margins", "standard_wrenches",
    "available_backends", "EXACT_OPTIONS",
]
