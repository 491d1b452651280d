"""Plots of a tracking run: position vs reference, errors, attitude, rotor speeds vs limits, wind, solve times."""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from .run import TrackingResult


def write_plots(result: TrackingResult, out: Path) -> dict[str, Path]:
    """Position vs reference, errors, attitude, rotor speeds vs limits, wind, solve-time histogram."""
    paths: dict[str, Path] = {}
    for name, fig in run_figures(result).items():
        paths[name] = Path(out) / f"{name}.png"
        fig.savefig(paths[name], dpi=110)
    return paths


def run_figures(result: TrackingResult) -> dict[str, Any]:
    """The run's figures (matplotlib Figures by name, not attached to pyplot: nothing to close)."""
    from matplotlib.figure import Figure

    class _Plt:  # the subplots() of pyplot, on Figures that no global state holds
        @staticmethod
        def subplots(*args: Any, figsize: Any = None, **kwargs: Any) -> Any:
            fig = Figure(figsize=figsize, layout="constrained")
            return fig, fig.subplots(*args, **kwargs)

    plt = _Plt()
    sim, t = result.simulation, result.simulation.t
    title = f"{sim.airframe.name} (tilt {sim.airframe.tilt_deg:g} deg): {result.scenario.label()}"
    figures: dict[str, Any] = {}

    def save(fig: Any, name: str) -> None:
        fig.suptitle(textwrap.fill(title, 110), fontsize=9)
        figures[name] = fig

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
    a2.set_ylabel("attitude error vs target [deg]")
    a2.set_xlabel("time [s]")
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
    save(fig, "errors")

    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    eul = np.degrees(sim.euler)
    for i, (ax, lab) in enumerate(zip(axes, ("roll", "pitch", "yaw"), strict=True)):
        ax.plot(t, eul[:, i], label="actual")
        ax.plot(t, np.degrees(result.reference_euler[:, i]), "--", label="reference")
        if not np.allclose(result.target_euler, result.reference_euler, atol=1e-9):
            ax.plot(t, np.degrees(result.target_euler[:, i]), ":", label="controllers' target")
        ax.set_ylabel(f"{lab} [deg]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best")
    axes[-1].set_xlabel("time [s]")
    save(fig, "attitude")

    fig, ax = plt.subplots(figsize=(8, 4))
    rpm = sim.rpm
    for i in range(rpm.shape[1]):
        ax.plot(t, rpm[:, i], lw=0.8, label=f"motor {i + 1}")
    ax.axhline(sim.airframe.max_rpm, color="k", ls="--", lw=1, label="rotor limits")
    ax.axhline(float(np.sqrt(sim.airframe.rotor_limits()[0].max()) * 30 / np.pi), color="k", ls="--", lw=1)
    for ev in sim.failures:
        ax.axvline(ev.time, color="r", ls=":", lw=1.2, label=f"motor {ev.motor} fails ({ev.mode})")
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
    return figures
