"""INDI inner loop (controllers.indi) and the telemetry it takes (mrctrl.protocols.Telemetry): the filter
against scipy's, step-torque rejection within a stated number of samples, the sensors' telemetry, refusals."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from controllers.geometric import GeometricController
from controllers.indi import Butterworth2, INDIConfig, INDIController
from controllers.lqr import LQRController
from controllers.observer import ObserverConfig
from controllers.tracking import TrackingScenario
from controllers.tracking.failover import FailoverController
from mrctrl import airframes
from mrctrl.errors import InputError
from mrctrl.plant import PlantModel, SensorModel, Sensors
from mrctrl.protocols import Telemetry
from mrctrl.references import Hover
from mrctrl.simulation import simulate

HEXA = airframes.default()
TAU = np.array([0.3, -0.2, 0.05])  # N m in B: a step from t = 1 s


def _disturbance(t: float) -> np.ndarray:
    return np.concatenate([np.zeros(3), TAU if t >= 1.0 else np.zeros(3)])


def test_butterworth_matches_scipy():
    cutoff, period = 33.0, 0.01
    f = Butterworth2(cutoff, period)
    b, a = scipy.signal.butter(2, cutoff, fs=2 * np.pi / period)  # the same pre-warped bilinear design
    x = np.random.default_rng(0).standard_normal(200) + 3.0
    zi = scipy.signal.lfilter_zi(b, a) * x[0]
    expected, _ = scipy.signal.lfilter(b, a, x, zi=zi)
    np.testing.assert_allclose([float(f(np.array([v]))[0]) for v in x], expected, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("outer", [GeometricController, LQRController], ids=["se3", "lqr"])
def test_indi_measures_a_step_torque_within_nine_samples(outer):
    """With no torque estimate in the observer, the outer law alone is pushed off by a 0.36 N m step torque;
    under INDI the increment equals minus the disturbance to 10 % within 9 samples (90 ms at a 33 rad/s
    filter) and the hover holds."""
    plain = outer(HEXA, Hover(), observer=ObserverConfig(estimate_torque=False))
    drifted = simulate(HEXA, 3.0, controller=plain, disturbance=_disturbance, loop="python")
    indi = INDIController(outer(HEXA, Hover(), observer=ObserverConfig(estimate_torque=False)))
    assert indi.cutoff == pytest.approx(2.0 / 0.060)
    outer_torques, indi_torques, times = [], [], []
    inner, step = indi.outer._step, indi.step

    def spy_outer(t, x):
        out = inner(t, x)
        outer_torques.append(np.asarray(out.wrench_command)[3:6].copy())
        return out

    def spy(t, x):
        out = step(t, x)
        times.append(t)
        indi_torques.append(np.asarray(out.wrench_command)[3:6].copy())
        return out

    indi.outer._step = spy_outer
    indi.step = spy
    held = simulate(HEXA, 3.0, controller=indi, disturbance=_disturbance, loop="python")
    increment = np.array(indi_torques) - np.array(outer_torques)
    err = np.linalg.norm(increment + TAU, axis=1) / np.linalg.norm(TAU)
    k0 = int(np.flatnonzero(np.array(times) >= 1.0)[0])
    settled = next(i for i in range(k0, len(times)) if np.all(err[i:] < 0.1)) - k0
    assert settled <= 9
    # before the step nothing is missing: the increment is zero (to the filters' start-up)
    assert np.abs(increment[:k0]).max() < 1e-3 * np.linalg.norm(TAU)
    assert np.linalg.norm(held.states[-1, :3]) < 1e-3
    assert np.linalg.norm(drifted.states[-1, :3]) > 0.04


def test_telemetry_reports_rotor_speeds_and_specific_force():
    hover = np.full((5, 6), 1.4e5)
    states = np.zeros((5, 13))
    states[:, 3] = 1.0
    quiet = Sensors(SensorModel(), 0)
    tel = quiet.telemetry(states, hover, 3, 1e-3, HEXA.omega_max)
    assert isinstance(tel, Telemetry)
    np.testing.assert_allclose(tel.rotor_speed, np.sqrt(1.4e5))  # ideal motors: the applied command
    np.testing.assert_allclose(tel.specific_force, [0.0, 0.0, 9.80665], atol=1e-12)  # at rest: +g on Z_B
    with_motors = np.hstack([states, np.full((5, 6), 300.0)])
    np.testing.assert_allclose(quiet.telemetry(with_motors, hover, 3, 1e-3, HEXA.omega_max).rotor_speed, 300.0)
    noisy = Sensors(SensorModel(rotor_speed=0.01, accelerometer=0.35), 1)
    samples = np.array([noisy.telemetry(states, hover, 3, 1e-3, HEXA.omega_max).rotor_speed for _ in range(400)])
    assert np.std(samples) == pytest.approx(0.01 * HEXA.omega_max, rel=0.1)
    # asking for telemetry leaves the state measurements of the same seed as they were
    a, b = Sensors(SensorModel(position=0.01, rotor_speed=0.01), 7), Sensors(SensorModel(position=0.01), 7)
    a.telemetry(states, hover, 3, 1e-3, HEXA.omega_max)
    np.testing.assert_array_equal(a.measure(states, 3, 1e-3), b.measure(states, 3, 1e-3))


def test_refusals_and_fallbacks():
    with pytest.raises(InputError, match="estimates the torque too"):
        INDIController(GeometricController(HEXA, Hover()))
    with pytest.raises(InputError, match="gain must be in"):
        INDIConfig(gain=1.5)
    with pytest.raises(InputError, match="needs an LQRController or GeometricController"):
        INDIController(object())
    indi = INDIController(LQRController(HEXA, Hover(), observer=False))
    out = indi.step(0.0, np.full(13, np.nan))  # no NaN reaches a rotor
    assert out.status.value == "invalid_state" and np.all(np.isfinite(out.omega_squared))
    before = indi.step(0.01, np.array([0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0.0]))
    assert before.solver != "" and not before.solver.startswith("indi")  # no telemetry yet: the outer law


def test_scenarios_build_indi_and_failover_forwards_the_telemetry():
    sc = TrackingScenario(trajectory="hover", controller="se3+indi", plant="realistic")
    c = sc.build_controller(sc.reference())
    assert isinstance(c, INDIController) and not c.outer.observer.config.estimate_torque
    a = INDIController(LQRController(HEXA, Hover(), observer=False))
    b = INDIController(LQRController(HEXA.with_failed_rotors([0]), Hover(), observer=False))
    fo = FailoverController(a, {(0,): b}, told=[(1.0, 0)])
    tel = Telemetry(0.0, np.full(6, 300.0), np.array([0.0, 0.0, 9.8]))
    fo.observe_telemetry(0.0, tel)
    assert a._telemetry is tel and b._telemetry is tel


@pytest.mark.slow
def test_indi_flies_the_realistic_plant_with_telemetry():
    """A closed loop on the realistic plant (rotor-speed telemetry with its noise): completes, no fallback."""
    from controllers.tracking import run_scenario

    res = run_scenario(TrackingScenario(trajectory="figure8", duration=6.0, gust="dryden:moderate", seed=0,
                                        controller="se3+indi", plant="realistic"))
    assert res.metrics.outcome == "completed" and res.metrics.fallback_fraction == 0.0
    assert res.metrics.position_rmse < 0.06
    assert PlantModel().sensors.rotor_speed == 0.0
