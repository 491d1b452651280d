"""Closed-loop tracking scenarios: reference + wind + controller (NMPC, LQR or geometric SE(3)) + the 1 kHz
plant, and the metrics users compare.

Metrics (:class:`TrackingMetrics`, written to ``metrics.json``)
    position_rmse [m], max_position_error [m]: |p - p_ref| over every plant sample;
    attitude_rmse [rad], max_attitude_error [rad]: the rotation angle of R_ref^T R (full-pose error,
        frame independent) over every plant sample;
    saturation_time [s], saturation_fraction: time with at least one working rotor at its speed limit
        (within 0.1 % of the omega^2 range);
    solve_time_median / _p95 / _p99 / _max [s]: wall time of the controller steps;
    deadline_misses: control steps whose solve time exceeded the control period; deadline_miss_fraction;
    fallbacks: control steps that applied a fallback command; control_steps.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mrctrl.airframe import Airframe
from mrctrl.conventions import euler_to_quaternion
from mrctrl.errors import InputError
from mrctrl.references import REFERENCES, get_reference
from mrctrl.simulation import SimulationResult, simulate
from mrctrl.wind import parse_wind_spec

from .geometric import GeometricController
from .lqr import LQRController
from .mpc.config import SOLVER_NAMES, MPCWeights
from .mpc.nmpc import NMPC

TRAJECTORIES: tuple[str, ...] = tuple(REFERENCES)
CONTROLLERS: tuple[str, ...] = ("mpc", "lqr", "se3")
SATURATION_MARGIN = 1e-3  # fraction of the omega^2 range counted as "at the limit"

METRIC_UNITS: dict[str, str] = {
    "position_rmse": "m", "max_position_error": "m", "attitude_rmse": "rad", "max_attitude_error": "rad",
    "saturation_time": "s", "saturation_fraction": "1", "solve_time_median": "s", "solve_time_p95": "s",
    "solve_time_p99": "s", "solve_time_max": "s", "deadline_misses": "count", "deadline_miss_fraction": "1",
    "fallbacks": "count", "control_steps": "count", "duration": "s", "control_period": "s",
}


def _default_airframe() -> Airframe:
    from mrctrl import airframes

    return airframes.default()


@dataclass(frozen=True)
class TrackingScenario:
    """One closed-loop run.

    Attributes
        trajectory: a reference name of :mod:`mrctrl.references` (hover, step, circle, figure8, lateral).
        reference_options: keyword arguments of that reference, as (name, value) pairs.
        gust: wind spec of :func:`mrctrl.wind.parse_wind_spec` (``none``, ``steady:..``, ``1cos:..``,
            ``dryden:..``, joined by ``+``).
        seed: seed of the stochastic wind and of the sensor noise.
        controller: ``"mpc"``, ``"lqr"`` or ``"se3"`` (:mod:`controllers.geometric`).  solver: the MPC solver
            (:data:`SOLVER_NAMES`).
        airframe: the vehicle (default: the paper's Hexa X).
        duration: simulated time [s]; None = the reference's suggested duration.
        observer: attach the disturbance observer (to either controller).
        mpc_period, lqr_period: control periods [s] (``lqr_period`` also for ``"se3"``).  horizon, dt: MPC
            horizon and shooting interval [s].
        weights: MPC weights (None = defaults).  plant_dt: plant step [s].
        sensor_noise: standard deviation(s) added to the measured 13-state, or None.
    """

    trajectory: str = "figure8"
    reference_options: tuple[tuple[str, Any], ...] = ()
    gust: str = "none"
    seed: int = 0
    controller: str = "mpc"
    solver: str = "fast"
    airframe: Airframe = field(default_factory=_default_airframe)
    duration: float | None = None
    observer: bool = True
    mpc_period: float = 0.02
    lqr_period: float = 0.01
    horizon: int = 20
    dt: float = 0.05
    weights: MPCWeights | None = None
    plant_dt: float = 1e-3
    sensor_noise: Any = None

    def __post_init__(self) -> None:
        if self.trajectory not in TRAJECTORIES and self.trajectory != "figure-eight":
            raise InputError(f"TrackingScenario.trajectory must be one of {TRAJECTORIES}, got {self.trajectory!r}")
        if self.controller not in CONTROLLERS:
            raise InputError(f"TrackingScenario.controller must be one of {CONTROLLERS}, got {self.controller!r}")
        if self.solver not in SOLVER_NAMES:
            raise InputError(f"TrackingScenario.solver must be one of {SOLVER_NAMES}, got {self.solver!r}")
        if not isinstance(self.airframe, Airframe):
            raise InputError(f"TrackingScenario.airframe must be an Airframe, got {type(self.airframe).__name__}")
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0):
            raise InputError(f"TrackingScenario.duration must be > 0 s or None, got {self.duration!r}")
        if isinstance(self.seed, bool) or int(self.seed) != self.seed or self.seed < 0:
            raise InputError(f"TrackingScenario.seed must be an integer >= 0, got {self.seed!r}")
        object.__setattr__(self, "reference_options", tuple(tuple(kv) for kv in dict(self.reference_options).items()))
        parse_wind_spec(self.gust, int(self.seed))  # validate the spec now, with its own message

    def reference(self) -> Any:
        """The reference trajectory object."""
        return get_reference(self.trajectory, **dict(self.reference_options))

    def wind(self) -> Any:
        """The wind field (seeded)."""
        return parse_wind_spec(self.gust, int(self.seed))

    def simulated_duration(self) -> float:
        """Simulated time [s], rounded to the plant step."""
        d = self.reference().suggested_duration if self.duration is None else self.duration
        return round(d / self.plant_dt) * self.plant_dt

    def build_controller(self, reference: Any) -> NMPC | LQRController | GeometricController:
        """The controller of this scenario, tracking ``reference``."""
        if self.controller == "lqr":
            return LQRController(self.airframe, reference, period=self.lqr_period, observer=self.observer)
        if self.controller == "se3":
            return GeometricController(self.airframe, reference, period=self.lqr_period, observer=self.observer)
        return NMPC(self.airframe, horizon=self.horizon, dt=self.dt, reference=reference, solver=self.solver,
                    weights=self.weights, observer=self.observer, control_period=self.mpc_period)

    def label(self) -> str:
        """A one-line description for plot titles."""
        solver = f" ({self.solver})" if self.controller == "mpc" else ""
        return f"{self.controller}{solver}, {self.trajectory}, gust {self.gust}, seed {self.seed}"


@dataclass(frozen=True)
class TrackingMetrics:
    """Closed-loop metrics (units in :data:`METRIC_UNITS`)."""

    position_rmse: float
    max_position_error: float
    attitude_rmse: float
    max_attitude_error: float
    saturation_time: float
    saturation_fraction: float
    solve_time_median: float
    solve_time_p95: float
    solve_time_p99: float
    solve_time_max: float
    deadline_misses: int
    deadline_miss_fraction: float
    fallbacks: int
    control_steps: int
    duration: float
    control_period: float
    completed: bool
    exit_status: str

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (the body of ``metrics.json``)."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class TrackingResult:
    """A run: its scenario, the simulation, the reference on the plant grid, the error signals, metrics."""

    scenario: TrackingScenario
    simulation: SimulationResult
    reference_position: np.ndarray
    reference_euler: np.ndarray
    position_error: np.ndarray
    attitude_error: np.ndarray
    solve_times: np.ndarray
    metrics: TrackingMetrics


def attitude_error_angle(quaternions: np.ndarray, reference_euler: np.ndarray) -> np.ndarray:
    """Rotation angle [rad] of R_ref^T R for quaternions (M, 4) [qw, qx, qy, qz] and reference ZYX angles (M, 3)."""
    q = np.asarray(quaternions, dtype=float)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    qr = euler_to_quaternion(reference_euler)
    dot = np.abs(np.sum(q * qr, axis=1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def saturation_mask(omega_squared: np.ndarray, airframe: Airframe) -> np.ndarray:
    """(M,) True where at least one working rotor is within SATURATION_MARGIN of a speed limit."""
    lo, hi = airframe.rotor_limits()
    working = hi > 0
    span = (hi - lo)[working]
    u = omega_squared[:, working]
    return np.any((u >= hi[working] - SATURATION_MARGIN * span) | (u <= lo[working] + SATURATION_MARGIN * span),
                  axis=1)


def compute_metrics(sim: SimulationResult, reference_position: np.ndarray, reference_euler: np.ndarray,
                    control_period: float) -> tuple[TrackingMetrics, np.ndarray, np.ndarray, np.ndarray]:
    """Metrics of a closed-loop run against the reference sampled on ``sim.t``.

    Returns (metrics, position error (M,) [m], attitude error (M,) [rad], solve times (K,) [s]).
    """
    pos_err = np.linalg.norm(sim.position - reference_position, axis=1)
    att_err = attitude_error_angle(sim.quaternion, reference_euler)
    dt = np.diff(sim.t)
    sat = saturation_mask(sim.omega_squared, sim.airframe)[:-1]
    duration = float(sim.t[-1] - sim.t[0])
    sat_time = float(np.sum(dt[sat]))
    log = sim.controller_log
    solve = np.array([float(e["solve_time"]) for e in log if "solve_time" in e], dtype=float)
    fallbacks = int(sum(bool(e.get("fallback", False)) for e in log))
    misses = int(np.sum(solve > control_period))
    pct = (lambda p: float(np.percentile(solve, p))) if solve.size else (lambda p: float("nan"))
    metrics = TrackingMetrics(
        position_rmse=float(np.sqrt(np.mean(pos_err**2))),
        max_position_error=float(np.max(pos_err)),
        attitude_rmse=float(np.sqrt(np.mean(att_err**2))),
        max_attitude_error=float(np.max(att_err)),
        saturation_time=sat_time,
        saturation_fraction=sat_time / duration if duration > 0 else 0.0,
        solve_time_median=pct(50), solve_time_p95=pct(95), solve_time_p99=pct(99),
        solve_time_max=float(np.max(solve)) if solve.size else float("nan"),
        deadline_misses=misses,
        deadline_miss_fraction=misses / solve.size if solve.size else 0.0,
        fallbacks=fallbacks,
        control_steps=len(log),
        duration=duration,
        control_period=float(control_period),
        completed=bool(sim.completed),
        exit_status=sim.status.value,
    )
    return metrics, pos_err, att_err, solve


def run_scenario(scenario: TrackingScenario, progress: bool = False) -> TrackingResult:
    """Run one closed-loop scenario at the plant rate with the controller at its own period (ZOH)."""
    reference = scenario.reference()
    controller = scenario.build_controller(reference)
    sim = simulate(scenario.airframe, scenario.simulated_duration(), x0=reference.initial_state(),
                   dt=scenario.plant_dt, controller=controller, wind=scenario.wind(),
                   sensor_noise=scenario.sensor_noise, seed=int(scenario.seed), progress=progress)
    sample = reference.sample(sim.t)
    ref_pos = np.asarray(sample.position, dtype=float)
    ref_eul = np.asarray(sample.euler, dtype=float)
    metrics, pos_err, att_err, solve = compute_metrics(sim, ref_pos, ref_eul, controller.period)
    return TrackingResult(scenario, sim, ref_pos, ref_eul, pos_err, att_err, solve, metrics)


# ---------------------------------------------------------------------------------------------- outputs
def scenario_dict(s: TrackingScenario) -> dict[str, Any]:
    """The scenario as JSON-friendly values (written into ``metrics.json``)."""
    return {
        "trajectory": s.trajectory, "reference_options": dict(s.reference_options), "gust": s.gust, "seed": s.seed,
        "controller": s.controller, "solver": s.solver if s.controller == "mpc" else None,
        "airframe": s.airframe.name, "tilt_deg": s.airframe.tilt_deg,
        "scheme": None if s.airframe.layout is None else s.airframe.layout.scheme,
        "observer": s.observer, "control_period": s.mpc_period if s.controller == "mpc" else s.lqr_period,
        "horizon": s.horizon if s.controller == "mpc" else None, "dt": s.dt if s.controller == "mpc" else None,
        "plant_dt": s.plant_dt, "duration": s.simulated_duration(),
    }


def write_outputs(result: TrackingResult, out_dir: str | Path, plots: bool = True) -> dict[str, Path]:
    """Write ``metrics.json``, ``data.npz``, ``data.csv``, ``controller_log.csv`` and the plots into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sim = result.simulation
    paths: dict[str, Path] = {}
    payload = dict(result.metrics.to_dict())
    payload["units"] = {k: v for k, v in METRIC_UNITS.items() if k in payload}
    payload["scenario"] = scenario_dict(result.scenario)
    payload["message"] = sim.message
    paths["metrics"] = out / "metrics.json"
    paths["metrics"].write_text(json.dumps(payload, indent=2, allow_nan=True) + "\n")

    cols = sim.columns()
    for i, axis in enumerate("xyz"):
        cols[f"ref_{axis}"] = result.reference_position[:, i]
    for i, name in enumerate(("roll", "pitch", "yaw")):
        cols[f"ref_{name}"] = result.reference_euler[:, i]
    cols["position_error"] = result.position_error
    cols["attitude_error"] = result.attitude_error
    paths["npz"] = out / "data.npz"
    log = sim.controller_log
    np.savez_compressed(paths["npz"], **cols,
                        control_t=np.array([e["t"] for e in log], dtype=float),
                        control_solve_time=np.array([e.get("solve_time", np.nan) for e in log], dtype=float),
                        control_fallback=np.array([bool(e.get("fallback", False)) for e in log]),
                        u_min=sim.airframe.rotor_limits()[0], u_max=sim.airframe.rotor_limits()[1])
    paths["csv"] = out / "data.csv"
    np.savetxt(paths["csv"], np.column_stack(list(cols.values())), delimiter=",", header=",".join(cols),
               comments="", fmt="%.10g")
    paths["controller_log"] = out / "controller_log.csv"
    with paths["controller_log"].open("w") as fh:
        fh.write("t,solve_time,status,fallback\n")
        for e in log:
            fh.write(f"{e['t']:.6f},{e.get('solve_time', float('nan')):.9g},{e.get('status', '')},"
                     f"{int(bool(e.get('fallback', False)))}\n")
    if plots:
        paths.update(write_plots(result, out))
    return paths


def write_plots(result: TrackingResult, out: Path) -> dict[str, Path]:
    """Position vs reference, errors, attitude, rotor speeds vs limits, wind, solve-time histogram."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sim, t = result.simulation, result.simulation.t
    title = f"{sim.airframe.name} (tilt {sim.airframe.tilt_deg:g} deg): {result.scenario.label()}"
    paths: dict[str, Path] = {}

    def save(fig: Any, name: str) -> None:
        fig.suptitle(title, fontsize=9)
        fig.tight_layout()
        paths[name] = out / f"{name}.png"
        fig.savefig(paths[name], dpi=110)
        plt.close(fig)

    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for i, (ax, lab) in enumerate(zip(axes, "xyz", strict=True)):
        ax.plot(t, sim.position[:, i], label="actual")
        ax.plot(t, result.reference_position[:, i], "--", label="reference")
        ax.set_ylabel(f"{lab} [m]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best")
    axes[-1].set_xlabel("time [s]")
    save(fig, "position")

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    a1.plot(t, result.position_error * 100)
    a1.set_ylabel("|position error| [cm]")
    a2.plot(t, np.degrees(result.attitude_error))
    a2.set_ylabel("attitude error [deg]")
    a2.set_xlabel("time [s]")
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
    save(fig, "errors")

    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    eul = np.degrees(sim.euler)
    for i, (ax, lab) in enumerate(zip(axes, ("roll", "pitch", "yaw"), strict=True)):
        ax.plot(t, eul[:, i], label="actual")
        ax.plot(t, np.degrees(result.reference_euler[:, i]), "--", label="reference")
        ax.set_ylabel(f"{lab} [deg]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best")
    axes[-1].set_xlabel("time [s]")
    save(fig, "attitude")

    fig, ax = plt.subplots(figsize=(8, 4))
    rpm = sim.rpm
    for i in range(rpm.shape[1]):
        ax.plot(t, rpm[:, i], lw=0.8, label=f"motor {i + 1}")
    ax.axhline(sim.airframe.max_rpm, color="k", ls="--", lw=1, label="limits")
    ax.axhline(float(np.sqrt(sim.airframe.rotor_limits()[0].max()) * 30 / np.pi), color="k", ls="--", lw=1)
    ax.set_ylabel("rotor speed [rpm]")
    ax.set_xlabel("time [s]")
    ax.legend(loc="best", fontsize=7, ncol=4)
    ax.grid(True, alpha=0.3)
    save(fig, "rotors")

    fig, ax = plt.subplots(figsize=(8, 3.5))
    for i, lab in enumerate("xyz"):
        ax.plot(t, sim.wind[:, i], label=f"wind {lab}")
    ax.set_ylabel("air velocity in E [m/s]")
    ax.set_xlabel("time [s]")
    ax.legend(loc="best")
    ax.grid(True, alpha=0.3)
    save(fig, "wind")

    fig, ax = plt.subplots(figsize=(6, 3.5))
    st = result.solve_times * 1e3
    if st.size:
        ax.hist(st, bins=50)
    ax.axvline(result.metrics.control_period * 1e3, color="r", ls="--", label="control period")
    ax.set_xlabel("solve time [ms]")
    ax.set_ylabel("control steps")
    ax.legend(loc="best")
    save(fig, "solve_time")
    return paths
