"""The campaign report's paired comparison of controllers (issue 21): a recommendation only with evidence."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis.comparison import cell_comparisons, paired_test


def _table(rmse_a, rmse_b, period_b=0.01, lost_b=()):
    rows = []
    for seed, (a, b) in enumerate(zip(rmse_a, rmse_b, strict=True)):
        rows.append({"airframe": "hexa", "plant": "realistic", "trajectory": "figure8", "gust": "moderate",
                     "controller": "mpc:fast", "seed": seed, "status": "ok", "severity": "ok", "position_rmse": a,
                     "control_period": 0.01})
        rows.append({"airframe": "hexa", "plant": "realistic", "trajectory": "figure8", "gust": "moderate",
                     "controller": "lqr", "seed": seed, "status": "ok",
                     "severity": "failed" if seed in lost_b else "ok", "position_rmse": b, "control_period": period_b})
    return pd.DataFrame(rows)


def test_a_consistently_better_controller_is_recommended_with_its_p_value():
    rng = np.random.default_rng(0)
    base = rng.uniform(0.02, 0.04, 12)
    (cell,) = cell_comparisons(_table(base, base + rng.uniform(0.002, 0.01, 12)))
    assert cell["recommended"] == "mpc:fast" and not cell["different_rates"]
    (pair,) = [p for p in cell["pairs"] if p["controller"] == "mpc:fast"]
    assert pair["test"] == "wilcoxon" and pair["wins"] == 12 and pair["p_value"] < 0.001
    assert cell["summary"].startswith("mpc:fast: better than lqr in 12/12 seeds")


def test_no_recommendation_without_evidence_and_different_rates_are_flagged():
    rng = np.random.default_rng(1)
    a = rng.uniform(0.02, 0.04, 10)
    (cell,) = cell_comparisons(_table(a, a + rng.normal(0, 0.003, 10), period_b=0.02))
    assert cell["recommended"] is None and "no controller is significantly better" in cell["summary"]
    assert cell["different_rates"] and "at different control rates (mpc:fast 10 ms, lqr 20 ms)" in cell["summary"]


def test_a_lost_vehicle_is_worse_than_any_flight_and_the_sign_test_takes_over():
    a = [0.05] * 8
    b = [0.01] * 8  # lower RMSE, but the vehicle was lost in 7 of the 8 runs
    (cell,) = cell_comparisons(_table(a, b, lost_b=range(7)))
    (pair,) = [p for p in cell["pairs"] if p["controller"] == "mpc:fast"]
    assert pair["test"] == "sign" and (pair["wins"], pair["losses"]) == (7, 1)
    assert pair["p_value"] == pytest.approx(0.0703125)  # exact two-sided binomial, 7 of 8
    assert paired_test({0: 1.0}, {1: 2.0}) == {"seeds": 0, "wins": 0, "losses": 0, "test": "none", "p_value": 1.0}
