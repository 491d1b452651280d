"""Disturbance-consistent tracking targets (what makes the MPC offset-free).

A quadratic cost around the raw reference (level attitude, hover input) is not minimised at the reference
once a constant external force acts: holding position then needs either a tilt (flat multirotor) or
non-hover rotor speeds (fully actuated one), both penalised, so the optimum settles at a position offset.
The classic cure (offset-free MPC) is a target consistent with the estimated disturbance; here, per horizon
node, from the reference acceleration a_ref, velocity v_ref and the disturbance estimate d = [F (E), tau (B)]:

    f = m (a_ref + g e_z) - F + R_ref diag(body_drag) R_ref^T v_ref       required rotor force (E)

* an airframe with lateral force authority (rank of the force rows of E_B = 3, e.g. tilted rotors) keeps
  the reference attitude (full pose), and the input target is the allocation of [R_ref^T f, -tau];
* otherwise (flat) the attitude target turns the body Z axis along f at the reference yaw (the
  differential-flatness attitude, tilt limited to ``max_tilt``), its body rates follow by differencing
  along the horizon, and the input target is the allocation of [0, 0, |f|, -tau].

Allocation: pseudo-inverse of E_B, clipped to the (normalised) MPC input bounds. At rest without
disturbance this gives the hover trim and the level attitude, i.e. the plain tracking problem.
"""

from __future__ import annotations

import numpy as np

from mrctrl.airframe import Airframe
from mrctrl.conventions import GRAVITY

from .ocp import body_rates_from_euler_rates

MIN_THRUST_FRACTION = 0.1  # of the weight: never ask for free fall


class TargetGenerator:
    """Targets (states, normalised inputs) over the horizon; see the module docstring."""

    def __init__(self, airframe: Airframe, u_scale: float, u_lower: np.ndarray, u_upper: np.ndarray,
                 dt: float, max_tilt: float = np.radians(45.0)) -> None:
        E = airframe.movement_matrix()
        self._alloc = np.linalg.pinv(E) / u_scale  # wrench -> normalised input
        sv = np.linalg.svd(E[0:3], compute_uv=False)
        self.lateral_authority = bool(sv.size == 3 and sv[-1] > 1e-6 * sv[0])
        self._mass = airframe.mass
        self._drag = np.asarray(airframe.body_drag, dtype=float)
        self._lo, self._hi = np.asarray(u_lower, dtype=float), np.asarray(u_upper, dtype=float)
        self._dt = float(dt)
        self._max_tilt = float(max_tilt)

    def __call__(self, refs: np.ndarray, acc: np.ndarray, disturbance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """refs (M, 12) Euler reference states, acc (M, 3) reference accelerations (E) [m/s^2], disturbance (6,).

        Returns (target states (M, 12), target normalised inputs (M - 1, n); (1, n) when M = 1)."""
        out, wrench = self.wrench_targets(refs, acc, disturbance)
        w = wrench[:-1] if refs.shape[0] > 1 else wrench
        return out, np.clip(w @ self._alloc.T, self._lo, self._hi)

    def wrench_targets(self, refs: np.ndarray, acc: np.ndarray, disturbance: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
        """Target states (M, 12) and the body wrench (M, 6) [N, N m] that holds them."""
        out = refs.copy()
        eul = refs[:, 3:6]
        cf, sf = np.cos(eul[:, 0]), np.sin(eul[:, 0])
        ct, st = np.cos(eul[:, 1]), np.sin(eul[:, 1])
        cp, sp = np.cos(eul[:, 2]), np.sin(eul[:, 2])
        R = np.empty((refs.shape[0], 3, 3))
        R[:, 0, 0], R[:, 0, 1], R[:, 0, 2] = cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf
        R[:, 1, 0], R[:, 1, 1], R[:, 1, 2] = sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf
        R[:, 2, 0], R[:, 2, 1], R[:, 2, 2] = -st, ct * sf, ct * cf
        v_body = np.einsum("kji,kj->ki", R, refs[:, 6:9])
        drag_e = np.einsum("kij,kj->ki", R, self._drag * v_body)
        f = self._mass * (acc + np.array([0.0, 0.0, GRAVITY])) - disturbance[0:3] + drag_e
        f[:, 2] = np.maximum(f[:, 2], MIN_THRUST_FRACTION * self._mass * GRAVITY)
        wrench = np.empty((refs.shape[0], 6))
        wrench[:, 3:6] = -disturbance[3:6]
        if self.lateral_authority:
            wrench[:, 0:3] = np.einsum("kji,kj->ki", R, f)
        else:
            # body Z along f at the reference yaw: b3' = Rz(-psi) f / |f| = [s(th) c(ph), -s(ph), c(th) c(ph)]
            fx = cp * f[:, 0] + sp * f[:, 1]
            fy = -sp * f[:, 0] + cp * f[:, 1]
            pitch = np.clip(np.arctan2(fx, f[:, 2]), -self._max_tilt, self._max_tilt)
            roll = np.clip(np.arctan2(-fy, np.hypot(fx, f[:, 2])), -self._max_tilt, self._max_tilt)
            out[:, 3], out[:, 4] = roll, pitch
            rates = np.gradient(out[:, 3:6], self._dt, axis=0) if refs.shape[0] > 1 else np.zeros((1, 3))
            out[:, 9:12] = body_rates_from_euler_rates(out[:, 3:6], rates)
            wrench[:, 0:2] = 0.0
            wrench[:, 2] = np.linalg.norm(f, axis=1)
        return out, wrench
