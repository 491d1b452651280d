"""Conventions used everywhere in mrctrl: frames, units, signs, orderings. Written once, here.

Frames
    E (earth): inertial, right-handed, Z up (normal to the ground), X and Y horizontal.
    B (body):  right-handed, X forward, Y left, Z up, origin at the centre of gravity (as in the paper).

Attitude
    Euler angles eta = [roll phi, pitch theta, yaw psi] in rad, roll-pitch-yaw (ZYX) convention:
    R = Rz(psi) Ry(theta) Rx(phi) maps B-frame vectors to E (eq. 3 of the paper). Positive pitch
    turns the nose down (X_B towards -Z_E); positive roll turns Y_B towards +Z_E (right side down);
    positive yaw turns the nose left (X_B towards +Y_E).
    Quaternions q = [qw, qx, qy, qz] (Hamilton, scalar first) represent the same B->E rotation.

States (hybrid frame, eq. 7)
    Euler variant, 12 states:       [x, y, z, roll, pitch, yaw, vx, vy, vz, p, q, r]
    Quaternion variant, 13 states:  [x, y, z, qw, qx, qy, qz, vx, vy, vz, p, q, r]
    Position xi and velocity xi_dot in E [m, m/s]; body rates omega^B in B [rad/s].

Inputs
    u = omega^2, squared rotor speeds [rad^2/s^2], one per rotor, in the airframe's rotor order.
    Rotor speed in rpm: n = 30 omega / pi.

Wrench
    [Fx, Fy, Fz, tau_x, tau_y, tau_z] in B [N, N m]; u_B = E_B u (eq. 16).
    External disturbances enter as a force in E [N] and a torque in B [N m].

Spin sign
    PR = +1 (CW) for a rotor turning clockwise seen from above, -1 (CCW) counter-clockwise (eq. 13).
    A CW rotor's drag reaction torque on the body points along +axis (PR * d * axis * omega^2).

Rotor numbering
    Presets follow the PixHawk / PX4 motor layout (the paper's Fig. 1); see :mod:`mrctrl.airframes`.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from .arrays import is_symbolic, namespace

GRAVITY: float = 9.80665
"""Standard gravity [m/s^2]; gravity acts along -Z_E."""

AIR_DENSITY: float = 1.225
"""ISA sea-level air density [kg/m^3] (documentation only: b and d already contain it)."""

CW: int = 1
"""Spin sign PR of a rotor turning clockwise seen from above."""
CCW: int = -1
"""Spin sign PR of a rotor turning counter-clockwise seen from above."""

WRENCH_LABELS: tuple[str, ...] = ("Fx", "Fy", "Fz", "tau_x", "tau_y", "tau_z")
WRENCH_UNITS: tuple[str, ...] = ("N", "N", "N", "N m", "N m", "N m")

EULER_STATE_LABELS: tuple[str, ...] = ("x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz", "p", "q", "r")
QUATERNION_STATE_LABELS: tuple[str, ...] = (
    "x", "y", "z", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "p", "q", "r",
)
N_EULER_STATES: int = 12
N_QUATERNION_STATES: int = 13

# Slices into the Euler (12) state.
POS = slice(0, 3)
EULER = slice(3, 6)
VEL = slice(6, 9)
RATES = slice(9, 12)
# Slices into the quaternion (13) state.
Q_POS = slice(0, 3)
Q_QUAT = slice(3, 7)
Q_VEL = slice(7, 10)
Q_RATES = slice(10, 13)


def rpm_to_rad_s(rpm: Any) -> Any:
    """Rotor speed in rpm -> rad/s (omega = pi n / 30)."""
    return np.asarray(rpm, dtype=float) * (np.pi / 30.0)


def rad_s_to_rpm(omega: Any) -> Any:
    """Rotor speed in rad/s -> rpm (n = 30 omega / pi)."""
    return np.asarray(omega, dtype=float) * (30.0 / np.pi)


def _is_symbolic(*xs: Any) -> bool:
    return any(isinstance(x, (ca.SX, ca.MX, ca.DM)) for x in xs)


def rotation_matrix(roll: Any, pitch: Any, yaw: Any) -> Any:
    """B->E rotation matrix R of eq. 3 (ZYX). Numeric input gives a (3, 3) ndarray, CasADi input an SX/MX."""
    if _is_symbolic(roll, pitch, yaw):
        c, s = ca.cos, ca.sin
        cf, sf, ct, st, cp, sp = c(roll), s(roll), c(pitch), s(pitch), c(yaw), s(yaw)
        return ca.vertcat(
            ca.horzcat(cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf),
            ca.horzcat(sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf),
            ca.horzcat(-st, ct * sf, ct * cf),
        )
    cf, sf, ct, st, cp, sp = (np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw))
    return np.array(
        [
            [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
            [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
            [-st, ct * sf, ct * cf],
        ]
    )


def euler_rate_matrix(roll: Any, pitch: Any) -> Any:
    """T(eta) with eta_dot = T omega^B for ZYX angles (singular at pitch = +-90 deg)."""
    if _is_symbolic(roll, pitch):
        cf, sf, ct, tt = ca.cos(roll), ca.sin(roll), ca.cos(pitch), ca.tan(pitch)
        return ca.vertcat(
            ca.horzcat(1, sf * tt, cf * tt),
            ca.horzcat(0, cf, -sf),
            ca.horzcat(0, sf / ct, cf / ct),
        )
    cf, sf, ct, tt = np.cos(roll), np.sin(roll), np.cos(pitch), np.tan(pitch)
    return np.array([[1.0, sf * tt, cf * tt], [0.0, cf, -sf], [0.0, sf / ct, cf / ct]])


def _rotation_entries(cf: Any, sf: Any, ct: Any, st: Any, cp: Any, sp: Any) -> tuple[tuple[Any, Any, Any], ...]:
    """Rows of the B->E rotation of eq. 3 from the cosines/sines of roll (f), pitch (t) and yaw (p)."""
    return ((cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf),
            (sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf),
            (-st, ct * sf, ct * cf))


def rotation_matrices(euler: Any) -> np.ndarray:
    """B->E rotation matrices of eq. 3 for stacked ZYX angles ``euler`` (M, 3) [rad] -> (M, 3, 3)."""
    e = np.asarray(euler, dtype=float).reshape(-1, 3)
    rows = _rotation_entries(np.cos(e[:, 0]), np.sin(e[:, 0]), np.cos(e[:, 1]), np.sin(e[:, 1]),
                             np.cos(e[:, 2]), np.sin(e[:, 2]))
    R = np.empty((e.shape[0], 3, 3))
    for i in range(3):
        for j in range(3):
            R[:, i, j] = rows[i][j]
    return R


def rotate(euler: Any, v: Any, transpose: bool = False) -> Any:
    """R(eta) v (B -> E), or R(eta)^T v with ``transpose`` (E -> B), row by row for stacked ZYX angles
    ``euler`` (M, 3) [rad] and vectors ``v`` (M, 3); numpy arrays or CasADi matrices (:mod:`mrctrl.arrays`)."""
    xp = namespace(euler, v)
    c = [xp.col(euler, i) for i in range(3)]
    rows = _rotation_entries(xp.cos(c[0]), xp.sin(c[0]), xp.cos(c[1]), xp.sin(c[1]), xp.cos(c[2]), xp.sin(c[2]))
    vc = [xp.col(v, i) for i in range(3)]
    if transpose:
        return xp.columns(*[rows[0][j] * vc[0] + rows[1][j] * vc[1] + rows[2][j] * vc[2] for j in range(3)])
    return xp.columns(*[rows[i][0] * vc[0] + rows[i][1] * vc[1] + rows[i][2] * vc[2] for i in range(3)])


def compose_attitude(euler: Any, rotation: Any) -> Any:
    """ZYX angles (M, 3) [rad] of ``R(euler) @ rotation`` row by row, for stacked ZYX angles ``euler`` (M, 3)
    and a constant (3, 3) rotation (a body-fixed offset, e.g. a trim attitude; numeric, or a CasADi matrix, a
    parameter of a compiled function); numpy arrays or CasADi matrices (:mod:`mrctrl.arrays`). The yaw stays
    within pi of the input's (no wrap where the input's yaw is unwrapped). Singular, as every ZYX extraction,
    at pitch = +-90 deg."""
    xp = namespace(euler)
    c = [xp.col(euler, i) for i in range(3)]
    rows = _rotation_entries(xp.cos(c[0]), xp.sin(c[0]), xp.cos(c[1]), xp.sin(c[1]), xp.cos(c[2]), xp.sin(c[2]))
    if is_symbolic(rotation):  # a CasADi (3, 3): the rotation is a parameter of a compiled function
        Rs = rotation

        def value(i: int, j: int) -> Any:
            return Rs[i, j]
    else:
        Rh = np.asarray(rotation, dtype=float).reshape(3, 3)

        def value(i: int, j: int) -> Any:
            return float(Rh[i, j])

    def entry(i: int, j: int) -> Any:
        return rows[i][0] * value(0, j) + rows[i][1] * value(1, j) + rows[i][2] * value(2, j)

    roll = xp.atan2(entry(2, 1), entry(2, 2))
    pitch = -xp.asin(xp.fmin(xp.fmax(entry(2, 0), -1.0), 1.0))
    yaw = xp.atan2(entry(1, 0), entry(0, 0))
    offset = yaw - c[2]  # keep the yaw on the branch of the input's (an unwrapped reference yaw stays unwrapped)
    return xp.columns(roll, pitch, c[2] + xp.atan2(xp.sin(offset), xp.cos(offset)))


def partial_rotation(rotation: Any, fraction: float) -> np.ndarray:
    """The rotation ``fraction`` of the way from the identity to ``rotation`` (3, 3) about its own axis:
    ``exp(fraction log R)`` (scipy's rotation vectors); 0 gives the identity, 1 ``rotation``."""
    from scipy.spatial.transform import Rotation

    vec = Rotation.from_matrix(np.asarray(rotation, dtype=float)).as_rotvec()
    return np.asarray(Rotation.from_rotvec(float(fraction) * vec).as_matrix(), dtype=float)


def body_rates_from_euler_rates(euler: Any, euler_rate: Any) -> Any:
    """omega^B = T(eta)^-1 eta_dot (the inverse of :func:`euler_rate_matrix`) for ZYX angles [rad] and their
    rates [rad/s], shape (3,) or stacked (M, 3) (the result has the same shape):
    p = phi_dot - sin(theta) psi_dot, q = cos(phi) theta_dot + sin(phi) cos(theta) psi_dot,
    r = -sin(phi) theta_dot + cos(phi) cos(theta) psi_dot. CasADi (M, 3) matrices give an (M, 3) matrix."""
    symbolic = is_symbolic(euler, euler_rate)
    if symbolic:
        xp = namespace(euler, euler_rate)
        phi, theta = xp.col(euler, 0), xp.col(euler, 1)
        dphi, dtheta, dpsi = (xp.col(euler_rate, i) for i in range(3))
        sin, cos = xp.sin, xp.cos
    else:
        eta = np.asarray(euler, dtype=float)
        rate = np.asarray(euler_rate, dtype=float)
        phi, theta = eta[..., 0], eta[..., 1]
        dphi, dtheta, dpsi = rate[..., 0], rate[..., 1], rate[..., 2]
        sin, cos = np.sin, np.cos
    sf, cf, st, ct = sin(phi), cos(phi), sin(theta), cos(theta)
    comps = (dphi - st * dpsi, cf * dtheta + sf * ct * dpsi, -sf * dtheta + cf * ct * dpsi)
    return xp.columns(*comps) if symbolic else np.stack(comps, axis=-1)


def quaternion_to_rotation(q: Any) -> Any:
    """B->E rotation matrix of a unit quaternion [qw, qx, qy, qz] (numeric or CasADi)."""
    if _is_symbolic(q):
        w, x, y, z = q[0], q[1], q[2], q[3]
        return ca.vertcat(
            ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
        )
    w, x, y, z = np.asarray(q, dtype=float)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def euler_to_quaternion(euler: Any) -> np.ndarray:
    """ZYX Euler angles [roll, pitch, yaw] (rad), shape (3,) or (N, 3) -> quaternions [qw, qx, qy, qz]."""
    e = np.asarray(euler, dtype=float)
    r, p, y = e[..., 0] / 2, e[..., 1] / 2, e[..., 2] / 2
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def quaternion_to_euler(q: Any) -> Any:
    """Quaternions [qw, qx, qy, qz], shape (4,) or (N, 4) -> ZYX Euler angles [roll, pitch, yaw] (rad).
    A CasADi (4, 1) vector gives the (3, 1) expression of the same formula."""
    if is_symbolic(q):
        q = q / ca.norm_2(q)
        w, x, y, z = q[0], q[1], q[2], q[3]
        atan2, asin = ca.atan2, ca.asin
        clip = lambda v, lo, hi: ca.fmin(ca.fmax(v, lo), hi)  # noqa: E731
    else:
        q = np.asarray(q, dtype=float)
        q = q / np.linalg.norm(q, axis=-1, keepdims=True)
        w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
        atan2, asin, clip = np.arctan2, np.arcsin, np.clip
    roll = atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = asin(clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    if is_symbolic(q):
        return ca.vertcat(roll, pitch, yaw)
    return np.stack([roll, pitch, yaw], axis=-1)


def euler_state_to_quaternion_state(x: Any) -> np.ndarray:
    """12-state (Euler) -> 13-state (quaternion), shape (12,) or (N, 12)."""
    x = np.asarray(x, dtype=float)
    return np.concatenate([x[..., POS], euler_to_quaternion(x[..., EULER]), x[..., VEL], x[..., RATES]], axis=-1)


def quaternion_state_to_euler_state(x: Any) -> Any:
    """13-state (quaternion) -> 12-state (Euler), shape (13,) or (N, 13); a CasADi (13, 1) vector gives the
    (12, 1) expression."""
    if is_symbolic(x):
        return ca.vertcat(x[Q_POS], quaternion_to_euler(x[Q_QUAT]), x[Q_VEL], x[Q_RATES])
    x = np.asarray(x, dtype=float)
    return np.concatenate([x[..., Q_POS], quaternion_to_euler(x[..., Q_QUAT]), x[..., Q_VEL], x[..., Q_RATES]],
                          axis=-1)
