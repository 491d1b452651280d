"""Continuous refinement of a design: per-rotor cant and dihedral angles, starting from a discrete design.

The exhaustive search (:mod:`analysis.design.search`) gives every rotor the same cant magnitude and dihedral.
:func:`refine` then lets each rotor's cant beta_k and (optionally) dihedral alpha_k move, improving **one**
objective while holding the others at least as good as the start - a Pareto improvement, never a trade:

* the single rotor losses the start survives stay survived, with a failure torque margin not below the start's;
* the objectives named in ``hold`` (default: authority and power; pass the search's Pareto objectives) do not
  get worse;
* ``objective="authority"``: maximise the lateral authority;
* ``objective="power"``: minimise the hover power (sum omega^3);
* ``objective="condition"``: minimise a smooth bound of the condition number of the scaled E_B,
  ``||A||_F^2 tr((A A^T)^-1)`` (>= kappa^2; the core's condition number is what is reported and held).

Two methods:

``method="gradient"`` (default)
    One smooth nonlinear program solved by IPOPT with exact derivatives from the **symbolic** movement matrix
    E_B(alpha, beta) (:func:`mrctrl.geometry.rotor_axis_from_angles` and
    :func:`mrctrl.geometry.movement_matrix_from_geometry` on CasADi symbols). The LP-defined quantities are
    lifted into it exactly: "lateral authority >= a" is the existence of commands ``v_+x, v_-x, v_+y, v_-y`` in the
    box with ``A v = (+-a, 0, 1, 0, 0, 0)`` (scaled units: forces / weight); "loss of rotor i survived" is the
    existence of a command with rotor i stopped, every other rotor at least ``STRICT_MARGIN`` inside its limits,
    zero moment and ``|A_f w| = 1`` (a static hover strictly inside the limits at some attitude, as
    :mod:`mrctrl.capability.hover` defines it). For fixed angles the lifted program is the LP itself, so its
    multipliers are the LP duals and the angle gradient IPOPT follows is the LP's sensitivity.
``method="pattern"``
    Derivative-free compass search on the same angles: every trial is evaluated by the core's capability
    (the LP objectives exactly as reported); steps of ``step_deg`` halved down to ``min_step_deg``.

Either way the result is re-evaluated by :func:`~analysis.design.objectives.evaluate_design` (the core) and
accepted only if the core confirms the improvement and every held objective; otherwise the step towards the
optimiser's answer is halved (up to 6 times) and the start is returned if nothing passes
(:attr:`RefineStatus.NO_IMPROVEMENT`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import casadi as ca
import numpy as np

from mrctrl.capability import capability
from mrctrl.capability.hover import static_hover_of_set
from mrctrl.errors import InputError
from mrctrl.geometry import movement_matrix_from_geometry, rotor_axis_from_angles, rotor_position
from mrctrl.results import Result, Severity, Status

from .objectives import Constraints, DesignEvaluation, evaluate_design
from .space import Design, Vehicle

REFINE_OBJECTIVES: tuple[str, ...] = ("authority", "power", "condition")
"""Objectives :func:`refine` improves."""

STRICT_MARGIN: float = 1e-3
"""Slack to the rotor limits (fraction of omega_max^2) the gradient method keeps for survived losses."""

_TOL = {"authority": 1e-6, "power": 1e-7, "condition": 1e-6}


class RefineStatus(Status):
    """Outcome of :func:`refine` (severities as in :mod:`mrctrl.results`)."""

    IMPROVED = ("improved", Severity.OK)
    NO_IMPROVEMENT = ("no improvement", Severity.DEGRADED, True)  # the start is returned


@dataclass(frozen=True, eq=False)
class RefineResult(Result):
    """The result of :func:`refine` (a :class:`~mrctrl.results.Result`).

    Attributes
        status: :class:`RefineStatus`; start, best: evaluations (``best is start`` when nothing improved);
        objective, method; evaluations: core evaluations made; steps: accepted moves (pattern search) or step
        halvings (gradient); nlp_status: IPOPT's return status (gradient method).
    """

    status: RefineStatus
    start: DesignEvaluation
    best: DesignEvaluation
    objective: str
    method: str
    evaluations: int
    steps: int
    nlp_status: str = ""

    _dict_fields: ClassVar[tuple[str, ...]] = ("status", "objective", "method", "evaluations", "steps", "nlp_status")

    @property
    def solver(self) -> str:
        """IPOPT (gradient method) or the compass search."""
        return "ipopt" if self.method == "gradient" else "compass search"

    @property
    def message(self) -> str:
        """The outcome in words."""
        if self.status is RefineStatus.NO_IMPROVEMENT:
            return f"{self.method} refinement of {self.objective} found no improvement the core confirms"
        a, b = _objective_value(self.start, self.objective), _objective_value(self.best, self.objective)
        return f"{self.objective} {a:.4g} -> {b:.4g} ({self.method})"


def _objective_value(e: DesignEvaluation, objective: str) -> float:
    if objective == "authority":
        return e.lateral_authority
    if objective == "power":
        return e.hover_power
    return e.condition_number


def _improves(new: DesignEvaluation, start: DesignEvaluation, objective: str, max_tilt: float | None,
              hold: frozenset[str]) -> bool:
    """The core confirms: better ``objective``, the survived losses kept, every objective in ``hold`` not worse,
    every rotor within the tilt limit."""
    if max_tilt is not None and new.max_tilt_deg > max_tilt + 1e-9:
        return False
    if not math.isfinite(new.hover_power) or not set(start.survived_motors) <= set(new.survived_motors):
        return False
    checks = {
        "authority": new.lateral_authority >= start.lateral_authority - 1e-9,
        "power": new.hover_power <= start.hover_power + 1e-9,
        "margin": new.failure_torque_margin >= start.failure_torque_margin - 1e-9,
        "robust": (new.robust_losses or 0) >= (start.robust_losses or 0),
        "condition": new.condition_number <= start.condition_number * (1 + 1e-9),
    }
    if not all(ok for name, ok in checks.items() if name in hold and name != objective):
        return False
    if objective == "authority":
        return new.lateral_authority > start.lateral_authority + _TOL["authority"]
    if objective == "power":
        return new.hover_power < start.hover_power - _TOL["power"]
    return new.condition_number < start.condition_number * (1 - _TOL["condition"])


DEFAULT_HOLD: frozenset[str] = frozenset({"authority", "power"})
"""Objectives :func:`refine` holds by default (besides the survived losses, always held)."""


def _design(start: Design, beta: np.ndarray, alpha: np.ndarray) -> Design:
    return Design(start.chi_deg, start.spins, tuple(float(np.degrees(b)) for b in beta),
                  tuple(float(np.degrees(a)) for a in alpha))


def refine(start: DesignEvaluation, vehicle: Vehicle, *, objective: str = "authority", method: str = "gradient",
           max_tilt_deg: float | None = None, dihedral: bool = True, constraints: Constraints | None = None,
           hold: Iterable[str] = DEFAULT_HOLD, step_deg: float = 4.0, min_step_deg: float = 0.25,
           budget: int = 400, authority_threshold: float | None = None) -> RefineResult:
    """Refine the per-rotor angles of ``start`` (see the module docstring).

    ``max_tilt_deg`` bounds every rotor's tilt (default: the constraints', else the start's own largest tilt);
    ``dihedral=False`` keeps the dihedrals fixed; ``hold``: the objectives (names of
    :data:`~analysis.design.objectives.OBJECTIVES`: authority, power, margin, condition; others are ignored)
    that must not get worse - pass the search's Pareto objectives to get a design that dominates the start;
    ``budget`` caps the core evaluations of the pattern search.
    """
    if not isinstance(start, DesignEvaluation):
        raise InputError(f"start must be a DesignEvaluation, got {type(start).__name__}")
    if objective not in REFINE_OBJECTIVES:
        raise InputError(f"objective must be one of {REFINE_OBJECTIVES}, got {objective!r}")
    if method not in ("gradient", "pattern"):
        raise InputError(f"method must be 'gradient' or 'pattern', got {method!r}")
    if not start.feasible and not math.isfinite(start.hover_power):
        raise InputError(f"cannot refine {start.design.label!r}: it cannot hover level")
    if start.losses_survived is None:
        raise InputError("start must carry the rotor-failure study (evaluate it with failures=True)")
    if start.design.n < 6:
        raise InputError(f"refine needs at least 6 rotors (E_B of rank 6), got a {start.design.n}-rotor design")
    cons = Constraints() if constraints is None else constraints
    limit = max_tilt_deg if max_tilt_deg is not None else cons.max_tilt_deg
    if limit is None:
        limit = max(start.max_tilt_deg, 1e-6)
    limit = float(limit)
    if not (math.isfinite(limit) and 0 < limit < 90):
        raise InputError(f"max_tilt_deg must be in (0, 90) deg, got {max_tilt_deg!r}")
    if objective == "condition" and not math.isfinite(start.condition_number):
        raise InputError(f"cannot refine the condition number of {start.design.label!r}: E_B has rank < 6")
    held = frozenset(str(h) for h in hold)
    if method == "pattern":
        return _pattern(start, vehicle, objective, limit, dihedral, cons, held, step_deg, min_step_deg, budget,
                        authority_threshold)
    return _gradient(start, vehicle, objective, limit, dihedral, cons, held, authority_threshold)


def _evaluate(d: Design, vehicle: Vehicle, cons: Constraints, threshold: float | None, method: str
              ) -> DesignEvaluation:
    return evaluate_design(d, vehicle, cons, authority_threshold=threshold, method=method)


# ---------------------------------------------------------------------- derivative-free
def _pattern(start: DesignEvaluation, vehicle: Vehicle, objective: str, limit: float, dihedral: bool,
             cons: Constraints, hold: frozenset[str], step: float, min_step: float, budget: int,
             threshold: float | None) -> RefineResult:
    label = "refined (compass search)"
    d0 = start.design
    best, x = start, np.array(d0.cant_deg + (d0.dihedral_deg if dihedral else ()), dtype=float)
    n = d0.n
    evals = steps = 0
    step = float(step)
    while step >= min_step and evals < budget:
        moved = False
        for k in range(x.size):
            for sign in (1.0, -1.0):
                if evals >= budget:
                    break
                trial = x.copy()
                trial[k] += sign * step
                beta = trial[:n]
                alpha = trial[n:] if dihedral else np.array(d0.dihedral_deg)
                if np.any(np.abs(trial) >= limit + 1e-9):
                    continue
                cand = Design(d0.chi_deg, d0.spins, tuple(beta), tuple(alpha))
                if cand.max_tilt_deg > limit + 1e-9:
                    continue
                cheap = evaluate_design(cand, vehicle, cons, failures=False, authority_threshold=threshold)
                evals += 1
                if not _improves(replace(cheap, losses_survived=best.losses_survived,
                                         survived_motors=best.survived_motors, robust_losses=best.robust_losses,
                                         failure_torque_margin=best.failure_torque_margin),
                                 best, objective, limit, hold):
                    continue  # screened without the failure study
                e = _evaluate(cand, vehicle, cons, threshold, label)
                evals += 1
                if _improves(e, best, objective, limit, hold):
                    best, x, moved = e, trial, True
                    steps += 1
        if not moved:
            step /= 2.0
    status = RefineStatus.IMPROVED if best is not start else RefineStatus.NO_IMPROVEMENT
    return RefineResult(status, start, best, objective, "pattern", evals, steps)


# ---------------------------------------------------------------------- gradient (IPOPT, symbolic E_B)
def symbolic_movement_matrix(design: Design, vehicle: Vehicle, dihedral: bool = True) -> tuple[ca.Function, int]:
    """``E_B(theta)`` (6 x n) as a CasADi Function of theta = (beta_1..beta_n[, alpha_1..alpha_n]) [rad] (cants,
    then dihedrals; without ``dihedral`` they are the design's constants), and the length of theta."""
    n = design.n
    m = 2 * n if dihedral else n
    theta = ca.SX.sym("theta", m)
    chi = np.radians(design.chi_deg)
    pos = np.column_stack([rotor_position(c, vehicle.arm_length) for c in chi])
    cols = []
    for k in range(n):
        alpha = theta[n + k] if dihedral else math.radians(design.dihedral_deg[k])
        cols.append(rotor_axis_from_angles(float(chi[k]), alpha, theta[k]))
    E = movement_matrix_from_geometry(pos, ca.horzcat(*cols), design.spins, vehicle.thrust_coefficient,
                                      vehicle.drag_coefficient)
    return ca.Function("E_B", [theta], [E], ["theta"], ["E_B"]), m


def _gradient(start: DesignEvaluation, vehicle: Vehicle, objective: str, limit: float, dihedral: bool,
              cons: Constraints, hold: frozenset[str], threshold: float | None) -> RefineResult:
    label = "refined (gradient, IPOPT)"
    d0 = start.design
    n = d0.n
    af0 = d0.airframe(vehicle)
    cap0 = capability(af0, threshold)
    s = cap0.scaling
    E_fun, m = symbolic_movement_matrix(d0, vehicle, dihedral)
    theta = ca.SX.sym("theta", m)
    A = E_fun(theta) * s.u_scale / ca.DM(np.tile(s.wrench[:, None], (1, n)))
    lo_s, hi_s = vehicle.omega_min**2 / s.u_scale, vehicle.omega_max**2 / s.u_scale
    h = ca.DM([0, 0, 1, 0, 0, 0])
    # variables: theta, v0 (hover), a (authority), four lateral commands, one command per survived loss
    v0 = ca.SX.sym("v0", n)
    a = ca.SX.sym("a")
    lat = [ca.SX.sym(f"v{k}", n) for k in range(4)]
    lost = [i - 1 for i in start.survived_motors]
    ws = [ca.SX.sym(f"w{i}", n) for i in lost]
    g, glo, ghi = [], [], []

    def eq(expr: Any) -> None:
        g.append(expr)
        glo.extend([0.0] * expr.numel())
        ghi.extend([0.0] * expr.numel())

    eq(A @ v0 - h)
    for k, (axis, sign) in enumerate(((0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0))):
        e = np.zeros(6)
        e[axis] = sign
        eq(A @ lat[k] - h - a * ca.DM(e))
    for w in ws:
        eq(A[3:, :] @ w)
        f = A[:3, :] @ w
        eq(ca.dot(f, f) - 1.0)
    # tilt of every rotor: cos(alpha) cos(beta) >= cos(limit)
    c_lim = math.cos(math.radians(limit))
    for k in range(n):
        alpha = theta[n + k] if dihedral else math.radians(d0.dihedral_deg[k])
        g.append(ca.cos(alpha) * ca.cos(theta[k]) - c_lim)
        glo.append(0.0)
        ghi.append(ca.inf)
    power_ref = _power_ref(af0)
    power = ca.sum1((v0 + 1e-12) ** 1.5) * s.u_scale**1.5 / power_ref
    p0, a0 = start.hover_power, start.lateral_authority
    if objective != "power" and "power" in hold:
        g.append(power)
        glo.append(-ca.inf)
        ghi.append(p0)
    x = ca.vertcat(theta, v0, a, *lat, *ws)
    if objective == "authority":
        f_obj = -a
    elif objective == "power":
        f_obj = power
    else:
        M = A @ A.T
        f_obj = ca.sumsqr(A) * ca.trace(ca.inv(M))
    # bounds
    rad = math.radians(limit)
    lbx = [-rad] * m + [lo_s] * n + [a0 if objective != "authority" and "authority" in hold else 0.0] \
        + [lo_s] * (4 * n)
    ubx = [rad] * m + [hi_s] * n + [ca.inf] + [hi_s] * (4 * n)
    for i in lost:
        lb = [lo_s + STRICT_MARGIN] * n
        ub = [hi_s - STRICT_MARGIN] * n
        lb[i] = ub[i] = 0.0
        lbx += lb
        ubx += ub
    x0 = _initial_point(start, cap0, dihedral, lost)
    solver = ca.nlpsol("refine", "ipopt", {"x": x, "f": f_obj, "g": ca.vertcat(*g)},
                       {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": 500,
                        "ipopt.tol": 1e-9})
    sol = solver(x0=np.clip(x0, lbx, ubx), lbx=lbx, ubx=ubx, lbg=glo, ubg=ghi)
    nlp_status = str(solver.stats().get("return_status", ""))
    t_star = np.array(sol["x"]).ravel()[:m]
    t_start = np.radians(np.array(d0.cant_deg + (d0.dihedral_deg if dihedral else ()), dtype=float))
    evals = halvings = 0
    best = start
    frac = 1.0
    for _ in range(7):
        t = t_start + frac * (t_star - t_start)
        beta = t[:n]
        alpha = t[n:] if dihedral else np.radians(d0.dihedral_deg)
        cand = _design(d0, beta, alpha)
        cheap = evaluate_design(cand, vehicle, cons, failures=False, authority_threshold=threshold)
        evals += 1
        if _improves(replace(cheap, survived_motors=start.survived_motors, robust_losses=start.robust_losses,
                             failure_torque_margin=start.failure_torque_margin), start, objective, limit, hold):
            e = _evaluate(cand, vehicle, cons, threshold, label)  # the failure study only for a candidate
            if _improves(e, start, objective, limit, hold):
                best = e
                break
        frac /= 2.0
        halvings += 1
    status = RefineStatus.IMPROVED if best is not start else RefineStatus.NO_IMPROVEMENT
    return RefineResult(status, start, best, objective, "gradient", evals, halvings, nlp_status)


def _power_ref(af: Any) -> float:
    n = af.n_rotors
    return n * (af.weight / (n * af.thrust_coefficient)) ** 1.5


def _initial_point(start: DesignEvaluation, cap: Any, dihedral: bool, lost: list[int]) -> np.ndarray:
    """theta, v0, a, the four lateral commands (the core's LP solutions) and the survived-loss commands."""
    d = start.design
    s = cap.scaling
    ws = cap.wrench_set
    theta = np.radians(np.array(d.cant_deg + (d.dihedral_deg if dihedral else ()), dtype=float))
    from .objectives import hover_command

    u_h = hover_command(cap)
    parts = [theta, u_h / s.u_scale, [start.lateral_authority]]
    weight = cap.airframe.weight
    for axis, sign in ((0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)):
        e = np.zeros(6)
        e[axis] = sign
        fixed = {3: 0.0, 4: 0.0, 5: 0.0, 2: weight, 1 - axis: 0.0}
        r = ws.maximize(e, fixed)
        parts.append((r.omega_squared if r.ok else u_h) / s.u_scale)
    for i in lost:
        hov = static_hover_of_set(ws.with_failed([i]))
        parts.append(hov.omega_squared / s.u_scale)
    return np.concatenate([np.ravel(p) for p in parts])


def refine_chain(start: DesignEvaluation, vehicle: Vehicle, objectives: Sequence[str] = ("condition", "authority",
                 "power"), **options: Any) -> tuple[DesignEvaluation, tuple[RefineResult, ...]]:
    """:func:`refine` for each objective in turn, each step starting from the previous best; a step whose
    objective does not apply (the condition number of a rank-deficient design) is skipped. Returns the final
    evaluation and the steps' results."""
    current, steps = start, []
    for obj in objectives:
        try:
            r = refine(current, vehicle, objective=obj, **options)
        except InputError:
            if obj == "condition" and not math.isfinite(current.condition_number):
                continue
            raise
        steps.append(r)
        current = r.best
    return current, tuple(steps)
