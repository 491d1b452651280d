"""Rotor failures mid-flight and the NMPC's fallback chain.

* the cause of the real-time iterations' failures after losing motors 1 and 2 of the flat Hexa X: the two
  remaining CW rotors are both on the left, the two CCW ones on the right, so the roll and yaw torques are one
  input direction and the hover linearisation is not stabilisable; the DARE "solution" then held 1e11 on the
  yaw rate and ruined every QP. The terminal weight is now the DARE's only when it is stabilising;
* the two-motor mid-flight failure now completes with "fast" and "rti-dense";
* the fallback chain (re-seeded RTI -> time-limited IPOPT -> previous plan -> hover) on constructed failures,
  with honest statuses; nominal runs are untouched (bit-identical commands with and without the chain).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg

from controllers.mpc import NMPC, FallbackSource, MPCStatus
from controllers.mpc.config import MPCConfig
from controllers.mpc.nmpc import _Plan
from controllers.tracking.failover import FailoverController
from controllers.tracking.run import run_scenario
from controllers.tracking.scenario import TrackingScenario
from mrctrl import airframes
from mrctrl.errors import InputError
from mrctrl.plant import parse_fail_rotor
from mrctrl.references import FigureEight, Hover

AIRFRAMES = {
    "flat": airframes.default(),
    "tangential20": airframes.default(tilt_deg=20, scheme="tangential"),
    "radial20": airframes.default(tilt_deg=20),
}


# ---------------------------------------------------------------------------------------------- the cause
def test_motors_1_and_2_lost_couple_roll_and_yaw_on_the_flat_hexa_x():
    """Independent of the MPC: with motors 1 and 2 (PX4 Hexa X: right CW, left CCW) failed, the roll and yaw
    torque rows of the movement matrix are parallel over the working rotors (3, 6 CW on the left; 4, 5 CCW on
    the right), so roll and yaw cannot be commanded apart."""
    E = airframes.default().movement_matrix()[:, 2:]  # rotors 3..6
    tau_x, tau_z = E[3], E[5]
    assert np.linalg.norm(tau_x) > 0 and np.linalg.norm(tau_z) > 0
    cos = abs(tau_x @ tau_z) / (np.linalg.norm(tau_x) * np.linalg.norm(tau_z))
    assert cos == pytest.approx(1.0, abs=1e-12)
    # a single failure (motor 3) leaves them independent
    E3 = airframes.default().movement_matrix()[:, [0, 1, 3, 4, 5]]
    assert abs(E3[3] @ E3[5]) / (np.linalg.norm(E3[3]) * np.linalg.norm(E3[5])) < 0.9


def test_terminal_weight_is_the_dare_only_when_it_stabilises():
    damaged = NMPC(airframes.default().with_failed_rotors([0, 1]), solver="rti-dense", observer=None)
    ocp = damaged.ocp
    assert ocp.terminal_source == "scaled"
    np.testing.assert_array_equal(ocp.P, np.diag(ocp.Q) * ocp.config.weights.terminal_scale)
    assert "not stabilisable" in ocp.terminal_note and damaged.notes == (ocp.terminal_note,)
    # what the DARE does there: a huge weight whose closed loop keeps a unit-circle mode, or (scipy 1.17) it
    # refuses the pair as too ill-conditioned to reorder
    xh = ocp.hover_state()
    _, A, B = (np.array(v) for v in ocp.stage_linearization(xh, ocp.u_hover_n, np.zeros(3), np.zeros(6)))
    B[:, ~ocp.working_rotors] = 0.0
    try:
        P = scipy.linalg.solve_discrete_are(A, B, np.diag(ocp.Q), np.diag(ocp.R))
    except (np.linalg.LinAlgError, ValueError) as exc:
        assert "ill-conditioned" in str(exc) or "singular" in str(exc).lower(), exc
    else:
        assert np.max(P) > 1e8
    for name, af in [*AIRFRAMES.items(), ("flat-failed-3", airframes.default().with_failed_rotors([2]))]:
        ocp = NMPC(af, solver="rti-dense", observer=None).ocp
        assert ocp.terminal_source == "dare" and ocp.terminal_note == "", name
        _, A, B = (np.array(v) for v in ocp.stage_linearization(ocp.hover_state(), ocp.u_hover_n, np.zeros(3),
                                                               np.zeros(6)))
        B[:, ~ocp.working_rotors] = 0.0
        P = scipy.linalg.solve_discrete_are(A, B, np.diag(ocp.Q), np.diag(ocp.R))
        np.testing.assert_array_equal(ocp.P, 0.5 * (P + P.T), err_msg=name)  # the nominal weight is unchanged


def test_failover_controller_reports_the_controllers_notes():
    ref = Hover()
    healthy = NMPC(airframes.default(), reference=ref, solver="rti-dense", observer=None)
    damaged = NMPC(airframes.default().with_failed_rotors([0, 1]), reference=ref, solver="rti-dense", observer=None)
    fo = FailoverController(healthy, {(0, 1): damaged}, told=[(1.0, 0), (1.0, 1)],
                            notes=("a failure that was not acted on",))
    assert fo.notes == ("a failure that was not acted on", damaged.ocp.terminal_note)


# ---------------------------------------------------------------------------------------------- the scenario
@pytest.mark.parametrize("solver", ["fast", "rti-dense"])
def test_two_motor_mid_flight_failure_on_the_flat_hexa_x_completes(solver):
    """The brief's scenario, shortened: figure-8, motors 1 and 2 lost at once (told at once). Before the fix,
    "fast" failed every step after the failure (fallback 0.49, crashed) and "rti-dense" crashed 0.5 s after."""
    scenario = TrackingScenario(trajectory="figure8", controller="mpc", solver=solver, duration=2.5,
                                failures=(parse_fail_rotor("1@1"), parse_fail_rotor("2@1")))
    result = run_scenario(scenario)
    m = result.metrics
    assert m.outcome == "completed", m.outcome_reason
    assert m.max_position_error < 0.01  # [m]; the ideal plant's rotors stop at once, the MPC knows at once
    assert m.fallback_fraction == 0.0
    assert "not stabilisable" in m.outcome_reason  # the run says which terminal weight the damaged MPC uses


# ---------------------------------------------------------------------------------------------- the chain
def _tilted(roll_deg):
    x = np.zeros(12)
    x[3] = np.radians(roll_deg)
    return x


@pytest.mark.parametrize("solver", ["fast", "rti-dense"])
def test_infeasible_qp_walks_the_whole_chain_and_says_so(solver):
    """A tilt bound of 5 deg with the vehicle at 30 deg roll: no input brings the roll inside the bound at the
    first node, so every stage is infeasible; the command is the hover trim, then the previous plan."""
    m = NMPC(airframes.default(), reference=Hover(), solver=solver, control_period=0.5, max_tilt_deg=5,
             recovery=("reseed", "ipopt"), recovery_time=0.5, observer=None)
    r = m.solve(0.0, _tilted(30))
    assert r.status is MPCStatus.INFEASIBLE and r.fallback and r.failed
    assert r.fallback_source is FallbackSource.HOVER
    assert "reseed recovery failed" in r.message and "ipopt recovery failed" in r.message, r.message
    assert "applied the hover trim" in r.message
    np.testing.assert_allclose(r.omega_squared, m.hover_command)
    assert r.iterations >= 3  # the RTI's QP, the re-seeded one(s) and IPOPT's iterations are all counted
    json.dumps(r.to_dict(), allow_nan=False)
    assert m.solve(0.0, _tilted(3)).status is MPCStatus.SUCCESS
    r = m.solve(0.5, _tilted(30))
    assert r.status is MPCStatus.INFEASIBLE and r.fallback_source is FallbackSource.PREVIOUS_PLAN
    assert np.all(np.isfinite(r.omega_squared))


def _broken_plan(m):
    """A usable step, then a warm start made of NaN: the next RTI's QP is not finite."""
    x = _tilted(2)
    assert m.solve(0.0, x).status is MPCStatus.SUCCESS
    m._plan = _Plan(0.0, np.full_like(m._plan.X, np.nan), m._plan.U)
    return x


@pytest.mark.parametrize("solver", ["fast", "rti-dense"])
def test_reseeded_rti_recovers_a_broken_warm_start(solver):
    m = NMPC(airframes.default(), reference=FigureEight(), solver=solver, observer=None)
    x = _broken_plan(m)
    r = m.solve(0.02, x)
    assert r.status is MPCStatus.RECOVERED and r.degraded and r.fallback
    assert r.fallback_source is FallbackSource.RESEEDED
    assert "recovered by the RTI re-seeded at the targets" in r.message and "-> reseed:" in r.raw_status
    assert np.all(np.isfinite(r.omega_squared)) and np.isfinite(r.cost)
    assert np.all(np.isfinite(m._plan.X))  # the recovered plan is the next warm start
    assert m.solve(0.04, x).status is MPCStatus.SUCCESS
    json.dumps(r.to_dict(), allow_nan=False)
    # without the chain: the previous plan's input, as before
    m = NMPC(airframes.default(), reference=FigureEight(), solver=solver, observer=None, recovery=())
    x = _broken_plan(m)
    r = m.solve(0.02, x)
    assert r.status in (MPCStatus.NUMERICAL_ERROR, MPCStatus.SOLVER_FAILED)
    assert r.fallback_source is FallbackSource.PREVIOUS_PLAN


def test_time_limited_ipopt_stage_recovers_when_the_rti_cannot():
    m = NMPC(airframes.default(), reference=FigureEight(), solver="rti-dense", observer=None, control_period=0.5,
             recovery=("ipopt",), recovery_time=0.5)
    x = _broken_plan(m)
    r = m.solve(0.5, x)
    assert r.status is MPCStatus.RECOVERED and r.fallback_source is FallbackSource.ROBUST_SOLVE
    assert "recovered by ipopt" in r.message and "-> ipopt: Solve_Succeeded" in r.raw_status
    assert np.all(np.isfinite(r.omega_squared))


def test_recovery_settings_are_validated():
    assert MPCConfig(recovery=["ipopt", "reseed"]).recovery == ("reseed", "ipopt")  # they run in this order
    assert MPCConfig(recovery="ipopt").recovery == ("ipopt",)
    assert MPCConfig(recovery=()).recovery == ()
    for bad, match in [(dict(recovery=("restart",)), r"MPCConfig.recovery must hold distinct stages"),
                       (dict(recovery=("reseed", "reseed")), r"MPCConfig.recovery must hold distinct stages"),
                       (dict(recovery=3), r"MPCConfig.recovery must be a tuple"),
                       (dict(recovery_iterations=0), r"MPCConfig.recovery_iterations must be a positive integer"),
                       (dict(recovery_time=-1.0), r"MPCConfig.recovery_time \[s\] must be > 0")]:
        with pytest.raises(InputError, match=match):
            MPCConfig(**bad)


@pytest.mark.parametrize("solver", ["fast", "rti-dense"])
def test_nominal_iterate_is_untouched_by_the_chain(solver):
    """The chain runs only after a failed step: a nominal closed loop applies bit-identical commands with and
    without it."""
    from mrctrl.simulation import simulate

    ref = FigureEight()
    commands = []
    for recovery in (("reseed", "ipopt"), ()):
        m = NMPC(airframes.default(), reference=ref, solver=solver, control_period=0.02, recovery=recovery)
        log = []

        class Logged:
            period = 0.02

            def step(self, t, x, m=m, log=log):
                r = m.step(t, x)
                log.append((r.status, r.omega_squared.copy()))
                return r

        simulate(airframes.default(), 0.6, x0=ref.initial_state(), controller=Logged())
        commands.append(log)
    assert all(s is MPCStatus.SUCCESS for s, _ in commands[0])
    assert len(commands[0]) == len(commands[1]) == 30
    for (_, a), (_, b) in zip(*commands, strict=True):
        np.testing.assert_array_equal(a, b)
