"""The ground and battery section of ``mrctrl paper``: every controller lands and flies the take-off, figure-eight
and landing mission on the realistic plant, with the touchdown it made; a hover until the battery's cut-off against
the energy integral; the ground effect the plant applies (:mod:`mrctrl.ground`, :mod:`mrctrl.battery`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mrctrl import airframes
from mrctrl.airframe import Airframe
from mrctrl.battery import Battery
from mrctrl.ground import GroundCheck, ground_effect_factor
from mrctrl.plant import PlantModel
from mrctrl.progress import progress as progress_bar
from mrctrl.sections import Section

from .run import run_scenario
from .scenario import TrackingScenario

CONTROLLERS: tuple[str, ...] = ("mpc", "lqr", "se3")
TRAJECTORIES: tuple[str, ...] = ("land", "mission")


def touchdown_speed(result: object) -> float | None:
    """The vertical speed [m/s] at the run's first touchdown after being airborne (None without one)."""
    sim = result.simulation  # type: ignore[attr-defined]
    ground = sim.ground
    if ground is None or not ground.contact:
        return None
    body = sim.vehicle.positions if sim.vehicle is not None else sim.airframe.positions
    touching = GroundCheck(ground, ground.feet(body)).in_contact(sim.states)
    airborne = np.flatnonzero(~touching)
    if airborne.size == 0:
        return None
    after = np.flatnonzero(touching[airborne[0]:])
    if after.size == 0:
        return None
    k = airborne[0] + after[0]
    return float(-sim.states[k - 1, 9])


def paper_section(out_dir: Path, progress: bool = True, airframe: Airframe | None = None) -> Section:
    """Fly the runs and return the :class:`~mrctrl.sections.Section` (no files are written in ``out_dir``)."""
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    af = airframes.default() if airframe is None else airframe
    lines = ["The realistic plant's ground is a contact surface: one foot under each rotor hub on a stiff, critically "
             "damped spring with Coulomb friction. A touchdown faster than 0.5 m/s down or 0.3 m/s across, or tilted "
             "more than 15°, is a crash; a run that ends on the ground after soft touchdowns is *landed*. Near the "
             "ground each rotor's thrust gains Cheeseman and Bennett's 1 / (1 - (R / 4z)^2). The landing aims 5 cm "
             "below the ground, so that the vehicle settles on it; its error is in the maximum below.", "",
             f"{af.name!r} on the realistic plant, no wind, seed 0:", "",
             "| trajectory | controller | outcome | touchdown [m/s] | position RMSE [cm] | max error [cm] |",
             "|---|---|---|---|---|---|"]
    bar = progress_bar(len(CONTROLLERS) * len(TRAJECTORIES), "paper: landings", enabled=progress)
    for trajectory in TRAJECTORIES:
        for controller in CONTROLLERS:
            res = run_scenario(TrackingScenario(trajectory=trajectory, controller=controller, airframe=af,
                                                plant="realistic", seed=0))
            m = res.metrics
            speed = touchdown_speed(res)
            lines.append(f"| {trajectory} | {controller} | {m.outcome} | "
                         f"{'-' if speed is None else f'{speed:.2f}'} | {100 * m.position_rmse:.1f} | "
                         f"{100 * m.max_position_error:.1f} |")
            bar.update(1)
    bar.close()
    lines += ["", "Battery (`[battery]` in a plant file): the thrust and drag-torque coefficients scale with "
              "(V / V_nominal)^2, the charge falls with the electrical power, and the run ends *battery_empty* at "
              "the cut-off. A hover with SE(3) on a 4S LiPo of 0.1 Ah against the energy integral:", ""]
    from controllers.geometric import GeometricController
    from mrctrl.references import Hover
    from mrctrl.simulation import simulate

    battery = Battery(capacity=0.1)
    ref = Hover()
    sim = simulate(af, 120.0, x0=ref.initial_state(), controller=GeometricController(af, ref),
                   plant=PlantModel(name="battery", battery=battery))
    n = af.n_rotors
    hover_power = n * af.drag_coefficient * (af.weight / (n * af.thrust_coefficient)) ** 1.5
    predicted = battery.hover_endurance(hover_power)
    lines += ["| outcome | flown until [s] | energy integral [s] | difference |", "|---|---|---|---|",
              f"| {sim.status.value} | {sim.t[-1]:.2f} | {predicted:.2f} | "
              f"{100 * (sim.t[-1] - predicted) / predicted:+.2f} % |", "",
              "Ground effect on each rotor at hub height z (R the rotor radius; held below 0.5 R, off above 10 R):",
              "", "| z / R | " + " | ".join(f"{r:g}" for r in (0.5, 1, 2, 4, 8)) + " |",
              "|---|" + "---|" * 5,
              "| thrust gain | " + " | ".join(f"{float(ground_effect_factor(r, 1.0)):.4f}" for r in (0.5, 1, 2, 4, 8))
              + " |", "",
              "`mrctrl.body_wrench` gives the force and moment the simulator integrates at one state; with RotorPy's "
              "Hummingbird coefficients it equals RotorPy 3.0.0's `compute_body_wrench` on 400 random states with "
              "wind to 1e-12 (`tests/test_plant_realism.py`)."]
    return Section("The ground, landing and the battery", "\n".join(lines) + "\n")
