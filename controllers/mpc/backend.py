"""What every MPC solver backend receives and returns (one small contract, several implementations)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .results import MPCStatus


@dataclass(frozen=True)
class SolveInputs:
    """One OCP instance.

    Attributes
        x0: (12,) measured Euler state (the initial-state constraint).
        X_guess: (N+1, 12) warm start of the states (row 0 equals x0).
        U_guess: (N, n) warm start of the normalised inputs u / u_max.
        refs: (N+1, 12) target states (the disturbance-consistent reference, :mod:`controllers.targets`).
        u_ref: (N, n) normalised target inputs (the hover trim for a reference at rest without disturbance).
        disturbance: (6,) [F_ext in E (N), tau_ext in B (N m)].
        wind: (3,) air velocity in E [m/s] assumed by the prediction.
        u_previous: (n,) normalised input applied in the previous period (rate limit), or None.
        shift: how many whole shooting intervals the warm start was shifted by (for dual warm starts;
            0 when the shift was fractional or there was no previous plan).
    """

    x0: np.ndarray
    X_guess: np.ndarray
    U_guess: np.ndarray
    refs: np.ndarray
    u_ref: np.ndarray
    disturbance: np.ndarray
    wind: np.ndarray
    u_previous: np.ndarray | None
    shift: int


@dataclass(frozen=True)
class BackendSolution:
    """A backend's answer: the plan (normalised inputs) and how it was obtained."""

    X: np.ndarray
    U: np.ndarray
    status: MPCStatus
    raw_status: str
    iterations: int
    cost: float
    solver_time: float
    message: str = ""


class Backend(Protocol):
    """A solver of :class:`~controllers.mpc.ocp.TrackingOCP` instances."""

    name: str

    def solve(self, inputs: SolveInputs) -> BackendSolution:
        """Solve one OCP instance; never raises for a solver failure (the status says so)."""
        ...

    def reset(self) -> None:
        """Forget any warm-start memory."""
        ...
