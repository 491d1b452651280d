"""The symbolic model: movement matrix E_B and Newton-Euler dynamics in the hybrid frame, as named
``casadi.Function`` objects that every consumer (linearisation, allocation, MPC, simulation) calls.

Physics (eqs. 4-7 of the paper, hybrid frame: translation in E, rotation in B)::

    xi_dot      = v                                                    (E)
    m v_dot     = R (E_f u + F_drag) + m (0, 0, -g) + F_ext            (E)
    I w_dot     = E_tau u - w x (I w) + tau_gyro + tau_ext             (B)
    eta_dot     = T(eta) w        (Euler variant)   or   q_dot = 1/2 q (x) (0, w)  (quaternion variant)

    F_drag   = -diag(body_drag) R^T (v - wind)             body drag on the air-relative velocity (B)
    tau_gyro = J_r w x sum_i PR_i Omega_i n_i              gyroscopic torque of the spinning rotors (B):
               a CW rotor (PR = +1) spins about -n_i, so its angular momentum is -J_r Omega_i n_i and the
               torque on the body is -w x h. Omega_i = sqrt(u_i) is smoothed as sqrt(u_i + eps^2) - eps
               with eps = 1e-3 rad/s so that the Jacobian stays finite at a stopped rotor.

Rotor aerodynamics (``build_model(airframe, rotor_aerodynamics=True)``)
    The airframe's nominal rotor drag and axial inflow (:meth:`mrctrl.airframe.Airframe.nominal_rotor_aerodynamics`,
    RotorPy's rotor model, the same terms as the realistic plant's :func:`mrctrl.plant.plant_dynamics`): each
    rotor's air velocity ``v_i = R^T (v - wind) + w x p_i`` (B) gives the force
    ``f_i = -Omega_i (k_d (v_i - (n_i . v_i) n_i) + k_z (n_i . v_i) n_i)`` at the rotor, and its moment
    ``p_i x f_i``; Omega_i smoothed as in the gyroscopic term.

Inputs of every dynamics Function: ``x`` (12 or 13), ``u`` = omega^2 (n), ``wind`` = air velocity in E (3),
``disturbance`` = [external force in E (3) N, external torque in B (3) N m]. Omitted keyword inputs are 0.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .airframe import Airframe
from .conventions import (
    GRAVITY,
    N_EULER_STATES,
    N_QUATERNION_STATES,
    euler_rate_matrix,
    quaternion_to_rotation,
    rotation_matrix,
)
from .errors import InputError
from .geometry import movement_matrix_from_geometry
from .propulsion import RotorAerodynamics, first_order_step

_SQRT_EPS = 1e-3  # rad/s, smoothing of Omega = sqrt(u) in the gyroscopic term
_QUAT_STABILISATION = 1.0  # 1/s, pulls |q| back to 1 in the continuous model (no effect on unit q)


_CSE = {"cse": True}  # common-subexpression elimination: ~20 % fewer operations per RK4 step


def _const(a: np.ndarray) -> ca.DM:
    """A constant matrix with exact zeros made structural, so that SX drops the terms they multiply."""
    m = ca.DM(np.asarray(a, dtype=float))
    m = ca.sparsify(m)
    return m


def _euler_rhs(af: Airframe, x: ca.SX, u: ca.SX, wind: ca.SX, dist: ca.SX, R: ca.SX,
               aero: RotorAerodynamics | None = None) -> tuple[ca.SX, ca.SX]:
    """Translational acceleration (E) and angular acceleration (B) shared by both attitude variants; ``aero``
    the rotor aerodynamics to include (module docstring), None for the paper's model."""
    E = _const(af.movement_matrix())
    inertia = _const(af.inertia_matrix)
    inertia_inv = _const(np.linalg.inv(af.inertia_matrix))
    vel, rates = x[-6:-3], x[-3:]
    wrench = E @ u
    v_air_b = R.T @ (vel - wind)
    f_body = wrench[0:3] - ca.DM(af.body_drag) * v_air_b
    acc = (R @ f_body + dist[0:3]) / af.mass + ca.DM([0.0, 0.0, -GRAVITY])
    omega_rotor = ca.sqrt(u + _SQRT_EPS**2) - _SQRT_EPS
    h_dir = _const(af.axes) @ (ca.DM(af.spins) * omega_rotor)  # sum_i PR_i Omega_i n_i
    tau_gyro = af.rotor_inertia * ca.cross(rates, h_dir)
    tau = wrench[3:6] + tau_gyro - ca.cross(rates, inertia @ rates) + dist[3:6]
    if aero is not None and not aero.ideal:
        f_aero, tau_aero = ca.SX.zeros(3), ca.SX.zeros(3)
        for i in range(af.n_rotors):
            n_i, p_i = ca.DM(af.axes[:, i]), ca.DM(af.positions[:, i])
            v_i = v_air_b + ca.cross(rates, p_i)
            axial = ca.dot(n_i, v_i)
            f_i = -omega_rotor[i] * (aero.rotor_drag * (v_i - axial * n_i) + aero.inflow * axial * n_i)
            f_aero = f_aero + f_i
            tau_aero = tau_aero + ca.cross(p_i, f_i)
        acc = acc + (R @ f_aero) / af.mass
        tau = tau + tau_aero
    return acc, inertia_inv @ tau


def _quaternion_derivative(q: ca.SX, w: ca.SX) -> ca.SX:
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    p, qq, r = w[0], w[1], w[2]
    dq = 0.5 * ca.vertcat(
        -qx * p - qy * qq - qz * r,
        qw * p + qy * r - qz * qq,
        qw * qq + qz * p - qx * r,
        qw * r + qx * qq - qy * p,
    )
    return dq + _QUAT_STABILISATION * (1 - ca.dot(q, q)) * q


@dataclass(frozen=True, eq=False)
class Model:
    """Named CasADi Functions of one airframe. Build with :func:`build_model` (cached).

    Attributes
        airframe: the airframe.
        movement_matrix: ``E_B(tilt)`` Function (input ``tilt`` [rad], output ``E_B`` 6 x n). Symbolic in the
            tilt when the airframe has a paper layout (exact d/dgamma); otherwise constant.
        wrench: ``wrench(u)`` -> body wrench [Fx..tau_z] (6).
        dynamics: Euler variant, x (12) -> ``xdot``.
        dynamics_quaternion: quaternion variant, x (13) -> ``xdot``.
        linearization: exact Jacobians ``A = d xdot/dx`` (12 x 12) and ``B = d xdot/du`` (12 x n) of
            ``dynamics`` at (x, u, wind, disturbance).
        rotor_aerodynamics: the rotor drag and inflow in the dynamics (module docstring), None without.
    """

    airframe: Airframe
    movement_matrix: ca.Function
    wrench: ca.Function
    dynamics: ca.Function
    dynamics_quaternion: ca.Function
    linearization: ca.Function
    rotor_aerodynamics: RotorAerodynamics | None = None
    _steps: dict = field(default_factory=dict, repr=False)

    @property
    def n_rotors(self) -> int:
        """Number of rotors (inputs)."""
        return self.airframe.n_rotors

    def rk4_step(self, dt: float, substeps: int = 1, attitude: str = "quaternion") -> ca.Function:
        """Fixed-step RK4 over ``dt`` [s] in ``substeps`` steps, inputs held constant (zero-order hold).

        Returns ``rk4_step(x, u, wind, disturbance) -> x_next``; the quaternion is re-normalised.
        """
        if not (np.isfinite(dt) and dt > 0):
            raise InputError(f"dt must be > 0 s, got {dt!r}")
        if int(substeps) != substeps or substeps < 1:
            raise InputError(f"substeps must be a positive integer, got {substeps!r}")
        if attitude not in ("quaternion", "euler"):
            raise InputError(f"attitude must be 'quaternion' or 'euler', got {attitude!r}")
        key = (float(dt), int(substeps), attitude)
        if key not in self._steps:
            f = self.dynamics_quaternion if attitude == "quaternion" else self.dynamics
            nx = N_QUATERNION_STATES if attitude == "quaternion" else N_EULER_STATES
            x = ca.SX.sym("x", nx)
            u = ca.SX.sym("u", self.n_rotors)
            wind = ca.SX.sym("wind", 3)
            dist = ca.SX.sym("disturbance", 6)
            h = float(dt) / int(substeps)
            xk = x
            for _ in range(int(substeps)):
                k1 = f(xk, u, wind, dist)
                k2 = f(xk + h / 2 * k1, u, wind, dist)
                k3 = f(xk + h / 2 * k2, u, wind, dist)
                k4 = f(xk + h * k3, u, wind, dist)
                xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            if attitude == "quaternion":
                q = xk[3:7]
                xk = ca.vertcat(xk[0:3], q / ca.norm_2(q), xk[7:])
            self._steps[key] = ca.Function(
                "rk4_step", [x, u, wind, dist], [xk], ["x", "u", "wind", "disturbance"], ["x_next"], _CSE
            )
        return self._steps[key]


    def motor_rk4_step(self, dt: float, substeps: int, time_constant: float, u_scale: float) -> ca.Function:
        """The Euler model with first-order motor states (the NMPC's ``MPCConfig.motor_model``): ``(x (12 + n),
        u_c (n) [rad^2/s^2], wind, disturbance) -> x_next``, with ``x[12:]`` the rotors' omega^2 / ``u_scale``
        following the command as ``dz/dt = (u_c / u_scale - z) / time_constant`` [s]. Over each of the
        ``substeps`` steps of ``dt`` [s] the lag is solved exactly, ``z(s) = c + (z_0 - c) exp(-s / tau)``, and the
        rigid body integrated by RK4 with z(s) at its stages."""
        if not (np.isfinite(time_constant) and time_constant > 0):
            raise InputError(f"time_constant must be > 0 s, got {time_constant!r}")
        n = self.n_rotors
        f = self.dynamics
        x = ca.SX.sym("x", N_EULER_STATES + n)
        u = ca.SX.sym("u", n)
        wind, dist = ca.SX.sym("wind", 3), ca.SX.sym("disturbance", 6)
        uc = u / float(u_scale)
        h = float(dt) / int(substeps)
        tau = float(time_constant)
        xb, z = x[:N_EULER_STATES], x[N_EULER_STATES:]
        for _ in range(int(substeps)):
            z_mid, z_end = first_order_step(z, uc, h / 2, tau), first_order_step(z, uc, h, tau)
            k1 = f(xb, z * u_scale, wind, dist)
            k2 = f(xb + h / 2 * k1, z_mid * u_scale, wind, dist)
            k3 = f(xb + h / 2 * k2, z_mid * u_scale, wind, dist)
            k4 = f(xb + h * k3, z_end * u_scale, wind, dist)
            xb = xb + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            z = z_end
        return ca.Function("rk4_motor_step", [x, u, wind, dist], [ca.vertcat(xb, z)],
                           ["x", "u", "wind", "disturbance"], ["x_next"], _CSE)


def build_model(airframe: Airframe, rotor_aerodynamics: bool = False) -> Model:
    """Build (once per airframe) the named CasADi Functions of the model; ``rotor_aerodynamics``: with the
    airframe's nominal rotor drag and inflow (module docstring).

    Cached per airframe *and* its paper layout: two airframes with the same rotors compare equal whether or
    not they carry a :class:`~mrctrl.geometry.Layout`, but only the one with a layout has a symbolic E_B(tilt),
    so the layout is part of the cache key."""
    if not isinstance(airframe, Airframe):
        raise InputError(f"airframe must be an mrctrl Airframe, got {type(airframe).__name__}")
    if not isinstance(rotor_aerodynamics, bool):
        raise InputError(f"rotor_aerodynamics must be True or False, got {rotor_aerodynamics!r}")
    aero = None
    if rotor_aerodynamics:  # the rotor drag and inflow only: translational lift, frame drag and ground effect stay
        nominal = airframe.nominal_rotor_aerodynamics()  # the plant's (smaller, or the ground's, not the model's)
        aero = RotorAerodynamics(rotor_drag=nominal.rotor_drag, inflow=nominal.inflow)
    return _build_model(airframe, airframe.layout, aero)


@functools.lru_cache(maxsize=64)
def _build_model(airframe: Airframe, layout: object, aero: RotorAerodynamics | None = None) -> Model:
    af = airframe
    n = af.n_rotors
    u = ca.SX.sym("u", n)
    wind = ca.SX.sym("wind", 3)
    dist = ca.SX.sym("disturbance", 6)

    tilt = ca.SX.sym("tilt")
    if af.layout is not None:
        E_sym = movement_matrix_from_geometry(
            af.layout.positions(), af.layout.axes(tilt), af.spins, af.thrust_coefficient, af.drag_coefficient
        )
    else:
        E_sym = ca.SX(ca.DM(af.movement_matrix())) + 0 * tilt
    movement_matrix = ca.Function("movement_matrix", [tilt], [E_sym], ["tilt"], ["E_B"])
    wrench = ca.Function("wrench", [u], [ca.DM(af.movement_matrix()) @ u], ["u"], ["wrench"])

    x = ca.SX.sym("x", N_EULER_STATES)
    eta, rates = x[3:6], x[9:12]
    R = rotation_matrix(eta[0], eta[1], eta[2])
    acc, wdot = _euler_rhs(af, x, u, wind, dist, R, aero)
    xdot = ca.vertcat(x[6:9], euler_rate_matrix(eta[0], eta[1]) @ rates, acc, wdot)
    names_in = ["x", "u", "wind", "disturbance"]
    dynamics = ca.Function("dynamics", [x, u, wind, dist], [xdot], names_in, ["xdot"], _CSE)
    linearization = ca.Function(
        "linearization", [x, u, wind, dist], [ca.jacobian(xdot, x), ca.jacobian(xdot, u)], names_in, ["A", "B"], _CSE
    )

    xq = ca.SX.sym("x", N_QUATERNION_STATES)
    q, wq = xq[3:7], xq[10:13]
    Rq = quaternion_to_rotation(q)
    accq, wdotq = _euler_rhs(af, xq, u, wind, dist, Rq, aero)
    xdotq = ca.vertcat(xq[7:10], _quaternion_derivative(q, wq), accq, wdotq)
    dynamics_quaternion = ca.Function("dynamics_quaternion", [xq, u, wind, dist], [xdotq], names_in, ["xdot"], _CSE)

    return Model(af, movement_matrix, wrench, dynamics, dynamics_quaternion, linearization, aero)
