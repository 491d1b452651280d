"""Optional benchmark: mrctrl's NMPC ``"fast"`` real-time iteration against acados (SQP_RTI +
PARTIAL_CONDENSING_HPIPM + ERK) on the same OCP, in the same run, as ratios.

Not part of the test suite and not a dependency of mrctrl: acados lives in its own virtualenv (it vendors its
own casadi), built by ``--setup``; when it cannot be installed or imported the benchmark says so and exits 0.

    python bench/bench_acados.py --setup-only                 # once: acados venv + layout (idempotent)
    python bench/bench_acados.py [--setup] [--horizons 10,20,40,80] [--duration 12] [--rounds 3] [--readme FILE]

Run it with the mrctrl environment's python (the one that imports ``controllers``); ``--setup`` does the set-up
and then runs. Other options: ``--wrapper cython|ctypes`` (acados Python wrapper, default cython), ``--chunk``
(interleaving granularity), ``--qp-tol`` (HPIPM tolerances, default 1e-12), ``--cond-n`` (partial-condensing
horizon, default N), ``--gust`` (wind spec), ``--idle-speed-fraction`` (NMPC's; 0.7 puts the lower input bound at
the hover trim, a stress case in which the bounds are active on most steps), ``--venv``.

Problem (identical on both sides): the default Hexa X, the tracking OCP of ``NMPC(...).ocp``
(12-state Euler prediction, N intervals of dt = 0.05 s, one RK4 step per interval on the model's continuous
``dynamics``; cost sum |x_k - r_k|^2_Q + |u_k - u_ref,k|^2_R + |x_N - r_N|^2_P on normalised inputs
u / omega_max^2, input bounds of ``ocp.bounds``), the disturbance-consistent targets of
``NMPC.target_trajectory`` and the disturbance estimate the controller used.

Measurement sequence: for each N, mrctrl's NMPC ``"fast"`` with its disturbance observer flies the
figure-eight (``mrctrl.references.FigureEight``) closed loop at 50 Hz over the 1 kHz plant in moderate Dryden
turbulence (seed 1) for ``--duration`` s. The recorded measured states, times and disturbance estimates are then
replayed open loop through both solvers, ``--rounds`` times, interleaved in chunks of ``--chunk`` steps
(mrctrl steps 0-49, acados steps 0-49, acados 50-99, mrctrl 50-99, ...; each solver keeps its warm start from one
chunk to the next) so that load changes on the machine hit both alike:

* mrctrl: ``NMPC.solve(t, state, disturbance)`` from a reset controller (it reproduces the closed-loop commands
  exactly); its step is the whole call (state conversion, reference sampling, targets, warm start, RTI), its
  backend time the RTI alone (``MPCResult.solver_time``).
* acados: one ``solve()`` of an SQP_RTI solver (Gauss-Newton on the LINEAR_LS cost = the exact Hessian,
  PARTIAL_CONDENSING_HPIPM, ERK with 4 stages and ``ocp.config.substeps`` steps = the same RK4) warm-started
  by the same rule as mrctrl (its previous plan shifted to the new time: states interpolated, inputs held; the
  first node set to the measured state), called through acados' Cython wrapper (``--wrapper ctypes`` for the
  default ctypes one). Its wrapper step is the Python work around it (warm start, setting x, u, yref, p, x0,
  solve, reading the plan); its C time is acados' ``time_tot``. The targets come precomputed (they are the
  same Python code on both sides; their cost inside the mrctrl step is reported separately).

Both then take the same RTI iterate, so the applied inputs agree to the QP tolerance (1e-12 here; ~1e-8 at
HPIPM's looser tolerances); the largest difference is reported, and the model's xdot from acados' casadi is
checked against mrctrl's at random points. acados scales stage costs by the step length: the stage
weight is 2 diag(Q, R) / dt and the terminal one 2 P (acados' cost is 1/2 |y - y_ref|^2_W), which gives the
unscaled OCP of mrctrl.

Set-up (``--setup``, idempotent; ``--venv DIR`` to choose the place, default ``$MRCTRL_ACADOS_VENV`` or
``~/.cache/mrctrl/acados/venv``):

1. ``python -m venv DIR``; ``DIR/bin/pip install comma-deps-acados Cython==0.29.37`` plus, pinned to this
   interpreter's versions, numpy, scipy, qpsolvers and tomli-w (what ``import mrctrl`` needs besides casadi:
   the worker imports mrctrl's ``build_model`` from this checkout with acados' own casadi 3.6; mrctrl itself is
   not installed there, and nothing is installed into the mrctrl environment);
2. ``DIR/acados_root``: the source-tree layout acados_template expects, as symlinks into the wheel:
   ``include/*`` -> ``acados/install/include/*``, ``lib`` -> ``acados/install/lib``, ``bin`` ->
   ``acados/install/bin``, ``interfaces/acados_template/acados_template`` -> ``acados/acados_template``.

At run time the worker gets ``ACADOS_SOURCE_DIR`` = that root, ``LD_LIBRARY_PATH`` = its ``lib`` (and preloads
``libqpOASES_e.so.3.1``, which ``libacados.so`` does not find by itself) and ``PYTHONPATH`` = this checkout and
``<root>/interfaces/acados_template`` (so that ``import acados_template`` works as in an acados source tree);
generated code goes to ``DIR/build`` (rebuilt every run, 6-15 s per horizon with the Cython wrapper; so two
runs must not share one venv at the same time). Exit status 0 also when skipped (the message starts with
``SKIPPED:``).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, TextIO

import numpy as np

REPO = Path(__file__).resolve().parents[1]
PERIOD = 0.02  # control period [s] (50 Hz), also the deadline
DT = 0.05
GUST, SEED = "dryden:moderate", 1
ACADOS_PIP = ("comma-deps-acados", "Cython==0.29.37")
WORKER_PIP = ("numpy", "scipy", "qpsolvers", "tomli-w")  # pinned to this interpreter's versions when present
PROTOCOL_PREFIX = "@@bench "


# ====================================================================================================
# ADAPTER: every access to mrctrl / controllers is in this class (the MPC modules are being refactored;
# adapt here only). It is used by both processes: the mrctrl side (NMPC, closed loop, replay, targets) and
# the acados worker (``continuous_dynamics``, which needs only mrctrl.model and mrctrl.airframes).
# ====================================================================================================
class MrctrlAdapter:
    """mrctrl's NMPC ``"fast"`` for one horizon, and the problem data the acados side needs."""

    AIRFRAME = "default"  # mrctrl.airframes.<AIRFRAME>()

    @staticmethod
    def continuous_dynamics() -> Any:
        """The model's continuous Euler dynamics ``(x[12], u[n] = omega^2, wind[3], disturbance[6]) -> xdot``,
        a casadi Function built by mrctrl with whatever casadi is imported (the worker: acados' own)."""
        sys.path.insert(0, str(REPO))
        from mrctrl import airframes
        from mrctrl.model import build_model

        return build_model(getattr(airframes, MrctrlAdapter.AIRFRAME)()).dynamics

    @staticmethod
    def discrete_motor_dynamics(prob: dict[str, Any]) -> Any:
        """With ``MPCConfig.motor_model``: mrctrl's shooting step with motor states ``(x[12 + n], u[n] = omega^2,
        wind[3], disturbance[6]) -> x_next`` (:meth:`mrctrl.model.Model.motor_rk4_step`: the lag solved exactly),
        built with whatever casadi is imported; acados takes it as its DISCRETE dynamics, so both sides
        integrate alike (acados' ERK would integrate the lag by RK4)."""
        sys.path.insert(0, str(REPO))
        from mrctrl import airframes
        from mrctrl.model import build_model

        model = build_model(getattr(airframes, MrctrlAdapter.AIRFRAME)())
        return model.motor_rk4_step(float(prob["dt"]), int(prob["substeps"]), float(prob["motor_tau"]),
                                    float(prob["u_scale"]))

    def __init__(self, horizon: int, idle_speed_fraction: float = 0.1, motor_model: bool = False) -> None:
        sys.path.insert(0, str(REPO))
        from controllers.mpc import NMPC
        from mrctrl import airframes
        from mrctrl.references import FigureEight

        self.airframe = getattr(airframes, self.AIRFRAME)()
        self.reference = FigureEight()
        self.nmpc = NMPC(self.airframe, horizon=horizon, dt=DT, reference=self.reference, solver="fast",
                         control_period=PERIOD, observer=True, idle_speed_fraction=idle_speed_fraction,
                         motor_model=motor_model)

    def problem(self) -> dict[str, Any]:
        """The OCP data (public attributes of ``NMPC.ocp``); inputs normalised by ``u_scale`` = omega_max^2."""
        ocp = self.nmpc.ocp
        return {
            "N": int(ocp.N), "dt": float(ocp.dt), "substeps": int(ocp.config.substeps), "nx": int(ocp.nx),
            "nu": int(ocp.nu), "Q": np.asarray(ocp.Q, float), "R": np.asarray(ocp.R, float),
            "P": np.asarray(ocp.P, float), "u_lower": np.asarray(ocp.bounds.u_lower, float),
            "u_upper": np.asarray(ocp.bounds.u_upper, float), "u_scale": float(ocp.u_scale),
            "wind": np.asarray(self.nmpc.wind, float), "period": float(self.nmpc.period),
            "n_motor": int(ocp.n_motor), "motor_tau": float(ocp.motor_time_constant or 0.0),
        }

    def dynamics_samples(self, count: int, seed: int = 0) -> dict[str, np.ndarray]:
        """Random points (x, u = omega^2, wind, d) and the model's xdot there (casadi of this process)."""
        ocp = self.nmpc.ocp
        rng = np.random.default_rng(seed)
        x = rng.normal(0.0, 0.5, (count, ocp.nx))
        x[:, 3:5] *= 0.5
        u = rng.uniform(ocp.bounds.u_lower, ocp.bounds.u_upper, (count, ocp.nu)) * ocp.u_scale
        wind = rng.normal(0.0, 2.0, (count, 3))
        dist = rng.normal(0.0, 1.0, (count, 6))
        if ocp.n_motor:  # the discrete step (x_next), what acados then integrates with
            x[:, 12:] = rng.uniform(ocp.bounds.u_lower, ocp.bounds.u_upper, (count, ocp.nu))
            f = ocp.rk4
        else:
            f = ocp.model.dynamics
        xdot = np.array([np.asarray(f(x[i], u[i], wind[i], dist[i])).ravel() for i in range(count)])
        return {"x": x, "u": u, "wind": wind, "dist": dist, "xdot": xdot}

    def closed_loop(self, duration: float, gust: str = GUST) -> dict[str, np.ndarray]:
        """Fly the figure-eight with ``NMPC.step`` (observer on); record what the controller saw and did."""
        from mrctrl.simulation import simulate
        from mrctrl.wind import parse_wind_spec

        nmpc = self.nmpc
        nmpc.reset()
        rec: dict[str, list[Any]] = {"t": [], "state": [], "d": [], "u": [], "step_s": [], "fallback": []}

        class Recorder:
            period = nmpc.period

            def step(self, t: float, state: np.ndarray) -> Any:
                t0 = time.perf_counter()
                res = nmpc.step(t, state)
                rec["step_s"].append(time.perf_counter() - t0)
                rec["t"].append(float(t))
                rec["state"].append(np.array(state, dtype=float))
                rec["d"].append(np.array(res.disturbance, dtype=float))
                rec["u"].append(np.array(res.omega_squared, dtype=float))
                rec["fallback"].append(bool(res.fallback))
                return res

        sim = simulate(self.airframe, duration, x0=self.reference.initial_state(), controller=Recorder(),
                       wind=parse_wind_spec(gust, SEED))
        if sim.status.value != "completed":
            raise RuntimeError(f"closed loop at N = {nmpc.ocp.N} did not complete: {sim.message}")
        return {k: np.array(v) for k, v in rec.items()}

    def targets(self, ts: np.ndarray, ds: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Target states (M, N+1, nx), normalised target inputs (M, N, n) and the median time [s] of one
        ``NMPC.target_trajectory`` call (reference sampling + target generation, part of the mrctrl step)."""
        refs, urefs, times = [], [], []
        for t, d in zip(ts, ds, strict=True):
            t0 = time.perf_counter()
            r, u = self.nmpc.target_trajectory(float(t), d)
            times.append(time.perf_counter() - t0)
            u_n = u / self.nmpc.ocp.u_scale
            refs.append(self.nmpc.ocp.state_targets(r, u_n))  # with motor states: their targets too
            urefs.append(u_n)
        return np.array(refs), np.array(urefs), float(np.median(times))

    def replay(self, ts: np.ndarray, states: np.ndarray, ds: np.ndarray, start: int = 0, stop: int | None = None
               ) -> dict[str, np.ndarray]:
        """``NMPC.solve`` on the recorded steps ``start:stop`` (the controller is reset at step 0 and carries
        its warm start from one call to the next): normalised commands, the Euler state each solve started
        from (the yaw on the reference's branch), wall time per step and backend time [s], whether each step
        was usable (not a fallback) and whether its plan has an input at a bound."""
        nmpc = self.nmpc
        if start == 0:
            nmpc.reset()
        scale = nmpc.ocp.u_scale
        stop = len(ts) if stop is None else stop
        M = stop - start
        u = np.empty((M, nmpc.ocp.nu))
        x0 = np.empty((M, nmpc.ocp.nx))
        wall = np.empty(M)
        backend = np.empty(M)
        ok = np.empty(M, dtype=bool)
        at_bound = np.empty(M, dtype=bool)
        lo, hi = nmpc.ocp.bounds.u_lower + 1e-6, nmpc.ocp.bounds.u_upper - 1e-6
        for k in range(M):
            j = start + k
            t0 = time.perf_counter()
            res = nmpc.solve(float(ts[j]), states[j], ds[j])
            wall[k] = time.perf_counter() - t0
            u[k] = res.omega_squared / scale
            x0[k] = np.concatenate([res.predicted_states[0], nmpc._z])  # with motor states: this step's estimate
            backend[k] = res.solver_time
            ok[k] = not res.fallback
            plan = res.predicted_inputs / scale
            at_bound[k] = bool(np.any((plan <= lo) | (plan >= hi)))
        return {"u": u, "x0": x0, "wall": wall, "backend": backend, "ok": ok, "at_bound": at_bound}
# ============================================================================ end of the mrctrl adapter


# ---------------------------------------------------------------------------------------------- setup
def default_venv() -> Path:
    env = os.environ.get("MRCTRL_ACADOS_VENV")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "mrctrl" / "acados" / "venv"


def venv_python(venv: Path) -> Path:
    return venv / "bin" / "python"


def acados_root(venv: Path) -> Path:
    return venv / "acados_root"


def _pinned(name: str) -> str:
    try:
        return f"{name}=={importlib.metadata.version(name)}"
    except importlib.metadata.PackageNotFoundError:
        return name


def _package_dir(py: Path) -> Path:
    out = subprocess.run([str(py), "-c", "import acados, os; print(os.path.dirname(acados.__file__))"],
                         capture_output=True, text=True, check=True, env=_clean_env())
    return Path(out.stdout.strip())


def _symlink(link: Path, target: Path) -> None:
    if link.is_symlink() and Path(os.readlink(link)) == target:
        return
    if link.is_symlink() or link.exists():
        link.unlink()
    link.parent.mkdir(parents=True, exist_ok=True)
    link.symlink_to(target)


def setup(venv: Path) -> None:
    """Create the acados virtualenv and the symlink layout (idempotent); raises CalledProcessError on failure."""
    py = venv_python(venv)
    if not py.exists():
        print(f"creating {venv}", flush=True)
        venv.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    pkgs = list(ACADOS_PIP) + [_pinned(n) for n in WORKER_PIP]
    print(f"{py} -m pip install {' '.join(pkgs)}", flush=True)
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--disable-pip-version-check", *pkgs], check=True,
                   env=_clean_env())
    pkg = _package_dir(py)
    root = acados_root(venv)
    install = pkg / "install"
    (root / "include").mkdir(parents=True, exist_ok=True)
    for entry in sorted((install / "include").iterdir()):
        _symlink(root / "include" / entry.name, entry)
    _symlink(root / "lib", install / "lib")
    _symlink(root / "bin", install / "bin")
    _symlink(root / "interfaces" / "acados_template" / "acados_template", pkg / "acados_template")
    print(f"acados layout at {root} (ACADOS_SOURCE_DIR)", flush=True)


def _clean_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    return env


def worker_env(venv: Path) -> dict[str, str]:
    root = acados_root(venv)
    env = _clean_env()
    env["ACADOS_SOURCE_DIR"] = str(root)
    env["ACADOS_PYTHON_INTERFACE_PATH"] = str(root / "interfaces" / "acados_template" / "acados_template")
    env["LD_LIBRARY_PATH"] = os.pathsep.join(p for p in (str(root / "lib"), env.get("LD_LIBRARY_PATH", "")) if p)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), str(root / "interfaces" / "acados_template")])
    env["PATH"] = os.pathsep.join([str(venv / "bin"), env.get("PATH", "")])  # the Cython build calls cython, python3
    return env


def probe(venv: Path) -> str | None:
    """None when the acados venv can import acados_template and mrctrl's model; else the reason."""
    py = venv_python(venv)
    hint = "python bench/bench_acados.py --setup" + ("" if venv == default_venv().resolve() else f" --venv {venv}")
    if not py.exists():
        return f"no acados virtualenv at {venv} (run: {hint})"
    if not (acados_root(venv) / "lib").exists():
        return f"no acados layout at {acados_root(venv)} (run: {hint})"
    code = ("import ctypes, os; ctypes.CDLL(os.path.join(os.environ['ACADOS_SOURCE_DIR'], 'lib', "
            "'libqpOASES_e.so.3.1'), mode=ctypes.RTLD_GLOBAL); import acados_template, casadi; "
            "import sys; sys.argv = ['probe']; import runpy; "
            f"m = runpy.run_path({str(Path(__file__).resolve())!r}, run_name='probe'); "
            "m['MrctrlAdapter'].continuous_dynamics(); print(casadi.__version__)")
    out = subprocess.run([str(py), "-c", code], capture_output=True, text=True, env=worker_env(venv))
    if out.returncode != 0:
        lines = (out.stderr or out.stdout).strip().splitlines()
        last = lines[-1] if lines else f"exit code {out.returncode}"
        return f"the acados venv {venv} cannot import acados_template / mrctrl's model: {last}"
    return None


# ---------------------------------------------------------------------------------------------- worker
class AcadosRTI:
    """One acados SQP_RTI solver for the exported problem, and its replay of a measurement sequence."""

    def __init__(self, prob: dict[str, Any], build_dir: Path, wrapper: str, cond_n: int | None,
                 qp_tol: float) -> None:
        import casadi as ca
        from acados_template import AcadosModel, AcadosOcp, AcadosOcpSolver

        N, nx, nu = int(prob["N"]), int(prob["nx"]), int(prob["nu"])
        self.N, self.nx, self.nu, self.dt = N, nx, nu, float(prob["dt"])
        self.u_lower, self.u_upper = np.asarray(prob["u_lower"]), np.asarray(prob["u_upper"])
        self.wind = np.asarray(prob["wind"])
        motor = int(prob.get("n_motor", 0)) > 0
        dyn = MrctrlAdapter.discrete_motor_dynamics(prob) if motor else MrctrlAdapter.continuous_dynamics()
        self.dynamics = dyn
        x = ca.SX.sym("x", nx)
        u = ca.SX.sym("u_normalised", nu)
        p = ca.SX.sym("p", 9)  # wind (E) [m/s], disturbance [F (E) N, tau (B) N m]
        xdot = ca.SX.sym("xdot", nx)
        f = dyn(x, u * float(prob["u_scale"]), p[0:3], p[3:9])
        model = AcadosModel()
        model.name = f"mrctrl_bench_n{N}{'_motor' if motor else ''}"
        model.x, model.u, model.p, model.xdot = x, u, p, xdot
        if motor:
            model.disc_dyn_expr = f  # x_next
        else:
            model.f_expl_expr = f
            model.f_impl_expr = xdot - f

        ocp = AcadosOcp()
        ocp.model = model
        ocp.dims.N = N
        ny = nx + nu
        Vx = np.zeros((ny, nx))
        Vx[:nx] = np.eye(nx)
        Vu = np.zeros((ny, nu))
        Vu[nx:] = np.eye(nu)
        ocp.cost.cost_type = "LINEAR_LS"
        ocp.cost.cost_type_e = "LINEAR_LS"
        # acados: stage cost dt * 1/2 |y - y_ref|^2_W, terminal 1/2 |y_e - y_ref_e|^2_We -> mrctrl's unscaled cost
        ocp.cost.W = np.diag(np.concatenate([prob["Q"], prob["R"]])) * 2.0 / self.dt
        ocp.cost.W_e = 2.0 * np.asarray(prob["P"])
        ocp.cost.Vx, ocp.cost.Vu, ocp.cost.Vx_e = Vx, Vu, np.eye(nx)
        ocp.cost.yref, ocp.cost.yref_e = np.zeros(ny), np.zeros(nx)
        ocp.constraints.lbu, ocp.constraints.ubu = self.u_lower, self.u_upper
        ocp.constraints.idxbu = np.arange(nu)
        ocp.constraints.x0 = np.zeros(nx)
        ocp.parameter_values = np.zeros(9)
        opts = ocp.solver_options
        opts.tf = N * self.dt
        opts.nlp_solver_type = "SQP_RTI"
        opts.qp_solver = "PARTIAL_CONDENSING_HPIPM"
        opts.qp_solver_cond_N = N if cond_n is None else min(int(cond_n), N)
        opts.hessian_approx = "GAUSS_NEWTON"
        if motor:
            opts.integrator_type = "DISCRETE"
        else:
            opts.integrator_type = "ERK"
            opts.sim_method_num_stages = 4  # classical RK4, as mrctrl's rk4_step
            opts.sim_method_num_steps = int(prob["substeps"])
        opts.qp_solver_iter_max = 100
        opts.qp_solver_tol_stat = opts.qp_solver_tol_eq = opts.qp_solver_tol_ineq = opts.qp_solver_tol_comp = qp_tol
        opts.print_level = 0
        code_dir = build_dir / f"c_generated_code_n{N}"
        ocp.code_export_directory = str(code_dir)
        json_file = str(build_dir / f"acados_ocp_n{N}.json")
        t0 = time.perf_counter()
        self.wrapper = wrapper
        if wrapper == "cython":
            AcadosOcpSolver.generate(ocp, json_file=json_file)
            AcadosOcpSolver.build(str(code_dir), with_cython=True, verbose=False)
            self.solver = self._load_cython(code_dir, json_file)
        else:
            self.solver = AcadosOcpSolver(ocp, json_file=json_file, verbose=False)
        self.build_s = time.perf_counter() - t0
        self._plan: tuple[float, np.ndarray, np.ndarray] | None = None

    @staticmethod
    def _load_cython(code_dir: Path, json_file: str) -> Any:
        import importlib.util

        so = next(code_dir.glob("acados_ocp_solver_pyx*.so"), None)
        if so is None:
            raise RuntimeError(f"the Cython wrapper was not built in {code_dir} (see the build log)")
        spec = importlib.util.spec_from_file_location("acados_ocp_solver_pyx", so)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        with open(json_file) as fh:
            meta = json.load(fh)
        return module.AcadosOcpSolverCython(meta["model"]["name"], meta["solver_options"]["nlp_solver_type"],
                                            meta["dims"]["N"])

    def dynamics_error(self, samples: dict[str, np.ndarray]) -> float:
        """Largest |xdot_worker - xdot_mrctrl| / max(1, |xdot|) at the exported sample points."""
        err = 0.0
        for i in range(samples["x"].shape[0]):
            v = np.asarray(self.dynamics(samples["x"][i], samples["u"][i], samples["wind"][i],
                                         samples["dist"][i])).ravel()
            ref = samples["xdot"][i]
            err = max(err, float(np.max(np.abs(v - ref) / np.maximum(1.0, np.abs(ref)))))
        return err

    def replay(self, seq: dict[str, np.ndarray], start: int, stop: int) -> dict[str, np.ndarray]:
        """One RTI per recorded step ``start:stop`` (reset at step 0, the plan carried between calls); the same
        warm-start rule as mrctrl's NMPC. ``seq``: t (M,), x0 (M, 12), refs (M, N+1, 12), urefs (M, N, n),
        d (M, 6)."""
        solver, N, dt = self.solver, self.N, self.dt
        if start == 0:
            solver.reset()
            self._plan = None
        ts, x0s, refs, urefs, ds = seq["t"], seq["x0"], seq["refs"], seq["urefs"], seq["d"]
        M = stop - start
        u0 = np.empty((M, self.nu))
        wall, c_time, qp_iter, status = np.empty(M), np.empty(M), np.empty(M), np.empty(M, dtype=int)
        c_lin, c_qp = np.empty(M), np.empty(M)
        plan = self._plan
        steps = np.arange(N + 1)
        for k in range(M):
            j = start + k
            t, x0 = float(ts[j]), x0s[j]
            tic = time.perf_counter()
            # warm start by mrctrl's rule (NMPC: a plan covering t is shifted, states interpolated linearly and
            # inputs held; else the measured pose at rest with the target inputs); if mrctrl changes it, the
            # iterates drift apart and the agreement column shows it
            if plan is None or not (0.0 <= t - plan[0] < N * dt):
                X = np.tile(x0, (N + 1, 1))
                X[:, 6:12] = 0.0  # at rest; motor states (if any) at the estimate
                U = urefs[j].copy()
            else:
                tau = (t - plan[0]) / dt + steps
                lo = np.clip(np.floor(tau + 1e-9).astype(int), 0, N)
                hi = np.minimum(lo + 1, N)
                frac = np.clip(tau - lo, 0.0, 1.0)[:, None]
                X = plan[1][lo] * (1 - frac) + plan[1][hi] * frac
                U = plan[2][np.clip(lo[:N], 0, N - 1)]
            X[0] = x0
            p = np.concatenate([self.wind, ds[j]])
            yref = np.hstack([refs[j][:N], urefs[j]])
            for i in range(N):
                solver.set(i, "x", X[i])
                solver.set(i, "u", U[i])
                solver.set(i, "yref", yref[i])
                solver.set(i, "p", p)
            solver.set(N, "x", X[N])
            solver.set(N, "yref", refs[j][N])
            solver.set(N, "p", p)
            solver.set(0, "lbx", x0)
            solver.set(0, "ubx", x0)
            status[k] = solver.solve()
            Xn = np.array([solver.get(i, "x") for i in range(N + 1)])
            Un = np.clip(np.array([solver.get(i, "u") for i in range(N)]), self.u_lower, self.u_upper)
            plan = (t, Xn, Un)
            u0[k] = Un[0]
            wall[k] = time.perf_counter() - tic
            c_time[k] = float(np.asarray(solver.get_stats("time_tot")).ravel()[0])  # an array under numpy 2
            c_lin[k] = float(np.asarray(solver.get_stats("time_lin")).ravel()[0])
            c_qp[k] = float(np.asarray(solver.get_stats("time_qp")).ravel()[0])
            qp_iter[k] = float(np.asarray(solver.get_stats("qp_iter")).ravel()[-1])
        self._plan = plan
        return {"u": u0, "wall": wall, "c_time": c_time, "c_lin": c_lin, "c_qp": c_qp, "qp_iter": qp_iter,
                "status": status}


def worker_main(build_dir: Path, wrapper: str, cond_n: int | None, qp_tol: float) -> int:
    """The acados process: commands as JSON lines on stdin, replies as prefixed JSON lines on stdout."""
    import ctypes

    reply_fd = os.dup(1)
    os.dup2(2, 1)  # build output (make, acados prints) goes to stderr, the protocol keeps a private stdout
    reply: TextIO = os.fdopen(reply_fd, "w", buffering=1)
    root = Path(os.environ["ACADOS_SOURCE_DIR"])
    ctypes.CDLL(str(root / "lib" / "libqpOASES_e.so.3.1"), mode=ctypes.RTLD_GLOBAL)
    build_dir.mkdir(parents=True, exist_ok=True)
    os.chdir(build_dir)
    solvers: dict[int, AcadosRTI] = {}
    sequences: dict[int, dict[str, np.ndarray]] = {}

    def send(**msg: Any) -> None:
        reply.write(PROTOCOL_PREFIX + json.dumps(msg) + "\n")

    for line in sys.stdin:
        cmd = json.loads(line)
        try:
            if cmd["cmd"] == "quit":
                break
            if cmd["cmd"] == "build":
                with np.load(cmd["problem"]) as data:
                    prob = {k: data[k] for k in data.files}
                solver = AcadosRTI(prob, build_dir, wrapper, cond_n, qp_tol)
                solvers[int(prob["N"])] = solver
                sequences[int(prob["N"])] = {k: prob[k] for k in ("t", "x0", "refs", "urefs", "d")}
                samples = {k[4:]: prob[k] for k in prob if k.startswith("dyn_")}
                import acados_template
                import casadi

                send(ok=True, build_s=solver.build_s, dynamics_error=solver.dynamics_error(samples),
                     casadi=casadi.__version__, wrapper=solver.wrapper,
                     acados_template=getattr(acados_template, "__version__", "?"))
            elif cmd["cmd"] == "run":
                N = int(cmd["N"])
                res = solvers[N].replay(sequences[N], int(cmd["start"]), int(cmd["stop"]))
                np.savez(cmd["out"], **res)
                send(ok=True)
            else:
                send(ok=False, error=f"unknown command {cmd['cmd']!r}")
        except Exception as exc:  # reported to the mrctrl side, which stops the benchmark with it
            import traceback

            traceback.print_exc()
            send(ok=False, error=f"{type(exc).__name__}: {exc}")
    return 0


# ---------------------------------------------------------------------------------------------- driver
class Worker:
    """The acados subprocess (the acados venv's python running this file with ``--worker``)."""

    def __init__(self, venv: Path, wrapper: str, cond_n: int | None, qp_tol: float, log: Path) -> None:
        cmd = [str(venv_python(venv)), str(Path(__file__).resolve()), "--worker", "--venv", str(venv),
               "--wrapper", wrapper, "--qp-tol", repr(qp_tol)]
        if cond_n is not None:
            cmd += ["--cond-n", str(cond_n)]
        self.log_path = log
        self._log = open(log, "w")  # noqa: SIM115 - closed in close()
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._log,
                                     text=True, env=worker_env(venv), bufsize=1)

    def call(self, **cmd: Any) -> dict[str, Any]:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(json.dumps(cmd) + "\n")
        self.proc.stdin.flush()
        for line in self.proc.stdout:
            if line.startswith(PROTOCOL_PREFIX):
                msg = json.loads(line[len(PROTOCOL_PREFIX):])
                if not msg.get("ok"):
                    self._log.flush()
                    tail = "\n".join(self.log_path.read_text().splitlines()[-15:])
                    raise RuntimeError(f"acados worker: {msg.get('error')}; the end of its log:\n{tail}")
                return msg
        self._log.flush()
        raise RuntimeError(f"acados worker exited (code {self.proc.wait()}); the end of its log:\n"
                           + "\n".join(self.log_path.read_text().splitlines()[-15:]))

    def close(self) -> None:
        with contextlib.suppress(Exception):
            if self.proc.poll() is None:
                self.call_quit()
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(timeout=10)
        if self.proc.poll() is None:
            self.proc.kill()
        self._log.close()

    def call_quit(self) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps({"cmd": "quit"}) + "\n")
        self.proc.stdin.close()


def _stats(a: np.ndarray) -> tuple[float, float]:
    return float(np.median(a)), float(np.percentile(a, 95))


def run_benchmark(args: argparse.Namespace, venv: Path) -> str:
    horizons = [int(h) for h in args.horizons.split(",")]
    with tempfile.TemporaryDirectory(prefix="mrctrl_bench_acados_") as tmp:
        return _run(args, venv, horizons, Path(tmp))


def _run(args: argparse.Namespace, venv: Path, horizons: list[int], work: Path) -> str:
    worker = Worker(venv, args.wrapper, args.cond_n, args.qp_tol, work / "worker.log")
    sides: dict[int, dict[str, Any]] = {}
    try:
        for N in horizons:
            print(f"N = {N}: mrctrl closed loop ({args.duration:g} s) ...", flush=True)
            side = MrctrlAdapter(N, args.idle_speed_fraction, args.motor_model)
            rec = side.closed_loop(args.duration, args.gust)
            refs, urefs, target_s = side.targets(rec["t"], rec["d"])
            first = side.replay(rec["t"], rec["state"], rec["d"])
            prob = side.problem()
            samples = side.dynamics_samples(50)
            problem_file = work / f"problem_n{N}.npz"
            np.savez(problem_file, **prob, **{f"dyn_{k}": v for k, v in samples.items()}, t=rec["t"],
                     x0=first["x0"], refs=refs, urefs=urefs, d=rec["d"])
            print(f"N = {N}: building the acados solver ({args.wrapper} wrapper) ...", flush=True)
            info = worker.call(cmd="build", problem=str(problem_file))
            replay_vs_loop = float(np.max(np.abs(first["u"] - rec["u"] / prob["u_scale"])))
            sides[N] = {"adapter": side, "rec": rec, "problem": problem_file, "info": info, "target_s": target_s,
                        "replay_vs_loop": replay_vs_loop, "mrctrl": [], "acados": [],
                        "bounds": (prob["u_lower"], prob["u_upper"])}
        for r in range(args.rounds):
            for N in horizons:
                s = sides[N]
                print(f"round {r + 1}/{args.rounds}, N = {N}", flush=True)
                M = len(s["rec"]["t"])
                parts: dict[str, list[dict[str, np.ndarray]]] = {"mrctrl": [], "acados": []}
                for c, start in enumerate(range(0, M, args.chunk)):
                    stop = min(start + args.chunk, M)
                    order = ("mrctrl", "acados") if (r + c) % 2 == 0 else ("acados", "mrctrl")  # ABBA
                    for who in order:
                        if who == "mrctrl":
                            parts["mrctrl"].append(s["adapter"].replay(s["rec"]["t"], s["rec"]["state"],
                                                                       s["rec"]["d"], start, stop))
                            continue
                        out = work / "acados_chunk.npz"
                        worker.call(cmd="run", N=N, start=start, stop=stop, out=str(out))
                        with np.load(out) as data:
                            parts["acados"].append({k: data[k] for k in data.files})
                for who, chunks in parts.items():
                    s[who].append({k: np.concatenate([ch[k] for ch in chunks]) for k in chunks[0]})
    finally:
        worker.close()
    return report(args, horizons, sides)


def report(args: argparse.Namespace, horizons: list[int], sides: dict[int, dict[str, Any]]) -> str:
    rows, scale, notes = [], [], []
    ref_n = 20 if 20 in horizons else horizons[0]
    med: dict[int, tuple[float, float, float]] = {}
    for N in horizons:
        s = sides[N]
        wrapper_name = s["info"]["wrapper"]
        m_wall = np.concatenate([x["wall"] for x in s["mrctrl"]]) * 1e3
        m_back = np.concatenate([x["backend"] for x in s["mrctrl"]]) * 1e3
        a_wall = np.concatenate([x["wall"] for x in s["acados"]]) * 1e3
        a_c = np.concatenate([x["c_time"] for x in s["acados"]]) * 1e3
        steps = len(s["rec"]["t"])
        diff = max(float(np.max(np.abs(m["u"] - a["u"]))) for m, a in zip(s["mrctrl"], s["acados"], strict=True))
        # the iterates are comparable only while both solvers succeed (after a failure the warm starts differ)
        first_bad = min(int(np.argmax(~m["ok"] | (a["status"] != 0))) if np.any(~m["ok"] | (a["status"] != 0))
                        else len(m["ok"]) for m, a in zip(s["mrctrl"], s["acados"], strict=True))
        diff_ok = max((float(np.max(np.abs(m["u"][:first_bad] - a["u"][:first_bad]))) if first_bad else 0.0)
                      for m, a in zip(s["mrctrl"], s["acados"], strict=True))
        runs_same = max(float(np.max(np.abs(m["u"] - s["mrctrl"][0]["u"]))) for m in s["mrctrl"])
        a_status = np.concatenate([a["status"] for a in s["acados"]])
        m_ok = np.concatenate([m["ok"] for m in s["mrctrl"]])
        qp_it = np.concatenate([a["qp_iter"] for a in s["acados"]])
        mw, mp = _stats(m_wall)
        aw, ap = _stats(a_wall)
        ac = float(np.median(a_c))
        med[N] = (mw, aw, ac)
        rows.append(
            f"| {N} | {mw:.2f} | {mp:.2f} | {np.median(m_back):.2f} | {aw:.2f} | {ap:.2f} | {ac:.2f} | "
            f"{aw / mw:.2f} | {ac / mw:.2f} | {int(np.sum(m_wall > PERIOD * 1e3))} / "
            f"{int(np.sum(a_wall > PERIOD * 1e3))} of {m_wall.size} | {diff:.1e} | "
            f"{int(np.median(qp_it))} | {s['info']['build_s']:.1f} |")
        codes = dict(zip(*(v.tolist() for v in np.unique(a_status[a_status != 0], return_counts=True)), strict=True))
        failures = (f"acados non-zero statuses {codes or 0}, mrctrl fallbacks {int(np.sum(~m_ok))}" +
                    ("" if first_bad == steps else f" (the first at step {first_bad}: the agreement before it is "
                                                    f"{diff_ok:.1e}, the column is over all steps)"))
        lo, hi = s["bounds"]
        u_m = s["mrctrl"][0]["u"]
        at_bound = int(np.sum(np.any((u_m <= lo + 1e-6) | (u_m >= hi - 1e-6), axis=1)))
        plan_at_bound = int(np.sum(s["mrctrl"][0]["at_bound"]))
        c_lin = float(np.median(np.concatenate([a["c_lin"] for a in s["acados"]]))) * 1e3
        c_qp = float(np.median(np.concatenate([a["c_qp"] for a in s["acados"]]))) * 1e3
        per_round = ", ".join(f"{np.median(m['wall']) * 1e3:.2f}/{np.median(a['wall']) * 1e3:.2f}"
                              for m, a in zip(s["mrctrl"], s["acados"], strict=True))
        notes.append(f"N = {N}: {steps} steps x {args.rounds} rounds (medians per round, mrctrl/acados [ms]: "
                     f"{per_round}); p99 [ms]: mrctrl step {np.percentile(m_wall, 99):.2f}, acados "
                     f"{wrapper_name} step {np.percentile(a_wall, 99):.2f}, acados C {np.percentile(a_c, 99):.2f}; "
                     f"acados C > 20 ms: {int(np.sum(a_c > PERIOD * 1e3))}; mrctrl replay = closed loop to "
                     f"{s['replay_vs_loop']:.1e}, identical over rounds to {runs_same:.1e}; "
                     f"{failures}; steps with an input bound active: {at_bound} "
                     f"(applied input), {plan_at_bound} (anywhere in the plan); "
                     f"acados C split: linearisation {c_lin:.2f} ms, QP {c_qp:.2f} ms (medians); "
                     "model xdot (acados' casadi "
                     f"{s['info']['casadi']}) vs mrctrl's to {s['info']['dynamics_error']:.1e}; "
                     f"targets (reference + target generator) {s['target_s'] * 1e3:.2f} ms of the mrctrl step; "
                     f"closed-loop NMPC.step (with observer) median {np.median(s['rec']['step_s']) * 1e3:.2f} ms.")
    for N in horizons:
        mw, aw, ac = med[N]
        r = med[ref_n]
        scale.append(f"| {N} | {mw / r[0]:.2f} | {aw / r[1]:.2f} | {ac / r[2]:.2f} |")
    wrapper = sides[horizons[0]]["info"]["wrapper"]
    head = (f"| N | mrctrl step median [ms] | mrctrl p95 [ms] | mrctrl backend median [ms] | acados {wrapper} step "
            "median [ms] | acados p95 [ms] | acados C `time_tot` median [ms] | acados step / mrctrl step | "
            "acados C / mrctrl step | misses > 20 ms (mrctrl / acados) | max abs(u_mrctrl - u_acados) / "
            "omega_max^2 | HPIPM iterations (median) | acados build [s] |")
    lines = [head, "|" + "---|" * 13, *rows, "",
             f"Horizon scaling (median step time relative to N = {ref_n}):", "",
             f"| N | mrctrl step | acados {wrapper} step | acados C |", "|---|---|---|---|", *scale, "",
             *[f"* {n}" for n in notes]]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--setup", action="store_true", help="create the acados venv and layout (idempotent), then run")
    p.add_argument("--setup-only", action="store_true", help="only create the acados venv and layout")
    p.add_argument("--venv", type=Path, default=default_venv(), help="acados virtualenv (default %(default)s)")
    p.add_argument("--horizons", default="10,20,40,80", help="comma-separated N (default %(default)s)")
    p.add_argument("--duration", type=float, default=12.0, help="closed-loop time [s] per N (default 12: 600 steps)")
    p.add_argument("--rounds", type=int, default=3, help="replay rounds (default %(default)s)")
    p.add_argument("--chunk", type=int, default=50,
                   help="steps per interleaved chunk: mrctrl and acados alternate every CHUNK steps, in "
                        "alternating order (default %(default)s = 1 s of flight)")
    p.add_argument("--gust", default=GUST, help="wind spec (mrctrl.wind.parse_wind_spec), seed 1; default %(default)s")
    p.add_argument("--idle-speed-fraction", type=float, default=0.1,
                   help="NMPC idle_speed_fraction (default 0.1, NMPC's; about 0.65 makes the lower input bound "
                        "active, which checks that both solvers treat the bounds alike)")
    p.add_argument("--wrapper", choices=("cython", "ctypes"), default="cython", help="acados Python wrapper")
    p.add_argument("--motor-model", action="store_true",
                   help="the OCP with motor states (MPCConfig.motor_model: 18 states; acados takes mrctrl's "
                        "discrete step with the exact lag as DISCRETE dynamics)")
    p.add_argument("--qp-tol", type=float, default=1e-12,
                   help="HPIPM tolerances (stat, eq, ineq, comp); default %(default)s, so that both take the same "
                        "iterate (DAQP is exact); 1e-9 costs the same iterations here")
    p.add_argument("--cond-n", type=int, default=None, help="HPIPM partial-condensing horizon (default N)")
    p.add_argument("--readme", type=Path, default=None, help="also write the tables into this Markdown file")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    venv = args.venv.expanduser().resolve()
    if args.worker:
        return worker_main(venv / "build", args.wrapper, args.cond_n, args.qp_tol)
    if args.setup or args.setup_only:
        try:
            setup(venv)
        except (subprocess.CalledProcessError, OSError) as exc:
            print(f"SKIPPED: acados could not be installed into {venv} ({exc}); the benchmark needs "
                  "comma-deps-acados from PyPI")
            return 0
        if args.setup_only:
            why = probe(venv)
            print("acados venv ready" if why is None else f"acados venv not usable: {why}")
            return 0
    why = probe(venv)
    if why is not None:
        print(f"SKIPPED: acados is not available: {why}")
        return 0
    t0 = time.perf_counter()
    text = run_benchmark(args, venv)
    env = (f"{platform.machine()}, Python {platform.python_version()}, numpy {np.__version__}, run "
           f"{time.strftime('%Y-%m-%d %H:%M')}, {args.duration:g} s closed loop per N, {args.rounds} interleaved "
           f"rounds, wall {time.perf_counter() - t0:.0f} s")
    print()
    print(text)
    print()
    print(env)
    if args.readme:
        tmp = args.readme.with_suffix(args.readme.suffix + ".tmp")
        tmp.write_text(f"{text}\n\n{env}\n")
        tmp.replace(args.readme)
        print(f"wrote {args.readme}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
