"""NMPC per-step solve time on the hexarotor figure-eight: the fast configuration (real-time iteration)
against plain warm-started IPOPT, sqpmethod + HPIPM, fatrop and do-mpc (if importable) on the same problem,
in the same run, with the tracking RMSE to show that all solve the same problem.

Problem (identical for every solver): the paper's Hexa X, N = 20 shooting intervals of dt = 0.05 s (RK4),
the tracking cost of :mod:`controllers.mpc.ocp` with the targets of :mod:`controllers.mpc.target`, inputs
omega^2 within the rotor limits (idle speed 10 %); closed loop at 50 Hz (control period 20 ms) over the
1 kHz plant in moderate Dryden turbulence (the same seeded realisation for every solver), each controller
with the disturbance observer feeding its disturbance parameter, same initial state.

    python bench/bench_mpc.py [--duration 12] [--solvers fast,ipopt,sqp,fatrop,do-mpc] [--readme FILE]

do-mpc is the optional ``bench`` extra (``pip install do-mpc``); it is skipped, and says so, when absent.
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from controllers.mpc import NMPC  # noqa: E402
from controllers.tracking import compute_metrics  # noqa: E402
from mrctrl import airframes  # noqa: E402
from mrctrl.conventions import quaternion_state_to_euler_state  # noqa: E402
from mrctrl.references import FigureEight  # noqa: E402
from mrctrl.simulation import simulate  # noqa: E402
from mrctrl.wind import parse_wind_spec  # noqa: E402

PERIOD = 0.02
HORIZON, DT = 20, 0.05
GUST, SEED = "dryden:moderate", 1


@dataclass(frozen=True)
class _Step:
    omega_squared: np.ndarray
    solve_time: float
    status: str
    fallback: bool


class DoMPCController:
    """do-mpc (defaults: IPOPT on its own NLP, warm start from its previous solution) on the identical
    problem: discrete-time model = the same ``mpc_step`` Function, the same cost, bounds and targets."""

    def __init__(self, reference: Any) -> None:
        import casadi as ca

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # optional do-mpc features (ONNX, opcua, torch)
            import do_mpc

        self.twin = NMPC(airframes.default(), horizon=HORIZON, dt=DT, reference=reference, solver="fast",
                         control_period=PERIOD, observer=True)  # supplies the OCP, the targets, the observer
        ocp = self.twin.ocp
        self.ocp = ocp
        model = do_mpc.model.Model("discrete", "SX")
        x = model.set_variable("_x", "x", (ocp.nx, 1))
        u = model.set_variable("_u", "u", (ocp.nu, 1))
        ref = model.set_variable("_tvp", "ref", (ocp.nx, 1))
        u_ref = model.set_variable("_tvp", "u_ref", (ocp.nu, 1))
        dist = model.set_variable("_tvp", "d", (6, 1))
        model.set_rhs("x", ocp.step(x, u, ca.DM.zeros(3), dist))
        model.setup()
        mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = HORIZON
        mpc.settings.t_step = DT
        mpc.settings.store_full_solution = False
        mpc.settings.nlpsol_opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False}
        e = x - ref
        du = u - u_ref
        Q, R, P = ca.DM(ocp.Q), ca.DM(ocp.R), ca.DM(ocp.P)
        mpc.set_objective(lterm=ca.dot(Q * e, e) + ca.dot(R * du, du), mterm=ca.mtimes([e.T, P, e]))
        mpc.set_rterm(u=0.0)
        mpc.bounds["lower", "_u", "u"] = ocp.bounds.u_lower
        mpc.bounds["upper", "_u", "u"] = ocp.bounds.u_upper
        template = mpc.get_tvp_template()
        self._t = 0.0
        self._d = np.zeros(6)
        self._last_u: np.ndarray | None = None

        def tvp_fun(_t_now: float) -> Any:
            targets, u_targets = self.twin.target_trajectory(self._t, self._d)
            u_targets = u_targets / ocp.u_scale
            for k in range(HORIZON + 1):
                template["_tvp", k, "ref"] = targets[k]
                template["_tvp", k, "u_ref"] = u_targets[min(k, HORIZON - 1)]
                template["_tvp", k, "d"] = self._d
            return template

        mpc.set_tvp_fun(tvp_fun)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)  # raised inside do-mpc's own set-up code
            mpc.setup()
        mpc.x0 = np.zeros(ocp.nx)
        mpc.u0 = ocp.u_hover_n
        mpc.set_initial_guess()
        self.mpc = mpc
        self.period = PERIOD

    def step(self, t: float, state: np.ndarray) -> _Step:
        start = time.perf_counter()
        self._t = float(t)
        assert self.twin.observer is not None
        self._d = self.twin.observer.update(t, state, self._last_u)
        x = quaternion_state_to_euler_state(np.asarray(state, dtype=float))
        u = np.array(self.mpc.make_step(x)).ravel()
        stats = self.mpc.solver_stats
        ok = bool(stats.get("success", True))
        command = np.clip(u * self.ocp.u_scale, *self.ocp.airframe.rotor_limits())
        self._last_u = command
        return _Step(command, time.perf_counter() - start, str(stats.get("return_status", "")), not ok)


def run(solver: str, duration: float) -> dict[str, Any]:
    af = airframes.default()
    reference = FigureEight()
    t0 = time.perf_counter()
    if solver == "do-mpc":
        controller: Any = DoMPCController(reference)
    else:
        controller = NMPC(af, horizon=HORIZON, dt=DT, reference=reference, solver=solver, control_period=PERIOD,
                          observer=True)
    build = time.perf_counter() - t0
    sim = simulate(af, duration, x0=reference.initial_state(), controller=controller,
                   wind=parse_wind_spec(GUST, SEED))
    sample = reference.sample(sim.t)
    metrics, _, _, solve = compute_metrics(sim, np.asarray(sample.position), np.asarray(sample.euler), PERIOD)
    return {"solver": solver, "build_s": build, "solve": solve, "metrics": metrics}


def table(rows: list[dict[str, Any]]) -> str:
    ipopt = next((r for r in rows if r["solver"] == "ipopt"), None)
    ref = float(np.median(ipopt["solve"])) if ipopt else math.nan
    lines = ["| solver | build [s] | median [ms] | p95 [ms] | p99 [ms] | max [ms] | median / IPOPT | "
             "misses (> 20 ms) | fallbacks | pos. RMSE [mm] | max pos. err. [mm] |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        s = r["solve"] * 1e3
        m = r["metrics"]
        med = float(np.median(s))
        lines.append(
            f"| {r['solver']} | {r['build_s']:.2f} | {med:.2f} | {np.percentile(s, 95):.2f} | "
            f"{np.percentile(s, 99):.2f} | {s.max():.2f} | {med / (ref * 1e3):.3f} | {m.deadline_misses} | "
            f"{m.fallbacks} | {m.position_rmse * 1e3:.3f} | {m.max_position_error * 1e3:.3f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--duration", type=float, default=12.0, help="closed-loop time [s] (default 12: 600 steps)")
    p.add_argument("--solvers", default="fast,ipopt,sqp,fatrop,do-mpc", help="comma-separated")
    p.add_argument("--readme", default=None, help="write the results into this Markdown file")
    args = p.parse_args(argv)
    rows = []
    for name in args.solvers.split(","):
        if name == "do-mpc":
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", UserWarning)
                    import do_mpc  # noqa: F401
            except ImportError:
                print("do-mpc not installed (pip install do-mpc, the optional 'bench' extra): skipped")
                continue
        print(f"running {name} ...", flush=True)
        rows.append(run(name, args.duration))
    text = table(rows)
    print(text)
    fast = next((r for r in rows if r["solver"] == "fast"), None)
    ipopt = next((r for r in rows if r["solver"] == "ipopt"), None)
    verdict = ""
    if fast and ipopt:
        ratio = np.median(fast["solve"]) / np.median(ipopt["solve"])
        p99 = np.percentile(fast["solve"], 99)
        rmse_f, rmse_i = fast["metrics"].position_rmse, ipopt["metrics"].position_rmse
        verdict = (f"Targets: fast / IPOPT median = {ratio:.3f} (<= 0.1); fast p99 = {p99 * 1e3:.2f} ms (< 20 ms); "
                   f"position RMSE fast {rmse_f * 1e3:.4f} mm vs IPOPT {rmse_i * 1e3:.4f} mm (ratio "
                   f"{rmse_f / rmse_i:.5f}, a difference of {(rmse_f - rmse_i) * 1e6:+.2f} um: equal within "
                   f"{abs(rmse_f / rmse_i - 1) * 100:.2g} %, the one-QP-per-step iterate tracks like the converged "
                   "solution).")
        print(verdict)
    if args.readme:
        env = (f"{platform.processor() or platform.machine()}, {platform.python_version()}, run "
               f"{time.strftime('%Y-%m-%d %H:%M')}, {args.duration:g} s closed loop ({int(args.duration / PERIOD)} "
               "steps)")
        Path(args.readme).write_text(README_TEMPLATE.format(table=text, verdict=verdict, env=env))
        print(f"wrote {args.readme}")
    return 0


README_TEMPLATE = """# NMPC benchmark (`bench/bench_mpc.py`)

Per-step solve time of the NMPC on the hexarotor figure-eight, N = 20, dt = 0.05 s, 50 Hz closed loop over
the 1 kHz plant in moderate Dryden turbulence (one seeded realisation for all), each controller with the
disturbance observer; every solver on the identical problem (same model Function, cost, targets, bounds,
initial state, wind) in the same run. Times are wall times of the whole controller step (measurement conversion,
warm start, solver, result). {env}.

{table}

{verdict}

* **fast**: real-time iteration - one Gauss-Newton SQP step per control step: the N shooting intervals are
  linearised by one compiled (C, cached by `mrctrl.codegen`) CasADi Function called through
  `Function.buffer()`, condensed into a dense 120-variable QP by an O(N^2) recursion, and solved by DAQP
  (exact dual active set) warm-started with the previous active set.
* **ipopt**: CasADi `nlpsol` IPOPT, exact Hessian, primal warm start from the shifted plan (the reference).
* **sqp**: CasADi `sqpmethod` + HPIPM with the OCP structure, Gauss-Newton Hessian (`hess_lag`), primal and
  dual warm start.
* **fatrop**: CasADi `nlpsol` fatrop, automatic structure detection.
* **do-mpc**: do-mpc 5 defaults (IPOPT on its own multiple-shooting NLP, warm start from its previous
  solution, not shifted) on the same discrete-time model Function, cost and bounds; the targets are its
  time-varying parameters.

The machine is shared and noisy (absolute times move by 30 % between runs); compare ratios within one run.
Run `python bench/bench_mpc.py --readme FILE` to regenerate this fragment.
"""

if __name__ == "__main__":
    sys.exit(main())
