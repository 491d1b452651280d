"""The disturbance observer with the airframe's motor lag in its model (``motor_model=True``, issue 19): the
exact mean of omega^2 over a zero-order-hold interval against quadrature, and the observer that does not
take the lag for a disturbance on a plant whose only departure from the model is that lag."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from controllers.lqr import LQRController
from controllers.observer import DisturbanceObserver
from mrctrl import airframes
from mrctrl.errors import InputError
from mrctrl.plant import PlantModel
from mrctrl.simulation import RpmSchedule, simulate
from mrctrl.trim import hover_trim

MICRO = airframes.micro_quad()


def test_the_lagged_input_is_the_exact_mean_of_omega_squared():
    obs = DisturbanceObserver(MICRO, 0.01, motor_model=True)
    motor = MICRO.motor
    w0 = np.array([1500.0, 1500.0, 1200.0, 1800.0])
    obs._omega = w0.copy()
    wc = np.array([2000.0, 1000.0, 1200.0, 1700.0])  # up, down, held, down
    h = 0.013
    mean = obs._lagged_input(wc**2, h)
    for i in range(4):
        tau = motor.time_constant_up if wc[i] > w0[i] else motor.time_constant_down
        ref = quad(lambda s, i=i, tau=tau: (wc[i] + (w0[i] - wc[i]) * np.exp(-s / tau)) ** 2, 0.0, h)[0] / h
        assert mean[i] == pytest.approx(ref, rel=1e-12)
    np.testing.assert_allclose(obs._omega, wc + (w0 - wc) * np.exp(-h / motor.time_constant_up), rtol=1e-14)
    with pytest.raises(InputError, match="needs the airframe's motor dynamics"):
        DisturbanceObserver(MICRO.replace(motor=None), 0.01, motor_model=True)
    with pytest.raises(InputError, match="motor_model must be True or False"):
        DisturbanceObserver(MICRO, 0.01, motor_model="yes")


def test_the_lag_is_not_taken_for_a_disturbance():
    """Open loop: the 30 g quadrotor's rotors step from hover to +-15 % (a roll command) through their 72 ms lag
    on a plant that is the model plus that lag. The plain observer reads the lag as an external torque; the one
    with the motor model reads none."""
    trim = hover_trim(MICRO)
    rpm0 = tuple(float(r) for r in trim.rpm)
    rpm1 = tuple(float(r) * f for r, f in zip(trim.rpm, (1.15, 0.85, 0.85, 1.15), strict=True))
    plant = PlantModel(name="motors", motors=None)
    sim = simulate(MICRO, 0.15, rpm_schedule=RpmSchedule((0.0, 0.05), (rpm0, rpm1)), plant=plant)
    commands = [trim.omega_squared, (np.array(rpm1) * np.pi / 30) ** 2]
    plain = DisturbanceObserver(MICRO, 0.01)
    lagged = DisturbanceObserver(MICRO, 0.01, motor_model=True)
    assert lagged.torque_time_constant == pytest.approx(1.5 * 0.072) and plain.torque_time_constant == 8 * 0.072
    peak = {"plain": 0.0, "lagged": 0.0}
    for k in range(0, sim.t.size - 1, 10):
        u = commands[0] if sim.t[k] < 0.05 + 1e-9 else commands[1]  # the command in force since the last update
        for name, obs in (("plain", plain), ("lagged", lagged)):
            obs.update(sim.t[k], sim.states[k], u)
            peak[name] = max(peak[name], float(np.max(np.abs(obs.estimate[3:]))))
    max_torque = max(np.abs(MICRO.movement_matrix()[3:] @ (commands[1] - commands[0])))
    assert peak["plain"] > 0.05 * max_torque  # the lag it does not know shows up as a torque
    assert peak["lagged"] < 0.01 * peak["plain"]


def test_the_lqr_builds_the_motor_aware_observer_and_falls_back_to_the_python_loop():
    from mrctrl.closed_loop import NotCompilable

    c = LQRController(MICRO, motor_model=True)
    assert c.observer.motor == MICRO.motor
    with pytest.raises(NotCompilable, match="motor model"):
        c.compiled_law()
    assert LQRController(MICRO).observer.motor is None


def test_se3_models_the_lag_only_where_its_authority_asks_for_a_fast_torque_estimate():
    """authority_torque_time_constant: 62 rad/s over the roll/pitch authority (0.5 s on the paper's hexarotor);
    SE(3) with motor_model builds the lag-aware observer where that is below 8 tau_m (the unmodelled lag's
    floor): on the 30 g quadrotor only, among the zoo."""
    from controllers.geometric import GeometricController
    from controllers.observer import AUTHORITY_TIME, authority_torque_time_constant
    from mrctrl.capability import capability

    zoo = airframes.zoo()
    hexa = zoo["hexa_flat"]
    alpha = capability(hexa).max_torque_unconstrained["+y"] / hexa.inertia_matrix[1, 1]
    assert authority_torque_time_constant(hexa) == pytest.approx(AUTHORITY_TIME / alpha) == pytest.approx(0.5, 0.01)
    lagged = {label for label, af in zoo.items()
              if GeometricController(af, motor_model=True).observer.motor is not None}
    assert lagged == {"micro_quad"}
    c = GeometricController(MICRO, motor_model=True)
    expected = max(0.1, 1.5 * 0.072, authority_torque_time_constant(MICRO))
    assert c.observer.torque_time_constant == pytest.approx(expected)
    assert GeometricController(MICRO).observer.motor is None  # the ideal plant's rotors do not lag


def test_the_nmpc_with_motor_states_gets_the_fast_torque_observer_on_the_30_g_quadrotor_only():
    from controllers.mpc import NMPC
    from controllers.observer import ObserverConfig

    def nmpc(af, **kw):  # the observer is what is checked: no compiled step needed
        return NMPC(af, compile=False, **kw)

    assert nmpc(MICRO, motor_model=True).observer.motor == MICRO.motor
    assert nmpc(MICRO).observer.motor is None
    assert nmpc(MICRO, motor_model=True, observer=ObserverConfig()).observer.motor is None  # asked for the plain one
    hexa = airframes.default(tilt_deg=20, scheme="tangential")
    assert nmpc(hexa, motor_model=True).observer.motor is None
    aero = nmpc(MICRO, motor_model=True, rotor_aerodynamics=True).observer
    assert aero.motor is not None and aero.rotor_aerodynamics
