"""Run a :class:`~controllers.tracking.scenario.TrackingScenario`: reference + wind + controller + the 1 kHz
plant, and the :class:`TrackingResult` with its metrics."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from controllers.targets import attitude_target
from mrctrl.conventions import euler_state_to_quaternion_state
from mrctrl.outcome import Outcome
from mrctrl.references import reference_states
from mrctrl.results import Result
from mrctrl.simulation import SimulationResult, simulate

from .metrics import TrackingMetrics, compute_metrics, detection_metrics
from .scenario import TrackingScenario


@dataclass(frozen=True)
class TrackingResult(Result):
    """A run (a :class:`mrctrl.results.Result`): its scenario, the simulation, the reference on the plant grid,
    the attitude the controllers target there (``target_euler`` (M, 3) [rad],
    :func:`controllers.targets.attitude_target`: the reference attitude on a full-pose vehicle, the
    thrust-vectoring bank on one that cannot hold it), the error signals (the attitude error against that
    target), the metrics; ``status`` is the run's :class:`~mrctrl.outcome.Outcome` and ``message`` its reason."""

    scenario: TrackingScenario
    simulation: SimulationResult
    reference_position: np.ndarray
    reference_euler: np.ndarray
    target_euler: np.ndarray
    position_error: np.ndarray
    attitude_error: np.ndarray
    solve_times: np.ndarray
    metrics: TrackingMetrics
    _dict_fields: ClassVar[tuple[str, ...]] = ("status", "message", "metrics")

    @property
    def status(self) -> Outcome:
        """How the run ended (:mod:`mrctrl.outcome`)."""
        return Outcome(self.metrics.outcome)

    @property
    def message(self) -> str:
        """Why it ended so."""
        return self.metrics.outcome_reason


def run_scenario(scenario: TrackingScenario, progress: bool = False, loop: str = "auto") -> TrackingResult:
    """Run one closed-loop scenario at the plant rate with the controller at its own period (ZOH).

    ``loop``: ``"auto"`` (default: the LQR and the SE(3) run as compiled blocks when the scenario allows,
    see :func:`mrctrl.simulation.simulate`), ``"python"`` or ``"compiled"``; ``result.simulation.loop`` says
    which ran. In a compiled run the solve times in the metrics are block means (a block's wall time, plant
    steps included, over its control steps), and deadline misses are counted on these means (no step takes
    longer than its block: a block shorter than the control period proves there was no miss in it)."""
    reference = scenario.reference()
    controller = scenario.build_controller(reference)
    start = getattr(reference, "initial_state", None)
    x0 = start() if callable(start) else euler_state_to_quaternion_state(reference_states(reference, [0.0])[0][0])
    sim = simulate(scenario.airframe, scenario.simulated_duration(), x0=x0,
                   dt=scenario.plant_dt, controller=controller, wind=scenario.wind(), plant=scenario.effective_plant(),
                   delay=scenario.delay, failures=scenario.failures, ground=scenario.ground_model(),
                   seed=int(scenario.seed), progress=progress, loop=loop)
    sample = reference.sample(sim.t)
    ref_pos = np.asarray(sample.position, dtype=float)
    ref_eul = np.asarray(sample.euler, dtype=float)
    target = attitude_target(scenario.airframe, sample, sim.wind, sim.failures,
                             authority_threshold=scenario.authority_threshold)  # the controllers' verdict
    metrics, pos_err, att_err, solve = compute_metrics(sim, ref_pos, ref_eul, controller.period, scenario.rules,
                                                       target_euler=target)
    if scenario.failure_detection == "detect":
        found, false = detection_metrics(getattr(controller, "detections", []), scenario.failures)
        metrics = dataclasses.replace(metrics, detection_time=found, false_detections=false)
        if false and metrics.outcome in ("completed", "landed"):  # a false alarm switched the controller
            metrics = dataclasses.replace(metrics, outcome="degraded", outcome_reason=(
                f"{metrics.outcome}, but the failure detector declared {false} rotor loss(es) that did not happen"))
    notes = getattr(controller, "notes", ())
    if notes:
        metrics = dataclasses.replace(metrics, outcome_reason=f"{metrics.outcome_reason}; " + "; ".join(notes))
    return TrackingResult(scenario, sim, ref_pos, ref_eul, target, pos_err, att_err, solve, metrics)
