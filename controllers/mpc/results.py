"""Result of one MPC step (:class:`MPCResult`), its status (:class:`MPCStatus`) and the mapping from each
solver's own return status.

Status mapping (solver return status -> :class:`MPCStatus`; only SUCCESS and ACCEPTABLE use the new plan,
every other status applies the fallback command and says so in ``MPCResult.fallback``)

=========================================== ============== ============== ==========================
solver return status                        IPOPT          sqpmethod      fatrop (integer flag)
=========================================== ============== ============== ==========================
Solve_Succeeded / fatrop 0                  SUCCESS        SUCCESS        SUCCESS
Solved_To_Acceptable_Level                  ACCEPTABLE     -              -
Feasible_Point_Found                        ACCEPTABLE     -              -
Maximum_Iterations_Exceeded / fatrop 1      MAX_ITERATIONS MAX_ITERATIONS MAX_ITERATIONS
Maximum_CpuTime/WallTime_Exceeded           TIME_LIMIT     -              -
Infeasible_Problem_Detected                 INFEASIBLE     INFEASIBLE     -
Restoration_Failed                          INFEASIBLE     -              -
Invalid_Number_Detected, Diverging_Iterates NUMERICAL_ERR. NUMERICAL_ERR. -
Search_Direction_Becomes_Too_Small          SOLVER_FAILED  SOLVER_FAILED  -
fatrop -1 (exception inside the solver)     -              -              SOLVER_FAILED
anything else                               unified (*)    unified (*)    unified (*)
an exception raised by the solver call      SOLVER_FAILED  SOLVER_FAILED  SOLVER_FAILED
=========================================== ============== ============== ==========================

(*) by CasADi's ``unified_return_status``: SOLVER_RET_SUCCESS -> SUCCESS, SOLVER_RET_LIMITED -> MAX_ITERATIONS,
SOLVER_RET_NAN -> NUMERICAL_ERROR, SOLVER_RET_INFEASIBLE -> INFEASIBLE, otherwise SOLVER_FAILED.

The compiled real-time iteration (solver ``"fast"``, :mod:`controllers.mpc.step`) solves one sparse OCP QP
per step inside a compiled CasADi Function, first by the Riccati active-set solver
(:mod:`controllers.mpc.riccati`: an active-set method, then an interior-point phase), with HPIPM only when that
answer is not certified; the Function's outputs do
not include HPIPM's return code; the status comes from a KKT certificate of the returned iterate, computed in the
same call (primal residual of the constraints and bounds; stationarity and complementarity with the solver's
multipliers; tolerances :data:`controllers.mpc.step.CERTIFICATE_TOLERANCE`), after a second HPIPM attempt in
"robust" mode when the first ("speed") is not certified. ``raw_status`` names the answer's source: ``"riccati
active set: KKT certified"``, ``"riccati interior point + active-set polish: ..."`` (the compiled solver's
interior-point phase after its active-set changes ran out), ``"hpipm: ..."``, ``"hpipm (robust mode): ..."``,
with ``" + active-set polish"`` when HPIPM's answer was polished. What each HPIPM return code becomes through it:

=============================================== ============================================================
HPIPM return code (``d_ocp_qp_ipm_get_status``) MPCStatus of the step (from the certificate)
=============================================== ============================================================
0 success (residuals below HPIPM's tolerance)    SUCCESS (certified; HPIPM's tolerance is below the
                                                 certificate's)
1 maximum number of iterations                   SUCCESS if the iterate is certified anyway, else
                                                 INFEASIBLE when the primal residual is too large (an
                                                 infeasible QP, e.g. an impossible tilt bound) or
                                                 MAX_ITERATIONS when only the dual one is
2 minimum step length (no progress)              as for 1
3 NaN in the computation                         NUMERICAL_ERROR (non-finite iterate or cost)
an evaluation error of the Function              NUMERICAL_ERROR ("non-finite QP solution")
an exception raised by the call                  SOLVER_FAILED
=============================================== ============================================================

The dense real-time iteration (solver ``"rti-dense"``) solves one condensed QP per step with DAQP; its exit
flags map as 1, 2 (optimal, soft optimal) -> SUCCESS; -1 (primal infeasible) -> INFEASIBLE; -4 (iteration
limit) -> MAX_ITERATIONS; -2, -3, -5, -6 (cycling, unbounded, non-convex, overdetermined working set) ->
SOLVER_FAILED. Whatever the solver, a non-finite plan is NUMERICAL_ERROR, and checks made before any
solver runs give INVALID_STATE (non-finite measured state) and INVALID_REFERENCE (non-finite reference).

Severities (:mod:`mrctrl.results`): SUCCESS is ok; ACCEPTABLE is degraded (the plan is applied); RECOVERED is
degraded and a fallback (below); every other status is failed and applies the fallback command (``fallback`` is
True).

Fallback chain of the real-time iterations (``"fast"``, ``"rti-dense"``; :attr:`MPCConfig.recovery
<controllers.mpc.config.MPCConfig>`), each stage tried only when the one before gave no usable plan:

===== ============================================================ ============ ===========================
stage what runs                                                    status       ``fallback_source``
===== ============================================================ ============ ===========================
0     the real-time iteration from the shifted previous plan       its own      NONE
1     ``"reseed"``: the same RTI re-seeded at the targets of the   RECOVERED    RESEEDED
      current airframe (states along the reference, inputs the
      target allocation: the hover trim at rest) with up to
      ``recovery_iterations`` certified SQP iterations
2     ``"ipopt"``: one warm-started IPOPT solve of the same OCP    RECOVERED    ROBUST_SOLVE
      within ``recovery_time`` (only if the step's control period
      is not used up)
3     the previous usable plan, shifted to the current time        stage 0's    PREVIOUS_PLAN
4     the hover trim of the airframe                               stage 0's    HOVER
===== ============================================================ ============ ===========================

RECOVERED steps apply a certified plan of the same OCP, but not the requested iterate, so they are counted as
fallbacks (``MPCResult.fallback``); their ``raw_status`` and ``message`` name the failure of stage 0 and the
stage that recovered. Stages 3 and 4 keep stage 0's status and list every failed stage in the message.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from mrctrl.errors import InputError, SolverError
from mrctrl.results import Result, Severity, Status

_FAILED = Severity.FAILED


class MPCStatus(Status):
    """Outcome of one MPC step (see the module docstring for the mapping from solver statuses)."""

    SUCCESS = ("success", Severity.OK)
    ACCEPTABLE = ("acceptable", Severity.DEGRADED)
    RECOVERED = ("recovered", Severity.DEGRADED, True)  # the RTI failed; a recovery stage's plan is applied
    MAX_ITERATIONS = ("max_iterations", _FAILED, True)
    TIME_LIMIT = ("time_limit", _FAILED, True)
    INFEASIBLE = ("infeasible", _FAILED, True)
    NUMERICAL_ERROR = ("numerical_error", _FAILED, True)
    SOLVER_FAILED = ("solver_failed", _FAILED, True)
    INVALID_STATE = ("invalid_state", _FAILED, True, True)
    INVALID_REFERENCE = ("invalid_reference", _FAILED, True, True)

    @property
    def usable(self) -> bool:
        """Whether a solver's own plan is applied (otherwise a fallback is): ``not fallback``. RECOVERED plans
        are applied too, but by the fallback chain, not as the requested solver's answer."""
        return not self.fallback


class FallbackSource(enum.Enum):
    """Where the applied command came from."""

    NONE = "none"  # the new plan
    RESEEDED = "reseeded"  # the real-time iteration re-seeded at the targets (status RECOVERED)
    ROBUST_SOLVE = "robust_solve"  # one warm-started IPOPT solve within a time budget (status RECOVERED)
    PREVIOUS_PLAN = "previous_plan"  # the last usable plan, shifted to the current time
    HOVER = "hover"  # the hover trim (no usable plan covers the current time)


_IPOPT: dict[str, MPCStatus] = {
    "Solve_Succeeded": MPCStatus.SUCCESS,
    "Solved_To_Acceptable_Level": MPCStatus.ACCEPTABLE,
    "Feasible_Point_Found": MPCStatus.ACCEPTABLE,
    "Maximum_Iterations_Exceeded": MPCStatus.MAX_ITERATIONS,
    "Maximum_CpuTime_Exceeded": MPCStatus.TIME_LIMIT,
    "Maximum_WallTime_Exceeded": MPCStatus.TIME_LIMIT,
    "Infeasible_Problem_Detected": MPCStatus.INFEASIBLE,
    "Restoration_Failed": MPCStatus.INFEASIBLE,
    "Invalid_Number_Detected": MPCStatus.NUMERICAL_ERROR,
    "Diverging_Iterates": MPCStatus.NUMERICAL_ERROR,
    "Search_Direction_Becomes_Too_Small": MPCStatus.SOLVER_FAILED,
}

_SQPMETHOD: dict[str, MPCStatus] = {
    "Solve_Succeeded": MPCStatus.SUCCESS,
    "Maximum_Iterations_Exceeded": MPCStatus.MAX_ITERATIONS,
    "Infeasible_Problem_Detected": MPCStatus.INFEASIBLE,
    "Invalid_Number_Detected": MPCStatus.NUMERICAL_ERROR,
    "Search_Direction_Becomes_Too_Small": MPCStatus.SOLVER_FAILED,
}

_FATROP: dict[str, MPCStatus] = {
    "0": MPCStatus.SUCCESS,
    "1": MPCStatus.MAX_ITERATIONS,
    "-1": MPCStatus.SOLVER_FAILED,
}

_UNIFIED: dict[str, MPCStatus] = {
    "SOLVER_RET_SUCCESS": MPCStatus.SUCCESS,
    "SOLVER_RET_LIMITED": MPCStatus.MAX_ITERATIONS,
    "SOLVER_RET_NAN": MPCStatus.NUMERICAL_ERROR,
    "SOLVER_RET_INFEASIBLE": MPCStatus.INFEASIBLE,
}

_TABLES: dict[str, dict[str, MPCStatus]] = {"ipopt": _IPOPT, "sqpmethod": _SQPMETHOD, "fatrop": _FATROP}

DAQP_EXITFLAGS: dict[int, MPCStatus] = {
    1: MPCStatus.SUCCESS,
    2: MPCStatus.SUCCESS,
    -1: MPCStatus.INFEASIBLE,
    -2: MPCStatus.SOLVER_FAILED,
    -3: MPCStatus.SOLVER_FAILED,
    -4: MPCStatus.MAX_ITERATIONS,
    -5: MPCStatus.SOLVER_FAILED,
    -6: MPCStatus.SOLVER_FAILED,
}


def map_solver_status(plugin: str, return_status: object, unified_status: str | None = None) -> MPCStatus:
    """Map a CasADi nlpsol plugin's ``stats()['return_status']`` to :class:`MPCStatus` (table above).

    ``plugin`` is ``"ipopt"``, ``"sqpmethod"`` or ``"fatrop"``; a status the plugin table does not list is
    mapped through CasADi's ``stats()['unified_return_status']`` when given, else to SOLVER_FAILED.
    """
    table = _TABLES.get(plugin, {})
    status = str(return_status)
    if status in table:
        return table[status]
    if unified_status is not None and str(unified_status) in _UNIFIED:
        return _UNIFIED[str(unified_status)]
    return MPCStatus.SOLVER_FAILED


def map_daqp_exitflag(exitflag: int) -> MPCStatus:
    """Map a DAQP exit flag to :class:`MPCStatus`."""
    return DAQP_EXITFLAGS.get(int(exitflag), MPCStatus.SOLVER_FAILED)


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class MPCResult(Result):
    """One MPC step (a :class:`mrctrl.results.Result`). ``omega_squared`` is always finite and within the rotor
    limits; ``fallback`` (from the status) is True when it is not the requested solver's new plan's first input
    (a recovery stage's plan, the previous plan or the hover trim: :class:`FallbackSource`).

    Attributes
        omega_squared: (n,) rotor command u = omega^2 [rad^2/s^2] to apply now.
        status: :class:`MPCStatus` of this step.
        fallback_source: where the command came from (:class:`FallbackSource`).
        t: time of the step [s].
        predicted_times: (N+1,) absolute times of the predicted states [s].
        predicted_states: (N+1, 12) predicted Euler states (``mrctrl.conventions`` order) of the applied plan
            (the new plan or a recovery stage's, or the shifted previous one on fallback; the hover state when there
            is none).
        predicted_inputs: (N, n) predicted inputs omega^2 [rad^2/s^2] of the applied plan.
        iterations: solver iterations (SQP iterations / QP solves for ``"fast"`` and ``"rti-dense"``).
        solve_time: wall time of the whole step [s] (measurement checks, warm start, solver, fallback).
        solver_time: wall time spent inside the solver call(s) [s].
        cost: optimal cost of the new plan (NaN when the solver failed).
        solver: the solver name.
        raw_status: the solver's own return status (string or exit flag).
        message: a human-readable account of the step.
        disturbance: (6,) disturbance parameter used in the prediction [N (E), N m (B)].
    """

    omega_squared: np.ndarray
    status: MPCStatus
    fallback_source: FallbackSource
    t: float
    predicted_times: np.ndarray
    predicted_states: np.ndarray
    predicted_inputs: np.ndarray
    iterations: int
    solve_time: float
    solver_time: float
    cost: float
    solver: str
    raw_status: str
    message: str
    disturbance: np.ndarray = field(default_factory=lambda: np.zeros(6))
    _error: ClassVar[type[Exception]] = SolverError

    def __post_init__(self) -> None:
        for name in ("omega_squared", "predicted_times", "predicted_states", "predicted_inputs", "disturbance"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        if not np.all(np.isfinite(self.omega_squared)):
            raise InputError(f"MPCResult.omega_squared must be finite, got {self.omega_squared.tolist()}")
        if not isinstance(self.status, MPCStatus):
            raise InputError(f"MPCResult.status must be an MPCStatus, got {self.status!r}")

    def _subject(self) -> str:
        return f"MPC step at t={self.t:.4g} s ({self.raw_status})"
