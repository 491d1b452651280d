"""Flying through what the analysis certifies (issue 20): the post-failure trim every controller is built about,
the gain schedule, the failure detector, the loss modes of the plant."""

from __future__ import annotations

import control
import numpy as np
import pytest

from controllers.failure_detection import DetectorConfig, FailureDetector
from controllers.geometric import GeometricController
from controllers.lqr import LQRController
from controllers.mpc.nmpc import NMPC
from controllers.targets import TargetGenerator
from controllers.tracking import TrackingScenario, run_scenario
from controllers.tracking.failover import FailoverController
from controllers.tracking.metrics import detection_metrics, saturation_mask
from controllers.tracking.paper import stored_design
from mrctrl import airframes
from mrctrl.capability import HoverStatus, capability, static_hover
from mrctrl.conventions import N_EULER_STATES, compose_attitude, rotation_matrices, rotation_matrix
from mrctrl.errors import InputError, NoHoverError
from mrctrl.plant import RotorFailureEvent, get_plant, parse_fail_rotor
from mrctrl.propulsion import MotorDynamics
from mrctrl.references import Hover
from mrctrl.simulation import RpmSchedule, simulate

PNPNPN = stored_design()
"""The design ``mrctrl design --rotors 6 --max-tilt 30`` recommends: every single loss but motor 6's leaves a
tilted static hover strictly inside the limits."""


# ---------------------------------------------------------------------------------------------- the trim
def test_the_flight_trim_is_the_analysis_equilibrium_after_every_loss():
    study = capability(PNPNPN).rotor_failures
    assert [f.status for f in study] == [HoverStatus.TILTED] * 5 + [HoverStatus.NONE]
    for f in study[:5]:
        damaged = PNPNPN.with_failed_rotors([f.index])
        trim = capability(damaged).flight_trim
        hover = static_hover(damaged)
        np.testing.assert_allclose(trim.euler, hover.euler, atol=1e-12)
        assert trim.tilt_deg == pytest.approx(f.hover_tilt_deg, abs=1e-12) and trim.tilt_deg > 3.0
        np.testing.assert_allclose(trim.rpm, f.hover_rpm, rtol=1e-7, atol=1e-6)  # 5 rotors: the command is unique
        np.testing.assert_allclose(trim.thrust_axis, hover.force_body / damaged.weight, atol=1e-12)
        assert trim.status is HoverStatus.TILTED and not trim.level
        assert np.linalg.norm(trim.residual) < 1e-9 * damaged.weight
        # the trim attitude turns the hover force to the vertical
        np.testing.assert_allclose(trim.rotation @ trim.wrench_required[:3], [0, 0, damaged.weight], atol=1e-9)
    with pytest.raises(NoHoverError, match="no static equilibrium at any attitude"):
        capability(PNPNPN.with_failed_rotors([5])).flight_trim  # noqa: B018
    healthy = capability(airframes.default()).flight_trim
    assert healthy.level and healthy.status is HoverStatus.LEVEL and healthy.describe() == "level hover trim"
    flat = capability(airframes.default().with_failed_rotors([0])).flight_trim
    assert flat.level and flat.status is HoverStatus.MARGINAL  # level only with the opposite rotor stopped


def test_compose_attitude_is_the_product_of_the_rotations():
    rng = np.random.default_rng(3)
    euler = np.column_stack([rng.uniform(-0.5, 0.5, 20), rng.uniform(-0.5, 0.5, 20), rng.uniform(-9, 9, 20)])
    offset = rotation_matrix(0.1, -0.07, 0.0)
    out = compose_attitude(euler, offset)
    np.testing.assert_allclose(rotation_matrices(out), rotation_matrices(euler) @ offset, atol=1e-12)
    assert np.all(np.abs(out[:, 2] - euler[:, 2]) < np.pi)  # an unwrapped yaw stays on its branch


def test_every_controller_is_built_about_the_tilted_trim_and_holds_it_at_rest():
    damaged = PNPNPN.with_failed_rotors([0])
    trim = capability(damaged).flight_trim
    x = np.zeros(13)
    x[3:7] = [np.cos(0), 0, 0, 0]
    from mrctrl.conventions import euler_to_quaternion

    x[3:7] = euler_to_quaternion(trim.euler)
    lqr = LQRController(damaged, Hover(), observer=False)
    se3 = GeometricController(damaged, Hover(), observer=False)
    for c in (lqr, se3):
        assert not getattr(c, "full_pose", False) and getattr(c, "mode", "thrust_vectoring") == "thrust_vectoring"
        np.testing.assert_array_equal(c.hover_command, trim.omega_squared)
        out = c.step(0.0, x)
        np.testing.assert_allclose(out.wrench_command, trim.wrench_required, atol=1e-9 * damaged.weight)
        np.testing.assert_allclose(out.omega_squared, trim.omega_squared, rtol=1e-6, atol=1e-3)
    targets = TargetGenerator(damaged, 0.05)
    refs = np.zeros((3, N_EULER_STATES))
    states, wrench = targets.wrench_targets(refs, np.zeros((3, 3)), np.zeros(6))
    np.testing.assert_allclose(states[:, 3:6], np.tile(trim.euler, (3, 1)), atol=1e-12)
    np.testing.assert_allclose(wrench, np.tile(trim.wrench_required, (3, 1)), atol=1e-9)
    ocp = NMPC(damaged, solver="rti-dense", observer=None, compile=False).ocp
    np.testing.assert_array_equal(ocp.u_hover, trim.omega_squared)
    np.testing.assert_allclose(ocp.hover_state()[3:6], trim.euler, atol=1e-15)


def test_the_vectoring_lqr_is_the_lqr_with_the_lateral_force_columns_zeroed_when_level():
    """The thrust-axis basis generalises the old design exactly: level, ``B_w M`` is ``B_w`` without its
    lateral-force columns."""
    af = airframes.default()
    c = LQRController(af, Hover(), observer=False)
    assert not c.full_pose
    B_w = c.A.shape and c.B.copy()
    assert np.all(B_w[:, 0:2] == 0.0)
    K, _, _ = control.lqr(c.A, B_w, c.weights.state_matrix(), c.weights.input_matrix(af))
    np.testing.assert_allclose(c.K, np.asarray(K), rtol=1e-9, atol=1e-9 * np.abs(K).max())


def test_the_gain_schedule_has_one_entry_per_survivable_loss():
    sc = TrackingScenario(trajectory="hover", controller="lqr", airframe=PNPNPN, duration=1.0,
                          failure_detection="detect")
    fo = sc.build_controller(sc.reference())
    assert isinstance(fo, FailoverController) and isinstance(fo.detector, FailureDetector)
    assert sorted(fo.schedule) == [(0,), (1,), (2,), (3,), (4,)]  # motor 6's loss has no equilibrium
    gains = {k: c.K for k, c in fo.schedule.items()}
    for k, c in fo.schedule.items():
        assert c.airframe.failed_rotors == k
        np.testing.assert_allclose(c.trim.euler, static_hover(PNPNPN.with_failed_rotors(list(k))).euler, atol=1e-12)
    assert all(not np.allclose(gains[(0,)], g) for k, g in gains.items() if k != (0,))


# ---------------------------------------------------------------------------------------------- flights
@pytest.mark.parametrize("controller", ["lqr", "se3"])
def test_the_recommended_design_flies_through_a_loss_on_the_ideal_plant(controller):
    """Before the trim came from the analysis, SE(3) and the LQR crashed here (issue 20's table)."""
    sc = TrackingScenario(trajectory="hover", controller=controller, airframe=PNPNPN, duration=3.5,
                          gust="dryden:light", seed=4, failures=(parse_fail_rotor("1@1", detection_delay=0.05),))
    m = run_scenario(sc).metrics
    assert m.outcome == "completed", m.outcome_reason
    assert m.max_position_error < 0.15  # [m]
    assert m.saturation_fraction < 0.2  # the stopped rotor is not counted as saturated


@pytest.mark.slow
def test_the_detector_finds_the_loss_and_the_flight_completes_on_the_realistic_plant():
    sc = TrackingScenario(trajectory="hover", controller="se3", airframe=PNPNPN, duration=3.5, plant="realistic",
                          gust="dryden:moderate", seed=2, failure_detection="detect",
                          failures=(parse_fail_rotor("3@1.5"),))
    m = run_scenario(sc).metrics
    assert m.outcome == "completed", m.outcome_reason
    assert m.false_detections == 0 and 0.0 < m.detection_time <= 0.1
    assert m.max_position_error < 0.3


# ---------------------------------------------------------------------------------------------- detector
class _Hidden:
    """A controller without ``observe_telemetry``: the detector then has the wrench residual only."""

    def __init__(self, inner):
        self.inner, self.period = inner, inner.period

    def step(self, t, state):
        return self.inner.step(t, state)


def _detector_run(sensor_noise, failure=None, duration=2.0):
    sc = TrackingScenario(trajectory="hover", controller="se3", airframe=PNPNPN, duration=duration,
                          sensor_noise=sensor_noise, seed=1, failure_detection="detect",
                          failures=() if failure is None else (parse_fail_rotor(failure),))
    fo = sc.build_controller(sc.reference())
    sim = simulate(sc.airframe, duration, x0=sc.reference().initial_state(), controller=_Hidden(fo),
                   failures=sc.failures, seed=1, plant=sc.effective_plant())
    return fo, sim


def test_the_detector_threshold_comes_from_the_noise_statistics():
    quiet, _ = _detector_run(1e-4)
    noisy, _ = _detector_run(3e-3)
    assert quiet.detections == [] and noisy.detections == []  # no false alarm
    assert quiet.detector.wrench_threshold == pytest.approx(quiet.detector.wrench_floor)  # the floor rules
    assert noisy.detector.wrench_threshold > 1.5 * noisy.detector.wrench_floor  # the noise raised it
    assert noisy.detector.wrench_threshold == pytest.approx(
        noisy.detector.config.sigma_factor * np.sqrt(noisy.detector._ms))


@pytest.mark.parametrize("mode", ["", ":efficiency=0.3"])
def test_the_wrench_residual_alone_names_the_failed_rotor(mode):
    fo, sim = _detector_run(1e-3, f"2@1{mode}")
    (d,) = fo.detections
    assert (d.motor, d.source) == (2, "wrench") and 0.0 < d.time - 1.0 <= 0.1
    assert fo.switches and fo.switches[0][1] == (1,) and sim.status.value == "completed"


def test_detection_metrics_count_false_alarms():
    class D:
        def __init__(self, t, i):
            self.time, self.index = t, i

    fails = [RotorFailureEvent(2, 1.0)]
    assert detection_metrics([D(1.04, 1)], fails) == (pytest.approx(0.04), 0)
    assert detection_metrics([D(0.5, 1), D(1.1, 0)], fails) == (None, 2)  # too early, and the wrong rotor
    assert detection_metrics([D(0.5, 3)], [])[1] == 1
    with pytest.raises(InputError, match="sigma_factor"):
        DetectorConfig(sigma_factor=0)
    with pytest.raises(InputError, match="persistence"):
        DetectorConfig(persistence=0)


# ---------------------------------------------------------------------------------------------- loss modes
def _spinning(d: float = 0.0):
    """A vehicle without thrust (b = 0: free fall) and with rotor drag ``d``, its motors lagging."""
    af = airframes.default().replace(thrust_coefficient=1e-12, drag_coefficient=d, rotor_inertia=6e-4,
                                     motor=MotorDynamics(0.03, 0.06))
    plant = get_plant("ideal").replace(name="motors", motors=af.motor)  # no rotor aerodynamics
    return af, plant


def _angular_momentum(sim, af):
    """Body + rotor angular momentum in E [N m s]: R (J w + J_r sum(-PR_i omega_i n_i))."""
    from mrctrl.conventions import quaternion_to_rotation

    J, axes, spins = af.inertia_matrix, af.axes, af.spins
    out = []
    for q, w, om in zip(sim.quaternion, sim.rates, sim.rotor_speed, strict=True):
        h = J @ w - af.rotor_inertia * axes @ (spins * om)
        out.append(np.asarray(quaternion_to_rotation(q), dtype=float) @ h)
    return np.array(out)


def test_coast_down_passes_the_rotor_angular_momentum_to_the_body():
    af, plant = _spinning()
    schedule = RpmSchedule((0.0,), ((3000.0, 3000.0, 3000.0, 3000.0, 3000.0, 3000.0),))
    coast = simulate(af, 0.6, rpm_schedule=schedule, plant=plant, ground=None,
                     failures=(RotorFailureEvent(1, 0.1, None, "coast"),))
    H = _angular_momentum(coast, af)
    assert coast.rotor_speed[-1, 0] < 0.01 * coast.rotor_speed[0, 0]  # spun down (time constant 60 ms)
    assert np.linalg.norm(coast.rates[-1]) > 0.1  # the body took the momentum: it turns
    np.testing.assert_allclose(H, np.tile(H[0], (len(H), 1)), atol=1e-6 * af.rotor_inertia * 314)
    off = simulate(af, 0.6, rpm_schedule=schedule, plant=plant, ground=None,
                   failures=(RotorFailureEvent(1, 0.1, None, "off"),))
    lost = np.linalg.norm(_angular_momentum(off, af)[-1] - H[0])
    assert lost == pytest.approx(af.rotor_inertia * off.rotor_speed[0, 0], rel=1e-3)  # it left with the propeller


def test_stuck_and_efficiency_losses_shape_the_commands():
    af = airframes.default()
    rows = ((3000.0,) * 6, (3500.0,) * 6)
    schedule = RpmSchedule((0.0, 0.3), rows)
    stuck = simulate(af, 0.5, rpm_schedule=schedule, failures=(RotorFailureEvent(2, 0.2, None, "stuck"),))
    weak = simulate(af, 0.5, rpm_schedule=schedule, failures=(RotorFailureEvent(2, 0.2, None, "efficiency", 0.6),))
    late = stuck.t >= 0.3
    assert np.allclose(stuck.rpm[late, 1], 3000.0) and np.allclose(stuck.rpm[late, 0], 3500.0)
    np.testing.assert_allclose(weak.omega_squared[late, 1], 0.6 * weak.omega_squared[late, 0], rtol=1e-12)
    ideal_coast = simulate(af, 0.5, rpm_schedule=schedule, failures=(RotorFailureEvent(2, 0.2, None, "coast"),))
    k = int(round(0.26 / 1e-3))
    tau = af.motor.time_constant_down
    np.testing.assert_allclose(ideal_coast.omega_squared[k, 1],
                               ideal_coast.omega_squared[199, 1] * np.exp(-2 * 0.06 / tau), rtol=1e-9)
    with pytest.raises(InputError, match="coast"):
        simulate(af.replace(motor=None), 0.2, rpm_schedule=schedule,
                 failures=(RotorFailureEvent(2, 0.1, None, "coast"),))


@pytest.mark.parametrize(("spec", "match"), [
    ("1@2:melt", "the mode must be one of off, coast, stuck, efficiency"),
    ("1@2:efficiency", "give the share the motor still gives"),
    ("1@2:efficiency=1", r"efficiency must be in \(0, 1\)"),
    ("1@2:stuck=3", "takes no value"),
])
def test_loss_mode_spellings_are_checked(spec, match):
    with pytest.raises(InputError, match=match):
        parse_fail_rotor(spec)
    ev = parse_fail_rotor("3@1.5:efficiency=0.25")
    assert (ev.mode, ev.efficiency, ev.describe()) == ("efficiency", 0.25, "3@1.5:efficiency=0.25")


def test_a_failed_rotor_is_not_a_saturated_one():
    af = airframes.default()
    u = np.tile(capability(af).flight_trim.omega_squared, (4, 1))
    u[2:, 0] = 0.0
    failed = np.zeros_like(u, dtype=bool)
    failed[2:, 0] = True
    assert list(saturation_mask(u, af)) == [False, False, True, True]
    assert list(saturation_mask(u, af, failed)) == [False, False, False, False]


@pytest.mark.parametrize("controller", [LQRController, GeometricController])
def test_the_compiled_loop_flies_the_tilted_trim_as_the_python_loop(controller):
    """The thrust axis and the trim rotation are in the compiled law too (CasADi expressions)."""
    from mrctrl.references import get_reference

    damaged = PNPNPN.with_failed_rotors([0])
    ref = get_reference("circle")
    runs = [simulate(damaged, 1.0, x0=ref.initial_state(), controller=controller(damaged, ref), loop=loop)
            for loop in ("python", "compiled")]
    assert runs[1].loop == "compiled" and runs[0].status.value == runs[1].status.value == "completed"
    np.testing.assert_allclose(runs[1].position, runs[0].position, atol=1e-9)


def test_the_trim_transition_blends_from_level_to_the_trim():
    damaged = PNPNPN.with_failed_rotors([2])
    targets = TargetGenerator(damaged, 0.05)
    trim = capability(damaged).flight_trim
    targets.start_transition(1.0, 0.4)
    rot, axis = targets.trim.at(1.0)
    np.testing.assert_allclose(rot, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(axis, [0, 0, 1], atol=1e-12)
    half, _ = targets.trim.at(1.2)

    def angle(r):
        return np.arccos((np.trace(r) - 1) / 2)

    assert angle(half) == pytest.approx(angle(trim.rotation) / 2, rel=1e-9)  # smoothstep(1/2) = 1/2
    np.testing.assert_allclose(half @ half, trim.rotation, atol=1e-12)  # about the trim's own axis
    done, axis = targets.trim.at(1.4)
    np.testing.assert_allclose(done, trim.rotation, atol=1e-12)
    np.testing.assert_allclose(axis, trim.thrust_axis, atol=1e-12)
    with pytest.raises(InputError, match="duration >= 0"):
        targets.start_transition(1.0, -1.0)
