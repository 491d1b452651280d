"""The compiled closed loop (mrctrl.closed_loop, controllers.compiled_loop): the LQR and the SE(3) controller
with their observer and QP allocator as one CasADi Function, run by simulate in blocks of control periods,
against the Python loop (one controller.step per control period) on the flat default, the tangential 20-degree
and the paper's radial 20-degree airframes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controllers import LQRController
from controllers.allocation import PseudoInverseAllocator, QPAllocator
from controllers.common import ControlStatus, LoopSafeAllocator
from controllers.compiled_loop import CODE, STATUS_ORDER
from controllers.geometric import GeometricController
from controllers.tracking import TrackingScenario, run_scenario
from mrctrl import airframes
from mrctrl.closed_loop import CompiledLaw, NotCompilable
from mrctrl.codegen import compile_function
from mrctrl.errors import InputError
from mrctrl.plant import (
    Dispersion,
    MotorDynamics,
    PlantModel,
    RotorAerodynamics,
    RotorFailureEvent,
    SensorModel,
    get_plant,
)
from mrctrl.protocols import CompiledController
from mrctrl.references import FigureEight, Hover
from mrctrl.simulation import ExitStatus, simulate
from mrctrl.wind import parse_wind_spec

AIRFRAMES = {
    "flat": airframes.default(),
    "tangential": airframes.default(tilt_deg=20, scheme="tangential"),
    "radial": airframes.default(tilt_deg=20),
}
CONTROLLERS = {"lqr": LQRController, "se3": GeometricController}
REF = FigureEight()


def _gust(t: float) -> np.ndarray:
    """An external disturbance: a force step in E at 3 s and a torque pulse in B."""
    return np.array([1.5 if t >= 3.0 else 0.0, -0.8 if t >= 3.0 else 0.0, 0.0,
                     0.05 if 5.0 <= t < 6.0 else 0.0, 0.0, 0.0])


def _pair(af, cls, duration, **kwargs):
    """(python result, compiled result, python controller, compiled controller) of the same run."""
    out = {}
    for loop in ("python", "compiled"):
        ctrl = cls(af, REF)
        out[loop] = (simulate(af, duration, x0=REF.initial_state(), controller=ctrl, loop=loop, **kwargs), ctrl)
    return out["python"][0], out["compiled"][0], out["python"][1], out["compiled"][1]


def _agree(a, b, tol=1e-9):
    """The compiled run b gives the Python run a: outcome, grid, states, commands, the log (but the times)."""
    assert a.loop == "python" and b.loop == "compiled" and b.loop_note == ""
    assert a.status is b.status and a.message == b.message
    assert a.t.shape == b.t.shape and np.array_equal(a.t, b.t)
    # relative to each state's range over the run
    scale = np.maximum(np.abs(a.states).max(axis=0), 1e-3)
    assert np.max(np.abs(a.states - b.states) / scale) < tol
    assert np.max(np.abs(a.omega_squared - b.omega_squared)) < tol * a.airframe.omega_max**2
    assert np.all(np.isfinite(b.omega_squared))
    assert len(a.controller_log) == len(b.controller_log)
    for ea, eb in zip(a.controller_log, b.controller_log, strict=True):
        times = ("solve_time", "wall_time")
        assert {k: v for k, v in ea.items() if k not in times} == {k: v for k, v in eb.items() if k not in times}
        assert eb["solve_time"] >= 0 and eb["wall_time"] >= 0


@pytest.mark.parametrize("kind", list(CONTROLLERS))
@pytest.mark.parametrize("name", list(AIRFRAMES))
def test_compiled_loop_equals_the_python_loop_over_a_10s_figure_eight(kind, name):
    """Dryden wind, an external disturbance, the observer on; full pose on the tangential tilt, thrust
    vectoring on the flat and the radial airframes (the capability verdict)."""
    af = AIRFRAMES[name]
    wind = parse_wind_spec("dryden:moderate", 1)
    a, b, ca_, cb = _pair(af, CONTROLLERS[kind], 10.0, wind=wind, disturbance=_gust, ground=-1.0)
    full_pose = ca_.full_pose if kind == "lqr" else ca_.mode == "full_pose"
    assert full_pose is (name == "tangential")
    assert a.status is ExitStatus.COMPLETED
    _agree(a, b)
    # the controller continues from where the compiled run left it: the same observer state and command
    np.testing.assert_allclose(cb.observer.estimate, ca_.observer.estimate, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(cb._last_command, ca_._last_command, rtol=1e-9, atol=1e-6)
    assert cb.observer._t_prev == ca_.observer._t_prev
    # the observer saw the disturbance: it is not a trivial zero in both
    assert np.linalg.norm(cb.observer.estimate[:3]) > 0.5


@pytest.mark.parametrize(("kind", "name"), [("lqr", "tangential"), ("se3", "radial")])
def test_compiled_loop_without_observer(kind, name):
    af = AIRFRAMES[name]
    out = {}
    for loop in ("python", "compiled"):
        ctrl = CONTROLLERS[kind](af, REF, observer=None)
        out[loop] = simulate(af, 2.0, x0=REF.initial_state(), controller=ctrl, loop=loop,
                             wind=parse_wind_spec("dryden:light", 3), disturbance=[0.5, 0, 0, 0, 0, 0.01])
    _agree(out["python"], out["compiled"])


def test_compiled_loop_on_a_plant_with_motor_lag_rotor_drag_and_dispersion():
    """The parametric plant (ideal sensors): the rotor speeds start at sqrt of the first command, as in the
    Python loop."""
    af = AIRFRAMES["radial"]
    plant = PlantModel(name="lag", motors=MotorDynamics(0.03, 0.06), aerodynamics=RotorAerodynamics(2.5e-4, 4.5e-4),
                       dispersion=Dispersion(mass=0.02, inertia=0.1, thrust=0.05))
    out = {}
    for loop in ("python", "compiled"):
        out[loop] = simulate(af, 2.0, x0=REF.initial_state(), controller=LQRController(af, REF), loop=loop,
                             plant=plant, seed=4, wind=parse_wind_spec("steady:3,1,0", 0))
    a, b = out["python"], out["compiled"]
    _agree(a, b)
    np.testing.assert_allclose(b.rotor_speed, a.rotor_speed, rtol=1e-9)
    assert a.rotor_speed[0, 0] == pytest.approx(np.sqrt(a.omega_squared[0, 0]))


@pytest.mark.parametrize("delay", [0.005, 0.013])
def test_compiled_loop_with_a_fixed_computation_delay(delay):
    """A delay line inside the block: a command reaches the motors ``delay`` after its control instant (within
    the period, or in the next one), the previous one held until then."""
    af = AIRFRAMES["tangential"]
    out = {}
    for loop in ("python", "compiled"):
        out[loop] = simulate(af, 2.0, x0=REF.initial_state(), controller=GeometricController(af, REF), loop=loop,
                             delay=delay, wind=parse_wind_spec("dryden:light", 2))
    a, b = out["python"], out["compiled"]
    _agree(a, b)
    assert b.controller_log[3]["applied_at"] == pytest.approx(0.03 + delay)
    # the command of t = 0.03 s is on the motors from 0.03 s + delay on, the one before it until then
    k = round((0.03 + delay) / 1e-3)
    assert not np.array_equal(b.omega_squared[k - 1], b.omega_squared[k])


@pytest.mark.parametrize(("disturbance", "status"), [([0, 0, -60.0, 0, 0, 0], ExitStatus.CRASHED),
                                                     ([0, 0, 0, 1e6, 0, 0], ExitStatus.DIVERGED),
                                                     ([0, 0, 0, 1e306, 1e306, 0], ExitStatus.NON_FINITE)])
def test_a_run_that_ends_inside_a_block_ends_as_in_the_python_loop(disturbance, status):
    """The block's samples are checked and the run cut at the first bad one: the same status, message, last
    sample, commands and controller log as the Python loop (the disturbance starts mid-period at 1.5055 s)."""
    af = AIRFRAMES["flat"]
    out = {}
    for loop in ("python", "compiled"):
        out[loop] = simulate(af, 3.0, x0=REF.initial_state(), controller=LQRController(af, REF), loop=loop,
                             disturbance=lambda t: np.array(disturbance) * (t >= 1.5055), ground=-1.0)
    a, b = out["python"], out["compiled"]
    assert a.status is status, a.message
    assert 1.5 < b.t[-1] < 3.0 and b.t[-1] % 1.0 > 0.0  # inside a compiled block (blocks are 1 s)
    _agree(a, b, tol=1e-7)  # rounding differences grow while the vehicle is lost (saturated, unstable)


class _HoverThenNaN:
    """A third-party controller with a compiled law (no state, no reference rows): the hover trim, then NaN
    from 0.5 s on."""

    period = 0.01

    def __init__(self, af):
        from mrctrl.trim import hover_trim

        self.hover = hover_trim(af).omega_squared

    def step(self, t, state):
        return self.hover.copy() if t < 0.5 - 1e-9 else np.full(self.hover.size, np.nan)

    def compiled_law(self):
        import casadi as ca

        t, y, c, r = ca.SX.sym("t"), ca.SX.sym("y", 13), ca.SX.sym("c", 0), ca.SX.sym("r", 0)
        u = ca.if_else(t < 0.5 - 1e-9, ca.DM(self.hover), ca.DM.nan(self.hover.size))
        f = ca.Function("hover_then_nan", [t, y, c, r], [u, c, ca.SX.zeros(1)])
        return CompiledLaw(f, np.zeros(0), lambda times: np.zeros((times.size, 0)), (("ok", False),),
                           name="hover_then_nan")


def test_a_non_finite_command_of_a_compiled_law_ends_the_run_as_in_the_python_loop():
    """Checked before it reaches a rotor: controller_error at the same step, nothing non-finite applied."""
    af = AIRFRAMES["radial"]
    a = simulate(af, 1.0, controller=_HoverThenNaN(af), loop="python")
    b = simulate(af, 1.0, controller=_HoverThenNaN(af), loop="compiled")
    assert a.status is b.status is ExitStatus.CONTROLLER_ERROR and a.message == b.message
    assert "non-finite command" in b.message and np.array_equal(a.t, b.t) and b.t[-1] == pytest.approx(0.5)
    np.testing.assert_array_equal(a.states, b.states)
    assert np.all(np.isfinite(b.omega_squared)) and np.array_equal(a.omega_squared, b.omega_squared)
    assert len(b.controller_log) == 51 and "applied_at" not in b.controller_log[-1]


def test_where_the_compiled_loop_does_not_apply_the_python_loop_runs_and_says_why():
    af = AIRFRAMES["tangential"]
    hover = Hover()
    x0 = hover.initial_state()
    cases = {
        "sensors": dict(plant=PlantModel(name="slow", sensors=SensorModel(position=0.01, rate=50.0))),
        "measured": dict(delay="measured"),
        "rotor failures": dict(failures=[RotorFailureEvent(2, 0.02)]),
        "'cvodes'": dict(method="cvodes"),
    }
    for word, kwargs in cases.items():
        res = simulate(af, 0.03, x0=x0, controller=LQRController(af, hover), **kwargs)
        assert res.loop == "python" and word in res.loop_note, (word, res.loop_note)
        with pytest.raises(InputError, match="loop='compiled' is not possible"):
            simulate(af, 0.03, x0=x0, controller=LQRController(af, hover), loop="compiled", **kwargs)
    # a controller with another allocator, or none of a compiled form at all
    ctrl = LQRController(af, hover, allocator=PseudoInverseAllocator(af))
    with pytest.raises(NotCompilable, match="allocator"):
        ctrl.compiled_law()
    res = simulate(af, 0.03, x0=x0, controller=ctrl)
    assert res.loop == "python" and "allocator" in res.loop_note

    class Plain:
        period = 0.01

        def step(self, t, state):
            return np.full(af.n_rotors, 3e5)

    res = simulate(af, 0.03, x0=x0, controller=Plain())
    assert res.loop == "python" and "offers no compiled law" in res.loop_note

    class Broken(LQRController):
        def compiled_law(self):
            raise RuntimeError("boom")

    class Wrong(LQRController):  # a law for 4 rotors: the block cannot be built for this plant
        def compiled_law(self):
            return LQRController(airframes.quad_x(), hover).compiled_law()

    class Louder(GeometricController):  # its own step: the compiled law would bypass it
        def step(self, t, state):
            return super().step(t, state)

    patched = LQRController(af, hover)
    patched.step = lambda t, state: np.full(af.n_rotors, 3e5)
    for ctrl in (Louder(af, hover), patched):
        res = simulate(af, 0.03, x0=x0, controller=ctrl)
        assert res.loop == "python" and "step is not" in res.loop_note, res.loop_note
    for cls, word in ((Broken, "boom"), (Wrong, "could not be built")):
        res = simulate(af, 0.03, x0=x0, controller=cls(af, hover))
        assert res.loop == "python" and word in res.loop_note and res.completed, res.loop_note
    assert res.to_dict()["loop"] == "python"
    assert simulate(af, 0.03, x0=x0, controller=LQRController(af, hover)).loop == "compiled"
    assert isinstance(LQRController(af, hover), CompiledController)
    assert not isinstance(Plain(), CompiledController)
    with pytest.raises(InputError, match="loop must be"):
        simulate(af, 0.03, x0=x0, controller=Plain(), loop="fast")


@pytest.mark.parametrize("kind", list(CONTROLLERS))
def test_the_compiled_law_never_commands_nan_and_keeps_the_safe_command_semantics(kind):
    """Called directly: a non-finite measurement gives the hover trim (invalid_state); a measurement whose
    wrench overflows gives the allocator's safe command (allocation_failed, the Python allocator's
    invalid_input); an allocation that fails its certificate gives the safe command (allocation_failed: the
    Python allocator would recover with BVLS, status allocation_fallback)."""
    af = AIRFRAMES["radial"]
    ctrl = CONTROLLERS[kind](af, REF)
    law = ctrl.compiled_law()
    assert isinstance(law, CompiledLaw)
    assert [s for s, _ in law.statuses] == [s.value for s in STATUS_ORDER]
    r = law.reference_rows(np.array([1.0]))[0]
    c = law.initial_state
    y = REF.initial_state()
    safe = ctrl.allocator.qp.safe_command(None)

    def call(state, law=law):  # the law as the loop runs it: compiled with its patches (the native solver)
        f = compile_function(law.function, law.flags, law.patch)
        u, c_next, diag = (np.array(v).ravel() for v in f(1.0, state, c, r))
        assert np.all(np.isfinite(u)) and np.all(np.isfinite(c_next)) and np.all(np.isfinite(diag))
        return u, STATUS_ORDER[int(diag[0])]

    u, status = call(y)
    assert status in (ControlStatus.OK, ControlStatus.SATURATED)
    np.testing.assert_allclose(u, ctrl.step(1.0, y).omega_squared, rtol=1e-12, atol=1e-12 * af.omega_max**2)
    for bad in (np.nan, np.inf):
        state = y.copy()
        state[7] = bad
        u, status = call(state)
        assert status is ControlStatus.INVALID_STATE and np.array_equal(u, ctrl.hover_command)
    huge = y.copy()
    huge[0:3] = 1e308
    u, status = call(huge)
    assert status is ControlStatus.ALLOCATION_FAILED and np.array_equal(u, safe)
    with np.errstate(all="ignore"):
        assert ctrl.step(1.0, huge).status is ControlStatus.ALLOCATION_FAILED
    if kind == "se3":
        zero_q = y.copy()
        zero_q[3:7] = 0.0
        assert call(zero_q)[1] is ControlStatus.INVALID_STATE
    # every answer fails the certificate: the DAQP QP (regularised: no native solver, whose answers can be exact)
    strict = CONTROLLERS[kind](af, REF)
    strict.allocator = LoopSafeAllocator(af)
    strict.allocator.qp = QPAllocator(af, kkt_tolerance=1e-300, regularization=1e-9)
    assert not strict.allocator.qp.solver.native
    u, status = call(y, strict.compiled_law())
    assert status is ControlStatus.ALLOCATION_FAILED and np.array_equal(u, safe)
    assert strict.step(1.0, y).status.fallback  # Python: BVLS recovery (which fails this tolerance too)
    assert CODE[ControlStatus.ALLOCATION_FAILED] == STATUS_ORDER.index(ControlStatus.ALLOCATION_FAILED)


def test_a_qp_solver_failure_inside_a_block_gives_the_safe_command_and_the_block_goes_on():
    """DAQP stopped after 2 iterations fails on most steps: the generated code must not abort the compiled
    call (patch_daqp_codegen); the certificate rejects the answer and the step applies the safe command
    (allocation_failed), where the Python allocator recovers with BVLS (allocation_fallback), from the same
    first step on. (Regularised, so that DAQP answers every step: the native solver does not apply.)"""
    af = AIRFRAMES["tangential"]
    ref = FigureEight(size_x=6, size_y=4, period=4)
    logs = {}
    for loop in ("python", "compiled"):
        ctrl = LQRController(af, ref)
        ctrl.allocator = LoopSafeAllocator(af)
        ctrl.allocator.qp = QPAllocator(af, regularization=1e-9, backend_options={"iter_limit": 2})
        res = simulate(af, 1.5, x0=ref.initial_state(), controller=ctrl, loop=loop)
        assert res.completed and res.loop == loop and np.all(np.isfinite(res.omega_squared))
        logs[loop] = [e["status"] for e in res.controller_log]
    first = logs["python"].index("allocation_fallback")
    assert logs["compiled"].index("allocation_failed") == first and logs["compiled"][:first] == logs["python"][:first]
    assert "allocation_fallback" not in logs["compiled"]

    # without the patch the generated call returns an error code: its outputs are not used, the run ends there
    class Unpatched(LQRController):
        def compiled_law(self):
            law = super().compiled_law()
            return dataclasses.replace(law, patch=None, key=law.key + "-unpatched")

    ctrl = Unpatched(af, ref)
    ctrl.allocator = LoopSafeAllocator(af)
    ctrl.allocator.qp = QPAllocator(af, backend_options={"iter_limit": 2})
    res = simulate(af, 1.5, x0=ref.initial_state(), controller=ctrl, loop="compiled")
    if res.message.startswith("the compiled closed loop failed"):  # (with a C compiler; the VM does not fail)
        assert res.status is ExitStatus.CONTROLLER_ERROR and res.t[-1] == 0.0 and not res.controller_log


def test_tracking_metrics_and_outcome_are_those_of_the_python_loop():
    scenario = TrackingScenario(trajectory="figure8", controller="lqr", duration=4, gust="dryden:moderate", seed=1)
    a, b = run_scenario(scenario, loop="python"), run_scenario(scenario, loop="compiled")
    assert b.simulation.loop == "compiled" and run_scenario(scenario).simulation.loop == "compiled"
    ma, mb = a.metrics, b.metrics
    for name in ("position_rmse", "max_position_error", "attitude_rmse", "max_attitude_error", "saturation_time"):
        assert getattr(mb, name) == pytest.approx(getattr(ma, name), rel=1e-9, abs=1e-12), name
    for name in ("fallbacks", "fallback_fraction", "control_steps", "completed", "exit_status", "outcome",
                 "outcome_reason"):
        assert getattr(mb, name) == getattr(ma, name), name
    # solve times: block means (the Python loop's are per step and may miss deadlines on a loaded machine)
    assert mb.deadline_misses == 0 and 0 < mb.solve_time_max < scenario.lqr_period


def test_metrics_json_says_which_loop_ran(tmp_path):
    from controllers.tracking import TrackingScenario, run_scenario, write_outputs
    from mrctrl.output import read_document

    for plant, delay, loop in (("ideal", "none", "compiled"), ("realistic", "none", "compiled"),
                               ("realistic", "measured", "python")):
        res = run_scenario(TrackingScenario(trajectory="hover", controller="lqr", duration=0.5, plant=plant,
                                            delay=delay))
        paths = write_outputs(res, tmp_path / f"{plant}-{delay}", plots=False)
        doc = read_document(paths["metrics"], "mrctrl-tracking-metrics", 1)
        assert doc["loop"] == loop and (doc["loop_note"] == "") == (loop == "compiled"), doc["loop_note"]


# ---------------------------------------------------------------------------------------------------- sensors
def _sensor_plant(**sensor_changes):
    base = get_plant("realistic")
    return dataclasses.replace(base, sensors=dataclasses.replace(base.sensors, **sensor_changes))


@pytest.mark.parametrize(("kind", "name", "period", "changes"), [
    ("lqr", "tangential", 0.01, {}),  # the realistic preset: 100 Hz sensors, 10 ms latency = one period
    ("se3", "flat", 0.01, {}),
    ("lqr", "tangential", 0.02, {}),  # a 50 Hz law: the sample lies inside the previous period
    ("se3", "tangential", 0.01, {"rate": None, "latency": 0.0035}),  # 3.5 ms: 4 plant steps
    ("lqr", "flat", 0.01, {"rate": None, "latency": 0.0}),  # noise and bias only
])
def test_sensors_noise_bias_and_latency_run_compiled_as_in_python(kind, name, period, changes):
    """Sensors with noise, bias, sampling and a latency of at most one control period: the compiled block draws
    nothing itself; the noise of every control instant comes from the run's sensor stream, drawn as the Python
    loop draws it (Sensors.noise_rows), and the sensors' sample of `latency` steps ago is carried in the block.
    The realistic preset's LQR and SE(3) runs compile, and agree with the Python loop."""
    af = AIRFRAMES[name]
    plant = _sensor_plant(**changes)
    out = {}
    for loop in ("python", "compiled"):
        ctrl = CONTROLLERS[kind](af, REF, period=period)
        out[loop] = simulate(af, 3.0, x0=REF.initial_state(), controller=ctrl, loop=loop, plant=plant, seed=7,
                             wind=parse_wind_spec("dryden:moderate", 7))
    _agree(out["python"], out["compiled"])
    # the sensors were not the true state: a run without them differs
    ideal = simulate(af, 3.0, x0=REF.initial_state(), controller=CONTROLLERS[kind](af, REF, period=period),
                     plant=dataclasses.replace(plant, sensors=SensorModel()), seed=7,
                     wind=parse_wind_spec("dryden:moderate", 7))
    assert np.max(np.abs(ideal.states - out["compiled"].states)) > 1e-6


@pytest.mark.parametrize(("changes", "why"), [({"rate": 50.0}, "sample slower"), ({"latency": 0.015}, "lag by")])
def test_sensors_the_block_cannot_reproduce_run_in_python_and_say_why(changes, why):
    af = AIRFRAMES["tangential"]
    res = simulate(af, 0.5, x0=REF.initial_state(), controller=LQRController(af, REF), plant=_sensor_plant(**changes))
    assert res.loop == "python" and why in res.loop_note
    with pytest.raises(InputError, match=why):
        simulate(af, 0.5, x0=REF.initial_state(), controller=LQRController(af, REF), plant=_sensor_plant(**changes),
                 loop="compiled")


def test_the_noise_rows_are_what_measure_adds():
    """Sensors.noise_rows with measured_state gives Sensors.measure's measurement at every control instant (a
    fresh stream each: the same seed), including the first instants whose sample is clamped to the first state."""
    from mrctrl.closed_loop import measured_state
    from mrctrl.plant import Sensors

    model = _sensor_plant().sensors
    rng = np.random.default_rng(0)
    states = np.tile(REF.initial_state(), (301, 1)) + 0.01 * rng.standard_normal((301, 13))
    states[:, 3:7] /= np.linalg.norm(states[:, 3:7], axis=1)[:, None]
    a, b = Sensors(model, 11), Sensors(model, 11)
    d = b.compiled_offset(10, 1e-3, 300)
    assert d == 10
    rows = b.noise_rows(10, 1e-3, 30)
    for i in range(30):
        k = 10 * i
        expected = a.measure(states, k, 1e-3)
        got = np.array(measured_state(states[max(k - d, 0)], rows[i])).ravel()
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(rows[0], rows[1])  # steps 0 and 10 both see the first state: one draw
    assert not np.array_equal(rows[1], rows[2])


# ---------------------------------------------------------------------------------------------- latency predictor
@pytest.mark.parametrize(("kind", "name", "latency"), [("lqr", "tangential", 0.01), ("se3", "flat", 0.01),
                                                       ("lqr", "flat", 0.004), ("se3", "tangential", 0.0065)])
def test_the_latency_predictor_runs_compiled_as_in_python(kind, name, latency):
    """The predictor (controllers.latency) inside the compiled law: the rotor-speed estimate through the last two
    commands and RK4 over the sensor latency, on the realistic plant (motor lag, aerodynamics, dispersion,
    sensors): the campaigns' default for LQR and SE(3). Agrees with the Python loop; the controller's predictor
    holds the same commands and rotor-speed estimate afterwards."""
    from controllers.latency import LatencyConfig

    af = AIRFRAMES[name]
    out, ctrls = {}, {}
    for loop in ("python", "compiled"):
        ctrls[loop] = CONTROLLERS[kind](af, REF, latency=LatencyConfig(sensor_latency=latency))
        out[loop] = simulate(af, 3.0, x0=REF.initial_state(), controller=ctrls[loop], loop=loop, plant="realistic",
                             seed=9, wind=parse_wind_spec("dryden:moderate", 9))
    _agree(out["python"], out["compiled"])
    pa, pb = ctrls["python"].predictor, ctrls["compiled"].predictor
    assert pa._history[-1][0] == pb._history[-1][0]
    np.testing.assert_allclose(pb._history[-1][1], pa._history[-1][1], rtol=1e-9)
    np.testing.assert_allclose(pb._omega, pa._omega, rtol=1e-9)
    assert pb._omega_time == pytest.approx(pa._omega_time, abs=1e-12)
    # the written-back predictor predicts the next step as the Python one does
    t_next, x = 3.0, out["python"].states[-1]
    d = ctrls["python"].observer.estimate
    np.testing.assert_allclose(pb.predict(t_next, x, d), pa.predict(t_next, x, d), rtol=1e-9, atol=1e-12)
    # without the predictor the runs differ: it was in the loop
    plain = simulate(af, 3.0, x0=REF.initial_state(), controller=CONTROLLERS[kind](af, REF), plant="realistic",
                     seed=9, wind=parse_wind_spec("dryden:moderate", 9))
    assert np.max(np.abs(plain.states - out["compiled"].states)) > 1e-6


@pytest.mark.parametrize(("config", "why"), [
    ({"sensor_latency": 0.01, "computation_delay": 0.004}, "computation delay"),
    ({"sensor_latency": 0.01, "computation_delay": "measured"}, "computation delay"),
    ({"sensor_latency": 0.025}, "within one control period"),
])
def test_predictors_the_compiled_law_cannot_hold_keep_the_python_loop(config, why):
    from controllers.latency import LatencyConfig

    af = AIRFRAMES["tangential"]
    ctrl = LQRController(af, REF, latency=LatencyConfig(**config))
    with pytest.raises(NotCompilable, match=why):
        ctrl.compiled_law()
    res = simulate(af, 0.1, x0=REF.initial_state(), controller=ctrl)
    assert res.loop == "python" and why in res.loop_note


@pytest.mark.parametrize("name", ["heavy_octo", "radial20", "micro_quad"])
def test_realistic_scenarios_of_the_zoo_compile_where_they_can(name):
    """run_scenario's own controllers (airframe-derived defaults, latency compensation) on the realistic plant:
    the 8 kg octorotor and the paper's radial 20 deg hexarotor compile and agree with the Python loop; the 30 g
    quadrotor's observer predicts with its 72 ms motors, which the compiled law does not carry: Python, said."""
    af = {"heavy_octo": airframes.heavy_octo(), "radial20": airframes.default(tilt_deg=20),
          "micro_quad": airframes.micro_quad()}[name]
    for kind in CONTROLLERS:
        sc = TrackingScenario(trajectory="hover", controller=kind, duration=2.0, plant="realistic",
                              gust="dryden:moderate", seed=2, airframe=af)
        a, b = run_scenario(sc, loop="python").simulation, run_scenario(sc).simulation
        if name == "micro_quad":
            assert b.loop == "python" and "observer's motor model" in b.loop_note
        else:
            _agree(a, b)
