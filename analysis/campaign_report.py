"""Statistics of a campaign (``mrctrl campaign report``): read ``results.parquet`` only -- nothing is
re-simulated -- and write ``report.md``, ``summary.json`` and figures.

* :func:`load_campaign` (folder or table) -> pandas DataFrame, one row per run (the columns of
  :data:`controllers.campaign.COLUMNS`: run key, axis values, status, outcome, every metric, solve times,
  wall time, mrctrl version, the reproducing ``mrctrl track`` command); ``df.attrs["spec"]`` is the spec.
* :func:`campaign_statistics` (DataFrame) -> DataFrame, one row per group: the varying axes among
  controller, airframe, plant, delay, failure, trajectory and gust (controller and airframe always). Columns:
  ``runs``; ``with_result`` (runs whose ``status`` is ``ok``); ``errors`` (runs that raised or lost their
  worker); per outcome (completed, landed runs included; degraded, tracking_lost, crashed, lost, diverged,
  controller_error, battery_empty) its count,
  ``rate_OUTCOME`` (of the runs with a result) and the Wilson 95 % interval ``low_OUTCOME`` /
  ``high_OUTCOME`` (:func:`mrctrl.statistics.wilson_interval`), and the same for ``failed`` (every outcome of
  severity failed: the vehicle was lost) and ``survived`` (its complement, the survival rate after a rotor
  failure on the failure axis); ``detected``, ``detection_median`` [s] and ``false_detections`` of a failure
  detector (``detection = "detect"``); position RMSE and maximum position error [m]: ``*_median``,
  ``*_p90``, ``*_max``; solve times [s]: ``solve_median`` (median over runs of each run's median),
  ``solve_p95`` (median of the runs' p95), ``solve_p99_max`` (the largest p99 of any run), ``solve_max``;
  ``saturation_median`` (of the runs' saturation fractions) and ``rotor_rate_median`` [1/s] (of their
  rotor-speed RMS rates: the actuator activity); ``deadline_misses`` (sum), ``deadline_miss_runs`` (runs with
  at least one), ``deadline_miss_fraction`` (misses / control steps, pooled), ``fallback_fraction`` (pooled).
* :func:`worst_runs` -> the runs that went worst (lost vehicle first, then the largest maximum error), each
  with its command.
* :func:`write_campaign_report` (folder) -> :class:`CampaignReport`: the report folder, written in one piece
  (:class:`mrctrl.output.RunFolder`). ``summary.json`` is a versioned document (``{"schema": 1, "kind":
  "mrctrl-campaign-report", "mrctrl_version", "campaign", "group_by", "groups": [...], "comparisons": [...]
  (:func:`analysis.comparison.cell_comparisons`: paired tests over the seeds, a recommendation per cell),
  "worst": [...],
  "errors": [...]}``) holding every number ``report.md`` shows.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mrctrl.errors import InputError
from mrctrl.output import RunFolder, document, save_figure, write_json, write_text
from mrctrl.statistics import ecdf, percentile, wilson_interval

from .comparison import cell_comparisons, comparison_markdown

TABLE_KIND, TABLE_SCHEMA = "mrctrl-campaign-results", 1
"""The kind and (highest) schema of the table this module reads (written by :mod:`controllers.campaign`)."""
REPORT_KIND, REPORT_SCHEMA = "mrctrl-campaign-report", 1
GROUP_AXES: tuple[str, ...] = ("controller", "airframe", "plant", "delay", "failure", "trajectory", "gust")
"""The axes a report groups by (when they vary; controller and airframe always)."""
OUTCOMES: tuple[str, ...] = ("completed", "degraded", "tracking_lost", "crashed", "lost", "diverged",
                             "controller_error", "battery_empty")
FAILED_OUTCOMES: tuple[str, ...] = ("tracking_lost", "crashed", "lost", "diverged", "controller_error", "battery_empty")
"""The outcomes of severity ``failed`` (:mod:`mrctrl.outcome`): the flight lost the vehicle."""
WORST = 10


@dataclass(frozen=True)
class CampaignReport:
    """What :func:`write_campaign_report` wrote: the report folder, its files, the statistics (one row per
    group) and the worst runs (DataFrames)."""

    path: Path
    statistics: Any
    worst: Any
    files: dict[str, Path] = field(default_factory=dict)


def _table_path(path: str | Path) -> Path:
    p = Path(path)
    return p / "results.parquet" if p.is_dir() else p


def load_campaign(path: str | Path) -> Any:
    """The campaign table of a campaign folder (or of its ``results.parquet``) as a pandas DataFrame, one row
    per run; ``df.attrs``: ``spec`` (dict), ``mrctrl_version`` (that wrote it), ``path``. InputError naming
    the file when it is missing (the campaign is not finished: rerun ``mrctrl campaign run``), not a campaign
    table, or of a newer schema."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    p = _table_path(path)
    if not p.is_file():
        raise InputError(f"{str(p)!r}: no campaign table (results.parquet is written when `mrctrl campaign run` "
                         "finishes; rerun it to complete the campaign)")
    try:
        table = pq.read_table(p)
    except (OSError, pa.ArrowException) as exc:
        raise InputError(f"{str(p)!r} is not a readable Parquet file: {exc}") from exc
    meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}
    if meta.get("mrctrl.kind") != TABLE_KIND:
        raise InputError(f"{str(p)!r} is not an mrctrl campaign table (kind {meta.get('mrctrl.kind')!r})")
    try:
        schema = int(meta.get("mrctrl.schema", ""))
    except ValueError:
        schema = -1
    if not 1 <= schema <= TABLE_SCHEMA:
        raise InputError(f"{str(p)!r}: campaign table schema {meta.get('mrctrl.schema')!r} is not readable by this "
                         f"mrctrl (reads schema <= {TABLE_SCHEMA}; written by mrctrl {meta.get('mrctrl.version')!r})")
    df = table.to_pandas()
    df.attrs["spec"] = json.loads(meta.get("mrctrl.spec", "{}"))
    df.attrs["mrctrl_version"] = meta.get("mrctrl.version")
    df.attrs["path"] = str(p)
    return df


def group_by(df: Any) -> list[str]:
    """The axes the statistics group by: controller and airframe, plus every other axis of
    :data:`GROUP_AXES` with more than one value."""
    return [a for a in GROUP_AXES if a in df.columns and (a in ("controller", "airframe") or df[a].nunique() > 1)]


def _finite(values: Any) -> np.ndarray:
    x = np.asarray(values, dtype=float)
    return x[~np.isnan(x)]


def _group_stats(g: Any) -> dict[str, Any]:
    ok = g[g["status"] == "ok"]
    n = len(ok)
    d: dict[str, Any] = {"runs": len(g), "with_result": n, "errors": int(len(g) - n)}
    counts = ok["outcome"].value_counts()
    for name in (*OUTCOMES, "failed"):
        if name == "failed":
            k = int(sum(counts.get(o, 0) for o in FAILED_OUTCOMES))
        else:  # a flight that ends on the ground after soft touchdowns (outcome "landed") completed
            k = int(counts.get(name, 0)) + (int(counts.get("landed", 0)) if name == "completed" else 0)
        low, high = wilson_interval(k, n)
        d[name] = k
        d[f"rate_{name}"] = k / n if n else float("nan")
        d[f"low_{name}"], d[f"high_{name}"] = low, high
    for col, short in (("position_rmse", "rmse"), ("max_position_error", "max_error")):
        x = _finite(ok[col])
        d[f"{short}_median"] = percentile(x, 50)
        d[f"{short}_p90"] = percentile(x, 90)
        d[f"{short}_max"] = float(np.max(x)) if x.size else float("nan")
    d["solve_median"] = percentile(ok["solve_time_median"], 50)
    d["solve_p95"] = percentile(ok["solve_time_p95"], 50)
    p99 = _finite(ok["solve_time_p99"])
    mx = _finite(ok["solve_time_max"])
    d["solve_p99_max"] = float(np.max(p99)) if p99.size else float("nan")
    d["solve_max"] = float(np.max(mx)) if mx.size else float("nan")
    d["saturation_median"] = percentile(_finite(ok["saturation_fraction"]), 50)
    d["rotor_rate_median"] = percentile(_finite(ok["rotor_rate_rms"]), 50) if "rotor_rate_rms" in ok.columns \
        else float("nan")
    survived = n - d["failed"]
    d["survived"] = survived
    d["rate_survived"] = survived / n if n else float("nan")
    d["low_survived"], d["high_survived"] = wilson_interval(survived, n)
    times = _finite(ok["detection_time"]) if "detection_time" in ok.columns else np.zeros(0)
    d["detection_median"] = percentile(times, 50) if times.size else float("nan")
    d["detected"] = int(times.size)
    d["false_detections"] = int(ok["false_detections"].fillna(0).sum()) if "false_detections" in ok.columns else 0
    steps = float(ok["control_steps"].sum())
    d["deadline_misses"] = int(ok["deadline_misses"].sum())
    d["deadline_miss_runs"] = int((ok["deadline_misses"] > 0).sum())
    d["deadline_miss_fraction"] = d["deadline_misses"] / steps if steps else float("nan")
    d["fallback_fraction"] = float(ok["fallbacks"].sum()) / steps if steps else float("nan")
    d["control_period"] = float(ok["control_period"].median()) if n else float("nan")
    return d


def campaign_statistics(df: Any, by: list[str] | None = None) -> Any:
    """One row per group (module docstring), groups in the table's order."""
    import pandas as pd

    by = list(by) if by is not None else group_by(df)
    unknown = [a for a in by if a not in df.columns]
    if unknown:
        raise InputError(f"cannot group a campaign table by {unknown}; columns: {list(df.columns)}")
    rows = []
    order = df.sort_values("index") if "index" in df.columns else df
    for key, g in order.groupby(by, sort=False):
        key = key if isinstance(key, tuple) else (key,)
        rows.append({**dict(zip(by, key, strict=True)), **_group_stats(g)})
    return pd.DataFrame(rows)


def worst_runs(df: Any, n: int = WORST) -> Any:
    """The ``n`` runs with a result that went worst: lost vehicle first, then degraded, then by maximum position
    error (largest first)."""
    ok = df[df["status"] == "ok"].copy()
    rank = {"failed": 0, "degraded": 1, "ok": 2}
    ok["_rank"] = ok["severity"].map(rank).fillna(3)
    ok = ok.sort_values(["_rank", "max_position_error"], ascending=[True, False])
    return ok.drop(columns="_rank").head(n)


# ---------------------------------------------------------------------------------------------- formatting
def _cm(x: float) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{100 * x:.2f}"


def _ms(x: float) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{1e3 * x:.2f}"


def _pct(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{100 * x:.3g}"


def _num(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{x:.3g}"


def _rate(d: dict[str, Any], name: str) -> str:
    n = d["with_result"]
    if not n:
        return "-"
    return f"{d[name]}/{n} ({100 * d[f'rate_{name}']:.0f} %, [{100 * d[f'low_{name}']:.0f}, " \
           f"{100 * d[f'high_{name}']:.0f}])"


def _label(d: dict[str, Any], by: list[str]) -> str:
    return ", ".join(str(d[a]) for a in by)


def statistics_table(stats: Any, by: list[str]) -> list[str]:
    """The report's Markdown tables of :func:`campaign_statistics` (accuracy, outcomes, solve times)."""
    head = " | ".join(by)
    lines = [f"| {head} | runs | pos. RMSE median / p90 / max [cm] | max error median / p90 / max [cm] |",
             "|" + "---|" * (len(by) + 3)]
    records = stats.to_dict("records")
    for d in records:
        lines.append(f"| {' | '.join(str(d[a]) for a in by)} | {d['runs']} | {_cm(d['rmse_median'])} / "
                     f"{_cm(d['rmse_p90'])} / {_cm(d['rmse_max'])} | {_cm(d['max_error_median'])} / "
                     f"{_cm(d['max_error_p90'])} / {_cm(d['max_error_max'])} |")
    lines += ["", f"| {head} | completed | degraded | vehicle lost (failed) | no result | saturation median [%] | "
              "rotor rate RMS median [1/s] |", "|" + "---|" * (len(by) + 6)]
    for d in records:
        lines.append(f"| {' | '.join(str(d[a]) for a in by)} | {_rate(d, 'completed')} | {_rate(d, 'degraded')} | "
                     f"{_rate(d, 'failed')} | {d['errors']} | {_pct(d['saturation_median'])} | "
                     f"{_num(d['rotor_rate_median'])} |")
    if "failure" in by or any(d.get("detected") or d.get("false_detections") for d in records):
        lines += ["", f"| {head} | survived (not lost) | detected | median detection [ms] | false alarms |",
                  "|" + "---|" * (len(by) + 4)]
        for d in records:
            lines.append(f"| {' | '.join(str(d[a]) for a in by)} | {_rate(d, 'survived')} | {d['detected']} | "
                         f"{_ms(d['detection_median'])} | {d['false_detections']} |")
    lines += ["", f"| {head} | solve median [ms] | solve p95 (median run) [ms] | largest p99 / max [ms] | period "
              "[ms] | deadline misses (runs) | fallback fraction |", "|" + "---|" * (len(by) + 6)]
    for d in records:
        lines.append(f"| {' | '.join(str(d[a]) for a in by)} | {_ms(d['solve_median'])} | {_ms(d['solve_p95'])} | "
                     f"{_ms(d['solve_p99_max'])} / {_ms(d['solve_max'])} | {_ms(d['control_period'])} | "
                     f"{d['deadline_misses']} ({d['deadline_miss_runs']}) | {d['fallback_fraction']:.3g} |")
    return lines


# ---------------------------------------------------------------------------------------------- figures
def _groups(df: Any, by: list[str]) -> list[tuple[str, Any]]:
    order = df.sort_values("index") if "index" in df.columns else df
    out = []
    for key, g in order.groupby(by, sort=False):
        key = key if isinstance(key, tuple) else (key,)
        out.append((", ".join(str(k) for k in key), g[g["status"] == "ok"]))
    return out


LINESTYLES: tuple[str, ...] = ("-", "--", ":", "-.")


def controller_colors(df: Any) -> dict[str, str]:
    """One colour per controller, the same in every figure of a report (the spec's order, matplotlib's cycle)."""
    return {str(c): f"C{i % 10}" for i, c in enumerate(dict.fromkeys(df["controller"]))}


def _facets(df: Any) -> list[tuple[str, Any]]:
    """(title, rows) per airframe x trajectory, the panels of the distribution figures."""
    keys = [a for a in ("airframe", "trajectory") if a in df.columns]
    out = []
    for key, g in (df.groupby(keys, sort=False) if keys else [((), df)]):
        key = key if isinstance(key, tuple) else (key,)
        out.append((", ".join(str(k) for k in key), g))
    return out


def campaign_figures(df: Any, stats: Any, by: list[str]) -> dict[str, Any]:
    """The report's figures (matplotlib Figures by name, :data:`FIGURE_CAPTIONS`)."""
    from matplotlib.figure import Figure

    colors = controller_colors(df)
    rest = [a for a in by if a not in ("controller", "airframe", "trajectory")]  # line styles within a panel
    groups = _groups(df, by)
    facets = _facets(df[df["status"] == "ok"])
    paths: dict[str, Any] = {}
    ncol = min(3, max(len(facets), 1))
    nrow = math.ceil(len(facets) / ncol) if facets else 1
    for col, name, label in (("position_rmse", "ecdf_position_rmse", "position RMSE [cm]"),
                             ("max_position_error", "ecdf_max_position_error", "maximum position error [cm]")):
        fig = Figure(figsize=(4.6 * ncol, 3.6 * nrow + 0.6), layout="constrained")
        axes = np.atleast_1d(fig.subplots(nrow, ncol, squeeze=False).ravel())
        for ax, (title, g) in zip(axes, facets, strict=False):
            styles = {k: LINESTYLES[i % len(LINESTYLES)] for i, k in
                      enumerate(dict.fromkeys(tuple(r) for r in g[rest].itertuples(index=False)))} if rest else {}
            for key, sub in g.groupby(["controller", *rest], sort=False):
                key = key if isinstance(key, tuple) else (key,)
                x, f = ecdf(sub[col])
                if not x.size:
                    continue
                extra = ", ".join(str(k) for k in key[1:])
                ax.step(np.r_[x[0], x] * 100, np.r_[0.0, f], where="post", color=colors[str(key[0])],
                        ls=styles.get(tuple(key[1:]), "-"), label=f"{key[0]}{', ' + extra if extra else ''} "
                                                                 f"(n={x.size})")
            ax.set_xscale("log")
            ax.set_title(title, fontsize=9)
            ax.set_xlabel(label)
            ax.set_ylabel("fraction of runs")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, loc="lower right")
        for ax in axes[len(facets):]:
            ax.set_visible(False)
        paths[name] = fig
    labels = [f"{lab}\n(n={len(g)})" for lab, g in groups]
    fig = Figure(figsize=(max(7, 1.2 * len(groups) + 3), 5.0), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, col, label in ((axes[0], "position_rmse", "position RMSE [cm]"),
                           (axes[1], "max_position_error", "maximum position error [cm]")):
        data = [_finite(g[col]) * 100 for _, g in groups]
        box = ax.boxplot([d if d.size else [np.nan] for d in data], showfliers=True, patch_artist=True)
        for patch, (_, g) in zip(box["boxes"], groups, strict=True):
            patch.set_facecolor(colors.get(str(g["controller"].iloc[0]), "C0") if len(g) else "0.8")
            patch.set_alpha(0.5)
        ax.set_xticks(range(1, len(groups) + 1), labels, rotation=30, ha="right", fontsize=7)
        ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3, axis="y")
    paths["box_position"] = fig
    fig = Figure(figsize=(max(7, 1.2 * len(groups) + 3), 5.0), layout="constrained")
    ax = fig.add_subplot()
    xs = np.arange(len(stats))
    records = stats.to_dict("records")
    for k, (name, color) in enumerate((("completed", "tab:green"), ("degraded", "tab:orange"),
                                       ("failed", "tab:red"))):
        rate = np.array([d[f"rate_{name}"] for d in records], dtype=float) * 100
        low = np.array([d[f"low_{name}"] for d in records], dtype=float) * 100
        high = np.array([d[f"high_{name}"] for d in records], dtype=float) * 100
        ax.bar(xs + (k - 1) * 0.27, rate, 0.27, color=color, label=name if name != "failed" else "vehicle lost",
               yerr=np.vstack([np.maximum(rate - low, 0), np.maximum(high - rate, 0)]), capsize=3)
    ax.set_xticks(xs, [f"{_label(d, by)}\n(n={d['with_result']})" for d in records], rotation=30, ha="right",
                  fontsize=7)
    ax.set_ylabel("runs [%] (Wilson 95 % interval)")
    ax.set_ylim(0, 105)
    ax.grid(True, alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    paths["outcomes"] = fig
    fig = Figure(figsize=(max(7, 1.2 * len(groups) + 3), 5.0), layout="constrained")
    ax = fig.add_subplot()
    data = [_finite(g["solve_time_p99"]) * 1e3 for _, g in groups]
    box = ax.boxplot([d if d.size else [np.nan] for d in data], showfliers=True, patch_artist=True)
    for patch, (_, g) in zip(box["boxes"], groups, strict=True):
        patch.set_facecolor(colors.get(str(g["controller"].iloc[0]), "C0") if len(g) else "0.8")
        patch.set_alpha(0.5)
    periods = sorted({d["control_period"] for d in records if math.isfinite(d["control_period"])})
    for i, period in enumerate(periods):
        ax.axhline(period * 1e3, color="r", ls=LINESTYLES[1 + i % 3], lw=1,
                   label=f"control period {1000 * period:g} ms")
    ax.set_xticks(range(1, len(groups) + 1), labels, rotation=30, ha="right", fontsize=7)
    ax.set_yscale("log")
    ax.set_ylabel("per-run p99 solve time [ms]")
    ax.grid(True, alpha=0.3, axis="y")
    if periods:
        ax.legend(fontsize=8, loc="upper right")
    paths["solve_times"] = fig
    return paths


def _figures(df: Any, stats: Any, by: list[str], folder: Path) -> dict[str, Path]:
    return {name: save_figure(fig, folder / f"{name}.png", dpi=110)
            for name, fig in campaign_figures(df, stats, by).items()}


FIGURE_CAPTIONS = {
    "ecdf_position_rmse": "Empirical distribution of the position RMSE, one panel per airframe and trajectory, one "
                          "colour per controller (the same in every figure; line styles for the other axes; log "
                          "scale).",
    "ecdf_max_position_error": "Empirical distribution of the maximum position error, panels and colours as above.",
    "box_position": "Box plots of the position RMSE and the maximum position error per group, coloured by "
                    "controller, n under each label (whiskers 1.5 IQR).",
    "outcomes": "Outcome rates per group with Wilson 95 % intervals (n: runs with a result).",
    "solve_times": "Per-run p99 solve time per group, coloured by controller; the lines are the control periods.",
}


# ---------------------------------------------------------------------------------------------- the report
def _records(df: Any, columns: list[str]) -> list[dict[str, Any]]:
    return [{c: (None if isinstance(v, float) and math.isnan(v) else v) for c, v in r.items()}
            for r in df[columns].to_dict("records")]


def report_markdown(df: Any, stats: Any, by: list[str], worst: Any, figures: dict[str, str],
                    comparisons: list[dict[str, Any]] | None = None) -> str:
    """The text of ``report.md`` (``comparisons``: :func:`analysis.comparison.cell_comparisons`)."""
    spec = df.attrs.get("spec", {})
    name = spec.get("name", "campaign")
    axes = [a for a in ("airframe", "plant", "delay", "failure", "controller", "trajectory", "gust") if a in df.columns]
    values = "; ".join(f"{a}: {', '.join(str(v) for v in df[a].unique())}" for a in axes)
    seeds = sorted(int(s) for s in df["seed"].unique())
    duration = spec.get("duration")
    how_long = "each trajectory's own" if duration is None else f"{duration:g} s"
    table = Path(df.attrs.get("path", "results.parquet")).name
    lines = [f"# Campaign `{name}`", "",
             f"{len(df)} runs (the product of the spec's axes): {values}; {len(seeds)} seeds "
             f"({seeds[0]}..{seeds[-1]}); duration {how_long}. Table `{table}` written by mrctrl "
             f"{df.attrs.get('mrctrl_version')}; every number below is computed from it (nothing re-simulated).",
             "", f"Groups: {', '.join(by)}. Outcome rates are of the runs with a result, with Wilson 95 % "
                 "intervals in brackets; `vehicle lost` counts tracking_lost, crashed, lost, diverged, "
                 "controller_error and battery_empty.", ""]
    lines += statistics_table(stats, by)
    lines += ["", *comparison_markdown(comparisons or [])]
    lines += ["## Figures", ""]
    for key, fname in figures.items():
        lines += [f"![{key}]({fname})", "", FIGURE_CAPTIONS.get(key, ""), ""]
    lines += ["## Worst runs", "", "Lost vehicles first, then degraded runs, then the largest maximum error. Run "
              "the command from the spec file's folder to reproduce a run (with its plots) exactly "
              "(measured delays depend on the machine).", "",
              "| run | " + " | ".join(by) + " | seed | outcome | max error [cm] | RMSE [cm] | command |",
              "|" + "---|" * (len(by) + 6)]
    for r in worst.to_dict("records"):
        lines.append(f"| {r['run_key']} | {' | '.join(str(r[a]) for a in by)} | {r['seed']} | {r['outcome']} | "
                     f"{_cm(r['max_position_error'])} | {_cm(r['position_rmse'])} | `{r['command']}` |")
    errors = df[df["status"] != "ok"]
    if len(errors):
        lines += ["", "## Runs without a result", "", "| run | status | error | command |", "|---|---|---|---|"]
        for r in errors.to_dict("records"):
            err = str(r["error"]).replace("|", "\\|").replace("\n", " ")
            lines.append(f"| {r['run_key']} | {r['status']} | {err} | `{r['command']}` |")
    return "\n".join(lines) + "\n"


def write_campaign_report(campaign: str | Path, out: str | Path | None = None, *, overwrite: bool = False,
                          figures: bool = True, progress: bool = False) -> CampaignReport:
    """Write the report of the campaign folder ``campaign`` into ``out`` (default ``campaign/report``, which
    is replaced when it holds an earlier report) in one piece; returns the :class:`CampaignReport`.
    ``progress`` is accepted for the command line's ``--quiet`` and prints nothing (the report takes seconds)."""
    df = load_campaign(campaign)
    folder = Path(out) if out is not None else _table_path(campaign).parent / "report"
    replace = overwrite or (out is None and (folder / "manifest.json").is_file())
    by = group_by(df)
    stats = campaign_statistics(df, by)
    worst = worst_runs(df)
    files: dict[str, Path] = {}
    with RunFolder(folder, overwrite=replace, command="campaign report",
                   details={"campaign": df.attrs.get("spec", {}).get("name"), "runs": len(df)}) as run:
        fig_paths = _figures(df, stats, by, run.dir) if figures and len(df) else {}
        names = {k: p.name for k, p in fig_paths.items()}
        keep = [*by, "seed", "outcome", "max_position_error", "position_rmse", "run_key", "command"]
        errors = df[df["status"] != "ok"]
        comparisons = cell_comparisons(df) if len(df) else []
        summary = document(REPORT_KIND, REPORT_SCHEMA, campaign=df.attrs.get("spec", {}).get("name"),
                           runs=len(df), group_by=by, table=df.attrs.get("path"),
                           groups=_records(stats, list(stats.columns)), comparisons=comparisons,
                           worst=_records(worst, keep),
                           errors=_records(errors, ["run_key", "status", "error", "command"]))
        files["summary"] = write_json(run.dir / "summary.json", summary)
        files["report"] = write_text(run.dir / "report.md", report_markdown(df, stats, by, worst, names,
                                                                            comparisons))
        files.update(fig_paths)
    return CampaignReport(run.path, stats, worst, {k: run.path / p.name for k, p in files.items()})
