"""Motor dynamics in the NMPC's prediction model (MPCConfig.motor_model, controllers.mpc.ocp): the motor step
against its analytic solution, the shooting step against a fine integration, every solver path, the motor
estimate, and the slow-motor vehicles it makes flyable."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate

from controllers.mpc import NMPC, MPCStatus, available_solvers
from controllers.mpc.config import MPCConfig, motor_model_default
from controllers.mpc.ocp import TrackingOCP, motor_step
from controllers.tracking import TrackingScenario, run_scenario
from mrctrl import airframes
from mrctrl.conventions import N_EULER_STATES
from mrctrl.errors import InputError
from mrctrl.model import build_model
from mrctrl.plant import PlantModel
from mrctrl.references import Hover, Step
from mrctrl.trim import hover_trim

MICRO = airframes.micro_quad()
HEXA = airframes.default(20.0, "tangential")


def test_motor_step_is_the_exact_first_order_solution():
    z0, uc, tau = np.array([0.2, 0.9]), np.array([0.8, 0.1]), 0.072
    for h in (0.0, 0.01, 0.05, 0.3):
        np.testing.assert_allclose(motor_step(z0, uc, h, tau), uc + (z0 - uc) * math.exp(-h / tau), rtol=1e-15)
    sol = scipy.integrate.solve_ivp(lambda _t, z: (uc - z) / tau, (0, 0.05), z0, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(motor_step(z0, uc, 0.05, tau), sol.y[:, -1], atol=1e-10)


@pytest.mark.parametrize("af", [MICRO, HEXA], ids=["micro-quad", "hexa-tangential"])
def test_shooting_step_with_motor_states_converges_to_the_lagged_rigid_body(af):
    """The OCP's step (exact lag, RK4 body) against a fine RK4 of the same ODE; the error falls as RK4's."""
    cfg = MPCConfig(motor_model=True, compile=False)
    ocp = TrackingOCP(af, cfg)
    assert ocp.nx == N_EULER_STATES + af.n_rotors and ocp.n_motor == af.n_rotors
    tau, scale, f = ocp.motor_time_constant, ocp.u_scale, build_model(af).dynamics
    x0 = np.concatenate([[0.1, -0.2, 0.3, 0.05, -0.03, 0.2, 0.5, -0.3, 0.1, 0.3, -0.2, 0.1],
                         ocp.u_hover_n * 0.9])
    uc = ocp.u_hover_n * 1.2

    def rhs(x: np.ndarray) -> np.ndarray:
        z = x[N_EULER_STATES:]
        body = np.array(f(x[:N_EULER_STATES], z * scale, np.zeros(3), np.zeros(6))).ravel()
        return np.concatenate([body, (uc - z) / tau])

    x = x0.copy()
    h = cfg.dt / 2000
    for _ in range(2000):  # fine RK4 of the whole ODE
        k1 = rhs(x)
        k2 = rhs(x + h / 2 * k1)
        k3 = rhs(x + h / 2 * k2)
        k4 = rhs(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    errors = []
    for substeps in (1, 2, 4):
        step = TrackingOCP(af, cfg.replace(substeps=substeps)).step
        got = np.array(step(x0, uc, np.zeros(3), np.zeros(6))).ravel()
        np.testing.assert_allclose(got[N_EULER_STATES:], x[N_EULER_STATES:], atol=1e-12)  # the lag: exact
        errors.append(np.abs(got - x).max())
    assert errors[0] / errors[1] > 8 and errors[1] / errors[2] > 8


@pytest.mark.parametrize("motor", [False, True], ids=["euler", "motor-states"])
def test_stage_jacobians_against_central_differences_and_their_pattern(motor):
    """The stage linearisation's A and B (reverse-mode Jacobians) against central differences of the shooting
    step at random points in wind and disturbance; every entry outside ``jacobian_pattern`` is an exact zero
    (the Riccati recursions and the QP skip them), and with motor states about half of A is such a zero."""
    ocp = TrackingOCP(HEXA, MPCConfig(motor_model=motor, compile=False))
    a_pat, b_pat = ocp.jacobian_pattern
    rng = np.random.default_rng(7)
    for _ in range(3):
        x = ocp.hover_state() + np.concatenate([rng.normal(0, 0.2, N_EULER_STATES), np.zeros(ocp.n_motor)])
        if motor:
            x[N_EULER_STATES:] *= rng.uniform(0.8, 1.2, ocp.n_motor)
        u = ocp.u_hover_n * rng.uniform(0.8, 1.2, ocp.nu)
        wind, dist = rng.normal(0, 2, 3), rng.normal(0, 0.5, 6)
        _, A, B = (np.array(v) for v in ocp.stage_linearization(x, u, wind, dist))
        assert not A[~a_pat].any() and not B[~b_pat].any()

        def f(x_, u_, wind=wind, dist=dist):
            return np.array(ocp.step(x_, u_, wind, dist)).ravel()
        h = 1e-6
        A_fd = np.column_stack([(f(x + h * e, u) - f(x - h * e, u)) / (2 * h) for e in np.eye(ocp.nx)])
        B_fd = np.column_stack([(f(x, u + h * e) - f(x, u - h * e)) / (2 * h) for e in np.eye(ocp.nu)])
        np.testing.assert_allclose(A, A_fd, rtol=0, atol=1e-7 * max(1.0, np.abs(A).max()))
        np.testing.assert_allclose(B, B_fd, rtol=0, atol=1e-7 * max(1.0, np.abs(B).max()))
    if motor:
        assert a_pat.mean() < 0.55


def test_configuration_and_refusals():
    with pytest.raises(InputError, match="motor_model needs the airframe's motor dynamics"):
        NMPC(airframes.default(motor=None), motor_model=True)
    with pytest.raises(InputError, match="motor_model must be True or False"):
        MPCConfig(motor_model="yes")
    assert motor_model_default(MICRO) and motor_model_default(airframes.default())
    assert not motor_model_default(airframes.default(motor=None))
    assert not motor_model_default(MICRO, motors_lag=False)
    assert TrackingScenario(airframe=MICRO, plant="realistic").uses_motor_model
    assert not TrackingScenario(airframe=MICRO).uses_motor_model  # the ideal plant's rotors do not lag
    assert not TrackingScenario(airframe=MICRO, plant="realistic", motor_model=False).uses_motor_model


def test_motor_estimate_follows_the_commands_through_the_lag():
    mpc = NMPC(MICRO, reference=Hover(), motor_model=True)
    hover = hover_trim(MICRO).omega_squared / MICRO.omega_max**2
    np.testing.assert_allclose(mpc.motor_estimate(0.0), hover)  # before the first command: the trim
    x = np.array([0, 0, 0.1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0.0])
    r = mpc.step(0.0, x)
    command = r.omega_squared / MICRO.omega_max**2
    tau = mpc.ocp.motor_time_constant
    np.testing.assert_allclose(mpc.motor_estimate(0.02), command + (hover - command) * math.exp(-0.02 / tau))
    assert r.predicted_states.shape == (mpc.ocp.N + 1, 12)  # the result keeps the Euler states
    mpc.reset()
    np.testing.assert_allclose(mpc.motor_estimate(1.0), hover)


@pytest.mark.parametrize("solver", [s for s in ("fast", "rti-dense", "sqp", "ipopt") if s in available_solvers()])
def test_every_solver_path_plans_with_the_motor_states(solver):
    """A 30 cm step on the 72 ms quadrotor: each solver succeeds, and the plan's first motor state is the
    estimate it was given (the measurement of the rotors)."""
    kw = {"sqp": dict(max_iterations=50)}.get(solver, {})  # from a cold start its default 10 do not converge
    mpc = NMPC(MICRO, reference=Step(target=(0.3, 0.0, 0.0), time=0.0), motor_model=True, solver=solver, **kw)
    r = mpc.solve(0.0, np.zeros(12))
    assert r.status is MPCStatus.SUCCESS, r.message
    assert mpc._plan.X.shape == (mpc.ocp.N + 1, 12 + 4)
    np.testing.assert_allclose(mpc._plan.X[0, 12:], mpc.motor_estimate(0.0), atol=1e-12)
    lo, hi = MICRO.rotor_limits()
    assert np.all(r.omega_squared >= lo) and np.all(r.omega_squared <= hi)


def test_fast_and_dense_rti_agree_with_motor_states():
    """The structured step and the dense RTI solve the same QP: the same commands over a closed loop."""
    from mrctrl.simulation import simulate

    ref = Step(target=(0.5, 0.0, 0.2), time=0.0)
    plant = PlantModel(name="motors", motors=None)
    runs = {}
    for solver in ("fast", "rti-dense"):
        mpc = NMPC(MICRO, reference=ref, motor_model=True, solver=solver, observer=False, control_period=0.02)
        runs[solver] = simulate(MICRO, 1.0, controller=mpc, plant=plant, loop="python")
    scale = MICRO.omega_max**2
    assert np.max(np.abs(runs["fast"].omega_squared - runs["rti-dense"].omega_squared)) / scale < 1e-7


@pytest.mark.slow
def test_slow_motors_defeat_the_nmpc_without_the_model_and_not_with_it():
    """The 30 g quadrotor with its 72 ms motors in the plant, figure-eight in a steady 3 m/s wind (issue 19):
    without motor states the NMPC loses the vehicle; with them it tracks within 0.2 m after the first second.
    The same for the tangential hexarotor with 100/200 ms motors, 20 ms sensor latency (its airframe says
    30/60 ms)."""
    from mrctrl.plant import MotorDynamics, SensorModel

    for af, plant in ((MICRO, PlantModel(name="motors", motors=None)),
                      (HEXA, PlantModel(name="heavy-lag", motors=MotorDynamics(0.1, 0.2),
                                        sensors=SensorModel(latency=0.02)))):
        late = {}
        for model in (False, True):
            res = run_scenario(TrackingScenario(trajectory="figure8", duration=6.0, gust="steady:3,0,0",
                                                airframe=af, plant=plant, motor_model=model))
            err = np.asarray(res.position_error)
            late[model] = float(err[res.simulation.t >= 1.0].max()) if res.metrics.outcome == "completed" \
                else math.inf
        assert late[True] < 0.2 and late[False] > 0.2, (af.name, late)


def test_an_odd_number_of_states_takes_hpipm():
    """A flat pentarotor with motor states has 17 states: riccati.c holds state columns in pairs, so the step
    solves its QPs by HPIPM alone, and succeeds."""
    from mrctrl.airframe import airframe_from_layout
    from mrctrl.geometry import Layout

    lay = Layout(chi_deg=(90, 162, 234, 306, 18), arm_length=0.275, spins=(1, -1, 1, -1, 1))
    penta = airframe_from_layout(lay, name="penta", **airframes._vehicle_params(mass=1.5))
    mpc = NMPC(penta, reference=Hover(), motor_model=True)
    assert mpc.ocp.nx == 17 and mpc._backend.qp_path == "hpipm"
    r = mpc.step(0.0, np.array([0.1, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0.0]))
    assert r.status is MPCStatus.SUCCESS and r.raw_status.startswith("hpipm")


@pytest.mark.slow
@pytest.mark.parametrize("af", [airframes.default(), HEXA], ids=["flat", "tangential"])
def test_on_the_realistic_plant_the_nmpc_beats_both_baselines(af):
    """The README's and bench/README.md's claim in small: on the realistic plant in moderate Dryden turbulence
    (seeds 0-2, 6 s of the figure-eight) the NMPC's median RMSE is below 0.8x the better of SE(3) and the LQR,
    and its worst run below their best median (the 20-seed campaign: 0.48-0.70x)."""
    rmse = {}
    for controller in ("mpc", "se3", "lqr"):
        runs = [run_scenario(TrackingScenario(trajectory="figure8", duration=6.0, gust="dryden:moderate", seed=s,
                                              controller=controller, airframe=af, plant="realistic"))
                for s in range(3)]
        assert all(r.metrics.outcome == "completed" for r in runs), controller
        rmse[controller] = [r.metrics.position_rmse for r in runs]
    best = min(np.median(rmse["se3"]), np.median(rmse["lqr"]))
    assert np.median(rmse["mpc"]) < 0.8 * best, rmse
    assert max(rmse["mpc"]) < best, rmse
