"""Plant realism II: RotorPy's full rotor and frame aerodynamics (translational lift, quadratic parasitic drag,
flapping) through the public :func:`mrctrl.body_wrench`, the ground (contact, touchdown rules, ground effect) and
the take-off, landing and mission references."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mrctrl
from mrctrl import airframes
from mrctrl.airframe import Airframe, Rotor
from mrctrl.errors import InputError
from mrctrl.ground import GROUND_EFFECT_MIN_HEIGHT, Ground, get_ground, ground_effect_factor
from mrctrl.plant import MotorDynamics, PlantModel
from mrctrl.propulsion import RotorAerodynamics
from mrctrl.simulation import ExitStatus, RpmSchedule, simulate

# RotorPy 3.0.0's AscTec Hummingbird (rotorpy/vehicles/hummingbird_params.py), with its translational lift
HUMMINGBIRD = dict(mass=0.5, inertia=(3.65e-3, 3.68e-3, 7.03e-3), arm=0.17, k_eta=5.57e-6, k_m=1.36e-7,
                   k_d=1.19e-4, k_z=2.32e-4, k_h=3.39e-3, c_D=(0.5e-2, 0.5e-2, 1e-2), directions=(1, -1, 1, -1),
                   rotor_radius=0.10)


def _hummingbird(k_flap: float = 0.0) -> tuple[Airframe, PlantModel, np.ndarray]:
    h = HUMMINGBIRD
    d = h["arm"] * math.sqrt(0.5)
    pos = np.array([[d, d, 0.0], [d, -d, 0.0], [-d, -d, 0.0], [-d, d, 0.0]])
    rotors = tuple(Rotor(tuple(p), (0.0, 0.0, 1.0), s) for p, s in zip(pos, h["directions"], strict=True))
    af = Airframe(mass=h["mass"], inertia=np.diag(h["inertia"]), rotors=rotors, thrust_coefficient=h["k_eta"],
                  drag_coefficient=h["k_m"], rotor_inertia=0.0, omega_max=1500.0, body_drag=(0.0, 0.0, 0.0),
                  rotor_radius=h["rotor_radius"], name="hummingbird")
    aero = RotorAerodynamics(rotor_drag=h["k_d"], inflow=h["k_z"], translational_lift=h["k_h"],
                             parasitic_drag=h["c_D"], flapping=k_flap)
    return af, PlantModel(name="rotorpy", motors=MotorDynamics(), aerodynamics=aero), pos


def _hat(s: np.ndarray) -> np.ndarray:
    return np.array([[0, -s[2], s[1]], [s[2], 0, -s[0]], [-s[1], s[0], 0]])


def _rotorpy_body_wrench(body_rates, rotor_speeds, body_airspeed, geometry, k_flap):
    """RotorPy 3.0.0 ``Multirotor.compute_body_wrench`` with ``aero=True``, written out in numpy (the rotors along
    body z; ``geometry`` (n, 3))."""
    h = HUMMINGBIRD
    local = body_airspeed[:, None] + _hat(body_rates) @ geometry.T
    T = np.array([0, 0, h["k_eta"]])[:, None] * rotor_speeds**2
    D = -np.linalg.norm(body_airspeed) * np.diag(h["c_D"]) @ body_airspeed
    H = -rotor_speeds * (np.diag([h["k_d"], h["k_d"], h["k_z"]]) @ local)
    M_flap = -k_flap * rotor_speeds * np.stack([_hat(local[:, i]) @ np.array([0, 0, 1.0])
                                                for i in range(local.shape[1])], axis=1)
    T = T + np.array([0, 0, h["k_h"]])[:, None] * (local[0] ** 2 + local[1] ** 2)
    M_force = -np.einsum("ijk,ik->j", np.stack([_hat(r) for r in geometry], axis=2), T + H)  # hat_map: (3, 3, n)
    M_yaw = np.array(h["directions"]) * (np.array([0, 0, h["k_m"]])[:, None] * rotor_speeds**2)
    return np.sum(T + H, axis=1) + D, M_force + np.sum(M_yaw + M_flap, axis=1)


def _rotation(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


@pytest.mark.parametrize("k_flap", [0.0, 2.0e-6])
def test_body_wrench_equals_rotorpys_compute_body_wrench_on_400_states_with_wind(k_flap):
    af, plant, geometry = _hummingbird(k_flap)
    rng = np.random.default_rng(26)
    worst = 0.0
    for _ in range(400):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        x = np.concatenate([rng.normal(0, 2, 3), q, rng.normal(0, 6, 3), rng.normal(0, 3, 3)])
        omega = rng.uniform(0, 1500, 4)
        wind = rng.normal(0, 5, 3)
        force, moment = mrctrl.body_wrench(af, plant, x, omega, wind=wind)
        airspeed = _rotation(q).T @ (x[7:10] - wind)
        f_ref, m_ref = _rotorpy_body_wrench(x[10:13], omega, airspeed, geometry, k_flap)
        for mine, theirs in ((force, f_ref), (moment, m_ref)):
            worst = max(worst, float(np.max(np.abs(mine - theirs)) / np.max(np.abs(theirs))))
    assert worst < 1e-12


def test_translational_lift_and_parasitic_drag_act_along_the_tilted_rotor_and_the_frame():
    """A rotor tilted 30 deg gets the lift k_h |v_inplane|^2 along its own axis; the frame drag is quadratic."""
    tilt = math.radians(30)
    axis = (0.0, math.sin(tilt), math.cos(tilt))
    rotors = tuple(Rotor((0.2 * math.cos(a), 0.2 * math.sin(a), 0.0), axis, s)
                   for a, s in ((0.0, 1), (math.pi / 2, -1), (math.pi, 1), (-math.pi / 2, -1)))
    af = Airframe(mass=1.0, inertia=np.diag([0.01, 0.01, 0.02]), rotors=rotors, thrust_coefficient=1e-5,
                  drag_coefficient=1e-7, name="pair")
    x = np.zeros(13)
    x[3] = 1.0
    k_h, c = 0.01, (0.02, 0.03, 0.04)
    lift = PlantModel(name="lift", aerodynamics=RotorAerodynamics(translational_lift=k_h))
    wind = np.array([-4.0, 0.0, 0.0])  # the vehicle moves +X through the air at 4 m/s: in the rotor plane
    f, _ = mrctrl.body_wrench(af, lift, x, np.zeros(4), wind=wind)
    np.testing.assert_allclose(f, 4 * k_h * 16.0 * np.array(axis), rtol=1e-14)
    drag = PlantModel(name="drag", aerodynamics=RotorAerodynamics(parasitic_drag=c))
    v = np.array([3.0, -2.0, 1.0])
    x[7:10] = v
    f, m = mrctrl.body_wrench(af, drag, x, np.zeros(4))
    np.testing.assert_allclose(f, -np.linalg.norm(v) * np.array(c) * v, rtol=1e-14)
    assert np.all(m == 0)


def test_body_wrench_refuses_bad_input_naming_it():
    af = airframes.default()
    x = np.zeros(13)
    x[3] = 1.0
    with pytest.raises(InputError, match="rotor_speeds"):
        mrctrl.body_wrench(af, "ideal", x, [1.0] * 5)
    with pytest.raises(InputError, match="rotor_speeds.*>= 0"):
        mrctrl.body_wrench(af, "ideal", x, [-1.0] * 6)
    with pytest.raises(InputError, match="state"):
        mrctrl.body_wrench(af, "ideal", [np.nan] * 13, [0.0] * 6)
    with pytest.raises(InputError, match="wind"):
        mrctrl.body_wrench(af, "ideal", x, [0.0] * 6, wind=[1.0, 2.0])
    with pytest.raises(InputError, match="ground"):
        get_ground("low")
    with pytest.raises(InputError, match="Ground.friction"):
        Ground(friction=-1)


def test_ground_effect_is_cheeseman_bennett_at_ten_heights():
    af = airframes.default()
    plant = PlantModel(name="ge", aerodynamics=RotorAerodynamics(ground_effect=True))
    R = af.propeller_radius
    omega = np.full(6, 350.0)
    free = mrctrl.body_wrench(af, plant, np.r_[0, 0, 5.0, 1, 0, 0, 0, np.zeros(6)], omega).force[2]
    for z_over_r in np.linspace(0.6, 9.5, 10):
        z = z_over_r * R
        x = np.r_[0, 0, z, 1, 0, 0, 0, np.zeros(6)]  # level: every hub at height z above the ground at 0
        near = mrctrl.body_wrench(af, plant, x, omega, ground=Ground(height=0.0, gear_height=0.0)).force[2]
        assert near / free == pytest.approx(1.0 / (1.0 - (R / (4 * z)) ** 2), rel=1e-14)
    # held below 0.5 R (the formula's pole is at 0.25 R), and 1 far away
    assert ground_effect_factor(0.1 * R, R) == ground_effect_factor(GROUND_EFFECT_MIN_HEIGHT * R, R) == 4.0 / 3.0
    assert ground_effect_factor(11 * R, R) == 1.0


def _at_rest(z: float = 0.0) -> np.ndarray:
    x = np.zeros(13)
    x[2], x[3] = z, 1.0
    return x


@pytest.mark.parametrize("plant", ["ideal", "realistic"])
def test_a_vehicle_at_rest_on_the_ground_with_idle_rotors_stays_put(plant):
    af = airframes.default(20.0, "tangential")
    res = simulate(af, 10.0, x0=_at_rest(), rpm_schedule=RpmSchedule((0.0,), ((0.0,) * 6,)), ground=0.0,
                   plant=plant, seed=2)
    assert res.status is ExitStatus.LANDED
    moved = np.linalg.norm(res.states[:, :3] - res.states[0, :3], axis=1)
    assert moved.max() < 1e-3
    assert np.all(np.isfinite(res.states))


def test_a_drop_from_two_metres_with_every_rotor_stopped_crashes_and_says_why():
    res = simulate(airframes.default(), 3.0, x0=_at_rest(2.0), rpm_schedule=RpmSchedule((0.0,), ((0.0,) * 6,)),
                   ground=0.0)
    assert res.status is ExitStatus.CRASHED and "limits 0.5 / 0.3 m/s" in res.message
    speed = float(res.message.split("touchdown at ")[1].split(" m/s")[0])
    assert speed == pytest.approx(math.sqrt(2 * 9.81 * 2.0), rel=0.04)  # free fall, less the body drag
    assert res.t[-1] == pytest.approx(math.sqrt(2 * 2.0 / 9.81), rel=0.03)


def test_a_soft_drop_settles_without_bouncing_and_a_tilted_touchdown_crashes():
    af = airframes.default()
    stopped = RpmSchedule((0.0,), ((0.0,) * 6,))
    res = simulate(af, 1.5, x0=_at_rest(0.01), rpm_schedule=stopped, ground=0.0)  # 0.44 m/s at touchdown
    assert res.status is ExitStatus.LANDED
    k = int(np.argmax(res.states[:, 2] <= 0.0))
    assert res.states[k:, 2].max() < 1e-4  # it never leaves the ground again
    assert abs(res.states[-1, 2] + af.mass * 9.81 / af.mass / (2 * math.pi * 25.0) ** 2) < 1e-5  # static sag
    roll = math.radians(20)
    tilted = _at_rest(0.001 + math.sin(roll) * float(np.max(af.positions[1])))  # the low foot 1 mm up
    tilted[3:7] = [math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0]
    res = simulate(af, 1.0, x0=tilted, rpm_schedule=stopped, ground=0.0)
    assert res.status is ExitStatus.CRASHED and "tilted 20 deg" in res.message


def test_friction_holds_below_mu_m_g_and_slides_above():
    af = airframes.default()
    stopped = RpmSchedule((0.0,), ((0.0,) * 6,))
    weight = af.mass * 9.81
    for push, slides in ((0.5, False), (1.5, True)):
        res = simulate(af, 2.0, x0=_at_rest(), rpm_schedule=stopped, ground=0.0,
                       disturbance=np.array([push * 0.6 * weight, 0, 0, 0, 0, 0]))
        speed = res.states[-1, 7]
        if slides:
            # Coulomb friction mu m g against the push, and the body's linear drag b v
            b = af.body_drag[0]
            expected = (push - 1) * 0.6 * weight / b * (1 - math.exp(-b * 2.0 / af.mass))
            assert speed == pytest.approx(expected, rel=0.02)
        else:
            assert abs(speed) < 0.02  # creeps at about push x slip_speed
    assert res.status in (ExitStatus.LANDED, ExitStatus.CRASHED)


def test_the_ground_without_contact_keeps_the_old_rule_and_a_long_step_is_refused():
    res = simulate(airframes.default(), 3.0, x0=_at_rest(0.5), rpm_schedule=RpmSchedule((0.0,), ((0.0,) * 6,)),
                   ground=Ground(height=0.0, contact=False))
    assert res.status is ExitStatus.CRASHED and "below the ground" in res.message
    with pytest.raises(InputError, match="dt = 0.005 s is too long for the ground contact"):
        simulate(airframes.default(), 1.0, dt=0.005, rpm_schedule=RpmSchedule((0.0,), ((0.0,) * 6,)), ground=0.0)


def test_the_compiled_loop_lands_as_the_python_loop_does():
    """The compiled closed loop switches between the plant with and without its ground terms as the Python loop
    does, and lands on the same states."""
    from controllers.geometric import GeometricController
    from mrctrl.references import Land

    af = airframes.default()
    ref = Land()
    runs = {}
    for loop in ("python", "compiled"):
        ctrl = GeometricController(af, ref)
        runs[loop] = simulate(af, ref.suggested_duration, x0=ref.initial_state(), controller=ctrl, ground=0.0,
                              loop=loop)
    assert runs["compiled"].loop == "compiled"
    assert runs["python"].status is runs["compiled"].status is ExitStatus.LANDED
    np.testing.assert_allclose(runs["compiled"].states, runs["python"].states, atol=1e-9)


def test_a_hover_until_the_cut_off_lasts_as_long_as_the_energy_integral_predicts():
    from controllers.geometric import GeometricController
    from mrctrl.battery import Battery
    from mrctrl.references import Hover

    af = airframes.default()
    battery = Battery(capacity=0.1)  # a 20 s flight
    ref = Hover()
    res = simulate(af, 40.0, x0=ref.initial_state(), controller=GeometricController(af, ref),
                   plant=PlantModel(name="battery", battery=battery))
    assert res.status is ExitStatus.BATTERY_EMPTY and "battery_empty" in res.message
    from mrctrl.outcome import Outcome, exit_code, run_outcome

    assert run_outcome(res)[0] is Outcome.BATTERY_EMPTY and exit_code(Outcome.BATTERY_EMPTY) == 4
    b, d, weight = af.thrust_coefficient, af.drag_coefficient, af.mass * 9.81
    hover_power = 6 * d * (weight / (6 * b)) ** 1.5  # W, at the nominal voltage
    assert res.t[-1] == pytest.approx(battery.hover_endurance(hover_power), rel=0.01)
    assert res.battery_voltage[-1] <= battery.cutoff_voltage < res.battery_voltage[-2]
    assert np.all(np.diff(res.state_of_charge) <= 0) and res.state_of_charge[0] == 1.0
    # the controller flew the sagging battery: its rotors spin faster at the end (thrust ~ (V / V_nom)^2 omega^2)
    at = [5000, res.t.size - 2]  # 5 s in, and the end
    scale = (res.battery_voltage[at] / battery.nominal_voltage) ** 2
    omega2 = res.omega_squared[at].mean(axis=1)
    np.testing.assert_allclose(scale * omega2 * 6 * b, weight, rtol=0.02)


def test_the_battery_table_round_trips_through_a_plant_file_and_refuses_bad_values(tmp_path):
    from mrctrl.battery import Battery
    from mrctrl.plant import load_plant, save_plant

    plant = PlantModel(name="b", battery=Battery(cells=6, capacity=4.5),
                       aerodynamics=RotorAerodynamics(rotor_drag=1e-4, translational_lift=3e-3,
                                                      parasitic_drag=(0.01, 0.01, 0.02), flapping=1e-6,
                                                      ground_effect=True))
    assert load_plant(save_plant(plant, tmp_path / "b.toml")) == plant
    assert not plant.model_ideal
    with pytest.raises(InputError, match="Battery.capacity"):
        Battery(capacity=0)
    with pytest.raises(InputError, match="Battery.voltage_curve"):
        Battery(voltage_curve=((0.0, 4.0), (1.0, 3.0)))
    (tmp_path / "bad.toml").write_text("[battery]\ncels = 4\n")
    with pytest.raises(InputError, match=r"unknown key\(s\) \['cels'\] in \[battery\].*cells"):
        load_plant(tmp_path / "bad.toml")


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["ideal", "realistic"])
@pytest.mark.parametrize("trajectory", ["land", "takeoff", "mission"])
def test_every_controller_lands_takes_off_and_flies_the_mission(trajectory, plant):
    """No per-vehicle tuning: the defaults of the three controllers land softly (``landed``), take off to 1 m
    (``completed``, in the air) and fly take-off, figure-eight and landing (``landed``)."""
    from controllers.tracking import TrackingScenario, run_scenario
    from controllers.tracking.ground_paper import touchdown_speed

    for controller in ("se3", "lqr", "mpc"):
        res = run_scenario(TrackingScenario(trajectory=trajectory, controller=controller, plant=plant, seed=0))
        m = res.metrics
        assert m.outcome == ("completed" if trajectory == "takeoff" else "landed"), (controller, m.outcome_reason)
        assert m.max_position_error < 0.1, controller  # 5 cm of it is the landing's aim below the ground
        if trajectory != "takeoff":
            assert 0 <= touchdown_speed(res) < 0.3, controller
            assert res.simulation.states[-1, 2] == pytest.approx(0.0, abs=1e-3)  # at rest on the ground at z = 0
        else:
            assert res.simulation.states[-1, 2] == pytest.approx(1.0, abs=0.05)


def test_mrctrl_track_land_exits_0_and_says_landed(tmp_path, capsys):
    import json

    from mrctrl.cli import main

    assert main(["track", "--trajectory", "land", "--controller", "lqr", "--plant", "realistic", "--out",
                 str(tmp_path / "land"), "--quiet"]) == 0
    metrics = json.loads((tmp_path / "land" / "metrics.json").read_text())
    assert metrics["outcome"] == "landed" and metrics["severity"] == "ok"


def test_a_tracking_scenario_takes_a_ground_with_its_own_touchdown_limits():
    from controllers.tracking import TrackingScenario, run_scenario

    strict = Ground(height=0.0, touchdown_vertical_speed=0.05)  # slower than the landing's touchdown
    res = run_scenario(TrackingScenario(trajectory="land", controller="se3", ground=strict))
    assert res.metrics.outcome == "crashed" and "limits 0.05 / 0.3 m/s" in res.metrics.outcome_reason
    assert TrackingScenario(trajectory="takeoff", ground=strict).ground_height() == 0.0
    assert TrackingScenario(trajectory="takeoff").ground_model() == Ground(height=0.0)
    assert TrackingScenario(trajectory="figure8").ground_model() == Ground(height=-1.0)
