"""The NMPC section of ``mrctrl paper``: the flat default hexarotor and a tangentially tilted one tracking the
same references under the same gusts with the NMPC and the LQR and SE(3) baselines, side by side, and the disturbance
observer's effect under steady wind; then two small campaigns (:mod:`controllers.campaign`, on a Dask
LocalCluster of :data:`PAPER_WORKERS` processes): the ideal plant against the realistic one with the measured
computation delay for MPC (fast and IPOPT), LQR and SE(3) (:data:`REALISM_ARMS`), and the spread over
:data:`CAMPAIGN_SEEDS` gust realisations of every controller on both airframes, ideal and realistic."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from mrctrl.airframe import Airframe
from mrctrl.output import document, save_figure, write_json, write_text
from mrctrl.results import json_safe
from mrctrl.sections import Section, paper_airframes

from ..tracking import TrackingResult, TrackingScenario, attitude_error_angle, run_scenario, write_outputs
from .evidence import evidence_lines, load_evidence

TILT_DEG = 20.0
FIGURE8_GUST = "dryden:moderate"
LATERAL_GUST = "1cos:3,1,2,0,1,0"
STEADY_GUST = "steady:3,0,0"
SEED = 1
FIGURE8_DURATION = 12.0

PAPER_WORKERS = 2
"""Worker processes of the paper's campaigns (a LocalCluster; on 2 cores it halves their wall time)."""
REALISM_ARMS: tuple[tuple[str, str, str], ...] = (
    ("ideal", "none", "ideal plant, no delay (the paper's model)"),
    ("ideal", "measured", "ideal plant, measured delay"),
    ("realistic", "measured", "realistic plant, measured delay"),
)
"""(plant, delay, label) of the ideal-against-realistic comparison."""
REALISM_CONTROLLERS: tuple[tuple[str, str], ...] = (("mpc:fast", "MPC (fast)"), ("mpc:ipopt", "MPC (IPOPT)"),
                                                    ("lqr", "LQR"), ("se3", "SE(3)"))
REALISM_DURATION = FIGURE8_DURATION
"""s: simulated time of the ideal-against-realistic runs (the table's: the ramp and one whole figure-eight)."""
CAMPAIGN_SEEDS = 10
"""Gust realisations (seeds 0..N-1) per controller, airframe and plant in the spread campaign."""
CAMPAIGN_DURATION = 6.0
"""s: simulated time of each run of the spread campaign (the ramp and half a figure-eight: the paper's time
budget; longer runs lose more vehicles on the realistic plant, see the 12 s comparison)."""
CAMPAIGN_ARMS: tuple[tuple[str, str, str], ...] = (REALISM_ARMS[0], REALISM_ARMS[2])


CONTROLLER_LABELS = {"mpc": "MPC", "lqr": "LQR", "se3": "SE(3)"}


def _airframes(airframe: Airframe | None = None) -> list[tuple[str, Any]]:
    pa = paper_airframes(airframe)
    out = [("flat Hexa X" if pa.is_default else pa.flat.name, pa.flat)]
    if pa.tilted is not None:
        out.append((f"tangential {TILT_DEG:g}°", pa.tilted))
    return out


def _scenarios() -> list[tuple[str, dict[str, Any]]]:
    return [
        ("figure-eight, moderate Dryden", dict(trajectory="figure8", gust=FIGURE8_GUST, duration=FIGURE8_DURATION)),
        ("lateral full pose, 1-cos gust", dict(trajectory="lateral", gust=LATERAL_GUST, duration=6.0,
                                               reference_options=(("distance", 1.5), ("duration", 2.5)))),
    ]


def _row(label: str, af_label: str, ctrl: str, r: TrackingResult) -> str:
    m = r.metrics
    return (f"| {label} | {af_label} | {ctrl} | {m.position_rmse * 100:.2f} | {m.max_position_error * 100:.2f} | "
            f"{np.degrees(m.reference_attitude_rmse):.2f} / {np.degrees(m.max_reference_attitude_error):.2f} | "
            f"{np.degrees(m.attitude_rmse):.2f} | {m.saturation_time:.2f} | "
            f"{m.solve_time_median * 1e3:.2f} / {m.solve_time_p95 * 1e3:.2f} / {m.solve_time_max * 1e3:.2f} | "
            f"{m.deadline_misses} | {m.fallbacks} |")


def _figure(results: list[tuple[str, TrackingResult]], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    ref = results[0][1]
    span = np.ptp(ref.reference_position, axis=0)
    planar = span[0] > 0.05 and span[1] > 0.05
    axis = int(np.argmax(span))
    t_ref = ref.simulation.t
    if planar:
        axes[0].plot(ref.reference_position[:, 0], ref.reference_position[:, 1], "k--", lw=1.5, label="reference")
    else:
        axes[0].plot(t_ref, ref.reference_position[:, axis], "k--", lw=1.5, label="reference")
    for label, r in results:
        p = r.simulation.position
        if planar:
            axes[0].plot(p[:, 0], p[:, 1], lw=1, label=label)
        else:
            axes[0].plot(r.simulation.t, p[:, axis], lw=1, label=label)
        axes[1].plot(r.simulation.t, r.position_error * 100, lw=1, label=label)
        axes[2].plot(r.simulation.t, np.degrees(attitude_error_angle(r.simulation.quaternion, r.reference_euler)),
                     lw=1, label=label)
    if planar:
        axes[0].set_xlabel("x [m]")
        axes[0].set_ylabel("y [m]")
        axes[0].axis("equal")
    else:
        axes[0].set_xlabel("time [s]")
        axes[0].set_ylabel(f"{'xyz'[axis]} [m]")
    axes[1].set_ylabel("|position error| [cm]")
    axes[2].set_ylabel("attitude off the level reference [deg]")
    for a in axes[1:]:
        a.set_xlabel("time [s]")
    for a in axes:
        a.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def paper_section(out_dir: Path, progress: bool = True, airframe: Airframe | None = None) -> Section:
    """Run the comparison, write its figures and per-run metrics into ``out_dir``, return the
    :class:`~mrctrl.sections.Section`."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    lines = [
        "Closed loop: the 13-state quaternion plant integrated by RK4 at 1 kHz with the wind acting through the "
        "body drag on the air-relative velocity; NMPC (N = 20, dt = 0.05 s, 50 Hz, real-time iteration: one "
        "Gauss-Newton QP per step, the whole step one compiled call, the QP solved on the OCP structure by "
        "Riccati recursions, an active-set method over the rotor limits (an interior-point method on the same "
        "recursions when its changes run out), with HPIPM when that answer is not "
        "certified) against two baselines at 100 Hz followed by "
        "the QP allocator: an LQR at hover (`control.lqr`) and a geometric SE(3) controller (Lee et al. 2010; "
        "thrust vectoring on the flat airframe, full pose on the tilted one); all with the momentum disturbance "
        "observer. Same references, "
        f"same gusts (seed {SEED}: one realisation, on the ideal plant; the realistic plant and the spread over "
        f"{CAMPAIGN_SEEDS} seeds follow below). Attitude off the reference: the rotation angle between actual and "
        "reference attitude (the references keep the attitude level); attitude vs target: the same angle against "
        "the attitude the controllers target (`controllers.targets.attitude_target`: the reference on the tilted "
        "airframe, the bank that vectors the thrust on the flat one).",
        "",
        "| scenario | airframe | controller | pos. RMSE [cm] | max pos. [cm] | att. off reference RMSE / max [deg] | "
        "att. vs target RMSE [deg] | saturated [s] | solve median / p95 / max [ms] | deadline misses | fallbacks |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    summary: dict[str, Any] = {}
    figures = []
    for s_label, kw in _scenarios():
        runs: list[tuple[str, TrackingResult]] = []
        for af_label, af in _airframes(airframe):
            for ctrl in ("mpc", "lqr", "se3"):
                scenario = TrackingScenario(controller=ctrl, airframe=af, seed=SEED, **kw)
                result = run_scenario(scenario, progress=progress)
                name = f"{kw['trajectory']}_{'tilted' if af.tilt_deg else 'flat'}_{ctrl}"
                write_outputs(result, out_dir / "runs" / name, plots=False)
                summary[name] = result.metrics.to_dict()
                runs.append((f"{af_label}, {CONTROLLER_LABELS[ctrl]}", result))
                lines.append(_row(s_label, af_label, CONTROLLER_LABELS[ctrl], result))
        fig = f"mpc_{kw['trajectory']}.png"
        _figure(runs, out_dir / fig, s_label)
        figures.append((s_label, fig))
    flat = paper_airframes(airframe).flat
    obs_runs = []
    for observer in (False, True):
        scenario = TrackingScenario(trajectory="hover", gust=STEADY_GUST, controller="mpc", airframe=flat,
                                    duration=8.0, observer=observer, seed=SEED)
        result = run_scenario(scenario, progress=progress)
        name = f"hover_steady_{'observer' if observer else 'no_observer'}"
        write_outputs(result, out_dir / "runs" / name, plots=False)
        summary[name] = result.metrics.to_dict()
        obs_runs.append((f"MPC {'with' if observer else 'without'} observer", result))
    _figure(obs_runs, out_dir / "mpc_observer.png", f"hover in steady wind {STEADY_GUST}")
    (out_dir / "mpc_summary.json").write_text(json.dumps(json_safe(summary), indent=2, allow_nan=False) + "\n")

    def final_offset(r: TrackingResult) -> float:
        last = r.simulation.t >= r.simulation.t[-1] - 2.0
        return float(np.mean(r.position_error[last]))

    lines += ["", "Figures: the path in the horizontal plane (or the position along the manoeuvre), the position "
              "error and the attitude off the level reference against time.", ""]
    for label, fig in figures:
        lines += [f"![{label}]({fig})", ""]
    no_obs, with_obs = obs_runs[0][1], obs_runs[1][1]
    lines += [
        "### Disturbance observer: offset removal",
        "",
        f"Hover of the flat Hexa X in a steady {STEADY_GUST.split(':')[1]} m/s wind: mean position error over the "
        f"last 2 s **{final_offset(no_obs) * 100:.2f} cm without** the observer, "
        f"**{final_offset(with_obs) * 100:.2f} cm with** it (the observer's force estimate feeds the MPC's "
        "disturbance parameter, which removes the offset the drag force would leave).",
        "",
        "![observer](mpc_observer.png)",
        "",
        "Reading: the tilted airframe generates lateral force without tilting, so it tracks the level-attitude "
        "references with a small attitude error, while the flat one has to bank (far off the level reference, close to "
        "its thrust-vectoring target) and lags. "
        "The LQR, designed at hover, has no preview of the reference; on the flat airframe it can only tilt "
        "once a position error has built up, hence its larger lag; the SE(3) controller feeds the reference's "
        "acceleration and the desired body rates forward and has no such lag. Per-run metrics: `runs/*/metrics.json`, "
        "`mpc_summary.json`.",
        "",
    ]
    campaigns = run_campaigns(out_dir, airframe, progress)
    realism_result, realism = campaigns["realism"]
    spread_result, spread = campaigns["spread"]
    lines += _realism_section(realism, out_dir, _airframes(airframe)[-1][0], campaigns["load"],
                              realism_result.wall_time)
    spread_lines, groups = _spread_section(spread, out_dir, spread_result.wall_time)
    lines += spread_lines
    if airframe is None:  # the stored campaigns flew the paper's hexarotor
        lines += evidence_lines(load_evidence())
    keep = ["controller", "plant", "delay", "seed", "status", "outcome", "outcome_reason", "position_rmse",
            "max_position_error", "solve_time_median", "solve_time_p95", "deadline_misses", "control_steps",
            "fallback_fraction", "command"]
    write_json(out_dir / "mpc_campaigns.json", document(
        "mrctrl-paper-mpc-campaigns", 1, realism=realism[keep].to_dict("records"), spread=groups,
        realism_status=realism_result.status, spread_status=spread_result.status,
        wall_time=campaigns["wall_time"], load_average=campaigns["load"], workers=PAPER_WORKERS))
    lines += [f"Section run time {time.perf_counter() - t_start:.1f} s (the campaigns {campaigns['wall_time']:.1f} s).",
              ""]
    return Section("Nonlinear MPC: trajectory tracking under wind gusts", "\n".join(lines))


# ---------------------------------------------------------------------------------------------- campaigns
def _airframe_entries(airframe: Airframe | None, folder: Path) -> dict[str, dict[str, Any]]:
    """{label: [[airframes]] entry} of the section's airframes: presets for the paper's Hexa X, else TOML files
    written into ``folder/airframes`` (the spec names them relative to its folder)."""
    from mrctrl import airframes
    from mrctrl.airframe_io import save_airframe

    entries = {}
    for label, af in _airframes(airframe):
        if af == airframes.default():
            entry: dict[str, Any] = {"preset": "default"}
        elif af == airframes.default(tilt_deg=TILT_DEG, scheme="tangential"):
            entry = {"preset": "default", "tilt": TILT_DEG, "scheme": "tangential"}
        else:
            name = "flat" if not af.tilt_deg else f"tangential_{TILT_DEG:g}"
            save_airframe(af, folder / "airframes" / f"{name}.toml")
            entry = {"file": f"airframes/{name}.toml"}
        entries[label] = {**entry, "label": label}
    return entries


def _campaign_specs(airframe: Airframe | None, folder: Path) -> dict[str, Path]:
    """Write the two campaign specs into ``folder`` (``realism.toml``, ``spread.toml``); returns their paths."""
    import tomli_w

    entries = _airframe_entries(airframe, folder)
    labels = list(entries)
    tilted = labels[-1]  # the tangential design when there is one, else the flat airframe
    specs = {
        "realism": {"name": "mpc-realism", "duration": REALISM_DURATION, "seeds": [SEED],
                    "trajectories": ["figure8"], "gusts": [FIGURE8_GUST],
                    "controllers": [c for c, _ in REALISM_CONTROLLERS], "plants": ["ideal", "realistic"],
                    "delays": ["none", "measured"], "airframes": [entries[tilted]],
                    "exclude": [{"plant": "realistic", "delay": "none"}]},
        "spread": {"name": "mpc-spread", "duration": CAMPAIGN_DURATION, "seeds": CAMPAIGN_SEEDS,
                   "trajectories": ["figure8"], "gusts": [FIGURE8_GUST], "controllers": ["mpc", "lqr", "se3"],
                   "plants": ["ideal", "realistic"], "delays": ["none", "measured"],
                   "airframes": [entries[label] for label in labels],
                   "exclude": [{"plant": "ideal", "delay": "measured"}, {"plant": "realistic", "delay": "none"}]},
    }
    paths = {}
    for name, data in specs.items():
        paths[name] = folder / f"{name}.toml"
        write_text(paths[name], f"# mrctrl campaign spec of the paper's MPC section: mrctrl campaign run {name}.toml "
                                f"--out {name}\n" + tomli_w.dumps(data))
    return paths


def run_campaigns(out_dir: Path, airframe: Airframe | None = None, progress: bool = True,
                  workers: int = PAPER_WORKERS) -> dict[str, Any]:
    """Write and run the section's two campaigns into ``out_dir/campaigns`` (one cluster for both); returns
    {name: (CampaignResult, DataFrame of its table)} plus ``"wall_time"`` [s] and ``"load"`` (the 1-min load
    average before the runs)."""
    import os

    import pandas as pd

    from ..campaign import load_spec, local_client, run_campaign

    folder = out_dir / "campaigns"
    folder.mkdir(parents=True, exist_ok=True)
    paths = _campaign_specs(airframe, folder)
    t0 = time.perf_counter()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    out: dict[str, Any] = {}

    def go(**where: Any) -> None:
        for name, path in paths.items():
            result = run_campaign(load_spec(path), folder / name, progress=progress, **where)
            out[name] = (result, pd.read_parquet(result.results))

    if workers:
        with local_client(workers) as client:
            go(client=client)
    else:
        go(workers=0)
    out["wall_time"] = time.perf_counter() - t0
    out["load"] = load
    return out


def _arm(df: Any, plant: str, delay: str) -> Any:
    return df[(df["plant"] == plant) & (df["delay"] == delay)]


def _flattery(ideal: Any, real: Any) -> str:
    """One clause: how much worse the realistic run is than the ideal one."""
    ratio = real["position_rmse"] / ideal["position_rmse"]
    if real["severity"] == "failed":
        why = real["outcome_reason"].split(";")[0]
        return (f"the realistic run **{real['outcome'].replace('_', ' ')}** ({why}; maximum error "
                f"{real['max_position_error'] * 100:.0f} cm against {ideal['max_position_error'] * 100:.2f} cm): the "
                "paper's model (ideal plant, no delay) hid the loss of the vehicle")
    return (f"RMSE {ideal['position_rmse'] * 100:.2f} → {real['position_rmse'] * 100:.2f} cm, "
            f"{ratio:.0f}× worse (maximum {ideal['max_position_error'] * 100:.2f} → "
            f"{real['max_position_error'] * 100:.2f} cm), outcome {real['outcome']}: the paper's model (ideal plant, "
            f"no delay) flattered it by a factor {ratio:.0f}")


def _realism_section(df: Any, out_dir: Path, label: str, load: float, wall: float) -> list[str]:
    lines = [
        "### Ideal against realistic plant, with the measured computation delay",
        "",
        f"The figure-eight under moderate Dryden turbulence (seed {SEED}, {REALISM_DURATION:g} s) on the "
        f"{label} design, flown three ways: on the **ideal plant** (the controllers' own model, the commands "
        "applied at once: the runs of the table above), on the ideal plant with the **measured delay** (each "
        "command reaches the motors after the controller's actual solve time, its CPU time, on this machine; a solve "
        "longer than the period holds the previous command and the late one is dropped) and on the **realistic "
        "plant** (`--plant realistic`: the airframe's 30/60 ms motor lag, rotor drag and inflow, dispersed mass, "
        "inertia, centre of gravity and rotor coefficients, noisy and 10 ms late sensors at 100 Hz; see "
        "`mrctrl/plant.py`) with the measured delay. Every controller predicts the measured state over the "
        "sensor latency and its measured computation delay (`controllers.latency`), and on the realistic plant "
        "the NMPC predicts with the airframe's motor lag (`MPCConfig.motor_model`). "
        f"Solve times are this machine's ({PAPER_WORKERS} runs in parallel on {_cores()} "
        f"cores, 1-min load average {load:.1f} before the runs), so the IPOPT rows change with the machine, and "
        "so do, less, the realistic rows (their measured delay adds to the sensor latency and the motor lag).",
        "",
        "| controller | plant, delay | pos. RMSE [cm] | max pos. [cm] | outcome | solve median / p95 [ms] | "
        "deadline misses | fallback fraction |",
        "|---|---|---|---|---|---|---|---|",
    ]
    sentences = []
    for ctrl, clabel in REALISM_CONTROLLERS:
        rows = {}
        for plant, delay, alabel in REALISM_ARMS:
            sel = _arm(df[df["controller"] == ctrl], plant, delay)
            if not len(sel):
                continue
            r = sel.iloc[0]
            rows[(plant, delay)] = r
            if r["status"] != "ok":
                lines.append(f"| {clabel} | {alabel} | - | - | no result: {r['error']} | - | - | - |")
                continue
            lines.append(f"| {clabel} | {alabel} | {r['position_rmse'] * 100:.2f} | "
                         f"{r['max_position_error'] * 100:.2f} | {r['outcome']} | {r['solve_time_median'] * 1e3:.2f}"
                         f" / {r['solve_time_p95'] * 1e3:.2f} | {int(r['deadline_misses'])} / "
                         f"{int(r['control_steps'])} | {r['fallback_fraction']:.3f} |")
        ideal, late, real = (rows.get((p, d)) for p, d, _ in REALISM_ARMS)
        if ideal is None or real is None or ideal["status"] != "ok" or real["status"] != "ok":
            continue
        text = f"**{clabel}**: " + _flattery(ideal, real)
        if late is not None and late["status"] == "ok":
            misses = (f"{int(late['deadline_misses'])} of {int(late['control_steps'])} deadlines missed, median "
                      f"solve {late['solve_time_median'] * 1e3:.1f} ms against a {late['control_period'] * 1e3:.0f} "
                      "ms period")
            if late["severity"] == "failed":
                text += (f"; the measured delay alone, on the ideal plant, already loses the vehicle ({misses}; "
                         f"{late['outcome']})")
            elif late["severity"] == "degraded":
                text += f"; the measured delay alone, on the ideal plant, degrades it ({misses})"
            else:
                text += (f"; the measured delay alone changes little ({misses}; RMSE "
                         f"{late['position_rmse'] * 100:.2f} cm)")
        sentences.append(text + ".")
    _realism_figure(df, out_dir / "mpc_realism.png")
    return [*lines, "", *sentences, "", "![ideal against realistic plant](mpc_realism.png)", "",
            f"Reproduce: `mrctrl campaign run campaigns/realism.toml --out campaigns/realism` (table "
            f"`campaigns/realism/results.parquet`, each row with its `mrctrl track` command); campaign wall time "
            f"{wall:.1f} s.", ""]


def _cores() -> int:
    import os

    return os.cpu_count() or 1


def _realism_figure(df: Any, path: Path) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4))
    axes = fig.subplots(1, 2)
    xs = np.arange(len(REALISM_CONTROLLERS))
    colors = ("tab:blue", "tab:orange", "tab:red")
    for ax, col, ylabel in ((axes[0], "position_rmse", "position RMSE [cm]"),
                            (axes[1], "max_position_error", "maximum position error [cm]")):
        top = 1.0
        for k, (plant, delay, alabel) in enumerate(REALISM_ARMS):
            vals, marks = [], []
            for ctrl, _ in REALISM_CONTROLLERS:
                sel = _arm(df[(df["controller"] == ctrl) & (df["status"] == "ok")], plant, delay)
                vals.append(float(sel[col].iloc[0]) * 100 if len(sel) else np.nan)
                marks.append(sel["outcome"].iloc[0] if len(sel) else "")
            x = xs + (k - 1) * 0.27
            ax.bar(x, vals, 0.27, color=colors[k], label=alabel)
            for xi, v, m in zip(x, vals, marks, strict=True):
                if m and m != "completed" and np.isfinite(v):
                    ax.text(xi, v * 1.15, m.replace("_", " "), rotation=90, ha="center", va="bottom", fontsize=7)
            top = max(top, float(np.nanmax(vals))) if np.isfinite(vals).any() else top
        ax.set_yscale("log")
        ax.set_ylim(top=top * 40)
        ax.set_xticks(xs, [lab for _, lab in REALISM_CONTROLLERS])
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3, axis="y")
    axes[0].legend(fontsize=7, loc="upper left")
    fig.suptitle("figure-eight, moderate Dryden: ideal plant against realistic plant with the measured delay "
                 "(labels: outcomes other than completed)", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


def _spread_stats(g: Any) -> dict[str, Any]:
    from mrctrl.statistics import percentile, wilson_interval

    ok = g[g["status"] == "ok"]
    n = len(ok)
    lost = int((ok["severity"] == "failed").sum())
    done = int((ok["outcome"] == "completed").sum())
    return {"runs": len(g), "with_result": n, "completed": done, "completed_ci": wilson_interval(done, n),
            "lost": lost, "lost_ci": wilson_interval(lost, n),
            "rmse_median": percentile(ok["position_rmse"], 50), "rmse_p90": percentile(ok["position_rmse"], 90),
            "rmse_max": float(ok["position_rmse"].max()) if n else float("nan"),
            "max_error_median": percentile(ok["max_position_error"], 50),
            "max_error_max": float(ok["max_position_error"].max()) if n else float("nan")}


def _spread_section(df: Any, out_dir: Path, wall: float) -> tuple[list[str], list[dict[str, Any]]]:
    lines = [
        "### The spread over gust realisations (a campaign)",
        "",
        f"One Dryden realisation says little: a campaign of {CAMPAIGN_SEEDS} seeds (0..{CAMPAIGN_SEEDS - 1}) × "
        f"{df['airframe'].nunique()} airframes × 3 controllers × 2 plants ({CAMPAIGN_DURATION:g} s figure-eights, "
        f"moderate Dryden; {len(df)} runs on a Dask LocalCluster of {PAPER_WORKERS} workers, {wall:.1f} s). The "
        "seed sets the turbulence, the realistic plant's dispersion and its sensor noise; runs with the same seed "
        "fly through the same gusts. Rates with Wilson 95 % intervals. The runs are half as long as the comparison "
        "above, so they count fewer lost vehicles on the realistic plant than longer runs would.",
        "",
        "| airframe | controller | plant, delay | completed | vehicle lost | pos. RMSE median / p90 / max [cm] | "
        "max pos. median / max [cm] |",
        "|---|---|---|---|---|---|---|",
    ]
    groups = []
    for af in df["airframe"].unique():
        for ctrl in ("mpc:fast", "lqr", "se3"):
            for plant, delay, alabel in CAMPAIGN_ARMS:
                g = _arm(df[(df["airframe"] == af) & (df["controller"] == ctrl)], plant, delay)
                if not len(g):
                    continue
                st = {"airframe": af, "controller": ctrl, "plant": plant, "delay": delay, **_spread_stats(g)}
                ok = g[(g["status"] == "ok")].sort_values("position_rmse", ascending=False)
                seeds = ok["seed"].tolist()
                st["seed_rank"] = seeds.index(SEED) + 1 if SEED in seeds else None  # 1 = the worst
                groups.append(st)
                n = st["with_result"]
                c, lost = st["completed_ci"], st["lost_ci"]
                lines.append(
                    f"| {af} | {CONTROLLER_LABELS[ctrl.split(':')[0]]} | {alabel.split(' (')[0]} | "
                    f"{st['completed']}/{n} [{c[0] * 100:.0f}, {c[1] * 100:.0f} %] | "
                    f"{st['lost']}/{n} [{lost[0] * 100:.0f}, {lost[1] * 100:.0f} %] | "
                    f"{st['rmse_median'] * 100:.2f} / {st['rmse_p90'] * 100:.2f} / {st['rmse_max'] * 100:.2f} | "
                    f"{st['max_error_median'] * 100:.2f} / {st['max_error_max'] * 100:.2f} |")
    ideal = [g for g in groups if g["plant"] == "ideal" and g["seed_rank"] is not None]
    ranks = ", ".join(f"{g['seed_rank']} ({CONTROLLER_LABELS[g['controller'].split(':')[0]]}, {g['airframe']})"
                      for g in ideal)
    best = []
    for plant, delay, alabel in CAMPAIGN_ARMS:
        per = []
        for af in df["airframe"].unique():
            cands = [g for g in groups if g["airframe"] == af and g["plant"] == plant and g["delay"] == delay]
            if cands:
                b = min(cands, key=lambda g: g["rmse_median"])
                per.append(f"{CONTROLLER_LABELS[b['controller'].split(':')[0]]} on the {af} "
                           f"({b['rmse_median'] * 100:.2f} cm)")
        best.append(f"{alabel.split(' (')[0]}: {', '.join(per)}")
    _spread_figure(df, out_dir / "mpc_campaign.png")
    lines += ["", "Smallest median position RMSE per airframe — " + "; ".join(best) + ".", "",
              f"Seed {SEED}, the realisation of the single-run table above, ranks {ranks} by position RMSE among "
              f"the {CAMPAIGN_SEEDS} seeds on the ideal plant (1 = the worst): a single realisation is one sample "
              "of a spread that a table of single runs cannot show.", "",
              "![position RMSE over the campaign](mpc_campaign.png)", "",
              "Reproduce or enlarge (edit `seeds`): `mrctrl campaign run campaigns/spread.toml --out "
              "campaigns/spread`; `mrctrl campaign report campaigns/spread` writes the full statistics "
              "(ECDFs, box plots, outcome rates, solve times, the worst runs with their commands).", ""]
    return lines, groups


def _spread_figure(df: Any, path: Path) -> None:
    from matplotlib.figure import Figure

    from mrctrl.statistics import ecdf

    fig = Figure(figsize=(12, 4.2))
    axes = fig.subplots(1, 2, sharex=True, sharey=True)
    styles = {"mpc:fast": "-", "lqr": "--", "se3": ":"}
    for ax, (plant, delay, alabel) in zip(axes, CAMPAIGN_ARMS, strict=True):
        for k, af in enumerate(df["airframe"].unique()):
            for ctrl, ls in styles.items():
                g = _arm(df[(df["airframe"] == af) & (df["controller"] == ctrl) & (df["status"] == "ok")],
                         plant, delay)
                x, f = ecdf(g["position_rmse"])
                if x.size:
                    ax.step(np.r_[x[0], x] * 100, np.r_[0.0, f], where="post", ls=ls, color=f"C{k}",
                            label=f"{af}, {CONTROLLER_LABELS[ctrl.split(':')[0]]}")
        ax.set_xscale("log")
        ax.set_title(alabel, fontsize=9)
        ax.set_xlabel("position RMSE [cm]")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel(f"fraction of the {CAMPAIGN_SEEDS} seeds")
    axes[0].legend(fontsize=7, loc="lower right")
    fig.suptitle(f"figure-eight, moderate Dryden, {CAMPAIGN_DURATION:g} s: empirical distribution over the seeds",
                 fontsize=9)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
