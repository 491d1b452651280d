"""Closed-loop tracking: the stated bounds under gusts and turbulence, full pose (tangential tilt) against
thrust vectoring (flat and the paper's radial tilt, by the core's verdict), metrics recomputed independently
from the written data, the ``track`` command line."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from controllers.tracking import (
    METRIC_UNITS,
    TrackingScenario,
    compute_metrics,
    load_metrics,
    run_scenario,
    saturation_mask,
    write_outputs,
)
from mrctrl import airframes
from mrctrl.cli.track import add_subparser
from mrctrl.errors import InputError
from mrctrl.simulation import ExitStatus, SimulationResult

FLAT = airframes.default()
TILTED = airframes.default(tilt_deg=20, scheme="tangential")
RADIAL = airframes.default(tilt_deg=20)
REQUIRED_KEYS = {"position_rmse", "attitude_rmse", "max_position_error", "solve_time_median", "solve_time_p95",
                 "solve_time_max", "fallbacks", "deadline_misses"}


def test_hover_holds_within_3_cm_under_a_one_minus_cosine_gust():
    """Stated bound: a 4 m/s, 2 s 1-cos gust along +X moves the hovering flat hexarotor < 3 cm (MPC);
    the tilted one, which resists it without banking, < 1 cm."""
    flat = run_scenario(TrackingScenario(trajectory="hover", gust="1cos:4,2,1", duration=6.0)).metrics
    tilted = run_scenario(TrackingScenario(trajectory="hover", gust="1cos:4,2,1", duration=6.0,
                                           airframe=TILTED)).metrics
    no_obs = run_scenario(TrackingScenario(trajectory="hover", gust="1cos:4,2,1", duration=6.0,
                                           observer=False)).metrics
    assert flat.completed and flat.fallbacks == 0
    assert flat.max_position_error < 0.03 and tilted.max_position_error < 0.01
    assert no_obs.max_position_error > 1.5 * flat.max_position_error  # the observer helps during the gust
    assert flat.max_position_error > 0.005  # the gust is felt: the bound is not vacuous


def test_figure_eight_is_tracked_under_moderate_dryden_turbulence():
    m = run_scenario(TrackingScenario(trajectory="figure8", gust="dryden:moderate", seed=3, duration=12.0)).metrics
    assert m.completed and m.fallbacks == 0 and m.control_steps == 600
    assert m.position_rmse < 0.05 and m.max_position_error < 0.15
    assert m.attitude_rmse < np.radians(10.0)


def test_tilted_hexarotor_flies_the_lateral_manoeuvre_level_and_the_flat_one_cannot():
    kw = dict(trajectory="lateral", reference_options=(("distance", 1.5), ("duration", 2.5)), duration=5.5)
    tilted = run_scenario(TrackingScenario(airframe=TILTED, **kw)).metrics
    flat = run_scenario(TrackingScenario(airframe=FLAT, **kw)).metrics
    assert tilted.position_rmse < 0.01 and tilted.max_attitude_error < np.radians(0.5)
    assert tilted.max_reference_attitude_error == tilted.max_attitude_error  # full pose: the target is the reference
    # the flat one has to bank (peak acceleration 1.4 m/s^2 -> about 8 deg): the level pose is lost
    assert flat.max_reference_attitude_error > np.radians(5.0)
    assert flat.reference_attitude_rmse > 20 * tilted.reference_attitude_rmse
    # ... but it flies the bank its controller targets: the attitude error counts only what it misses of that
    assert flat.attitude_rmse < 0.25 * flat.reference_attitude_rmse


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["se3", "mpc"])
def test_lateral_manoeuvre_radial_tilt_vectors_the_thrust_like_the_flat_one(controller, tmp_path, capsys):
    """Issue 8's acceptance: ``mrctrl track --trajectory lateral`` on the paper's radial 20 deg tilt tracks within
    2x (+1 mm) of the same controller on the flat default, because the verdict (rank 6 but 0.58 % of the weight
    laterally) makes both vector the thrust; the tangential tilt still holds the attitude level (full pose).
    Before the verdict the radial runs held the attitude and saturated: SE(3) 6.6 cm, MPC 1.2 cm RMSE."""
    import argparse as _argparse

    def track(*airframe_args: str) -> dict:
        parser = _argparse.ArgumentParser()
        add_subparser(parser.add_subparsers())
        out = tmp_path / "_".join(airframe_args or ("flat",))
        args = parser.parse_args(["track", "--trajectory", "lateral", "--controller", controller, "--quiet",
                                  "--out", str(out), *airframe_args])
        assert args.func(args) == 0
        capsys.readouterr()
        return json.loads((out / "metrics.json").read_text())["metrics"]

    flat, radial = track(), track("--tilt", "20", "--scheme", "radial")
    tangential = track("--tilt", "20", "--scheme", "tangential")
    assert radial["position_rmse"] <= 2 * flat["position_rmse"] + 0.001
    assert radial["saturation_time"] < 0.1 and radial["fallbacks"] == 0
    assert radial["max_reference_attitude_error"] > np.radians(3.0)  # it banks, like the flat one
    assert radial["attitude_rmse"] < 0.5 * radial["reference_attitude_rmse"]  # the bank it was asked for
    assert tangential["max_attitude_error"] < np.radians(0.1) and tangential["position_rmse"] < 0.002


def test_metrics_json_has_the_keys_and_matches_an_independent_recomputation(tmp_path):
    result = run_scenario(TrackingScenario(trajectory="step", gust="steady:1,0,0", duration=2.0, controller="lqr"))
    paths = write_outputs(result, tmp_path / "run")
    doc = json.loads(paths["metrics"].read_text())
    metrics = doc["metrics"]
    assert doc["schema"] == 1 and doc["kind"] == "mrctrl-tracking-metrics" and doc["mrctrl_version"]
    assert REQUIRED_KEYS <= set(metrics) and set(doc["units"]) <= set(METRIC_UNITS)
    assert doc["scenario"]["controller"] == "lqr" and doc["scenario"]["gust"] == "steady:1,0,0"
    assert doc["outcome"] == metrics["outcome"] == "completed"
    loaded, scenario = load_metrics(tmp_path / "run")  # the loader gives back the metrics
    assert loaded == result.metrics and scenario == doc["scenario"]
    d = np.load(paths["npz"])
    pos = np.column_stack([d["x_m"], d["y_m"], d["z_m"]])
    ref = np.column_stack([d["ref_x_m"], d["ref_y_m"], d["ref_z_m"]])
    err = np.linalg.norm(pos - ref, axis=1)
    assert metrics["position_rmse"] == pytest.approx(np.sqrt(np.mean(err**2)), rel=1e-9)
    assert metrics["max_position_error"] == pytest.approx(err.max(), rel=1e-9)
    # attitude error with scipy's rotations (scalar-last quaternions, intrinsic ZYX) - not our conventions code
    actual = Rotation.from_quat(np.column_stack([d["qx"], d["qy"], d["qz"], d["qw"]]))
    for prefix, rmse, peak in (("target", "attitude_rmse", "max_attitude_error"),
                               ("ref", "reference_attitude_rmse", "max_reference_attitude_error")):
        wanted = Rotation.from_euler("ZYX", np.column_stack([d[f"{prefix}_{a}_rad"] for a in ("yaw", "pitch", "roll")]))
        angle = (wanted.inv() * actual).magnitude()
        assert metrics[rmse] == pytest.approx(np.sqrt(np.mean(angle**2)), rel=1e-6, abs=1e-9)
        assert metrics[peak] == pytest.approx(angle.max(), rel=1e-6, abs=1e-9)
    # the flat default in a steady 1 m/s wind: the target leans into the wind, by atan(c_x v / m g) at rest
    # (before the step at 0.5 s), independent of the target code: body drag 0.25 N/(m/s), 2.5 kg
    af = result.scenario.airframe
    lean = np.arctan2(af.body_drag[0] * 1.0, af.mass * 9.80665)
    assert d["target_pitch_rad"][0] == pytest.approx(-lean, rel=1e-9)
    solve = d["control_solve_time_s"]
    assert metrics["solve_time_median"] == pytest.approx(np.median(solve), rel=1e-12)
    assert metrics["solve_time_p95"] == pytest.approx(np.percentile(solve, 95), rel=1e-12)
    assert metrics["solve_time_max"] == pytest.approx(solve.max(), rel=1e-12)
    assert metrics["deadline_misses"] == int(np.sum(solve > 0.01))
    assert metrics["fallbacks"] == int(d["control_fallback"].sum())
    assert metrics["control_steps"] == solve.size == 200
    for name in ("position", "errors", "attitude", "rotors", "wind", "solve_time"):
        assert paths[name].stat().st_size > 1000


def _fake_run(omega_squared, log, t=None):
    n = omega_squared.shape[0]
    t = np.arange(n) * 0.01 if t is None else t
    states = np.zeros((n, 13))
    states[:, 3] = 1.0
    return SimulationResult(t=t, states=states, omega_squared=omega_squared, wind=np.zeros((n, 3)),
                            status=ExitStatus.COMPLETED, message="", airframe=FLAT, method="rk4", wall_time=0.0,
                            controller_log=log)


def test_saturation_time_deadline_misses_and_fallbacks_on_synthetic_data():
    lo, hi = FLAT.rotor_limits()
    u = np.full((11, 6), 0.5 * hi[0])
    u[2, 0] = hi[0]  # one rotor at the top for one interval
    u[5:8, 3] = lo[3]  # one at the bottom for three
    log = [{"t": 0.0, "solve_time": 0.005}, {"t": 0.02, "solve_time": 0.03, "fallback": True},
           {"t": 0.04, "solve_time": 0.021}, {"t": 0.06, "solve_time": 0.001}]
    sim = _fake_run(u, log)
    m, pos_err, att_err, solve = compute_metrics(sim, np.zeros((11, 3)), np.zeros((11, 3)), 0.02)
    np.testing.assert_array_equal(saturation_mask(u, FLAT), [False, False, True, False, False, True, True, True,
                                                             False, False, False])
    assert m.saturation_time == pytest.approx(0.04) and m.saturation_fraction == pytest.approx(0.4)
    assert m.deadline_misses == 2 and m.deadline_miss_fraction == pytest.approx(0.5)
    assert m.fallbacks == 1 and m.solve_time_max == pytest.approx(0.03)
    assert m.position_rmse == 0.0 and m.attitude_rmse == pytest.approx(0.0, abs=1e-7)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(trajectory="spiral"), r"trajectory must be one of .*figure8.*got 'spiral'"),
        (dict(controller="pid"), r"controller must be one of \('mpc', 'lqr', 'se3', 'lqr\+indi', 'se3\+indi'\), "
                                 r"got 'pid'"),
        (dict(gust="breeze:3"), r"breeze"),
        (dict(duration=-1.0), r"duration \[s\] must be > 0, got -1.0"),
        (dict(sensor_noise=float("nan")), r"sensor_noise must be finite, got nan"),
        (dict(sensor_noise=-1.0), r"sensor_noise must be >= 0, got -1.0"),
        (dict(plant="windy"), r"unknown plant 'windy'; known: ideal, realistic"),
        (dict(delay="soon"), r"--delay must be 'none', 'measured' or seconds"),
        (dict(lost_threshold=0.0), r"lost_threshold \[m\] must be > 0"),
        (dict(seed=-2), r"seed must be an integer >= 0"),
        (dict(solver="knitro"), r"solver must be one of"),
    ],
)
def test_scenario_validation(kwargs, match):
    with pytest.raises(InputError, match=match):
        TrackingScenario(**kwargs)


def _parser():
    parser = argparse.ArgumentParser(prog="mrctrl")
    add_subparser(parser.add_subparsers(dest="command"))
    return parser


def test_track_command_line_writes_metrics(tmp_path, capsys):
    out = tmp_path / "run"
    args = _parser().parse_args(["track", "--trajectory", "figure8", "--gust", "dryden:light+1cos:2,1,0.5",
                                 "--seed", "1", "--duration", "1.5", "--tilt", "20", "--scheme", "tangential",
                                 "--quiet", "--out", str(out)])
    assert args.func(args) == 0
    doc = json.loads((out / "metrics.json").read_text())
    metrics = doc["metrics"]
    assert REQUIRED_KEYS <= set(metrics)
    assert doc["scenario"]["tilt_deg"] == 20 and doc["scenario"]["scheme"] == "tangential"
    assert doc["scenario"]["solver"] == "fast" and metrics["control_steps"] == 75
    printed = json.loads(capsys.readouterr().out)
    assert printed["position_rmse"] == metrics["position_rmse"]
    for name in ("data.csv", "data.npz", "controller_log.csv", "position.png", "solve_time.png"):
        assert (out / name).exists()


def test_track_command_line_options():
    args = _parser().parse_args(["track", "--trajectory", "hover", "--controller", "lqr", "--no-observer",
                                 "--period", "0.005", "--out", "x"])
    from mrctrl.cli.track import scenario_from_args

    s = scenario_from_args(args)
    assert s.controller == "lqr" and not s.observer and s.lqr_period == 0.005 and s.gust == "none"
    with pytest.raises(SystemExit):
        _parser().parse_args(["track", "--trajectory", "hover", "--solver", "knitro", "--out", "x"])


def test_flat_hexarotor_with_a_failed_rotor_still_hovers_through_a_gust():
    """Motor 1 out: the trim stops motor 2 as well; the MPC may stop it too (idle bound capped at the trim)
    and its QP stays well conditioned (Jacobians floored at 5 % speed)."""
    af = FLAT.with_failed_rotors([0])
    m = run_scenario(TrackingScenario(trajectory="hover", gust="1cos:2,1,1", airframe=af, duration=5.0)).metrics
    assert m.completed and m.fallbacks == 0
    assert m.max_position_error < 0.03 and m.max_attitude_error < np.radians(5.0)


def test_a_delay_or_a_failure_past_the_end_of_the_run_is_refused_with_a_hint_about_units():
    """Issue 21 item 4: ``--delay 10`` on a 2 s run and ``--fail-rotor 1@2000`` with ``--duration 2`` were accepted
    and did nothing (exit 0); now one line and exit 2."""
    from mrctrl.cli import main
    from mrctrl.errors import InputError
    from mrctrl.plant import RotorFailureEvent

    with pytest.raises(InputError, match=r"delay: 10 s is not shorter than the run \(2 s\).*in seconds"):
        TrackingScenario(trajectory="hover", duration=2.0, delay=10.0)
    with pytest.raises(InputError, match=r"motor 1 fails at 2000 s, at or after the end of the run \(2 s\)"):
        TrackingScenario(trajectory="hover", duration=2.0, failures=(RotorFailureEvent(1, 2000.0),))
    TrackingScenario(trajectory="hover", duration=2.0, delay=0.01, failures=(RotorFailureEvent(1, 1.0),))  # fine
    assert main(["track", "--trajectory", "hover", "--duration", "2", "--delay", "10", "--out", "unused",
                 "--quiet"]) == 2
