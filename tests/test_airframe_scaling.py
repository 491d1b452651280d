"""Defaults that scale with the airframe: nominal propulsion parameters on the airframe (file, info), the
realistic plant flying them, the scaling rules of mrctrl.propulsion, Bryson-scaled LQR weights, observer
bandwidths from the motor time constant, and the zoo of vehicles flying with no per-vehicle tuning."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.lqr import LQRController, LQRWeights
from controllers.observer import DisturbanceObserver, ObserverConfig
from controllers.tracking import TrackingScenario, run_scenario
from mrctrl import airframes
from mrctrl.airframe_io import airframe_from_dict, airframe_to_dict, load_airframe, save_airframe
from mrctrl.errors import AirframeError, InputError
from mrctrl.plant import REALISTIC, PlantModel, load_plant, save_plant
from mrctrl.propulsion import (
    INFLOW_FACTOR,
    ROTOR_DRAG_FACTOR,
    MotorDynamics,
    RotorAerodynamics,
    estimated_rotor_radius,
    scaled_rotor_aerodynamics,
)

ZOO = airframes.zoo()


def test_rotor_drag_scaling_reproduces_both_vehicles_it_was_derived_from():
    """k = c b / R: the Crazyflie's identified k_d (RotorPy) and the default hexarotor's within 5 %."""
    cf = scaled_rotor_aerodynamics(2.3e-8, 0.023)
    assert cf.rotor_drag == pytest.approx(1.025e-6, rel=0.05)
    radius = estimated_rotor_radius(airframes.default().positions)
    hexa = scaled_rotor_aerodynamics(airframes.THRUST_COEFFICIENT, radius)
    assert hexa.rotor_drag == pytest.approx(2.5e-4, rel=0.05)
    # the inflow factor sits between the two vehicles' own values (0.76 and 1.78)
    assert 7.55e-7 * 0.023 / 2.3e-8 < INFLOW_FACTOR < 4.5e-4 * 0.12375 / 3.13e-5
    assert ROTOR_DRAG_FACTOR == 1.0
    with pytest.raises(InputError, match="rotor_radius"):
        scaled_rotor_aerodynamics(1e-5, 0.0)


def test_estimated_rotor_radius_keeps_propellers_apart():
    for af in ZOO.values():
        r = estimated_rotor_radius(af.positions)
        pos = af.positions
        gaps = [np.linalg.norm(pos[:, i] - pos[:, j]) for i in range(af.n_rotors) for j in range(i)]
        assert 2 * r < min(gaps)  # no overlap
        assert 2 * r > 0.8 * min(gaps)  # but not a toy propeller
    assert estimated_rotor_radius(airframes.default().positions) == pytest.approx(0.124, abs=1e-3)


def test_propulsion_belongs_to_the_airframe_file_and_round_trips(tmp_path):
    for label, af in ZOO.items():
        path = save_airframe(af, tmp_path / f"{label}.toml")
        assert load_airframe(path) == af
    d = airframe_to_dict(airframes.micro_quad())
    assert d["motor"] == {"time_constant_up": 0.072, "time_constant_down": 0.072}
    assert d["rotor_aerodynamics"] == {"rotor_drag": 1.025e-6, "inflow": 7.55e-7}
    d["motor"] = {"time_constant_up": 0.05}
    with pytest.raises(AirframeError, match=r"\[motor\].*time_constant_up and time_constant_down"):
        airframe_from_dict(d, "cf.toml")
    d["motor"] = {"tau": 0.05}
    with pytest.raises(AirframeError, match=r"unknown \[motor\] key\(s\) \['tau'\]"):
        airframe_from_dict(d, "cf.toml")
    d["motor"] = 0.05
    with pytest.raises(AirframeError, match=r"\[motor\] must be a table"):
        airframe_from_dict(d, "cf.toml")
    with pytest.raises(AirframeError, match="rotor_radius"):
        airframes.default(rotor_radius=-0.1)
    with pytest.raises(AirframeError, match="Airframe.motor must be"):
        airframes.default(motor=0.03)


def test_describe_names_the_motor_and_the_rotor_aerodynamics():
    text = airframes.micro_quad().describe()
    assert "motor time constants: 72 ms up, 72 ms down" in text
    assert "rotor drag k_d = 1.025e-06 kg/rad" in text
    scaled = airframes.heavy_octo().describe()
    assert "(scaled from b and rotor radius 190 mm)" in scaled
    assert "motor dynamics: not given" in airframes.default(motor=None).describe()


def test_an_override_of_the_propeller_drops_the_presets_rotor_aerodynamics():
    assert airframes.quad_x().rotor_aerodynamics == RotorAerodynamics(2.5e-4, 4.5e-4)
    small = airframes.quad_x(thrust_coefficient=1e-6, arm_length=0.1)
    assert small.rotor_aerodynamics is None
    assert small.nominal_rotor_aerodynamics().rotor_drag == pytest.approx(1e-6 / small.propeller_radius)


def test_realistic_plant_flies_the_airframes_own_propulsion_scaled_to_the_vehicle():
    micro = REALISTIC.for_airframe(airframes.micro_quad())
    assert micro.motors == MotorDynamics(0.072, 0.072)
    aero = micro.aerodynamics
    assert (aero.rotor_drag, aero.inflow) == (1.025e-6, 7.55e-7)  # not the hexarotor's 2.5e-4 (244 x)
    # the effects the preset does not give are scaled to the vehicle (mrctrl.propulsion)
    assert aero.translational_lift == pytest.approx(6.09 * 2.3e-8 / 0.023**2, rel=1e-12)
    assert aero.parasitic_drag == pytest.approx((0.173 * 0.043**2, 0.173 * 0.043**2, 0.346 * 0.043**2), rel=1e-12)
    assert aero.ground_effect is True
    assert micro.dispersion.cog_offset == pytest.approx((0.043 * 0.005 / 0.275, 0.043 * 0.005 / 0.275,
                                                         0.043 * 0.010 / 0.275))
    hexa = REALISTIC.for_airframe(airframes.default())  # the values the preset carried before, exactly
    assert hexa.motors == MotorDynamics(0.030, 0.060)
    assert (hexa.aerodynamics.rotor_drag, hexa.aerodynamics.inflow) == (2.5e-4, 4.5e-4)
    weight = airframes.default().weight
    lift_5 = 6 * hexa.aerodynamics.translational_lift * 5.0**2  # six rotors at 5 m/s in-plane
    assert 0.07 < lift_5 / weight < 0.08  # as the Hummingbird's 6.9 % (issue: RotorPy's k_h)
    assert hexa.aerodynamics.parasitic_drag[0] * 10.0**2 == pytest.approx(1.31, abs=0.01)  # N at 10 m/s
    assert hexa.dispersion.cog_offset == pytest.approx((0.005, 0.005, 0.010), abs=1e-15)
    assert REALISTIC.for_airframe(airframes.heavy_octo()).aerodynamics.rotor_drag == pytest.approx(3.65e-5 / 0.19)
    with pytest.raises(InputError, match="airframe 'nomotor' gives none.*does not scale"):
        REALISTIC.for_airframe(airframes.default(motor=None, name="nomotor"))
    with pytest.raises(InputError, match="TrackingScenario.plant: .*gives none"):
        TrackingScenario(plant="realistic", airframe=airframes.default(motor=None))
    own = PlantModel(name="own", motors=MotorDynamics(0.05, 0.1))  # a plant with its own motors needs none
    assert own.for_airframe(airframes.default(motor=None)) is own


def test_plant_file_says_airframe_for_the_airframes_values(tmp_path):
    path = save_plant(REALISTIC, tmp_path / "realistic.toml")
    text = path.read_text()
    assert 'motors = "airframe"' in text and 'aerodynamics = "airframe"' in text
    assert load_plant(path) == REALISTIC
    bad = tmp_path / "bad.toml"
    bad.write_text('motors = "nominal"\n')
    with pytest.raises(InputError, match=r'\[motors\] must be a table or "airframe"'):
        load_plant(bad)
    with pytest.raises(InputError, match="needs plant.for_airframe"):
        from mrctrl.plant import parameter_vector

        parameter_vector(REALISTIC.vehicle(airframes.default(), 0), REALISTIC)


def test_lqr_torque_weight_is_bryson_on_angular_acceleration():
    """R on the torque is J^-T W J^-1: the same closed-loop attitude dynamics on every vehicle."""
    w = LQRWeights()
    for af in ZOO.values():
        R = w.input_matrix(af)
        J = af.inertia_matrix
        np.testing.assert_allclose(J.T @ R[3:6, 3:6] @ J, np.diag(w.torque), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(np.diag(R[0:3, 0:3]) * af.weight**2, w.force, rtol=1e-12)
    hexa = airframes.default()
    # its attitude poles equal the micro quadrotor's: the law is vehicle independent in these units
    poles = {}
    for label in ("micro_quad", "hexa_flat"):
        c = LQRController(ZOO[label], observer=False)
        att = [3, 4, 9, 10]  # roll, pitch and their rates
        Acl = (c.A - c.B @ c.K)[np.ix_(att, att)]
        poles[label] = np.sort_complex(np.linalg.eigvals(Acl))
    np.testing.assert_allclose(poles["micro_quad"], poles["hexa_flat"], rtol=0.05)
    # at the documented stiffness (LQRWeights): 14 and 22 rad/s, bounded by the motor lag the LQR does not model
    np.testing.assert_allclose(np.sort(np.abs(poles["hexa_flat"])), [13.9, 13.9, 21.75, 21.75], rtol=0.01)
    with pytest.raises(InputError, match="needs the Airframe"):
        w.input_matrix(hexa.weight)


def test_observer_bandwidths_and_clamps_follow_the_airframe():
    slow = DisturbanceObserver(airframes.micro_quad(), 0.01)
    assert slow.force_time_constant == pytest.approx(4 * 0.072)
    assert slow.torque_time_constant == pytest.approx(8 * 0.072)
    assert slow._max_torque < 0.02  # its rotors give ~0.01 N m, not the 2 N m of a fixed clamp
    hexa = DisturbanceObserver(airframes.default(), 0.01)
    assert (hexa.force_time_constant, hexa.torque_time_constant) == (0.25, 0.5)  # as before on the hexarotor
    given = DisturbanceObserver(airframes.micro_quad(), 0.01, ObserverConfig(force_time_constant=0.1))
    assert given.force_time_constant == 0.1


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["lqr", "se3", "mpc"])
def test_zoo_flies_with_airframe_defaults_in_a_steady_wind(controller):
    """No per-vehicle tuning: the 30 g quadrotor, a 2 kg quad X, the hexarotor flat/tangential/radial and the
    8 kg octorotor complete the figure-eight in a steady 3 m/s wind on the ideal plant, with the position error
    under 0.2 m after the first second (issue 19)."""
    for label, af in ZOO.items():
        res = run_scenario(TrackingScenario(trajectory="figure8", duration=6.0, gust="steady:3,0,0",
                                            controller=controller, airframe=af))
        err = np.asarray(res.position_error)  # |p - p_ref| on the plant grid [m]
        late = float(err[res.simulation.t >= 1.0].max())
        assert res.metrics.outcome == "completed", (label, res.metrics.outcome_reason)
        assert late < 0.2, (label, late)


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["lqr", "se3", "mpc"])
@pytest.mark.parametrize("plant", ["motors", "realistic"])
def test_zoo_flies_the_airframes_own_motor_lag_and_the_realistic_plant(controller, plant):
    """The same with the airframe's motor lag in the plant (72 ms on the micro quadrotor, 50/100 ms on the
    octorotor), and on the realistic plant (dispersion, rotor aerodynamics, late noisy sensors) with its seed 1:
    the seed on which the LQR's earlier defaults lost the 30 g quadrotor (1.7 m).

    Some runs are honestly degraded, not completed (issue 21, item 2), and the vehicle is still held: the paper's
    radial 20 deg hexarotor in the 3 m/s wind on the realistic plant holds the figure-eight (2-3 cm RMSE) only
    with a rotor at a speed limit 87-97 % of the time (rotors 3 and 4 at the top 40 % of it), and SE(3) and the
    LQR swing its speeds at 5-6 omega_max/s RMS; the LQR swings the 8 kg octorotor's slow rotors at 3.7
    omega_max/s, 3.7 Hz (its limit with 100 ms motors is 3.3). A degraded run may only be so for its actuators
    (saturation, activity), never for fallbacks."""
    plant_model = PlantModel(name="motors", motors=None) if plant == "motors" else plant
    for label, af in ZOO.items():
        res = run_scenario(TrackingScenario(trajectory="figure8", duration=6.0, gust="steady:3,0,0", seed=1,
                                            controller=controller, airframe=af, plant=plant_model))
        err = np.asarray(res.position_error)  # |p - p_ref| on the plant grid [m]
        m = res.metrics
        if label == "hexa_radial_20" and plant == "realistic":
            assert m.outcome == "degraded" and m.saturation_fraction > 0.75, (label, m.outcome_reason)
        if m.outcome == "degraded":
            assert plant == "realistic" and "fell back" not in m.outcome_reason and (
                "at a speed limit" in m.outcome_reason or "limit cycle" in m.outcome_reason), (label, m.outcome_reason)
        else:
            assert m.outcome == "completed", (label, m.outcome_reason)
        assert float(err[res.simulation.t >= 1.0].max()) < 0.2, label


def test_px4_export_and_import_keep_the_nominal_propulsion(tmp_path):
    from mrctrl.px4 import airframe_from_px4, write_px4_params

    for label, af in ZOO.items():
        path = write_px4_params(af, tmp_path / f"{label}.params")
        back = airframe_from_px4(path)
        assert (back.motor, back.rotor_aerodynamics, back.rotor_radius) == \
            (af.motor, af.rotor_aerodynamics, af.rotor_radius), label
    text = (tmp_path / "micro_quad.params").read_text()
    bad = text.replace('"time_constant_up": 0.072', '"time_constant_up": -1')
    (tmp_path / "bad.params").write_text(bad)
    with pytest.raises(AirframeError, match=r"mrctrl.motor: MotorDynamics.time_constant_up"):
        airframe_from_px4(tmp_path / "bad.params")
