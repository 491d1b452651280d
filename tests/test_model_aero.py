"""The rotor aerodynamics of the controllers' model (``build_model(af, rotor_aerodynamics=True)``, issue 19's
item 3) against the realistic plant's independent implementation (:func:`mrctrl.plant.plant_dynamics`), its
Jacobian against finite differences, and the NMPC and the observer that use it."""

from __future__ import annotations

import numpy as np
import pytest

from mrctrl import airframes
from mrctrl.errors import InputError
from mrctrl.model import build_model
from mrctrl.plant import MotorDynamics, PlantModel, parameter_vector, plant_dynamics
from mrctrl.propulsion import RotorAerodynamics
from mrctrl.trim import hover_trim

VEHICLES = {"hexa_tangential_20": airframes.default(tilt_deg=20, scheme="tangential"),
            "micro_quad": airframes.micro_quad()}


def _random_state(rng: np.random.Generator) -> np.ndarray:
    q = rng.standard_normal(4)
    return np.concatenate([rng.normal(0, 1, 3), q / np.linalg.norm(q), rng.normal(0, 3, 3), rng.normal(0, 2, 3)])


@pytest.mark.parametrize("label", sorted(VEHICLES))
def test_the_model_with_rotor_aerodynamics_equals_the_realistic_plants_terms(label):
    af = VEHICLES[label]
    model = build_model(af, rotor_aerodynamics=True)
    nominal = af.nominal_rotor_aerodynamics()
    assert (model.rotor_aerodynamics.rotor_drag, model.rotor_aerodynamics.inflow) == (nominal.rotor_drag,
                                                                                      nominal.inflow)
    assert not model.rotor_aerodynamics.ideal and model.rotor_aerodynamics.translational_lift is None
    plant = PlantModel(name="aero", motors=MotorDynamics(), aerodynamics=model.rotor_aerodynamics)
    f = plant_dynamics(af.n_rotors, motors=False, aerodynamics=True, slew=False)
    p = parameter_vector(plant.vehicle(af, 0), plant)
    plain = build_model(af)
    rng = np.random.default_rng(5)
    u0 = hover_trim(af).omega_squared
    worst, effect = 0.0, 0.0
    for _ in range(50):
        x = _random_state(rng)
        u = u0 * rng.uniform(0.3, 1.7, af.n_rotors)
        wind, dist = rng.normal(0, 4, 3), rng.normal(0, 0.1, 6)
        mine = np.asarray(model.dynamics_quaternion(x, u, wind, dist)).ravel()
        theirs = np.asarray(f(x, u, wind, dist, p)).ravel()
        worst = max(worst, float(np.max(np.abs(mine - theirs)) / (1 + np.max(np.abs(theirs)))))
        effect = max(effect, float(np.max(np.abs(mine - np.asarray(plain.dynamics_quaternion(x, u, wind, dist))))))
    assert worst < 1e-12
    assert effect > 1e-2  # the terms are there: the plain model differs by more than round-off


def test_the_aerodynamic_jacobian_matches_finite_differences():
    af = VEHICLES["hexa_tangential_20"]
    model = build_model(af, rotor_aerodynamics=True)
    rng = np.random.default_rng(2)
    x = np.concatenate([rng.normal(0, 1, 3), rng.normal(0, 0.3, 3), rng.normal(0, 3, 3), rng.normal(0, 1, 3)])
    u = hover_trim(af).omega_squared * 1.1
    wind, dist = np.array([3.0, -1.0, 0.5]), np.zeros(6)
    A, B = (np.asarray(m) for m in model.linearization(x, u, wind, dist))
    f0 = lambda xx, uu: np.asarray(model.dynamics(xx, uu, wind, dist)).ravel()  # noqa: E731
    for j in range(12):
        h = 1e-6 * max(1.0, abs(x[j]))
        e = np.zeros(12)
        e[j] = h
        np.testing.assert_allclose(A[:, j], (f0(x + e, u) - f0(x - e, u)) / (2 * h), rtol=1e-5, atol=1e-6)
    for j in range(af.n_rotors):
        h = 1e-3 * u[j]
        e = np.zeros(af.n_rotors)
        e[j] = h
        np.testing.assert_allclose(B[:, j], (f0(x, u + e) - f0(x, u - e)) / (2 * h), rtol=1e-5, atol=1e-12)


def test_a_vehicle_with_ideal_aerodynamics_gets_the_plain_model_and_bad_flags_are_refused():
    af = airframes.default().replace(rotor_aerodynamics=RotorAerodynamics())
    assert build_model(af, rotor_aerodynamics=True).rotor_aerodynamics == RotorAerodynamics()
    x, u = np.zeros(12), hover_trim(af).omega_squared
    np.testing.assert_array_equal(np.asarray(build_model(af, rotor_aerodynamics=True).dynamics(x, u, [3, 0, 0], 0)),
                                  np.asarray(build_model(af).dynamics(x, u, [3, 0, 0], 0)))
    with pytest.raises(InputError, match="rotor_aerodynamics must be True or False"):
        build_model(af, rotor_aerodynamics="yes")


def test_the_observer_with_rotor_aerodynamics_leaves_nothing_of_the_rotor_drag_to_estimate():
    """Open loop at the hover command, flying at 4 m/s in still air, on a plant whose only effect is the rotor
    drag and inflow: the plain observer estimates the rotor drag (a force against the motion), the one with the
    model's rotor aerodynamics next to nothing."""
    from controllers.observer import DisturbanceObserver
    from mrctrl.simulation import RpmSchedule, simulate

    af = VEHICLES["hexa_tangential_20"]
    rpm = tuple(float(r) for r in hover_trim(af).rpm)
    nominal = af.nominal_rotor_aerodynamics()
    plant = PlantModel(name="aero", motors=MotorDynamics(),
                       aerodynamics=RotorAerodynamics(rotor_drag=nominal.rotor_drag, inflow=nominal.inflow))
    x0 = np.zeros(13)
    x0[3], x0[7] = 1.0, 4.0
    sim = simulate(af, 1.0, x0=x0, rpm_schedule=RpmSchedule((0.0,), (rpm,)), plant=plant)
    u = hover_trim(af).omega_squared
    plain, aero = DisturbanceObserver(af, 0.01), DisturbanceObserver(af, 0.01, rotor_aerodynamics=True)
    assert aero.rotor_aerodynamics and not plain.rotor_aerodynamics
    for k in range(0, sim.t.size, 10):
        for obs in (plain, aero):
            obs.update(sim.t[k], sim.states[k], u)
    v = float(np.linalg.norm(sim.states[-1, 7:10]))
    k_d = af.nominal_rotor_aerodynamics().rotor_drag
    rotor_drag = k_d * float(np.sum(np.sqrt(u))) * v  # N, each rotor's in-plane drag at about v (tilt aside)
    assert rotor_drag > 0.02 * af.weight  # there is something to estimate
    assert plain.estimate[0] == pytest.approx(-rotor_drag, rel=0.15)
    assert np.linalg.norm(aero.estimate[:3]) < 0.05 * rotor_drag


def test_the_nmpc_with_the_rotor_aerodynamics_tracks_a_plant_with_them_better():
    """The tangential design on a plant whose only departure from the paper's model is the rotor drag and
    inflow, figure-eight in still air: predicting them (and estimating only the rest) cuts the error by more
    than half (measured 0.070 -> 0.020 cm RMSE)."""
    from controllers.tracking import TrackingScenario, run_scenario

    af = VEHICLES["hexa_tangential_20"]
    nominal = af.nominal_rotor_aerodynamics()
    plant = PlantModel(name="aero", motors=MotorDynamics(),
                       aerodynamics=RotorAerodynamics(rotor_drag=nominal.rotor_drag, inflow=nominal.inflow))
    rmse = {}
    for aero in (False, True):
        res = run_scenario(TrackingScenario(trajectory="figure8", controller="mpc", airframe=af, plant=plant,
                                            rotor_aerodynamics=aero, duration=8.0))
        assert res.metrics.outcome == "completed"
        rmse[aero] = res.metrics.position_rmse
    assert rmse[True] < 0.5 * rmse[False]
    with pytest.raises(InputError, match="rotor_aerodynamics must be True or False"):
        TrackingScenario(rotor_aerodynamics=1)
