"""The configuration of one closed-loop tracking run (:class:`TrackingScenario`) and the controller it builds.

A scenario names a reference trajectory, a wind spec with its seed, the airframe, the plant (``ideal``: the
paper's model; ``realistic`` or a plant file: motor lag, rotor drag, dispersion, sensors, see
:mod:`mrctrl.plant`), the computation delay, rotor failures and the ground, and the controller (the NMPC, the
LQR or the geometric SE(3) baseline) with its settings; :func:`controllers.tracking.run_scenario` runs it.
Every controller asks the core's actuation verdict (``authority_threshold``) whether to hold the full pose or
to vector the thrust. A rotor failure is told to the controller ``detection_delay`` after it happens: from then
on a controller built for the airframe with that rotor failed takes over
(:class:`~controllers.tracking.failover.FailoverController`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mrctrl.airframe import Airframe
from mrctrl.capability import check_authority_threshold
from mrctrl.errors import InputError, MrctrlError, did_you_mean
from mrctrl.ground import Ground
from mrctrl.outcome import SATURATION_LIMIT, OutcomeRules
from mrctrl.plant import PlantModel, RotorFailureEvent, SensorModel, check_failure_events, get_plant, parse_delay
from mrctrl.references import REFERENCES, get_reference
from mrctrl.simulation import check_run_length
from mrctrl.tabulated import load_reference_csv
from mrctrl.validation import finite, positive
from mrctrl.wind import parse_wind_spec

from ..geometric import GeometricController, GeometricGains
from ..indi import INDIController
from ..latency import LatencyConfig
from ..lqr import LQRController
from ..mpc.config import SOLVER_NAMES, MPCWeights, motor_model_default
from ..mpc.nmpc import NMPC
from ..observer import ObserverConfig

TRAJECTORIES: tuple[str, ...] = tuple(REFERENCES)
FAILURE_DETECTION: tuple[str, ...] = ("oracle", "detect")
"""How a controller learns of a rotor failure (:attr:`TrackingScenario.failure_detection`)."""
CONTROLLERS: tuple[str, ...] = ("mpc", "lqr", "se3", "lqr+indi", "se3+indi")
"""``+indi``: the baseline with the INDI attitude inner loop (:mod:`controllers.indi`; its observer estimates the
force only, INDI measures the torque)."""


def _default_airframe() -> Airframe:
    from mrctrl import airframes

    return airframes.default()


@dataclass(frozen=True)
class TrackingScenario:
    """One closed-loop run.

    Attributes
        trajectory: a reference name of :mod:`mrctrl.references` (hover, step, circle, figure8, lateral), a
            reference CSV file (:func:`mrctrl.tabulated.load_reference_csv`: t, x, y, z[, yaw, velocities,
            accelerations]) or any object with ``sample(t)`` (:mod:`mrctrl.references`' interface; a duration
            is needed when it has no ``suggested_duration``).
        reference_options: keyword arguments of that reference, as (name, value) pairs.
        gust: wind spec of :func:`mrctrl.wind.parse_wind_spec` (``none``, ``steady:..``, ``1cos:..``,
            ``dryden:..``, joined by ``+``).
        seed: seed of the stochastic wind and of the sensor noise.
        controller: ``"mpc"``, ``"lqr"`` or ``"se3"`` (:mod:`controllers.geometric`), ``"lqr+indi"`` or
            ``"se3+indi"`` (with the INDI inner loop, :mod:`controllers.indi`).  solver: the MPC solver
            (:data:`SOLVER_NAMES`).
        airframe: the vehicle (default: the paper's Hexa X).
        duration: simulated time [s]; None = the reference's suggested duration.
        observer: attach the disturbance observer (to either controller).
        mpc_period, lqr_period: control periods [s] (``lqr_period`` also for ``"se3"``).  horizon, dt: MPC
            horizon and shooting interval [s].
        weights: MPC weights (None = defaults).  plant_dt: plant step [s].
        plant: ``"ideal"`` (default), ``"realistic"``, a plant TOML file or a :class:`~mrctrl.plant.PlantModel`;
            its dispersion and sensor noise are drawn from ``seed``.
        sensor_noise: one standard deviation for every measured state group (position m, attitude rad,
            velocity m/s, rates rad/s), replacing the plant's sensor noise; None keeps the plant's.
        delay: ``"none"``, ``"measured"`` or seconds (:class:`~mrctrl.plant.Delay`).
        failures: rotor failures mid-flight (:class:`~mrctrl.plant.RotorFailureEvent`, 1-based motors).
        ground: the ground plane's height in E [m]: the vehicle can rest on it, and a hard touchdown is a crash
            (:mod:`mrctrl.ground`), or a :class:`~mrctrl.ground.Ground` (its contact and touchdown limits); None
            for no ground; default: the ground of a take-off, landing or mission
            reference, else 1 m below the reference's start.
        lost_threshold, degraded_fraction, saturation_limit, activity_limit: the outcome rules
            (:class:`mrctrl.outcome.OutcomeRules`: a run that saturates most of the time or whose rotors limit-cycle
            is degraded).
        authority_threshold: the actuation verdict's threshold (:func:`mrctrl.capability.capability`).
        motor_model: the controller models the airframe's motor lag: the NMPC in its prediction
            (:attr:`MPCConfig.motor_model`), and all three in their observer where the vehicle's authority asks
            for a fast torque estimate (:func:`controllers.observer.fast_torque_observer`); None: when the
            airframe gives motor dynamics and the plant's rotors lag
            (:func:`controllers.mpc.config.motor_model_default`).
        rotor_aerodynamics: the NMPC predicts with the airframe's nominal rotor drag and inflow, and its
            observer estimates only the rest (:attr:`MPCConfig.rotor_aerodynamics`; off by default: on the
            realistic plant it lowers the NMPC's median RMSE by 0.5-4 %, bench/README.md).
        latency_compensation: the controller predicts the measured state over the plant's sensor latency and
            the computation delay (:mod:`controllers.latency`; a fixed delay as configured, ``"measured"`` as
            the controller's previous compute time); off when there is neither.
        failure_detection: ``"oracle"`` (default): each failure is told ``detection_delay`` after it happens;
            ``"detect"``: the controller's :class:`~controllers.failure_detection.FailureDetector` decides (the
            events' ``detection_delay`` is then unused), with a controller ready for every single loss.
        lateral_force_share: full pose only: the share of the airframe's lateral force at zero moment up to which
            every controller keeps the reference attitude, tilting toward the demand beyond it
            (:func:`controllers.targets.relieved_attitude`); ``math.inf`` keeps the level attitude whatever the
            demand (the full-pose law without relief).
    """

    trajectory: Any = "figure8"
    reference_options: tuple[tuple[str, Any], ...] = ()
    gust: str = "none"
    seed: int = 0
    controller: str = "mpc"
    solver: str = "fast"
    airframe: Airframe = field(default_factory=_default_airframe)
    duration: float | None = None
    observer: bool = True
    mpc_period: float = 0.02
    lqr_period: float = 0.01
    horizon: int = 20
    dt: float = 0.05
    weights: MPCWeights | None = None
    plant_dt: float = 1e-3
    plant: Any = "ideal"
    sensor_noise: float | None = None
    delay: Any = "none"
    failures: tuple[RotorFailureEvent, ...] = ()
    ground: float | Ground | None | str = "default"
    lost_threshold: float = 1.0
    degraded_fraction: float = 0.05
    saturation_limit: float = SATURATION_LIMIT
    activity_limit: float | None = None
    authority_threshold: float | None = None
    latency_compensation: bool = True
    motor_model: bool | None = None
    rotor_aerodynamics: bool = False
    failure_detection: str = "oracle"
    lateral_force_share: float = 0.8

    def __post_init__(self) -> None:
        if isinstance(self.trajectory, str) and self.trajectory.lower().endswith(".csv"):
            object.__setattr__(self, "_custom", load_reference_csv(self.trajectory))  # validated now
        elif isinstance(self.trajectory, str):
            if self.trajectory not in TRAJECTORIES and self.trajectory != "figure-eight":
                raise InputError(f"TrackingScenario.trajectory must be one of {TRAJECTORIES} or a reference .csv file"
                                 f"{did_you_mean(self.trajectory, TRAJECTORIES)}, got {self.trajectory!r}")
        elif callable(getattr(self.trajectory, "sample", None)):
            object.__setattr__(self, "_custom", self.trajectory)
            if self.duration is None and getattr(self.trajectory, "suggested_duration", None) is None:
                raise InputError("TrackingScenario: give a duration for a reference without suggested_duration")
        else:
            raise InputError(f"TrackingScenario.trajectory must be a reference name, a reference .csv file or an "
                             f"object with sample(t), got {type(self.trajectory).__name__}")
        if self.controller not in CONTROLLERS:
            raise InputError(f"TrackingScenario.controller must be one of {CONTROLLERS}, got {self.controller!r}")
        if self.solver not in SOLVER_NAMES:
            raise InputError(f"TrackingScenario.solver must be one of {SOLVER_NAMES}, got {self.solver!r}")
        if not isinstance(self.airframe, Airframe):
            raise InputError(f"TrackingScenario.airframe must be an Airframe, got {type(self.airframe).__name__}")
        if isinstance(self.seed, bool) or int(self.seed) != self.seed or self.seed < 0:
            raise InputError(f"TrackingScenario.seed must be an integer >= 0, got {self.seed!r}")
        object.__setattr__(self, "reference_options", tuple(tuple(kv) for kv in dict(self.reference_options).items()))
        parse_wind_spec(self.gust, int(self.seed))  # validate the spec now, with its own message
        set_ = object.__setattr__
        if self.failure_detection not in FAILURE_DETECTION:
            raise InputError(f"TrackingScenario.failure_detection must be one of {FAILURE_DETECTION}, got "
                             f"{self.failure_detection!r}")
        if not isinstance(self.rotor_aerodynamics, bool):
            raise InputError(f"TrackingScenario.rotor_aerodynamics must be True or False, got "
                             f"{self.rotor_aerodynamics!r}")
        share = self.lateral_force_share
        if isinstance(share, bool) or not isinstance(share, (int, float)) or not share > 0:
            raise InputError(f"TrackingScenario.lateral_force_share must be a number > 0 (math.inf: never tilt), "
                             f"got {share!r}")
        set_(self, "lateral_force_share", float(share))
        if self.authority_threshold is not None:
            set_(self, "authority_threshold", check_authority_threshold(self.authority_threshold))
        try:
            set_(self, "plant", get_plant(self.plant).for_airframe(self.airframe))  # the airframe's motors, aero
        except InputError as exc:
            raise InputError(f"TrackingScenario.plant: {exc}") from exc
        if self.sensor_noise is not None:
            set_(self, "sensor_noise", positive("TrackingScenario.sensor_noise", self.sensor_noise, allow_zero=True))
        set_(self, "delay", parse_delay(self.delay))
        set_(self, "failures", check_failure_events(self.failures, self.airframe.n_rotors, "TrackingScenario.failures"))
        if isinstance(self.ground, str):
            if self.ground != "default":
                raise InputError(f"TrackingScenario.ground must be a height [m], None or 'default', got "
                                 f"{self.ground!r}")
        elif self.ground is not None and not isinstance(self.ground, Ground):
            set_(self, "ground", finite("TrackingScenario.ground [m]", self.ground))
        self.rules  # noqa: B018 - validates the outcome rules now
        for name in ("plant_dt", "mpc_period", "lqr_period", "dt"):
            set_(self, name, positive(f"TrackingScenario.{name} [s]", getattr(self, name)))
        if self.duration is not None:
            set_(self, "duration", positive("TrackingScenario.duration [s]", self.duration))
            check_run_length(self.duration, self.plant_dt, "TrackingScenario.duration")  # before it is rounded
        self._check_times_within_the_run()

    def _check_times_within_the_run(self) -> None:
        """A fixed delay or a rotor failure at or past the end of the run would be accepted and do nothing: refuse
        them, with a hint about the unit (issue 21, item 4)."""
        duration = self.simulated_duration()
        if not duration > 0:
            raise InputError(f"TrackingScenario.duration {self.duration!r} s is shorter than half a plant step "
                             f"({self.plant_dt:g} s)")
        if self.delay.kind == "fixed" and self.delay.seconds >= duration:
            raise InputError(f"TrackingScenario.delay: {self.delay.seconds:g} s is not shorter than the run "
                             f"({duration:g} s), so no command would ever reach the motors; the delay is in seconds "
                             "(10 ms is 0.01)")
        for ev in self.failures:
            if ev.time >= duration:
                raise InputError(f"TrackingScenario.failures: motor {ev.motor} fails at {ev.time:g} s, at or after the "
                                 f"end of the run ({duration:g} s), so it would never fail; failure times are in "
                                 "seconds from the start")

    def reference(self) -> Any:
        """The reference trajectory object."""
        custom = getattr(self, "_custom", None)
        if custom is not None:
            return custom
        return get_reference(self.trajectory, **dict(self.reference_options))

    @property
    def trajectory_name(self) -> str:
        """The reference's name: a built-in name, the CSV file, or the object's ``label`` (else its class)."""
        if isinstance(self.trajectory, str):
            return self.trajectory
        return str(getattr(self.trajectory, "label", None) or type(self.trajectory).__name__)

    def wind(self) -> Any:
        """The wind field (seeded)."""
        return parse_wind_spec(self.gust, int(self.seed))

    @property
    def rules(self) -> OutcomeRules:
        """The outcome rules of this scenario."""
        try:
            return OutcomeRules(self.lost_threshold, self.degraded_fraction, self.saturation_limit, self.activity_limit)
        except ValueError as exc:
            raise InputError(f"TrackingScenario: {exc}") from exc

    def effective_plant(self) -> PlantModel:
        """The plant with ``sensor_noise`` applied (when given)."""
        if self.sensor_noise is None:
            return self.plant
        sigma = self.sensor_noise
        sensors = SensorModel(position=sigma, attitude=sigma, velocity=sigma, rates=sigma)
        return self.plant.replace(sensors=sensors)

    def ground_model(self) -> Ground | None:
        """The :class:`~mrctrl.ground.Ground` of the run (a height becomes a contact ground there), or None."""
        if isinstance(self.ground, Ground):
            return self.ground
        height = self.ground_height()
        return None if height is None else Ground(height=height)

    def ground_height(self) -> float | None:
        """The ground plane's height in E [m] (the default: the ground a take-off, landing or mission reference
        starts or ends on, else 1 m below the reference's start), or None."""
        if isinstance(self.ground, Ground):
            return self.ground.height
        if self.ground == "default":
            ref = self.reference()
            level = getattr(ref, "ground_level", None)
            if level is not None:
                return float(level)
            return float(np.asarray(ref.sample(np.array([0.0])).position)[0, 2]) - 1.0
        return self.ground  # type: ignore[return-value]

    def simulated_duration(self) -> float:
        """Simulated time [s], rounded to the plant step."""
        d = self.reference().suggested_duration if self.duration is None else self.duration
        return round(d / self.plant_dt) * self.plant_dt

    def latency(self) -> LatencyConfig | None:
        """What the controller compensates (:attr:`latency_compensation`), or None."""
        if not self.latency_compensation:
            return None
        delay = self.delay
        computation = "measured" if delay.kind == "measured" else (delay.seconds if delay.kind == "fixed" else 0.0)
        config = LatencyConfig(sensor_latency=self.effective_plant().sensors.latency, computation_delay=computation)
        return config if config.active else None

    def _controller_for(self, airframe: Airframe, reference: Any) -> Any:
        threshold = self.authority_threshold
        latency = self.latency()
        share = self.lateral_force_share
        base, _, inner = self.controller.partition("+")
        observer: Any = self.observer
        if inner == "indi" and self.observer:
            observer = ObserverConfig(estimate_torque=False)  # INDI measures the torque
        if base == "lqr":
            outer: Any = LQRController(airframe, reference, period=self.lqr_period, observer=observer,
                                       authority_threshold=threshold, latency=latency,
                                       motor_model=self.uses_motor_model, lateral_force_share=share)
        elif base == "se3":
            outer = GeometricController(airframe, reference, period=self.lqr_period, observer=observer,
                                        authority_threshold=threshold, latency=latency,
                                        motor_model=self.uses_motor_model,
                                        gains=GeometricGains(lateral_force_share=share))
        else:
            outer = None
        if outer is not None:
            return INDIController(outer) if inner == "indi" else outer
        return NMPC(airframe, horizon=self.horizon, dt=self.dt, reference=reference, solver=self.solver,
                    weights=self.weights, observer=self.observer, control_period=self.mpc_period,
                    authority_threshold=threshold, latency=latency, motor_model=self.uses_motor_model,
                    rotor_aerodynamics=self.rotor_aerodynamics,
                    lateral_force_share=None if math.isinf(share) else share)

    @property
    def uses_motor_model(self) -> bool:
        """Whether the NMPC (or the LQR's observer) of this scenario models the motor lag: :attr:`motor_model`,
        or when None :func:`controllers.mpc.config.motor_model_default`: when the airframe gives motor dynamics and
        the plant's rotors lag (not on the ideal plant, whose rotors follow their command at once)."""
        if self.motor_model is not None:
            return bool(self.motor_model)
        return motor_model_default(self.airframe, not self.effective_plant().motors.ideal)

    def build_controller(self, reference: Any) -> Any:
        """The controller of this scenario, tracking ``reference``: the one for the airframe, wrapped in a
        :class:`~controllers.tracking.failover.FailoverController` when rotor failures are told to it (a
        controller per told failure set) or when a detector decides (a controller per single loss, built now:
        the gain schedule; the NMPC's share its compiled step, :meth:`~controllers.mpc.nmpc.NMPC.for_failed_rotors`)."""
        from ..failure_detection import FailureDetector
        from .failover import FailoverController

        healthy = self._controller_for(self.airframe, reference)
        detect = self.failure_detection == "detect"
        told = [] if detect else sorted((ev for ev in self.failures if ev.detection_delay is not None),
                                        key=lambda ev: ev.time + ev.detection_delay)
        if not told and not detect:
            return healthy
        sets: list[tuple[int, ...]] = []
        if detect:
            working = [i for i in range(self.airframe.n_rotors) if i not in self.airframe.failed_rotors]
            sets = [(i,) for i in working]
        failed: list[int] = []
        for ev in told:
            failed.append(ev.index)
            sets.append(tuple(sorted(failed)))
        schedule, notes = {}, []
        for key in dict.fromkeys(sets):
            damaged = self.airframe.with_failed_rotors(list(key))
            try:  # the NMPC of the damaged vehicle runs the healthy one's compiled step, configured for the loss
                schedule[key] = healthy.for_failed_rotors(list(key)) if isinstance(healthy, NMPC) else \
                    self._controller_for(damaged, reference)
            except MrctrlError as exc:
                if detect and not any(ev.index in key for ev in self.failures):
                    continue  # a loss that does not happen in this run: nothing to say
                notes.append(f"no controller for {damaged.name!r} ({exc}); the failure of motor(s) "
                             f"{[i + 1 for i in key]} is not acted on")
                schedule[key] = None
                continue
            trim = getattr(schedule[key], "trim", None) or getattr(getattr(schedule[key], "ocp", None), "trim", None)
            if trim is not None and trim.status.value == "marginal" and any(ev.index in key for ev in self.failures):
                notes.append(f"after the loss of motor(s) {[i + 1 for i in key]} the analysis finds an equilibrium "
                             "only with rotors on their limits (marginal): no controllable static hover")
        detector = FailureDetector(self.airframe, healthy.period, self.uses_motor_model) if detect else None
        return FailoverController(healthy, schedule, [(ev.time + ev.detection_delay, ev.index) for ev in told],
                                  detector, notes)

    def label(self) -> str:
        """A one-line description for plot titles."""
        solver = f" ({self.solver})" if self.controller == "mpc" else ""
        return f"{self.controller}{solver}, {self.trajectory_name}, gust {self.gust}, seed {self.seed}"


def scenario_dict(s: TrackingScenario) -> dict[str, Any]:
    """The scenario as JSON-friendly values (written into ``metrics.json``)."""
    return {
        "trajectory": s.trajectory_name, "reference_options": dict(s.reference_options), "gust": s.gust, "seed": s.seed,
        "controller": s.controller, "solver": s.solver if s.controller == "mpc" else None,
        "airframe": s.airframe.name, "tilt_deg": s.airframe.tilt_deg,
        "scheme": None if s.airframe.layout is None else s.airframe.layout.scheme,
        "observer": s.observer, "control_period": s.mpc_period if s.controller == "mpc" else s.lqr_period,
        "horizon": s.horizon if s.controller == "mpc" else None, "dt": s.dt if s.controller == "mpc" else None,
        "plant_dt": s.plant_dt, "duration": s.simulated_duration(), "authority_threshold": s.authority_threshold,
        "plant": s.plant.name, "plant_model": s.effective_plant().to_dict(), "sensor_noise": s.sensor_noise,
        "delay": s.delay.describe(),
        "failures": [{"motor": ev.motor, "time": ev.time, "detection_delay": ev.detection_delay, "mode": ev.mode,
                      **({"efficiency": ev.efficiency} if ev.mode == "efficiency" else {})} for ev in s.failures],
        "failure_detection": s.failure_detection,
        "ground": s.ground_height(), "lost_threshold": s.lost_threshold, "degraded_fraction": s.degraded_fraction,
        "saturation_limit": s.saturation_limit, "activity_limit": s.rules.activity_limit,
        "latency_compensation": s.latency_compensation,
        "motor_model": s.uses_motor_model,
        "rotor_aerodynamics": s.rotor_aerodynamics if s.controller == "mpc" else None,
        "lateral_force_share": None if math.isinf(s.lateral_force_share) else s.lateral_force_share,
    }
