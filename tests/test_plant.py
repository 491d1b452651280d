"""The plant that is not the controller's model (issue 10): motor lag against its analytic response, the
slew limit, rotor drag against a hand computation, the delay's exact shift, measured delays of a slow
controller, dispersion statistics, sensors (latency, sample rate), failures mid-flight, the ground, the ideal
preset bit for bit, and plant files."""

from __future__ import annotations

import hashlib
import math
import platform
import time

import numpy as np
import pytest
from scipy.optimize import brentq

from mrctrl import airframes
from mrctrl.conventions import GRAVITY, quaternion_to_rotation
from mrctrl.errors import InputError
from mrctrl.model import build_model
from mrctrl.plant import (
    PLANTS,
    REALISTIC,
    REALISTIC_PROVENANCE,
    Delay,
    Dispersion,
    MotorDynamics,
    PlantModel,
    RotorAerodynamics,
    RotorFailureEvent,
    SensorModel,
    TrueVehicle,
    get_plant,
    load_plant,
    parameter_slices,
    parameter_vector,
    parse_delay,
    parse_fail_rotor,
    plant_dynamics,
    plant_from_dict,
)
from mrctrl.scenarios import run_paper_table2
from mrctrl.simulation import ExitStatus, RpmSchedule, simulate
from mrctrl.trim import hover_trim

FLAT = airframes.default()
TILTED = airframes.default(tilt_deg=20, scheme="tangential")
HOVER_RPM = 3480.0


def _step_schedule(rpm_after: float) -> RpmSchedule:
    return RpmSchedule((0.0, 0.1), ((HOVER_RPM,) * 6, (rpm_after,) * 6))


# ---------------------------------------------------------------------------------------------- motors
@pytest.mark.parametrize("up", [True, False], ids=["speed-up", "slow-down"])
def test_motor_lag_reaches_one_minus_1_over_e_at_the_time_constant(up):
    tau_up, tau_down = 0.03, 0.06
    plant = PlantModel(name="lag", motors=MotorDynamics(tau_up, tau_down))
    target = 4000.0 if up else 3000.0
    res = simulate(FLAT, 0.4, rpm_schedule=_step_schedule(target), plant=plant)
    tau = tau_up if up else tau_down
    w0, w1 = HOVER_RPM * math.pi / 30, target * math.pi / 30
    k = int(round((0.1 + tau) / 1e-3))
    expected = w0 + (1 - math.exp(-1)) * (w1 - w0)
    assert res.rotor_speed[k, 0] == pytest.approx(expected, rel=1e-6)
    assert res.rotor_speed[int(round(0.1 / 1e-3)), 0] == pytest.approx(w0, rel=1e-12)  # at rest before the step
    # the analytic first-order response over the whole step, not just one point
    tt = res.t[res.t >= 0.1] - 0.1
    np.testing.assert_allclose(res.rotor_speed[res.t >= 0.1, 2], w1 + (w0 - w1) * np.exp(-tt / tau), rtol=1e-6)


def test_slew_limit_caps_the_rotor_acceleration():
    slew = 2000.0  # rad/s^2: the 55 rad/s step takes 27 ms instead of ~ 3 tau
    plant = PlantModel(name="slew", motors=MotorDynamics(0.005, 0.005, slew_limit=slew))
    res = simulate(FLAT, 0.2, rpm_schedule=_step_schedule(4000.0), plant=plant)
    rate = np.diff(res.rotor_speed[:, 0]) / 1e-3
    assert rate.max() <= slew * (1 + 1e-9)
    assert rate.max() == pytest.approx(slew, rel=1e-9)  # the limit is reached: the check above is not vacuous


def test_spin_up_reaction_torque_yaws_the_body_the_right_way():
    """Speeding up the CW rotors only: their reaction torque J_r domega/dt (+n for CW) yaws the body left (+z)
    on top of the drag torque; a plant without rotor inertia sees the drag torque alone."""
    sched = RpmSchedule((0.0, 0.05), ((HOVER_RPM,) * 6, (4000, HOVER_RPM, 4000, HOVER_RPM, HOVER_RPM, 4000)))
    lag = PlantModel(name="lag", motors=MotorDynamics(0.03, 0.06))
    with_j = simulate(FLAT, 0.1, rpm_schedule=sched, plant=lag)
    without_j = simulate(FLAT.replace(rotor_inertia=0.0), 0.1, rpm_schedule=sched, plant=lag)
    r_with, r_without = with_j.rates[-1, 2], without_j.rates[-1, 2]
    assert r_with > r_without > 0  # CW rotors faster: drag torque +z; reaction adds +z while they accelerate


# ---------------------------------------------------------------------------------------------- aerodynamics
def test_rotor_drag_force_and_torque_match_a_hand_computation():
    """One rotor spinning (the other three at zero), known speed and air velocity: the plant's acceleration
    and angular acceleration equal Newton-Euler written out by hand with F = b w^2 n - w (k_d v_perp + k_z v_n n)."""
    af = airframes.quad_x(tilt_deg=15, scheme="tangential")
    k_d, k_z = 3e-4, 5e-4
    plant = PlantModel(name="aero", motors=MotorDynamics(0.03, 0.06), aerodynamics=RotorAerodynamics(k_d, k_z))
    vehicle = TrueVehicle.draw(af, Dispersion(), 0)
    f = plant_dynamics(af.n_rotors, motors=True, aerodynamics=True, slew=False)
    q = np.array([0.97, 0.1, -0.15, 0.12])
    q /= np.linalg.norm(q)
    v, wind, w = np.array([2.0, -1.0, 0.5]), np.array([-3.0, 1.5, 0.0]), np.array([0.3, -0.2, 0.4])
    x = np.concatenate([[0.0, 0.0, 1.0], q, v, w])
    omega = 400.0
    u = np.array([omega**2, 0.0, 0.0, 0.0])  # the command equals the speed: no rotor acceleration
    x = np.concatenate([x, [omega, 0.0, 0.0, 0.0]])
    xdot = np.array(f(x, u, wind, np.zeros(6), parameter_vector(vehicle, plant))).ravel()
    np.testing.assert_allclose(xdot[13:], 0.0, atol=1e-9)
    R = quaternion_to_rotation(q)
    n, p = af.axes[:, 0], af.positions[:, 0]
    v_i = R.T @ (v - wind) + np.cross(w, p)
    v_n = n @ v_i
    F = af.thrust_coefficient * omega**2 * n - omega * (k_d * (v_i - v_n * n) + k_z * v_n * n)
    F_body = F - np.asarray(af.body_drag) * (R.T @ (v - wind))
    tau = np.cross(p, F) + af.spins[0] * af.drag_coefficient * omega**2 * n
    tau += af.rotor_inertia * np.cross(w, af.spins[0] * omega * n)  # gyroscopic
    J = af.inertia_matrix
    np.testing.assert_allclose(xdot[7:10], R @ F_body / af.mass - [0, 0, GRAVITY], rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(xdot[10:13], np.linalg.solve(J, tau - np.cross(w, J @ w)), rtol=1e-9, atol=1e-9)
    assert np.linalg.norm(omega * k_d * (v_i - v_n * n)) > 0.1  # the drag is not negligible here


def test_ideal_effects_reduce_to_the_paper_model():
    """The parametric plant with every effect off equals the controllers' model (two implementations)."""
    f = plant_dynamics(6, motors=False, aerodynamics=False, slew=False)
    g = build_model(TILTED).dynamics_quaternion
    p = parameter_vector(TrueVehicle.draw(TILTED, Dispersion(), 0), PLANTS["ideal"])
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = rng.normal(size=13)
        x[3:7] /= np.linalg.norm(x[3:7])
        u, wind, d = rng.uniform(1e4, 2e5, 6), rng.normal(size=3), rng.normal(size=6)
        np.testing.assert_allclose(np.array(f(x, u, wind, d, p)).ravel(), np.array(g(x, u, wind, d)).ravel(),
                                   rtol=1e-12, atol=1e-12)


# ---------------------------------------------------------------------------------------------- dispersion
def test_dispersion_is_seeded_and_its_spread_matches_sigma():
    disp = Dispersion(mass=0.02, inertia=0.1, cog_offset=(0.005, 0.005, 0.01), thrust=0.05, drag=0.1)
    a, b = TrueVehicle.draw(TILTED, disp, 7), TrueVehicle.draw(TILTED, disp, 7)
    np.testing.assert_array_equal(a.thrust_coefficients, b.thrust_coefficients)
    assert a.mass == b.mass and TrueVehicle.draw(TILTED, disp, 8).mass != a.mass
    draws = [TrueVehicle.draw(TILTED, disp, s) for s in range(1500)]
    mass = np.array([v.mass for v in draws]) / TILTED.mass
    ixx = np.array([v.inertia[0, 0] for v in draws]) / TILTED.inertia_matrix[0, 0]
    cog = np.array([v.cog_offset for v in draws])
    thrust = np.array([v.thrust_coefficients for v in draws]).ravel() / TILTED.thrust_coefficient
    drag = np.array([v.drag_coefficients for v in draws]).ravel() / TILTED.drag_coefficient
    for sample, sigma in ((mass, 0.02), (ixx, 0.1), (thrust, 0.05), (drag, 0.1), (cog[:, 0], 0.005),
                          (cog[:, 2], 0.01)):
        assert np.std(sample) == pytest.approx(sigma, rel=0.08)
    assert np.mean(mass) == pytest.approx(1.0, abs=0.003)
    # the rotors sit at p_i - delta from the true centre of gravity
    np.testing.assert_allclose(a.positions, TILTED.positions - a.cog_offset[:, None])


def test_the_motor_time_constant_dispersion_scales_the_lag_the_plant_flies():
    """One factor per vehicle on both time constants: its spread is the sigma, the earlier draws of a seed are
    unchanged by it, and the rotor's step response follows the scaled lag analytically."""
    base = Dispersion(mass=0.02, thrust=0.05)
    disp = Dispersion(mass=0.02, thrust=0.05, motor_time_constant=0.1)
    a, b = TrueVehicle.draw(FLAT, base, 3), TrueVehicle.draw(FLAT, disp, 3)
    assert a.mass == b.mass and np.array_equal(a.thrust_coefficients, b.thrust_coefficients)
    assert a.motor_time_scale == 1.0 and b.motor_time_scale != 1.0
    scales = np.array([TrueVehicle.draw(FLAT, disp, s).motor_time_scale for s in range(1500)])
    assert np.std(scales) == pytest.approx(0.1, rel=0.08) and np.mean(scales) == pytest.approx(1.0, abs=0.01)
    plant = PlantModel(name="lag", motors=MotorDynamics(0.03, 0.06), dispersion=disp)
    vehicle = plant.vehicle(FLAT, 3)
    p = parameter_vector(vehicle, plant)
    at = parameter_slices(FLAT.n_rotors)
    taus = np.array([p[at["tau_up"]][0], p[at["tau_down"]][0]])
    np.testing.assert_allclose(taus, vehicle.motor_time_scale * np.array([0.03, 0.06]), rtol=1e-15)
    res = simulate(FLAT, 0.4, rpm_schedule=_step_schedule(4000.0), plant=plant, seed=3)
    tau = 0.03 * vehicle.motor_time_scale
    w0, w1 = HOVER_RPM * math.pi / 30, 4000.0 * math.pi / 30
    tt = res.t[res.t >= 0.1] - 0.1
    np.testing.assert_allclose(res.rotor_speed[res.t >= 0.1, 1], w1 + (w0 - w1) * np.exp(-tt / tau), rtol=1e-6)
    with pytest.raises(InputError, match="motor_time_constant"):
        Dispersion(motor_time_constant=0.6)


def test_a_dispersed_vehicle_does_not_hover_on_the_nominal_trim():
    """The controller's model is wrong by a known amount: the nominal hover command no longer holds it."""
    plant = PlantModel(name="heavy", dispersion=Dispersion(mass=0.05))
    res = simulate(FLAT, 1.0, rpm_schedule=RpmSchedule((0.0,), ((HOVER_RPM,) * 6,)), plant=plant, seed=2)
    m, c = res.vehicle.mass, FLAT.body_drag[2]
    force = (FLAT.mass - m) * GRAVITY  # uniform thrust = the nominal weight
    # m z'' = F - c z' from rest: z(t) = F t / c - F m / c^2 (1 - exp(-c t / m))
    z = force / c - force * m / c**2 * (1 - math.exp(-c / m))
    assert abs(force) > 0.5 and res.position[-1, 2] == pytest.approx(z, rel=1e-6)


# ---------------------------------------------------------------------------------------------- delays
class _Sequence:
    """A controller returning a new hover-scaled command every step, optionally computing ``compute(k)`` [s]
    of CPU time first (the simulator charges CPU time, not waiting)."""

    def __init__(self, af, period=0.02, compute=None):
        self.period = period
        self.trim = hover_trim(af).omega_squared
        self.k = 0
        self.compute = compute or (lambda k: 0.0)

    def step(self, t, state):
        end = time.thread_time() + self.compute(self.k)
        while time.thread_time() < end:
            pass
        self.k += 1
        return self.trim * (1.0 + 0.001 * self.k)


@pytest.mark.parametrize("k", [1, 5, 20, 33])
def test_a_fixed_delay_of_k_plant_steps_shifts_the_applied_command_by_exactly_k_steps(k):
    none = simulate(FLAT, 0.3, controller=_Sequence(FLAT))
    late = simulate(FLAT, 0.3, controller=_Sequence(FLAT), delay=k * 1e-3)
    assert late.delay == Delay("fixed", k * 1e-3)
    np.testing.assert_array_equal(late.omega_squared[k:-1], none.omega_squared[:-1 - k])
    np.testing.assert_array_equal(late.omega_squared[:k], np.repeat(none.omega_squared[:1], k, axis=0))
    assert [e["applied_at"] for e in late.controller_log][:3] == pytest.approx([k * 1e-3, 0.02 + k * 1e-3,
                                                                               0.04 + k * 1e-3])


def test_measured_delay_holds_the_previous_command_when_a_solve_is_too_slow():
    period = 0.02
    slow = {3, 4, 7}
    ctrl = _Sequence(FLAT, period, compute=lambda k: 0.03 if k in slow else 0.0)
    res = simulate(FLAT, 0.2, controller=ctrl, delay="measured")
    log = res.controller_log
    assert [i for i, e in enumerate(log) if e["late"]] == sorted(slow)
    assert all(log[i]["applied_at"] is None for i in slow)
    per = int(round(period / 1e-3))
    for i in slow:  # the whole period keeps the previous command
        block = res.omega_squared[i * per:(i + 1) * per]
        assert np.all(block == res.omega_squared[i * per - 1])
    for e in log:  # a fast solve arrives after its measured CPU time, rounded up to plant steps
        if not e["late"]:
            assert e["t"] < e["applied_at"] <= e["t"] + period


# ---------------------------------------------------------------------------------------------- sensors
def test_sensor_latency_and_rate_give_a_held_past_sample():
    seen = []

    class Recorder(_Sequence):
        def step(self, t, state):
            seen.append((t, np.array(state)))
            return self.trim * 1.1  # climbing: the altitude changes every step

    plant = PlantModel(name="late", sensors=SensorModel(rate=25.0, latency=0.03))
    res = simulate(FLAT, 0.4, controller=Recorder(FLAT, period=0.01), plant=plant)
    for t, meas in seen:
        sample_t = math.floor((t - 0.03) / 0.04 + 1e-9) * 0.04
        k = max(int(round(sample_t / 1e-3)), 0)
        np.testing.assert_array_equal(meas, res.states[k])


def test_sensor_noise_statistics_and_bias():
    plant = PlantModel(name="noisy", sensors=SensorModel(position=0.02, rates=0.01, rates_bias=0.05))
    samples = []

    class Recorder(_Sequence):
        def step(self, t, state):
            samples.append(np.array(state))
            return self.trim

    simulate(FLAT, 4.0, controller=Recorder(FLAT, period=0.001), plant=plant, seed=4)
    s = np.array(samples)
    assert np.std(s[:, 0]) == pytest.approx(0.02, rel=0.1)
    bias = np.mean(s[:, 10:13], axis=0)
    assert np.all(np.abs(bias) < 0.2) and np.linalg.norm(bias) > 0.005  # one constant draw of sigma 0.05
    assert np.std(s[:, 10] - bias[0]) == pytest.approx(0.01, rel=0.1)


# ---------------------------------------------------------------------------------------------- failures, ground
def test_a_failed_rotor_stops_mid_flight():
    lag = PlantModel(name="lag", motors=MotorDynamics(0.03, 0.06))
    sched = RpmSchedule((0.0,), ((HOVER_RPM,) * 6,))
    res = simulate(FLAT, 0.5, rpm_schedule=sched, plant=lag, failures=(RotorFailureEvent(3, 0.25),))
    k = int(round(0.25 / 1e-3))
    assert np.all(res.omega_squared[k:, 2] == 0.0) and np.all(res.omega_squared[:k, 2] > 0)
    assert np.all(res.rotor_speed[k:, 2] == 0.0) and res.rotor_speed[k - 1, 2] > 300
    ideal = simulate(FLAT, 0.5, rpm_schedule=sched, failures=(RotorFailureEvent(3, 0.25),))
    assert np.all(ideal.omega_squared[k:, 2] == 0.0) and np.abs(ideal.rates[-1]).max() > 0.5  # it tumbles


def test_falling_below_the_ground_is_a_crash():
    drop = RpmSchedule((0.0,), ((0.0,) * 6,))
    res = simulate(FLAT, 2.0, rpm_schedule=drop, ground=-1.0)
    assert res.status is ExitStatus.CRASHED and res.failed
    assert res.position[-1, 2] < -1.0 <= res.position[-2, 2]
    m, c = FLAT.mass, FLAT.body_drag[2]  # a fall of 1 m with linear drag: z(t) = -m g t / c + m^2 g (1 - e^-ct/m) / c^2
    t_hit = brentq(lambda t: -m * GRAVITY * t / c + m**2 * GRAVITY / c**2 * (1 - math.exp(-c * t / m)) + 1.0, 0.1, 2)
    assert res.t[-2] < t_hit <= res.t[-1]
    assert simulate(FLAT, 0.5, rpm_schedule=drop).status is ExitStatus.COMPLETED  # no ground: falls on


def test_table2_descends_without_a_ground_and_runs_about_a_tilted_airframes_own_hover():
    assert run_paper_table2().status is ExitStatus.COMPLETED  # 2.5 m down by design
    tilted = run_paper_table2(TILTED)
    rpm = hover_trim(TILTED).rpm[0]
    assert rpm > HOVER_RPM + 50  # 3480 / sqrt(cos 20 deg)
    np.testing.assert_allclose(tilted.rpm[0], rpm)
    np.testing.assert_allclose(tilted.rpm[-1], rpm + np.array([0, 0, -1, 1, -1, 1.0]), atol=1e-9)
    early = tilted.t <= 5.0
    assert np.abs(tilted.position[early]).max() < 1e-6  # a hover, not the flat vehicle's rpm falling 15.7 m
    with pytest.raises(InputError, match="hovers at unequal speeds"):
        run_paper_table2(FLAT.with_failed_rotors([0]).replace(omega_max=1000.0))


# ---------------------------------------------------------------------------------------------- the ideal preset
# The Table 2 run of the simulator before the plant model (main at 10642bd, x86-64): SHA-256 of the states.
TABLE2_STATES_SHA256 = "49ff5ae53b5cc06edd749b31392b3233d5b0a00b5e5009e3a18bafcca1fe93af"
TABLE2_FINAL_STATE = [14.358119652643284, 0.0, -2.4874200020287125, 0.9221046205491766, 0.0, 0.3869406527645539,
                      0.0, 10.893603352696381, 0.0, -2.9242183895011062, 0.0, 0.31784918899790354, 0.0]


def test_the_ideal_preset_reproduces_the_paper_model_bit_for_bit():
    res = run_paper_table2(plant="ideal")
    assert res.vehicle is None  # the nominal model itself, not a copy
    if platform.machine() == "x86_64":
        assert hashlib.sha256(np.ascontiguousarray(res.states).tobytes()).hexdigest() == TABLE2_STATES_SHA256
    np.testing.assert_allclose(res.states[-1], TABLE2_FINAL_STATE, rtol=1e-12, atol=1e-12)


def test_a_closed_loop_run_on_the_ideal_preset_equals_a_plain_zero_order_hold_loop():
    """The same controller through simulate(plant='ideal') and through a plain loop written here (one
    compiled RK4 step per plant step, the command held over each period): identical, bit for bit, on the
    Python loop (the compiled closed loop agrees to rounding: tests/test_compiled_loop.py)."""
    from controllers import LQRController
    from mrctrl.references import FigureEight

    ref = FigureEight()
    a = simulate(FLAT, 1.0, x0=ref.initial_state(), controller=LQRController(FLAT, ref), plant="ideal",
                 loop="python")
    ctrl = LQRController(FLAT, ref)
    step = build_model(FLAT).rk4_step(1e-3)
    x = a.states[0].copy()
    states = [x.copy()]
    assert ctrl.period == 0.01
    for k in range(100):
        u = np.clip(ctrl.step(k * 0.01, x).omega_squared, *FLAT.rotor_limits())
        for _ in range(10):
            x = np.array(step(x, u, np.zeros(3), np.zeros(6))).ravel()
            states.append(x.copy())
    np.testing.assert_array_equal(a.states, np.array(states))


# ---------------------------------------------------------------------------------------------- presets, files
def test_presets_plant_files_and_their_errors(tmp_path):
    assert PLANTS["ideal"].ideal and not REALISTIC.ideal and get_plant(None) is PLANTS["ideal"]
    assert get_plant("realistic") is REALISTIC and len(REALISTIC_PROVENANCE) >= 8
    path = tmp_path / "mine.toml"
    path.write_text("[motors]\ntime_constant_up = 0.02\ntime_constant_down = 0.04\n"
                    "[sensors]\nposition = 0.05\nrate = 50.0\n")
    mine = load_plant(path)
    assert mine.name == "mine" and mine.motors.time_constant_up == 0.02 and mine.sensors.rate == 50.0
    assert get_plant(str(path)) == mine and plant_from_dict(REALISTIC.to_dict()) == REALISTIC
    bad = tmp_path / "bad.toml"
    for text, match in (("[motors]\ntime_constant = 0.02\n", r"unknown key\(s\) \['time_constant'\] in \[motors\]"),
                        ("colour = 'red'\n", r"unknown key\(s\) \['colour'\]"),
                        ("[sensors]\nposition = -1.0\n", r"SensorModel.position \[m\] must be finite and >= 0"),
                        ("[motors]\ntime_constant_up = true\n", r"time_constant_up \[s\] must be a number"),
                        ("[dispersion]\nmass = 0.7\n", r"Dispersion.mass must be a relative sigma below 0.5"),
                        ("[motors\n", "invalid TOML")):
        bad.write_text(text)
        with pytest.raises(InputError, match=match):
            load_plant(bad)
    bad.write_bytes(b"name = '\xff'\n")
    with pytest.raises(InputError, match="not UTF-8"):
        load_plant(bad)
    with pytest.raises(InputError, match="unknown plant 'windy'"):
        get_plant("windy")


def test_delay_and_failure_specs():
    assert parse_delay("none") == Delay() and parse_delay("0") == Delay() and parse_delay("measured").kind == "measured"
    assert parse_delay("0.015") == Delay("fixed", 0.015)
    for bad in ("soon", "-1", "nan", "inf"):
        with pytest.raises(InputError, match="--delay must be"):
            parse_delay(bad)
    ev = parse_fail_rotor("3@4.0", 6)
    assert ev == RotorFailureEvent(3, 4.0) and ev.index == 2 and ev.describe() == "3@4"
    for bad, match in (("3", "MOTOR@TIME"), ("0@1", "motor number >= 1"), ("7@1", "motor 7 does not exist"),
                       ("2@x", "time must be a number"), ("2@-1", r"time \[s\] must be finite and >= 0")):
        with pytest.raises(InputError, match=match):
            parse_fail_rotor(bad, 6)


def test_save_plant_round_trips_with_its_schema(tmp_path):
    from mrctrl.plant import REALISTIC, load_plant, save_plant

    path = save_plant(REALISTIC.replace(name="mine"), tmp_path / "mine.toml")
    assert "\nschema = 1\n" in path.read_text()
    assert load_plant(path) == REALISTIC.replace(name="mine")
    path.write_text(path.read_text().replace("schema = 1", "schema = 7"))
    with pytest.raises(InputError, match="schema must be 1.*got 7"):
        load_plant(path)
