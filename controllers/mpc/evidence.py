"""The stored evidence of the paper's "real-vehicle control" subsection: issue 19's 20-seed campaigns on the
realistic plant (``bench/campaigns/real_vehicle.toml`` and ``indi.toml``), summarised per cell.

The campaigns take about an hour on two cores, too long to run inside ``mrctrl paper``; the paper shows
the summary that ``python bench/real_vehicle_evidence.py DIR [DIR ...]`` wrote from their result tables
(:func:`summarise`), with the commit, the date and the command that reproduces it, and says that it is a
stored measurement. Summary per (airframe, trajectory, controller): runs, completed runs, median and p90 of
the per-run position RMSE [m] over all runs (a run that did not complete counts with its RMSE, a missing one
as infinite, null in the file), and per cell the NMPC's median over the best other controller's and whether
its p90 is lower.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from mrctrl.errors import InputError
from mrctrl.output import document, read_document, write_json

KIND = "mrctrl-real-vehicle-evidence"
SCHEMA = 1
STORED = "real_vehicle_evidence.json"
"""The file in this package that the paper reads."""
NMPC = "mpc:fast"


def summarise(table: Any) -> list[dict[str, Any]]:
    """Per-cell statistics of campaign result rows (a pandas DataFrame with the columns ``airframe``,
    ``trajectory``, ``controller``, ``outcome``, ``position_rmse``): one dict per (airframe, trajectory) with
    ``controllers`` {name: {runs, completed, median, p90}} and the NMPC's ``ratio`` (its median over the best
    other median) and ``p90_lowest`` (its p90 below every other's), None without an NMPC or a baseline."""
    need = {"airframe", "trajectory", "controller", "outcome", "position_rmse"}
    missing = sorted(need - set(getattr(table, "columns", ())))
    if missing:
        raise InputError(f"the campaign table has no column(s) {missing}")
    cells = []
    for (airframe, trajectory), rows in table.groupby(["airframe", "trajectory"], sort=False):
        stats = {}
        for controller, runs in rows.groupby("controller", sort=False):
            rmse = np.asarray(runs["position_rmse"], dtype=float)
            rmse = np.where(np.isfinite(rmse), rmse, np.inf)
            stats[str(controller)] = {"runs": int(rmse.size), "completed": int((runs["outcome"] == "completed").sum()),
                                      "median": float(np.median(rmse)), "p90": float(np.quantile(rmse, 0.9))}
        others = {k: v for k, v in stats.items() if k != NMPC}
        ratio = p90_lowest = None
        if NMPC in stats and others:
            best = min(v["median"] for v in others.values())
            ratio = stats[NMPC]["median"] / best if best > 0 else math.inf
            p90_lowest = all(stats[NMPC]["p90"] <= v["p90"] for v in others.values())
        cells.append({"airframe": str(airframe), "trajectory": str(trajectory), "controllers": stats, "ratio": ratio,
                      "p90_lowest": p90_lowest})
    return cells


def write_evidence(path: str | Path, cells: list[dict[str, Any]], *, commit: str, date: str, specs: list[str],
                   command: str) -> Path:
    """Write the summary (atomically, with its schema) for :func:`load_evidence`."""
    return write_json(path, document(KIND, SCHEMA, commit=commit, date=date, specs=list(specs), command=command,
                                     cells=cells))


def load_evidence(path: str | Path | None = None) -> dict[str, Any]:
    """The stored summary (this package's :data:`STORED` by default); InputError naming a bad file."""
    if path is None:
        with resources.as_file(resources.files(__package__) / STORED) as p:
            return read_document(p, KIND, SCHEMA)
    return read_document(path, KIND, SCHEMA)


def _cm(value: float | None) -> str:
    """Metres as centimetres with two decimals; "inf" for a value that is not finite (None in the JSON)."""
    return "inf" if value is None or not math.isfinite(value) else f"{100 * value:.2f}"


def evidence_lines(evidence: dict[str, Any]) -> list[str]:
    """The paper's Markdown for ``evidence``: where it comes from, the table and the verdicts."""
    cells = evidence["cells"]
    names = list(dict.fromkeys(name for cell in cells for name in cell["controllers"]))
    label = {"mpc:fast": "NMPC", "lqr": "LQR", "se3": "SE(3)", "lqr+indi": "LQR + INDI", "se3+indi": "SE(3) + INDI"}
    lines = [
        "### Real-vehicle control: 20-seed campaigns on the realistic plant",
        "",
        f"A stored measurement, not re-run by this command (the campaigns take about an hour on two cores): "
        f"`{evidence['command']}` on commit {evidence['commit']}, {evidence['date']} (specs "
        f"{', '.join(f'`{s}`' for s in evidence['specs'])}). The realistic plant (the airframe's motor lag, "
        "dispersed by 10 %, rotor drag and inflow, dispersed mass, inertia, centre of gravity and rotor "
        "coefficients, 10 ms late noisy sensors at 100 Hz), moderate Dryden turbulence, every controller with "
        "its airframe-derived defaults. Median / p90 of the per-run position RMSE [cm] and completed runs; the "
        "last column is the NMPC's median over the best of the others.",
        "",
        "| airframe | trajectory | " + " | ".join(label.get(n, n) for n in names) + " | NMPC / best other |",
        "|---|---|" + "---|" * len(names) + "---|",
    ]
    for cell in cells:
        row = []
        for name in names:
            s = cell["controllers"].get(name)
            row.append("-" if s is None else f"{_cm(s['median'])} / {_cm(s['p90'])} ({s['completed']}/{s['runs']})")
        ratio = "-" if cell["ratio"] is None else f"{cell['ratio']:.2f}"
        lines.append(f"| {cell['airframe']} | {cell['trajectory']} | " + " | ".join(row) + f" | {ratio} |")
    ratios = [c["ratio"] for c in cells if c["ratio"] is not None]  # None also for an infinite one (JSON)
    nmpc = [c["controllers"][NMPC] for c in cells if NMPC in c["controllers"]]
    if ratios and nmpc:
        lines += ["", f"The NMPC completed {sum(s['completed'] for s in nmpc)} of {sum(s['runs'] for s in nmpc)} runs; "
                      f"its median is {min(ratios):.2f}-{max(ratios):.2f}x the best other controller's, and its p90 "
                      f"is the lowest in {sum(bool(c['p90_lowest']) for c in cells)} of {len(ratios)} cells."]
    return lines + [""]
