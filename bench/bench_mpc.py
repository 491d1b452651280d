"""NMPC per-step solve time on the hexarotor figure-eight: the fast configuration (the compiled structured
real-time iteration) against the dense RTI from Python, plain warm-started IPOPT, sqpmethod + HPIPM, fatrop
and do-mpc (if importable) on the same problem, in the same run, with the tracking RMSE to show that all
solve the same problem; then the horizon scaling (N = 10 / 20 / 40 / 80) in interleaved rounds and where the
fast step's time goes.

Problem (identical for every solver): the paper's Hexa X, N = 20 shooting intervals of dt = 0.05 s (RK4),
the tracking cost of :mod:`controllers.mpc.ocp` with the targets of :mod:`controllers.targets`, inputs
omega^2 within the rotor limits (idle speed 10 %); closed loop at 50 Hz (control period 20 ms) over the
1 kHz plant in moderate Dryden turbulence (the same seeded realisation for every solver), each controller
with the disturbance observer feeding its disturbance parameter, same initial state.

    python bench/bench_mpc.py [--duration 12] [--solvers fast,rti-dense,ipopt,sqp,fatrop,do-mpc]
                              [--horizons 10,20,40,80] [--rounds 3] [--scaling-duration 4] [--readme FILE]

``--horizons ''`` skips the scaling study, ``--solvers ''`` the comparison at N = 20. do-mpc is the optional
``bench`` extra (``pip install do-mpc``); it is skipped, and says so, when absent.
"""

from __future__ import annotations

import argparse
import collections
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


IDLE_SPEED_FRACTION: list[float | None] = [None]  # --idle-speed-fraction (None: the NMPC's default)


def run(solver: str, duration: float, horizon: int = HORIZON) -> dict[str, Any]:
    """One closed loop. ``solver``: an NMPC solver, ``do-mpc``, or ``fast:hpipm`` / ``fast:hpipm+polish`` (the
    fast step with another QP path, :data:`controllers.mpc.step.QP_PATHS`: HPIPM alone is the step before the
    Riccati active-set solver); ``:motor`` after any NMPC solver (``fast:motor``, ``ipopt:motor``) predicts with
    the airframe's motor lag (``MPCConfig.motor_model``: 18 states on the hexarotor)."""
    af = airframes.default()
    reference = FigureEight()
    t0 = time.perf_counter()
    extra = {} if IDLE_SPEED_FRACTION[0] is None else {"idle_speed_fraction": IDLE_SPEED_FRACTION[0]}
    if solver == "do-mpc":
        controller: Any = DoMPCController(reference)
    else:
        name, *options = solver.split(":")
        motor = "motor" in options  # the 18-state OCP: the airframe's motor lag in the model
        path = next((o for o in options if o != "motor"), "")
        controller = NMPC(af, horizon=horizon, dt=DT, reference=reference, solver=name, control_period=PERIOD,
                          observer=True, motor_model=motor, **extra)
        if path:
            controller._backend.use_qp_path(path, reference)
    build = time.perf_counter() - t0
    sim = simulate(af, duration, x0=reference.initial_state(), controller=controller,
                   wind=parse_wind_spec(GUST, SEED))
    sample = reference.sample(sim.t)
    metrics, _, _, solve = compute_metrics(sim, np.asarray(sample.position), np.asarray(sample.euler), PERIOD)
    return {"solver": solver, "horizon": horizon, "build_s": build, "solve": solve, "metrics": metrics,
            "omega_squared": np.asarray(sim.omega_squared), "controller": controller}


def scaling(horizons: list[int], solvers: list[str], rounds: int, duration: float) -> dict[tuple[str, int], Any]:
    """Closed-loop runs per (solver, N), ``rounds`` times in interleaved order (N outer, solver inner, so that
    machine load drifts over all cells alike); the step times of all rounds pooled."""
    cells: dict[tuple[str, int], dict[str, Any]] = {}
    for r in range(rounds):
        for n in horizons:
            for name in solvers:
                print(f"  round {r + 1}/{rounds}: {name} N={n} ...", flush=True)
                res = run(name, duration, n)
                cell = cells.setdefault((name, n), {"solve": [], "runs": [], "build_s": res["build_s"]})
                cell["solve"].append(res["solve"])
                cell["runs"].append(res)
    for cell in cells.values():
        cell["solve"] = np.concatenate(cell["solve"])
    return cells


def scaling_table(cells: dict[tuple[str, int], Any], horizons: list[int], solvers: list[str]) -> str:
    lines = ["| solver | N | median [ms] | p99 [ms] | max [ms] | misses (> 20 ms) | median / IPOPT (same N) | "
             "median / own N = 20 |", "|---|---|---|---|---|---|---|---|"]
    for name in solvers:
        for n in horizons:
            s = cells[(name, n)]["solve"] * 1e3
            med = float(np.median(s))
            ip = cells.get(("ipopt", n))
            own = cells.get((name, 20))
            ratio_ip = med / float(np.median(ip["solve"] * 1e3)) if ip is not None else math.nan
            ratio_own = med / float(np.median(own["solve"] * 1e3)) if own is not None else math.nan
            lines.append(f"| {name} | {n} | {med:.3f} | {np.percentile(s, 99):.3f} | {s.max():.2f} | "
                         f"{int(np.sum(s > PERIOD * 1e3))} / {s.size} | {ratio_ip:.4f} | {ratio_own:.2f} |")
    return "\n".join(lines)


def agreement(cells: dict[tuple[str, int], Any], horizons: list[int]) -> str:
    """Largest difference of the applied inputs (1 kHz log) between each fast variant and the dense RTI over the
    same closed loop (both deterministic: the same iterate gives the same run)."""
    lines = []
    for fast in sorted({name for name, _ in cells if name.startswith("fast")}):
        parts = []
        for n in horizons:
            a, b = cells.get((fast, n)), cells.get(("rti-dense", n))
            if a is None or b is None:
                continue
            scale = airframes.default().omega_max ** 2
            diff = max(float(np.abs(ra["omega_squared"] - rb["omega_squared"]).max())
                       for ra, rb in zip(a["runs"], b["runs"], strict=True)) / scale
            parts.append(f"N = {n}: {diff:.1e}")
        if parts:
            lines.append(f"Applied inputs, {fast} vs rti-dense over the same closed loops (max |difference| / "
                         "omega_max^2): " + ", ".join(parts) + ".")
    return "\n".join(lines)


def breakdown(horizon: int, repeats: int = 400) -> str:
    """Where the fast step's time goes, over a closed loop: the whole step and the compiled call (from the
    step results), the observer update (timed around it); inside the call, the model linearisation and the
    first HPIPM solve timed on their own through buffers at the QP data of the last step."""
    import casadi as ca

    from controllers.mpc.step import hpipm_flags
    from mrctrl.codegen import compile_function

    af = airframes.default()
    reference = FigureEight()
    mpc = NMPC(af, horizon=horizon, dt=DT, reference=reference, control_period=PERIOD, observer=True)
    assert mpc.observer is not None
    observer_times: list[float] = []
    results: list[Any] = []
    update = mpc.observer.update

    def timed_update(*a: Any) -> Any:
        t0 = time.perf_counter()
        out = update(*a)
        observer_times.append(time.perf_counter() - t0)
        return out

    mpc.observer.update = timed_update  # type: ignore[method-assign]
    step = mpc.step

    def logged_step(t: float, x: Any) -> Any:
        r = step(t, x)
        results.append(r)
        return r

    mpc.step = logged_step  # type: ignore[method-assign]
    simulate(af, 4.0, x0=reference.initial_state(), controller=mpc, wind=parse_wind_spec(GUST, SEED))
    backend = mpc._backend
    pieces = backend.pieces
    step_time = float(np.median([r.solve_time for r in results]))
    call_time = float(np.median([r.solver_time for r in results]))
    observer_time = float(np.median(observer_times))
    ins = [backend.scalars_in, backend.x0_in, backend.dist_in, backend.wind_in, backend.u_prev_in,
           backend.plan_X_in, backend.plan_U_in, backend.configuration_in]
    data_fn = compile_function(ca.Function("bench_step_data", pieces["inputs"],
                                           pieces["linearisation_args"] + pieces["qp_args"]))
    data = [np.array(v, dtype=float).ravel(order="F") for v in data_fn(*ins)]

    def buffered(f: ca.Function, args: list[np.ndarray]) -> float:
        buf, trigger = f.buffer()
        outs = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        for i, a in enumerate(args):
            buf.set_arg(i, memoryview(a))
        for i, o in enumerate(outs):
            buf.set_res(i, memoryview(o))
        ts = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            trigger()
            ts.append(time.perf_counter() - t0)
        del buf  # before f
        return float(np.median(ts))

    lin = compile_function(pieces["linearisation"])
    qp = compile_function(pieces["qp"], hpipm_flags(), backend.codegen_patch)  # patched as in the step
    lq = compile_function(pieces["lq"], hpipm_flags(), backend.codegen_patch)  # riccati.c, as in the step
    lq_values = [np.array(v, dtype=float).ravel(order="F") for v in ca.Function(
        "bench_lq_data", pieces["inputs"], pieces["lq_args"])(*ins)]  # A, B, c, q, r, lo, hi, P
    lq_data = lq_values[:7] + [np.zeros(pieces["lq"].nnz_in(7)), np.array([backend.active_set_iterations])] + \
        lq_values[7:]
    lin_time = buffered(lin, data[:5])
    qp_time = buffered(qp, data[5:])
    lq_time = buffered(lq, lq_data)
    sources = collections.Counter(r.raw_status.split(":")[0] for r in results)
    rows = [("whole step (NMPC.step)", step_time), ("observer update (Python + compiled RK4)", observer_time),
            ("NMPC Python around the call (checks, plan, result object)", step_time - call_time - observer_time),
            ("compiled call (one Function.buffer call)", call_time),
            ("- model linearisation (mapped RK4 + Jacobians)", lin_time),
            ("- Riccati active-set solver (riccati.c; no bound active: one solve)", lq_time),
            ("- reference, targets, shift, QP data, certificate, full step, cost", call_time - lin_time - lq_time),
            ("(not run when the active-set answer is certified: HPIPM solve in speed mode + KKT certificate)",
             qp_time)]
    lines = [f"Fast step at N = {horizon} ({backend.structure['n_variables']} QP variables, "
             f"{backend.structure['n_constraints']} equality rows): medians over a 4 s closed loop "
             f"(QP answers: {dict(sources)}); the linearisation, the active-set solver and HPIPM timed alone "
             "(buffered) at the last step's data.", "",
             "| part | median [ms] | share of the step |", "|---|---|---|"]
    lines += [f"| {name} | {t * 1e3:.3f} | {t / step_time * 100:.0f} % |" for name, t in rows]
    return "\n".join(lines)


def table(rows: list[dict[str, Any]]) -> str:
    def ipopt_ref(solver: str) -> float:
        """IPOPT's median [s] on the same OCP: ``ipopt:motor`` for a ``:motor`` solver, else ``ipopt``."""
        name = "ipopt:motor" if "motor" in solver.split(":")[1:] else "ipopt"
        ipopt = next((r for r in rows if r["solver"] == name), None)
        return float(np.median(ipopt["solve"])) if ipopt else math.nan

    lines = ["| solver | build [s] | median [ms] | p95 [ms] | p99 [ms] | max [ms] | median / IPOPT (same OCP) | "
             "misses (> 20 ms) | fallbacks | pos. RMSE [mm] | max pos. err. [mm] |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        s = r["solve"] * 1e3
        m = r["metrics"]
        med = float(np.median(s))
        ref = ipopt_ref(r["solver"])
        lines.append(
            f"| {r['solver']} | {r['build_s']:.2f} | {med:.2f} | {np.percentile(s, 95):.2f} | "
            f"{np.percentile(s, 99):.2f} | {s.max():.2f} | {med / (ref * 1e3):.3f} | {m.deadline_misses} | "
            f"{m.fallbacks} | {m.position_rmse * 1e3:.3f} | {m.max_position_error * 1e3:.3f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--duration", type=float, default=12.0, help="closed-loop time [s] (default 12: 600 steps)")
    p.add_argument("--solvers", default="fast,rti-dense,ipopt,sqp,fatrop,do-mpc", help="comma-separated")
    p.add_argument("--horizons", default="10,20,40,80", help="horizons of the scaling study ('' skips it)")
    p.add_argument("--scaling-solvers", default="fast,rti-dense,ipopt", help="solvers of the scaling study")
    p.add_argument("--rounds", type=int, default=3, help="interleaved rounds of the scaling study")
    p.add_argument("--scaling-duration", type=float, default=4.0, help="closed-loop time per scaling run [s]")
    p.add_argument("--readme", default=None, help="write the results into this Markdown file")
    p.add_argument("--idle-speed-fraction", type=float, default=None,
                   help="the NMPC's (0.7 puts the lower rotor limit at the hover trim: input bounds active on most "
                        "steps, the stress case)")
    args = p.parse_args(argv)
    IDLE_SPEED_FRACTION[0] = args.idle_speed_fraction
    rows = []
    for name in [n for n in args.solvers.split(",") if n]:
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
    text = table(rows) if rows else ""
    print(text)
    fast = next((r for r in rows if r["solver"] == "fast"), None)
    ipopt = next((r for r in rows if r["solver"] == "ipopt"), None)
    verdict = ""
    if fast and ipopt:
        ratio = np.median(fast["solve"]) / np.median(ipopt["solve"])
        p99 = np.percentile(fast["solve"], 99)
        rmse_f, rmse_i = fast["metrics"].position_rmse, ipopt["metrics"].position_rmse
        verdict = (f"N = 20: fast / IPOPT median = {ratio:.4f} (target <= 0.02 where acados is not installed); fast "
                   f"p99 = {p99 * 1e3:.2f} ms (< 20 ms); position RMSE fast {rmse_f * 1e3:.4f} mm vs IPOPT "
                   f"{rmse_i * 1e3:.4f} mm (ratio {rmse_f / rmse_i:.5f}: the one-QP-per-step iterate tracks like the "
                   "converged solution).")
        print(verdict)
    horizons = [int(h) for h in args.horizons.split(",") if h]
    scaling_text = agree = scaling_verdict = ""
    breakdown_text = ""
    if horizons:
        solvers = [n for n in args.scaling_solvers.split(",") if n]
        print(f"horizon scaling: {horizons} x {solvers}, {args.rounds} interleaved rounds of "
              f"{args.scaling_duration:g} s", flush=True)
        cells = scaling(horizons, solvers, args.rounds, args.scaling_duration)
        scaling_text = scaling_table(cells, horizons, solvers)
        agree = agreement(cells, horizons)
        print(scaling_text)
        print(agree)
        if ("fast", 20) in cells:
            med20 = float(np.median(cells[("fast", 20)]["solve"]))
            parts = []
            if ("ipopt", 20) in cells:
                parts.append(f"N = 20: fast / IPOPT = {med20 / float(np.median(cells[('ipopt', 20)]['solve'])):.4f} "
                             "(target <= 0.02)")
            if ("fast", 80) in cells:
                s80 = cells[("fast", 80)]["solve"]
                parts.append(f"N = 80: fast step / N = 20 step = {float(np.median(s80)) / med20:.2f} (target <= 3), "
                             f"{int(np.sum(s80 > PERIOD))} deadline misses (> 20 ms) in {s80.size} steps (target 0)")
            scaling_verdict = "Targets: " + "; ".join(parts) + "."
            print(scaling_verdict)
        breakdown_text = "\n\n".join(breakdown(n) for n in (20, 80) if n in horizons)
        print(breakdown_text)
    if args.readme:
        env = (f"{platform.processor() or platform.machine()}, {platform.python_version()}, run "
               f"{time.strftime('%Y-%m-%d %H:%M')}, {args.duration:g} s closed loop ({int(args.duration / PERIOD)} "
               f"steps); scaling: {args.rounds} interleaved rounds of {args.scaling_duration:g} s per cell")
        _atomic_write(Path(args.readme), README_TEMPLATE.format(table=text, verdict=verdict, env=env,
                                                                scaling=scaling_text, agreement=agree,
                                                                scaling_verdict=scaling_verdict,
                                                                breakdown=breakdown_text))
        print(f"wrote {args.readme}")
    return 0


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    tmp.replace(path)


README_TEMPLATE = """## NMPC: per-step solve time (`python bench/bench_mpc.py`)

Per-step solve time of the NMPC on the hexarotor figure-eight, N = 20, dt = 0.05 s, 50 Hz closed loop over
the 1 kHz plant in moderate Dryden turbulence (one seeded realisation for all), each controller with the
disturbance observer; every solver on the identical problem (same model Function, cost, targets, bounds,
initial state, wind) in the same run. Times are wall times of the whole controller step (observer update,
measurement conversion, warm start, solver, result). {env}.

{table}

{verdict}

Horizon scaling (the same closed loop at N = 10 / 20 / 40 / 80; step times of all rounds pooled):

{scaling}

{scaling_verdict}

{agreement}

{breakdown}

* **fast**: real-time iteration - one Gauss-Newton SQP step per control step, the whole step one compiled
  CasADi Function called once through `Function.buffer()` (`controllers/mpc/step.py`): the measured state
  converted, the built-in reference and the disturbance-consistent targets as CasADi expressions of the same
  formulas the numeric code uses (`mrctrl/arrays.py`), the previous plan shifted, the N shooting intervals
  linearised (mapped RK4 and its Jacobians), the sparse OCP QP solved first by the Riccati active-set solver
  (`controllers/mpc/riccati.c`: the QP over the input bounds by Riccati recursions with inputs fixed at their
  bounds, a primal-dual active-set method started from the warm start's active set; one recursion when no
  bound is active), its answer checked by the KKT certificate; only when it is not certified HPIPM on the
  stage-structured QP (Riccati interior point, `speed` mode from mu0 = 1e-3; a second `robust` attempt when
  that answer fails the certificate), its answer polished by the active-set solver from the bounds it found;
  the full step and its cost. HPIPM and BLASFEO are the libraries of the CasADi wheel (BLASFEO's generic
  target, no AVX kernels), linked into the compiled step; CasADi's generated HPIPM call is patched
  (`StructuredRTI.codegen_patch`: no boxes on free states, HPIPM's blocks kept between QPs, stage blocks split
  off over their own columns). `fast:hpipm` is the same step with HPIPM alone (the step before the active-set
  solver), `fast:hpipm+polish` HPIPM first, polished.
* **rti-dense**: the same iterate from Python - linearisation compiled, the QP condensed by an O(N^2) numpy
  recursion into N n variables and solved by DAQP (dual active set) warm-started with the previous active set.
* **ipopt**: CasADi `nlpsol` IPOPT, exact Hessian, primal warm start from the shifted plan (the reference).
* **sqp**: CasADi `sqpmethod` + HPIPM with the OCP structure, Gauss-Newton Hessian (`hess_lag`), primal and
  dual warm start.
* **fatrop**: CasADi `nlpsol` fatrop, automatic structure detection.
* **do-mpc**: do-mpc 5 defaults (IPOPT on its own multiple-shooting NLP, warm start from its previous
  solution, not shifted) on the same discrete-time model Function, cost and bounds; the targets are its
  time-varying parameters.

The machine is shared and noisy (absolute times move by 30 % between runs); compare ratios within one run.
Run `python bench/bench_mpc.py --readme FILE` to regenerate this fragment (do-mpc comes with the `bench` extra:
`pip install ".[bench]"`).
"""

if __name__ == "__main__":
    sys.exit(main())
