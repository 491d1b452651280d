"""The NMPC switches to a rotor loss by parameters (issue 20): one compiled step serves the vehicle and every set
of its failed rotors (:class:`controllers.mpc.step.StepConfiguration`, :meth:`NMPC.for_failed_rotors`).

* the parametric targets equal the numeric targets of the damaged vehicle (level and tilted trims, full pose and
  thrust vectoring), read from another generator's parameter vector;
* the controller of a damaged vehicle made by ``for_failed_rotors`` generates and compiles nothing, shares the
  healthy one's compiled Function, and answers bit for bit as an NMPC built for the damaged airframe directly;
  that one is held to the dense RTI (a second solver of the same QP) in ``test_mpc_step.py``;
* a step that cannot serve another vehicle refuses, naming why;
* a failover with the detector builds one compiled step for the healthy vehicle and every single loss.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import controllers.mpc.step as step_module
from controllers.mpc import NMPC, MPCStatus
from controllers.targets import TargetGenerator
from controllers.tracking.paper import stored_design
from controllers.tracking.scenario import TrackingScenario
from mrctrl import airframes
from mrctrl.plant import parse_fail_rotor
from mrctrl.references import FigureEight, Hover, reference_states

FLAT = airframes.default()
TANGENTIAL = airframes.default(tilt_deg=20, scheme="tangential")


def _generator(af, **kw):
    return TargetGenerator(af, 0.05, u_scale=af.omega_max**2, **kw)


@pytest.mark.parametrize("base, failed, kw", [
    (FLAT, [], {}), (FLAT, [0], {}), (TANGENTIAL, [], {"lateral_limit": 3.0}), (TANGENTIAL, [2], {}),
    (TANGENTIAL, [], {}), ("design", [], {}), ("design", [1], {}), ("design", [3], {})],
    ids=["flat", "flat-1", "tangential-relief", "tangential-3", "tangential", "design", "design-2", "design-4"])
def test_parametric_targets_equal_the_numeric_targets_of_the_damaged_vehicle(base, failed, kw):
    af = stored_design() if base == "design" else base
    healthy = _generator(af, **kw)
    damaged = _generator(af.with_failed_rotors(failed), **kw) if failed else healthy
    assert healthy.serves(damaged) == ""
    if failed and base == "design":
        assert damaged.trim_rotation is not None  # a tilted trim after the loss: the composed form is exercised
    refs, acc = reference_states(FigureEight(period=5.0), np.linspace(1.0, 2.0, 21))
    d = np.array([1.5, -2.0, 0.5, 0.01, 0.02, -0.03])
    R, A, D = ca.MX.sym("r", 21, 12), ca.MX.sym("a", 21, 3), ca.MX.sym("d", 6)
    p = ca.MX.sym("p", healthy.parameter_size)
    f = ca.Function("targets", [R, A, D, p], list(healthy(R, A, D, p)))
    s_par, u_par = (np.array(v) for v in f(refs, acc, d, damaged.parameter_vector()))
    s_num, u_num = damaged(refs, acc, d)
    np.testing.assert_allclose(s_par, s_num, rtol=0, atol=1e-12)
    np.testing.assert_allclose(u_par, u_num, rtol=0, atol=1e-12)
    assert damaged.parameter_vector().size == healthy.parameter_size


def test_a_thrust_vectoring_form_refuses_a_full_pose_vehicle():
    assert "full-pose" in _generator(FLAT).serves(_generator(TANGENTIAL))
    assert "rotors" in _generator(FLAT).serves(_generator(airframes.octo_x()))


def _closed_loop(a, b, af, steps=40):
    """Step ``a`` and ``b`` in lockstep on the ideal model of ``af`` (hover off the reference): the commands."""
    x = np.zeros(13)
    x[3] = 1.0
    x[0:3] = [0.2, -0.1, 0.4]
    step = a.ocp.model.rk4_step(a.period)
    out = []
    for k in range(steps):
        ra, rb = a.step(k * a.period, x), b.step(k * b.period, x)
        out.append((ra, rb))
        x = np.array(step(x, ra.omega_squared, np.zeros(3), np.zeros(6))).ravel()
    return out


@pytest.mark.parametrize("af, failed", [(FLAT, [0]), (stored_design(), [1]), (stored_design(), [4])],
                         ids=["flat-1", "design-2", "design-5"])
def test_for_failed_rotors_shares_the_compiled_step_and_answers_as_a_damaged_nmpc(af, failed, monkeypatch):
    ref = Hover(position=(0.0, 0.0, 0.3))
    healthy = NMPC(af, reference=ref, control_period=0.02)
    direct = NMPC(af.with_failed_rotors(failed), reference=ref, control_period=0.02)

    def no_build(*args, **kwargs):
        raise AssertionError("for_failed_rotors must not generate or compile a step")

    monkeypatch.setattr(step_module, "compile_function", no_build)
    monkeypatch.setattr(step_module.StructuredRTI, "build_function", no_build)
    shared = healthy.for_failed_rotors(failed)
    monkeypatch.undo()
    assert shared._backend.function is healthy._backend.function
    assert shared.airframe.failed_rotors == tuple(failed)
    conf_h, conf_s = healthy._backend.configuration, shared._backend.configuration
    assert conf_h.alive.all() and conf_s.alive.tolist() == [0.0 if i in failed else 1.0 for i in range(6)]
    assert not np.array_equal(conf_h.terminal, conf_s.terminal)  # the DARE of the damaged vehicle
    for ra, rb in _closed_loop(shared, direct, af):
        assert ra.status is MPCStatus.SUCCESS and rb.status is MPCStatus.SUCCESS
        np.testing.assert_array_equal(ra.omega_squared, rb.omega_squared)
        assert np.all(ra.omega_squared[failed] == 0.0)
    # the healthy controller is untouched by its damaged sibling's configuration
    again = NMPC(af, reference=ref, control_period=0.02)
    for ra, rb in _closed_loop(healthy, again, af, steps=5):
        np.testing.assert_array_equal(ra.omega_squared, rb.omega_squared)


def test_a_step_refuses_to_serve_another_vehicle():
    healthy = NMPC(FLAT, compile=False)
    with pytest.raises(ValueError, match="cannot serve .*another airframe"):
        NMPC(airframes.default(mass=3.0), compile=False, shared_step=healthy)
    with pytest.raises(ValueError, match="another MPC configuration"):
        NMPC(FLAT.with_failed_rotors([0]), compile=False, horizon=10, shared_step=healthy)


def test_a_detecting_failover_runs_one_compiled_step_for_every_single_loss():
    scenario = TrackingScenario(airframe=stored_design(), controller="mpc", trajectory="hover", duration=1.0,
                                failures=(parse_fail_rotor("2@0.5"),), failure_detection="detect")
    failover = scenario.build_controller(scenario.reference())
    functions = {id(c._backend.function) for c in failover.schedule.values() if c is not None}
    assert (1,) in failover.schedule and len(failover.schedule) == 5  # the design survives 5 of the 6 losses
    assert functions == {id(failover.healthy._backend.function)}
