"""Which controller is better, with evidence: paired comparisons over the same seeds in each cell of a campaign.

A *cell* is one value of every axis but the controller and the seed (airframe, plant, delay, failure, trajectory,
gust). Runs of two controllers on the same seed in a cell fly through the same gust realisation, dispersion and
sensor noise (campaign seeds are paired by construction, :mod:`controllers.campaign.spec`), so their difference is
a paired sample. Per pair of controllers, over the seeds both have:

* the score is the position RMSE [m]; a run that lost the vehicle (severity failed) or has no result counts as
  worse than every run that did not (its score is +infinity, so a rank test needs no made-up value);
* ``wins``: the seeds where the first controller's score is lower, ``losses`` where it is higher (ties dropped);
* the p-value: the two-sided Wilcoxon signed-rank test (scipy) on the differences when at least 6 seeds have a
  finite difference and no infinite one, else the two-sided exact sign test (a binomial test on wins against
  losses, scipy's ``binomtest``).

The recommendation of a cell is the controller with the lowest median score that beats every other one at
``alpha`` (default 0.05); when none does, it says so ("no controller is significantly better"). A cell whose
controllers run at different control periods (SE(3) and the LQR at 10 ms, the NMPC at 20 ms by default) is
flagged: the comparison then includes the rate.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np

CELL_AXES: tuple[str, ...] = ("airframe", "plant", "delay", "failure", "trajectory", "gust")
"""The axes that define a cell (those of the table that are present)."""
ALPHA: float = 0.05
"""The significance level of a recommendation."""
MIN_WILCOXON: int = 6
"""Fewest paired seeds for the Wilcoxon test (below: the sign test)."""


def _scores(g: Any) -> dict[int, float]:
    out = {}
    for r in g.to_dict("records"):
        lost = r.get("status") != "ok" or r.get("severity") == "failed"
        value = r.get("position_rmse")
        out[int(r["seed"])] = math.inf if lost or value is None or not math.isfinite(value) else float(value)
    return out


def paired_test(a: dict[int, float], b: dict[int, float]) -> dict[str, Any]:
    """Controller a against b over their common seeds (module docstring): seeds, wins, losses, the test and the
    p-value (1.0 with no informative seed)."""
    from scipy.stats import binomtest, wilcoxon

    seeds = sorted(set(a) & set(b))
    x, y = np.array([a[s] for s in seeds]), np.array([b[s] for s in seeds])
    both_inf = np.isinf(x) & np.isinf(y)
    diff = np.where(both_inf, 0.0, x - y)
    wins, losses = int(np.sum(diff < 0)), int(np.sum(diff > 0))
    finite = np.isfinite(diff) & (diff != 0)
    if finite.sum() >= MIN_WILCOXON and np.all(np.isfinite(diff)):
        test, p = "wilcoxon", float(wilcoxon(diff[diff != 0]).pvalue)
    elif wins + losses > 0:
        test, p = "sign", float(binomtest(wins, wins + losses, 0.5).pvalue)
    else:
        test, p = "none", 1.0
    return {"seeds": len(seeds), "wins": wins, "losses": losses, "test": test, "p_value": p}


def cell_comparisons(df: Any, alpha: float = ALPHA) -> list[dict[str, Any]]:
    """One dict per cell with more than one controller: the cell's axis values, per controller its runs, median
    score [m] and control period [s], every pair's :func:`paired_test`, the recommendation (or None) in words,
    and whether the control rates differ."""
    axes = [a for a in CELL_AXES if a in df.columns]
    out = []
    for key, cell in df.groupby(axes, sort=False) if axes else [((), df)]:
        key = key if isinstance(key, tuple) else (key,)
        controllers = list(dict.fromkeys(cell["controller"]))
        if len(controllers) < 2:
            continue
        scores = {c: _scores(cell[cell["controller"] == c]) for c in controllers}
        periods = {c: float(np.nanmedian(cell[cell["controller"] == c]["control_period"].astype(float)))
                   for c in controllers}
        medians = {c: float(np.median(list(scores[c].values()))) for c in controllers}
        pairs = []
        for a, b in itertools.permutations(controllers, 2):
            pairs.append({"controller": a, "against": b, **paired_test(scores[a], scores[b])})
        best = min(controllers, key=lambda c: medians[c])
        beats = [p for p in pairs if p["controller"] == best]
        significant = all(p["p_value"] < alpha and p["wins"] > p["losses"] for p in beats)
        rates = len({round(v, 9) for v in periods.values() if math.isfinite(v)}) > 1
        if significant:
            words = (f"{best}: better than " + ", ".join(f"{p['against']} in {p['wins']}/{p['seeds']} seeds "
                                                          f"(p = {p['p_value']:.2g}, {p['test']})" for p in beats))
        else:
            weakest = max(beats, key=lambda p: p["p_value"])
            words = (f"no controller is significantly better (lowest median: {best}; against {weakest['against']} "
                     f"{weakest['wins']}/{weakest['seeds']} seeds, p = {weakest['p_value']:.2g})")
        if rates:
            words += "; at different control rates (" + ", ".join(f"{c} {1000 * periods[c]:g} ms"
                                                                   for c in controllers) + ")"
        out.append({"cell": dict(zip(axes, (str(k) for k in key), strict=True)),
                    "controllers": {c: {"runs": len(scores[c]), "median_rmse": medians[c], "period": periods[c]}
                                    for c in controllers},
                    "pairs": pairs, "recommended": best if significant else None, "different_rates": rates,
                    "summary": words})
    return out


def comparison_markdown(comparisons: list[dict[str, Any]]) -> list[str]:
    """The report's section: one line per cell."""
    if not comparisons:
        return []
    lines = ["## Which controller", "",
             "Paired over the same seeds in each cell (the same gust, dispersion and noise): a lost vehicle counts "
             "as worse than any flight; Wilcoxon signed-rank test from 6 seeds, else the sign test; recommended at "
             f"p < {ALPHA:g} against every other controller ({__name__}).", "",
             "| cell | median RMSE [cm] per controller | verdict |", "|---|---|---|"]
    for c in comparisons:
        cell = ", ".join(f"{k} {v}" for k, v in c["cell"].items())
        med = ", ".join(f"{k} {100 * v['median_rmse']:.3g}" if math.isfinite(v["median_rmse"]) else f"{k} lost"
                        for k, v in c["controllers"].items())
        lines.append(f"| {cell} | {med} | {c['summary']} |")
    return [*lines, ""]
