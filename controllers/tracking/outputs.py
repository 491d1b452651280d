"""The files of a tracking run, written as one folder (:class:`mrctrl.output.RunFolder`: staged, the manifest
last, renamed into place): ``metrics.json``, ``data.npz``, ``data.csv``, ``controller_log.csv`` and the plots
(:mod:`controllers.tracking.plots`).

``metrics.json`` is ``{"schema": 1, "kind": "mrctrl-tracking-metrics", "mrctrl_version", "outcome",
"severity", "outcome_reason", "metrics": {...}, "units": {...}, "scenario": {...}, "message", "loop",
"loop_note"}`` (``loop``: ``"compiled"`` when the run went in compiled blocks, whose solve times are block means,
``"python"`` otherwise, with ``loop_note`` saying why)
(:func:`load_metrics` reads it back); ``data.npz`` is :meth:`mrctrl.simulation.SimulationResult.to_npz` (read
back by ``SimulationResult.from_npz``) plus the reference, the errors and the control log. Column names of
the CSV/NPZ data carry their units (``t_s``, ``x_m``,
``ref_x_m``, ``position_error_m``, ...); motor numbers are 1-based.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np

from mrctrl.outcome import describe
from mrctrl.output import RunFolder, document, read_document, write_json, write_text

from .metrics import METRIC_UNITS, TrackingMetrics
from .run import TrackingResult
from .scenario import scenario_dict

METRICS_KIND = "mrctrl-tracking-metrics"
METRICS_SCHEMA = 1


def metrics_document(result: TrackingResult) -> dict[str, Any]:
    """The content of ``metrics.json``."""
    metrics = result.metrics.to_dict()
    return document(METRICS_KIND, METRICS_SCHEMA, **describe(result.status, result.message), metrics=metrics,
                    units={k: v for k, v in METRIC_UNITS.items() if k in metrics},
                    scenario=scenario_dict(result.scenario), message=result.simulation.message,
                    loop=result.simulation.loop, loop_note=result.simulation.loop_note)


def load_metrics(path: str | Path) -> tuple[TrackingMetrics, dict[str, Any]]:
    """(metrics, scenario dict) of a ``metrics.json`` (or of the run folder holding it); InputError naming the
    file when it is not one or of a newer schema."""
    p = Path(path)
    if p.is_dir():
        p = p / "metrics.json"
    data = read_document(p, METRICS_KIND, METRICS_SCHEMA)
    return TrackingMetrics.from_dict(data["metrics"]), data["scenario"]


def write_run_files(result: TrackingResult, folder: Path, plots: bool = True) -> dict[str, Path]:
    """Write the run's files into ``folder`` (already created); returns {name: path}."""
    sim = result.simulation
    paths: dict[str, Path] = {"metrics": write_json(folder / "metrics.json", metrics_document(result))}
    cols = sim.columns()
    for i, axis in enumerate("xyz"):
        cols[f"ref_{axis}_m"] = result.reference_position[:, i]
    for i, name in enumerate(("roll", "pitch", "yaw")):
        cols[f"ref_{name}_rad"] = result.reference_euler[:, i]
    for i, name in enumerate(("roll", "pitch", "yaw")):
        cols[f"target_{name}_rad"] = result.target_euler[:, i]
    cols["position_error_m"] = result.position_error
    cols["attitude_error_rad"] = result.attitude_error
    log = sim.controller_log
    lower, upper = sim.airframe.rotor_limits()
    extra = {name: cols[name] for name in cols if name.startswith(("ref_", "target_")) or name.endswith("_error_m")
             or name.endswith("_error_rad")}
    paths["npz"] = sim.to_npz(folder / "data.npz", extra={
        **extra, "control_t_s": np.array([e["t"] for e in log], dtype=float),
        "control_solve_time_s": np.array([e.get("solve_time", np.nan) for e in log], dtype=float),
        "control_fallback": np.array([bool(e.get("fallback", False)) for e in log]),
        "u_min_rad2_s2": lower, "u_max_rad2_s2": upper})
    buf = io.StringIO()
    np.savetxt(buf, np.column_stack(list(cols.values())), delimiter=",", header=",".join(cols), comments="",
               fmt="%.10g")
    paths["csv"] = write_text(folder / "data.csv", buf.getvalue())
    lines = ["t_s,solve_time_s,status,fallback,applied_at_s,late"]
    for e in log:
        applied = e.get("applied_at", e["t"])
        lines.append(f"{e['t']:.6f},{e.get('solve_time', float('nan')):.9g},{e.get('status', '')},"
                     f"{int(bool(e.get('fallback', False)))},{'' if applied is None else f'{applied:.6f}'},"
                     f"{int(bool(e.get('late', False)))}")
    paths["controller_log"] = write_text(folder / "controller_log.csv", "\n".join(lines) + "\n")
    if plots:
        from .plots import write_plots  # matplotlib only when plots are wanted

        paths.update(write_plots(result, folder))
    return paths


def write_outputs(result: TrackingResult, out_dir: str | Path, plots: bool = True, *, overwrite: bool = False
                  ) -> dict[str, Path]:
    """Write the run's folder ``out_dir`` in one piece (module docstring); a non-empty ``out_dir`` is refused
    unless ``overwrite`` and it holds an earlier run. Returns {name: path} in the published folder."""
    with RunFolder(out_dir, overwrite=overwrite, command="track",
                   details={"outcome": result.status.value}) as run:
        staged = write_run_files(result, run.dir, plots)
    return {name: run.path / p.relative_to(run.dir) for name, p in staged.items()}
