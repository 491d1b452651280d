"""The NMPC: prediction model against the plant, solvers against each other, bounds, warm start, rate limit,
fallbacks under injected failures, the Controller protocol."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.mpc import NMPC, FallbackSource, MPCStatus, MPCWeights, available_solvers
from mrctrl import airframes
from mrctrl.conventions import euler_state_to_quaternion_state, quaternion_state_to_euler_state
from mrctrl.errors import InputError, SolverError
from mrctrl.protocols import Controller, ControlOutput
from mrctrl.references import Hover, Step
from mrctrl.simulation import simulate
from mrctrl.trim import hover_trim

AF = airframes.default()
LO, HI = AF.rotor_limits()
N, DT = 20, 0.05
X_OFF = np.array([0.2, -0.1, 0.1, 0.05, -0.03, 0.1, 0.3, 0.0, 0.0, 0.1, 0.0, 0.0])  # Euler 12-state
STEP = Step(target=(1.0, 0.5, 0.3), time=0.0)


@pytest.fixture(scope="module")
def fast_mpc():
    return NMPC(AF, reference=STEP)


@pytest.fixture(scope="module")
def ipopt_mpc():
    return NMPC(AF, reference=STEP, solver="ipopt")


# ------------------------------------------------------------------------------------------ prediction
def _replayed_plant(x0, U, method):
    class Replay:
        period = DT

        def step(self, t, x):
            return U[min(int(round(t / DT)), len(U) - 1)]

    res = simulate(AF, N * DT, x0=x0, dt=1e-3, controller=Replay(), method=method)
    idx = np.round(np.arange(N + 1) * DT / 1e-3).astype(int)
    return quaternion_state_to_euler_state(res.states[idx])


def test_prediction_equals_plant_when_discretisation_is_refined():
    x0 = np.array([0.1, -0.2, 0.3, 0.1, -0.05, 0.2, 0.5, -0.3, 0.1, 0.3, -0.2, 0.1])
    k, i = np.arange(N)[:, None], np.arange(AF.n_rotors)[None, :]
    U = hover_trim(AF).omega_squared * (1 + 0.05 * np.sin(0.7 * k + i))  # rotating, accelerating
    plant_rk4 = _replayed_plant(x0, U, "rk4")  # quaternion plant, 1 ms RK4
    plant_bdf = _replayed_plant(x0, U, "cvodes")  # independent adaptive integrator
    errors = []
    for substeps in (1, 2, 4, 16):
        X = NMPC(AF, substeps=substeps, compile=False).predict(x0, U)
        errors.append(np.abs(X - plant_rk4).max())
        assert np.abs(X - plant_bdf).max() < 2e-6
    # RK4 order 4: each halving of the step cuts the gap to the 1 ms plant by about 16
    assert errors[0] / errors[1] > 10 and errors[1] / errors[2] > 10
    assert errors[-1] < 1e-9 * np.abs(plant_rk4).max() + 1e-10


# ------------------------------------------------------------------------------------------ solvers
@pytest.mark.parametrize("solver", [s for s in ("fast", "sqp", "fatrop") if s in available_solvers()])
def test_converged_solvers_agree_with_ipopt(solver):
    # the weights of before the position weight became 400: at 400 this far-off step's optimum is flat along a
    # direction of the inputs (IPOPT at tol 1e-10 stops 1.1e-3 of u_max from the fast step's answer, at a cost
    # 1.5e-8 higher), so the inputs would test IPOPT's stopping point, not the solvers' agreement
    weights = MPCWeights(position=(60.0, 60.0, 80.0))
    x = euler_state_to_quaternion_state(X_OFF)
    ref_plan = NMPC(AF, reference=STEP, solver="ipopt", tolerance=1e-10, weights=weights).solve(0.0, x)
    # sqpmethod at 1e-8: at 1e-9 its last steps fall below its minimum step with the residual at 1-3e-9, so that a
    # rounding-level change of the terminal weight decided between "solved" and "search direction too small"
    kw = {"fast": dict(max_iterations=40, tolerance=1e-10), "sqp": dict(max_iterations=60, tolerance=1e-8),
          "fatrop": dict(tolerance=1e-9)}[solver]
    plan = NMPC(AF, reference=STEP, solver=solver, weights=weights, **kw).solve(0.0, x)
    assert ref_plan.status is MPCStatus.SUCCESS and plan.status is MPCStatus.SUCCESS
    assert plan.cost == pytest.approx(ref_plan.cost, rel=1e-7)
    np.testing.assert_allclose(plan.predicted_inputs / HI, ref_plan.predicted_inputs / HI, atol=1e-6)
    np.testing.assert_allclose(plan.predicted_states, ref_plan.predicted_states, atol=1e-6)


def test_real_time_iteration_is_one_qp_and_improves_on_the_warm_start(fast_mpc):
    fast_mpc.reset()
    x = euler_state_to_quaternion_state(X_OFF)
    r = fast_mpc.solve(0.0, x)
    assert r.status is MPCStatus.SUCCESS and r.iterations == 1 and r.solver == "fast"
    np.testing.assert_allclose(r.predicted_states[0], X_OFF, atol=1e-12)
    np.testing.assert_allclose(r.predicted_times, np.arange(N + 1) * DT)
    # judged on the nonlinear model, the one-QP plan beats the (hover) warm start it started from
    ocp = fast_mpc.ocp
    refs, _ = ocp.reference_trajectory(STEP, 0.0)
    u_ref = np.tile(ocp.u_hover_n, (N, 1))
    hover_plan = np.tile(hover_trim(AF).omega_squared, (N, 1))
    cost_rti = ocp.cost(fast_mpc.predict(x, r.predicted_inputs), r.predicted_inputs / HI, refs, u_ref)
    cost_warm = ocp.cost(fast_mpc.predict(x, hover_plan), hover_plan / HI, refs, u_ref)
    assert cost_rti < 0.5 * cost_warm


def test_plan_respects_rotor_bounds_and_saturates_on_a_big_step():
    mpc = NMPC(AF, reference=Step(target=(0.0, 0.0, 3.0), time=0.0))
    r = mpc.solve(0.0, np.zeros(12))
    u = r.predicted_inputs
    lo_idle = (0.1 * AF.omega_max) ** 2
    assert np.all(u >= lo_idle - 1e-6 * HI) and np.all(u <= HI + 1e-6 * HI)
    assert np.isclose(u.max(), HI.max(), rtol=1e-6)  # climbing 3 m: the upper bound is active
    assert np.all(r.omega_squared >= LO) and np.all(r.omega_squared <= HI)


@pytest.mark.parametrize("solver", ["fast", "ipopt"])
def test_rate_limit_bounds_consecutive_inputs(solver):
    rate = 2e5  # rad^2/s^3
    mpc = NMPC(AF, reference=Step(target=(0.0, 0.0, 2.0), time=0.0), solver=solver, rate_limit=rate,
               control_period=0.02)
    r1 = mpc.solve(0.0, np.zeros(12))
    r2 = mpc.solve(0.02, r1.predicted_states[0])
    for r in (r1, r2):
        assert r.status is MPCStatus.SUCCESS
        steps = np.abs(np.diff(r.predicted_inputs, axis=0))
        assert steps.max() <= rate * DT * (1 + 1e-5)
        assert steps.max() >= 0.5 * rate * DT  # the limit is what shapes this climb
    assert np.abs(r2.omega_squared - r1.omega_squared).max() <= rate * 0.02 * (1 + 1e-5) + 1e-6 * HI.max()
    unlimited = NMPC(AF, reference=Step(target=(0.0, 0.0, 2.0), time=0.0), solver=solver).solve(0.0, np.zeros(12))
    assert np.abs(np.diff(unlimited.predicted_inputs, axis=0)).max() > 1.5 * rate * DT


def test_warm_start_is_the_shifted_previous_plan(fast_mpc):
    fast_mpc.reset()
    r1 = fast_mpc.solve(0.0, X_OFF)
    # next step exactly on the plan: the new plan continues the old one
    X_guess, U_guess, shift = fast_mpc._warm_start(DT, r1.predicted_states[1], r1.predicted_inputs / HI)
    assert shift == 1
    np.testing.assert_allclose(U_guess[:-1], r1.predicted_inputs[1:] / HI)
    np.testing.assert_allclose(X_guess[1:-1], r1.predicted_states[2:])
    # fractional shift (control period 0.02 s): states interpolated between the nodes
    X_f, U_f, shift_f = fast_mpc._warm_start(0.02, r1.predicted_states[0], r1.predicted_inputs / HI)
    assert shift_f == 0
    np.testing.assert_allclose(X_f[1], 0.6 * r1.predicted_states[1] + 0.4 * r1.predicted_states[2])
    np.testing.assert_allclose(U_f[1], r1.predicted_inputs[1] / HI)


def test_disturbance_parameter_enters_the_prediction():
    hold = NMPC(AF, reference=Hover())
    push = np.array([2.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # 2 N along +X_E
    r0 = hold.solve(0.0, np.zeros(12))
    hold.reset()
    r1 = hold.solve(0.0, np.zeros(12), disturbance=push)
    np.testing.assert_array_equal(r1.disturbance, push)
    # to hold position against +X force the flat hexarotor pitches nose up (negative pitch)
    assert r1.predicted_states[5, 4] < -0.01 and abs(r0.predicted_states[5, 4]) < 1e-6
    # the steady target is the tilt that balances it: tan(theta) = -F / (m g), at the thrust sqrt(F^2 + W^2)
    assert r1.predicted_states[-1, 4] == pytest.approx(-np.arctan(2.0 / AF.weight), rel=0.05)
    states, inputs = hold.target_trajectory(0.0, push)
    np.testing.assert_allclose(states[:, 4], -np.arctan(2.0 / AF.weight), rtol=1e-9)
    thrust = AF.movement_matrix()[2] @ inputs[0]
    assert thrust == pytest.approx(np.hypot(2.0, AF.weight), rel=1e-9)
    states0, inputs0 = hold.target_trajectory(0.0, np.zeros(6))
    np.testing.assert_allclose(inputs0, np.tile(hover_trim(AF).omega_squared, (N, 1)), rtol=1e-9)
    np.testing.assert_allclose(states0, 0.0, atol=1e-15)


# ------------------------------------------------------------------------------------------ failures
@pytest.mark.parametrize("solver", ["fast", "ipopt"])
def test_nan_state_gives_hover_then_previous_plan_fallback(solver):
    mpc = NMPC(AF, reference=STEP, solver=solver)
    bad = np.full(13, np.nan)
    r = mpc.step(0.0, bad)
    assert r.status is MPCStatus.INVALID_STATE and r.fallback and r.fallback_source is FallbackSource.HOVER
    np.testing.assert_allclose(r.omega_squared, hover_trim(AF).omega_squared)
    good = mpc.step(0.0, euler_state_to_quaternion_state(X_OFF))
    assert good.ok and not good.fallback
    r = mpc.step(2 * DT, bad)
    assert r.status is MPCStatus.INVALID_STATE and r.fallback_source is FallbackSource.PREVIOUS_PLAN
    np.testing.assert_allclose(r.omega_squared, good.predicted_inputs[2])  # the plan's input for t = 2 dt
    assert np.all(np.isfinite(r.predicted_states)) and "applied the plan of t=0" in r.message


@pytest.mark.parametrize("solver", [s for s in ("ipopt", "sqp", "fatrop") if s in available_solvers()])
def test_iteration_limit_of_one_gives_max_iterations_and_fallback(solver):
    mpc = NMPC(AF, reference=STEP, solver=solver, max_iterations=1)
    r = mpc.solve(0.0, X_OFF)
    assert r.status is MPCStatus.MAX_ITERATIONS and r.fallback and r.fallback_source is FallbackSource.HOVER
    np.testing.assert_allclose(r.omega_squared, hover_trim(AF).omega_squared)
    assert np.isnan(r.cost) and r.raw_status in ("Maximum_Iterations_Exceeded", "1")


def test_wall_time_limit_gives_time_limit_and_fallback():
    r = NMPC(AF, reference=STEP, solver="ipopt", max_solve_time=1e-4).solve(0.0, X_OFF)
    assert r.status is MPCStatus.TIME_LIMIT and r.fallback and r.raw_status == "Maximum_WallTime_Exceeded"


@pytest.mark.parametrize("solver", ["fast", "ipopt"])
def test_impossible_reference_is_infeasible_with_a_tilt_bound(solver):
    # rolled 30 deg and spinning up at 3 rad/s: no input keeps |roll| <= 10 deg after 0.05 s
    x = np.zeros(12)
    x[3], x[9] = np.radians(30.0), 3.0
    mpc = NMPC(AF, reference=STEP, solver=solver, max_tilt_deg=10.0)
    r = mpc.solve(0.0, x)
    assert r.status is MPCStatus.INFEASIBLE and r.fallback
    assert np.all(np.isfinite(r.omega_squared)) and np.all((r.omega_squared >= LO) & (r.omega_squared <= HI))


class _BrokenReference:
    def __init__(self, mode):
        self.mode = mode

    def sample(self, t):
        s = Hover().sample(t)
        if self.mode == "raise":
            raise RuntimeError("reference server down")
        pos = np.array(s.position)
        pos[-1, 0] = np.nan
        return type("S", (), dict(position=pos, velocity=s.velocity, acceleration=s.acceleration, euler=s.euler,
                                  euler_rate=s.euler_rate))()


@pytest.mark.parametrize("mode", ["nan", "raise"])
def test_non_finite_or_failing_reference_gives_invalid_reference(mode):
    mpc = NMPC(AF, reference=_BrokenReference(mode))
    r = mpc.solve(0.0, np.zeros(12))
    assert r.status is MPCStatus.INVALID_REFERENCE and r.fallback
    assert ("reference server down" in r.message) == (mode == "raise")


_ENTRY = {"fast": "step", "rti-dense": "solve", "ipopt": "solve"}  # the backend method NMPC calls


@pytest.mark.parametrize("solver", ["fast", "rti-dense"])
def test_solver_exception_is_caught_and_reported(monkeypatch, solver):
    mpc = NMPC(AF, reference=STEP, solver=solver)

    def explode(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(mpc._backend, _ENTRY[solver], explode)
    r = mpc.solve(0.0, X_OFF)
    assert r.status is MPCStatus.SOLVER_FAILED and r.fallback and "boom" in r.message


@pytest.mark.parametrize("solver", ["fast", "rti-dense"])
def test_non_finite_solution_reported_as_success_never_reaches_the_rotors(monkeypatch, solver):
    mpc = NMPC(AF, reference=STEP, solver=solver)
    good = mpc.solve(0.0, X_OFF)
    real = getattr(mpc._backend, _ENTRY[solver])

    def poisoned(*args, **kwargs):
        sol = real(*args, **kwargs)
        U = np.array(sol.U, dtype=float)
        U[0, 0] = np.nan
        return dataclasses.replace(sol, U=U)

    monkeypatch.setattr(mpc._backend, _ENTRY[solver], poisoned)
    r = mpc.solve(0.05, X_OFF)
    assert good.status.usable
    assert r.status is MPCStatus.SOLVER_FAILED and r.fallback and "non-finite" in r.message
    assert np.all(np.isfinite(r.omega_squared))


def test_raise_on_failure_raises_solver_error():
    mpc = NMPC(AF, reference=STEP, raise_on_failure=True)
    with pytest.raises(SolverError, match="invalid_state"):
        mpc.solve(0.0, np.full(12, np.nan))


def test_bad_arguments_raise_input_errors():
    with pytest.raises(InputError, match="state must have 13 .* or 12 .* got shape \\(5,\\)"):
        NMPC(AF).solve(0.0, np.zeros(5))
    with pytest.raises(InputError, match="reference must have a sample"):
        NMPC(AF, reference=42)
    with pytest.raises(InputError, match="pass either config= or individual settings"):
        from controllers.mpc import MPCConfig

        NMPC(AF, horizon=10, config=MPCConfig())
    with pytest.raises(InputError, match="unknown or unavailable MPC solver|solver must be one of"):
        NMPC(AF, solver="gurobi")
    with pytest.raises(InputError, match="wind must be 3 finite numbers"):
        NMPC(AF, wind=(1.0, 2.0))


def test_controller_protocol_and_period():
    mpc = NMPC(AF, control_period=0.02)
    assert isinstance(mpc, Controller) and mpc.period == 0.02
    assert NMPC(AF).period == DT
    out = mpc.step(0.0, euler_state_to_quaternion_state(np.zeros(12)))
    assert isinstance(out, ControlOutput) and out.solve_time > 0 and out.fallback is False


@settings(max_examples=15)
@given(st.lists(st.floats(-0.3, 0.3), min_size=12, max_size=12))
def test_command_is_always_finite_and_within_limits(perturbation):
    x = np.array(perturbation) * np.array([3, 3, 3, 1, 1, 3, 3, 3, 3, 5, 5, 5])
    mpc = _hypothesis_mpc()
    mpc.reset()
    r = mpc.solve(0.0, x)
    assert np.all(np.isfinite(r.omega_squared)) and np.all((r.omega_squared >= LO) & (r.omega_squared <= HI))
    assert r.status.usable != r.fallback


@functools.cache
def _hypothesis_mpc() -> NMPC:
    return NMPC(AF, reference=Hover(position=(0.0, 0.0, 1.0)), weights=MPCWeights())
