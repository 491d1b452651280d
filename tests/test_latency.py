"""Latency and delay compensation (controllers.latency): the motor step against its analytic solution, the
predictor exact on a plant identical to its model, the wiring into the three controllers and the scenarios."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.geometric import GeometricController
from controllers.latency import LatencyConfig, LatencyPredictor, make_predictor, motor_response
from controllers.lqr import LQRController
from controllers.tracking import TrackingScenario
from mrctrl import airframes
from mrctrl.closed_loop import NotCompilable
from mrctrl.errors import InputError
from mrctrl.model import build_model
from mrctrl.plant import PlantModel, SensorModel
from mrctrl.propulsion import MotorDynamics
from mrctrl.references import get_reference
from mrctrl.simulation import simulate
from mrctrl.trim import hover_trim

MICRO = airframes.micro_quad()
HEXA = airframes.default()


@settings(max_examples=60, deadline=None)
@given(w0=st.floats(0, 3000), wc=st.floats(0, 3000), h=st.floats(1e-4, 0.5),
       up=st.floats(0.005, 0.2), down=st.floats(0.005, 0.2))
def test_motor_step_is_the_analytic_first_order_response(w0, wc, h, up, down):
    motor = MotorDynamics(up, down)
    tau = up if wc > w0 else down
    got = motor_response(np.array([w0]), np.array([wc]), h, motor)[0]
    assert got == pytest.approx(wc + (w0 - wc) * math.exp(-h / tau), rel=1e-12, abs=1e-9)
    assert min(w0, wc) - 1e-9 <= got <= max(w0, wc) + 1e-9  # never overshoots the command


def test_motor_step_against_a_fine_integration_of_the_lag_with_a_slew_limit():
    motor = MotorDynamics(0.05, 0.05, slew_limit=2000.0)
    w, wc, h = np.array([100.0, 900.0]), np.array([900.0, 850.0]), 0.02
    x = w.copy()
    dt = 1e-6
    for _ in range(int(round(h / dt))):
        x = x + dt * np.clip((wc - x) / 0.05, -2000.0, 2000.0)
    got = motor_response(w, wc, h, motor)
    # rotor 0 stays on the ramp (its lag asks 16,000 rad/s^2), rotor 1 off it (1,000 rad/s^2)
    np.testing.assert_allclose(got, x, rtol=0, atol=1e-2)
    assert got[0] == pytest.approx(100.0 + 2000.0 * h)


def test_predictor_without_motors_integrates_the_model_through_the_commands_sent():
    af = HEXA.replace(motor=None)
    step = build_model(af).rk4_step(1e-3)
    u0 = hover_trim(af).omega_squared
    rng = np.random.default_rng(1)
    commands = [u0 * (1 + 0.1 * rng.standard_normal(6)) for _ in range(6)]
    p = LatencyPredictor(af, 0.01, LatencyConfig(0.015, 0.004, max_step=1e-3))
    for i, u in enumerate(commands):
        p.record(0.01 * i, u)
    x0 = np.array([0, 0, 1.0, 1, 0, 0, 0, 0.5, 0, 0, 0.1, 0, 0])
    t = 0.06
    # from t - L = 0.045 to t + D = 0.064: command 3 (applied 0.034..0.044) is gone, 4 applies until 0.054,
    # command 5 after; by hand at 1 ms steps
    x = x0.copy()
    for k in range(45, 64):
        u = commands[4] if k < 54 else commands[5]
        x = np.array(step(x, u, np.zeros(3), np.zeros(6))).ravel()
    np.testing.assert_allclose(p.predict(t, x0), x, rtol=0, atol=1e-13)
    assert p.computation_delay == 0.004


@pytest.mark.parametrize("af", [MICRO, HEXA, airframes.default(20.0, "tangential")],
                         ids=["micro-quad-72ms", "hexa-flat", "hexa-tangential"])
def test_predictor_is_exact_on_a_plant_identical_to_its_model(af):
    """The plant flies the airframe's motors (the predictor's model), the controller sees 10 ms old states and
    its commands act 4 ms late: every prediction is the true state at t + D."""
    L, D = 0.010, 0.004
    plant = PlantModel(name="model+latency", motors=None, sensors=SensorModel(latency=L))
    ref = get_reference("circle")
    c = GeometricController(af, ref, period=0.01, observer=False, latency=LatencyConfig(L, D, max_step=1e-3))
    seen = []
    predict = c.predictor.predict

    def spy(t, x, d=None, hover_command=None):
        out = predict(t, x, d, hover_command)
        seen.append((t, out.copy()))
        return out

    c.predictor.predict = spy
    sim = simulate(af, 1.5, x0=ref.initial_state(), controller=c, plant=plant, delay=D, loop="python")
    assert sim.status.value == "completed"
    errors = np.array([np.abs(x - sim.states[int(round((t + D) / 1e-3)), :13]).max() for t, x in seen[3:]])
    assert errors.max() < 1e-9
    # without the predictor the law acts on states 14 ms stale: centimetres per second, rates far off
    stale = np.array([np.abs(sim.states[int(round((t - L) / 1e-3)), :13] - sim.states[int(round((t + D) / 1e-3)),
                                                                                    :13]).max()
                      for t, _ in seen[3:]])
    assert stale.max() > 1e-3


def test_config_validation_and_inactive_configurations():
    with pytest.raises(InputError, match="sensor_latency"):
        LatencyConfig(sensor_latency=-0.01)
    with pytest.raises(InputError, match="computation_delay"):
        LatencyConfig(computation_delay="sometimes")
    with pytest.raises(InputError, match="max_step"):
        LatencyConfig(max_step=0.0)
    assert make_predictor(HEXA, 0.01, LatencyConfig()) is None  # nothing to compensate
    assert make_predictor(HEXA, 0.01, None) is None
    with pytest.raises(InputError, match="latency must be"):
        make_predictor(HEXA, 0.01, 0.01)
    p = LatencyPredictor(HEXA, 0.01, LatencyConfig(0.01))
    x = np.array([0, 0, 1.0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(p.predict(0.0, x), x)  # nothing sent yet: the measurement as it is
    bad = x.copy()
    bad[0] = np.nan
    p.record(0.0, hover_trim(HEXA).omega_squared)
    assert np.isnan(p.predict(0.01, bad)[0])  # a bad measurement is not made into a number here...
    lqr = LQRController(HEXA, latency=LatencyConfig(0.01))
    out = lqr.step(0.0, bad)
    assert np.all(np.isfinite(out.omega_squared)) and out.status.value == "invalid_state"  # ...the law rejects it


def test_measured_delay_uses_the_previous_compute_time():
    p = LatencyPredictor(HEXA, 0.01, LatencyConfig(0.0, "measured"))
    assert p.computation_delay == 0.0
    p.record(0.0, hover_trim(HEXA).omega_squared, compute_time=0.0032)
    assert p.computation_delay == pytest.approx(0.0032)


def test_controllers_with_a_predictor_compile_without_a_computation_delay_and_scenarios_configure_it():
    """A sensor latency within one period compiles (tests/test_compiled_loop.py: the compiled predictor agrees
    with this one); a computation delay keeps the Python loop."""
    assert LQRController(HEXA, latency=LatencyConfig(0.01)).compiled_law() is not None
    lqr = LQRController(HEXA, latency=LatencyConfig(0.01, 0.004))
    with pytest.raises(NotCompilable, match="latency predictor compensates a computation delay"):
        lqr.compiled_law()
    assert LQRController(HEXA).predictor is None  # nothing configured: compiled as before
    sc = TrackingScenario(trajectory="hover", duration=1.0, plant="realistic", delay=0.004, controller="lqr")
    assert sc.latency() == LatencyConfig(sensor_latency=0.01, computation_delay=0.004)
    assert TrackingScenario(trajectory="hover", plant="realistic", latency_compensation=False).latency() is None
    assert TrackingScenario(trajectory="hover").latency() is None  # the ideal plant has no latency
    assert TrackingScenario(trajectory="hover", plant="realistic", delay="measured").latency().computation_delay \
        == "measured"
    c = sc.build_controller(sc.reference())
    assert c.predictor is not None and c.predictor.config.sensor_latency == 0.01


@pytest.mark.slow
def test_latency_compensation_helps_every_controller_on_a_laggy_plant():
    """20 ms sensor latency and a 10 ms delay on the airframe's own motors: each controller tracks the circle
    better with the predictor than without (same seed, same plant); the NMPC, whose model has no motor lag,
    crashes without it."""
    plant = PlantModel(name="latency", motors=None, sensors=SensorModel(latency=0.02))
    for controller in ("lqr", "se3", "mpc"):
        rmse = {}
        for on in (True, False):
            sc = TrackingScenario(trajectory="circle", duration=4.0, controller=controller, plant=plant, delay=0.01,
                                  latency_compensation=on, airframe=airframes.default(20.0, "tangential"))
            from controllers.tracking import run_scenario

            res = run_scenario(sc)
            assert res.metrics.outcome == "completed" or not on, (controller, on, res.metrics.outcome_reason)
            rmse[on] = res.metrics.position_rmse if res.metrics.outcome == "completed" else math.inf
        print(controller, rmse)
        assert rmse[True] < rmse[False], (controller, rmse)


def test_the_readme_heavy_lag_claims():
    """docs/guide/plant.md (the README's "When the plant is not the controller's model" before the docs site):
    on heavy_lag.toml (its plant block) SE(3) without
    the predictor crashes at about 2 s with and without the rotor failure (issue 21, item 5: the latency, not the
    loss, takes it down), and with the predictor it holds the loss within a few centimetres."""
    import re
    from pathlib import Path

    from controllers.tracking import run_scenario
    from mrctrl.plant import load_plant, parse_fail_rotor

    page = (Path(__file__).resolve().parents[1] / "docs" / "guide" / "plant.md").read_text()
    block = re.search(r"```toml\n(# heavy_lag\.toml\n.*?)```", page, flags=re.S).group(1)
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "heavy_lag.toml"
        path.write_text(block)
        plant = load_plant(path)

    def fly(failure, compensate, seed=0):
        return run_scenario(TrackingScenario(trajectory="hover", duration=4.0, controller="se3", plant=plant, seed=seed,
                                             latency_compensation=compensate,
                                             failures=(parse_fail_rotor("1@2"),) if failure else ())).metrics
    for seed in (0, 1, 2):
        m = fly(False, False, seed)
        assert m.outcome == "crashed" and 1.7 < m.duration < 2.3, (seed, m.outcome_reason)
    with_loss = fly(True, False)
    assert with_loss.outcome == "crashed" and 1.9 < with_loss.duration < 2.3
    held = fly(True, True)
    assert held.outcome == "completed" and held.position_rmse < 0.05
    assert 0.3 < held.saturation_fraction < 0.6
