"""The tracking optimal control problem shared by every MPC solver backend.

Prediction model
    The 12-state Euler model ``[x, y, z, roll, pitch, yaw, vx, vy, vz, p, q, r]`` of
    :mod:`mrctrl.conventions`, discretised with the model's own ``rk4_step(dt, substeps, attitude='euler')``
    (the same ``dynamics`` Function the quaternion plant integrates). Euler angles keep the QP small
    (12 states, no unit-norm constraint); a hexarotor tracking these references stays far from the
    pitch = +-90 deg singularity, and ``MPCConfig.max_tilt_deg`` can make that a hard bound. The measured
    quaternion state is converted on entry, the yaw unwrapped to the reference's branch.

Decision variables
    Normalised inputs ``u / u_max`` (``u = omega^2``, ``u_max = omega_max^2``) so that inputs and states are
    both O(1) for the solvers; the stage function multiplies back before calling the model.

Cost (the same function for every backend)
    sum_{k=0}^{N-1} |x_k - r_k|^2_Q + |u_k - u_ref,k|^2_R  +  |x_N - r_N|^2_P,
    Q, R diagonal (:class:`~controllers.mpc.config.MPCWeights`), P the DARE solution of the hover
    linearisation (or ``terminal_scale * Q``, also when that linearisation is not stabilisable, e.g. after
    rotor failures that couple two axes: :meth:`TrackingOCP._terminal_weight`). ``r_k``, ``u_ref,k`` are the
    disturbance-consistent targets of :mod:`controllers.targets`: the reference and the hover trim when
    nothing accelerates or pushes the vehicle. The disturbance parameter ``d = [F_ext (E) N, tau_ext (B) N m]``
    and the wind (air velocity in E) are held constant over the horizon.

Motor dynamics (``MPCConfig.motor_model``)
    With the airframe's nominal motor lag (:attr:`mrctrl.airframe.Airframe.motor`) in the model, the state is
    ``[x (12), z (n)]`` with ``z = omega_actual^2 / u_max`` the rotors' normalised squared speeds, and the
    input is the *commanded* ``u_c / u_max``: ``dz/dt = (u_c - z) / tau`` with ``tau`` the mean of the up and
    down time constants (a first-order lag in omega^2, the linearisation of the lag in omega about any speed),
    and the thrust and torques come from z. Over a shooting interval the lag is solved exactly
    (``z(s) = u_c + (z_0 - u_c) exp(-s / tau)``) and the rigid body integrated by RK4 with z(s) at its stages
    (:meth:`mrctrl.model.Model.motor_rk4_step`). The motor states are weighted like the inputs (``MPCWeights.input`` on
    ``(z - u_ref)^2``) and tracked to the target inputs; the NMPC estimates them from the commands it sent
    (:meth:`~controllers.mpc.nmpc.NMPC.motor_estimate`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg

from mrctrl.airframe import Airframe
from mrctrl.capability import capability
from mrctrl.conventions import N_EULER_STATES
from mrctrl.errors import InputError, NoHoverError
from mrctrl.model import Model, build_model
from mrctrl.propulsion import first_order_step
from mrctrl.references import reference_states

from .config import MPCConfig

motor_step = first_order_step
"""The motor states' exact lag over ``h`` [s] (:func:`mrctrl.propulsion.first_order_step`)."""



JACOBIAN_FLOOR_FRACTION = 0.05
"""Rotor speed (fraction of omega_max) below which the stage Jacobians are held at their value there."""

DARE_STABILITY_MARGIN = 1e-6
"""A DARE solution whose closed loop ``A - B K`` has a spectral radius above ``1 -`` this is not stabilising
(a healthy hexarotor's is ~0.89 at dt = 0.05 s; an uncontrollable unit-circle mode gives 1 to 1e-9)."""


@dataclass(frozen=True)
class Bounds:
    """Normalised input bounds (u / u_max; the lower one raised to the idle speed) and the optional tilt
    bound [rad]."""

    u_lower: np.ndarray
    u_upper: np.ndarray
    max_tilt: float | None


class TrackingOCP:
    """The discretised problem: model Functions, weights, bounds, hover trim, reference stacking.

    Built once per controller; the backends (:mod:`controllers.mpc.solvers`) only read it.
    """

    def __init__(self, airframe: Airframe, config: MPCConfig) -> None:
        self.airframe = airframe
        self.config = config
        self.model: Model = build_model(airframe, config.rotor_aerodynamics)
        self.N = config.horizon
        self.dt = config.dt
        self.nu = airframe.n_rotors
        motor = airframe.motor
        if config.motor_model and (motor is None or motor.ideal):
            raise InputError(f"MPCConfig.motor_model needs the airframe's motor dynamics, and airframe "
                             f"{airframe.name!r} gives none (Airframe.motor, the [motor] table of its file)")
        self.motor_time_constant: float | None = \
            0.5 * (motor.time_constant_up + motor.time_constant_down) if config.motor_model else None  # type: ignore
        self.n_motor = self.nu if config.motor_model else 0
        self.nx = N_EULER_STATES + self.n_motor
        lo, hi = airframe.rotor_limits()
        self.u_scale = float(airframe.omega_max**2)
        try:
            trim = capability(airframe, config.authority_threshold).flight_trim  # level, or tilted after a loss
        except NoHoverError as exc:
            raise InputError(f"NMPC needs an airframe that can hover; {exc}") from exc
        self.trim = trim
        self.u_hover = trim.omega_squared.copy()
        self.u_hover_n = self.u_hover / self.u_scale
        working = hi > 0
        # idle speed, but never above the hover trim (a rotor stopped to balance a failed one stays allowed)
        idle = np.minimum((config.idle_speed_fraction * airframe.omega_max) ** 2, self.u_hover)
        lo = np.where(working, np.maximum(lo, idle), lo)
        self.working_rotors = working
        self.bounds = Bounds(lo / self.u_scale, hi / self.u_scale,
                             None if config.max_tilt_deg is None else float(np.radians(config.max_tilt_deg)))
        self.rk4 = self.model.rk4_step(config.dt, config.substeps, attitude="euler") if not self.n_motor else \
            self.model.motor_rk4_step(config.dt, config.substeps, self.motor_time_constant, self.u_scale)

        x = ca.SX.sym("x", self.nx)
        un = ca.SX.sym("u_normalised", self.nu)
        wind = ca.SX.sym("wind", 3)
        dist = ca.SX.sym("disturbance", 6)
        x_next = self.rk4(x, un * self.u_scale, wind, dist)
        self.step = ca.Function("mpc_step", [x, un, wind, dist], [x_next],
                                ["x", "u_normalised", "wind", "disturbance"], ["x_next"])
        # The Jacobians are taken at max(u, floor): the gyroscopic term's d sqrt(u)/du is unbounded at a
        # stopped rotor (the model smooths it to 1/(2 eps)), which would wreck the QP's conditioning for a
        # rotor that the trim stops; above the floor (every rotor at idle or faster) they are exact.
        v = ca.SX.sym("u_linearisation", self.nu)
        x_next_v = self.rk4(x, v * self.u_scale, wind, dist)
        # one Jacobian in [x, u] by reverse mode (nx adjoint sweeps): about 30 % fewer operations than CasADi's
        # default choice (forward sweeps over the nx + nu columns), the same values to rounding
        J = ca.jacobian(x_next_v, ca.vertcat(x, v), {"allow_forward": False})
        jac = ca.Function("mpc_stage_jacobians", [x, v, wind, dist], [J[:, :self.nx], J[:, self.nx:]])
        floor = JACOBIAN_FLOOR_FRACTION**2
        x_lin = x if not self.n_motor else ca.vertcat(x[:N_EULER_STATES], ca.fmax(x[N_EULER_STATES:], floor))
        A, B = jac(x_lin, ca.fmax(un, floor), wind, dist)  # the rotors' speeds as states floored the same way
        # where A_k and B_k can be nonzero at all (the structural pattern of the Jacobians; exact zeros elsewhere):
        # the Riccati recursions of riccati.c skip the rest (about half of A with motor states)
        self.jacobian_pattern = (np.array(ca.DM(A.sparsity(), 1)) != 0, np.array(ca.DM(B.sparsity(), 1)) != 0)
        self.stage_linearization = ca.Function(
            "mpc_stage_linearization", [x, un, wind, dist], [x_next, ca.densify(A), ca.densify(B)],
            ["x", "u_normalised", "wind", "disturbance"], ["x_next", "A", "B"], {"cse": True})

        w = config.weights
        self.Q = np.concatenate([w.state_diagonal(), np.full(self.n_motor, w.input)])
        self.R = np.full(self.nu, w.input)
        self.P = self._terminal_weight()

    def state_targets(self, targets: Any, u_ref: Any) -> Any:
        """The target states (N+1, nx): the Euler targets (N+1, 12) and, with motor states, the target inputs
        (N, n) as their targets (the last one held at node N)."""
        if not self.n_motor:
            return targets
        if isinstance(targets, np.ndarray):
            return np.hstack([targets, np.vstack([u_ref, u_ref[-1:]])])
        return ca.horzcat(targets, ca.vertcat(u_ref, u_ref[u_ref.shape[0] - 1, :]))

    # ------------------------------------------------------------------ cost pieces
    def hover_state(self, position: np.ndarray | None = None, yaw: float = 0.0) -> np.ndarray:
        """Model state (nx,) at rest at the trim attitude (level, or the tilted trim after a rotor loss), at
        ``position`` [m] (E) and ``yaw`` [rad] (the rotors, if they are states, at the hover trim)."""
        x = np.zeros(self.nx)
        if position is not None:
            x[0:3] = position
        x[3:5] = self.trim.euler[0:2]
        x[5] = yaw
        x[N_EULER_STATES:] = self.u_hover_n[:self.n_motor]
        return x

    def _terminal_weight(self) -> np.ndarray:
        """The terminal weight P (nx, nx) and, in :attr:`terminal_source` / :attr:`terminal_note`, how it was made.

        ``terminal="dare"``: the DARE solution of the hover linearisation when it is *stabilising* (the spectral
        radius of ``A - B K`` below ``1 - DARE_STABILITY_MARGIN``). When the linearisation has an uncontrollable
        mode on the unit circle, the DARE has no stabilising solution, and a numerical solver still returns a
        matrix whose entries grow without bound along that mode (1e11 on the yaw rate of a flat Hexa X with
        motors 1 and 2 failed: the remaining CW rotors are both on the left, so roll and yaw torques are the
        same input direction); such a weight ruins every QP built on it. The weight is then
        ``terminal_scale * Q`` (as ``terminal="scaled"``), which tracks that mode over the horizon like the
        stage cost does, and :attr:`terminal_note` says so."""
        w = self.config.weights
        Qm = np.diag(self.Q)
        self.terminal_note = ""
        if w.terminal == "scaled":
            self.terminal_source = "scaled"
            return Qm * w.terminal_scale
        xh = self.hover_state()
        _, A, B = (np.array(v) for v in self.stage_linearization(xh, self.u_hover_n, np.zeros(3), np.zeros(6)))
        B[:, ~self.working_rotors] = 0.0  # a failed rotor's column (d sqrt(u)/du at u = 0) is not authority
        Rm = np.diag(self.R)
        try:
            P = scipy.linalg.solve_discrete_are(A, B, Qm, Rm)
            P = 0.5 * (P + P.T)
            K = np.linalg.solve(Rm + B.T @ P @ B, B.T @ P @ A)
            radius = float(np.max(np.abs(np.linalg.eigvals(A - B @ K))))
            reason = "" if np.all(np.isfinite(P)) and radius < 1.0 - DARE_STABILITY_MARGIN else \
                f"the closed loop of its solution has spectral radius {radius:.9f}"
        except (np.linalg.LinAlgError, ValueError) as exc:
            reason = str(exc)
        if not reason:
            self.terminal_source = "dare"
            return P
        self.terminal_source = "scaled"
        self.terminal_note = (f"the hover linearisation of {self.airframe.name!r} is not stabilisable (the DARE has no "
                              f"stabilising solution: {reason}); terminal weight = {w.terminal_scale:g} x stage weight")
        return Qm * w.terminal_scale

    def cost(self, X: np.ndarray, U: np.ndarray, refs: np.ndarray, u_ref: np.ndarray) -> float:
        """Cost of a plan: X (N+1, nx), U (N, n) normalised, refs (N+1, nx), u_ref (N, n) normalised."""
        e = X - refs
        du = U - u_ref
        stage = float(np.sum(e[:-1] ** 2 * self.Q) + np.sum(du**2 * self.R))
        return stage + float(e[-1] @ self.P @ e[-1])

    # ------------------------------------------------------------------ references
    def reference_trajectory(self, reference: object, t0: float) -> tuple[np.ndarray, np.ndarray]:
        """The reference at t0 + k dt, k = 0..N: Euler states (N+1, 12) and accelerations in E (N+1, 3)."""
        return reference_states(reference, t0 + self.dt * np.arange(self.N + 1))

    def rollout(self, x0: np.ndarray, U: np.ndarray, wind: np.ndarray | None = None,
                disturbance: np.ndarray | None = None) -> np.ndarray:
        """Nonlinear prediction (N+1, nx) from x0 (nx,) under normalised inputs U (N, n)."""
        wind = np.zeros(3) if wind is None else np.asarray(wind, dtype=float)
        dist = np.zeros(6) if disturbance is None else np.asarray(disturbance, dtype=float)
        X = np.empty((U.shape[0] + 1, self.nx))
        X[0] = x0
        for k in range(U.shape[0]):
            X[k + 1] = np.array(self.step(X[k], U[k], wind, dist)).ravel()
        return X
