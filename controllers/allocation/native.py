"""The fast path of redundant and unique layouts as one compiled C call (issue 12, item 4; unique layouts and the
form embedded in compiled closed loops: issue 22, items 3 and 4).

Unique layouts (rank r = k working rotors: tilted hexarotors, quadrotors, a hexarotor after a loss) take the same
call: L1's optimum is unique there (stage A is the exact command itself, L2 never runs), and the call replaces the
CasADi/DAQP QP in wrench coordinates, which cost 3.0x numpy pinv + clip per call at 6 rotors (1.5x now).
Compiled closed loops embed it: :func:`native_placeholder` in the loop's graph, :func:`patch_native` on its
generated C, so that a compiled loop answers as :meth:`.qp.QPAllocator.allocate` does, bit for bit.

On redundant layouts (k working rotors, rank r < k) an unattainable request cost the CasADi fast path two DAQP QPs
(L1, L2 of :mod:`.exact`), both cold started: DAQP adds the ~k - 3 active limits one per iteration (34 iterations
at 32 rotors, 21x numpy pinv + clip per call); and the glue around them, evaluated by CasADi's virtual machine,
grows with k (attainable requests 4.3x at 32 rotors). ``native.c`` computes the whole call in C -- the same
conditioning of the request, bounds (slew limits included), closed-form command x_S, clipping, achieved wrench,
certificate (the natural residual of the least-squares box QP at the clipped command), bound violation and
attainment error as :meth:`.backends.CasadiDaqpBackend._pre` / ``_post`` -- and, when x_S is outside the limits,
solves the same lexicographic problem directly:

* L1 (least squares in the box) by a bounded-variable Lawson-Hanson active-set method started with every rotor at
  the limit on the side of the clipped x_S (computed from the request alone: no answer depends on earlier calls).
  Its free columns stay linearly independent, so at most r = 6 rotors are ever free and every subproblem is a
  least squares of at most 6 columns (Householder QR of the columns of U'A_w, never the normal equations).
* stage A (L1 met the request to 1e-12: the command closest to the preferred one that meets it) or L2 (the
  tie-break: among L1's optima the command closest to the preferred one) by a semismooth Newton method on the r
  multipliers of the projection ``min 0.5 |x - x_pref|^2 s.t. Q'x = d, lb <= x <= ub``: x(lam) = clip(x_pref -
  Q lam) satisfies every optimality condition but Q'x = d by construction, so the answer is certified by that
  residual alone (1e-14 relative, 1e-12 when no step improves on it). L2 runs only over the rotors whose L1
  gradient vanishes (every other rotor is at the same limit in every L1 optimum), and not at all when their
  columns are independent (then L1's optimum is unique: most saturated requests).

The C function reports when it has no certified answer (iteration limits, dependent columns, a projection that does
not converge, e.g. an infeasible stage A, requests attained only within the attainment tolerance, non-finite
input): then the Function evaluates the CasADi/DAQP path exactly as before (a conditional branch, not run
otherwise). Its answers go through the same acceptance test in :class:`.qp.QPAllocator` (certificate <=
kkt_tolerance, violation <= feasibility_tolerance, else the BVLS recovery).

The C source is compiled once per (n, k, r, slew) through :func:`mrctrl.codegen.compile_function` (the generated
code of a placeholder Function with the same signature, its body replaced: cached like every compiled Function);
the layout's matrices are a constant input, so one library serves every layout of that size. Without a C compiler
(or with ``MRCTRL_NO_COMPILE``) :func:`native_function` returns None and the fast path keeps the CasADi/DAQP path
only (the same answers to 1e-9 of hover, slower). The Function with the C call cannot be generated into other C
code: :attr:`.backends.CasadiDaqpBackend.portable_function` is the one without it (C export, compiled loops).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np

from mrctrl.codegen import compile_function, replace_generated_body

NATIVE_MAX_ROTORS: int = 64
"""Layouts with more working rotors keep the CasADi/DAQP path (the C code keeps its work arrays on the stack)."""

NATIVE_MAX_RANK: int = 6

_SOURCE = Path(__file__).with_name("native.c")
_HOOK = "return casadi_f0(arg, res, iw, w, mem);"


def native_source() -> str:
    """The C source of the native allocation (``native.c``; compile with N, K, R and SLEW defined)."""
    return _SOURCE.read_text()


def solver_data(M: np.ndarray, Q: np.ndarray, x_pref: np.ndarray, T: np.ndarray, tolerance: float) -> np.ndarray:
    """The data of the solver part: M (r x k), Q (k x r), x_pref (k), T (r x r) column-major, then the attainment
    tolerance (scaled)."""
    return np.concatenate([np.ravel(M, order="F"), np.ravel(Q, order="F"), np.ravel(x_pref), np.ravel(T, order="F"),
                           [float(tolerance)]])


def data_size(n: int, k: int, r: int) -> int:
    """The length of the data input of :func:`native_function` (see ``native.c``)."""
    return 8 + 5 * n + k + 6 * r + k + k * r + 6 * n + 6 + 6 * n + n + 6 * n + 6 + (2 * r * k + k + r * r + 1)


def native_name(n: int, k: int, r: int, slew: bool) -> str:
    """The name of the native allocation's Function for these sizes (also its placeholder's)."""
    return f"mrctrl_native_n{n}_k{k}_r{r}" + ("_slew" if slew else "")


def native_placeholder(n: int, k: int, r: int, slew: bool) -> ca.Function:
    """A Function with the signature of :func:`native_function` whose output is zeros (so ``ok`` = 0: evaluated
    as it is, the caller takes the CasADi/DAQP path). :func:`patch_native` replaces its body in generated C by
    the native solver: how the allocation is embedded in other generated code (compiled closed loops)."""
    args = [ca.SX.sym("wrench", 6)] + ([ca.SX.sym("previous", n)] if slew else []) + [
        ca.SX.sym("data", data_size(n, k, r))]
    names = ["wrench"] + (["previous"] if slew else []) + ["data"]
    return ca.Function(native_name(n, k, r, slew), args, [ca.SX.zeros(n + 16)], names, ["out"])


def _defines(n: int, k: int, r: int, slew: bool) -> str:
    return f"#define N {n}\n#define K {k}\n#define R {r}\n#define SLEW {int(slew)}\n"


def _call(slew: bool) -> str:
    data = "arg[2]" if slew else "arg[1]"
    return (f"if (!arg[0] || !{data} || !res[0]{' || !arg[1]' if slew else ''}) return 1;\n"
            f"  return mrctrl_native_call(arg[0], {'arg[1]' if slew else '0'}, {data}, res[0]);")


def patch_native(code: str, n: int, k: int, r: int, slew: bool) -> str:
    """Generated C in which the placeholder of :func:`native_placeholder` is called, with its body replaced by
    the native solver (``native.c`` inserted before it, its size macros undefined after it). Code without the
    placeholder is returned as it is; RuntimeError if the source file is missing or the code has another form."""
    name = native_name(n, k, r, slew)
    if name not in code:
        return code
    prelude = (_defines(n, k, r, slew) + native_source() + "\n#undef N\n#undef K\n#undef R\n#undef SLEW\n")
    body = "\n  (void) iw; (void) w; (void) mem;\n  " + _call(slew)
    return replace_generated_body(code, name, body, prelude, "patch_native")


@lru_cache(maxsize=64)
def native_function(n: int, k: int, r: int, slew: bool) -> ca.Function | None:
    """The compiled allocation for n rotors, k of them working, rank r: (wrench (6)[, previous (n)], data) ->
    out (n + 16) = the fast Function's out (n + 15), then ok (1: certified answer; 0: run the CasADi Function).
    None when it cannot be compiled or the sizes are outside what it handles (0 < r <= k <= n,
    k <= :data:`NATIVE_MAX_ROTORS`, r <= :data:`NATIVE_MAX_RANK`)."""
    if not native_sizes(n, k, r):
        return None
    placeholder = native_placeholder(n, k, r, slew)
    try:
        source = _SOURCE.read_text()
    except OSError:  # an installation without the package data: the CasADi/DAQP path only
        return None

    def patch(code: str) -> str:
        if _HOOK not in code or "#include <math.h>" not in code:
            raise RuntimeError("unexpected CasADi generated code: the native allocation solver cannot be inserted")
        code = code.replace("#include <math.h>", f"#include <math.h>\n{_defines(n, k, r, slew)}{source}", 1)
        return code.replace(_HOOK, _call(slew))

    try:
        compiled = compile_function(placeholder, patch=patch)
    except RuntimeError:
        return None
    if compiled is placeholder:  # not compiled (no compiler, MRCTRL_NO_COMPILE, a failed build): not usable
        return None
    return compiled


def native_sizes(n: int, k: int, r: int) -> bool:
    """Whether the native solver handles n rotors, k working, rank r (0 < r <= k <= n, k <=
    :data:`NATIVE_MAX_ROTORS`, r <= :data:`NATIVE_MAX_RANK`)."""
    return 0 < r <= k <= n and k <= NATIVE_MAX_ROTORS and r <= NATIVE_MAX_RANK
