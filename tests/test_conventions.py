"""Conventions: rotation matrix of eq. 3, quaternion/Euler round trips, rpm conversion, signs."""

import casadi as ca
import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from mrctrl import conventions as c

angles = st.tuples(st.floats(-3.1, 3.1), st.floats(-1.5, 1.5), st.floats(-3.1, 3.1))


def _axis_rotation(axis: int, a: float) -> np.ndarray:
    """Elementary rotations written independently of eq. 3."""
    ca_, sa = np.cos(a), np.sin(a)
    if axis == 0:
        return np.array([[1, 0, 0], [0, ca_, -sa], [0, sa, ca_]])
    if axis == 1:
        return np.array([[ca_, 0, sa], [0, 1, 0], [-sa, 0, ca_]])
    return np.array([[ca_, -sa, 0], [sa, ca_, 0], [0, 0, 1]])


@given(angles)
def test_rotation_matrix_is_zyx_product(e):
    R = c.rotation_matrix(*e)
    ref = _axis_rotation(2, e[2]) @ _axis_rotation(1, e[1]) @ _axis_rotation(0, e[0])
    np.testing.assert_allclose(R, ref, atol=1e-12)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)


@given(angles)
def test_symbolic_rotation_matches_numeric(e):
    s = ca.SX.sym("e", 3)
    f = ca.Function("R", [s], [c.rotation_matrix(s[0], s[1], s[2])])
    np.testing.assert_allclose(np.array(f(e)), c.rotation_matrix(*e), atol=1e-12)


@given(angles)
def test_quaternion_round_trip_and_rotation(e):
    q = c.euler_to_quaternion(e)
    assert abs(np.linalg.norm(q) - 1) < 1e-12
    np.testing.assert_allclose(c.quaternion_to_rotation(q), c.rotation_matrix(*e), atol=1e-12)
    np.testing.assert_allclose(c.quaternion_to_euler(q), e, atol=1e-9)


def test_sign_conventions():
    # positive pitch turns the nose down; positive roll puts the right side down; positive yaw turns left
    assert c.rotation_matrix(0, 0.1, 0)[2, 0] < 0
    assert c.rotation_matrix(0.1, 0, 0)[2, 1] > 0
    assert c.rotation_matrix(0, 0, 0.1)[1, 0] > 0
    assert c.CW == 1 and c.CCW == -1
    assert c.WRENCH_LABELS == ("Fx", "Fy", "Fz", "tau_x", "tau_y", "tau_z")


def test_rpm_conversion():
    assert np.isclose(c.rpm_to_rad_s(30 / np.pi), 1.0)
    np.testing.assert_allclose(c.rad_s_to_rpm(c.rpm_to_rad_s([3480, 1.0])), [3480, 1.0])


@given(angles)
def test_euler_rate_matrix_matches_finite_difference_of_rotation(e):
    # eta_dot = T w  <=>  R_dot = R [w]x
    w = np.array([0.3, -0.2, 0.5])
    eta_dot = c.euler_rate_matrix(e[0], e[1]) @ w
    h = 1e-6
    Rdot = (c.rotation_matrix(*(np.array(e) + h * eta_dot)) - c.rotation_matrix(*(np.array(e) - h * eta_dot))) / (2 * h)
    wx = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    np.testing.assert_allclose(Rdot, c.rotation_matrix(*e) @ wx, atol=1e-6)
