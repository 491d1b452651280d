"""Hover trim: rotor commands that hold the vehicle still at a given attitude.

At rest (zero velocity and body rate, no wind) the body-frame wrench must be
``[R^T (0, 0, m g) ; 0]``: the rotors carry the weight with zero moment. Among all such commands within the
rotor limits the one closest to equal rotor loading is returned (a QP solved with DAQP, an exact
active-set solver). No solution -> :class:`~mrctrl.errors.NoHoverError`, which states the residual.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .airframe import Airframe
from .conventions import GRAVITY, rad_s_to_rpm, rotation_matrix
from .errors import InputError, NoHoverError
from .qp import solve_qp_daqp


@dataclass(frozen=True)
class HoverTrim:
    """A hover equilibrium.

    Attributes
        omega_squared: (n,) inputs u = omega^2 [rad^2/s^2].
        omega: (n,) rotor speeds [rad/s];  rpm: (n,) rotor speeds [rpm].
        euler: attitude [roll, pitch, yaw] of the trim [rad].
        wrench_required: (6,) body wrench that balances gravity [N, N m].
        residual: (6,) E_B u - wrench_required.
    """

    omega_squared: np.ndarray
    omega: np.ndarray
    rpm: np.ndarray
    euler: np.ndarray
    wrench_required: np.ndarray
    residual: np.ndarray

    @property
    def residual_norm(self) -> float:
        return float(np.linalg.norm(self.residual))

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) B->E rotation of the trim attitude (identity when level)."""
        return rotation_matrix(*self.euler)

    @property
    def thrust_axis(self) -> np.ndarray:
        """(3,) unit vector in B along the hover force, the direction the rotors push at this trim
        (``R^T e_z``; ``[0, 0, 1]`` when level)."""
        return np.array(self.rotation[2, :], dtype=float)


def hover_wrench(airframe: Airframe, euler: np.ndarray | None = None) -> np.ndarray:
    """Body wrench [N, N m] that balances gravity at the given attitude (default level)."""
    eul = np.zeros(3) if euler is None else np.asarray(euler, dtype=float)
    force = rotation_matrix(*eul).T @ np.array([0.0, 0.0, airframe.mass * GRAVITY])
    return np.concatenate([force, np.zeros(3)])


def hover_trim(airframe: Airframe, euler: np.ndarray | None = None, tol: float = 1e-9) -> HoverTrim:
    """Hover trim at attitude ``euler`` (default level); raises NoHoverError if none exists within limits.

    ``tol`` is the admissible residual norm relative to the weight.
    """
    eul = np.zeros(3) if euler is None else np.asarray(euler, dtype=float).reshape(-1)
    if eul.shape != (3,) or not np.all(np.isfinite(eul)):
        raise InputError(f"euler must be 3 finite angles [rad], got {euler!r}")
    E = airframe.movement_matrix()
    lo, hi = airframe.rotor_limits()
    w = hover_wrench(airframe, eul)
    # scale to O(1) so that the solver's tolerances are meaningful
    scale_u = max(float(np.max(hi)), 1.0)
    scale_w = airframe.weight
    Es = E * scale_u / scale_w
    ws = w / scale_w
    active = hi > 0
    u_pref = np.zeros_like(hi)
    fz = E[2, active].sum()
    if fz > 0:
        u_pref[active] = np.clip(w[2] / fz, lo[active], hi[active])
    n = airframe.n_rotors
    x = solve_qp_daqp(np.eye(n), -u_pref / scale_u, A=Es, b=ws, lb=lo / scale_u, ub=hi / scale_u)
    if x is None:
        from scipy.optimize import lsq_linear  # only to state the residual of a failure

        best = lsq_linear(Es, ws, bounds=(lo / scale_u, hi / scale_u + 1e-300), method="bvls")
        res = (Es @ best.x - ws) * scale_w
        raise NoHoverError(
            f"airframe {airframe.name!r} cannot hover at attitude {eul.tolist()} rad within its rotor limits "
            f"(0..{airframe.max_rpm:.0f} rpm, failed rotors {[i + 1 for i in airframe.failed_rotors]}): "
            f"best residual {np.linalg.norm(res):.3g} N / N m ({np.linalg.norm(res) / airframe.weight:.1%} of weight)"
        )
    u = np.clip(x * scale_u, lo, hi)
    residual = E @ u - w
    if np.linalg.norm(residual) > tol * airframe.weight * 10:
        # polish on the equality with the active set fixed: a least-squares step in the free rotors
        free = (u > lo + 1e-12 * scale_u) & (u < hi - 1e-12 * scale_u)
        if free.any():
            du = np.linalg.lstsq(E[:, free], -residual, rcond=None)[0]
            u[free] = np.clip(u[free] + du, lo[free], hi[free])
            residual = E @ u - w
    if np.linalg.norm(residual) > max(tol * airframe.weight * 1e3, 1e-6 * airframe.weight):
        raise NoHoverError(
            f"airframe {airframe.name!r}: hover trim residual {np.linalg.norm(residual):.3g} exceeds tolerance"
        )
    omega = np.sqrt(u)
    return HoverTrim(u, omega, rad_s_to_rpm(omega), eul, w, residual)
