"""The symbolic model against independent computations: E_B, dE_B/dgamma, hover, free fall, torque-free
rigid body, Euler vs quaternion, Jacobians, RK4 order against CVODES."""

import casadi as ca
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mrctrl import Airframe, airframes
from mrctrl.conventions import GRAVITY, euler_state_to_quaternion_state, quaternion_state_to_euler_state
from mrctrl.model import build_model
from mrctrl.trim import hover_trim

LAYOUTS = ["quad_x", "quad_plus", "hexa_x", "hexa_plus", "octo_x"]


def independent_movement_matrix(af: Airframe) -> np.ndarray:
    """Eqs. 12-13 written out component by component (no np.cross, no shared code)."""
    b, d = af.thrust_coefficient, af.drag_coefficient
    cols = []
    for r in af.rotors:
        (px, py, pz), (nx, ny, nz) = r.position, r.axis
        torque_arm = (py * nz - pz * ny, pz * nx - px * nz, px * ny - py * nx)
        cols.append([b * nx, b * ny, b * nz] + [b * t + r.spin * d * n for t, n in zip(torque_arm, (nx, ny, nz),
                                                                                      strict=True)])
    return np.array(cols).T


@pytest.mark.parametrize("preset", LAYOUTS)
@pytest.mark.parametrize(("tilt", "scheme"), [(0.0, "radial"), (12.0, "radial"), (20.0, "tangential")])
def test_movement_matrix_matches_independent_computation(preset, tilt, scheme):
    af = airframes.get(preset, tilt_deg=tilt, scheme=scheme)
    np.testing.assert_allclose(af.movement_matrix(), independent_movement_matrix(af), rtol=1e-13, atol=1e-20)


@pytest.mark.parametrize("preset", LAYOUTS)
def test_flat_layouts_have_rank_4(preset):
    assert np.linalg.matrix_rank(airframes.get(preset).movement_matrix()) == 4


@pytest.mark.parametrize("scheme", ["radial", "tangential"])
@pytest.mark.parametrize("tilt", [2.0, 10.0, 20.0])
def test_tilted_hexarotor_has_rank_6(scheme, tilt):
    assert np.linalg.matrix_rank(airframes.hexa_x(tilt, scheme).movement_matrix()) == 6


def test_paper_hexa_x_columns():
    """Flat Hexa X: motor 1 (right, CW) rolls left-side-down... i.e. tau_x = y F < 0, and yaws +d."""
    af = airframes.default()
    E = af.movement_matrix()
    b, d, l = af.thrust_coefficient, af.drag_coefficient, af.layout.arm_length
    np.testing.assert_allclose(E[:, 0], [0, 0, b, -l * b, 0, d], atol=1e-18)
    np.testing.assert_allclose(E[:, 2], [0, 0, b, l / 2 * b, -l * np.cos(np.pi / 6) * b, d], atol=1e-18)


@pytest.mark.parametrize("preset", ["hexa_x", "octo_x"])
@pytest.mark.parametrize("scheme", ["radial", "tangential"])
@pytest.mark.parametrize("configuration", ["inward", "outward"])
def test_symbolic_movement_matrix_equals_numeric_and_its_tilt_derivative(preset, scheme, configuration):
    m = build_model(airframes.get(preset, tilt_deg=10.0, scheme=scheme, configuration=configuration))
    for g in (0.0, 7.0, 15.0, 20.0):
        np.testing.assert_allclose(np.array(m.movement_matrix(np.radians(g))),
                                   airframes.get(preset, tilt_deg=g, scheme=scheme,
                                                 configuration=configuration).movement_matrix(), atol=1e-18)
    tilt = ca.SX.sym("g")
    dE = ca.Function("dE", [tilt], [ca.jacobian(ca.vec(m.movement_matrix(tilt)), tilt)])
    for g in np.radians([3.0, 11.0, 19.0]):
        h = 1e-6
        fd = (np.array(m.movement_matrix(g + h)) - np.array(m.movement_matrix(g - h))).reshape(-1, order="F") / (2 * h)
        np.testing.assert_allclose(np.array(dE(g)).ravel(), fd, rtol=1e-6, atol=1e-13)


@pytest.mark.parametrize("af", [airframes.default(), airframes.default(tilt_deg=20),
                                airframes.hexa_x(15, "tangential"), airframes.octo_x(10)])
def test_hover_trim_is_an_equilibrium(af):
    trim = hover_trim(af)
    m = build_model(af)
    x = np.zeros(12)
    np.testing.assert_allclose(np.array(m.dynamics(x, trim.omega_squared, 0, 0)).ravel(), 0, atol=1e-12)
    xq = euler_state_to_quaternion_state(x)
    np.testing.assert_allclose(np.array(m.dynamics_quaternion(xq, trim.omega_squared, 0, 0)).ravel(), 0, atol=1e-12)
    assert trim.residual_norm < 1e-9 * af.weight


def test_free_fall_gives_minus_g():
    af = airframes.default()
    m = build_model(af)
    x = np.array([0, 0, 10, 0.3, -0.2, 1.0, 0, 0, 0, 0, 0, 0.0])
    xdot = np.array(m.dynamics(x, np.zeros(6), 0, 0)).ravel()
    np.testing.assert_allclose(xdot[6:9], [0, 0, -GRAVITY], atol=1e-14)
    np.testing.assert_allclose(xdot[9:12], 0, atol=1e-14)


def test_body_drag_acts_on_air_relative_velocity():
    af = airframes.default()
    m = build_model(af)
    trim = hover_trim(af)
    x = np.zeros(12)
    # still air, vehicle moving +X at 2 m/s == vehicle at rest in a -2 m/s wind
    a1 = np.array(m.dynamics(x + np.eye(12)[6] * 2.0, trim.omega_squared, 0, 0)).ravel()
    a2 = np.array(m.dynamics(x, trim.omega_squared, [-2.0, 0, 0], 0)).ravel()
    np.testing.assert_allclose(a1[6:], a2[6:], atol=1e-14)
    assert np.isclose(a1[6], -af.body_drag[0] * 2.0 / af.mass)


def test_external_disturbance_force_in_earth_frame():
    af = airframes.default()
    m = build_model(af)
    trim = hover_trim(af)
    x = np.zeros(12)
    x[5] = 0.7  # yawed: a force given in E must still push along E
    xdot = np.array(m.dynamics(x, trim.omega_squared, 0, [1.0, 0, 0, 0, 0, 0.01])).ravel()
    np.testing.assert_allclose(xdot[6:9], [1.0 / af.mass, 0, 0], atol=1e-12)
    assert np.isclose(xdot[11], 0.01 / af.inertia_matrix[2, 2])


def test_gyroscopic_torque_of_tilted_rotors():
    """J_r w x sum PR_i Omega_i n_i: zero for balanced spins, nonzero when one rotor spins faster."""
    af = airframes.hexa_x(20, "tangential")
    m = build_model(af)
    trim = hover_trim(af)
    x = np.zeros(12)
    x[9] = 1.0  # roll rate
    u = trim.omega_squared.copy()
    base = np.array(m.dynamics(x, u, 0, 0)).ravel()
    u[0] *= 1.21  # motor 1 (CW) 10 % faster
    fast = np.array(m.dynamics(x, u, 0, 0)).ravel()
    omega = np.sqrt(u)
    h = (af.axes * af.spins * omega).sum(axis=1)
    h0 = (af.axes * af.spins * np.sqrt(trim.omega_squared)).sum(axis=1)
    w = np.array([1.0, 0, 0])
    expected = np.linalg.solve(af.inertia_matrix, af.rotor_inertia * (np.cross(w, h) - np.cross(w, h0))
                               + af.movement_matrix()[3:] @ (u - trim.omega_squared))
    np.testing.assert_allclose(fast[9:] - base[9:], expected, rtol=1e-6, atol=1e-9)


def test_torque_free_body_conserves_angular_momentum():
    from mrctrl.simulation import RpmSchedule, simulate

    af = airframes.default().replace(inertia=np.diag([0.03, 0.05, 0.08]), body_drag=(0, 0, 0))
    x0 = np.zeros(12)
    x0[9:12] = [0.5, 2.0, 0.3]  # near the unstable middle axis: a demanding tumble
    res = simulate(af, 20.0, x0=x0, rpm_schedule=RpmSchedule((0.0,), ((0.0,) * 6,)), max_position=1e6)
    assert res.completed
    from mrctrl.conventions import quaternion_to_rotation

    I = af.inertia_matrix
    L = np.array([quaternion_to_rotation(q) @ (I @ w) for q, w in zip(res.quaternion, res.rates, strict=True)])
    energy = 0.5 * np.einsum("ni,ij,nj->n", res.rates, I, res.rates)
    assert np.abs(L - L[0]).max() < 1e-8 * np.linalg.norm(L[0])
    assert np.abs(energy - energy[0]).max() < 1e-8 * energy[0]
    assert np.ptp(res.rates[:, 0]) > 0.5  # it really tumbled
    np.testing.assert_allclose(res.position[-1, 2], -0.5 * GRAVITY * 20.0**2, rtol=1e-9)


rates = st.tuples(*[st.floats(-0.5, 0.5)] * 3)


@given(rates, st.floats(0.95, 1.05))
def test_euler_and_quaternion_variants_agree(w0, scale):
    af = airframes.hexa_x(15, "tangential")
    m = build_model(af)
    trim = hover_trim(af)
    u = trim.omega_squared * scale
    u[1] *= 1.01
    x = np.zeros(12)
    x[9:12] = w0
    xq = euler_state_to_quaternion_state(x)
    se, sq = m.rk4_step(0.01, attitude="euler"), m.rk4_step(0.01)
    for _ in range(100):
        x = np.array(se(x, u, [1, 0, 0], 0)).ravel()
        xq = np.array(sq(xq, u, [1, 0, 0], 0)).ravel()
    np.testing.assert_allclose(quaternion_state_to_euler_state(xq), x, atol=1e-7)


def test_linearization_matches_central_differences():
    af = airframes.hexa_x(20, "tangential")
    m = build_model(af)
    trim = hover_trim(af)
    rng = np.random.default_rng(1)
    x = rng.normal(scale=0.3, size=12)
    u = trim.omega_squared * (1 + 0.1 * rng.normal(size=6))
    A, B = (np.array(v) for v in m.linearization(x, u, [1, 2, 0], 0))
    f = lambda xx, uu: np.array(m.dynamics(xx, uu, [1, 2, 0], 0)).ravel()  # noqa: E731
    hx, hu = 1e-6, 1e-2
    A_fd = np.column_stack([(f(x + hx * e, u) - f(x - hx * e, u)) / (2 * hx) for e in np.eye(12)])
    B_fd = np.column_stack([(f(x, u + hu * e) - f(x, u - hu * e)) / (2 * hu) for e in np.eye(6)])
    np.testing.assert_allclose(A, A_fd, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(B, B_fd, rtol=1e-5, atol=1e-11)


def test_rk4_converges_at_fourth_order_against_cvodes():
    af = airframes.hexa_x(15, "tangential")
    m = build_model(af)
    trim = hover_trim(af)
    u = trim.omega_squared * np.array([1.02, 0.98, 1.01, 0.99, 1.0, 1.0])
    x0 = euler_state_to_quaternion_state(np.r_[0, 0, 0, 0.2, -0.1, 0.3, 1, 0, 0, 0.5, -0.4, 0.8])
    T = 1.0
    x = ca.SX.sym("x", 13)
    cv = ca.integrator("cv", "cvodes", {"x": x, "ode": m.dynamics_quaternion(x, u, 0, 0)}, 0.0, T,
                       {"abstol": 1e-13, "reltol": 1e-13})
    ref = np.array(cv(x0=x0)["xf"]).ravel()
    errs = []
    for steps in (10, 20, 40):
        f = m.rk4_step(T / steps)
        xk = x0
        for _ in range(steps):
            xk = np.array(f(xk, u, 0, 0)).ravel()
        errs.append(np.linalg.norm(xk - ref))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 3.6), (errs, orders)


def test_named_functions_have_named_inputs():
    m = build_model(airframes.default())
    assert m.dynamics.name_in() == ["x", "u", "wind", "disturbance"]
    assert m.dynamics.name_out() == ["xdot"]
    assert m.linearization.name_out() == ["A", "B"]
    assert m.movement_matrix.name_in() == ["tilt"]
    assert build_model(airframes.default()) is m  # cached: nobody rebuilds the physics
