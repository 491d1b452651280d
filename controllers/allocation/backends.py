"""QP backends of :class:`~controllers.allocation.qp.QPAllocator`.

``"fast"`` (default)
    The per-call fast path: the whole allocation -- scaling, the QP(s), clipping, the achieved wrench and
    an optimality certificate -- is one CasADi ``Function`` around ``qpsol(..., "daqp")``, built once per
    allocator and called through ``Function.buffer()`` on preallocated numpy arrays: no matrix is built or
    allocated per call. The QPs are those of the exact formulation (:mod:`.exact`): least squares in wrench
    coordinates, ties in null-space coordinates, never the ill-conditioned normal equations; the choice
    between them (the closed-form answer, L1, stage A, L2; with priorities stage A, else the priority sequence)
    is made inside the Function by short-circuit conditionals, so an attainable request within the limits costs
    no QP at all. With ``compiled=True`` the code around the QPs is compiled to C once (cached by
    :mod:`mrctrl.codegen`), about 0.8 us less per call. DAQP is a dual active-set method, exact up to its
    tolerances; ``primal_tol`` is tightened from its default 1e-6 to 1e-12, because at 1e-6 it returned
    points up to 2e-7 of omega_max^2 outside the bounds, which clipping turned into errors of 3e-7 of the
    hover command on the bench set. Every QP in the Function is feasible by construction (generated C fails
    the whole call on a QP DAQP does not solve). On redundant layouts without priorities (rings, octorotors,
    flat layouts) the Function first calls the compiled C allocation of :mod:`.native` (the same computation,
    the QPs solved by a Lawson-Hanson active-set method and a dual Newton projection, warm-started from the
    request's own closed-form command) and runs the CasADi/DAQP path only when that has no certified answer;
    :attr:`CasadiDaqpBackend.portable_function` is the Function without it (for C code generation).
    Warm starts: CasADi 3.8's daqp interface sets DAQP up and
    frees it on every call (it ignores ``x0``/``lam_x0``), so no state is kept between calls: an answer does
    not depend on earlier requests. Iterations: not reported by CasADi's daqp interface (-1).
``"daqp"``, ``"osqp"``, ``"quadprog"``, ... (any name in ``qpsolvers.available_solvers``)
    The same problem through ``qpsolvers.solve_problem``, levels one after the other, with the settings of
    :data:`EXACT_OPTIONS` unless ``backend_options`` overrides them. OSQP at its default tolerances was off
    on 68 % of the bench calls (and left the bounds); with 1e-10 and polishing it is exact, ~100x slower.

Every answer is checked, not trusted: the command is clipped to the limits, and accepted only if the
solver's raw bound (or priority-level) violation is below ``feasibility_tolerance`` and its optimality
residual below ``kkt_tolerance`` -- the natural residual of the (first) box QP at the clipped point,
multiplier-free and exact; for the later levels of a sequence the KKT residual with DAQP's multipliers on
``"fast"``, and the solver's success flag on qpsolvers backends. CasADi's ``qrqp`` was seen returning
points outside the bounds while reporting success: that is why.
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import os
import sys
import warnings
from collections.abc import Callable, Iterator
from typing import Any, NamedTuple, Protocol

import casadi as ca
import numpy as np
import qpsolvers

from mrctrl.codegen import compile_function
from mrctrl.errors import InputError

from .exact import PRIORITY_RESIDUAL_TOLERANCE, STAGE_A_TOLERANCE, condition_request_sx
from .problem import AllocationProblem

FAST_BACKEND: str = "fast"

EXACT_OPTIONS: dict[str, dict[str, Any]] = {
    "daqp": {"primal_tol": 1e-12},
    "osqp": {"eps_abs": 1e-10, "eps_rel": 1e-10, "polishing": True, "polish_refine_iter": 10, "max_iter": 200000},
    "quadprog": {},
    "proxqp": {"eps_abs": 1e-10, "eps_rel": 0.0},
    "piqp": {"eps_abs": 1e-10, "eps_rel": 1e-10},
    "clarabel": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
    "cvxopt": {"abstol": 1e-10, "reltol": 1e-10, "feastol": 1e-10},
    # HiGHS regularises QP Hessians by 1e-7 by default, which left its answers 3.5e-8 from the optimum
    "highs": {"qp_regularization_value": 0.0, "primal_feasibility_tolerance": 1e-10,
              "dual_feasibility_tolerance": 1e-10},
}
"""Solver settings used by default for the qpsolvers backends, chosen for answers exact to ~1e-9."""

FAST_DAQP_OPTIONS: dict[str, Any] = {"primal_tol": 1e-12}

PROXIMAL_OPTIONS: dict[str, Any] = {"eps_prox": 1e-6, "eta_prox": 1e-12}
"""DAQP settings on the semidefinite levels (its proximal-point iteration). eps_prox = 1e-4 converged too
slowly along weakly determined directions (a 5-degree radially tilted octorotor has sigma_min(A)^2 = 2.4e-7
and was left 5e-5 of its weight off an attainable request); 1e-8 made DAQP declare feasible levels
infeasible; 1e-6 passed every test."""

LEVEL1_PROXIMAL_OPTIONS: dict[str, Any] = {"eps_prox": 1e-8, "eta_prox": 1e-12}
"""DAQP's proximal iteration on level L1 of the exact formulation in (y, z) (:mod:`.exact`; used on layouts
whose ``weakest_direction`` is below :data:`PIVOTED_MIN_WEAKEST`), whose curvature is exactly 1 or 0. Measured
on 60 attainable and 60 saturating requests on each of the flat Hexa X, octo_x radial 10/1/0.25 degrees and rings
of 12 and 32 rotors: every call converged (DAQP exit 1) and attainable requests' wrench coordinates came out
within 1e-14 (well-conditioned layouts) to 5e-7 (0.25 degrees) of the request's (stage A then gives the exact
command); eps_prox = 1e-6 or 1e-4 hit DAQP's iteration limit on 20 % of the attainable requests at 1 and 0.25
degrees, eta_prox = 1e-16 at 0.25 degrees, eta_prox = 1e-20 on half of the saturating requests everywhere. A call
that does not converge makes the whole Function fail in generated C (:mod:`controllers.export_c`)."""

PIVOTED_PROXIMAL_OPTIONS: dict[str, Any] = {"eps_prox": 1e-6, "eta_prox": 1e-12}
"""The same for L1 in the pivoted form (layouts with ``weakest_direction`` >= :data:`PIVOTED_MIN_WEAKEST`):
every one of 300 requests (100 attainable, 200 saturating, up to 3x the bench's spread) converged on the flat Hexa
X and octo_x, octo_x radial 10 and 5 degrees, tangential 20 degrees, rings of 8-32 rotors and a flat hexa with a
failed rotor; 2.0 us less per saturated call than eps_prox = 1e-8 at 32 rotors, with errors of 2e-8 of hover
against 1e+0 (stalled) for the (y, z) form at 1e-8."""

PIVOTED_MIN_WEAKEST: float = 1e-3
"""L1 uses the pivoted form (simple bounds on k - r rotors, r general rows: cheap DAQP iterations, 20 instead of
28 times pinv + clip per saturated call at 32 rotors) on layouts at least this well conditioned, the (y, z) form
(general rows on every rotor, well scaled whatever A) below it."""

QPSOLVERS_DAQP_PROXIMAL_OPTIONS: dict[str, Any] = {"eps_prox": 1e-5, "eta_prox": 1e-12}
"""The same for the ``"daqp"`` backend (DAQP 0.11 through qpsolvers, a newer DAQP than CasADi's): at 1e-6 it
reported a feasible degenerate level (every rotor at its maximum) infeasible; 1e-5 and 1e-4 passed."""

NEEDS_DEFINITE_HESSIAN: dict[str, float] = {"quadprog": 1e-10, "highs": 1e-10}
"""qpsolvers solvers that refuse a semidefinite Hessian, and the multiple of the identity added for them on
the priority levels (scaled units)."""

C_STDOUT_SILENCED: frozenset[str] = frozenset({"osqp", "highs"})
"""Solvers whose C code prints to stdout even when not verbose (OSQP 1.x prints "Polishing not needed"
on every interior solution, osqp/osqp#785, through Python's sys.stdout; HiGHS 1.16 its banner on the first
solve); their calls run with sys.stdout and
file descriptor 1 discarded so that, e.g., ``mrctrl allocate --json`` output stays valid JSON."""


def _flush_c_stdout() -> None:
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # no C runtime reachable: nothing buffered we could flush
        pass


@contextlib.contextmanager
def _c_stdout_silenced() -> Iterator[None]:
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no usable fd 1 (embedded interpreters): nothing to silence
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        with contextlib.redirect_stdout(io.StringIO()):  # and text routed through Python's sys.stdout
            yield
    finally:
        _flush_c_stdout()  # C stdio buffers the text: flush it into /dev/null before fd 1 comes back
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


class BackendSolution(NamedTuple):
    """What a backend hands back to the allocator (internal).

    u (n,) [rad^2/s^2] clipped to the bounds; achieved (6,) [N, N m]; certificate: the optimality residual
    (NaN when unusable); violation: the largest bound/equality violation of the solver's raw answer (scaled);
    error: max weighted |A x - w_s| (scaled); iterations (-1 unknown); found: the solver's own success
    flag; message."""

    u: np.ndarray
    achieved: np.ndarray
    certificate: float
    violation: float
    error: float
    iterations: int
    found: bool
    message: str


class Backend(Protocol):
    """A QP backend bound to one :class:`AllocationProblem`."""

    name: str

    def solve(self, wrench: np.ndarray, previous: np.ndarray | None) -> BackendSolution:
        """Allocate ``wrench`` (6,) [N, N m]; ``previous`` (n,) [rad^2/s^2] centres the slew limits."""
        ...


def available_backends() -> tuple[str, ...]:
    """``"fast"`` (if CasADi has the daqp plugin) followed by the installed qpsolvers solvers."""
    fast = (FAST_BACKEND,) if ca.has_conic("daqp") else ()
    return fast + tuple(qpsolvers.available_solvers)


def unknown_backend_message(name: Any) -> str:
    """The error text for an unknown backend: what is installed and how to install more."""
    return (f"unknown QP backend {name!r}; installed: {', '.join(available_backends())}. Other qpsolvers "
            f"solvers install with `pip install qpsolvers[{name if isinstance(name, str) else 'NAME'}]` "
            f"(see https://github.com/qpsolvers/qpsolvers#solvers), e.g. `pip install qpsolvers[proxqp]`")


def make_backend(name: str, problem: AllocationProblem, options: dict[str, Any] | None = None,
                 compiled: bool = False) -> Backend:
    """The backend called ``name`` for ``problem``; an unknown name raises InputError listing what is installed.
    ``compiled``: compile the fast path's glue code to C (``"fast"`` only)."""
    if not isinstance(name, str):
        raise InputError(unknown_backend_message(name))
    if options is not None and not isinstance(options, dict):
        raise InputError(f"backend_options must be a dict of solver settings, got {options!r}")
    if name == FAST_BACKEND:
        if not ca.has_conic("daqp"):
            raise InputError("backend 'fast' needs CasADi's daqp plugin (casadi >= 3.6 wheels include it); "
                             + unknown_backend_message(name))
        return CasadiDaqpBackend(problem, options, compiled)
    if name not in qpsolvers.available_solvers:
        raise InputError(unknown_backend_message(name))
    return QpsolversBackend(problem, name, options)


# ====================================================================== the fast path
class CasadiDaqpBackend:
    """The fast path (see the module docstring and :mod:`.exact`). Keeps every Function it buffers alive: a
    ``FunctionBuffer`` does not hold a reference to its Function, and calling it after the Function is
    garbage-collected crashes the process."""

    name = FAST_BACKEND

    def __init__(self, problem: AllocationProblem, options: dict[str, Any] | None = None,
                 compiled: bool = False, native: bool = True) -> None:
        self.problem = problem
        self.compiled = bool(compiled)
        self._daqp_options = {**FAST_DAQP_OPTIONS, **(options or {})}
        self._native = self._native_available() if native else False
        self._portable: ca.Function | None = None
        self._embeddable: ca.Function | None = None
        self._graphs: dict[bool, tuple[list[ca.MX], ca.MX]] = {}
        n = problem.n
        # The buffers read/write these arrays in place: never rebind them.
        self.wrench_in = np.zeros(6)
        self.previous_in = np.zeros(n)
        self.out = np.zeros(n + 15)
        self._functions: dict[bool, ca.Function] = {}
        self.triggers: dict[bool, Callable[[], None]] = {}
        self._buffers: dict[bool, Any] = {}
        self._batch: tuple[Any, ...] | None = None
        for slew in (False, True) if problem.slew_x is not None else (False,):
            f = self.build_function(slew)
            buf, trigger = f.buffer()
            buf.set_arg(0, memoryview(self.wrench_in))
            if slew:
                buf.set_arg(1, memoryview(self.previous_in))
            buf.set_res(0, memoryview(self.out))
            self._functions[slew], self._buffers[slew], self.triggers[slew] = f, buf, trigger

    @property
    def function(self) -> ca.Function:
        """The Function of the call without slew limits: (wrench [N, N m]) -> out = [u (n), achieved (6),
        certificate, violation, error, wrench (6)] (the layout of :class:`BackendSolution`, then the request).
        With :attr:`native` it calls the compiled C solver of :mod:`.native` (a library of its own): to generate
        C code of the allocation use :attr:`portable_function`."""
        return self._functions[False]

    @property
    def native(self) -> bool:
        """True when this layout's requests are first answered by the compiled C solver of :mod:`.native`
        (redundant and unique layouts without priorities or regularisation; the DAQP QPs only when it has no
        certified answer)."""
        return self._native

    @property
    def portable_function(self) -> ca.Function:
        """:attr:`function` without the native solver (CasADi and DAQP only, the same answers to 1e-9 of hover):
        what can be generated into C (:mod:`controllers.export_c`, compiled closed loops)."""
        if not self._native:
            return self._functions[False]
        if self._portable is None:
            self._portable = self.build_function(False, native=False)
        return self._portable

    @property
    def embeddable_function(self) -> ca.Function:
        """:attr:`function` for generated C (compiled closed loops): where :attr:`native`, the native solver's call
        is a placeholder that :meth:`codegen_patch` turns into the solver, so that the generated code answers as
        :attr:`function` does, bit for bit; evaluated without the patch, it is :attr:`portable_function`."""
        if not self._native:
            return self._functions[False]
        if self._embeddable is None:
            self._embeddable = self.build_function(False, embedded=True)
        return self._embeddable

    def codegen_patch(self, code: str) -> str:
        """The generated C of :attr:`embeddable_function` (or of code that calls it) with the native solver in
        place of its placeholder (:func:`.native.patch_native`); other code as it is."""
        if not self._native:
            return code
        from .native import patch_native

        ex = self.problem.exact
        return patch_native(code, self.problem.n, ex.k, ex.rank, False)

    def _native_available(self) -> bool:
        """Whether the compiled C allocation of :mod:`.native` applies: the redundant or unique formulation (no
        priorities, eps = 0, 0 < rank <= working rotors) on layouts with ``weakest_direction`` >=
        :data:`PIVOTED_MIN_WEAKEST` (its least squares use the columns of A directly), and a working C compiler."""
        p = self.problem
        if self.formulation not in ("redundant", "unique") or p.exact.rank == 0 \
                or p.weakest_direction < PIVOTED_MIN_WEAKEST:
            return False
        from .native import native_function

        return all(native_function(p.n, p.exact.k, p.exact.rank, slew) is not None
                   for slew in ((False, True) if p.slew_x is not None else (False,)))

    def _native_data(self) -> np.ndarray:
        """The data input of the compiled allocation (the layout of ``native.c``)."""
        from .native import solver_data

        p, ex, n = self.problem, self.problem.exact, self.problem.n
        r = ex.rank
        working = list(ex.working)
        Aw = np.array(ex.sqrt_weights)[:, None] * p.A[list(ex.rows)][:, working]
        M = np.array(ex.U).T @ Aw
        Ut = np.zeros((r, 6))
        Ut[:, list(ex.rows)] = np.array(ex.U).T * np.array(ex.sqrt_weights)[None, :]
        xp = p.x_pref[working]
        Q = np.array(ex.Q)
        wrow = np.zeros(6)
        wrow[list(p.weighted_rows)] = 1.0
        slew_x = np.zeros(n) if p.slew_x is None else p.slew_x
        parts = [p.wrench_scale, [ex.request_limit, p.u_scale], p.x_min, p.x_max, slew_x, p.u_min, p.u_max,
                 np.array(working, dtype=float), np.ravel(Ut, order="F"), xp - Q @ (Q.T @ xp),
                 np.ravel(Q @ ex.T, order="F"), np.ravel(p.A, order="F"), p.weights, np.ravel(p.G, order="F"), p.g0,
                 np.ravel(p.E, order="F"), wrow, solver_data(M, Q, xp, ex.T, p.tolerance)]
        return np.concatenate([np.ravel(np.asarray(a, dtype=float)) for a in parts])

    @property
    def formulation(self) -> str:
        """Which QPs the Function solves: ``"unique"`` (one QP in wrench coordinates), ``"redundant"`` (stage A,
        else the two levels L1/L2 of :mod:`.exact`), ``"regularized"`` (one QP in x, eps > 0) or
        ``"priorities"`` (stage A, else the priority sequence)."""
        p = self.problem
        if p.prioritized:
            return "priorities"
        if p.regularization > 0:
            return "regularized"
        return "unique" if p.exact.unique else "redundant"

    # ------------------------------------------------------------------ building blocks
    def _conic(self, name: str, nx: int, na: int, proximal: bool = False, diagonal: bool = True,
               proximal_options: dict[str, Any] | None = None) -> ca.Function:
        options = {**self._daqp_options, **((proximal_options or PROXIMAL_OPTIONS) if proximal else {})}
        h = ca.Sparsity.diag(nx) if diagonal else ca.Sparsity.dense(nx, nx)
        a = ca.Sparsity.dense(na, nx) if na else ca.Sparsity(0, nx)
        return ca.conic(name, "daqp", {"h": h, "a": a}, {"error_on_fail": False, "daqp": options})

    def _glue(self, f: ca.Function) -> ca.Function:
        return compile_function(f) if self.compiled else f

    def _pre(self, slew: bool) -> ca.Function:
        """(wrench[, previous]) -> (w_s, c, lb_k, ub_k, lbx, ubx, strict, x_S, inside): the conditioned scaled
        request, its wrench coordinates, the bounds of the working rotors and of all rotors (scaled; failed rotors
        [0, 0]), whether the weighted request lies in the range of A (priorities' stage A), the command closest to
        the preferred one that meets the request when the limits are ignored, and whether it is within them."""
        p, ex, n = self.problem, self.problem.exact, self.problem.n
        w = ca.SX.sym("wrench", 6)
        prev = ca.SX.sym("previous", n)
        args = [w, prev] if slew else [w]
        w_s = condition_request_sx(w, p.wrench_scale, ex.request_limit)
        lbx, ubx = ca.DM(p.x_min), ca.DM(p.x_max)
        if slew:
            prev_x = ca.fmin(ca.fmax(prev / p.u_scale, lbx), ubx)
            lbx, ubx = ca.fmax(lbx, prev_x - ca.DM(p.slew_x)), ca.fmin(ubx, prev_x + ca.DM(p.slew_x))
        wt = ca.DM(ex.sqrt_weights) * w_s[list(ex.rows)]
        c = ca.mtimes(ca.DM(ex.U.T), wt) if ex.rank else ca.SX(0, 1)
        if p.prioritized:
            resid = wt - ca.mtimes(ca.DM(ex.U), c) if ex.rank else wt
            strict = ca.mmax(ca.fabs(resid)) <= PRIORITY_RESIDUAL_TOLERANCE * (1 + ca.mmax(ca.fabs(wt)))
        else:
            strict = ca.SX(1)
        k = list(ex.working)
        lbk, ubk = ca.SX(lbx)[k], ca.SX(ubx)[k]
        # the command closest to the preferred one among those meeting the request, ignoring the limits: if it
        # lies within them it is the exact answer of an attainable request, no QP needed (x_S = Cy c if unique):
        # x_S = x_pref + Q (Q'Cy c - Q'x_pref) = (x_pref - Q Q'x_pref) + (Q Q'Cy) c
        xp = p.x_pref[k]
        if ex.rank and not ex.unique:
            Q = np.array(ex.Q)
            x_s = ca.DM(xp - Q @ (Q.T @ xp)) + ca.mtimes(ca.DM(Q @ ex.T), c)
        elif ex.rank:
            x_s = ca.mtimes(ca.DM(ex.Cy), c)
        else:
            x_s = ca.SX(ca.DM(xp))
        inside = ca.logic_and(ca.mmin(x_s - lbk) >= 0, ca.mmin(ubk - x_s) >= 0) if ex.k else ca.SX(1)
        return self._glue(ca.Function("allocation_pre" + ("_slew" if slew else ""), args,
                                      [w_s, c, lbk, ubk, ca.SX(lbx), ca.SX(ubx), strict, x_s, inside]))

    def _post(self, level0: bool) -> ca.Function:
        """(x_k, certificate, violation, w_s, lbx, ubx, wrench) -> out. ``level0``: the certificate also gets
        the natural residual of the (eps -> 0) least-squares box QP at the clipped command (exact KKT test, no
        multipliers); with priorities the branches certify themselves."""
        p, ex, n = self.problem, self.problem.exact, self.problem.n
        xk = ca.SX.sym("x", ex.k)
        cert, viol = ca.SX.sym("certificate"), ca.SX.sym("violation")
        w_s, w = ca.SX.sym("w_s", 6), ca.SX.sym("wrench", 6)
        lbx, ubx = ca.SX.sym("lbx", n), ca.SX.sym("ubx", n)
        x = ca.SX.zeros(n)
        for j, i in enumerate(ex.working):
            x[i] = xk[j]
        xc = ca.fmin(ca.fmax(x, lbx), ubx)
        ax = ca.mtimes(ca.DM(p.A), xc)  # the scaled achieved wrench: certificate, error and achieved from it
        certificate = cert
        if level0:
            # the gradient A'W(A xc - w_s) + eps (xc - x_pref), in 12 n operations instead of n^2 for H xc
            g = ca.mtimes(ca.DM(p.G), w_s) + ca.DM(p.g0)
            gradc = ca.mtimes(ca.DM(p.A.T), ca.DM(p.weights) * (ax - w_s))
            if p.regularization > 0:
                gradc = gradc + p.regularization * xc + ca.DM(p.g0)
            natural = ca.mmax(ca.fabs(xc - ca.fmin(ca.fmax(xc - gradc, lbx), ubx))) / (1 + ca.mmax(ca.fabs(g)))
            certificate = ca.fmax(cert, natural)
        violation = ca.fmax(viol, ca.mmax(ca.vertcat(lbx - x, x - ubx)))
        u = ca.fmin(ca.fmax(xc * p.u_scale, ca.DM(p.u_min)), ca.DM(p.u_max))
        rows = list(p.weighted_rows)
        error = ca.mmax(ca.fabs(ax[rows] - w_s[rows]))
        # the request is echoed so that the allocator's result owns a copy without one more numpy call
        out = ca.vertcat(u, ca.mtimes(ca.DM(p.E), u), certificate, violation, error, w)
        return self._glue(ca.Function("allocation_post" + ("" if level0 else "_prio"),
                                      [xk, cert, viol, w_s, lbx, ubx, w], [out]))

    def _stage_a_check(self) -> ca.Function:
        """(x, lam_x, lam_a, d, lb_k, ub_k) -> (ok, certificate, violation) of stage A: its violation (equality
        rows and bounds) and its KKT residual with DAQP's multipliers (CasADi convention: lam > 0 at an upper
        bound)."""
        ex = self.problem.exact
        k, r = ex.k, ex.rank
        x, lam_x, lam_a = ca.SX.sym("x", k), ca.SX.sym("lam_x", k), ca.SX.sym("lam_a", r)
        d, lb, ub = ca.SX.sym("d", r), ca.SX.sym("lb", k), ca.SX.sym("ub", k)
        xp_np = self.problem.x_pref[list(ex.working)]
        xp = ca.DM(xp_np)
        qx = ca.mtimes(ca.DM(ex.Q.T), x)
        violation = ca.fmax(ca.mmax(ca.fabs(qx - d)), ca.mmax(ca.vertcat(lb - x, x - ub)))
        stat = x - xp + lam_x + ca.mtimes(ca.DM(ex.Q), lam_a)
        comp = ca.fmax(lam_x, 0) * (ub - x) + ca.fmax(-lam_x, 0) * (x - lb)
        certificate = ca.fmax(ca.mmax(ca.fabs(stat)), ca.mmax(ca.fabs(comp))) / (1 + float(np.max(np.abs(xp_np))))
        return self._glue(ca.Function("allocation_stage_a_check", [x, lam_x, lam_a, d, lb, ub],
                                      [violation <= STAGE_A_TOLERANCE, certificate, violation]))

    def _stage_a(self, c: Any, lbk: Any, ubk: Any) -> tuple[Any, Any]:
        """Stage A on MX: (ok, [x_k; certificate; violation])."""
        ex = self.problem.exact
        k, r = ex.k, ex.rank
        xp = self.problem.x_pref[list(ex.working)]
        d = ca.mtimes(ca.DM(ex.T), c)
        sol = self._conic("allocation_stage_a", k, r)(h=ca.DM.eye(k), g=ca.DM(-xp), a=ca.DM(ex.Q.T), lba=d, uba=d,
                                                       lbx=lbk, ubx=ubk)
        ok, cert, viol = self._stage_a_check()(sol["x"], sol["lam_x"], sol["lam_a"], d, lbk, ubk)
        return ok, ca.vertcat(sol["x"], cert, viol)

    def _l1_form(self) -> str:
        """``"pivoted"`` or ``"yz"``: the form of L1 for this layout (:data:`PIVOTED_MIN_WEAKEST`)."""
        return "pivoted" if self.problem.weakest_direction >= PIVOTED_MIN_WEAKEST else "yz"

    def _l2_form(self) -> str:
        """``"zeta"`` (k - r null-space variables, general rows) when the null space is no larger than the rank
        (up to 12 rotors at rank 6), else ``"x"`` (k variables, simple bounds, r equality rows), whose DAQP
        iterations are cheaper: L1 + L2 on saturated requests took 10.7 / 11.5 us (zeta / x) at 12 rotors,
        16.1 / 15.8 at 16, 29.3 / 25.9 at 24 and 43.0 / 32.8 at 32."""
        ex = self.problem.exact
        return "zeta" if ex.k - ex.rank <= ex.rank else "x"

    def _l1_out(self, name: str, nv: int, x_of_v: Any) -> ca.Function:
        """(v, c, lb_k, ub_k) -> (x1 clipped into the box, relative violation, near): L1's command from its QP
        variables (``x_of_v(v, c)``), and whether L1 met the request to the attainment tolerance (its wrench
        coordinates U'A_w x1 within ``tolerance`` of c) or cannot be trusted (relative violation above the
        feasibility tolerance): then stage A is tried, which gives the exact command if the request is
        attainable. DAQP meets L1's rows to ~1e-12 relative to the request's size (1e-7 absolute at the largest
        requests, :data:`.exact.REQUEST_LIMIT_FACTOR`), hence the relative violation."""
        p, ex = self.problem, self.problem.exact
        v, c = ca.SX.sym("v", nv), ca.SX.sym("c", ex.rank)
        lbk, ubk = ca.SX.sym("lb", ex.k), ca.SX.sym("ub", ex.k)
        x1 = x_of_v(v, c)
        viol1 = ca.mmax(ca.vertcat(lbk - x1, x1 - ubk)) / (1 + ca.mmax(ca.fabs(c)))
        M = np.array(ex.U).T @ (np.array(ex.sqrt_weights)[:, None] * p.A[list(ex.rows)][:, list(ex.working)])
        gap = ca.mmax(ca.fabs(ca.mtimes(ca.DM(M), x1) - c))
        near = ca.logic_or(gap <= p.tolerance, viol1 > p.feasibility_tolerance)
        return self._glue(ca.Function(name, [v, c, lbk, ubk], [ca.fmin(ca.fmax(x1, lbk), ubk), viol1, near]))

    def _level1(self, c: Any, lbk: Any, ubk: Any) -> tuple[Any, Any, Any]:
        """L1 of :mod:`.exact` in (y, z) on MX (always feasible): (x1, relative violation, near)."""
        ex = self.problem.exact
        k, r = ex.k, ex.rank
        nz = k - r
        xp = self.problem.x_pref[list(ex.working)]
        N = np.array(ex.N)
        C = np.hstack([ex.Cy, N])
        shift = N @ (N.T @ xp)  # z is measured from the preferred command's: the proximal iteration starts there
        H1 = np.diag(np.r_[np.ones(r), np.zeros(nz)])
        sol1 = self._conic("allocation_l1", k, k, proximal=True, proximal_options=LEVEL1_PROXIMAL_OPTIONS)(
            h=ca.DM(H1), g=ca.vertcat(-c, ca.DM.zeros(nz)), a=ca.DM(C), lba=lbk - ca.DM(shift),
            uba=ubk - ca.DM(shift), lbx=-ca.inf, ubx=ca.inf)
        out = self._l1_out("allocation_l1_out", k, lambda v, _c: ca.mtimes(ca.DM(C), v) + ca.DM(shift))
        return out(sol1["x"], c, lbk, ubk)

    def _level1_pivoted(self, c: Any, lbk: Any, ubk: Any) -> tuple[Any, Any, Any]:
        """L1 in the pivoted form (:attr:`.exact.ExactForm.G`): variables (x_others - x_pref, s), s the wrench
        coordinates' error; simple bounds on the others, r general rows for the pivot rotors:
        (x1, relative violation, near)."""
        ex = self.problem.exact
        k, r = ex.k, ex.rank
        nq = k - r
        xp = self.problem.x_pref[list(ex.working)]
        P, O = list(ex.pivots), list(ex.others)
        G, MPinv = np.array(ex.G), np.array(ex.MPinv)
        off0 = G[:, :nq] @ xp[O]
        cs, lbs, ubs = ca.SX.sym("c", r), ca.SX.sym("lb", k), ca.SX.sym("ub", k)
        off = ca.mtimes(ca.DM(MPinv), cs) + ca.DM(off0)
        inf = ca.inf * ca.DM.ones(r)
        pre = self._glue(ca.Function("allocation_l1_in", [cs, lbs, ubs], [
            lbs[P] - off, ubs[P] - off, ca.vertcat(lbs[O] - ca.DM(xp[O]), -inf),
            ca.vertcat(ubs[O] - ca.DM(xp[O]), inf)]))
        lba, uba, lbx, ubx = pre(c, lbk, ubk)
        H1 = np.diag(np.r_[np.zeros(nq), np.ones(r)])
        sol = self._conic("allocation_l1", k, r, proximal=True, proximal_options=PIVOTED_PROXIMAL_OPTIONS)(
            h=ca.DM(H1), g=ca.DM.zeros(k), a=ca.DM(G), lba=lba, uba=uba, lbx=lbx, ubx=ubx)
        # x1 = S [v_others + x_pref_others; off + G v] with S the permutation back to rotor order
        S = np.zeros((k, k))
        S[O, np.arange(nq)] = 1.0
        S[P, nq + np.arange(r)] = 1.0
        base = np.r_[xp[O], off0]
        stack = np.vstack([np.hstack([np.eye(nq), np.zeros((nq, r))]), G])

        def x_of_v(v: Any, c_: Any) -> Any:
            return ca.mtimes(ca.DM(S), ca.mtimes(ca.DM(stack), v) + ca.DM(base)
                             + ca.vertcat(ca.DM.zeros(nq), ca.mtimes(ca.DM(MPinv), c_)))

        return self._l1_out("allocation_l1_out", k, x_of_v)(sol["x"], c, lbk, ubk)

    def _level2_x(self, x1: Any, viol1: Any, lbk: Any, ubk: Any) -> Any:
        """L2 in x: min 0.5 ||x - x_pref||^2 s.t. Q'x = Q'x1, bounds widened to contain x1 (feasible by
        construction; identity Hessian, simple bounds and r orthonormal equality rows): [x_k; cert; viol]."""
        ex = self.problem.exact
        k, r = ex.k, ex.rank
        xp = self.problem.x_pref[list(ex.working)]
        xs, lbs, ubs = ca.SX.sym("x1", k), ca.SX.sym("lb", k), ca.SX.sym("ub", k)
        pre = self._glue(ca.Function("allocation_l2x_in", [xs, lbs, ubs], [
            ca.mtimes(ca.DM(ex.Q.T), xs), ca.fmin(lbs, xs), ca.fmax(ubs, xs)]))
        d, lo, hi = pre(x1, lbk, ubk)
        sol = self._conic("allocation_l2", k, r)(h=ca.DM.eye(k), g=ca.DM(-xp), a=ca.DM(ex.Q.T), lba=d, uba=d,
                                                  lbx=lo, ubx=hi)
        _, cert, viol = self._stage_a_check()(sol["x"], sol["lam_x"], sol["lam_a"], d, lo, hi)
        return ca.vertcat(sol["x"], cert, ca.fmax(viol1, viol))

    def _level2(self, x1: Any, viol1: Any, lbk: Any, ubk: Any) -> Any:
        """L2 of :mod:`.exact` on MX: among the commands with x1's wrench, the one closest to the preferred
        command (feasible by construction): [x_k; certificate; violation]."""
        ex = self.problem.exact
        k, r = ex.k, ex.rank
        nz = k - r
        xp = self.problem.x_pref[list(ex.working)]
        N = np.array(ex.N)
        xs, lbs, ubs = ca.SX.sym("x1", k), ca.SX.sym("lb", k), ca.SX.sym("ub", k)
        # zeta = 0 (keep x1) stays feasible
        pre = self._glue(ca.Function("allocation_l2_in", [xs, lbs, ubs], [
            ca.mtimes(ca.DM(N.T), xs - ca.DM(xp)), ca.fmin(lbs - xs, 0), ca.fmax(ubs - xs, 0)]))
        g2, lba, uba = pre(x1, lbk, ubk)
        sol2 = self._conic("allocation_l2", nz, k)(h=ca.DM.eye(nz), g=g2, a=ca.DM(N), lba=lba, uba=uba,
                                                    lbx=-ca.inf, ubx=ca.inf)
        zeta, lam, v1 = ca.SX.sym("zeta", nz), ca.SX.sym("lam_a", k), ca.SX.sym("viol1")
        gs, los, his = ca.SX.sym("g2", nz), ca.SX.sym("lba", k), ca.SX.sym("uba", k)
        nzeta = ca.mtimes(ca.DM(N), zeta)
        viol2 = ca.mmax(ca.vertcat(los - nzeta, nzeta - his))
        stat = zeta + gs + ca.mtimes(ca.DM(N.T), lam)
        comp = ca.fmax(lam, 0) * (his - nzeta) + ca.fmax(-lam, 0) * (nzeta - los)
        cert2 = ca.fmax(ca.mmax(ca.fabs(stat)), ca.mmax(ca.fabs(comp))) / (1 + ca.mmax(ca.fabs(gs)))
        post = self._glue(ca.Function("allocation_l2_out", [zeta, lam, xs, gs, los, his, v1],
                                      [ca.vertcat(xs + nzeta, cert2, ca.fmax(v1, viol2))]))
        return post(sol2["x"], sol2["lam_a"], x1, g2, lba, uba, viol1)

    def _sequence(self, w_s: Any, lbx: Any, ubx: Any) -> Any:
        """The priority sequence (:mod:`.problem`) on MX: [x (n); certificate; violation]."""
        p = self.problem
        n = p.n
        certificates, violations = [], []
        x = ca.DM(p.x_pref)
        for j, level in enumerate(p.levels):
            if level.skip:
                continue
            g = ca.mtimes(ca.DM(level.G), w_s) + ca.DM(level.g0)
            gscale = 1 + ca.mmax(ca.fabs(g))
            if level.N is None:  # the box QP in x
                sol = self._conic(f"allocation_level{j}", n, 0, proximal=level.proximal, diagonal=False)(
                    h=ca.DM(level.H), g=g, lbx=lbx, ubx=ubx)
                x = sol["x"]
                violations.append(ca.mmax(ca.vertcat(lbx - x, x - ubx)))
                # the natural residual at the clipped point: an exact KKT test of a box QP, no multipliers
                xc = ca.fmin(ca.fmax(x, lbx), ubx)
                gradc = ca.mtimes(ca.DM(level.H), xc) + g
                certificates.append(ca.mmax(ca.fabs(xc - ca.fmin(ca.fmax(xc - gradc, lbx), ubx))) / gscale)
                continue
            # a later priority level, in the remaining freedom z: x = x_prev + N z
            N, rows = level.N, list(level.bounded)
            r = N.shape[1]
            Nb = ca.DM(N[rows])
            gz = ca.mtimes(ca.DM(N.T), ca.mtimes(ca.DM(level.H), x) + g)
            # z = 0 (keep x_prev) must stay feasible although x_prev may sit 1e-13 outside a bound
            lba, uba = ca.fmin(lbx[rows] - x[rows], 0), ca.fmax(ubx[rows] - x[rows], 0)
            conic = ca.conic(f"allocation_level{j}", "daqp",
                             {"h": ca.Sparsity.dense(r, r), "a": ca.Sparsity.dense(len(rows), r)},
                             {"error_on_fail": False,
                              "daqp": {**self._daqp_options, **(PROXIMAL_OPTIONS if level.proximal else {})}})
            sol = conic(h=ca.DM(level.Hz), g=gz, a=Nb, lba=lba, uba=uba, lbx=-ca.inf, ubx=ca.inf)
            z, lam_a = sol["x"], sol["lam_a"]
            x = x + ca.mtimes(ca.DM(N), z)
            nz = ca.mtimes(Nb, z)
            violations.append(ca.mmax(ca.vertcat(lba - nz, nz - uba)))
            # KKT with DAQP's multipliers (CasADi convention: lam > 0 at an upper bound, < 0 at a lower one)
            stat = ca.mtimes(ca.DM(level.Hz), z) + gz + ca.mtimes(Nb.T, lam_a)
            comp = ca.fmax(lam_a, 0) * (uba - nz) + ca.fmax(-lam_a, 0) * (nz - lba)
            certificates.append(ca.fmax(ca.mmax(ca.fabs(stat)), ca.mmax(ca.fabs(comp))) / gscale)
        return ca.vertcat(x, ca.mmax(ca.vertcat(*certificates)), ca.mmax(ca.vertcat(*violations)))

    def _branches(self, prioritized: bool) -> ca.Function:
        """The choice between the QPs of a redundant layout, as explicit conditional Functions (an ``if_else``
        on expressions would recompute their whole dependency graph inside each branch):
        (c, lb_k, ub_k, w_s, lbx, ubx, x_S, inside, strict) -> [x_k; certificate; violation].

        x_S within the limits: the answer, no QP. Otherwise L1; if L1 met the request (or cannot be trusted),
        stage A, and if that is infeasible L2 (with priorities: the priority sequence instead of L2, and stage A
        only for requests in the range of A); if L1 did not meet it, L2 (or the sequence)."""
        ex, n = self.problem.exact, self.problem.n
        k, r = ex.k, ex.rank
        c, lbk, ubk = ca.MX.sym("c", r), ca.MX.sym("lb", k), ca.MX.sym("ub", k)
        w_s, lbx, ubx = ca.MX.sym("w_s", 6), ca.MX.sym("lbx", n), ca.MX.sym("ubx", n)
        x_s, inside, strict = ca.MX.sym("x_s", k), ca.MX.sym("inside"), ca.MX.sym("strict")
        x1, viol1, att = ca.MX.sym("x1", k), ca.MX.sym("viol1"), ca.MX.sym("att", k + 2)
        common = [c, lbk, ubk, w_s, lbx, ubx, x1, viol1]
        level1 = self._level1_pivoted if self._l1_form() == "pivoted" else self._level1
        level2 = self._level2_x if self._l2_form() == "x" else self._level2
        if prioritized:
            seq = self._sequence(w_s, lbx, ubx)
            otherwise = ca.vertcat(seq[list(ex.working)], seq[n:])
        else:
            otherwise = level2(x1, viol1, lbk, ubk)
        f_otherwise = ca.Function("allocation_otherwise", common, [otherwise])
        # stage A's answer if feasible, else the other way
        keep = ca.Function("allocation_keep", [att, *common], [att])
        other = ca.Function("allocation_other", [att, *common], [f_otherwise(*common)])
        a_or = ca.Function.conditional("allocation_stage_a_or_other", [other, keep], other)
        ok, att_value = self._stage_a(c, lbk, ubk)
        f_near = ca.Function("allocation_near", common, [a_or(ok, att_value, *common)])
        near_or_far = ca.Function.conditional("allocation_near_or_far", [f_otherwise, f_near], f_otherwise)
        # the slow path: L1, then near or far
        x1_value, viol1_value, near = level1(c, lbk, ubk)
        if prioritized:
            near = ca.logic_and(near, strict)
        slow_args = [c, lbk, ubk, w_s, lbx, ubx, x_s, strict]
        slow = ca.Function("allocation_slow", slow_args,
                           [near_or_far(near, c, lbk, ubk, w_s, lbx, ubx, x1_value, viol1_value)])
        fast = ca.Function("allocation_inside", slow_args, [ca.vertcat(x_s, 0, 0)])
        choose = ca.Function.conditional("allocation_inside_or_slow", [slow, fast], slow)
        ok_fast = ca.logic_and(inside, strict) if prioritized else inside
        return ca.Function("allocation_branches", [c, lbk, ubk, w_s, lbx, ubx, x_s, inside, strict],
                           [choose(ok_fast, *slow_args)])

    # ------------------------------------------------------------------ the Function
    def build_function(self, slew: bool, native: bool = True, embedded: bool = False) -> ca.Function:
        """The allocation as one CasADi Function: (wrench[, previous]) -> out (see :attr:`function`); ``native``:
        with the compiled C solver where :attr:`native` (False: CasADi and DAQP only); ``embedded``: that solver
        as the placeholder of :func:`.native.native_placeholder`, for generated code (:attr:`embeddable_function`)."""
        ex, n = self.problem.exact, self.problem.n
        k, r = ex.k, ex.rank
        name = "allocation" + ("_slew" if slew else "")
        names = ["wrench", "previous"][: 1 + int(slew)]
        if slew not in self._graphs:  # the CasADi/DAQP graph, built once (its QPs are most of the build time)
            self._graphs[slew] = self._daqp_graph(slew)
        args, out = self._graphs[slew]
        if not (native and self._native):
            return ca.Function(name, args, [out], names, ["out"])
        # the compiled C allocation (.native) first; this Function's CasADi/DAQP path when it has no certified answer
        from .native import native_function, native_placeholder

        compiled = native_placeholder(n, k, r, slew) if embedded else native_function(n, k, r, slew)
        portable = ca.Function(name + "_daqp", args, [out], names, ["out"])
        nat = ca.MX.sym("native", n + 16)
        take = ca.Function(name + "_native_take", [nat, *args], [nat[:n + 15]])
        other = ca.Function(name + "_native_else", [nat, *args], [portable(*args)])
        either = ca.Function.conditional(name + "_native_or_daqp", [other, take], other)
        nat_value = compiled(*args, ca.DM(self._native_data()))
        return ca.Function(name, args, [either(nat_value[n + 15], nat_value, *args)], names, ["out"])

    def _daqp_graph(self, slew: bool) -> tuple[list[ca.MX], ca.MX]:
        """(inputs, out) of the allocation by CasADi and DAQP alone (:meth:`build_function` without the native
        solver)."""
        p, ex, n = self.problem, self.problem.exact, self.problem.n
        k, r = ex.k, ex.rank
        args = [ca.MX.sym("wrench", 6)] + ([ca.MX.sym("previous", n)] if slew else [])
        w_s, c, lbk, ubk, lbx, ubx, strict, x_s, inside = self._pre(slew)(*args)
        form = self.formulation
        level0 = form != "priorities"
        if k == 0:  # every rotor failed: nothing to allocate
            res = ca.MX.zeros(2)
            xk = ca.MX(0, 1)
        elif form == "regularized":  # eps > 0: the weighted sum as written, one box QP in x
            level = p.levels[0]
            g = ca.mtimes(ca.DM(level.G), w_s) + ca.DM(level.g0)
            sol = self._conic("allocation_qp", n, 0, diagonal=False)(h=ca.DM(level.H), g=g, lbx=lbx, ubx=ubx)
            xk, res = sol["x"][list(ex.working)], ca.MX.zeros(2)
        elif r == 0:  # no weighted authority at all: every command is optimal, the preferred one (clipped) is picked
            xk = ca.fmin(ca.fmax(ca.DM(p.x_pref[list(ex.working)]), lbk), ubk)
            res = ca.MX.zeros(2)
        elif form == "unique":  # x_S = Cy c if within the limits, else the QP in wrench coordinates
            cs, lbs, ubs, xss = ca.MX.sym("c", r), ca.MX.sym("lb", k), ca.MX.sym("ub", k), ca.MX.sym("x_s", k)
            sol = self._conic("allocation_y", r, k)(h=ca.DM.eye(r), g=-cs, a=ca.DM(ex.Cy), lba=lbs, uba=ubs,
                                                     lbx=-ca.inf, ubx=ca.inf)
            xq = ca.mtimes(ca.DM(ex.Cy), sol["x"])
            qp = ca.Function("allocation_unique_qp", [cs, lbs, ubs, xss], [xq])
            closed = ca.Function("allocation_unique_inside", [cs, lbs, ubs, xss], [xss])
            choose = ca.Function.conditional("allocation_unique", [qp, closed], qp)
            xk, res = choose(inside, c, lbk, ubk, x_s), ca.MX.zeros(2)
        elif form == "redundant" or not ex.unique:
            branch = self._branches(form == "priorities")(c, lbk, ubk, w_s, lbx, ubx, x_s, inside, strict)
            xk, res = branch[:k], branch[k:]
        else:  # priorities on a unique layout: an exactly attainable request is x_S; otherwise the sequence
            ok = ca.logic_and(inside, strict)
            seq = self._sequence(w_s, lbx, ubx)
            branch = ca.if_else(ok, ca.vertcat(x_s, 0, 0), ca.vertcat(seq[list(ex.working)], seq[n:]), True)
            xk, res = branch[:k], branch[k:]
        out = self._post(level0)(xk, res[0], res[1], w_s, lbx, ubx, args[0])
        return args, out

    def solve(self, wrench: np.ndarray, previous: np.ndarray | None) -> BackendSolution:
        """One buffered call (the allocator inlines the same steps on its hot path)."""
        slew = previous is not None and self.problem.slew_x is not None
        self.wrench_in[:] = wrench
        if slew:
            self.previous_in[:] = previous
        self.triggers[slew]()
        out = self.out
        n = self.problem.n
        return BackendSolution(out[:n].copy(), out[n:n + 6].copy(), float(out[n + 6]), float(out[n + 7]),
                               float(out[n + 8]), -1, True, "")

    BATCH_CHUNK = 512
    """Wrenches per call of the mapped Function in :meth:`solve_many`."""

    def solve_many(self, wrenches: np.ndarray) -> np.ndarray:
        """(N, 6) wrenches -> (N, n + 15) rows of ``out`` (no slew limits): chunks through
        ``Function.map`` (one buffered call per chunk), the remainder one call per row."""
        width = self.out.size
        result = np.empty((wrenches.shape[0], width))
        chunk = self.BATCH_CHUNK
        full = (wrenches.shape[0] // chunk) * chunk
        if full:
            if self._batch is None:
                mapped = self._functions[False].map(chunk, "serial")
                w_in, out = np.zeros((chunk, 6)), np.zeros((chunk, width))  # column-major (6, chunk) == C (chunk, 6)
                buf, trigger = mapped.buffer()
                buf.set_arg(0, memoryview(w_in.reshape(-1)))
                buf.set_res(0, memoryview(out.reshape(-1)))
                self._batch = (mapped, buf, trigger, w_in, out)  # the Function must outlive its buffer
            _, _, trigger, w_in, out = self._batch
            for start in range(0, full, chunk):
                w_in[:] = wrenches[start:start + chunk]
                trigger()
                result[start:start + chunk] = out
        trigger, w_one, out_one = self.triggers[False], self.wrench_in, self.out
        for i in range(full, wrenches.shape[0]):
            w_one[:] = wrenches[i]
            trigger()
            result[i] = out_one
        return result


# ====================================================================== qpsolvers backends
class QpsolversBackend:
    """Any solver of ``qpsolvers.available_solvers``; priority levels solved one after the other."""

    def __init__(self, problem: AllocationProblem, solver: str, options: dict[str, Any] | None = None) -> None:
        self.problem = problem
        self.name = solver
        self.options = {**EXACT_OPTIONS.get(solver, {}), **(options or {})}

    def _call(self, problem: qpsolvers.Problem, proximal: bool = False) -> tuple[np.ndarray | None, int, str]:
        quiet = _c_stdout_silenced() if self.name in C_STDOUT_SILENCED else contextlib.nullcontext()
        options = dict(self.options)
        if proximal and self.name == "daqp":
            options = {**QPSOLVERS_DAQP_PROXIMAL_OPTIONS, **options}
        if proximal and self.name in NEEDS_DEFINITE_HESSIAN:
            problem.P = problem.P + NEEDS_DEFINITE_HESSIAN[self.name] * np.eye(problem.P.shape[0])
        try:
            with warnings.catch_warnings(), quiet:
                warnings.simplefilter("ignore")
                sol = qpsolvers.solve_problem(problem, solver=self.name, **options)
        except Exception as exc:  # any solver failure becomes a status, never a crash
            return None, -1, f"{self.name} raised {type(exc).__name__}: {exc}"
        if not sol.found or sol.x is None or not np.all(np.isfinite(sol.x)):
            return None, _iterations(sol), f"{self.name} reported no solution"
        return np.asarray(sol.x, dtype=float), _iterations(sol), ""

    def solve_box_qp(self, H: np.ndarray, g: np.ndarray, lb: np.ndarray, ub: np.ndarray, proximal: bool = False
                     ) -> tuple[np.ndarray | None, int, str]:
        """min 0.5 x'Hx + g'x s.t. lb <= x <= ub -> (x or None, iterations, message).

        Variables with lb == ub (failed rotors) are eliminated first: some solvers treat a zero-width box
        badly."""
        x = np.array(lb, dtype=float)
        free = ub - lb > 1e-15
        if not free.any():
            return x, 0, ""
        F, X = np.flatnonzero(free), np.flatnonzero(~free)
        q = g[F] + H[np.ix_(F, X)] @ x[X]
        xf, iterations, message = self._call(qpsolvers.Problem(P=np.array(H[np.ix_(F, F)]), q=q, lb=lb[F], ub=ub[F]),
                                             proximal)
        if xf is None:
            return None, iterations, message
        x[F] = xf
        return x, iterations, message

    def solve(self, wrench: np.ndarray, previous: np.ndarray | None) -> BackendSolution:
        """Every level through qpsolvers, then the clipped command and its checks."""
        p = self.problem
        w_s = p.scaled_request(wrench)
        lb, ub = p.bounds(previous)
        total_iterations, violation, certificate = 0, 0.0, 0.0
        x = p.x_pref
        for level in p.levels:
            if level.skip:
                continue
            g = level.G @ w_s + level.g0
            if level.N is None:
                x_level, iterations, message = self.solve_box_qp(level.H, g, lb, ub, level.proximal)
                if x_level is not None:
                    certificate = p.natural_residual(np.clip(x_level, lb, ub), w_s, lb, ub, level)
            else:  # x = x_prev + N z, lb - x_prev <= N z <= ub - x_prev on the bounded rows
                rows = list(level.bounded)
                Nb = level.N[rows]
                G = np.vstack([Nb, -Nb])
                # z = 0 (keep x_prev) must stay feasible although x_prev may sit 1e-13 outside a bound
                h = np.maximum(np.concatenate([ub[rows] - x[rows], x[rows] - lb[rows]]), 1e-12)
                qp = qpsolvers.Problem(P=np.array(level.Hz), q=level.N.T @ (level.H @ x + g), G=G, h=h)
                z, iterations, message = self._call(qp, level.proximal)
                x_level = None if z is None else x + level.N @ z
            total_iterations = -1 if iterations < 0 or total_iterations < 0 else total_iterations + iterations
            if x_level is None:
                u = np.clip(p.x_pref * p.u_scale, p.u_min, p.u_max)
                return BackendSolution(u, p.E @ u, float("nan"), float("nan"), float("nan"), total_iterations,
                                       False, message or f"{self.name} returned non-finite values")
            x = x_level
            violation = max(violation, float(np.max(np.concatenate([lb - x, x - ub]))))
        xc = np.clip(x, lb, ub)
        # later levels: not every solver returns multipliers, so only feasibility and the success flag count
        u = np.clip(xc * p.u_scale, p.u_min, p.u_max)
        return BackendSolution(u, p.E @ u, certificate, violation, p.attainment_error(xc, w_s), total_iterations,
                               True, "")


def _iterations(sol: Any) -> int:
    extras = getattr(sol, "extras", None) or {}
    info = extras.get("info")
    for value in (getattr(info, "iter", None), extras.get("iterations"), extras.get("iter")):
        if value is not None:
            try:
                return int(np.ravel(value)[0])
            except (TypeError, ValueError):
                continue
    return -1
