"""The NMPC step's pieces that grow with N, each against its previous form in the same run (by hand:
``python bench/bench_riccati.py [--horizons 20,80] [--rounds 5]``).

For the default Hexa X with motor states (18 states, 6 inputs; ``--no-motor-model``: 12 states), linearised at
hover over the figure-eight's OCP (``NMPC(...).ocp``):

* **Riccati solve** (``riccati.c`` through :func:`controllers.mpc.riccati.lq_source`, one QP without active
  bounds): with the stage Jacobians' structural pattern (``TrackingOCP.jacobian_pattern``: the products skip
  the entries of A_k and B_k that are exact zeros) against the same code without it (every entry). The answers
  must be equal bit for bit (the terms skipped are exact zeros).
* **Stage linearisation** (the mapped RK4 step and its Jacobians, compiled): reverse mode in [x, u] (the OCP's
  ``stage_linearization``) against CasADi's default choice (forward sweeps over the columns, the form before),
  with the number of operations per stage and the largest difference between the two (rounding).

Each timing is the best over ``--rounds`` interleaved rounds of the mean over 200 buffered calls (no Python
around the call but CasADi's buffer trigger). Prints a markdown table with the ratios new / old.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from controllers.mpc import NMPC  # noqa: E402
from controllers.mpc.riccati import lq_function, lq_source, patch_lq  # noqa: E402
from mrctrl import airframes  # noqa: E402
from mrctrl.codegen import compile_function  # noqa: E402
from mrctrl.references import FigureEight  # noqa: E402


def _buffered(f: ca.Function, args: list[np.ndarray], n_out: int) -> tuple[Any, list[np.ndarray]]:
    """A trigger of ``f`` on ``args`` (kept alive with it) and its output arrays."""
    buf, trigger = f.buffer()
    keep = [np.ascontiguousarray(a, dtype=float).ravel(order="F") for a in args]
    outs = [np.zeros(f.nnz_out(i)) for i in range(n_out)]
    for i, a in enumerate(keep):
        buf.set_arg(i, memoryview(a))
    for i, a in enumerate(outs):
        buf.set_res(i, memoryview(a))
    return (f, buf, trigger, keep), outs


def _mean_call(handle: Any, calls: int = 200) -> float:
    trigger = handle[2]
    start = time.perf_counter()
    for _ in range(calls):
        trigger()
    return (time.perf_counter() - start) / calls


def _problem(N: int, motor_model: bool) -> tuple[Any, list[np.ndarray]]:
    """The OCP and the Riccati solve's arguments at hover (defects, gradients small and random, wide bounds)."""
    nmpc = NMPC(airframes.hexa_x(), horizon=N, reference=FigureEight(), motor_model=motor_model)
    ocp = nmpc.ocp
    xh = ocp.hover_state()
    _, A, B = (np.array(v) for v in ocp.stage_linearization(xh, ocp.u_hover_n, np.zeros(3), np.zeros(6)))
    rng = np.random.default_rng(0)
    nx, nw = ocp.nx, ocp.nu
    As = np.hstack([A * (1 + 0.01 * rng.standard_normal(A.shape)) for _ in range(N)])  # zeros stay zeros
    args = [As, np.hstack([B] * N), 1e-3 * rng.standard_normal((nx, N)), 1e-2 * rng.standard_normal((nx, N)),
            1e-2 * rng.standard_normal((nw, N)), -np.ones((nw, N)), np.ones((nw, N)), np.zeros((nw, N)),
            np.array([6.0]), ocp.P]
    return ocp, args


def bench_riccati(ocp: Any, args: list[np.ndarray], rounds: int) -> dict[str, Any]:
    N, nw = ocp.N, ocp.nu
    a_pat, b_pat = ocp.jacobian_pattern
    handles = {}
    for name, patterns in (("dense", {}), ("pattern", {"a_pattern": a_pat, "b_pattern": b_pat})):
        src = lq_source(N, ocp.Q, ocp.R, 6, interior_point=30, **patterns)
        f = compile_function(lq_function(N, ocp.Q, ocp.R, 6, placeholder=True),
                             patch=lambda s, src=src: patch_lq(s, src))
        handles[name] = _buffered(f, args, 5)
    best = {name: np.inf for name in handles}
    for _ in range(rounds):
        for name, (h, _) in handles.items():
            best[name] = min(best[name], _mean_call(h))
    outs = {name: [o.copy() for o in h[1]] for name, h in handles.items()}
    same = all(np.array_equal(a, b) for a, b in zip(outs["dense"], outs["pattern"], strict=True))
    ok = outs["pattern"][4][0] == 1.0
    return {"old": best["dense"], "new": best["pattern"], "bitwise": same and ok,
            "nnz": (int(a_pat.sum()), int(b_pat.sum())), "nw": nw}


def bench_linearisation(ocp: Any, rounds: int) -> dict[str, Any]:
    N, nx, nu = ocp.N, ocp.nx, ocp.nu
    x, v = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    wind, dist = ca.SX.sym("wind", 3), ca.SX.sym("disturbance", 6)
    y = ocp.rk4(x, v * ocp.u_scale, wind, dist)
    forward = ca.Function("bench_lin_forward", [x, v, wind, dist],
                          [y, ca.densify(ca.jacobian(y, x)), ca.densify(ca.jacobian(y, v))], {"cse": True})
    fns = {"old": forward, "new": ocp.stage_linearization}
    X = np.tile(ocp.hover_state()[:, None], (1, N))
    U = np.tile(ocp.u_hover_n[:, None], (1, N))
    handles, ops = {}, {}
    for name, f in fns.items():
        ops[name] = f.n_instructions()
        mapped = compile_function(f.map(N, [False, False, True, True], [False, False, False]))
        handles[name] = _buffered(mapped, [X, U, np.zeros(3), np.zeros(6)], 3)
    best = {name: np.inf for name in handles}
    for _ in range(rounds):
        for name, (h, _) in handles.items():
            best[name] = min(best[name], _mean_call(h))
    diff = max(float(np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(a))))
               for a, b in zip(handles["old"][1], handles["new"][1], strict=True))
    return {"old": best["old"], "new": best["new"], "ops": ops, "diff": diff}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--horizons", default="20,80")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--no-motor-model", action="store_true")
    a = p.parse_args(argv)
    rows = []
    for N in (int(s) for s in a.horizons.split(",") if s):
        ocp, args = _problem(N, not a.no_motor_model)
        r, lin = bench_riccati(ocp, args, a.rounds), bench_linearisation(ocp, a.rounds)
        rows.append(f"| {N} | {ocp.nx} | {1e6 * r['old']:.1f} | {1e6 * r['new']:.1f} | {r['new'] / r['old']:.2f} | "
                    f"{'yes' if r['bitwise'] else 'NO'} | {1e6 * lin['old']:.1f} | {1e6 * lin['new']:.1f} | "
                    f"{lin['new'] / lin['old']:.2f} | {lin['ops']['old']} -> {lin['ops']['new']} | {lin['diff']:.1e} |")
    print("| N | states | Riccati solve, every entry [us] | with the Jacobians' pattern [us] | ratio | bit for bit | "
          "linearisation, forward [us] | reverse [us] | ratio | operations per stage | largest difference |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    print(f"\n{platform.machine()}, Python {platform.python_version()}, casadi {ca.__version__}, "
          f"{time.strftime('%Y-%m-%d %H:%M')}, best of {a.rounds} interleaved rounds of 200 calls")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
