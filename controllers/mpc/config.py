"""Frozen, validated configuration of the nonlinear MPC: cost weights and solver / horizon settings.

Units
    Weights are on squared errors of the 12-state Euler prediction (see :mod:`mrctrl.conventions`):
    position [1/m^2], attitude (ZYX Euler angles) [1/rad^2], velocity [s^2/m^2], body rates [s^2/rad^2].
    The input weight acts on the normalised deviation from hover, ``(u - u_hover) / u_max`` with
    ``u = omega^2`` and ``u_max = omega_max^2`` (dimensionless), so that it does not depend on the propeller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from mrctrl.capability import check_authority_threshold
from mrctrl.errors import InputError
from mrctrl.validation import axis_triple

SOLVER_NAMES: tuple[str, ...] = ("fast", "rti", "rti-dense", "ipopt", "sqp", "fatrop")
"""Solver names accepted by :class:`MPCConfig` (``"rti"`` is an alias of ``"fast"``); see
:mod:`controllers.mpc.solvers` for what each one is."""

TERMINAL_COSTS: tuple[str, ...] = ("dare", "scaled")

RECOVERY_STAGES: tuple[str, ...] = ("reseed", "ipopt")
"""Recovery stages of the real-time iterations after a failed step, in the order they run (the table in
:mod:`controllers.mpc.results`)."""



def motor_model_default(airframe: Any, motors_lag: bool = True) -> bool:
    """Whether the NMPC should predict with ``airframe``'s motor lag (``MPCConfig.motor_model``): when the
    airframe gives motor dynamics and the rotors of the vehicle flown lag at all (``motors_lag``: False for the
    ideal plant, the paper's model with rotors that follow their command at once).

    Measured (bench/README.md): a lag the model does not have destroys the NMPC (the 30 g quadrotor's 72 ms
    motors: divergence without the model, 0.5 cm RMSE with it on the figure-eight in a 3 m/s wind; the
    tangential 20 deg hexarotor with 50/100 ms motors and 20 ms sensor latency, its airframe saying 30/60 ms:
    without the model 2 of 6 runs crash, at 100/200 ms 6 of 6; with it 12 of 12 complete with 0.2-0.9 cm);
    a lag the vehicle does not have costs as much the other way (the 30 g quadrotor on the ideal plant with
    the 72 ms model: 23 cm against 0.5 cm without)."""
    motor = getattr(airframe, "motor", None)
    return bool(motors_lag) and motor is not None and not motor.ideal


def _positive(owner: str, name: str, value: Any, allow_none: bool = False, allow_zero: bool = False) -> Any:
    if value is None and allow_none:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{owner}.{name} must be a number, got {value!r}") from exc
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise InputError(f"{owner}.{name} must be {'>= 0' if allow_zero else '> 0'} and finite, got {value!r}")
    return v


@dataclass(frozen=True)
class MPCWeights:
    """Diagonal quadratic weights of the tracking cost (units in the module docstring).

    Attributes
        position, attitude, velocity, rates: per-axis stage weights (x, y, z) / (roll, pitch, yaw) /
            (vx, vy, vz) / (p, q, r); a single number is used for all three axes.
        input: weight on ``((u - u_hover) / u_max)^2`` per rotor.
        terminal: ``"dare"`` - the terminal weight is the discrete-time LQR cost-to-go of the hover
            linearisation (infinite-horizon tail, the usual stabilising choice); ``"scaled"`` - the stage
            state weight times ``terminal_scale``.
        terminal_scale: factor for ``terminal="scaled"``.

    The position weight (400 / m^2) was raised from (60, 60, 80) once the controller predicted over the
    sensor latency (:mod:`controllers.latency`): on the realistic plant in moderate Dryden turbulence it takes
    the paper's hexarotor from 3.9 to 2.2 cm median RMSE on the figure-eight (SE(3): 3.4 cm), and every
    cell of {flat, tangential 20, radial 20} x {figure8, lateral, hover} the same way (bench/README.md).
    """

    position: Any = (400.0, 400.0, 400.0)
    attitude: Any = (100.0, 100.0, 30.0)
    velocity: Any = (6.0, 6.0, 6.0)
    rates: Any = (1.0, 1.0, 1.0)
    input: float = 0.3
    terminal: str = "dare"
    terminal_scale: float = 10.0

    def __post_init__(self) -> None:
        for name in ("position", "attitude", "velocity", "rates"):
            object.__setattr__(self, name, axis_triple(f"MPCWeights.{name}", getattr(self, name), allow_zero=True))
        object.__setattr__(self, "input", _positive("MPCWeights", "input", self.input))
        if self.terminal not in TERMINAL_COSTS:
            raise InputError(f"MPCWeights.terminal must be one of {TERMINAL_COSTS}, got {self.terminal!r}")
        object.__setattr__(self, "terminal_scale",
                           _positive("MPCWeights", "terminal_scale", self.terminal_scale, allow_zero=True))
        if min(self.position + self.attitude + self.velocity + self.rates) <= 0 and self.terminal == "dare":
            raise InputError("MPCWeights: terminal='dare' needs every state weight > 0 (the Riccati equation "
                             f"needs a positive definite state weight), got {self.state_diagonal().tolist()}")

    def state_diagonal(self) -> np.ndarray:
        """The stage state weight diagonal (12,) in the Euler state order."""
        return np.array(self.position + self.attitude + self.velocity + self.rates, dtype=float)


@dataclass(frozen=True)
class MPCConfig:
    """Settings of :class:`~controllers.mpc.nmpc.NMPC`.

    Attributes
        horizon: number of shooting intervals N.
        dt: shooting interval [s] (prediction step); the horizon spans ``horizon * dt`` seconds.
        substeps: RK4 steps per shooting interval (the model's ``rk4_step(dt, substeps)``).
        weights: cost weights.
        solver: one of :data:`SOLVER_NAMES` (``"fast"``: real-time iteration, the whole step compiled, the QP
            solved on the OCP structure by Riccati recursions (active set, then interior point), HPIPM when
            needed; ``"rti-dense"``: the same iterate with a condensed QP and DAQP from Python; ``"ipopt"``:
            warm-started IPOPT; ``"sqp"``: sqpmethod + HPIPM with Gauss-Newton Hessian; ``"fatrop"``).
        control_period: controller period [s] (the :class:`~mrctrl.protocols.Controller` ``period``);
            ``None`` means ``dt``. When it differs from ``dt`` the warm start is the previous plan
            interpolated at the new time.
        rate_limit: bound on ``|d(omega^2)/dt|`` [rad^2/s^3] between consecutive inputs (and against the
            previously applied command), or None. Supported by ``"fast"``, ``"rti-dense"`` and ``"ipopt"``.
        max_tilt_deg: hard bound on |roll| and |pitch| [deg] of the predicted states k >= 1, or None.
        idle_speed_fraction: lowest rotor speed the MPC plans, as a fraction of ``omega_max`` (working rotors;
            the bound is ``max(omega_min, min(fraction * omega_max, omega_hover))^2``, so a rotor that the
            hover trim stops - e.g. opposite a failed one - may still stop). Motors are not stopped in flight, and it
            keeps the gyroscopic term's Jacobian (d sqrt(u)/du, unbounded at u = 0) finite, which the QP needs
            to stay well conditioned. 0 plans down to ``airframe.rotor_limits()``.
        max_iterations: iteration limit per solve; None = solver default (``"fast"``: 1, i.e. one QP per
            step, also ``"rti-dense"``; ``"sqp"``: 10; ``"ipopt"``/``"fatrop"``: 100).
        tolerance: convergence tolerance of the iterative solvers (``"fast"``/``"rti-dense"`` with more than one
            iteration stops once the largest input step is below ``tolerance`` in u/u_max).
        max_solve_time: wall-time limit per solve [s] for IPOPT, or None.
        compile: compile the model Functions to C (cached by :mod:`mrctrl.codegen`).
        raise_on_failure: raise :class:`~mrctrl.errors.SolverError` instead of returning a fallback.
        authority_threshold: the actuation verdict's threshold (:func:`mrctrl.capability.capability`;
            None = its default): the targets hold the full pose on a fully actuated airframe and vector
            the thrust otherwise.
        lateral_force_share: full pose only: the share of the airframe's lateral force at zero moment
            (:attr:`mrctrl.capability.Capability.lateral_force`) the targets ask at the reference attitude
            before their attitude tilts toward the demand (:func:`controllers.targets.relieved_attitude`,
            the LQR's and SE(3)'s rule); None keeps the reference attitude whatever the demand.
        recovery: what the real-time iterations (``"fast"``, ``"rti-dense"``) try, in this order, when a step's
            QP fails (not certified, infeasible, an exception, a non-finite plan) before applying the previous
            plan or the hover trim: a subset of :data:`RECOVERY_STAGES` (``"reseed"``: the RTI again from the
            targets of the current airframe with up to ``recovery_iterations`` SQP iterations; ``"ipopt"``:
            one warm-started IPOPT solve within ``recovery_time``). ``()`` disables it. The nominal iterate is
            not affected: the chain runs only after a failed step. Ignored by the other solvers.
        recovery_iterations: SQP iterations (certified QPs) of the ``"reseed"`` stage.
        recovery_time: wall-time budget [s] of the ``"ipopt"`` stage (IPOPT's ``max_wall_time``); None = the
            control period. The stage is skipped when the step has already used its control period.
        motor_model: the airframe's nominal motor lag in the prediction model (rotor speeds as states, the
            commanded speeds as inputs: :mod:`controllers.mpc.ocp`), in every solver and the C export; needs
            ``Airframe.motor``. :func:`motor_model_default` is the rule tracking runs use.
        rotor_aerodynamics: the airframe's nominal rotor drag and axial inflow in the prediction model and in
            the observer the NMPC builds (:func:`mrctrl.model.build_model`), so that the observer estimates only
            what is left; the C export carries it too.
    """

    horizon: int = 20
    dt: float = 0.05
    substeps: int = 1
    weights: MPCWeights = field(default_factory=MPCWeights)
    solver: str = "fast"
    control_period: float | None = None
    rate_limit: float | None = None
    max_tilt_deg: float | None = None
    idle_speed_fraction: float = 0.1
    max_iterations: int | None = None
    tolerance: float = 1e-6
    max_solve_time: float | None = None
    compile: bool = True
    raise_on_failure: bool = False
    authority_threshold: float | None = None
    lateral_force_share: float | None = 0.8
    recovery: tuple[str, ...] = ("reseed",)
    recovery_iterations: int = 3
    recovery_time: float | None = None
    motor_model: bool = False
    rotor_aerodynamics: bool = False

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if isinstance(self.horizon, bool) or int(self.horizon) != self.horizon or self.horizon < 1:
            raise InputError(f"MPCConfig.horizon must be a positive integer, got {self.horizon!r}")
        set_(self, "horizon", int(self.horizon))
        set_(self, "dt", _positive("MPCConfig", "dt [s]", self.dt))
        if isinstance(self.substeps, bool) or int(self.substeps) != self.substeps or self.substeps < 1:
            raise InputError(f"MPCConfig.substeps must be a positive integer, got {self.substeps!r}")
        set_(self, "substeps", int(self.substeps))
        if not isinstance(self.weights, MPCWeights):
            raise InputError(f"MPCConfig.weights must be an MPCWeights, got {type(self.weights).__name__}")
        if self.solver not in SOLVER_NAMES:
            raise InputError(f"MPCConfig.solver must be one of {SOLVER_NAMES}, got {self.solver!r}")
        if self.solver == "rti":
            set_(self, "solver", "fast")
        set_(self, "control_period",
             _positive("MPCConfig", "control_period [s]", self.control_period, allow_none=True))
        if self.control_period is not None and self.control_period > self.horizon * self.dt:
            raise InputError(f"MPCConfig.control_period must not exceed the horizon {self.horizon * self.dt:g} s, "
                             f"got {self.control_period!r}")
        set_(self, "rate_limit", _positive("MPCConfig", "rate_limit [rad^2/s^3]", self.rate_limit, allow_none=True))
        if self.rate_limit is not None and self.solver in ("sqp", "fatrop"):
            raise InputError(f"MPCConfig.rate_limit couples consecutive stages, which the structured QP of "
                             f"solver={self.solver!r} cannot express; use solver='fast', 'rti-dense' or 'ipopt'")
        set_(self, "max_tilt_deg", _positive("MPCConfig", "max_tilt_deg", self.max_tilt_deg, allow_none=True))
        if self.max_tilt_deg is not None and self.max_tilt_deg >= 90:
            raise InputError(f"MPCConfig.max_tilt_deg must be < 90 deg (ZYX Euler singularity), got "
                             f"{self.max_tilt_deg!r}")
        if isinstance(self.lateral_force_share, bool):
            raise InputError(f"MPCConfig.lateral_force_share must be a number > 0 or None, got "
                             f"{self.lateral_force_share!r}")
        set_(self, "lateral_force_share",
             _positive("MPCConfig", "lateral_force_share", self.lateral_force_share, allow_none=True))
        frac = _positive("MPCConfig", "idle_speed_fraction", self.idle_speed_fraction, allow_zero=True)
        if frac >= 1:
            raise InputError(f"MPCConfig.idle_speed_fraction must be < 1, got {self.idle_speed_fraction!r}")
        set_(self, "idle_speed_fraction", frac)
        if self.max_iterations is not None:
            if isinstance(self.max_iterations, bool) or int(self.max_iterations) != self.max_iterations \
                    or self.max_iterations < 1:
                raise InputError(f"MPCConfig.max_iterations must be a positive integer or None, got "
                                 f"{self.max_iterations!r}")
            set_(self, "max_iterations", int(self.max_iterations))
        set_(self, "tolerance", _positive("MPCConfig", "tolerance", self.tolerance))
        set_(self, "max_solve_time", _positive("MPCConfig", "max_solve_time [s]", self.max_solve_time,
                                               allow_none=True))
        set_(self, "compile", bool(self.compile))
        set_(self, "raise_on_failure", bool(self.raise_on_failure))
        if self.authority_threshold is not None:
            set_(self, "authority_threshold", check_authority_threshold(self.authority_threshold))
        recovery = (self.recovery,) if isinstance(self.recovery, str) else self.recovery
        try:
            recovery = tuple(recovery)
        except TypeError as exc:
            raise InputError(f"MPCConfig.recovery must be a tuple of {RECOVERY_STAGES}, got {self.recovery!r}") from exc
        unknown = [r for r in recovery if r not in RECOVERY_STAGES]
        if unknown or len(set(recovery)) != len(recovery):
            raise InputError(f"MPCConfig.recovery must hold distinct stages of {RECOVERY_STAGES}, got "
                             f"{self.recovery!r}")
        set_(self, "recovery", tuple(r for r in RECOVERY_STAGES if r in recovery))  # they run in this order
        if isinstance(self.recovery_iterations, bool) or int(self.recovery_iterations) != self.recovery_iterations \
                or self.recovery_iterations < 1:
            raise InputError(f"MPCConfig.recovery_iterations must be a positive integer, got "
                             f"{self.recovery_iterations!r}")
        set_(self, "recovery_iterations", int(self.recovery_iterations))
        set_(self, "recovery_time", _positive("MPCConfig", "recovery_time [s]", self.recovery_time, allow_none=True))
        if not isinstance(self.motor_model, bool):
            raise InputError(f"MPCConfig.motor_model must be True or False, got {self.motor_model!r}")
        if not isinstance(self.rotor_aerodynamics, bool):
            raise InputError(f"MPCConfig.rotor_aerodynamics must be True or False, got {self.rotor_aerodynamics!r}")

    @property
    def period(self) -> float:
        """The controller period [s] (``control_period`` or ``dt``)."""
        return self.dt if self.control_period is None else self.control_period

    @property
    def iteration_limit(self) -> int:
        """``max_iterations`` or the solver's default."""
        if self.max_iterations is not None:
            return self.max_iterations
        return {"fast": 1, "rti-dense": 1, "sqp": 10}.get(self.solver, 100)

    def replace(self, **changes: Any) -> MPCConfig:
        """A validated copy with some fields changed."""
        known = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise InputError(f"MPCConfig has no field(s) {unknown}; known: {sorted(known)}")
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return MPCConfig(**values)
