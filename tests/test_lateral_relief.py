"""The full-pose law's lateral relief (:func:`controllers.targets.relieved_attitude`): a fully actuated vehicle
keeps its attitude while the rotors can give the lateral force, and tilts for the rest when they cannot (a
strong wind's rotor drag on the 20 deg tangential Hexa X, whose lateral force at level attitude is 18 % of
the weight). Without it the SE(3) and LQR controllers were blown away or crashed on the realistic plant."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from controllers.geometric import GeometricController, GeometricGains
from controllers.lqr import LQRController
from controllers.targets import TargetGenerator, relieved_attitude
from mrctrl import airframes
from mrctrl.capability import capability
from mrctrl.conventions import quaternion_state_to_euler_state, rotate, rotation_matrix
from mrctrl.errors import InputError
from mrctrl.plant import REALISTIC, PlantModel
from mrctrl.references import Hover
from mrctrl.simulation import ExitStatus, simulate
from mrctrl.wind import parse_wind_spec

TANGENTIAL = airframes.default(tilt_deg=20, scheme="tangential")
MAX_TILT = math.radians(45)

forces = st.tuples(st.floats(-30, 30), st.floats(-30, 30), st.floats(2.5, 60))
attitudes = st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-math.pi, math.pi))


def _lateral(euler, force):
    fb = rotate(np.atleast_2d(euler), np.atleast_2d(force), transpose=True)[0]
    return math.hypot(fb[0], fb[1]), fb


@given(forces, attitudes, st.floats(0.5, 20))
def test_below_the_limit_the_attitude_is_the_reference(force, euler, limit):
    lateral, _ = _lateral(euler, force)
    out = relieved_attitude(np.array([euler]), np.array([force]), limit, MAX_TILT)[0]
    if lateral <= limit:
        np.testing.assert_allclose(rotation_matrix(*out), rotation_matrix(*euler), atol=1e-12)


@given(forces, st.floats(-math.pi, math.pi), st.floats(0.5, 20))
def test_above_the_limit_the_lateral_part_in_the_tilted_attitude_is_the_limit(force, yaw, limit):
    """The analytic property the tilt angle is solved for (level reference, tilt below max_tilt), and the
    vertical part grows by what the lateral part lost: |f| is kept."""
    euler = (0.0, 0.0, yaw)
    lateral, _ = _lateral(euler, force)
    out = relieved_attitude(np.array([euler]), np.array([force]), limit, MAX_TILT)[0]
    after, fb = _lateral(out, force)
    norm = math.sqrt(lateral**2 + force[2] ** 2)
    theta = math.atan2(lateral, force[2]) - math.asin(min(1.0, limit / norm))
    if lateral > limit and theta < MAX_TILT - 1e-9:
        assert after == pytest.approx(limit, rel=1e-9, abs=1e-9)
        assert np.linalg.norm(fb) == pytest.approx(norm, rel=1e-12)
        assert out[2] == pytest.approx(yaw, abs=1e-9)
        # the body Z axis tilted toward the demand, by theta
        z = rotation_matrix(*out)[:, 2]
        assert math.atan2(math.hypot(z[0], z[1]), z[2]) == pytest.approx(theta, abs=1e-9)
        assert np.dot(z[:2], force[:2]) > 0
    elif lateral > limit:  # capped: tilted by max_tilt, more lateral force than the limit left
        z = rotation_matrix(*out)[:, 2]
        assert math.atan2(math.hypot(z[0], z[1]), z[2]) == pytest.approx(MAX_TILT, abs=1e-9)
        assert after > limit


@given(forces, attitudes, st.floats(0.5, 20))
def test_the_casadi_form_is_the_numpy_form(force, euler, limit):
    e, f = ca.SX.sym("e", 1, 3), ca.SX.sym("f", 1, 3)
    fn = ca.Function("relief", [e, f], [relieved_attitude(e, f, limit, MAX_TILT)])
    np.testing.assert_allclose(np.array(fn(np.array([euler]), np.array([force]))).ravel(),
                               relieved_attitude(np.array([euler]), np.array([force]), limit, MAX_TILT)[0],
                               atol=1e-12)


def test_the_tilt_is_continuous_in_the_demand():
    limit = 4.0
    lateral = np.linspace(3.0, 8.0, 2001)
    f = np.column_stack([lateral, np.zeros_like(lateral), np.full_like(lateral, 25.0)])
    out = relieved_attitude(np.zeros((lateral.size, 3)), f, limit, MAX_TILT)
    assert np.all(out[lateral <= limit, 1] == 0.0) and np.all(out[lateral > limit, 1] > 0.0)
    assert np.max(np.abs(np.diff(out[:, 1]))) < 1e-3  # no jump at the limit (steps of 2.5 mN)


def test_limits_come_from_the_capability_core_and_are_validated():
    lateral_force = capability(TANGENTIAL).lateral_force
    assert GeometricController(TANGENTIAL).lateral_limit == pytest.approx(0.8 * lateral_force)
    assert LQRController(TANGENTIAL)._target.lateral_limit == pytest.approx(0.8 * lateral_force)
    assert LQRController(airframes.default())._target.lateral_limit == math.inf  # thrust vectoring: unused
    for bad in (0.0, -1.0, math.nan, True, "0.8"):
        with pytest.raises(InputError, match="lateral_force_share"):
            GeometricGains(lateral_force_share=bad)
        with pytest.raises(InputError, match="lateral_force_share"):
            LQRController(TANGENTIAL, lateral_force_share=bad)
    with pytest.raises(InputError, match="lateral_limit"):
        TargetGenerator(TANGENTIAL, 0.05, lateral_limit=-2.0)


def test_without_a_lateral_demand_the_targets_are_unchanged():
    """Level hover in still air: the relieved targets are the reference, bit for bit."""
    refs = np.zeros((5, 12))
    refs[:, 5] = 0.3
    acc = np.zeros((5, 3))
    plain = TargetGenerator(TANGENTIAL, 0.05)
    relieved = TargetGenerator(TANGENTIAL, 0.05, lateral_limit=3.0)
    for a, b in zip(plain.wrench_targets(refs, acc, np.zeros(6)), relieved.wrench_targets(refs, acc, np.zeros(6)),
                    strict=True):
        np.testing.assert_allclose(a, b, atol=1e-15)


@pytest.mark.parametrize("kind", ["se3", "lqr"])
@pytest.mark.parametrize("wind", ["steady:10,0,0", "steady:0,10,0"])
def test_a_wind_whose_rotor_drag_exceeds_the_lateral_authority_is_held_by_tilting(kind, wind):
    """Hover of the 20 deg tangential Hexa X in a 10 m/s wind on a plant with RotorPy-type rotor drag: the
    drag (~5.5 N) is more than the 4.5 N the rotors give sideways at level attitude. The pure full-pose law
    (share = inf) saturates and drifts off by metres (SE(3)) or most of a metre (LQR); with the relief the
    vehicle tilts into the wind and holds its position to a millimetre."""
    plant = PlantModel(name="rotor-drag", aerodynamics=REALISTIC.aerodynamics)
    final = {}
    for share in (math.inf, 0.8):
        if kind == "se3":
            ctrl = GeometricController(TANGENTIAL, Hover(), gains=GeometricGains(lateral_force_share=share))
        else:
            ctrl = LQRController(TANGENTIAL, Hover(), lateral_force_share=share)
        res = simulate(TANGENTIAL, 4.0, controller=ctrl, wind=parse_wind_spec(wind, 0), plant=plant)
        assert res.status is ExitStatus.COMPLETED
        assert np.all(np.isfinite(res.omega_squared))
        final[share] = float(np.linalg.norm(res.states[-1, 0:3]))
        if share != math.inf:
            tilt = math.degrees(math.acos(rotation_matrix(*_euler(res.states[-1]))[2, 2]))
            assert 3.0 < tilt < 45.0
    assert final[math.inf] > 0.3
    assert final[0.8] < 5e-3


def _euler(state):
    return quaternion_state_to_euler_state(state)[3:6]


@pytest.mark.parametrize("kind", ["se3", "lqr"])
def test_the_compiled_loop_applies_the_same_relief(kind):
    """The compiled closed loop (the law as one CasADi Function) tilts exactly as the Python step does."""
    plant = PlantModel(name="rotor-drag", aerodynamics=REALISTIC.aerodynamics)
    runs = {}
    for loop in ("python", "compiled"):
        ctrl = GeometricController(TANGENTIAL, Hover()) if kind == "se3" else LQRController(TANGENTIAL, Hover())
        runs[loop] = simulate(TANGENTIAL, 2.0, controller=ctrl, wind=parse_wind_spec("steady:8,6,0", 0),
                              plant=plant, loop=loop)
    a, b = runs["python"], runs["compiled"]
    assert a.loop == "python" and b.loop == "compiled"
    tilt = np.degrees(np.arccos(np.clip(1 - 2 * (a.states[:, 4] ** 2 + a.states[:, 5] ** 2), -1, 1)))
    assert tilt.max() > 3.0  # the relief acted
    scale = np.maximum(np.abs(a.states).max(axis=0), 1e-3)
    assert np.max(np.abs(a.states - b.states) / scale) < 1e-9
    assert np.max(np.abs(a.omega_squared - b.omega_squared)) < 1e-9 * TANGENTIAL.omega_max**2


def test_the_nmpc_targets_tilt_too_and_make_its_hover_offset_free():
    """The NMPC's targets use the same rule (MPCConfig.lateral_force_share): with level targets the 10 m/s
    wind's rotor drag cannot be held at level attitude, the targets are infeasible and the MPC settles 7 mm
    off (3 cm with the position weight of 60-80 before); with the relief the targets tilt and the hover is
    offset-free."""
    from controllers.mpc import NMPC

    plant = PlantModel(name="rotor-drag", aerodynamics=REALISTIC.aerodynamics)
    final = {}
    for share in (None, 0.8):
        mpc = NMPC(TANGENTIAL, reference=Hover(), observer=True, lateral_force_share=share)
        res = simulate(TANGENTIAL, 4.0, controller=mpc, wind=parse_wind_spec("steady:10,0,0", 0), plant=plant)
        assert res.status is ExitStatus.COMPLETED
        final[share] = float(np.linalg.norm(res.states[-1, 0:3]))
    assert final[None] > 0.005
    assert final[0.8] < 1e-3


@pytest.mark.slow
def test_the_readme_figure_eight_is_lost_without_the_relief_and_flown_with_it():
    """The README's story ("Which effect matters"): the 20 deg tangential design on the realistic plant, figure-
    eight in moderate Dryden turbulence, seed 1 (the NMPC with the measured delay). Without the relief
    (``lateral_force_share = inf``) SE(3) crashes and the LQR's rotors sit at a limit most of the time, the NMPC
    saturates most of the time too; with the default relief all three complete within a few cm."""
    from controllers.tracking import TrackingScenario, run_scenario

    runs = {}
    for share in (0.8, math.inf):
        for kind in ("se3", "lqr", "mpc"):
            runs[share, kind] = run_scenario(TrackingScenario(
                trajectory="figure8", gust="dryden:moderate", seed=1, airframe=TANGENTIAL, plant="realistic",
                controller=kind, lateral_force_share=share, delay="measured" if kind == "mpc" else "none")).metrics
    for kind in ("se3", "lqr", "mpc"):
        assert runs[0.8, kind].outcome == "completed" and runs[0.8, kind].position_rmse < 0.04, kind
        assert runs[0.8, kind].saturation_fraction < 0.45, kind
    assert runs[math.inf, "se3"].outcome in ("crashed", "tracking_lost")
    assert runs[math.inf, "lqr"].outcome != "completed" and runs[math.inf, "lqr"].saturation_fraction > 0.75
    assert runs[math.inf, "lqr"].position_rmse > 5 * runs[0.8, "lqr"].position_rmse
    assert runs[math.inf, "mpc"].saturation_fraction > 1.5 * runs[0.8, "mpc"].saturation_fraction
    with pytest.raises(InputError, match="lateral_force_share"):
        TrackingScenario(lateral_force_share=0.0)
