"""The real-time iteration's QP over its input bounds by Riccati recursions: an active-set method (issue 12).

The RTI's QP (variables dx_1..dx_N, du_0..du_{N-1}; dx_0 = 0: the measured state)::

    min  sum_k 0.5 du_k' R du_k + r_k' du_k  +  sum_{k=1}^{N-1} 0.5 dx_k' Q dx_k + q_k' dx_k
         + 0.5 dx_N' P dx_N + q_N' dx_N
    s.t. dx_{k+1} = A_k dx_k + B_k du_k + c_k,   lo_k <= du_k <= hi_k

with Q, R diagonal and P the terminal weight (:class:`controllers.mpc.ocp.TrackingOCP`). For a set of inputs held
at their bounds the rest is an equality-constrained LQ problem, solved exactly by one backward Riccati pass, a
forward pass and the adjoint recursion for the multipliers, O(N (nx^3 + nx^2 nu)): with R diagonal a fixed input
simply drops out of its stage. Over the sets, a primal-dual active-set method (Hintermueller, Ito and Kunisch
2003, a semismooth Newton method for box constraints): a fixed input stays fixed while its multiplier has the
sign of its bound, a free input is fixed at a bound it violates; a set that the update leaves unchanged is the
QP's KKT point. The compiled step (:mod:`controllers.mpc.step`) starts it from the warm start's active set (the
previous plan's inputs at a bound): in tracking no bound is active and it is one recursion; where rotor limits
become active or inactive it takes a few. Its answer passes the step's KKT certificate (the one HPIPM's answers
pass) or the step hands the QP to HPIPM (after the interior-point phase below), and then polishes HPIPM's answer
with it, started from the bounds HPIPM
found. The answer is the QP's minimiser to rounding: an active-set answer, exact at the bounds, where HPIPM's
interior point stays near them.

Limits: only the stages' input boxes (with a tilt bound or a rate limit between stages the step runs it with no
active-set change: the QP without inequalities, kept when it meets them). At most ``iterations`` changes of the
set. The primal-dual update is not monotone, and on QPs with most bounds active and a badly conditioned
condensed Hessian (the motor-lag OCP on the active-bounds stress case) it does not settle; in the compiled step a
Mehrotra interior-point method on the input boxes then runs, each Newton system one Riccati solve with the
barrier's diagonal added to R (``riccati.c``), and its answer seeds the active-set method again, which returns
the exact minimiser; only when that fails too does the step run HPIPM. The CasADi form has no interior-point
phase (the uncompiled step hands those QPs to HPIPM, polished by the active-set method to the same
minimiser).

The method is ``riccati.c``, compiled into the step's library: CasADi generates the step with a placeholder
Function (:func:`lq_function`; the same method in CasADi, unrolled, is what runs when the step is not compiled
and what the tests hold the C code to) and :func:`patch_lq` replaces the placeholder's generated body by the C
code with this OCP's stage weights as exact constants (the terminal weight is an argument).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from mrctrl.codegen import replace_generated_body

UPDATE_TOLERANCE = 1e-12
"""The active-set update's tolerance (``MRCTRL_LQ_TOL`` in ``riccati.c``) on a multiplier's sign and on a bound's
violation, in the QP's units: a degenerate bound (active, multiplier zero) otherwise flips between fixed and free
on rounding errors and the method cycles. Below the certificate's tolerances, which judge the answer."""
LQ_FUNCTION_NAME = "mrctrl_lq_solve"
"""The name of the placeholder Function in the step (and in the comment CasADi writes before its C body)."""

_SOURCE = Path(__file__).with_name("riccati.c")


def lq_function(N: int, Q: np.ndarray, R: np.ndarray, iterations: int = 0,
                placeholder: bool = False) -> ca.Function:
    """``mrctrl_lq_solve``: (A (nx, nx N), B (nx, nw N), c (nx, N), q (nx, N), r (nw, N), lo (nw, N), hi (nw, N),
    seed (nw, N), limit, P (nx, nx)) -> (dX (nx, N), dU (nw, N), lam (nx, N), lam_u (nw, N), info (3)) as in
    ``riccati.c`` (P, the terminal weight, an argument: the compiled step's configuration carries it),
    written in CasADi (SX stage Functions called N times per solve, the ``iterations`` + 1 solves of the
    active-set method unrolled): the step's uncompiled form and the reference the tests hold the C code to.
    ``limit`` (at most ``iterations``) is the number of active-set changes this call allows; ``info`` = [ok,
    active-set changes, interior-point iterations (always 0 here: only the C code has that phase)]; ok is 1
    when the answer is finite and (with ``limit`` > 0) the active set stood (the C code also requires every
    pivot of the input Hessians to be positive).

    With ``placeholder`` the body is zeros and ok = 0 (the step then runs HPIPM): the form compiled and patched
    by :func:`patch_lq` (generating the recursion's CasADi code only to replace it would cost compile time), so
    that code the patch does not fit stays correct."""
    Q, R = np.asarray(Q, float), np.asarray(R, float)
    nx, nw = Q.size, R.size
    ins = [ca.MX.sym("A", nx, nx * N), ca.MX.sym("B", nx, nw * N), ca.MX.sym("c", nx, N), ca.MX.sym("q", nx, N),
           ca.MX.sym("r", nw, N), ca.MX.sym("lo", nw, N), ca.MX.sym("hi", nw, N), ca.MX.sym("seed", nw, N),
           ca.MX.sym("limit"), ca.MX.sym("P", nx, nx)]
    names = (["A", "B", "c", "q", "r", "lo", "hi", "seed", "limit", "P"], ["dX", "dU", "lam", "lam_u", "info"])
    if placeholder:
        # ok = 0 (NaN for a NaN A: not > 0.5 either), an expression of A: CasADi folds a call whose outputs depend
        # on no non-constant argument (e.g. a zero seed), and the C body would then never be called
        ok = ca.fmin(ca.fabs(ins[0][0, 0]), 0)
        return ca.Function(LQ_FUNCTION_NAME, ins, [ca.MX.zeros(nx, N), ca.MX.zeros(nw, N), ca.MX.zeros(nx, N),
                                                   ca.MX.zeros(nw, N), ca.vertcat(ok, 0, 0)], *names,
                           {"never_inline": True})
    # one backward stage with the inputs where `fixed` is 1 held at `value` (R diagonal: they drop out)
    Ps, ps = ca.SX.sym("P", nx, nx), ca.SX.sym("p", nx)
    As, Bs, cs, qs, rs = ca.SX.sym("A", nx, nx), ca.SX.sym("B", nx, nw), ca.SX.sym("c", nx), ca.SX.sym("q", nx), \
        ca.SX.sym("r", nw)
    fixed, value = ca.SX.sym("fixed", nw), ca.SX.sym("value", nw)
    Pc = ca.mtimes(Ps, cs) + ps
    Huu = ca.DM(np.diag(R)) + ca.mtimes([Bs.T, Ps, Bs])
    Hux = ca.mtimes([Bs.T, Ps, As])
    hu = rs + ca.mtimes(Bs.T, Pc)
    fv = fixed * value
    free = 1 - fixed
    D = ca.diag(free)
    hx_fixed = ca.mtimes(Hux.T, fv)
    hu_m = free * (hu + ca.mtimes(Huu, fv)) - fv
    Huu_m = ca.mtimes([D, Huu, D]) + ca.diag(fixed)
    Hux_m = ca.mtimes(D, Hux)
    gains = -ca.solve(Huu_m, ca.horzcat(Hux_m, hu_m))
    K, kff = gains[:, :nx], gains[:, nx]
    P_prev = ca.DM(np.diag(Q)) + ca.mtimes([As.T, Ps, As]) + ca.mtimes(Hux_m.T, K)
    p_prev = qs + ca.mtimes(As.T, Pc) + hx_fixed + ca.mtimes(Hux_m.T, kff)
    backward = ca.Function("mrctrl_lq_backward", [Ps, ps, As, Bs, cs, qs, rs, fixed, value],
                           [0.5 * (P_prev + P_prev.T), p_prev, K, kff])
    xs, Ks, ks = ca.SX.sym("x", nx), ca.SX.sym("K", nw, nx), ca.SX.sym("k", nw)
    u = ca.mtimes(Ks, xs) + ks
    forward = ca.Function("mrctrl_lq_forward", [xs, As, Bs, cs, Ks, ks], [ca.mtimes(As, xs) + ca.mtimes(Bs, u) + cs, u])

    A, B, c, q, r, lo, hi, seed, limit, P = ins
    limit = ca.fmin(ca.fmax(ca.floor(limit), 0), iterations)
    Ak = [A[:, k * nx:(k + 1) * nx] for k in range(N)]
    Bk = [B[:, k * nw:(k + 1) * nw] for k in range(N)]

    def solve(fix: ca.MX) -> tuple[ca.MX, ca.MX, ca.MX, ca.MX]:
        at_hi, at_lo = fix > 0.5, fix < -0.5
        fixed_m = at_hi + at_lo
        value_m = at_hi * hi + at_lo * lo
        Pm, pm = P, q[:, N - 1]
        gain: list[Any] = [None] * N
        for k in range(N - 1, -1, -1):
            qk = q[:, k - 1] if k > 0 else ca.MX.zeros(nx)
            Pm, pm, Kk, kk = backward(Pm, pm, Ak[k], Bk[k], c[:, k], qk, r[:, k], fixed_m[:, k], value_m[:, k])
            gain[k] = (Kk, kk)
        x = ca.MX.zeros(nx)
        dX, dU = [], []
        for k in range(N):
            x, uk = forward(x, Ak[k], Bk[k], c[:, k], *gain[k])
            dX.append(x)
            dU.append(ca.if_else(fixed_m[:, k], value_m[:, k], uk))
        lam: list[Any] = [None] * N
        lam[N - 1] = ca.mtimes(P, dX[N - 1]) + q[:, N - 1]
        for k in range(N - 1, 0, -1):
            lam[k - 1] = q[:, k - 1] + ca.DM(Q) * dX[k - 1] + ca.mtimes(Ak[k].T, lam[k])
        lam_u = [fixed_m[:, k] * -(ca.DM(R) * dU[k] + r[:, k] + ca.mtimes(Bk[k].T, lam[k])) for k in range(N)]
        return ca.horzcat(*dX), ca.horzcat(*dU), ca.horzcat(*lam), ca.horzcat(*lam_u)

    fix = ca.if_else(seed > 0.5, 1, ca.if_else(seed < -0.5, -1, 0))
    stood = ca.MX(0)
    changes = ca.MX(0)
    for it in range(int(iterations) + 1):
        dXm, dUm, lamm, lam_um = solve(fix)
        if iterations == 0:
            break
        allowed = it < limit  # a change after the limit: not ok
        new = ca.if_else(fix > 0.5, lam_um >= -UPDATE_TOLERANCE, ca.if_else(
            fix < -0.5, -(lam_um <= UPDATE_TOLERANCE), (dUm > hi + UPDATE_TOLERANCE) - (dUm < lo - UPDATE_TOLERANCE)))
        same = ca.sum1(ca.sum2(ca.fabs(new - fix))) == 0
        first = ca.logic_and(same, ca.logic_not(stood))
        changes = changes + ca.logic_and(ca.logic_and(ca.logic_not(same), ca.logic_not(stood)), it <= limit)
        stood = ca.logic_or(stood, first)
        fix = ca.if_else(ca.logic_or(stood, ca.logic_not(allowed)), fix, new)
    finite = ca.fabs(ca.sum1(ca.vec(dXm)) + ca.sum1(ca.vec(dUm)) + ca.sum1(ca.vec(lamm)) + ca.sum1(ca.vec(lam_um))) \
        < ca.inf
    ok = finite if iterations == 0 else ca.if_else(limit > 0, ca.logic_and(finite, stood), finite)
    return ca.Function(LQ_FUNCTION_NAME, ins, [dXm, dUm, lamm, lam_um, ca.vertcat(ok, changes, 0)], *names,
                       {"never_inline": True})


def _c_array(name: str, values: np.ndarray) -> str:
    body = ", ".join(float(v).hex() for v in np.ravel(values, order="F"))  # exact: hexadecimal floating constants
    return f"static const double {name}[{np.size(values)}] = {{{body}}};\n"


def _column_masks(name: str, pattern: np.ndarray | None, shape: tuple[int, int]) -> str:
    """``#define name {m_0, ..., m_{n-1}}``: bit l of m_j set where entry (l, j) of a stage matrix can be nonzero
    (``pattern``; None or more than 64 rows: every entry, no define)."""
    if pattern is None or shape[0] > 64:
        return ""
    pattern = np.asarray(pattern, dtype=bool)
    if pattern.shape != shape:
        raise ValueError(f"{name}: a pattern of shape {shape} is needed, got {pattern.shape}")
    masks = [sum(1 << int(i) for i in np.flatnonzero(pattern[:, j])) for j in range(shape[1])]
    return f"#define {name} {{{', '.join(f'{m:#x}ull' for m in masks)}}}\n"


def lq_source(N: int, Q: np.ndarray, R: np.ndarray, iterations: int = 0,
              thread_local: bool = True, interior_point: int = 0, a_pattern: np.ndarray | None = None,
              b_pattern: np.ndarray | None = None) -> str:
    """The C of ``riccati.c`` for this OCP: the sizes, the active-set changes allowed, the interior-point
    iterations after they ran out (``interior_point``; 0: none, the call is then not ok), the stage weights as
    exact constants (the terminal weight is an argument) and the recursion. With ``thread_local`` False its
    storage is plain static (the C export: one instance, no TLS). ``a_pattern`` (nx, nx) and ``b_pattern``
    (nx, nw), booleans: where the stage Jacobians A_k and B_k can be nonzero
    (:attr:`TrackingOCP.jacobian_pattern`); the recursions skip the other entries, which must be exact zeros
    (None: every entry is used)."""
    Q, R = np.asarray(Q, float), np.asarray(R, float)
    head = (f"#define MRCTRL_LQ_N {int(N)}\n#define MRCTRL_LQ_NX {Q.size}\n#define MRCTRL_LQ_NW {R.size}\n"
            f"#define MRCTRL_LQ_ITERATIONS {int(iterations)}\n#define MRCTRL_LQ_IPM {int(interior_point)}\n"
            + ("" if thread_local else "#define MRCTRL_LQ_STORAGE static\n")
            + _column_masks("MRCTRL_LQ_A_COLUMNS", a_pattern, (Q.size, Q.size))
            + _column_masks("MRCTRL_LQ_B_COLUMNS", b_pattern, (Q.size, R.size))
            + _c_array("mrctrl_lq_q", Q) + _c_array("mrctrl_lq_r", R))
    return head + _SOURCE.read_text()


def patch_lq(source: str, c_code: str) -> str:
    """Replace the generated body of the placeholder :data:`LQ_FUNCTION_NAME` by a call of the Riccati recursion
    ``c_code`` (:func:`lq_source`), inserted before it. Leaves code that does not mention the placeholder as it
    is; refuses code of another form (RuntimeError)."""
    body = "\n  (void) iw; (void) w; (void) mem;\n  return mrctrl_lq_riccati(arg, res);"
    return replace_generated_body(source, LQ_FUNCTION_NAME, body, c_code, "patch_lq")
