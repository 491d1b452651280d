"""``mrctrl track``: one closed-loop tracking run (reference, wind, NMPC, LQR or SE(3), the plant at 1 kHz).

    mrctrl track --trajectory figure8 --gust dryden:moderate --seed 1 --controller mpc [--solver fast]
                 [--airframe NAME|FILE.toml] [--tilt DEG] [--scheme radial|tangential] [--duration S]
                 [--plant ideal|realistic|FILE.toml] [--delay none|measured|SECONDS] [--fail-rotor N@T ...]
                 [--detection-delay S|never|detect] [--ground Z|none] [--lost-threshold M] [--no-observer]
                 [--saturation-limit SHARE] [--activity-limit PER_S]
                 [--no-latency-compensation] [--motor-model auto|on|off] [--rotor-aerodynamics] [--period S]
                 [--sensor-noise SIGMA] [--quiet] [--overwrite] --out DIR

Writes the run folder ``DIR`` in one piece (files staged, ``manifest.json`` last): ``metrics.json`` (the
outcome, position_rmse [m], attitude_rmse [rad] and max_attitude_error [rad] against the attitude the
controllers target, reference_attitude_rmse [rad] against the level reference, max_position_error [m],
saturation_time [s], solve_time_median/p95/p99/max [s], deadline_misses, fallbacks, fallback_fraction, ...),
``data.npz``/``data.csv`` (trajectory, reference, target attitude, errors, units in the column names),
``controller_log.csv`` and the plots. A non-empty ``DIR`` is refused unless ``--overwrite`` and it holds an
earlier run; it is checked before the run starts.

Exit code: 0 completed, 3 degraded (many fallbacks or, with ``--delay measured``, missed deadlines), 4 failed
(tracking lost, crashed, diverged, controller error; a one-line warning says why), 2 bad input.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ..errors import InputError
from .choices import CONTROLLERS, SOLVER_NAMES, TRAJECTORIES, WIND_SPEC_FORMS
from .common import add_airframe_arguments, add_authority_threshold, airframe_from_args, print_json


def add_run_options(p: argparse.ArgumentParser) -> None:
    """The plant, delay, failure, ground and output options shared by ``track`` and ``simulate``."""
    p.add_argument("--plant", default="ideal",
                   help="the simulated vehicle: ideal (the controllers' own model, default), realistic (motor lag, "
                        "rotor and frame aerodynamics, ground effect, dispersion, sensor noise) or a plant .toml file")
    p.add_argument("--fail-rotor", action="append", default=[], metavar="N@T",
                   help="motor N (1-based) stops at T s; repeatable")
    p.add_argument("--ground", default=None, metavar="Z|none",
                   help="height of the ground plane in E [m] (default for track: the ground of takeoff, land and "
                        "mission, else 1 m below the start); the vehicle can rest on it, a hard touchdown ends the "
                        "run as crashed, a run that ends on it after soft touchdowns as landed")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier run in --out")
    p.add_argument("--quiet", action="store_true", help="no progress output")


def parse_ground(text: str | None, default: Any) -> Any:
    """``--ground``: None -> ``default``; ``none`` -> no ground; else a finite height [m]."""
    if text is None:
        return default
    if str(text).strip().lower() == "none":
        return None
    from ..validation import finite

    try:
        return finite("--ground [m]", float(text))
    except ValueError as exc:
        raise InputError(f"--ground must be a height in metres or 'none', got {text!r}") from exc


def add_subparser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``track`` on an argparse sub-parser collection; returns the new parser."""
    p = subparsers.add_parser("track", help="closed-loop trajectory tracking under wind (NMPC, LQR or SE(3))",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--trajectory", required=True, metavar="{" + ",".join(TRAJECTORIES) + "}|FILE.csv",
                   help="reference trajectory: a built-in name, or a CSV file of t, x, y, z[, yaw, vx, vy, vz, ax, ay, "
                        "az] (SI units, rad; mrctrl.tabulated)")
    p.add_argument("--gust", default="none",
                   help="wind spec, terms joined by '+': " + "; ".join(WIND_SPEC_FORMS) + " (default: none)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the turbulence, the plant's dispersion and sensor noise (default 0)")
    p.add_argument("--controller", choices=CONTROLLERS, default="mpc", help="controller (default mpc)")
    p.add_argument("--solver", choices=SOLVER_NAMES, default="fast",
                   help="MPC solver: fast (real-time iteration on the sparse QP: Riccati active set, HPIPM; default), "
                        "rti-dense (the "
                        "condensed RTI with DAQP), ipopt (warm-started IPOPT), sqp, fatrop")
    add_airframe_arguments(p)
    add_authority_threshold(p)
    p.add_argument("--duration", type=float, default=None, help="simulated time [s] (default: the trajectory's)")
    p.add_argument("--period", type=float, default=None,
                   help="control period [s] (default 0.02 for mpc, 0.01 for lqr and se3)")
    p.add_argument("--no-observer", action="store_true", help="run without the disturbance observer")
    p.add_argument("--motor-model", choices=("auto", "on", "off"), default="auto",
                   help="the NMPC predicts with the airframe's motor lag, the LQR's observer explains it (default "
                        "auto: when the airframe gives motor dynamics and the plant's rotors lag)")
    p.add_argument("--rotor-aerodynamics", action="store_true",
                   help="the NMPC predicts with the airframe's nominal rotor drag and inflow (its observer estimates "
                        "the rest)")
    p.add_argument("--no-latency-compensation", action="store_true",
                   help="act on the measured state as it is (default: predicted over the plant's sensor latency and "
                        "the delay, controllers.latency)")
    p.add_argument("--sensor-noise", type=float, default=None,
                   help="one standard deviation for every measured state group (position m, attitude rad, "
                        "velocity m/s, rates rad/s), seeded by --seed; replaces the plant's sensor noise")
    p.add_argument("--delay", default="none", help="computation delay: none (default), measured (the controller's "
                                                   "solve time, in CPU time) or seconds")
    p.add_argument("--detection-delay", default="0", metavar="S|never|detect",
                   help="time from a --fail-rotor failure until the controller is told (default 0), 'never', or "
                        "'detect': the controller's failure detector decides (observer residuals and rotor-speed "
                        "telemetry), with a controller ready for every single loss")
    p.add_argument("--lost-threshold", type=float, default=1.0,
                   help="position error [m] above which the run counts as tracking_lost (default 1)")
    p.add_argument("--saturation-limit", type=float, default=None, metavar="SHARE",
                   help="share of the run with a working rotor at a speed limit above which a completed run is "
                        "degraded (default 0.75)")
    p.add_argument("--activity-limit", type=float, default=None, metavar="PER_S",
                   help="RMS rate of the rotor speeds over omega_max [1/s] above which a completed run is degraded, "
                        "a limit cycle (default: 1/3 / the airframe's slower motor time constant, 5 without one)")
    add_run_options(p)
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=run)
    return p


def scenario_from_args(args: argparse.Namespace) -> Any:
    """The :class:`~controllers.tracking.TrackingScenario` described by parsed ``track`` arguments."""
    from controllers.tracking import TrackingScenario

    from ..plant import parse_fail_rotor
    from ..validation import positive

    airframe = airframe_from_args(args)
    kw: dict[str, Any] = {}
    if args.period is not None:
        kw["mpc_period" if args.controller == "mpc" else "lqr_period"] = args.period
    if args.saturation_limit is not None:
        kw["saturation_limit"] = args.saturation_limit
    detect = str(args.detection_delay).strip().lower()
    detection = None if detect in ("never", "detect") else \
        positive("--detection-delay [s]", _number(args.detection_delay, "--detection-delay"), allow_zero=True)
    failures = tuple(parse_fail_rotor(spec, airframe.n_rotors, detection) for spec in args.fail_rotor)
    if args.sensor_noise is not None:
        positive("--sensor-noise", args.sensor_noise, allow_zero=True)
    return TrackingScenario(trajectory="figure8" if args.trajectory == "figure-eight" else args.trajectory,
                            gust=args.gust, seed=args.seed, controller=args.controller, solver=args.solver,
                            airframe=airframe, duration=args.duration, observer=not args.no_observer,
                            latency_compensation=not args.no_latency_compensation,
                            motor_model={"auto": None, "on": True, "off": False}[args.motor_model],
                            rotor_aerodynamics=args.rotor_aerodynamics,
                            sensor_noise=args.sensor_noise, authority_threshold=args.authority_threshold,
                            plant=args.plant, delay=args.delay, failures=failures,
                            ground=parse_ground(args.ground, "default"), lost_threshold=args.lost_threshold,
                            failure_detection="detect" if detect == "detect" else "oracle",
                            activity_limit=args.activity_limit, **kw)


def _number(text: Any, option: str) -> float:
    try:
        return float(text)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{option} must be a number of seconds or 'never', got {text!r}") from exc


def run(args: argparse.Namespace) -> int:
    """Run the scenario, write the outputs, print the metrics; the exit code tells the outcome."""
    from controllers.tracking import run_scenario, write_outputs

    from ..outcome import exit_code, warning_line
    from ..output import check_output_folder

    scenario = scenario_from_args(args)
    check_output_folder(args.out, args.overwrite)  # before the run: a result is never computed and then lost
    result = run_scenario(scenario, progress=not args.quiet)
    paths = write_outputs(result, args.out, plots=True, overwrite=args.overwrite)
    summary = dict(result.metrics.to_dict())
    summary["metrics_file"] = str(paths["metrics"])
    print_json(summary)
    line = warning_line(result.status, result.message)
    if line:
        print(line, file=sys.stderr)
    return exit_code(result.status)
