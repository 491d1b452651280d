"""Small protocols through which :func:`mrctrl.simulate` runs controllers and wind models without
importing them (``controllers`` plugs in from above; nothing here imports it)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class ControlOutput(Protocol):
    """What a controller step may return instead of a bare array.

    Required: ``omega_squared`` (n,) [rad^2/s^2]. Optional, logged by the simulator when present:
    ``status`` (an Enum or str), ``solve_time`` [s], ``fallback`` (bool).
    ``AllocationResult`` and ``MPCResult`` of :mod:`controllers` satisfy it.
    """

    omega_squared: np.ndarray


@dataclass(frozen=True)
class Telemetry:
    """What a vehicle reports besides its state estimate, sampled with it (:class:`mrctrl.plant.SensorModel`):
    ``t`` [s] the sample's time, ``rotor_speed`` (n,) [rad/s] the measured rotor speeds, ``specific_force`` (3,)
    [m/s^2] the accelerometer's reading in B (acceleration minus gravity, FLU: +9.81 on Z at rest).

    :func:`mrctrl.simulate` hands it to a controller that has ``observe_telemetry(t, telemetry)`` (called before
    each ``step``), e.g. the INDI inner loop of :mod:`controllers.indi`."""

    t: float
    rotor_speed: np.ndarray
    specific_force: np.ndarray


@runtime_checkable
class Controller(Protocol):
    """A feedback controller run by :func:`mrctrl.simulate` with a zero-order hold.

    ``period`` [s] is the control period (a multiple of the plant step). ``step(t, state)`` receives the
    time [s] and the 13-element quaternion state ``[x, y, z, qw, qx, qy, qz, vx, vy, vz, p, q, r]``
    (see :mod:`mrctrl.conventions`; with sensor noise, the noisy measurement) and returns the rotor
    command omega^2 (n,) or a :class:`ControlOutput`.
    """

    period: float

    def step(self, t: float, state: np.ndarray) -> Any:
        """Rotor command omega^2 (n,) [rad^2/s^2] (or a ControlOutput) for ``state`` at time ``t`` [s]."""
        ...


@runtime_checkable
class CompiledController(Controller, Protocol):
    """A :class:`Controller` that can also state its step as one CasADi Function, so that
    :func:`mrctrl.simulate` runs blocks of control periods in one compiled call (:mod:`mrctrl.closed_loop`).

    ``compiled_law()`` returns a :class:`mrctrl.closed_loop.CompiledLaw` starting from the controller's present
    state (``law(t, y, c, r) -> (u, c_next, diag)``, its initial state, its reference rows, its status table),
    or raises :class:`mrctrl.closed_loop.NotCompilable` saying why it has none in its present configuration.
    The law must compute what ``step`` computes: the simulator uses one or the other
    (:func:`mrctrl.simulation.simulate`, ``loop``). The LQR and the geometric SE(3) controller of
    :mod:`controllers` implement it.
    """

    def compiled_law(self) -> Any:
        """The step as a :class:`mrctrl.closed_loop.CompiledLaw` (or raise NotCompilable)."""
        ...


@runtime_checkable
class WindField(Protocol):
    """Air velocity in E [m/s] on a time grid: ``velocity(t)`` with t (N,) -> (N, 3).

    Stochastic fields draw their noise from the seed they were built with, so the same grid gives the
    same wind every call (reproducible runs)."""

    def velocity(self, t: np.ndarray) -> np.ndarray:
        """Air velocity in E [m/s], shape (N, 3), at the times t (N,) [s]."""
        ...
