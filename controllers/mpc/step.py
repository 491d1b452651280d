"""The ``"fast"`` backend: the whole real-time iteration as one compiled CasADi Function, its QP solved on the
OCP structure by Riccati recursions (an active-set method over the rotor limits; HPIPM, a Riccati
interior-point method, when that answer is not certified), so that the cost grows linearly with N.

One call per control step (``Function.buffer()``, the Function kept alive next to its buffer) does:

1. **measurement**: the 13-state quaternion measurement converted to the 12 Euler states
   (:func:`mrctrl.conventions.quaternion_state_to_euler_state`, the same formula as an expression), or a
   12-state one taken as it is; the yaw unwrapped to the reference's branch;
2. **reference** on the horizon ``t + k dt``, k = 0..N: the built-in references' own formulas as CasADi
   expressions (:func:`mrctrl.references.symbolic_reference_states`); for any other reference object the
   NMPC samples it in Python (:func:`mrctrl.references.reference_states`) and passes the samples in;
3. **targets**: :class:`controllers.targets.TargetGenerator` on those samples (the same source as the
   numeric targets, written once for numpy and CasADi, :mod:`mrctrl.arrays`);
4. **warm start**: the previous plan shifted to ``t`` (states interpolated linearly between the nodes, inputs
   held; one gather with indices computed from the whole-interval shift), first node replaced by the
   measurement; from rest (states at the measurement, velocities zero, inputs at the targets) when no plan
   covers t;
5. **linearisation** of the N shooting intervals (the model's RK4 step and its Jacobians in reverse mode,
   mapped);
6. **QP data** in the steps ``(du_0, dx_1, du_1, ..., du_{N-1}, dx_N)`` (dx_0 = 0: the measured state is
   not a variable): the Gauss-Newton (= exact, the cost is quadratic) Hessian blocks R, Q, P; the gradient
   at the warm start; the linearised shooting constraints ``dx_{k+1} = A_k dx_k + B_k du_k + gap_k`` as
   HPIPM stage blocks, over the entries of A_k and B_k that can be nonzero (``TrackingOCP.jacobian_pattern``;
   the rest are exact zeros, about half of A_k with motor states); input bounds (with the rate limit to the
   previous command) and the tilt bound as simple bounds; a rate limit between stages by carrying
   ``du_{k-1}`` as extra states (the usual structure-preserving form) with
   ``|du_k - du_{k-1} + U_k - U_{k-1}| <= rate dt`` as stage constraints. A failed rotor stays a variable,
   its column of B_k zeroed, its warm start (and motor state) at zero and its box [-1, 1]: it is decoupled
   from the rest, and its step is zero. Every vector is one gather from a few pooled MX matrices, so the
   generated C has loops whose size does not depend on N;
7. **QP solve**, first by the **Riccati active-set solver** of :mod:`controllers.mpc.riccati` (``riccati.c``
   compiled into the step): the QP over the stages' input bounds by Riccati recursions with a set of inputs
   fixed at their bounds, a primal-dual active-set method started from the warm start's active set (the
   inputs of the previous plan at a bound); in tracking no bound is active and it is one recursion, O(N). When
   its changes run out (:data:`ACTIVE_SET_ITERATIONS`; it does not converge on QPs where most bounds are active
   and the condensed Hessian is badly conditioned) the same C code runs Mehrotra's interior-point method on the
   input boxes, each Newton system one Riccati solve with the barrier's diagonal added to R
   (:data:`INTERIOR_POINT_ITERATIONS`), and polishes its answer by the active-set method. Its
   answer, with the multipliers of the shooting constraints and of the fixed bounds, passes the same **KKT
   certificate** as HPIPM's (primal residual; stationarity and complementarity) or is not used. With a tilt
   bound or a rate limit between stages it tries the QP without inequalities only. When that answer is not
   certified: CasADi's ``hpipm`` conic (OCP structure N, nx, nu, ng) in its "robust" mode (:data:`HPIPM_RETRY`)
   when the active-set solver and its interior-point phase gave up (the QP is a hard one), else (a tilt bound
   or a rate limit between stages) first in its "speed" mode from mu0 = 1e-3 (:data:`HPIPM_FIRST`), its
   certificate and, only when that fails, in "robust" mode (CasADi switches, so a branch not taken costs nothing);
   HPIPM's answer **polished** by the active-set solver from the bounds it found (an interior point ends near, not
   at, a weakly active bound: up to 5e-4 of omega_max^2 off on the active-bounds stress case), kept when certified;
   the status comes from the certificate (:mod:`controllers.mpc.results`), since HPIPM's return code is not an
   output of a compiled Function;
8. the full step: the new plan ``X + dX``, ``U + dU`` and its cost.

The QP is the dense RTI's (:mod:`controllers.mpc.rti`, solver ``"rti-dense"``) without condensing, and both
QPs are strictly convex: the iterate is the same up to the solvers' tolerances (the tests hold the applied
inputs to 1e-8 of omega_max^2 over closed-loop runs, typically 1e-12, also with rotor limits active on most
steps).

Compiled once per (airframe, configuration, reference) into one shared library with ``riccati.c`` and HPIPM and
BLASFEO (the CasADi wheel's) linked in, cached by :mod:`mrctrl.codegen`; :func:`controllers.mpc.riccati.patch_lq`
puts the C active-set solver in place of its CasADi placeholder; :func:`patch_hpipm_codegen` works around two
defects of CasADi 3.8's generated HPIPM call, and three more patches of that call make its cost per stage
smaller (:meth:`StructuredRTI.codegen_patch`): no boxes on free states (:func:`patch_hpipm_free_states`),
HPIPM's blocks kept between QPs (:func:`patch_hpipm_persistent`) and the stage blocks projected over their own
columns (:func:`patch_hpipm_projections`); the answers are the same to rounding (bit for bit for the last
two). :func:`patch_inline_helpers` makes CasADi's runtime helpers cheap to call (``fmax`` inline, the helpers
hidden in the library: bit for bit the same). The reference's parameters are constants of the Function:
changing the NMPC's reference builds (or loads from the cache) another one.

**Configuration.** What a rotor loss changes is an input of the step, not a constant
(:class:`StepConfiguration`): which rotors work, the input bounds, the terminal weight P and the targets'
allocation, trim attitude, force axis and verdict (:meth:`controllers.targets.TargetGenerator.parameter_vector`).
One compiled step therefore serves the healthy vehicle and every set of its failed rotors: the NMPC of a damaged
airframe (:meth:`controllers.mpc.nmpc.NMPC.for_failed_rotors`) shares the healthy one's compiled Function and
passes its own configuration, so that switching at a failure is a new vector, not a build. Without a C compiler the same
Function runs in CasADi's virtual machine, the active-set solver in CasADi and the hpipm plugin (slower, the same
results).
"""

from __future__ import annotations

import math
import os
import re
import time
import warnings
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from mrctrl.codegen import DEFAULT_FLAGS, CodegenWarning, compile_function
from mrctrl.conventions import N_EULER_STATES, N_QUATERNION_STATES, quaternion_state_to_euler_state
from mrctrl.private_hpipm import hpipm_link_flags, use_private_hpipm_plugin
from mrctrl.references import has_symbolic_form, symbolic_reference_states

from ..targets import TargetGenerator
from .ocp import TrackingOCP
from .results import MPCStatus
from .riccati import lq_function, lq_source, patch_lq

HPIPM_TOLERANCE: tuple[float, float] = (1e-10, 1e-11)
"""HPIPM's stopping tolerance on the stationarity, equality, inequality and complementarity residuals: without
/ with constraints that couple the stages or bound the states (a rate limit, carried as extra states, or a
tilt bound), whose QPs are worse conditioned (the step then needs the tighter one to stay within 1e-8 of
the exact minimiser)."""
HPIPM_FIRST: tuple[str, float, int] = ("speed", 1e-3, 10)
"""HPIPM's mode, initial barrier parameter and iteration limit of the first attempt: the RTI's QP is posed in
steps from a warm start, its solution is small and mostly interior, and starting near the end of the central
path takes 2 iterations per QP in tracking (3-4 at HPIPM's default mu0 = 10), with the same answers to 1e-12."""
HPIPM_RETRY: tuple[str, float, int] = ("robust", 100.0, 50)
"""Mode, mu0 and iteration limit of the second attempt, run (inside the same compiled call, a CasADi
switch) only when the first answer is not certified: the "speed" mode can stop at its minimum step length,
or take long, when many constraints are active (a tilt bound, a rate limit, saturated rotors); "robust"
converges there. After the active-set solver gave up it is the only HPIPM attempt."""
QP_PATHS: tuple[str, ...] = ("active-set", "hpipm+polish", "hpipm")
"""How the step solves its QP (:class:`StructuredRTI`'s ``qp_path``): ``"active-set"`` (the default) the Riccati
active-set solver first (its interior-point phase when the changes run out), HPIPM (then polished by that solver)
only when its answer is not certified;
``"hpipm+polish"`` HPIPM first, polished; ``"hpipm"`` HPIPM alone (the step before the active-set solver). The
last two are for comparisons (bench/bench_mpc.py) and tests."""
_HPIPM_INF = 1e4  # bound magnitude standing for "unbounded" inside HPIPM (steps are O(1) in these units)
ACTIVE_SET_ITERATIONS = 6
"""Active-set changes the Riccati QP solver may make (:mod:`controllers.mpc.riccati`) before its interior-point
phase takes over: from the warm start's active set it takes 0 in tracking and 1-3 where rotor limits become
active or inactive. Each change is one Riccati recursion (~0.04 ms at N = 20, 0.3 ms at N = 80 with motor
states). On the benchmarks' stress case with motor states (N = 80, nearly every input of the plan at a bound) the
active-set method does not converge on about a third of the QPs however many changes it gets; 10 changes (the
limit before the interior-point phase, when HPIPM took over) answered 285 of 400 steps, 6 answer 269 and 4
answer 248, and the interior-point phase the rest: 10 changes gave 5 misses of the 20 ms period (p99 20.7 ms),
6 give none (p99 13.5 ms, max 14.0 ms), 4 none (p99 12.9 ms) but more steps at ~10 ms (2026-12-25)."""
INTERIOR_POINT_ITERATIONS = 30
"""Interior-point iterations the Riccati QP solver may take after its active-set changes ran out
(:mod:`controllers.mpc.riccati`: Mehrotra's method on the input boxes, two Riccati passes per iteration, the
second over the first's factors), before its answer seeds the active-set method again; the step hands the QP to
HPIPM only when that fails. On the motor-lag OCP's stress case it takes 8-20 iterations, then 1-3 changes. 0
turns the phase off."""
POLISH_ITERATIONS = 5
"""Active-set changes allowed when polishing HPIPM's answer (started from the bounds HPIPM found: 0-2 changes)."""
POLISH_MARGIN = 1e-6
"""An input within this of a bound (steps of u / u_max) in HPIPM's answer starts the polish with that bound fixed:
an interior-point answer ends near, not at, a weakly active bound (up to 5e-6 of omega_max^2 off on the
active-bounds stress case); the active-set solver corrects a wrong guess, the certificate checks the result."""
CERTIFICATE_TOLERANCE: tuple[float, float] = (1e-9, 3e-11)
"""Largest KKT residual of an accepted QP solution, without / with coupling constraints (as
:data:`HPIPM_TOLERANCE`): primal (constraints and bounds) and dual (stationarity, complementarity), in the
QP's own units (steps of u/u_max and of the states). A relative test (scaled by the gradient, which reaches
1e3) let suboptimal answers through."""


def hpipm_flags() -> tuple[str, ...]:
    """Compiler flags that build a Function containing CasADi's hpipm conic against private, renamed copies
    of the HPIPM and BLASFEO libraries shipped with CasADi (:mod:`mrctrl.private_hpipm`): another HPIPM
    loaded in the process (acados') cannot take their place."""
    root = os.path.dirname(ca.__file__)
    return (*DEFAULT_FLAGS, "-Wl,--no-as-needed", f"-I{os.path.join(root, 'include')}",
            *hpipm_link_flags())


_HPIPM_PROB = re.compile(r"^(\s*)struct casadi_hpipm_prob p;$", re.M)
_HPIPM_MODE = re.compile(r"p\.hpipm_options\.mode = (\d+);")
_HPIPM_FAIL = re.compile(r"if \(d\.return_status!=0\) \{\s*return -1;\s*\}")


def patch_hpipm_codegen(source: str) -> str:
    """Work around CasADi 3.8's generated HPIPM call, which leaves five fields of HPIPM's option struct
    (``dual_gap_max``, ``lam0_min``, ``t0_min``, ``t0_init``, ``update_fact_exit``) uninitialised on the stack,
    so that the solver behaves differently from call to call: zero the problem struct and fill HPIPM's own
    defaults for the mode before the generated assignments (which then override them, as in the plugin).
    And let the Function finish when HPIPM stops with a non-zero status (``error_on_fail=False``, which the
    generated code ignores): the outputs are then always written and the step's KKT certificate judges them."""
    if "casadi_hpipm_prob p;" not in source:
        return source
    pieces, pos = [], 0
    for match in _HPIPM_PROB.finditer(source):  # one per HPIPM call; its mode is assigned further down
        mode = _HPIPM_MODE.search(source, match.end())
        value = mode.group(1) if mode else "1"
        ind = match.group(1)
        pieces += [source[pos:match.start()], f"{ind}struct casadi_hpipm_prob p;\n{ind}memset(&p, 0, sizeof(p));\n"
                   f"{ind}d_ocp_qp_ipm_arg_set_default((enum hpipm_mode) {value}, &p.hpipm_options);"]
        pos = match.end()
    source = "".join(pieces) + source[pos:]
    return _HPIPM_FAIL.sub("/* HPIPM status judged by the certificate */", source)


_FREE_STATES_LAM = "      offset += p->nbx[i];\n      for (k=0;k<p->nbu[i];++k) {"


def patch_hpipm_free_states(source: str) -> str:
    """Give HPIPM no box constraints on the states (``nbx = 0`` on every stage) when the QP has none: CasADi 3.8's
    hpipm interface always boxes every state (``nbx = nx``), with +-``inf`` (:data:`_HPIPM_INF`) for a free one,
    so that HPIPM carried 2 x 12 inequalities per stage that are never active (two thirds of its inequalities at
    the default configuration) through every interior-point iteration: their slacks, multipliers, residuals and
    step lengths. The answer is the same to rounding (their multipliers were ~mu/inf); the multipliers of the
    states (``lam_x``) are then written as zeros. For QPs with a tilt bound (states 3 and 4 boxed) the code is
    left as it is. Checks the patterns; refuses code of another form."""
    if "casadi_hpipm_prob p;" not in source:
        return source
    if source.count("p.nbx = nx;") != source.count("struct casadi_hpipm_prob p;") or _FREE_STATES_LAM not in source:
        raise RuntimeError(f"CasADi {ca.__version__}'s generated HPIPM call does not have the expected form "
                           "(p.nbx = nx; the lam_x loop); patch_hpipm_free_states knows CasADi 3.8")
    source = source.replace("p.nbx = nx;", "p.nbx = zeros;")  # the interface's per-call-site array of N+1 zeros
    return source.replace(_FREE_STATES_LAM, "      for (k=0;k<p->nx[i];++k) d_qp->lam_x[offset+k] = 0;\n"
                                            "      offset += p->nx[i];\n      for (k=0;k<p->nbu[i];++k) {")


_PROJECT_A = "casadi_project(d_qp->a, p_qp->sp_a, "
_PROJECT_M = "    casadi_project(x, sp_x, y, sp_y, w);\n    casadi_scal(colind_y[ncol_y], factor, y);"
_PROJECT_COLUMNS = r"""
/* mrctrl: casadi_project restricted to the columns where the target has entries (the same result: the
   scratch w is set and read per column): CasADi's version scatters every column of the source into w for
   each of the 5 blocks taken from the constraint matrix (A, B, C, D, I) and the 3 from the Hessian */
static void mrctrl_project_columns(const casadi_real* x, const casadi_int* sp_x, casadi_real* y,
                                   const casadi_int* sp_y, casadi_real* w) {
  casadi_int ncol_x, ncol_y, i, el;
  const casadi_int *colind_x, *row_x, *colind_y, *row_y;
  ncol_x = sp_x[1];
  colind_x = sp_x+2; row_x = sp_x + 2 + ncol_x+1;
  ncol_y = sp_y[1];
  colind_y = sp_y+2; row_y = sp_y + 2 + ncol_y+1;
  for (i=0; i<ncol_x; ++i) {
    if (colind_y[i] == colind_y[i+1]) continue;
    for (el=colind_y[i]; el<colind_y[i+1]; ++el) w[row_y[el]] = 0;
    for (el=colind_x[i]; el<colind_x[i+1]; ++el) w[row_x[el]] = x[el];
    for (el=colind_y[i]; el<colind_y[i+1]; ++el) y[el] = w[row_y[el]];
  }
}
"""


def patch_hpipm_projections(source: str) -> str:
    """Split the QP's constraint matrix and Hessian into HPIPM's stage blocks only over the columns each block
    occupies (:data:`_PROJECT_COLUMNS`, bit for bit the same blocks): CasADi 3.8's generated call runs
    ``casadi_project`` over all columns of the sparse matrix for every block, 5 passes over the constraint
    matrix (two of them for the C and D blocks, empty without stage constraints) and 3 over the Hessian. Checks
    the patterns; refuses code of another form."""
    if "casadi_hpipm_prob p;" not in source:
        return source
    mproject = source.find("void casadi_hpipm_mproject(")
    if source.count(_PROJECT_A) != 5 or mproject < 0 or source.find(_PROJECT_M, mproject) < 0:
        raise RuntimeError(f"CasADi {ca.__version__}'s generated HPIPM call does not have the expected form "
                           "(5 projections of A, casadi_hpipm_mproject); patch_hpipm_projections knows CasADi 3.8")
    source = source.replace(_PROJECT_A, "mrctrl_project_columns(d_qp->a, p_qp->sp_a, ")
    source = source.replace(_PROJECT_M, _PROJECT_M.replace("casadi_project(", "mrctrl_project_columns("), 1)
    return source[:mproject] + _PROJECT_COLUMNS + source[mproject:]


_HPIPM_SOLVE = ("int casadi_hpipm_solve(struct casadi_hpipm_data* d, const double** arg, double** res, casadi_int* iw, "
                "double* w) {")
_HPIPM_SETUP = re.compile(
    r"int dim_size = d_ocp_qp_dim_memsize\(p->N\);\s*void \*dim_mem = malloc\(dim_size\);\s*"
    r"struct d_ocp_qp_dim dim;\s*d_ocp_qp_dim_create\(p->N, &dim, dim_mem\);\s*d_ocp_qp_dim_set_all\([^;]*;\s*"
    r"int qp_size = d_ocp_qp_memsize\(&dim\);\s*void \*qp_mem = malloc\(qp_size\);\s*struct d_ocp_qp qp;\s*"
    r"d_ocp_qp_create\(&dim, &qp, qp_mem\);")
_HPIPM_SETUP2 = re.compile(r"int qp_sol_size = d_ocp_qp_sol_memsize\(&dim\);.*?"
                           r"d_ocp_qp_ipm_ws_create\(&dim, &myarg, &workspace, ipm_mem\);", re.S)
_HPIPM_FREE = re.compile(r"\s*free\(ipm_mem\);\s*free\(ipm_arg_mem\);\s*free\(qp_sol_mem\);\s*free\(qp_mem\);\s*"
                         r"free\(dim_mem\);")
HPIPM_NO_ANSWER_C = """\
static int mrctrl_hpipm_no_blocks(struct casadi_hpipm_data* d) {
  casadi_int i;
  struct casadi_qp_data* d_qp = d->qp;
  const struct casadi_qp_prob* p_qp = d->prob->qp;
  for (i = 0; i < p_qp->nx; ++i) d_qp->x[i] = NAN;
  if (d_qp->lam_x) for (i = 0; i < p_qp->nx; ++i) d_qp->lam_x[i] = 0;
  if (d_qp->lam_a) for (i = 0; i < p_qp->na; ++i) d_qp->lam_a[i] = 0;
  if (d_qp->f) d_qp->f[0] = NAN;
  d->return_status = -1;
  return 0;
}
"""
"""C: when HPIPM's blocks cannot be had, the QP is not run: its solution NaN (the certificate fails), the
multipliers zero, status -1 (``mrctrl_hpipm_no_blocks``; the C export renames it)."""

_HPIPM_KEEP = r"""
/* mrctrl: HPIPM's dimensions, QP, solution, options and IPM workspace are created once per QP call site and
   thread and kept (instead of malloc, create (which zeroes the blocks), free on every QP) */
#define MRCTRL_HPIPM_SITES 8
struct mrctrl_hpipm_keep {
  const int* site;
  struct d_ocp_qp_dim dim;
  struct d_ocp_qp qp;
  struct d_ocp_qp_sol qp_sol;
  struct d_ocp_qp_ipm_arg myarg;
  struct d_ocp_qp_ipm_ws workspace;
};
static __thread struct mrctrl_hpipm_keep mrctrl_hpipm_kept[MRCTRL_HPIPM_SITES];
static struct mrctrl_hpipm_keep* mrctrl_hpipm_blocks(const struct casadi_hpipm_prob* p) {
  int k;
  struct mrctrl_hpipm_keep* c;
  void *m[5];
  for (k=0; k<MRCTRL_HPIPM_SITES; ++k) if (mrctrl_hpipm_kept[k].site == p->nx) return mrctrl_hpipm_kept + k;
  for (k=0; k<MRCTRL_HPIPM_SITES; ++k) if (!mrctrl_hpipm_kept[k].site) break;
  if (k == MRCTRL_HPIPM_SITES) return 0;
  c = mrctrl_hpipm_kept + k;
  m[0] = malloc(d_ocp_qp_dim_memsize(p->N));
  if (!m[0]) return 0;
  d_ocp_qp_dim_create(p->N, &c->dim, m[0]);
  d_ocp_qp_dim_set_all((int*) (p->nx), (int*) (p->nu), (int*) (p->nbx), (int*) (p->nbu),
    (int*) (p->ng), (int*) (p->ns), &c->dim);
  m[1] = malloc(d_ocp_qp_memsize(&c->dim));
  m[2] = malloc(d_ocp_qp_sol_memsize(&c->dim));
  m[3] = malloc(d_ocp_qp_ipm_arg_memsize(&c->dim));
  if (!m[1] || !m[2] || !m[3]) {
    for (k=0; k<4; ++k) free(m[k]);
    return 0;
  }
  d_ocp_qp_create(&c->dim, &c->qp, m[1]);
  d_ocp_qp_sol_create(&c->dim, &c->qp_sol, m[2]);
  d_ocp_qp_ipm_arg_create(&c->dim, &c->myarg, m[3]);
  memcpy(&c->myarg, &p->hpipm_options, sizeof(struct d_ocp_qp_ipm_arg));
  m[4] = malloc(d_ocp_qp_ipm_ws_memsize(&c->dim, &c->myarg));
  if (!m[4]) {
    for (k=0; k<4; ++k) free(m[k]);
    return 0;
  }
  d_ocp_qp_ipm_ws_create(&c->dim, &c->myarg, &c->workspace, m[4]);
  c->site = p->nx;
  return c;
}
""" + HPIPM_NO_ANSWER_C


def patch_hpipm_persistent(source: str) -> str:
    """Keep HPIPM's five blocks (dimensions, QP, solution, options, IPM workspace) between QPs: CasADi 3.8's
    generated call mallocs, creates (HPIPM zeroes each block) and frees them on every QP, so that every step
    wrote the whole workspace and then ran HPIPM on memory fresh from the allocator (cache misses that grow with
    N, once the blocks no longer fit in the core's cache). The patch creates them once per QP call site (the
    site's static dimension arrays as key) and thread, with the call site's options, and reuses them (HPIPM
    re-initialises its iterate on every solve: the answers are bit for bit the same). The blocks stay allocated
    for the life of the process (per thread and call site: 0.3 MB at N = 20, 1.1 MB at N = 80 for the first
    attempt, 0.4 / 1.4 MB for the retry's, allocated only once it has run). If they cannot be allocated the QP
    is not run and its solution is NaN (the certificate fails). For the Python fast path only: the C export has
    its own static workspace (:func:`controllers.export_mpc_c.patch_static_workspace`). Apply after
    :func:`patch_hpipm_codegen`. Checks the patterns; refuses code of another form."""
    start = source.find(_HPIPM_SOLVE)
    end = source.find("\n}\n", start)
    if start < 0:
        return source
    body = source[start:end]
    defines = "".join(f"\n    #define {v} (c->{v})" for v in ("dim", "qp", "qp_sol", "myarg", "workspace"))
    undefs = "".join(f"\n    #undef {v}" for v in ("dim", "qp", "qp_sol", "myarg", "workspace"))
    body, n1 = _HPIPM_SETUP.subn(lambda m: "struct mrctrl_hpipm_keep* c = mrctrl_hpipm_blocks(p);\n"
                                 "    if (!c) return mrctrl_hpipm_no_blocks(d);" + defines, body, count=1)
    body, n2 = _HPIPM_SETUP2.subn("", body, count=1)
    body, n3 = _HPIPM_FREE.subn(undefs, body, count=1)
    if (n1, n2, n3) != (1, 1, 1) or re.search(r"\b(malloc|free)\s*\(", body):
        raise RuntimeError(f"CasADi {ca.__version__}'s generated casadi_hpipm_solve does not have the expected form; "
                           "patch_hpipm_persistent knows CasADi 3.8")
    return source[:start] + _HPIPM_KEEP + body + source[end:]


_FMAX_LIBM = "  return fmax(x, y);\n#endif\n}"
_FMAX_INLINE = ("  return x > y || y != y ? x : y;  /* mrctrl: fmax inline, as this libm's (y when equal, the "
                "other one of a NaN) */\n#endif\n}")
_HIDDEN_HELPERS = """#if defined(__GNUC__) && !defined(_WIN32)
/* mrctrl: CasADi's runtime helpers hidden (inlined or called directly instead of through the PLT); its entry points
   stay exported (CASADI_SYMBOL_EXPORT is visibility("default") with GCC_HASCLASSVISIBILITY) */
#define GCC_HASCLASSVISIBILITY
#pragma GCC visibility push(hidden)
#endif
"""


def patch_inline_helpers(source: str, hidden: bool = True) -> str:
    """Make CasADi's runtime helpers cheap to call: ``casadi_fmax`` without the call of libm's ``fmax`` (the same
    result for every input, NaNs and signed zeros included, as glibc's), and with ``hidden`` the helpers hidden in
    the shared library so that the compiler inlines them or calls them directly (in a shared library a global
    function may be interposed, so every call went through the PLT and none was inlined). 3-5 % of the step at
    N = 80. The C export takes only the first part (its symbols are the firmware's business). Refuses code of
    another form (RuntimeError)."""
    fmax = source.find("casadi_real casadi_fmax(casadi_real x, casadi_real y) {")
    end = source.find("\n}\n", fmax) + 2  # the end of its body
    if fmax < 0 or not source[fmax:end].endswith(_FMAX_LIBM):
        raise RuntimeError(f"CasADi {ca.__version__}'s generated casadi_fmax does not have the expected form; "
                           "patch_inline_helpers knows CasADi 3.8")
    source = source[:end - len(_FMAX_LIBM)] + _FMAX_INLINE + source[end:]
    if not hidden:
        return source
    start = source.find("#ifndef casadi_real\n")
    if start < 0 or "#include" in source[start:]:
        raise RuntimeError(f"CasADi {ca.__version__}'s generated code has includes after its type definitions; "
                           "patch_inline_helpers knows CasADi 3.8")
    return source[:start] + _HIDDEN_HELPERS + source[start:]


def _checked_qp_path(qp_path: str) -> str:
    if qp_path not in QP_PATHS:
        raise ValueError(f"qp_path must be one of {', '.join(QP_PATHS)}, got {qp_path!r}")
    return qp_path


def _shifted_rows(flat: Any, width: int, shift: Any, rows: int, last: int) -> Any:
    """The (rows, width) matrix whose row k is row ``min(k + shift, last)`` of the node-by-node vector ``flat``
    (row r = ``flat[r width : (r + 1) width]``) for a symbolic integer ``shift`` >= 0: one gather with computed
    indices (linear in N; the log2(N) stages of a barrel shifter it replaces cost N log N)."""
    first = ca.fmin(ca.DM(np.arange(rows)) + shift, last) * width  # (rows,): first element of each row
    index = ca.repmat(first.T, width, 1) + ca.repmat(ca.DM(np.arange(width)), 1, rows)  # (width, rows)
    return ca.reshape(flat[ca.vec(index)], width, rows).T


@dataclass(frozen=True)
class StepSolution:
    """One call of the compiled step: the new plan (states (N+1, 12), normalised inputs (N, n)), its status
    (from the KKT certificate), cost and residuals, the time inside the compiled call(s) [s] and the number of
    QPs solved."""

    X: np.ndarray
    U: np.ndarray
    status: MPCStatus
    raw_status: str
    cost: float
    primal_residual: float
    dual_residual: float
    solver_time: float
    iterations: int


@dataclass(frozen=True)
class StepConfiguration:
    """The step's configuration input: what a rotor loss changes (module docstring), for one airframe.

    ``alive`` (n,) 1 for a working rotor, 0 for a failed one; ``lower``, ``upper`` (n,) the QP's input bounds
    (u / u_max; [-1, 1] for a failed rotor, whose step is zero anyway); ``terminal`` (nx, nx) the terminal
    weight P; ``targets`` the target generator's :meth:`~controllers.targets.TargetGenerator.parameter_vector`."""

    alive: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    terminal: np.ndarray
    targets: np.ndarray

    @classmethod
    def of(cls, ocp: TrackingOCP, target: TargetGenerator) -> StepConfiguration:
        """The configuration of ``ocp`` (its airframe's failed rotors, bounds and terminal weight) and ``target``."""
        working = np.asarray(ocp.working_rotors, dtype=bool)
        return cls(working.astype(float), np.where(working, ocp.bounds.u_lower, -1.0),
                   np.where(working, ocp.bounds.u_upper, 1.0), np.array(ocp.P, dtype=float),
                   target.parameter_vector())

    def vector(self) -> np.ndarray:
        """The flat input of the step: alive, lower, upper, P column by column, the targets' vector."""
        return np.concatenate([self.alive, self.lower, self.upper, self.terminal.ravel(order="F"), self.targets])

    @staticmethod
    def split(v: ca.MX, nu: int, nx: int) -> tuple[ca.MX, ca.MX, ca.MX, ca.MX, ca.MX]:
        """The symbolic pieces (alive, lower, upper, P (nx, nx), targets) of a configuration vector ``v``."""
        head = 3 * nu + nx * nx
        return (v[0:nu], v[nu:2 * nu], v[2 * nu:3 * nu], ca.reshape(v[3 * nu:head], nx, nx), v[head:])


class StructuredRTI:
    """``solver="fast"``: the compiled structured real-time iteration (module docstring).

    ``shared``: another instance whose compiled steps this one uses (the NMPC of the same vehicle with other
    rotors failed, :meth:`serves`); this one passes its own :class:`StepConfiguration`.
    """

    name = "fast"
    whole_step = True  # NMPC calls step(); the generic solve(SolveInputs) path is not used

    def __init__(self, ocp: TrackingOCP, target: TargetGenerator, reference: Any, qp_path: str = "active-set",
                 shared: StructuredRTI | None = None) -> None:
        cfg = ocp.config
        self.ocp = ocp
        self.qp_path = self._qp_path(qp_path)
        self.target = target
        self.N, self.nx, self.nu = ocp.N, ocp.nx, ocp.nu
        self.max_iterations = cfg.iteration_limit
        self.tolerance = cfg.tolerance
        self.configuration = StepConfiguration.of(ocp, target)
        if shared is not None:
            why = shared.serves(self)
            if why:
                raise ValueError(f"StructuredRTI: the compiled step of {shared.ocp.airframe.name!r} cannot serve "
                                 f"{ocp.airframe.name!r}: {why}")
            self.qp_path = shared.qp_path
        # the compiled Functions by reference (shared with `shared`); the buffers below are this instance's own
        self._compiled: dict[Any, ca.Function] = shared._compiled if shared is not None else {}
        coupled = int(cfg.rate_limit is not None or ocp.bounds.max_tilt is not None)
        self.hpipm_tolerance = HPIPM_TOLERANCE[coupled]
        self.certificate_tolerance = CERTIFICATE_TOLERANCE[coupled]
        self.state_bounds = ocp.bounds.max_tilt is not None  # the only bound on states (k >= 1): the tilt
        # the active-set solver handles the stages' input bounds; with a tilt bound or a rate limit between
        # stages it only tries the QP without inequalities
        self.active_set_iterations = 0 if coupled else ACTIVE_SET_ITERATIONS
        self._functions: dict[Any, tuple[ca.Function, Any, Any]] = {}
        N, nx, nu = self.N, self.nx, self.nu
        # the buffers read and write these arrays in place: never rebind them
        self.scalars_in = np.zeros(5)  # t, has_previous, has_plan, plan_t0, quaternion state
        self.x0_in = np.zeros(nx + 1)  # the measured state: 13 quaternion, or 12 Euler and a 0
        self.dist_in = np.zeros(6)
        self.wind_in = np.zeros(3)
        self.u_prev_in = np.zeros(nu)
        self.plan_X_in = np.zeros((N + 1) * nx)
        self.plan_U_in = np.zeros(N * nu)
        self.refs_in = np.zeros((N + 1) * N_EULER_STATES)  # the reference's Euler states (not the motor states)
        self.acc_in = np.zeros((N + 1) * 3)
        self.X_out = np.zeros((N + 1) * nx)
        self.U_out = np.zeros(N * nu)
        self.info_out = np.zeros(6)  # primal residual, dual residual, cost, finite, robust mode ran, answer source
        self.configuration_in = self.configuration.vector()
        self._keep_alive: list[Any] = []
        self.set_reference(reference)

    def serves(self, other: StructuredRTI) -> str:
        """Why this instance's compiled steps cannot run ``other``'s OCP with ``other``'s configuration ('' when
        they can: the same vehicle and settings, rotors failed or not, and targets of a form this step has)."""
        a, b = self.ocp, other.ocp
        if a.config != b.config:
            return "another MPC configuration"
        if a.airframe.replace(failed_rotors=(), name="x") != b.airframe.replace(failed_rotors=(), name="x"):
            return "another airframe (not the same one with other rotors failed)"
        return self.target.serves(other.target)

    # ------------------------------------------------------------------ building
    def _qp_path(self, qp_path: str) -> str:
        """``qp_path`` checked; HPIPM alone when the OCP has an odd number of states (riccati.c holds state
        columns as pairs of lanes: an odd rotor count with motor states)."""
        path = _checked_qp_path(qp_path)
        return "hpipm" if self.ocp.nx % 2 else path

    def use_qp_path(self, qp_path: str, reference: Any) -> None:
        """Solve the QP along ``qp_path`` (:data:`QP_PATHS`) from now on: the compiled steps are built (or loaded
        from the cache) again, for ``reference`` (no longer shared with another instance)."""
        self.qp_path = self._qp_path(qp_path)
        self._functions.clear()
        self._compiled = {}
        self.set_reference(reference)

    def set_reference(self, reference: Any) -> None:
        """Use the compiled step for ``reference`` (a built-in one inside the Function; any other one as
        samples passed in by the caller: :attr:`external_reference`)."""
        symbolic = has_symbolic_form(reference)
        key: Any = reference if symbolic else None
        if key not in self._functions:
            ref = reference if symbolic else None
            lq = "none" if self.qp_path == "hpipm" else "casadi"
            if key in self._compiled:
                compiled = self._compiled[key]
            elif self.ocp.config.compile:  # the LQ placeholder, replaced by riccati.c in the generated code
                f = self.build_function(ref, lq="none" if lq == "none" else "placeholder")
                compiled = compile_function(f, hpipm_flags(), self.codegen_patch)  # one library, HPIPM linked
                if compiled is f:  # not compiled: at least the model linearisation is (the rest in the VM)
                    compiled = self.build_function(ref, compile_model=True, lq=lq)
            else:
                compiled = self.build_function(ref, lq=lq)
            self._compiled[key] = compiled
            buf, trigger = compiled.buffer()
            ins = [self.scalars_in, self.x0_in, self.dist_in, self.wind_in, self.u_prev_in, self.plan_X_in,
                   self.plan_U_in, self.configuration_in]
            if not symbolic:
                ins += [self.refs_in, self.acc_in]
            for i, arr in enumerate(ins):
                buf.set_arg(i, memoryview(arr))
            for i, arr in enumerate((self.X_out, self.U_out, self.info_out)):
                buf.set_res(i, memoryview(arr))
            self._functions[key] = (compiled, buf, trigger)  # the Function stays alive with its buffer
        self.function, self._buffer, self._trigger = self._functions[key]
        self.external_reference = not symbolic

    def codegen_patch(self, source: str, persistent: bool = True) -> str:
        """The patches of the generated C of :meth:`build_function`: :func:`patch_hpipm_codegen`,
        :func:`patch_hpipm_projections`, :func:`patch_hpipm_free_states` when no state is bounded (no tilt
        bound) and, with ``persistent`` (the Python fast path; the C export has its own static workspace),
        :func:`patch_hpipm_persistent`."""
        source = patch_hpipm_codegen(source)  # required: CasADi 3.8's generated call is wrong without it

        def patch_riccati(code: str) -> str:
            a_pattern, b_pattern = self.ocp.jacobian_pattern
            return patch_lq(code, lq_source(self.N, self.ocp.Q, self.ocp.R, self.active_set_iterations,
                                            thread_local=persistent,
                                            interior_point=INTERIOR_POINT_ITERATIONS if self.active_set_iterations
                                            else 0, a_pattern=a_pattern, b_pattern=b_pattern))

        def inline_helpers(code: str) -> str:
            return patch_inline_helpers(code, hidden=persistent)

        optional = [patch_riccati, patch_hpipm_projections, inline_helpers] + (
            [] if self.state_bounds else [patch_hpipm_free_states])
        for patch in optional + ([patch_hpipm_persistent] if persistent else []):
            try:  # speed only: code of another CasADi version is compiled as it is, with a warning
                source = patch(source)
            except RuntimeError as exc:
                warnings.warn(f"{exc}; the NMPC step is compiled without it (slower, the same answers)",
                              CodegenWarning, stacklevel=2)
        return source

    def build_function(self, reference: Any, compile_model: bool = False, lq: str = "casadi") -> ca.Function:
        """The step as one CasADi (MX) Function, not compiled: inputs ``scalars`` [t, has_previous,
        has_plan, plan_t0, quaternion], ``x_measured`` (13: the quaternion state when ``quaternion`` is 1, else
        the 12 Euler states and a 0), ``disturbance`` (6), ``wind`` (3), ``u_previous``
        (n, normalised), ``plan_X`` (12 (N+1), node by node), ``plan_U`` (n N), ``configuration``
        (:meth:`StepConfiguration.vector`) [, ``refs`` (12 (N+1)),
        ``acc`` (3 (N+1)) when ``reference`` is None: the samples of a reference without a symbolic form];
        outputs ``X`` (12 (N+1)), ``U`` (n N) (the new plan) and ``info`` = [primal residual, dual residual,
        cost, all finite, robust mode ran, answer source (0 HPIPM, 1 active set, 2 polished)]. Written with MX
        matrix operations (loops in C, code size independent of N) around the mapped SX linearisation;
        ``compile_model`` compiles that map on its own. ``lq``: the Riccati active-set solver
        (:mod:`controllers.mpc.riccati`) in CasADi (``"casadi"``) or as the placeholder that :meth:`codegen_patch`
        replaces by ``riccati.c`` (``"placeholder"``; unpatched, HPIPM answers every QP), or not at all
        (``"none"``: HPIPM for every QP, as before the active-set solver)."""
        if lq not in ("casadi", "placeholder", "none"):
            raise ValueError(f"lq must be 'casadi', 'placeholder' or 'none', got {lq!r}")
        ocp, cfg = self.ocp, self.ocp.config
        N, nx, nu = self.N, self.nx, self.nu
        w = list(range(nu))  # every rotor is a variable; the configuration zeroes a failed one's column of B
        nw = nu
        dt = cfg.dt
        rate = cfg.rate_limit is not None and N > 1
        b = ocp.bounds

        sc = ca.MX.sym("scalars", 5)
        x_meas = ca.MX.sym("x_measured", nx + 1)
        dist = ca.MX.sym("disturbance", 6)
        wind = ca.MX.sym("wind", 3)
        u_prev = ca.MX.sym("u_previous", nu)
        plan_X = ca.MX.sym("plan_X", nx * (N + 1))
        plan_U = ca.MX.sym("plan_U", nu * N)
        conf = ca.MX.sym("configuration", self.configuration_in.size)
        ins = [sc, x_meas, dist, wind, u_prev, plan_X, plan_U, conf]
        names = ["scalars", "x_measured", "disturbance", "wind", "u_previous", "plan_X", "plan_U", "configuration"]
        alive, qp_lower, qp_upper, P, target_parameters = StepConfiguration.split(conf, nu, nx)
        t, has_prev, has_plan, t0, quaternion = sc[0], sc[1], sc[2], sc[3], sc[4]
        # the measured state in Euler form (the quaternion of a 12-state input replaced by the identity first)
        q_meas = ca.if_else(quaternion > 0.5, x_meas[3:7], ca.DM([1.0, 0.0, 0.0, 0.0]))
        x_quat = quaternion_state_to_euler_state(ca.vertcat(x_meas[0:3], q_meas, x_meas[7:13]))
        x0 = ca.if_else(quaternion > 0.5, x_quat, x_meas[0:N_EULER_STATES])
        if ocp.n_motor:  # the motor estimate follows the 13 measured entries
            x0 = ca.vertcat(x0, x_meas[N_QUATERNION_STATES:])

        # ---------------------------------------------------------------- 1-2. reference and targets
        if reference is None:
            refs_in, acc_in = ca.MX.sym("refs", N_EULER_STATES * (N + 1)), ca.MX.sym("acc", 3 * (N + 1))
            ins += [refs_in, acc_in]
            names += ["refs", "acc"]
            refs, acc = ca.reshape(refs_in, N_EULER_STATES, N + 1).T, ca.reshape(acc_in, 3, N + 1).T
        else:
            refs, acc = symbolic_reference_states(reference, t + dt * ca.DM(np.arange(N + 1)))
        targets, u_ref = self.target(refs, acc, dist, target_parameters)  # (N+1, 12), (N, n) normalised
        targets = ocp.state_targets(targets, u_ref)  # (N+1, nx): with the motor states' targets
        yaw = x0[5] + 2 * math.pi * ca.floor((targets[0, 5] - x0[5]) / (2 * math.pi) + 0.5)
        x0u = ca.vertcat(x0[0:5], yaw, x0[6:])

        # ---------------------------------------------------------------- 3. warm start
        elapsed = t - t0
        valid = ca.logic_and(has_plan > 0.5, ca.logic_and(elapsed >= 0, elapsed < N * dt))
        s = elapsed / dt
        m = ca.fmin(ca.fmax(ca.floor(s + 1e-9), 0), N)
        frac = ca.fmin(ca.fmax(s - m, 0), 1)
        X_lo = _shifted_rows(plan_X, nx, m, N + 1, N)
        X_hi = X_lo[[min(k + 1, N) for k in range(N + 1)], :]
        X_sh = X_lo * (1 - frac) + X_hi * frac
        U_sh = _shifted_rows(plan_U, nu, m, N, N - 1)
        rest = [x0u[N_EULER_STATES:].T] if ocp.n_motor else []  # the rotors at the motor estimate
        X_cold = ca.repmat(ca.horzcat(x0u[0:6].T, ca.DM.zeros(1, 6), *rest), N + 1, 1)
        Xw = ca.if_else(valid, X_sh, X_cold)
        Xw = ca.vertcat(x0u.T, Xw[1:, :])
        Uw = ca.if_else(valid, U_sh, u_ref)
        # a failed rotor's input (and motor state) at zero, also in a plan made before it failed: then it gives no
        # thrust in the prediction, and with its column of B zeroed its step is zero
        Uw = Uw * ca.repmat(alive.T, N, 1)
        if ocp.n_motor:
            Xw = ca.horzcat(Xw[:, 0:N_EULER_STATES], Xw[:, N_EULER_STATES:] * ca.repmat(alive.T, N + 1, 1))

        # ---------------------------------------------------------------- 4. linearisation (mapped SX)
        lin = self._masked_linearization().map(N, [False, False, True, True, True], [False, False, False])
        if compile_model:
            lin = compile_function(lin)
        Xn, Aj, Bj = lin(Xw[0:N, :].T, Uw.T, wind, dist, alive)  # (12, N), (12, 12 N), (12, n N)

        # ---------------------------------------------------------------- 5. QP data
        # every QP vector is a permutation of a few pooled MX vectors (one gather each in C)
        pool: list[ca.MX] = []
        offsets: dict[str, int] = {}

        def add(name: str, value: ca.MX) -> None:
            assert name not in offsets, name
            offsets[name] = sum(int(v.numel()) for v in pool)
            pool.append(ca.vec(value))

        def at(name: str, i: int, j: int, rows: int) -> int:  # element (i, j) of a pooled (rows x .) matrix
            return offsets[name] + j * rows + i

        E = Xw - targets
        QE = ca.mtimes(E, ca.diag(ca.DM(ocp.Q)))  # (N+1, 12)
        PE = ca.mtimes(P, E[N, :].T)  # (12, 1)
        RU = ca.mtimes(Uw - u_ref, ca.diag(ca.DM(ocp.R)))  # (N, n)
        add("QE", QE)
        add("PE", PE)
        add("RU", RU)
        lo_u = ca.repmat(qp_lower.T, N, 1) - Uw
        hi_u = ca.repmat(qp_upper.T, N, 1) - Uw
        if cfg.rate_limit is not None:  # the first input against the previously applied command
            first_n = cfg.rate_limit * cfg.period / ocp.u_scale
            lo0 = ca.fmax(lo_u[0, :], u_prev.T - first_n - Uw[0, :])
            hi0 = ca.fmax(ca.fmin(hi_u[0, :], u_prev.T + first_n - Uw[0, :]), lo0)  # keep the box non-empty
            lo_u = ca.vertcat(ca.if_else(has_prev > 0.5, lo0, lo_u[0, :]), lo_u[1:, :])
            hi_u = ca.vertcat(ca.if_else(has_prev > 0.5, hi0, hi_u[0, :]), hi_u[1:, :])
        add("LU", lo_u)
        add("HU", hi_u)
        if b.max_tilt is not None:
            add("LT", -b.max_tilt - Xw[:, 3:5])
            add("HT", b.max_tilt - Xw[:, 3:5])
        add("GAP", Xw[1:, :].T - Xn)  # -gap_k = x_{k+1} - F(x_k, u_k), (12, N)
        if rate:
            step_n = cfg.rate_limit * dt / ocp.u_scale
            dU = Uw[1:, :] - Uw[:-1, :]
            add("LR", -step_n - dU)
            add("HR", step_n - dU)
        add("A", Aj)
        add("B", Bj)
        add("P", P)  # the Hessian's blocks: the terminal weight from the configuration, Q and R constants
        add("WQ", ca.DM(ocp.Q))
        add("WR", ca.DM(ocp.R))
        add("const", ca.DM([0.0, 1.0, -1.0, _HPIPM_INF, -_HPIPM_INF]))
        ZERO, ONE, MINUS, INF, NINF = (offsets["const"] + i for i in range(5))

        nxs = [0] + [nx + (nw if rate and k < N else 0) for k in range(1, N + 1)]
        ngs = [0] + [nw if rate and k < N else 0 for k in range(1, N)] + [0]
        g_idx, lbx_idx, ubx_idx, lba_idx, uba_idx = [], [], [], [], []
        a_rows, a_cols, a_src = [], [], []
        h_rows, h_cols, h_src = [], [], []
        x_of: list[int | None] = []  # first column of x_k
        u_of: list[int] = []  # first column of u_k
        col = row = 0
        for k in range(N + 1):
            x_of.append(col if nxs[k] else None)
            if nxs[k]:  # x_k (and the carried du_{k-1})
                for i in range(nx):
                    g_idx.append(at("PE", i, 0, nx) if k == N else at("QE", k, i, N + 1))
                    if b.max_tilt is not None and i in (3, 4):
                        lbx_idx.append(at("LT", k, i - 3, N + 1))
                        ubx_idx.append(at("HT", k, i - 3, N + 1))
                    else:
                        lbx_idx.append(NINF)
                        ubx_idx.append(INF)
                    for j in range(nx):
                        if k == N or i == j:
                            h_rows.append(col + i)
                            h_cols.append(col + j)
                            h_src.append(at("P", i, j, nx) if k == N else at("WQ", i, 0, nx))
                for _ in range(nxs[k] - nx):
                    g_idx.append(ZERO)
                    lbx_idx.append(NINF)
                    ubx_idx.append(INF)
                col += nxs[k]
            if k == N:
                break
            u_of.append(col)
            for i, r_ in enumerate(w):  # u_k
                g_idx.append(at("RU", k, r_, N))
                lbx_idx.append(at("LU", k, r_, N))
                ubx_idx.append(at("HU", k, r_, N))
                h_rows.append(col + i)
                h_cols.append(col + i)
                h_src.append(at("WR", r_, 0, nu))
            col += nw
        nv = col
        dyn_rows: list[int] = []  # first row of each stage's shooting constraints
        # only the entries of A_k and B_k that can be nonzero (the Jacobians' structural pattern: the others are
        # exact zeros): about half of A_k with motor states, and the certificate's products shrink with them
        a_pattern, b_pattern = ocp.jacobian_pattern
        for k in range(N):  # gap rows of stage k: A_k x_k + B_k u_k - x_{k+1} = -gap_k, then its constraints
            dyn_rows.append(row)
            nxt = nxs[k + 1]
            for i in range(nx):
                if x_of[k] is not None:
                    for j in range(nx):
                        if not a_pattern[i, j]:
                            continue
                        a_rows.append(row + i)
                        a_cols.append(x_of[k] + j)
                        a_src.append(at("A", i, k * nx + j, nx))
                for j, r_ in enumerate(w):
                    if not b_pattern[i, r_]:
                        continue
                    a_rows.append(row + i)
                    a_cols.append(u_of[k] + j)
                    a_src.append(at("B", i, k * nu + r_, nx))
                lba_idx.append(at("GAP", i, k, nx))
            for i in range(nxt - nx):  # the carried du_k
                a_rows.append(row + nx + i)
                a_cols.append(u_of[k] + i)
                a_src.append(ONE)
                lba_idx.append(ZERO)
            x_next = x_of[k + 1]
            assert x_next is not None
            for i in range(nxt):
                a_rows.append(row + i)
                a_cols.append(x_next + i)
                a_src.append(MINUS)
            uba_idx.extend(lba_idx[len(uba_idx):])
            row += nxt
            for i in range(ngs[k]):  # du_k - du_{k-1} within the rate limit less the warm start's step
                assert x_of[k] is not None
                a_rows += [row + i, row + i]
                a_cols += [x_of[k] + nx + i, u_of[k] + i]
                a_src += [MINUS, ONE]
                lba_idx.append(at("LR", k - 1, w[i], N - 1))
                uba_idx.append(at("HR", k - 1, w[i], N - 1))
            row += ngs[k]
        na = row
        pooled = ca.vertcat(*pool)
        order = np.lexsort((np.array(a_rows), np.array(a_cols)))  # column-major nonzero order
        spA = ca.Sparsity.triplet(na, nv, a_rows, a_cols)
        a_nz = pooled[[a_src[i] for i in order]]
        spH = ca.Sparsity.triplet(nv, nv, h_rows, h_cols)
        h_nz = pooled[[h_src[i] for i in np.lexsort((np.array(h_rows), np.array(h_cols)))]]
        g, lbx, ubx = pooled[g_idx], pooled[lbx_idx], pooled[ubx_idx]
        lba, uba = pooled[lba_idx], pooled[uba_idx]
        self.structure = {"N": N, "nx": nxs, "nu": [nw] * N + [0], "ng": ngs, "n_variables": nv,
                          "n_constraints": na}

        # ---------------------------------------------------------------- 6. QP solve and certificate
        a_in = [ca.MX.sym("g", nv), ca.MX.sym("a_nz", int(a_nz.numel())), ca.MX.sym("lba", na), ca.MX.sym("uba", na),
                ca.MX.sym("lbx", nv), ca.MX.sym("ubx", nv), ca.MX.sym("h_nz", spH.nnz())]
        data = [g, a_nz, lba, uba, lbx, ubx, h_nz]
        inequality = ca.DM([float(lo != hi) for lo, hi in zip(lba_idx, uba_idx, strict=True)])
        certificate = self._certificate(spH, spA, a_in, inequality)
        solvers = [self._certified_qp(name, mode, mu0, limit, self.hpipm_tolerance, spH, spA, a_in, certificate,
                                      self.structure)
                   for name, (mode, mu0, limit) in (("mpc_step_qp", HPIPM_FIRST), ("mpc_step_qp_retry", HPIPM_RETRY))]
        cert = self.certificate_tolerance

        def certified(z_: ca.MX, primal_: ca.MX, dual_: ca.MX) -> ca.MX:
            return ca.logic_and(ca.logic_and(primal_ <= cert, dual_ <= cert), ca.fabs(ca.sum1(z_)) < ca.inf)

        # the active-set solver over the input bounds (controllers.mpc.riccati): its answer in the QP's layout
        # (z, lam_a, lam_x) and its certificate; the stages' input bounds only (a tilt bound or a rate limit
        # between stages: the QP without inequalities, one solve, no active set)
        iterations = self.active_set_iterations if lq != "none" else 0
        lo_w, hi_w = lo_u[:, w].T, hi_u[:, w].T  # (nw, N)
        lq_args = [Aj, Bj, Xn - Xw[1:, :].T, ca.horzcat(QE[1:N, :].T, PE), RU.T, lo_w, hi_w, P]
        lq_fn = lq_function(N, ocp.Q, ocp.R, iterations, placeholder=lq == "placeholder")
        z_of = np.full(nv, -1)
        for k in range(N):
            z_of[u_of[k]:u_of[k] + nw] = nx * N + k * nw + np.arange(nw)
            x_k = x_of[k + 1]
            assert x_k is not None
            z_of[x_k:x_k + nx] = k * nx + np.arange(nx)
            if nxs[k + 1] > nx:  # the carried du_k
                z_of[x_k + nx:x_k + nxs[k + 1]] = nx * N + k * nw + np.arange(nw)
        assert (z_of >= 0).all()
        lam_of = np.full(na, nx * N)  # rows of carried states and rate limits: 0
        for k in range(N):
            lam_of[dyn_rows[k]:dyn_rows[k] + nx] = k * nx + np.arange(nx)
        lamx_of = np.full(nv, nw * N)  # the bounds of states: 0
        for k in range(N):
            lamx_of[u_of[k]:u_of[k] + nw] = k * nw + np.arange(nw)

        lq_in = [ca.MX.sym(f"lq_{i}", a.sparsity()) for i, a in enumerate(lq_args)]  # inside the HPIPM branch

        def active_set(seed: ca.MX, data_: list[ca.MX], args_: list[ca.MX], limit: int) -> tuple[ca.MX, ...]:
            dX_, dU_, lam_, lam_u_, info_ = lq_fn(*args_[:7], seed, limit, args_[7])
            z_ = ca.vertcat(ca.vec(dX_), ca.vec(dU_))[[int(i) for i in z_of]]
            lam_a_ = ca.vertcat(ca.vec(lam_), 0)[[int(i) for i in lam_of]]
            lam_x_ = ca.vertcat(ca.vec(lam_u_), 0)[[int(i) for i in lamx_of]]
            primal_, dual_ = certificate(z_, lam_a_, lam_x_, *data_)
            good_ = ca.logic_and(info_[0] > 0.5, certified(z_, primal_, dual_))
            return z_, primal_, dual_, good_, info_[2] > 0.5

        passed = [ca.MX.sym("z", nv), ca.MX.sym("primal"), ca.MX.sym("dual")]

        def polished(z_: ca.MX, primal_: ca.MX, dual_: ca.MX) -> tuple[list[ca.MX], ca.MX]:
            """HPIPM's answer polished by the active-set solver from the bounds it found (within POLISH_MARGIN),
            kept when certified: ([z, primal, dual, source], good)."""
            if not iterations:
                return [z_, primal_, dual_, ca.MX(0)], certified(z_, primal_, dual_)
            seed = ca.reshape(((z_ >= a_in[5] - POLISH_MARGIN) - (z_ <= a_in[4] + POLISH_MARGIN))[
                [u_of[k] + i for k in range(N) for i in range(nw)]], nw, N)
            zp, primal_p, dual_p, ok, _ = active_set(seed, a_in, lq_in, min(POLISH_ITERATIONS, iterations))
            out = [ca.if_else(ok, zp, z_), ca.if_else(ok, primal_p, primal_), ca.if_else(ok, dual_p, dual_), 2 * ok]
            return out, ca.logic_or(ok, certified(z_, primal_, dual_))

        first, good1 = polished(*solvers[0](*a_in))
        second, _ = polished(*solvers[1](*a_in))
        chosen = passed + [ca.MX.sym("source")]
        keep = ca.Function("mpc_step_qp_keep", chosen + a_in + lq_in, chosen)
        retry = ca.Function("mpc_step_qp_again", chosen + a_in + lq_in, second)
        # the robust attempt only when the first one, polished or not, is not certified (a Switch: one branch runs)
        z2, primal2, dual2, source2 = ca.Function.if_else("mpc_step_qp_select", keep, retry)(
            good1, *first, *a_in, *lq_in)
        hpipm_out = [z2, primal2, dual2, 1 - good1, source2]
        hpipm = ca.Function("mpc_step_qp_hpipm", passed + a_in + lq_in, hpipm_out)
        # after the active-set solver gave up the QP is a hard one (many bounds changing): HPIPM's "speed" attempt
        # then fails nearly always (the stress case: every such step at N = 20, all but 1 of 172 at N = 80), so
        # the robust attempt runs directly
        hpipm_hard = ca.Function("mpc_step_qp_hpipm_robust", passed + a_in + lq_in, [*second[:3], 1, second[3]])
        self.pieces = {"inputs": ins, "linearisation": lin,
                       "linearisation_args": [Xw[0:N, :].T, Uw.T, wind, dist, alive], "qp": solvers[0],
                       "qp_args": data, "lq_args": lq_args, "lq": lq_fn}
        if lq == "none" or self.qp_path == "hpipm+polish":
            z, primal, dual, second_, source = hpipm(*([ca.MX.zeros(nv), 0, 0] + data + lq_args))
            return self._finish(ins, names, Xw, Uw, targets, u_ref, z, primal, dual, second_, source, x_of, u_of, P,
                                alive)

        # the first attempt: the active-set solver from the warm start's active set (the inputs of the previous
        # plan at a bound); its answer is the QP's minimiser when certified, HPIPM runs only when it is not
        seed_w = (hi_w <= 0) - (lo_w >= 0) if iterations else ca.MX.zeros(nw, N)
        z_lq, primal_lq, dual_lq, use_lq, interior = active_set(seed_w, data, lq_args, iterations)
        keep_lq = ca.Function("mpc_step_qp_lq", passed + a_in + lq_in, passed + [0, 1])
        # a Switch again: HPIPM is evaluated only when the active-set answer is not certified
        z, primal, dual, second_, source = ca.Function.if_else(
            "mpc_step_qp_solve", keep_lq, hpipm_hard if iterations else hpipm)(
            use_lq, z_lq, primal_lq, dual_lq, *data, *lq_args)
        source = ca.if_else(ca.logic_and(use_lq, interior), 3, source)  # the interior-point phase answered
        return self._finish(ins, names, Xw, Uw, targets, u_ref, z, primal, dual, second_, source, x_of, u_of, P,
                            alive)

    def _masked_linearization(self) -> ca.Function:
        """The OCP's stage linearisation with the rotors' ``alive`` mask (n) applied to B's columns inside the
        stage Function (a failed rotor is no authority): no product over the mapped (nx, n N) result."""
        f = self.ocp.stage_linearization
        x, u = ca.SX.sym("x", self.nx), ca.SX.sym("u_normalised", self.nu)
        wind, dist, alive = ca.SX.sym("wind", 3), ca.SX.sym("disturbance", 6), ca.SX.sym("alive", self.nu)
        x_next, A, B = f(x, u, wind, dist)
        return ca.Function("mpc_stage_linearization_masked", [x, u, wind, dist, alive],
                           [x_next, A, B * ca.repmat(alive.T, self.nx, 1)],
                           ["x", "u_normalised", "wind", "disturbance", "alive"], ["x_next", "A", "B"], {"cse": True})

    def _finish(self, ins: list[ca.MX], names: list[str], Xw: ca.MX, Uw: ca.MX, targets: ca.MX, u_ref: ca.MX,
                z: ca.MX, primal: ca.MX, dual: ca.MX, second: ca.MX, source: ca.MX, x_of: list[int | None],
                u_of: list[int], P: ca.MX, alive: ca.MX) -> ca.Function:
        """Step 7 of :meth:`build_function`: the full step from the QP's answer ``z`` (``second``: HPIPM's robust
        mode ran; ``source``: 0 HPIPM's answer, 1 the active-set solver's, 2 HPIPM's polished by it, 3 the
        Riccati solver's interior-point phase polished by its active-set method), its cost (``P``: the terminal
        weight) and ``info``; the Function. A failed rotor's input (``alive`` 0) is exactly zero."""
        ocp, N, nx, nu = self.ocp, self.N, self.nx, self.nu
        nv = int(z.numel())
        # ---------------------------------------------------------------- 7. the full step and its cost
        zp = ca.vertcat(z, 0)
        zero = int(nv)
        dX_idx = [zero] * nx + [x_of[k] + i for k in range(1, N + 1) for i in range(nx)]  # type: ignore[operator]
        dU_idx = [u_of[k] + i for k in range(N) for i in range(nu)]
        X_new = ca.vec(Xw.T) + zp[dX_idx]
        U_new = (ca.vec(Uw.T) + zp[dU_idx]) * ca.repmat(alive, N, 1)
        e = ca.reshape(X_new, nx, N + 1).T - targets
        du = ca.reshape(U_new, nu, N).T - u_ref
        cost = ca.sum1(ca.mtimes(e[0:N, :] ** 2, ca.DM(ocp.Q))) + ca.sum1(ca.mtimes(du**2, ca.DM(ocp.R))) \
            + ca.mtimes([e[N, :], P, e[N, :].T])
        finite = ca.fabs(ca.sum1(z) + cost) < ca.inf
        info = ca.vertcat(primal, dual, cost, finite, second, source)
        return ca.Function("mpc_step", ins, [X_new, U_new, info], names, ["X", "U", "info"])

    @staticmethod
    def _certificate(spH: ca.Sparsity, spA: ca.Sparsity, args: list[ca.MX], inequality: ca.DM) -> ca.Function:
        """(z, lam_a, lam_x, g, a nonzeros, lba, uba, lbx, ubx, h nonzeros) -> (primal residual, dual residual): the KKT
        certificate of a QP answer with its multipliers (CasADi's convention: lam > 0 at an upper bound, < 0 at a
        lower one; H z + g + A' lam_a + lam_x = 0), in the QP's own units."""
        g, a_nz, lba, uba, lbx, ubx, h_nz = args
        nv, na = spA.size2(), spA.size1()
        z, lam_a, lam_x = ca.MX.sym("z", nv), ca.MX.sym("lam_a", na), ca.MX.sym("lam_x", nv)
        a, H = ca.MX(spA, a_nz), ca.MX(spH, h_nz)
        # (each term its own reduction, and a' lam_a as the row lam_a' a: no copy or transpose of A in C)
        Az = ca.mtimes(a, z)
        primal = ca.fmax(ca.fmax(ca.mmax(lba - Az), ca.mmax(Az - uba)),
                         ca.fmax(ca.mmax(lbx - z), ca.mmax(z - ubx)))
        stat = ca.mtimes(H, z) + g + ca.mtimes(lam_a.T, a).T + lam_x
        comp_x = ca.fmax(lam_x, 0) * (ubx - z) + ca.fmax(-lam_x, 0) * (z - lbx)  # one factor is 0 in each
        comp_a = inequality * (ca.fmax(lam_a, 0) * (uba - Az) + ca.fmax(-lam_a, 0) * (Az - lba))
        dual = ca.fmax(ca.mmax(ca.fabs(stat)), ca.fmax(ca.mmax(comp_x), ca.mmax(comp_a)))
        return ca.Function("mpc_step_qp_certificate", [z, lam_a, lam_x, *args], [primal, dual])

    @staticmethod
    def _certified_qp(name: str, mode: str, mu0: float, limit: int, tol: float, spH: ca.Sparsity, spA: ca.Sparsity,
                      args: list[ca.MX], certificate: ca.Function, structure: dict[str, Any]) -> ca.Function:
        """(g, a nonzeros, lba, uba, lbx, ubx, h nonzeros) -> (z, primal residual, dual residual): HPIPM with ``mode``,
        ``mu0`` and iteration ``limit``, and the KKT ``certificate`` (:meth:`_certificate`) of its answer."""
        use_private_hpipm_plugin()
        conic = ca.conic(name + "_hpipm", "hpipm", {"h": spH, "a": spA}, {
            "N": structure["N"], "nx": structure["nx"], "nu": structure["nu"], "ng": structure["ng"],
            "inf": _HPIPM_INF, "error_on_fail": False,
            "hpipm": {"mode": mode, "iter_max": limit, "mu0": mu0, "res_g_max": tol, "res_b_max": tol,
                      "res_d_max": tol, "res_m_max": tol},
        })
        g, a_nz, lba, uba, lbx, ubx, h_nz = args
        sol = conic(h=ca.MX(spH, h_nz), g=g, a=ca.MX(spA, a_nz), lba=lba, uba=uba, lbx=lbx, ubx=ubx)
        # every output is requested: CasADi 3.8's hpipm interface writes them all (a NULL output crashes)
        z, lam_a, lam_x, qp_cost = sol["x"], sol["lam_a"], sol["lam_x"], sol["cost"]
        primal, dual = certificate(z, lam_a, lam_x, *args)
        return ca.Function(name, args, [z, primal + 0 * qp_cost, dual])

    # ------------------------------------------------------------------ running
    def reset(self) -> None:
        """Nothing to forget: the plan lives in the NMPC and is passed in with every step."""

    def step(self, t: float, x0: np.ndarray, disturbance: np.ndarray, wind: np.ndarray,
             u_previous: np.ndarray | None, plan: Any, refs: np.ndarray | None = None,
             acc: np.ndarray | None = None, iterations: int | None = None) -> StepSolution:
        """One compiled call (or up to ``max_iterations`` SQP steps, each re-linearised at the last iterate)
        from the measured state ``x0`` (13 quaternion or 12 Euler; checked finite by the caller).

        ``plan`` is the previous usable plan (attributes ``t0``, ``X`` (N+1, 12), ``U`` (N, n) normalised) or
        None; ``refs``/``acc`` are the reference samples (N+1, 12)/(N+1, 3) when :attr:`external_reference`;
        ``iterations`` overrides ``max_iterations`` (the NMPC's re-seeded recovery step).
        """
        sc = self.scalars_in
        sc[0] = t
        sc[1] = 0.0 if u_previous is None else 1.0
        if u_previous is not None:
            np.copyto(self.u_prev_in, u_previous)
        if plan is None:
            sc[2] = 0.0
        else:
            sc[2], sc[3] = 1.0, plan.t0
            np.copyto(self.plan_X_in, plan.X.reshape(-1))
            np.copyto(self.plan_U_in, plan.U.reshape(-1))
        motor = self.ocp.n_motor
        core = x0.size - motor  # 13 quaternion or 12 Euler states, then the motor estimate (motor model)
        if core == N_QUATERNION_STATES:
            sc[4] = 1.0
            self.x0_in[:core] = x0[:core]
        else:
            sc[4] = 0.0
            self.x0_in[:N_EULER_STATES] = x0[:N_EULER_STATES]
            self.x0_in[N_EULER_STATES] = 0.0
        self.x0_in[N_QUATERNION_STATES:] = x0[core:]
        np.copyto(self.dist_in, disturbance)
        np.copyto(self.wind_in, wind)
        if self.external_reference:
            np.copyto(self.refs_in, np.asarray(refs, dtype=float).reshape(-1))
            np.copyto(self.acc_in, np.asarray(acc, dtype=float).reshape(-1))
        solver_time = 0.0
        U_last: np.ndarray | None = None
        limit = self.max_iterations if iterations is None else int(iterations)
        for iteration in range(limit):
            self.info_out[3] = 0.0  # "not finite" unless the call writes its outputs
            start = time.perf_counter()
            self._trigger()
            solver_time += time.perf_counter() - start
            if self._buffer.ret():  # the evaluation failed (e.g. the uncompiled plugin raised)
                self.info_out[:] = (math.nan, math.nan, math.nan, 0.0, 0.0, 0.0)
            status, raw = self.status_of(self.info_out)
            if not status.usable or iteration + 1 == limit:
                break
            U_now = self.U_out.reshape(self.N, self.nu)
            if U_last is not None and np.max(np.abs(U_now - U_last)) < self.tolerance:
                break
            U_last = U_now.copy()
            # the next SQP iterate: linearise at this one (a plan of "now", so not shifted)
            sc[2], sc[3] = 1.0, t
            np.copyto(self.plan_X_in, self.X_out)
            np.copyto(self.plan_U_in, self.U_out)
        info = self.info_out
        return StepSolution(self.X_out.reshape(self.N + 1, self.nx).copy(), self.U_out.reshape(self.N, self.nu).copy(),
                            status, raw, float(info[2]), float(info[0]), float(info[1]), solver_time,
                            iteration + 1)

    def status_of(self, info: np.ndarray) -> tuple[MPCStatus, str]:
        """The status of one QP from the step's ``info`` output (table in :mod:`controllers.mpc.results`)."""
        primal, dual, _, finite, second, source = (float(v) for v in info)
        hpipm = f"hpipm ({HPIPM_RETRY[0]} mode)" if second > 0.5 else "hpipm"
        attempt = ("riccati active set" if 0.5 < source < 1.5 else
                   "riccati interior point + active-set polish" if source > 2.5 else
                   f"{hpipm} + active-set polish" if source > 1.5 else hpipm)
        if finite < 0.5 or not (math.isfinite(primal) and math.isfinite(dual)):
            return MPCStatus.NUMERICAL_ERROR, f"{attempt}: non-finite QP solution"
        if primal > self.certificate_tolerance:
            return MPCStatus.INFEASIBLE, f"{attempt}: primal residual {primal:.1e}"
        if dual > self.certificate_tolerance:
            return MPCStatus.MAX_ITERATIONS, f"{attempt}: dual residual {dual:.1e}"
        return MPCStatus.SUCCESS, f"{attempt}: KKT certified"
