"""Outcomes that do not depend on machine load (issue 21, item 1): the simulator charges a controller the CPU
time of its step, not the wall-clock time; deadlines and the ``measured`` delay use it; the wall time is kept
as a separate figure. Checked with a controller that waits without computing, one that computes past its
deadline, and a realistic run repeated under an artificial CPU hog."""

from __future__ import annotations

import multiprocessing as mp
import time

import numpy as np
import pytest

from controllers.tracking import TrackingScenario, run_scenario
from controllers.tracking.metrics import TIMING_METRICS as TIMING
from mrctrl import airframes
from mrctrl.simulation import simulate
from mrctrl.trim import hover_trim

AF = airframes.default()
PERIOD = 0.01


class _Hover:
    """Holds the hover trim; each step waits (``sleep``) or computes (``spin``) ``seconds`` first."""

    period = PERIOD

    def __init__(self, mode: str, seconds: float) -> None:
        self.mode, self.seconds = mode, seconds
        self.u = hover_trim(AF).omega_squared

    def step(self, t, state):
        if self.mode == "sleep":
            time.sleep(self.seconds)
        else:
            end = time.thread_time() + self.seconds
            while time.thread_time() < end:
                pass
        return self.u


@pytest.mark.parametrize("delay", ["none", "measured"])
def test_a_controller_that_waits_without_computing_misses_no_deadline(delay):
    sim = simulate(AF, 0.1, controller=_Hover("sleep", 1.5 * PERIOD), delay=delay)
    log = sim.controller_log
    assert len(log) == 10 and all(e["wall_time"] > PERIOD for e in log)  # the wall clock says late ...
    assert all(e["solve_time"] < 0.2 * PERIOD for e in log)  # ... the controller computed next to nothing
    assert not any(e.get("late", False) for e in log)
    if delay == "measured":
        assert all(e["applied_at"] == pytest.approx(e["t"] + 1e-3) for e in log)  # one plant step later


def test_a_controller_that_computes_past_its_period_is_late_under_the_measured_delay():
    sim = simulate(AF, 0.05, controller=_Hover("spin", 1.5 * PERIOD), delay="measured")
    log = sim.controller_log
    assert all(e["solve_time"] >= 1.5 * PERIOD for e in log) and all(e["late"] for e in log)
    assert all(e["applied_at"] is None for e in log)


def _hog(stop) -> None:
    while not stop.is_set():
        sum(i * i for i in range(10_000))




@pytest.mark.slow
@pytest.mark.parametrize("controller", ["lqr", "mpc"])
def test_a_run_under_a_cpu_hog_gives_the_quiet_runs_outcome_and_metrics(controller):
    scenario = TrackingScenario(trajectory="figure8", gust="dryden:moderate", seed=3, controller=controller,
                                plant="realistic", duration=4.0)
    quiet = run_scenario(scenario).metrics.to_dict()
    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    hogs = [ctx.Process(target=_hog, args=(stop,), daemon=True) for _ in range(3)]  # 3 on a 2-core machine
    for h in hogs:
        h.start()
    try:
        time.sleep(0.5)
        loaded = run_scenario(scenario)
    finally:
        stop.set()
        for h in hogs:
            h.join(5)
    busy = loaded.metrics.to_dict()
    assert {k: v for k, v in busy.items() if k not in TIMING} == {k: v for k, v in quiet.items() if k not in TIMING}
    assert busy["deadline_misses"] == 0 and busy["outcome"] == "completed"
    assert np.isfinite(busy["step_wall_time_median"]) and busy["step_wall_time_p99"] > 0  # kept as its own figure
