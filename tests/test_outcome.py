"""Runs that tell the truth (issue 10) and a simulator that survives bad controllers (issue 9, class 5): every
outcome class from a constructed case, the exit codes and warning of ``mrctrl track`` / ``simulate``, the
outcome agreeing with the metrics, and every malformed controller answer ending as ``controller_error``."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from controllers.tracking import TrackingScenario
from mrctrl import airframes
from mrctrl.cli import main
from mrctrl.errors import InputError
from mrctrl.outcome import EXIT_CODES, Outcome, OutcomeRules, exit_code, run_outcome
from mrctrl.plant import RotorFailureEvent
from mrctrl.results import Severity
from mrctrl.simulation import MAX_SAMPLES, ExitStatus, RpmSchedule, simulate
from mrctrl.trim import hover_trim

FLAT = airframes.default()
HOVER = hover_trim(FLAT).omega_squared


class _Hover:
    """A controller holding the hover command; ``answer(t)`` can replace it; ``compute`` [s] of CPU time per
    step (the simulator charges CPU time, not waiting)."""

    def __init__(self, period=0.01, answer=None, compute=0.0):
        self.period = period
        self.answer = answer
        self.compute = compute

    def step(self, t, state):
        end = time.thread_time() + self.compute
        while time.thread_time() < end:
            pass
        return HOVER.copy() if self.answer is None else self.answer(t)


def _outcome(sim, position_error=None, **kw):
    return run_outcome(sim, position_error, **kw)[0]


def test_each_outcome_class_from_a_constructed_case():
    assert _outcome(simulate(FLAT, 0.5, controller=_Hover())) is Outcome.COMPLETED
    fall = simulate(FLAT, 2.0, controller=_Hover(answer=lambda t: np.zeros(6)), ground=-1.0)
    assert fall.status is ExitStatus.CRASHED and _outcome(fall) is Outcome.CRASHED
    spin = simulate(FLAT, 30.0, rpm_schedule=RpmSchedule((0.0,), ((5200, 0, 5200, 0, 5200, 0),)), max_rate=50.0)
    assert _outcome(spin) is Outcome.DIVERGED

    def boom(t):
        raise RuntimeError("boom")

    assert _outcome(simulate(FLAT, 0.5, controller=_Hover(answer=boom))) is Outcome.CONTROLLER_ERROR
    held = simulate(FLAT, 1.0, controller=_Hover())
    far = np.full(held.t.size, 0.5)
    far[-1] = 1.5
    outcome, reason = run_outcome(held, far)
    assert outcome is Outcome.TRACKING_LOST and "1.5 m" in reason
    assert _outcome(held, fallback_fraction=0.06) is Outcome.DEGRADED
    assert _outcome(held, fallback_fraction=0.05) is Outcome.COMPLETED  # "above" the fraction
    slow = simulate(FLAT, 0.2, controller=_Hover(period=0.01, compute=0.012), delay="measured")
    assert all(e["late"] for e in slow.controller_log)
    assert _outcome(slow, deadline_miss_fraction=1.0) is Outcome.DEGRADED
    assert _outcome(held, deadline_miss_fraction=1.0) is Outcome.COMPLETED  # misses count with "measured" only
    assert _outcome(held, far, rules=OutcomeRules(lost_threshold=2.0)) is Outcome.COMPLETED


def test_exit_codes_are_documented_and_distinct_from_bad_input():
    assert EXIT_CODES == {Severity.OK: 0, Severity.DEGRADED: 3, Severity.FAILED: 4}
    assert {exit_code(o) for o in Outcome} == {0, 3, 4} and 2 not in EXIT_CODES.values()


def test_the_sqp_step_case_is_no_longer_completed(tmp_path, capsys):
    """Issue 10: ``mrctrl track --trajectory step --duration 2 --solver sqp``: every step ends in MAX_ITERATIONS and
    falls back, the vehicle never moves. It said "completed", exit 0."""
    out = tmp_path / "sqp"
    code = main(["track", "--trajectory", "step", "--duration", "2", "--solver", "sqp", "--quiet", "--out", str(out)])
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["metrics"]["fallback_fraction"] == 1.0
    assert doc["outcome"] in ("tracking_lost", "degraded") and code == exit_code(Outcome(doc["outcome"])) != 0
    assert "mrctrl: warning: run " in capsys.readouterr().err


@pytest.mark.slow
def test_a_two_motor_failure_mid_flight_is_reported_as_it_ended(tmp_path, capsys):
    """Flat Hexa X, motors 1 and 2 stop at 4 s on the figure-eight, the MPC is told at once. Whatever the
    controller makes of it, the outcome must agree with what happened. The MPC for the damaged airframe takes
    over from the manoeuvre; its QPs used to fail (the DARE terminal weight of the damaged airframe, whose
    hover linearisation is not stabilisable, was ~1e11) and the run crashed; with the scaled terminal weight
    (tests/test_mpc_failures.py) it completes, and the outcome reason says which weight it used."""
    out = tmp_path / "two"
    code = main(["track", "--trajectory", "figure8", "--fail-rotor", "1@4", "--fail-rotor", "2@4", "--quiet",
                 "--out", str(out)])
    doc = json.loads((out / "metrics.json").read_text())
    m = doc["metrics"]
    truth_completed = (m["exit_status"] == "completed" and m["max_position_error"] <= 1.0
                       and m["fallback_fraction"] <= 0.05)
    assert (doc["outcome"] == "completed") == truth_completed
    assert code == exit_code(Outcome(doc["outcome"]))
    assert doc["outcome"] == "completed" and code == 0  # what this run does today (see the docstring)
    assert m["max_position_error"] < 0.01 and m["fallback_fraction"] == 0.0
    assert "not stabilisable" in doc["outcome_reason"]
    assert doc["scenario"]["failures"] == [{"motor": 1, "time": 4.0, "detection_delay": 0.0, "mode": "off"},
                                           {"motor": 2, "time": 4.0, "detection_delay": 0.0, "mode": "off"}]


def test_a_vehicle_its_failures_leave_without_hover_is_lost_whatever_the_thresholds(tmp_path, capsys):
    """Issue 24 P2/P3: every rotor failed used to end "completed" after a free fall of hundreds of metres
    (``simulate`` has no ground and no lost threshold; ``track`` with a huge threshold and no ground). The outcome
    is now ``lost`` (exit 4) from the analysis of the rotors left: no static equilibrium at any attitude. One
    loss on the flat hexarotor leaves an equilibrium (marginal) and is not lost; a stuck motor still gives
    thrust and is not counted."""
    every = [a for m in range(1, 7) for a in ("--fail-rotor", f"{m}@0.5")]
    code = main(["simulate", "--scenario", "paper-table2", *every, "--quiet", "--out", str(tmp_path / "sim")])
    summary = json.loads((tmp_path / "sim" / "summary.json").read_text())
    assert code == 4 and summary["outcome"] == "lost" and "t = 0.5 s" in summary["outcome_reason"]
    assert "run lost" in capsys.readouterr().err
    code = main(["track", "--trajectory", "hover", "--controller", "se3", "--duration", "3",
                 *[a.replace("@0.5", "@1") for a in every], "--lost-threshold", "1e308", "--ground", "none",
                 "--quiet", "--out", str(tmp_path / "track")])
    metrics = json.loads((tmp_path / "track" / "metrics.json").read_text())
    assert code == 4 and metrics["outcome"] == "lost" and metrics["metrics"]["max_position_error"] > 10
    two = simulate(FLAT, 1.0, controller=_Hover(), failures=[RotorFailureEvent(1, 0.3), RotorFailureEvent(4, 0.3)])
    outcome, reason = run_outcome(two)
    assert outcome is Outcome.LOST and "rotor(s) 1, 4" in reason
    one = simulate(FLAT, 1.0, controller=_Hover(), failures=[RotorFailureEvent(1, 0.3)])
    assert run_outcome(one)[0] is not Outcome.LOST
    late = simulate(FLAT, 1.0, controller=_Hover(), failures=[RotorFailureEvent(m, 5.0) for m in range(1, 7)])
    assert run_outcome(late)[0] is Outcome.COMPLETED  # after the end of the run
    stuck = simulate(FLAT, 1.0, controller=_Hover(),
                     failures=[RotorFailureEvent(m, 0.3, mode="stuck") for m in range(1, 7)])
    assert run_outcome(stuck)[0] is Outcome.COMPLETED


def test_the_controller_is_told_of_a_failure_after_its_detection_delay():
    s = TrackingScenario(trajectory="hover", controller="lqr", duration=1.0,
                         failures=(RotorFailureEvent(3, 0.4, detection_delay=0.2),))
    ctrl = s.build_controller(s.reference())
    assert ctrl.told == ((pytest.approx(0.6), 2),) and list(ctrl.schedule) == [(2,)]
    ctrl.step(0.59, s.reference().initial_state())
    assert ctrl.active is ctrl.healthy
    ctrl.step(0.6, s.reference().initial_state())
    assert ctrl.active.airframe.failed_rotors == (2,) and ctrl.switches == [(0.6, (2,))]
    never = TrackingScenario(trajectory="hover", failures=(RotorFailureEvent(3, 0.4, detection_delay=None),))
    assert not hasattr(never.build_controller(never.reference()), "schedule")  # never told: no failover


def test_a_realistic_run_records_its_plant_and_delay(tmp_path):
    out = tmp_path / "real"
    code = main(["track", "--trajectory", "hover", "--controller", "lqr", "--duration", "1", "--plant", "realistic",
                 "--delay", "measured", "--seed", "3", "--quiet", "--out", str(out)])
    doc = json.loads((out / "metrics.json").read_text())
    assert code == exit_code(Outcome(doc["outcome"]))
    assert doc["scenario"]["plant"] == "realistic" and doc["scenario"]["delay"] == "measured"
    assert doc["scenario"]["plant_model"]["motors"]["time_constant_up"] == 0.03
    assert doc["metrics"]["position_rmse"] > 0  # the dispersed, noisy plant is felt


# ---------------------------------------------------------------------------------------------- bad controllers
class _Prop:
    period = 0.01

    @property
    def omega_squared(self):
        raise ValueError("not ready")


BAD_ANSWERS = {
    "string": "fast",
    "ragged": [[1.0, 2.0], [3.0]],
    "dict": {"omega_squared": 1.0},
    "2x3": np.ones((2, 3)) * 1e5,
    "complex": HOVER.astype(complex),
    "bool": np.ones(6, dtype=bool),
    "short": HOVER[:5],
    "nan": np.full(6, np.nan),
    "raising property": _Prop(),
    "None": None,
}


@pytest.mark.parametrize("name", list(BAD_ANSWERS))
def test_every_malformed_controller_answer_ends_as_controller_error(name):
    answer = BAD_ANSWERS[name]
    res = simulate(FLAT, 0.2, controller=_Hover(answer=lambda t: answer if t > 0.05 else HOVER.copy()))
    assert res.status is ExitStatus.CONTROLLER_ERROR, res.message
    assert np.all(np.isfinite(res.omega_squared)) and np.all(np.isfinite(res.states))
    assert res.t[-1] == pytest.approx(0.06) and "controller" in res.message


@given(st.one_of(st.text(max_size=4), st.lists(st.floats(allow_nan=True), max_size=8),
                 st.dictionaries(st.text(max_size=2), st.integers(), max_size=2), st.none(), st.booleans()))
def test_fuzzed_controller_answers_never_raise_and_never_reach_a_rotor_unchecked(answer):
    res = simulate(FLAT, 0.03, controller=_Hover(answer=lambda t: answer))
    assert res.status in (ExitStatus.CONTROLLER_ERROR, ExitStatus.COMPLETED)
    if res.status is ExitStatus.COMPLETED:  # only a finite (6,) real vector gets through, clipped
        lo, hi = FLAT.rotor_limits()
        assert np.all(np.isfinite(res.omega_squared)) and np.all(res.omega_squared <= hi)


@pytest.mark.parametrize(("period", "match"), [
    (float("nan"), r"controller.period \[s\] must be finite, got nan"),
    (math.inf, r"controller.period \[s\] must be finite, got inf"),
    ("fast", r"controller.period \[s\] must be a number, got 'fast'"),
    (None, r"controller.period \[s\] must be a number, got None"),
    (1e6, r"controller.period 1000000.0 s is longer than the run"),
    (0.0015, r"must be a positive multiple of dt"),
])
def test_bad_controller_periods_are_input_errors(period, match):
    with pytest.raises(InputError, match=match):
        simulate(FLAT, 1.0, controller=_Hover(period=period))


def test_runs_too_long_to_store_are_refused_before_allocating():
    with pytest.raises(InputError, match=r"duration 1e\+12 s at dt 0.001 s is 1e\+15 plant steps"):
        simulate(FLAT, 1e12, controller=_Hover())
    assert MAX_SAMPLES >= 1_000_000  # an hour at 1 kHz fits


def test_track_refuses_absurd_durations_and_sensor_noise(tmp_path, capsys):
    for args, match in ((["--duration", "1e12"], "plant steps"), (["--sensor-noise", "nan"], "must be finite"),
                        (["--sensor-noise", "-1"], "must be >= 0"), (["--sensor-noise", "inf"], "must be finite"),
                        (["--fail-rotor", "9@1"], "motor 9 does not exist"), (["--delay", "later"], "--delay"),
                        (["--plant", "moon"], "unknown plant 'moon'"),
                        # issue 24 P1: these were OverflowError tracebacks (exit 1), and a motor failing twice was
                        # silently accepted
                        (["--duration", "1e308"], "plant steps"), (["--period", "1e308"], "control_period"),
                        (["--controller", "lqr", "--period", "1e308"], "longer than the run"),
                        (["--duration", "5e-324"], "shorter than half a plant step"),
                        (["--fail-rotor", "1@1", "--fail-rotor", "1@2"], "motor 1 fails twice")):
        assert main(["track", "--trajectory", "hover", "--quiet", "--out", str(tmp_path / "x"), *args]) == 2, args
        assert match in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    assert main(["simulate", "--scenario", "paper-table2", "--fail-rotor", "2@0.5", "--fail-rotor", "2@1", "--quiet",
                 "--out", str(tmp_path / "y")]) == 2
    assert "motor 2 fails twice" in capsys.readouterr().err
    with pytest.raises(InputError, match="fails twice"):
        simulate(FLAT, 1.0, controller=_Hover(), failures=[RotorFailureEvent(3, 0.2), RotorFailureEvent(3, 0.4)])


# ---------------------------------------------------------------------------------------------- actuator activity
def _bang_bang(frequency=3.5, duration=2.0):
    """Every rotor swinging between 800 and 5200 rpm (half of them in antiphase) through the default motors:
    issue 21's limit cycle of the old NMPC on the realistic plant, without a controller."""
    from mrctrl.plant import get_plant

    half = 0.5 / frequency
    times = tuple(np.arange(0.0, duration, half))
    rows = tuple(tuple([800.0 if k % 2 else 5200.0] * 3 + [5200.0 if k % 2 else 800.0] * 3) for k in range(len(times)))
    plant = get_plant("ideal").replace(name="motors", motors=FLAT.motor)
    return simulate(FLAT, duration, rpm_schedule=RpmSchedule(times, rows), plant=plant, ground=None,
                    max_position=1e9, max_rate=1e9)


def test_a_limit_cycle_is_degraded_with_its_frequency():
    from controllers.tracking.metrics import actuator_activity
    from mrctrl.outcome import activity_limit

    sim = _bang_bang()
    rms, tone = actuator_activity(sim, 0.01)
    assert tone == pytest.approx(3.5, abs=0.5) and rms > activity_limit(FLAT)
    outcome, reason = run_outcome(sim, rotor_rate_rms=rms, oscillation_hz=tone)
    assert outcome is Outcome.DEGRADED and "limit cycle" in reason and "3.5 Hz" in reason
    # the same motion at a tenth of the frequency is control, not a limit cycle
    slow_rms, _ = actuator_activity(_bang_bang(0.35, 6.0), 0.01)
    assert slow_rms < activity_limit(FLAT)
    assert activity_limit(FLAT) == pytest.approx(1 / 3 / FLAT.motor.time_constant)
    assert activity_limit(FLAT.replace(motor=None)) == 5.0


def test_saturating_most_of_the_time_is_degraded_and_the_limits_are_configurable():
    sim = simulate(FLAT, 0.1, rpm_schedule=RpmSchedule((0.0,), (tuple(float(r) for r in hover_trim(FLAT).rpm),)))
    assert run_outcome(sim, saturation_fraction=0.7)[0] is Outcome.COMPLETED
    outcome, reason = run_outcome(sim, saturation_fraction=0.8)
    assert outcome is Outcome.DEGRADED and "at a speed limit 80 % of the time (more than 75 %)" in reason
    assert run_outcome(sim, saturation_fraction=0.7, rules=OutcomeRules(saturation_limit=0.6))[0] is Outcome.DEGRADED
    assert run_outcome(sim, rotor_rate_rms=2.0, rules=OutcomeRules(activity_limit=1.0))[0] is Outcome.DEGRADED
    with pytest.raises(InputError, match="saturation_limit"):
        OutcomeRules(saturation_limit=1.5)
    with pytest.raises(InputError, match="activity_limit"):
        OutcomeRules(activity_limit=-1.0)


def test_track_reports_the_activity_and_exits_3_past_the_limit(tmp_path):
    out = tmp_path / "run"
    code = main(["track", "--trajectory", "hover", "--controller", "lqr", "--duration", "1", "--plant", "realistic",
                 "--activity-limit", "0.01", "--quiet", "--out", str(out)])
    doc = json.loads((out / "metrics.json").read_text())
    m = doc["metrics"]
    assert code == 3 and doc["outcome"] == "degraded" and "limit cycle" in doc["outcome_reason"]
    assert m["rotor_rate_rms"] > 0.01 and m["rotor_oscillation_hz"] > 0
    assert doc["units"]["rotor_rate_rms"] == "1/s" and doc["scenario"]["activity_limit"] == 0.01
