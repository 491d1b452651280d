"""Algebraic actuation classes of a movement matrix ``E_B = [F; M]`` (F = E_f force rows, M = E_tau).

Actuation (rank of E_B)
    ``fully actuated`` when rank E_B = 6 (any body wrench direction can be produced, ignoring limits),
    ``under-actuated`` otherwise. Independently, ``uni-directional thrust`` (rank F = 1: all thrust along
    one body axis, as on every flat multirotor) versus ``multi-directional thrust`` (rank F >= 2).

Force-moment coupling (Michieletto, Ryll & Franchi, "Fundamental actuation properties of multirotors:
force-moment decoupling and fail-safe robustness", IEEE T-RO 34(3), 2018)
    The force that can be changed without any moment is the subspace ``D = F ker(M)``. Relative to the
    forces the platform can produce at all, ``Im F``, the platform is

    * ``un-decoupled``: D = {0} - every change of force comes with a moment;
    * ``partially decoupled``: 0 < dim D < rank F;
    * ``fully decoupled``: D = Im F - every producible force can be produced at zero moment.

    A flat hexarotor is fully decoupled in this sense (rank F = 1 and uniform thrust has zero moment), and so
    is every rank-6 hexarotor - which is why this class alone (like the rank alone) says nothing about *how
    much* lateral force is available at zero moment within the rotor limits. That number is
    :attr:`analysis.controllability.ControllabilityReport.lateral_authority`.

Ranks use a tolerance relative to the largest singular value (default 1e-9), on E_B in SI units.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
from scipy.linalg import null_space

from mrctrl.errors import InputError

RANK_RTOL: float = 1e-9


class ActuationClass(enum.Enum):
    """Rank 6 (fully actuated) or less (under-actuated), rotor limits ignored."""

    UNDER_ACTUATED = "under-actuated"
    FULLY_ACTUATED = "fully actuated"


class ThrustClass(enum.Enum):
    """Rank of the force rows: 1 (all thrust along one body axis) or more."""

    UNI_DIRECTIONAL = "uni-directional thrust"
    MULTI_DIRECTIONAL = "multi-directional thrust"


class CouplingClass(enum.Enum):
    """Force-moment coupling in the sense of Michieletto, Ryll & Franchi (2018)."""

    UN_DECOUPLED = "un-decoupled"
    PARTIALLY_DECOUPLED = "partially decoupled"
    FULLY_DECOUPLED = "fully decoupled"


def numerical_rank(matrix: np.ndarray, rtol: float = RANK_RTOL) -> int:
    """Number of singular values above ``rtol`` times the largest."""
    s = np.linalg.svd(np.atleast_2d(np.asarray(matrix, dtype=float)), compute_uv=False)
    if s.size == 0 or s[0] == 0:
        return 0
    return int(np.sum(s > rtol * s[0]))


@dataclass(frozen=True)
class CouplingAnalysis:
    """Ranks and classes of a movement matrix.

    Attributes
        rank, rank_force, rank_moment: ranks of E_B, F and M.
        decoupled_force_dimension: dim F ker(M) (0..3).
        actuation_class, thrust_class, coupling_class: the classes above.
    """

    rank: int
    rank_force: int
    rank_moment: int
    decoupled_force_dimension: int
    actuation_class: ActuationClass
    thrust_class: ThrustClass
    coupling_class: CouplingClass


def coupling_analysis(movement_matrix: np.ndarray, rtol: float = RANK_RTOL,
                      active: np.ndarray | None = None) -> CouplingAnalysis:
    """Classify ``movement_matrix`` (6, n); ``active`` (n,) bool masks out failed rotors."""
    E = np.asarray(movement_matrix, dtype=float)
    if E.ndim != 2 or E.shape[0] != 6:
        raise InputError(f"movement_matrix must be 6 x n, got shape {E.shape}")
    if active is not None:
        E = E[:, np.asarray(active, dtype=bool)]
    scale = float(np.max(np.abs(E))) if E.size else 0.0
    if scale == 0.0:
        return CouplingAnalysis(0, 0, 0, 0, ActuationClass.UNDER_ACTUATED, ThrustClass.UNI_DIRECTIONAL,
                                CouplingClass.UN_DECOUPLED)
    F, M = E[:3], E[3:]
    rank = numerical_rank(E, rtol)
    rank_f = numerical_rank(F, rtol)
    rank_m = numerical_rank(M, rtol)
    # ker M with the same relative tolerance as the ranks
    kernel = null_space(M, rcond=rtol) if M.size else np.eye(E.shape[1])
    if kernel.size == 0:
        d_dim = 0
    else:
        FK = F @ kernel
        d_dim = int(np.sum(np.linalg.svd(FK, compute_uv=False) > rtol * max(np.linalg.norm(F, 2), 1e-300)))
    if d_dim == 0:
        coupling = CouplingClass.UN_DECOUPLED
    elif d_dim < rank_f:
        coupling = CouplingClass.PARTIALLY_DECOUPLED
    else:
        coupling = CouplingClass.FULLY_DECOUPLED
    return CouplingAnalysis(
        rank, rank_f, rank_m, d_dim,
        ActuationClass.FULLY_ACTUATED if rank == 6 else ActuationClass.UNDER_ACTUATED,
        ThrustClass.UNI_DIRECTIONAL if rank_f <= 1 else ThrustClass.MULTI_DIRECTIONAL,
        coupling,
    )
