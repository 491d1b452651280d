"""Closed- and open-loop simulation: the plant (:mod:`mrctrl.plant`; by default the paper's model of
:mod:`mrctrl.model`) under an rpm schedule or a feedback controller, with wind, disturbances, computation
delay, rotor failures and the ground.

The plant is the 13-state quaternion model (no gimbal lock), plus the n rotor speeds when the plant's motors
have dynamics. Two integrators:

* ``method="rk4"`` (default, fast path): fixed-step RK4 at ``dt``; blocks of steps run inside one compiled
  CasADi ``mapaccum`` Function (one C call per block or per control period), not a Python loop per step;
* ``method="cvodes"``: CasADi's adaptive BDF integrator (SUNDIALS CVODES) over each step, tight tolerances,
  for accuracy checks.

Inputs are either an :class:`RpmSchedule` (open loop, e.g. the paper's Table 2) or a
:class:`~mrctrl.protocols.Controller` run every ``controller.period`` with a zero-order hold. What reaches the
motors is the command clipped to the rotor limits, after the :class:`~mrctrl.plant.Delay` (``none``: at the
control instant; ``fixed``; ``measured``: after the controller's solve time, its CPU time in the simulating
thread, a late solve holding the previous command), with failed rotors
(:class:`~mrctrl.plant.RotorFailureEvent`, from their failure time on) as their mode says: at zero (a propeller
off, its speed zeroed at once; a motor that coasts down), held (stuck) or scaled (lost efficiency). The
controller sees the plant's :class:`~mrctrl.plant.SensorModel` measurement.

A controller runs one Python ``step`` call per control period, or -- when it offers its step as a CasADi
Function (:class:`~mrctrl.protocols.CompiledController`, e.g. the LQR and the SE(3) controller of
:mod:`controllers`) and the run allows it -- in compiled blocks: the control law and the plant steps of 100
control periods (1000 plant steps) in one C call (:mod:`mrctrl.closed_loop`; ``loop`` in :func:`simulate` says
when), with the same result up to rounding.

A run ends with an :class:`ExitStatus`: ``completed``; ``crashed`` (z below the ``ground`` plane, when one is
given); ``non_finite`` or ``diverged`` (|position| or |body rate| beyond the bounds); ``controller_error`` (the
controller raised, or returned anything but a finite real vector of n commands: a string, a dict, a ragged
or mis-shaped array, complex numbers). No non-finite command ever reaches a rotor.
"""

from __future__ import annotations

import enum
import functools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import casadi as ca
import numpy as np

from .airframe import Airframe
from .closed_loop import (
    BlockRunner,
    CompiledLaw,
    NotCompilable,
    PlantStep,
    block_function,
    delay_line_size,
    sensor_slot_size,
)
from .codegen import compile_function
from .conventions import (
    N_EULER_STATES,
    N_QUATERNION_STATES,
    Q_POS,
    Q_QUAT,
    Q_RATES,
    Q_VEL,
    euler_state_to_quaternion_state,
    quaternion_to_euler,
    rad_s_to_rpm,
    rpm_to_rad_s,
)
from .errors import InputError
from .ground import Ground, GroundCheck, get_ground
from .model import build_model
from .plant import (
    Delay,
    PlantModel,
    RotorFailureEvent,
    Sensors,
    TrueVehicle,
    check_failure_events,
    get_plant,
    parameter_slices,
    parameter_vector,
    parse_delay,
    plant_rk4_step,
)
from .progress import progress as progress_bar
from .protocols import CompiledController, Controller, WindField
from .results import Result, Severity, Status
from .validation import positive

_BLOCK = 1000  # plant steps per compiled call
_BATTERY_BLOCK = 10  # plant steps of an open-loop run with a battery over which its voltage is held
MAX_SAMPLES: int = 10_000_000
"""Most plant samples one run may store (about 2 GB of states, inputs and wind); longer runs are refused."""


class ExitStatus(Status):
    """Why a simulation ended (severities as in :mod:`mrctrl.results`)."""

    COMPLETED = ("completed", Severity.OK)
    CRASHED = ("crashed", Severity.FAILED)  # z went below the ground plane
    NON_FINITE = ("non_finite", Severity.FAILED)  # a state became NaN/inf
    DIVERGED = ("diverged", Severity.FAILED)  # position or body rate beyond the divergence bounds
    CONTROLLER_ERROR = ("controller_error", Severity.FAILED)  # the controller raised or returned a bad command
    LANDED = ("landed", Severity.OK)  # completed, resting on the ground after soft touchdowns (mrctrl.ground)
    BATTERY_EMPTY = ("battery_empty", Severity.FAILED)  # the battery reached its cut-off voltage (mrctrl.battery)


@dataclass(frozen=True)
class RpmSchedule:
    """Piecewise-constant rotor speeds: ``rpm[k]`` (n,) from ``times[k]`` [s] until the next time.

    Example (the paper's Table 2): ``RpmSchedule((0, 5), ((3480,)*6, (3480, 3480, 3479, 3481, 3479, 3481)))``.
    """

    times: tuple[float, ...]
    rpm: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        times = tuple(float(t) for t in self.times)
        rpm = tuple(tuple(float(v) for v in row) for row in self.rpm)
        if len(times) != len(rpm) or not times:
            raise InputError(f"RpmSchedule needs one rpm row per time, got {len(times)} times, {len(rpm)} rows")
        if any(b <= a for a, b in zip(times, times[1:], strict=False)) or not all(map(math.isfinite, times)):
            raise InputError(f"RpmSchedule.times must be finite and increasing, got {times}")
        widths = {len(r) for r in rpm}
        if len(widths) != 1:
            raise InputError(f"RpmSchedule.rpm rows must have equal length, got lengths {sorted(widths)}")
        flat = np.array(rpm)
        if not np.all(np.isfinite(flat)) or np.any(flat < 0):
            raise InputError(f"RpmSchedule.rpm must be finite and >= 0, got {rpm}")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "rpm", rpm)

    def omega_squared(self, t: np.ndarray) -> np.ndarray:
        """(N, n) inputs u = omega^2 [rad^2/s^2] at times t (before the first time: the first row)."""
        idx = np.clip(np.searchsorted(np.array(self.times), t, side="right") - 1, 0, len(self.times) - 1)
        return rpm_to_rad_s(np.array(self.rpm))[idx] ** 2


NPZ_SCHEMA = 1
"""Schema of :meth:`SimulationResult.to_npz` files (read back by :meth:`SimulationResult.from_npz`)."""


@dataclass(frozen=True)
class SimulationResult(Result):
    """One simulation run (a :class:`mrctrl.results.Result`; ``to_dict()`` gives its status and summary).

    Attributes
        t: (N,) time [s]; states: (N, 13) quaternion states of the true vehicle (see mrctrl.conventions);
        omega_squared: (N, n) commands that reached the motors on [t_k, t_k+1) [rad^2/s^2] (after the delay,
        the rotor limits and failures; the last row repeats); rotor_speed: (N, n) actual rotor speeds
        [rad/s] (the motors' state when they have dynamics, else sqrt of omega_squared); wind: (N, 3) air
        velocity in E [m/s]; status: ExitStatus; message: why it ended; airframe: the nominal airframe;
        method: integrator name; wall_time [s]; controller_log: one dict per control step: t, solve_time [s]
        (the CPU time of the controller's step in the simulating thread, ``time.thread_time``: what the
        controller computed, independent of the machine's load; deadlines and the ``measured`` delay use it),
        wall_time [s] (the same step's wall-clock time, which load and preemption lengthen), status, fallback
        (when the controller reports them), applied_at [s] (when its command reached the motors; None when a
        late solve was dropped), late (the solve took longer than the period, with ``delay="measured"``);
        plant: the :class:`~mrctrl.plant.PlantModel`; vehicle: the true (dispersed) vehicle or None when it is
        the nominal airframe; delay: the :class:`~mrctrl.plant.Delay`; failures: the rotor failures; ground: the
        :class:`~mrctrl.ground.Ground` or None; state_of_charge, battery_voltage: (N,) the battery's state of charge
        and terminal voltage [V] (:mod:`mrctrl.battery`; None without a battery); loop: how the controller ran:
        ``"python"`` (one Python call per control step), ``"compiled"`` (blocks of control periods in one
        compiled call, :mod:`mrctrl.closed_loop`;
        ``solve_time`` and ``wall_time`` in the log are then the block's divided by its control steps, plant
        steps included) or ``"open"`` (an rpm schedule);
        loop_note: why the Python loop ran for a controller (empty when the compiled loop ran).
    """

    t: np.ndarray
    states: np.ndarray
    omega_squared: np.ndarray
    wind: np.ndarray
    status: ExitStatus
    message: str
    airframe: Airframe
    method: str
    wall_time: float
    controller_log: list[dict[str, Any]] = field(default_factory=list)
    rotor_speed: np.ndarray | None = None
    plant: PlantModel = field(default_factory=PlantModel)
    vehicle: TrueVehicle | None = None
    delay: Delay = field(default_factory=Delay)
    failures: tuple[RotorFailureEvent, ...] = ()
    ground: Ground | None = None
    state_of_charge: np.ndarray | None = None
    battery_voltage: np.ndarray | None = None
    loop: str = "python"
    loop_note: str = ""
    _dict_fields: ClassVar[tuple[str, ...]] = ("status", "message", "method", "wall_time", "loop")

    def __post_init__(self) -> None:
        if self.rotor_speed is None:
            object.__setattr__(self, "rotor_speed", np.sqrt(np.maximum(self.omega_squared, 0.0)))

    @property
    def position(self) -> np.ndarray:
        """(N, 3) position in E [m]."""
        return self.states[:, Q_POS]

    @property
    def quaternion(self) -> np.ndarray:
        """(N, 4) attitude quaternions [qw, qx, qy, qz] (B -> E)."""
        return self.states[:, Q_QUAT]

    @property
    def euler(self) -> np.ndarray:
        """(N, 3) ZYX Euler angles [roll, pitch, yaw] [rad]."""
        return quaternion_to_euler(self.states[:, Q_QUAT])

    @property
    def velocity(self) -> np.ndarray:
        """(N, 3) velocity in E [m/s]."""
        return self.states[:, Q_VEL]

    @property
    def rates(self) -> np.ndarray:
        """(N, 3) body rates [p, q, r] in B [rad/s]."""
        return self.states[:, Q_RATES]

    @property
    def rpm(self) -> np.ndarray:
        """(N, n) actual rotor speeds [rpm]."""
        return rad_s_to_rpm(self.rotor_speed)

    @property
    def completed(self) -> bool:
        """True when the run lasted its whole duration."""
        return self.status is ExitStatus.COMPLETED

    def columns(self) -> dict[str, np.ndarray]:
        """Named columns, the unit in each name: t_s; x_m, y_m, z_m (E); roll_rad, pitch_rad, yaw_rad (ZYX);
        vx_m_s, vy_m_s, vz_m_s (E); p_rad_s, q_rad_s, r_rad_s (B); qw, qx, qy, qz; u1_rad2_s2 .. un (the
        commands that reached motors 1..n); rpm1 .. rpmn (actual speeds); wind_x_m_s, wind_y_m_s, wind_z_m_s.
        Motor numbers are 1-based."""
        cols: dict[str, np.ndarray] = {"t_s": self.t}
        for i, name in enumerate(("x_m", "y_m", "z_m")):
            cols[name] = self.position[:, i]
        eul = self.euler
        for i, name in enumerate(("roll_rad", "pitch_rad", "yaw_rad")):
            cols[name] = eul[:, i]
        for i, name in enumerate(("vx_m_s", "vy_m_s", "vz_m_s")):
            cols[name] = self.velocity[:, i]
        for i, name in enumerate(("p_rad_s", "q_rad_s", "r_rad_s")):
            cols[name] = self.rates[:, i]
        for i, name in enumerate(("qw", "qx", "qy", "qz")):
            cols[name] = self.quaternion[:, i]
        for i in range(self.omega_squared.shape[1]):
            cols[f"u{i + 1}_rad2_s2"] = self.omega_squared[:, i]
        rpm = self.rpm
        for i in range(rpm.shape[1]):
            cols[f"rpm{i + 1}"] = rpm[:, i]
        for i, name in enumerate(("wind_x_m_s", "wind_y_m_s", "wind_z_m_s")):
            cols[name] = self.wind[:, i]
        return cols

    def to_csv(self, path: str | Path) -> Path:
        """Write the named columns (see :meth:`columns`) as CSV with a header row, atomically; returns the path."""
        from .output import write_text

        cols = self.columns()
        import io

        buf = io.StringIO()
        np.savetxt(buf, np.column_stack(list(cols.values())), delimiter=",", header=",".join(cols), comments="",
                   fmt="%.10g")
        return write_text(path, buf.getvalue())

    def to_npz(self, path: str | Path, extra: dict[str, np.ndarray] | None = None) -> Path:
        """Write the named columns, the exact states, status, message, the airframe and the schema as a
        compressed NPZ file (read back by :meth:`from_npz`), atomically; returns the path. ``extra``: more
        named arrays stored beside them (a tracking run's reference and errors), ignored by :meth:`from_npz`."""
        import json
        import os
        import secrets

        from .airframe_io import airframe_to_dict
        from .output import mrctrl_version

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.parent / f".{path.name}.tmp-{os.getpid()}-{secrets.token_hex(3)}.npz"
        try:
            np.savez_compressed(tmp, schema=NPZ_SCHEMA, mrctrl_version=mrctrl_version(), status=self.status.value,
                                message=self.message, method=self.method, wall_time=self.wall_time,
                                airframe=json.dumps(airframe_to_dict(self.airframe)), states=self.states,
                                omega_squared=self.omega_squared, rotor_speed=self.rotor_speed, wind_xyz=self.wind,
                                **self.columns(), **(extra or {}))
            os.replace(tmp, path)
        finally:
            if tmp.exists():
                tmp.unlink()
        return path

    @classmethod
    def from_npz(cls, path: str | Path) -> SimulationResult:
        """A result read back from :meth:`to_npz` (the controller log is not stored); InputError naming the
        file when it is not such a file or of a newer schema."""
        import json

        from .airframe_io import airframe_from_dict

        p = Path(path)
        try:
            with np.load(p, allow_pickle=False) as data:
                schema = int(data["schema"])
                if schema > NPZ_SCHEMA:
                    raise InputError(f"{str(p)!r}: simulation schema {schema} is newer than this mrctrl reads "
                                     f"({NPZ_SCHEMA})")
                return cls(t=np.array(data["t_s"]), states=np.array(data["states"]),
                           omega_squared=np.array(data["omega_squared"]), wind=np.array(data["wind_xyz"]),
                           status=ExitStatus(str(data["status"])), message=str(data["message"]),
                           airframe=airframe_from_dict(json.loads(str(data["airframe"])), source=str(p)),
                           method=str(data["method"]), wall_time=float(data["wall_time"]),
                           rotor_speed=np.array(data["rotor_speed"]))
        except (OSError, KeyError, ValueError) as exc:
            if isinstance(exc, InputError):
                raise
            raise InputError(f"{str(p)!r} is not a simulation file written by SimulationResult.to_npz: {exc}") \
                from exc

    def plot(self, path: str | Path | None = None, title: str | None = None) -> Any:
        """Position and attitude against time (the paper's Fig. 9 style); saved to ``path`` if given."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        for i, lab in enumerate(("X", "Y", "Z")):
            ax1.plot(self.t, self.position[:, i], label=lab)
        ax1.set_ylabel("position in E [m]")
        ax1.legend(loc="best")
        ax1.grid(True, alpha=0.3)
        eul = np.degrees(self.euler)
        for i, lab in enumerate(("roll", "pitch", "yaw")):
            ax2.plot(self.t, eul[:, i], label=lab)
        ax2.set_ylabel("attitude [deg]")
        ax2.set_xlabel("time [s]")
        ax2.legend(loc="best")
        ax2.grid(True, alpha=0.3)
        fig.suptitle(title or f"{self.airframe.name}: simulation ({self.status.value})")
        fig.tight_layout()
        if path is not None:
            from .output import save_figure

            save_figure(fig, path, dpi=120)
            plt.close(fig)
        return fig


@functools.lru_cache(maxsize=256)
def _compiled_block(airframe: Airframe, dt: float, k: int) -> ca.Function:
    """k RK4 steps of the paper's model in one compiled Function (mapaccum), built once per process and cached
    on disk."""
    step = build_model(airframe).rk4_step(dt)
    return compile_function(step.mapaccum(f"rk4_block_{k}", k))


@functools.lru_cache(maxsize=256)
def _compiled_plant_block(n: int, dt: float, k: int, motors: bool, aerodynamics: bool, slew: bool, ground: bool
                          ) -> ca.Function:
    """k RK4 steps of the parametric plant (:func:`mrctrl.plant.plant_rk4_step`) in one compiled Function:
    ``(x0, U (n, k), W (3, k), D (6, k), p) -> X (nx, k)``; one library serves every dispersed vehicle."""
    step = plant_rk4_step(n, dt, motors=motors, aerodynamics=aerodynamics, slew=slew, ground=ground)
    acc = step.mapaccum(f"plant_acc_{k}", k)
    x0 = ca.MX.sym("x0", step.size1_in(0))
    U, W, D = ca.MX.sym("U", n, k), ca.MX.sym("W", 3, k), ca.MX.sym("D", 6, k)
    p = ca.MX.sym("p", step.size1_in(4))
    X = acc(x0, U, W, D, ca.repmat(p, 1, k))
    name = f"plant_block_{n}_{k}_{int(motors)}{int(aerodynamics)}{int(slew)}{int(ground)}"
    return compile_function(ca.Function(name, [x0, U, W, D, p], [X]))


class _Integrator:
    """Steps the plant over blocks of ``dt`` with inputs given per step (compiled once per block size). With a
    ground, a block is first integrated without the plant's ground terms and kept when the vehicle stayed far
    enough from the ground for them to be exactly zero (:meth:`mrctrl.ground.GroundCheck.far`); else, and until
    the vehicle is far again, with them."""

    def __init__(self, airframe: Airframe, dt: float, method: str, plant: PlantModel, vehicle: TrueVehicle | None,
                 ground: Ground | None = None, ground_check: GroundCheck | None = None):
        self.airframe = airframe
        self.dt = dt
        self.method = method
        self.plant = plant
        self.nominal = vehicle is None
        self.motors = not plant.motors.ideal
        self.nx = N_QUATERNION_STATES + (airframe.n_rotors if self.motors else 0)
        self.params = None if vehicle is None else parameter_vector(vehicle, plant, ground)
        on_ground = ground is not None and (ground.contact or bool(plant.aerodynamics.ground_effect))
        self._flags = (self.motors, not plant.aerodynamics.ideal, plant.motors.slew_limit is not None, on_ground)
        self._check = ground_check if on_ground else None
        self._hubs = vehicle.positions if vehicle is not None else airframe.positions
        self.near = False  # the ground terms were needed in the last block
        self._blocks: dict[tuple[int, bool], tuple[ca.Function, Any, Any]] = {}
        if method == "cvodes":
            n = airframe.n_rotors
            x = ca.SX.sym("x", self.nx)
            pp = ca.SX.sym("p", n + 9)
            if self.nominal:
                ode = build_model(airframe).dynamics_quaternion(x, pp[:n], pp[n:n + 3], pp[n + 3:])
            else:
                from .plant import plant_dynamics

                f = plant_dynamics(n, motors=self._flags[0], aerodynamics=self._flags[1], slew=self._flags[2],
                                   ground=self._flags[3])
                ode = f(x, pp[:n], pp[n:n + 3], pp[n + 3:], ca.DM(self.params))
            self._cvodes = ca.integrator("plant", "cvodes", {"x": x, "p": pp, "ode": ode}, 0.0, dt,
                                         {"abstol": 1e-12, "reltol": 1e-12, "max_num_steps": 100000})

    @property
    def has_ground(self) -> bool:
        """Whether the plant has ground terms (contact or ground effect)."""
        return self._check is not None

    def far(self, x0: np.ndarray, xs: np.ndarray) -> bool:
        """Whether the ground terms were exactly zero from ``x0`` through the states ``xs``."""
        assert self._check is not None
        both = np.vstack([x0[None, :N_QUATERNION_STATES], xs[:, :N_QUATERNION_STATES]])
        radius = self.airframe.propeller_radius if self.plant.aerodynamics.ground_effect else 0.0
        return self._check.far(both, self._hubs, radius, self.dt)

    def plant_step(self, ground: bool | None = None) -> PlantStep:
        """The RK4 step Function the blocks are made of, for a compiled closed loop
        (:mod:`mrctrl.closed_loop`); ``ground`` False: without the ground terms (None: the plant's own)."""
        if self.nominal:
            step = build_model(self.airframe).rk4_step(self.dt)
            return PlantStep(step, False, False, ("model", self.airframe, self.dt))
        flags = (*self._flags[:3], self._flags[3] if ground is None else bool(ground) and self._flags[3])
        step = plant_rk4_step(self.airframe.n_rotors, self.dt, motors=flags[0], aerodynamics=flags[1],
                              slew=flags[2], ground=flags[3])
        return PlantStep(step, True, self.motors, ("plant", self.airframe.n_rotors, self.dt, *flags))

    def block(self, k: int, ground: bool | None = None) -> tuple[ca.Function, Any, Any]:
        """The compiled k-step Function with its call buffer (``ground`` as in :meth:`plant_step`). The tuple
        keeps the Function alive for as long as the buffer is used (a buffer does not own its Function)."""
        g = self._flags[3] if ground is None else bool(ground) and self._flags[3]
        if (k, g) not in self._blocks:
            if self.nominal:
                f = _compiled_block(self.airframe, self.dt, k)
            else:
                f = _compiled_plant_block(self.airframe.n_rotors, self.dt, k, *self._flags[:3], g)
            buf, trigger = f.buffer()
            self._blocks[k, g] = (f, buf, trigger)
        return self._blocks[k, g]

    def _run_block(self, k: int, ground: bool, args: list[np.ndarray]) -> np.ndarray:
        _f, buf, trigger = self.block(k, ground)
        out = np.empty((k, self.nx))
        for i, a in enumerate(args):
            buf.set_arg(i, memoryview(a))
        buf.set_res(0, memoryview(out))
        trigger()
        return out

    def run(self, x0: np.ndarray, u: np.ndarray, wind: np.ndarray, dist: np.ndarray) -> np.ndarray:
        """States after each of the k steps, (k, nx); inputs u (k, n), wind (k, 3), dist (k, 6)."""
        k = u.shape[0]
        if self.method == "rk4":
            # CasADi is column-major: a C-ordered (k, m) array is the (m, k) matrix it expects.
            args = [np.ascontiguousarray(x0, dtype=float), np.ascontiguousarray(u, dtype=float),
                    np.ascontiguousarray(wind, dtype=float), np.ascontiguousarray(dist, dtype=float)]
            if not self.nominal:
                args.append(np.ascontiguousarray(self.params, dtype=float))
            if not self.has_ground:
                return self._run_block(k, False, args)
            if not self.near:
                out = self._run_block(k, False, args)
                if self.far(x0, out):
                    return out
            out = self._run_block(k, True, args)
            self.near = not self.far(x0, out)
            return out
        xs = np.empty((k, self.nx))
        x = x0
        for i in range(k):
            x = np.array(self._cvodes(x0=x, p=np.concatenate([u[i], wind[i], dist[i]]))["xf"]).ravel()
            x[3:7] /= np.linalg.norm(x[3:7])
            if self.motors:
                x[N_QUATERNION_STATES:] = np.maximum(x[N_QUATERNION_STATES:], 0.0)
            xs[i] = x
        return xs

    def run_chunked(self, x0: np.ndarray, u: np.ndarray, wind: np.ndarray, dist: np.ndarray, chunk: int
                    ) -> np.ndarray:
        """:meth:`run` in blocks of ``chunk`` steps (the last one padded to ``chunk`` and cut), so that only
        one block size is ever compiled and no call asks for more than ``chunk`` steps of memory."""
        k = u.shape[0]
        if self.method != "rk4" or k == chunk:
            return self.run(x0, u, wind, dist)
        out = np.empty((k, self.nx))
        x = x0
        for a in range(0, k, chunk):
            b = min(a + chunk, k)
            xs = self.run(x, _padded(u, a, b, chunk), _padded(wind, a, b, chunk), _padded(dist, a, b, chunk))
            out[a:b] = xs[:b - a]
            x = out[b - 1]
        return out


def _filled(values: np.ndarray) -> np.ndarray:
    """``values`` with each NaN replaced by the last value before it."""
    index = np.where(np.isnan(values), 0, np.arange(values.size))
    return values[np.maximum.accumulate(index)]


def _padded(arr: np.ndarray, a: int, b: int, size: int) -> np.ndarray:
    """Rows a..b of ``arr``, the last one repeated up to ``size`` rows."""
    pad = size - (b - a)
    return np.vstack([arr[a:b], np.repeat(arr[b - 1:b], pad, axis=0)]) if pad else arr[a:b]


def _initial_state(x0: Any, n_rotors: int, motors: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """(13-state, rotor speeds or None) from x0: None (at rest at the origin, level), 12 Euler or 13 quaternion
    entries, or 13 + n (quaternion state and rotor speeds [rad/s], for a plant with motor dynamics)."""
    if x0 is None:
        x = np.zeros(N_QUATERNION_STATES)
        x[3] = 1.0
        return x, None
    try:
        x = np.asarray(x0, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputError(f"x0 must be a state vector of numbers, got {x0!r}") from exc
    speeds = None
    if x.size == N_EULER_STATES:
        x = euler_state_to_quaternion_state(x)
    elif x.size == N_QUATERNION_STATES + n_rotors and motors:
        x, speeds = x[:N_QUATERNION_STATES].copy(), x[N_QUATERNION_STATES:].copy()
    if x.size != N_QUATERNION_STATES:
        raise InputError(f"x0 must have 12 (Euler) or 13 (quaternion) entries"
                         f"{f' or 13 + {n_rotors} (with rotor speeds)' if motors else ''}, got {x.size}")
    if not np.all(np.isfinite(x)) or (speeds is not None and not np.all(np.isfinite(speeds))):
        raise InputError(f"x0 must be finite, got {np.asarray(x0).tolist()}")
    qn = np.linalg.norm(x[3:7])
    if qn < 1e-9:
        raise InputError(f"x0 quaternion must be nonzero, got {x[3:7].tolist()}")
    x[3:7] /= qn
    return x, speeds


def _disturbance_on(disturbance: Any, t: np.ndarray) -> np.ndarray:
    if disturbance is None:
        return np.zeros((t.size, 6))
    try:
        if callable(disturbance):
            d = np.array([np.asarray(disturbance(ti), dtype=float).reshape(6) for ti in t])
        else:
            d = np.broadcast_to(np.asarray(disturbance, dtype=float).reshape(6), (t.size, 6)).copy()
    except (TypeError, ValueError) as exc:
        raise InputError(f"disturbance must be 6 numbers [force in E N, torque in B N m] or a function of t "
                         f"returning them, got {disturbance!r}: {exc}") from exc
    if not np.all(np.isfinite(d)):
        raise InputError("disturbance must be finite [N, N m]")
    return d


def _bad_index(xs: np.ndarray, max_position: float, max_rate: float, ground: GroundCheck | None,
               previous: np.ndarray | None = None) -> tuple[int, ExitStatus | None]:
    """(index of the first bad state of ``xs``, why) or (-1, None); ``previous``: the state before ``xs[0]`` (for
    the ground's touchdown rule; None: the first state)."""
    finite_rows = np.all(np.isfinite(xs), axis=1)
    checks = []
    if not finite_rows.all():
        checks.append((int(np.argmin(finite_rows)), ExitStatus.NON_FINITE))
    x = np.where(finite_rows[:, None], xs[:, :N_QUATERNION_STATES], 0.0)
    big = (np.abs(x[:, Q_POS]).max(axis=1) > max_position) | (np.abs(x[:, Q_RATES]).max(axis=1) > max_rate)
    if big.any():
        checks.append((int(np.argmax(big)), ExitStatus.DIVERGED))
    if ground is not None:
        k, reason = ground.first_crash(x, x[0] if previous is None else previous[:N_QUATERNION_STATES])
        if k >= 0:
            checks.append((k, ExitStatus.CRASHED))
            ground.last_reason = reason
    if not checks:
        return -1, None
    return min(checks, key=lambda c: c[0])


def _end_message(why: ExitStatus, t_bad: float, ground: GroundCheck | None) -> str:
    """The message of a run that ended badly at ``t_bad`` [s] (a crash says what the ground rule saw)."""
    text = f"{why.value} at t = {t_bad:.4g} s"
    if why is ExitStatus.CRASHED and ground is not None and ground.last_reason:
        text += f": {ground.last_reason}"
    return text


def _all_good(xs: np.ndarray, max_position: float, max_rate: float, ground: GroundCheck | None) -> bool:
    """True when :func:`_bad_index` would find nothing (a few reductions; False may be a false alarm, e.g. a
    finite sum that overflowed, which _bad_index then settles)."""
    total = float(xs.sum())
    if not total - total == 0.0:
        return False
    if float(np.abs(xs[:, Q_POS]).max()) > max_position or float(np.abs(xs[:, Q_RATES]).max()) > max_rate:
        return False
    return ground is None or ground.clear(xs)


def _command(out: Any, n: int) -> tuple[np.ndarray | None, str]:
    """The rotor command in a controller's answer: a finite real (n,) vector, else (None, why)."""
    try:
        raw = getattr(out, "omega_squared", out)
    except Exception as exc:  # noqa: BLE001 - a controller's property raising is its error, reported as one
        return None, f"reading its omega_squared raised {type(exc).__name__}: {exc}"
    try:
        arr = np.asarray(raw)
    except Exception as exc:  # noqa: BLE001 - ragged sequences and the like
        return None, f"returned {type(raw).__name__} {raw!r:.80}, not an array ({type(exc).__name__}: {exc})"
    if arr.dtype.kind not in "fiu" or arr.dtype == np.bool_:
        return None, f"returned a command of dtype {arr.dtype} ({type(raw).__name__} {raw!r:.80}); expected {n} " \
                     "real numbers omega^2 [rad^2/s^2]"
    if arr.shape != (n,):
        return None, f"returned a command of shape {arr.shape}; expected ({n},), one omega^2 per rotor"
    arr = arr.astype(float)
    if not np.all(np.isfinite(arr)):
        return None, f"returned a non-finite command {arr.tolist()}"
    return arr, ""


def _log_entry(out: Any, t: float) -> dict[str, Any]:
    entry: dict[str, Any] = {"t": float(t)}
    for key in ("status", "fallback"):
        try:
            val = getattr(out, key)
        except Exception:  # noqa: BLE001 - optional diagnostics of a controller's answer
            continue
        if isinstance(val, enum.Enum):
            val = val.value
        if key == "fallback":
            val = bool(val)
        entry[key] = val
    return entry


def _compiled_law(controller: Any, loop: str, method: str, plant: PlantModel, delay: Delay,
                  events: tuple[RotorFailureEvent, ...], sensor_latency: int | None = 0
                  ) -> tuple[CompiledLaw | None, str]:
    """(the controller's compiled law, or None and why the Python loop runs); ``sensor_latency``:
    :meth:`mrctrl.plant.Sensors.compiled_offset` of the run (None: sensors only the Python loop reproduces)."""
    offer = getattr(controller, "compiled_law", None)
    if not callable(offer):
        return None, f"the controller ({type(controller).__name__}) offers no compiled law"
    reasons = []
    if loop == "python":
        reasons.append("loop='python' was asked for")
    if method != "rk4":
        reasons.append(f"method {method!r} integrates step by step in Python")
    if sensor_latency is None:
        reasons.append(f"the plant {plant.name!r} has sensors that sample slower than the control period or lag by "
                       "more than one period (drawn per control step in Python)")
    if delay.kind == "measured":
        reasons.append("delay 'measured' needs each control step's own CPU time")
    if events:
        reasons.append("rotor failures mid-flight run in Python")
    if plant.battery is not None:
        reasons.append("the battery's charge is integrated in Python")
    if reasons:
        return None, "; ".join(reasons)
    try:
        law = offer()
    except NotCompilable as exc:
        return None, f"the controller has no compiled law here: {exc}"
    except Exception as exc:  # noqa: BLE001 - a broken compiled form: the Python loop runs the controller's step
        return None, f"controller.compiled_law() raised {type(exc).__name__}: {exc}"
    if not isinstance(law, CompiledLaw):
        return None, f"controller.compiled_law() returned a {type(law).__name__}, not a CompiledLaw"
    return law, ""


def _block_runner(law: CompiledLaw, integ: _Integrator, lo: np.ndarray, hi: np.ndarray, per: int, delay: int,
                  ground: bool = False, latency: int | None = None) -> BlockRunner:
    """The compiled block of ``law`` on this plant (built, compiled or loaded) with its call buffer; ``ground``:
    with the plant's ground terms (:class:`_Integrator`); ``latency``: with sensors (:func:`block_function`)."""
    n = lo.size
    if law.n_rotors != n:
        raise InputError(f"the controller's compiled law commands {law.n_rotors} rotors; the airframe has {n}")
    m = max(1, -(-_BLOCK // per))  # control periods per compiled call
    f = block_function(law, integ.plant_step(ground), lo, hi, per, m, delay, latency)
    params = np.zeros(0) if integ.params is None else np.asarray(integ.params, dtype=float)
    runner = BlockRunner(f, integ.nx, law.n_state, law.n_reference, n, law.n_diagnostics, per, m, params.size,
                         delay_line_size(n, per, delay), sensor_slot_size(latency), latency is not None)
    runner.p[:params.size] = params
    return runner


@dataclass(frozen=True)
class _BlockInputs:
    """The inputs of one compiled closed-loop block (:func:`_run_compiled`): the plant state, the delay line and
    the controller state at its start, its control instants and reference rows (padded to the block's size with
    the last ones), the first block's init flags (else None), the wind and disturbance of its plant steps."""

    state: np.ndarray
    line: np.ndarray
    c: np.ndarray
    instants: np.ndarray
    period: float
    rows: np.ndarray
    init: tuple[float, float] | None
    wind: np.ndarray
    dist: np.ndarray
    noise: np.ndarray | None = None  # the sensors' rows of the block's control instants (None: true state)

    def call(self, runner: BlockRunner) -> tuple[int, float, float]:
        """Fill ``runner``'s buffers and call it: (return code, CPU and wall time per control step [s])."""
        count, ks, m = self.instants.size, self.wind.shape[0], runner.m
        nx = self.state.size
        runner.z0[:nx] = self.state
        runner.z0[nx:] = self.line
        runner.c0[:self.c.size] = self.c
        runner.T[:count] = self.instants
        runner.T[count:] = self.instants[-1] + self.period * np.arange(1, m - count + 1)
        nr = self.rows.shape[1]
        runner.R[:count, :nr] = self.rows
        runner.R[count:, :nr] = self.rows[-1]
        runner.init[:] = 0.0
        if self.init is not None:
            runner.init[0] = self.init
        runner.W[:ks] = self.wind
        runner.W[ks:] = self.wind[-1]
        runner.D[:ks] = self.dist
        runner.D[ks:] = self.dist[-1]
        if runner.noise is not None and self.noise is not None:
            runner.noise[:count] = self.noise
            runner.noise[count:] = self.noise[-1]
        start, cpu = time.perf_counter(), time.thread_time()
        returned = runner()
        return returned, (time.thread_time() - cpu) / count, (time.perf_counter() - start) / count


def _run_compiled(law: CompiledLaw, runners: Callable[[bool], BlockRunner], integ: _Integrator, states: np.ndarray,
                  inputs: np.ndarray, t: np.ndarray, wind_grid: np.ndarray, dist_grid: np.ndarray, per: int,
                  steps: int, delay: int, start_speeds: bool,
                  bounds: tuple[float, float, GroundCheck | None], log: list[dict[str, Any]], bar: Any,
                  noise: np.ndarray | None = None) -> tuple[ExitStatus, str, int, np.ndarray]:
    """The closed loop in compiled blocks (:mod:`mrctrl.closed_loop`), filling ``states``, ``inputs`` and
    ``log`` as the Python loop does (``delay``: plant steps between a control instant and its command reaching
    the motors; ``noise``: the sensors' rows of every control instant, :meth:`mrctrl.plant.Sensors.noise_rows`);
    returns (status, message ("" when completed), last kept index, the controller state after the last executed
    control step)."""
    periods = -(-steps // per)  # control steps of the run (the last period may be cut short)
    first = runners(False)
    m = first.m
    nx, nl = integ.nx, first.z0.size - integ.nx
    dt = float(t[1] - t[0]) if steps else 0.0
    instants = t[np.arange(periods) * per]
    applied_at = [((i * per + delay) * dt) for i in range(periods)]  # as the Python loop computes it
    rows = law.reference_rows(instants)
    c = law.initial_state.copy()
    line = np.zeros(nl)
    statuses = (*law.statuses, ("unknown", True))  # the last: a code outside the law's table
    max_position, max_rate, ground = bounds
    near = False
    j = 0
    while j < periods:
        count = min(m, periods - j)
        k0 = j * per
        ks = min(m * per, steps - k0)  # plant steps of this block that belong to the run

        block = _BlockInputs(states[k0], line, c, instants[j:j + count], per * dt, rows[j:j + count],
                             (1.0, 1.0 if start_speeds else 0.0) if j == 0 else None, wind_grid[k0:k0 + ks],
                             dist_grid[k0:k0 + ks], None if noise is None else noise[j:j + count])
        runner = runners(near)
        returned, solve, wall = block.call(runner)
        if integ.has_ground and returned == 0:
            # without the ground terms first; again with them when the vehicle came near the ground
            far = integ.far(states[k0], runner.X[:ks])
            if not near and not far:
                runner = runners(True)
                returned, solve2, wall2 = block.call(runner)
                solve, wall = solve + solve2, wall + wall2
                far = integ.far(states[k0], runner.X[:ks])
            near = not far
        if returned != 0:  # the outputs are not to be trusted: end the run where the block began, said
            return (ExitStatus.CONTROLLER_ERROR, f"the compiled closed loop failed (return code {returned}) in the "
                    f"block starting at t = {instants[j]:.4g} s", k0, c)
        U, codes, xs, applied = runner.U[:count], runner.diag[:count, 0], runner.X[:ks], runner.applied
        if start_speeds and j == 0:
            states[0, N_QUATERNION_STATES:] = np.sqrt(applied[0])  # the first command, clipped
        # where the Python loop would have stopped: a bad command (checked before its period is integrated)
        # or the first bad sample
        good_u = np.all(np.isfinite(U), axis=1)
        q_u = int(np.argmin(good_u)) if not good_u.all() else count
        bad, why = (-1, None) if _all_good(xs, max_position, max_rate, ground) else \
            _bad_index(xs, max_position, max_rate, ground, states[k0])
        q_x = bad // per if why is not None else count
        error = q_u < count and q_u <= q_x
        logged = q_u + 1 if error else (q_x + 1 if why is not None else count)
        valid_codes = np.isfinite(codes[:logged]) & (codes[:logged] >= 0) & (codes[:logged] < len(statuses))
        for tk, at, code in zip(instants[j:j + logged].tolist(), applied_at[j:j + logged],
                                np.where(valid_codes, codes[:logged], len(statuses)).astype(int).tolist(),
                                strict=True):
            value, fallback = statuses[code]
            log.append({"t": tk, "solve_time": solve, "wall_time": wall, "status": value, "fallback": fallback,
                        "applied_at": at})
        if error:
            del log[-1]["applied_at"]  # the Python loop logs a bad command without applying it
            kept = q_u * per
            states[k0 + 1:k0 + kept + 1] = xs[:kept]
            inputs[k0:k0 + kept] = applied[:kept]
            if q_u > 0:
                c = runner.c[q_u - 1][:c.size].copy()
            return (ExitStatus.CONTROLLER_ERROR,
                    f"controller returned a non-finite command {U[q_u].tolist()} at t = {instants[j + q_u]:.4g} s",
                    k0 + kept, c)
        if why is not None:
            states[k0 + 1:k0 + bad + 2] = xs[:bad + 1]
            kept = min((q_x + 1) * per, ks)
            inputs[k0:k0 + kept] = applied[:kept]
            return why, _end_message(why, float(t[k0 + bad + 1]), ground), \
                k0 + bad + (0 if why is ExitStatus.NON_FINITE else 1), runner.c[q_x][:c.size].copy()
        states[k0 + 1:k0 + ks + 1] = xs
        inputs[k0:k0 + ks] = applied[:ks]
        c = runner.c[count - 1][:c.size].copy()
        line = runner.z_ends[count - 1][nx:].copy()
        j += count
        if bar is not None:
            bar.update(ks)
    return ExitStatus.COMPLETED, "", steps, c


def check_run_length(duration: float, dt: float, owner: str = "duration", n_columns: int | None = None) -> float:
    """The plant steps of a run of ``duration`` [s] at ``dt`` [s] (both positive); InputError naming ``owner`` when
    there are more than :data:`MAX_SAMPLES` (also for an infinite count, before anything rounds it). ``n_columns``:
    the stored columns, for the memory the message gives."""
    steps = duration / dt
    if steps > MAX_SAMPLES:
        need = "" if n_columns is None else f" (this one would need {steps * 8.0 * n_columns / 2**30:.3g} GiB)"
        raise InputError(f"{owner} {duration:g} s at dt {dt:g} s is {steps:.3g} plant steps; a run stores at most "
                         f"{MAX_SAMPLES:.0e} samples{need}: shorten it or raise dt")
    return steps


def _check_duration(duration: Any, dt: Any, n_columns: int) -> tuple[float, float, int]:
    duration = positive("duration [s]", duration)
    dt = positive("dt [s]", dt)
    steps = check_run_length(duration, dt, n_columns=n_columns)
    steps_i = int(round(steps))
    if abs(steps_i * dt - duration) > 1e-9 * max(1.0, duration):
        raise InputError(f"duration {duration!r} s is not a multiple of dt {dt!r} s")
    return duration, dt, steps_i


def simulate(
    airframe: Airframe,
    duration: float,
    *,
    x0: Sequence[float] | np.ndarray | None = None,
    dt: float = 1e-3,
    controller: Controller | CompiledController | None = None,
    rpm_schedule: RpmSchedule | None = None,
    wind: WindField | None = None,
    disturbance: np.ndarray | Callable[[float], np.ndarray] | None = None,
    method: str = "rk4",
    plant: PlantModel | str | None = None,
    delay: Delay | str | float | None = None,
    failures: Sequence[RotorFailureEvent] = (),
    ground: Ground | float | None = None,
    seed: int = 0,
    progress: bool = False,
    max_position: float = 1e4,
    max_rate: float = 200.0,
    loop: str = "auto",
) -> SimulationResult:
    """Integrate the plant from ``x0`` for ``duration`` [s] at plant step ``dt`` [s] (module docstring).

    Exactly one of ``controller`` (feedback, zero-order hold at ``controller.period``) and ``rpm_schedule``
    (open loop) must be given. ``wind``: a WindField (air velocity in E). ``disturbance``: constant (6,) or
    ``f(t) -> (6,)`` external [force in E N, torque in B N m]. ``plant``: a :class:`~mrctrl.plant.PlantModel`,
    ``"ideal"`` (default: the paper's model, the controller sees the true state), ``"realistic"`` or a plant
    TOML file; its dispersion and sensor noise are drawn from ``seed``. ``delay``: ``"none"`` (default),
    ``"measured"`` or seconds (:class:`~mrctrl.plant.Delay`). ``failures``: rotors that stop mid-flight (the
    controller is not told here: see :mod:`controllers.tracking`). ``ground``: height of the ground plane in E
    [m]; z below it ends the run as ``crashed`` (None: no ground). Divergence bounds: |position| >
    ``max_position`` [m] or |body rate| > ``max_rate`` [rad/s].

    ``loop``: how a controller runs. ``"python"``: one Python call of ``controller.step`` per control period.
    ``"compiled"``: blocks of control periods, each the controller's compiled law (its ``compiled_law()``,
    :class:`~mrctrl.protocols.CompiledController`) followed by the plant steps under a zero-order hold, in
    one compiled call (:mod:`mrctrl.closed_loop`); InputError when that is not possible. ``"auto"``
    (default): compiled when possible, else the Python loop (``result.loop`` and ``result.loop_note`` say
    which ran and why). The compiled loop needs: the ``rk4`` method, sensors that sample at least once per
    control period and lag by at most one (:meth:`~mrctrl.plant.Sensors.compiled_offset`: the realistic
    preset's 100 Hz, 10 ms; their noise and bias are drawn beforehand from the run's sensor stream, exactly as
    the Python loop draws them, :meth:`~mrctrl.plant.Sensors.noise_rows`), no
    ``measured`` delay (it needs the CPU time of each step; a fixed delay is a delay line inside the
    block), no rotor failures (the failure and the controller switch of a
    :class:`~controllers.tracking.failover.FailoverController` run in Python), and a controller whose
    ``compiled_law()`` does not raise :class:`~mrctrl.closed_loop.NotCompilable`. Motor dynamics, rotor
    aerodynamics and parameter dispersion are fine: the plant is a parametric CasADi Function. The compiled
    loop gives the Python loop's result (states, commands, statuses, the end of the run: the block's samples
    are checked and the run cut at the first bad one, the controller log up to that control step), except
    that ``solve_time`` (and ``wall_time``) is the block's CPU (wall) time divided by its control steps (it
    includes the plant steps; a per-step solve time does not exist in a compiled block) and the controller's
    own state is written back after the run (``CompiledLaw.store_state``). A compiled call that returns an error
    code (its outputs are then not used) ends the run as ``controller_error`` where its block began.
    """
    if not isinstance(airframe, Airframe):
        raise InputError(f"airframe must be an mrctrl Airframe, got {type(airframe).__name__}")
    if method not in ("rk4", "cvodes"):
        raise InputError(f"method must be 'rk4' or 'cvodes', got {method!r}")
    if (controller is None) == (rpm_schedule is None):
        raise InputError("give exactly one of controller= or rpm_schedule=")
    n = airframe.n_rotors
    plant_model = get_plant(plant).for_airframe(airframe)
    motors = not plant_model.motors.ideal
    duration, dt, steps = _check_duration(duration, dt, N_QUATERNION_STATES + 2 * n + 9)
    delay_model = parse_delay(delay)
    if controller is None and delay_model.kind != "none":
        raise InputError("delay applies to a controller's commands; an rpm schedule has none")
    events = check_failure_events(failures, n, "failures")
    ground_model = get_ground(ground)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be an integer >= 0, got {seed!r}")
    max_position, max_rate = positive("max_position [m]", max_position), positive("max_rate [rad/s]", max_rate)
    if loop not in ("auto", "python", "compiled"):
        raise InputError(f"loop must be 'auto', 'python' or 'compiled', got {loop!r}")
    if rpm_schedule is not None and len(rpm_schedule.rpm[0]) != n:
        raise InputError(f"rpm_schedule rows have {len(rpm_schedule.rpm[0])} entries, airframe has {n} rotors")
    per = steps
    if controller is not None:
        try:
            period = controller.period
        except Exception as exc:  # noqa: BLE001 - a broken controller object is bad input
            raise InputError(f"controller.period could not be read: {type(exc).__name__}: {exc}") from exc
        period = positive("controller.period [s]", period)
        if period > duration + 1e-12:  # checked first: a huge period overflows the step count
            raise InputError(f"controller.period {period!r} s is longer than the run ({duration:g} s)")
        per = int(round(period / dt))
        if per < 1 or abs(per * dt - period) > 1e-9:
            raise InputError(f"controller.period {period!r} s must be a positive multiple of dt {dt!r} s")
    t = np.arange(steps + 1) * dt
    x, speeds0 = _initial_state(x0, n, motors)
    wind_grid = np.zeros((steps + 1, 3)) if wind is None else np.asarray(wind.velocity(t), dtype=float)
    if wind_grid.shape != (steps + 1, 3) or not np.all(np.isfinite(wind_grid)):
        raise InputError(f"wind.velocity(t) must return finite (N, 3) values, got shape {wind_grid.shape}")
    dist_grid = _disturbance_on(disturbance, t)
    lo, hi = airframe.rotor_limits()
    # the ground's contact forces and ground effect are terms of the parametric plant: it then flies the nominal
    # vehicle when nothing is dispersed
    on_ground = ground_model is not None and (ground_model.contact or bool(plant_model.aerodynamics.ground_effect))
    vehicle = None if plant_model.model_ideal and not on_ground else plant_model.vehicle(airframe, seed)
    if plant_model.battery is not None and method != "rk4":
        raise InputError("a plant with a battery needs method='rk4' (its voltage scales the compiled plant's "
                         "coefficients block by block)")
    ground_check = None
    if ground_model is not None:
        body = vehicle if vehicle is not None else TrueVehicle.draw(airframe, plant_model.dispersion, seed)
        feet = ground_model.feet(body.positions)
        ground_model.check_step(dt, body.mass, body.inertia, feet)
        ground_check = GroundCheck(ground_model, feet)
    integ = _Integrator(airframe, dt, method, plant_model, vehicle, ground_model, ground_check)
    sensors = Sensors(plant_model.sensors, seed)
    nx = integ.nx
    states = np.empty((steps + 1, nx))
    inputs = np.zeros((steps + 1, n))
    log: list[dict[str, Any]] = []
    status, message = ExitStatus.COMPLETED, f"completed {duration:g} s"
    first: dict[int, RotorFailureEvent] = {}
    for ev in sorted(events, key=lambda e: e.time):
        first.setdefault(ev.index, ev)  # a rotor fails once: its first event counts
    fail_events = sorted(((int(math.ceil(ev.time / dt - 1e-9)), ev) for ev in first.values()),
                         key=lambda e: (e[0], e[1].index))
    fail_at = [(k_f, ev.index) for k_f, ev in fail_events if ev.mode == "off"]  # speeds zeroed at once
    boundaries = sorted({k for k, _ in fail_events if 0 < k < steps})
    wall0 = time.perf_counter()
    sensor_latency = sensors.compiled_offset(per, dt, steps) if controller is not None else None
    latency = None if plant_model.sensors.ideal else sensor_latency
    law, loop_note = (None, "") if controller is None else _compiled_law(controller, loop, method, plant_model,
                                                                          delay_model, events, sensor_latency)
    delay_steps = int(math.ceil(delay_model.seconds / dt - 1e-9)) if delay_model.kind == "fixed" else 0
    if law is not None:
        try:
            built = {False: _block_runner(law, integ, lo, hi, per, delay_steps, False, latency)}

            def runners(ground: bool) -> BlockRunner:
                if ground not in built:  # built when the vehicle first comes near the ground
                    built[ground] = _block_runner(law, integ, lo, hi, per, delay_steps, True, latency)
                return built[ground]
        except Exception as exc:  # noqa: BLE001 - a law the code generator refuses: the Python loop, said
            law, loop_note = None, f"the compiled closed loop could not be built ({type(exc).__name__}: {exc})"
    if loop == "compiled" and law is None:
        raise InputError(f"loop='compiled' is not possible here: {loop_note}")
    bar = progress_bar(steps, f"simulate {airframe.name}", enabled=progress) if progress else None

    coast_tau = airframe.motor.time_constant_down if airframe.motor is not None else math.nan
    if not motors and any(ev.mode == "coast" for ev in first.values()) and not coast_tau > 0:
        raise InputError(f"a 'coast' failure without the plant's motor dynamics spins the rotor down with the "
                         f"airframe's time_constant_down, and airframe {airframe.name!r} gives no motor dynamics "
                         "(Airframe.motor)")
    held: dict[int, float] = {}  # omega^2 a stuck or coasting rotor had just before its failure

    def apply_failures(u_blk: np.ndarray, k_from: int) -> None:
        """The commands of plant steps k_from.. as the failed rotors give them (RotorFailureEvent.mode)."""
        for k_f, ev in fail_events:
            a, i = max(k_f - k_from, 0), ev.index
            if a >= u_blk.shape[0]:
                continue
            if ev.mode == "off" or (ev.mode == "coast" and motors):
                u_blk[a:, i] = 0.0
            elif ev.mode == "efficiency":
                u_blk[a:, i] *= ev.efficiency
            else:  # stuck, or coast without rotor states
                if i not in held:
                    held[i] = float(u_blk[a - 1, i] if a > 0 else inputs[k_f - 1, i] if k_f > 0 else u_blk[0, i])
                if ev.mode == "stuck":
                    u_blk[a:, i] = held[i]
                else:
                    since = (np.arange(k_from + a, k_from + u_blk.shape[0]) - k_f) * dt
                    u_blk[a:, i] = held[i] * np.exp(-2.0 * since / coast_tau)

    def integrate(k0: int, u_blk: np.ndarray, chunk: int) -> tuple[int, ExitStatus | None, float]:
        """Integrate from states[k0] over len(u_blk) steps, splitting at failure instants (a rotor with
        dynamics stops at once); returns (last kept index, status or None, time of the bad sample)."""
        k_end = k0 + u_blk.shape[0]
        cuts = [k0] + [b for b in boundaries if k0 < b < k_end] + [k_end]
        for a, b in zip(cuts, cuts[1:], strict=False):
            x_a = states[a].copy()
            if motors:
                for k_f, i in fail_at:
                    if k_f <= a:
                        x_a[N_QUATERNION_STATES + i] = 0.0
                states[a] = x_a  # the failure instant shows the rotor stopped
            if battery is not None:
                battery_before(a, x_a, u_blk[a - k0:b - k0])
            xs = integ.run_chunked(x_a, u_blk[a - k0:b - k0], wind_grid[a:b], dist_grid[a:b], chunk)
            bad, why = _bad_index(xs, max_position, max_rate, ground_check, x_a)
            if battery is not None:
                empty = battery_after(a, xs, u_blk[a - k0:b - k0])
                if empty >= 0 and (why is None or empty < bad):
                    bad, why = empty, ExitStatus.BATTERY_EMPTY
            if why is not None:
                states[a + 1:a + 1 + bad + 1] = xs[:bad + 1]
                return a + bad + (0 if why is ExitStatus.NON_FINITE else 1), why, float(t[a + bad + 1])
            states[a + 1:b + 1] = xs
        return k_end, None, 0.0

    battery = plant_model.battery
    charge = volts = None
    if battery is not None:
        charge, volts = np.full(steps + 1, np.nan), np.full(steps + 1, np.nan)
        charge[0] = battery.initial_charge
        d_true = vehicle.drag_coefficients if vehicle is not None else np.full(n, airframe.drag_coefficient)
        scale_at = parameter_slices(n)["battery_scale"].start

        def speeds_of(x_first: np.ndarray, xs_or_none: np.ndarray | None, u_rows: np.ndarray) -> np.ndarray:
            """The rotor speeds during each step: the motors' state at its start, else sqrt of the command."""
            if not motors:
                return np.sqrt(np.maximum(u_rows, 0.0))
            rows = [x_first[None, N_QUATERNION_STATES:N_QUATERNION_STATES + n]]
            if xs_or_none is not None and u_rows.shape[0] > 1:
                rows.append(xs_or_none[:u_rows.shape[0] - 1, N_QUATERNION_STATES:N_QUATERNION_STATES + n])
            return np.vstack(rows)

        def battery_before(a: int, x_a: np.ndarray, u_rows: np.ndarray) -> None:
            """Hold the terminal voltage at the start of steps a.. and scale the plant's b and d with it."""
            load = battery.load(d_true, speeds_of(x_a, None, u_rows[:1]))[0]
            volts[a] = float(battery.terminal_voltage(charge[a], load))
            integ.params[scale_at] = (volts[a] / battery.nominal_voltage) ** 2

        def battery_after(a: int, xs: np.ndarray, u_rows: np.ndarray) -> int:
            """The charge and voltage after each step; the index of the first state at the cut-off, or -1."""
            load = battery.load(d_true, speeds_of(states[a], xs, u_rows))
            current = volts[a] * load  # A, each step at the voltage held from step a
            charge[a + 1:a + 1 + xs.shape[0]] = charge[a] - np.cumsum(current) * dt / (3600.0 * battery.capacity)
            after = np.append(load[1:], load[-1])
            volts[a + 1:a + 1 + xs.shape[0]] = battery.terminal_voltage(charge[a + 1:a + 1 + xs.shape[0]], after)
            low = volts[a + 1:a + 1 + xs.shape[0]] <= battery.cutoff_voltage
            return int(np.argmax(low)) if low.any() else -1

    last = steps
    if rpm_schedule is not None:
        inputs[:] = np.clip(rpm_schedule.omega_squared(t), lo, hi)
        apply_failures(inputs, 0)
        states[0, :N_QUATERNION_STATES] = x
        if motors:
            states[0, N_QUATERNION_STATES:] = np.sqrt(inputs[0]) if speeds0 is None else speeds0
        k0 = 0
        while k0 < steps:
            k = min(_BLOCK if battery is None else _BATTERY_BLOCK, steps - k0)
            end, why, t_bad = integrate(k0, inputs[k0:k0 + k], _BLOCK if method == "rk4" and battery is None else k)
            if why is not None:
                status, message, last = why, _end_message(why, t_bad, ground_check), end
                break
            k0 += k
            if bar is not None:
                bar.update(k)
    elif law is not None:
        states[0, :N_QUATERNION_STATES] = x
        if motors and speeds0 is not None:
            states[0, N_QUATERNION_STATES:] = speeds0
        noise = None if latency is None else sensors.noise_rows(per, dt, -(-steps // per))  # the stream measure()
        why, text, last, c_end = _run_compiled(law, runners, integ, states, inputs, t, wind_grid, dist_grid, per,
                                               steps, delay_steps, motors and speeds0 is None,
                                               (max_position, max_rate, ground_check), log, bar, noise)
        if why is not ExitStatus.COMPLETED:
            status, message = why, text
        if law.store_state is not None and log:
            law.store_state(c_end, inputs[max(last - 1, 0)])
    elif controller is not None:
        chunk = min(per, _BLOCK)
        observe = getattr(controller, "observe_telemetry", None)  # a controller that asks for rotor speeds
        states[0, :N_QUATERNION_STATES] = x
        current: np.ndarray | None = None
        pending: list[tuple[int, np.ndarray]] = []
        k0 = 0
        while k0 < steps:
            k = min(per, steps - k0)
            meas = sensors.measure(states, k0, dt)
            if observe is not None:
                observe(float(t[k0]), sensors.telemetry(states, inputs, k0, dt, airframe.omega_max))
            start, cpu = time.perf_counter(), time.thread_time()
            try:
                out = controller.step(float(t[k0]), meas)
            except Exception as exc:  # noqa: BLE001 - a controller bug ends the run with a status, not a crash
                status, message = ExitStatus.CONTROLLER_ERROR, f"controller raised {type(exc).__name__}: {exc}"
                last = k0
                break
            solve = time.thread_time() - cpu  # the controller's compute, whatever else runs on the machine
            entry = _log_entry(out, t[k0])
            entry["solve_time"], entry["wall_time"] = solve, time.perf_counter() - start
            u, why_bad = _command(out, n)
            if u is None:
                log.append(entry)
                status = ExitStatus.CONTROLLER_ERROR
                message = f"controller {why_bad} at t = {t[k0]:.4g} s"
                last = k0
                break
            u = np.clip(u, lo, hi)
            if delay_model.kind == "none":
                apply = k0
            elif delay_model.kind == "fixed":
                apply = k0 + int(math.ceil(delay_model.seconds / dt - 1e-9))
            else:
                measured_steps = max(int(math.ceil(solve / dt - 1e-9)), 1)
                late = measured_steps > per
                entry["late"] = late
                apply = None if late else k0 + measured_steps
            entry["applied_at"] = None if apply is None else float(apply * dt)
            log.append(entry)
            if apply is not None:
                pending.append((apply, u))
            if current is None:  # the first command is taken as the one the vehicle was already flying with
                current = u
                if motors:
                    states[0, N_QUATERNION_STATES:] = np.sqrt(current) if speeds0 is None else speeds0
            u_blk = np.repeat(current[None], k, axis=0)
            keep = []
            for a, cmd in sorted(pending, key=lambda e: e[0]):
                if a < k0 + k:
                    u_blk[max(a - k0, 0):] = cmd
                    current = cmd
                else:
                    keep.append((a, cmd))
            pending = keep
            apply_failures(u_blk, k0)
            inputs[k0:k0 + k] = u_blk
            end, why, t_bad = integrate(k0, u_blk, chunk if method == "rk4" else k)
            if why is not None:
                status, message, last = why, _end_message(why, t_bad, ground_check), end
                break
            k0 += k
            if bar is not None:
                bar.update(k)
    if bar is not None:
        bar.close()
    end = last + 1
    if status is ExitStatus.COMPLETED and ground_check is not None and ground_model.contact \
            and bool(ground_check.in_contact(states[last:last + 1, :N_QUATERNION_STATES])[0]):
        status, message = ExitStatus.LANDED, f"landed: on the ground at t = {t[last]:.4g} s after soft touchdowns"
    inputs[last] = inputs[max(last - 1, 0)]
    speeds = states[:end, N_QUATERNION_STATES:] if motors else None
    return SimulationResult(
        t=t[:end], states=states[:end, :N_QUATERNION_STATES].copy(), omega_squared=inputs[:end],
        wind=wind_grid[:end], status=status, message=message, airframe=airframe, method=method,
        wall_time=time.perf_counter() - wall0, controller_log=log,
        rotor_speed=None if speeds is None else speeds.copy(), plant=plant_model, vehicle=vehicle,
        delay=delay_model, failures=events, ground=ground_model,
        state_of_charge=None if charge is None else charge[:end].copy(),
        battery_voltage=None if volts is None else _filled(volts[:end]),
        loop="open" if controller is None else ("compiled" if law is not None else "python"), loop_note=loop_note)
