"""Algebraic classes of a movement matrix ``E_B = [F; M]`` (F = E_f force rows, M = E_tau), rotor limits ignored.

Thrust
    ``uni-directional thrust`` (rank F = 1: all thrust along one body axis, as on every flat multirotor)
    versus ``multi-directional thrust`` (rank F >= 2). Whether a vehicle is *actuated* enough to hold its
    attitude while it translates is not an algebraic question: the single verdict is
    :attr:`mrctrl.capability.Capability.verdict`, which weighs the rank with the authority left within the
    rotor limits.

Force-moment coupling
    After Michieletto, Ryll & Franchi, "Fundamental actuation properties of multirotors: force-moment
    decoupling and fail-safe robustness", IEEE T-RO 34(3), 2018.

    The force that can be changed without any moment is the subspace ``D = F ker(M)``. Relative to the
    forces the platform can produce at all, ``Im F``, the platform is

    * ``un-decoupled``: D = {0} - every change of force comes with a moment;
    * ``partially decoupled``: 0 < dim D < rank F;
    * ``fully decoupled``: D = Im F - every producible force can be produced at zero moment.

    A flat hexarotor is fully decoupled in this sense (rank F = 1 and uniform thrust has zero moment), and so
    is every rank-6 hexarotor - which is why this class alone (like the rank alone) says nothing about *how
    much* lateral force is available at zero moment within the rotor limits. That number is
    :attr:`mrctrl.capability.Capability.lateral_authority`.

Ranks are :func:`mrctrl.linalg.numerical_rank` (tolerance :data:`mrctrl.linalg.RANK_RTOL` relative to the
largest singular value), on E_B in SI units.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..linalg import RANK_RTOL, null_space, numerical_rank, singular_values


class ThrustClass(enum.Enum):
    """Rank of the force rows: 1 (all thrust along one body axis) or more."""

    UNI_DIRECTIONAL = "uni-directional thrust"
    MULTI_DIRECTIONAL = "multi-directional thrust"


class CouplingClass(enum.Enum):
    """Force-moment coupling in the sense of Michieletto, Ryll & Franchi (2018)."""

    UN_DECOUPLED = "un-decoupled"
    PARTIALLY_DECOUPLED = "partially decoupled"
    FULLY_DECOUPLED = "fully decoupled"


@dataclass(frozen=True)
class CouplingAnalysis:
    """Ranks and classes of a movement matrix.

    Attributes
        rank, rank_force, rank_moment: ranks of E_B, F and M.
        decoupled_force_dimension: dim F ker(M) (0..3).
        thrust_class, coupling_class: the classes above.
    """

    rank: int
    rank_force: int
    rank_moment: int
    decoupled_force_dimension: int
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
        return CouplingAnalysis(0, 0, 0, 0, ThrustClass.UNI_DIRECTIONAL, CouplingClass.UN_DECOUPLED)
    F, M = E[:3], E[3:]
    rank = numerical_rank(E, rtol)
    rank_f = numerical_rank(F, rtol)
    rank_m = numerical_rank(M, rtol)
    # ker M with the same relative tolerance as the ranks
    kernel = null_space(M, rtol) if M.size else np.eye(E.shape[1])
    if kernel.size == 0:
        d_dim = 0
    else:
        d_dim = int(np.sum(singular_values(F @ kernel) > rtol * max(np.linalg.norm(F, 2), 1e-300)))
    if d_dim == 0:
        coupling = CouplingClass.UN_DECOUPLED
    elif d_dim < rank_f:
        coupling = CouplingClass.PARTIALLY_DECOUPLED
    else:
        coupling = CouplingClass.FULLY_DECOUPLED
    return CouplingAnalysis(
        rank, rank_f, rank_m, d_dim,
        ThrustClass.UNI_DIRECTIONAL if rank_f <= 1 else ThrustClass.MULTI_DIRECTIONAL,
        coupling,
    )
