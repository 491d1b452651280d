"""Compiled closed loops: a controller's control law as one CasADi Function, run by
:func:`mrctrl.simulation.simulate` for whole blocks of control periods in one compiled call.

A controller that can state its control law as a CasADi Function offers ``compiled_law()`` (the
:class:`~mrctrl.protocols.CompiledController` protocol) returning a :class:`CompiledLaw`::

    law(t, y, c, r) -> (u, c_next, diag)

* ``t`` [s]: the control instant; ``y`` (13,): the measured quaternion state (:mod:`mrctrl.conventions`);
* ``c`` (nc,): the controller's own state (an observer's estimate, the last command, ...), carried from one
  control step to the next (``initial_state`` at the first);
* ``r`` (nr,): the reference sample of this control instant, computed once for the whole run in Python by
  ``CompiledLaw.reference(times)`` (so that any reference object serves, and the numbers are those the
  Python controller computes);
* ``u`` (n,): the rotor command omega^2 [rad^2/s^2]; ``diag`` (nd,): diagnostics, ``diag[0]`` the status code,
  an index into ``CompiledLaw.statuses`` ((value, fallback) pairs, e.g. the controller's status enum).

:func:`block_function` wraps the law with ``K`` plant RK4 steps under a zero-order hold (the same step
Function as the Python loop of :func:`~mrctrl.simulation.simulate`: the paper's model, or the parametric
plant of :mod:`mrctrl.plant`) into one control period, and ``M`` periods into one ``mapaccum``:

    block(z0, c0, T (1, M), R (nr, M), init (2, M), W (3, K M), D (6, K M), p) ->
        (z_ends (nz, M), c (nc, M), X (nx, K M), U (n, M), applied (n, K M), diag (nd, M))

``z`` is the plant state (``nx``: 13, plus the rotor speeds with motor dynamics) followed by the delay line of a
fixed computation delay (the last commands sent; none without a delay) and, with sensors that lag by ``latency``
plant steps (0 < latency <= K), the sensors' sample (the 13-state of ``latency`` steps before the next control
instant); with sensors the block has a last input ``noise`` (13, M), each period's row of
:meth:`mrctrl.plant.Sensors.noise_rows`, and the law sees :func:`measured_state` of the sample; ``T`` the control
instants, ``R`` the reference rows, ``W`` and ``D`` the wind and the external disturbance on the plant grid
(sampled beforehand); ``p`` the plant's parameter vector (:func:`mrctrl.plant.parameter_vector`; a dummy entry for
the nominal model). Outputs: ``X`` the states after each plant step, ``U`` the law's commands (unclipped, so that
the simulator can check them as it checks a Python controller's), ``applied`` what reached the motors on each
plant step (clipped to the rotor limits, delayed), ``diag`` the law's diagnostics. ``init`` marks the first
control period of a run (row 0: the delay line starts full of the first command, the Python loop's rule that the
first command is the one the vehicle was already flying with; row 1: the rotor speeds start at ``sqrt`` of it,
with motor dynamics). Inputs never have size zero (a dummy entry instead: CasADi 3.8 generates invalid C for empty
mapped inputs).

Compiled to C once per law, plant, block size and delay (:func:`mrctrl.codegen.compile_function`, cached on
disk by the hash of the generated code, and in this process by the law's key, a hash of its serialised
Function unless the controller gives one).

When the compiled loop applies, and what it records, is documented in :func:`mrctrl.simulation.simulate`.
"""

from __future__ import annotations

import hashlib
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .codegen import DEFAULT_FLAGS, compile_function
from .conventions import N_QUATERNION_STATES
from .errors import InputError


class NotCompilable(Exception):
    """Raised by a controller's ``compiled_law()`` when it has no compiled form in its present configuration
    (the message says why; :func:`~mrctrl.simulation.simulate` then runs the Python loop)."""


@dataclass(frozen=True, eq=False)
class CompiledLaw:
    """A controller's control law as one CasADi Function (module docstring).

    Attributes
        function: ``law(t, y (13), c (nc), r (nr)) -> (u (n), c_next (nc), diag (nd))``.
        initial_state: (nc,) the controller state at the first control step (the controller's present state).
        reference: ``times (M,) [s] -> (M, nr)`` reference rows for the control instants (nr may be 0).
        statuses: ``(value, fallback)`` per status code ``diag[0]`` (the value logged as ``status``).
        store_state: called with the controller state after the last executed control step and the last
            command, so that the Python controller continues from where the compiled run left it (or None).
        flags, patch: compiler flags and a patch of the generated C (:func:`mrctrl.codegen.compile_function`),
            e.g. to link a QP solver.
        name: a short name for messages.
        key: the law's identity in this process's cache of compiled blocks (the same string for the same
            Function); default: a hash of the serialised Function.
    """

    function: ca.Function
    initial_state: np.ndarray
    reference: Callable[[np.ndarray], np.ndarray]
    statuses: tuple[tuple[str, bool], ...]
    store_state: Callable[[np.ndarray, np.ndarray], None] | None = None
    flags: tuple[str, ...] = DEFAULT_FLAGS
    patch: Callable[[str], str] | None = None
    name: str = "law"
    key: str = ""

    def __post_init__(self) -> None:
        f = self.function
        if not isinstance(f, ca.Function) or f.n_in() != 4 or f.n_out() != 3:
            raise InputError(f"CompiledLaw.function must be a CasADi Function (t, y, c, r) -> (u, c_next, diag), "
                             f"got {f!r}")
        c0 = np.asarray(self.initial_state, dtype=float).reshape(-1)
        if f.sparsity_in(0).numel() != 1 or f.sparsity_in(1).numel() != N_QUATERNION_STATES:
            raise InputError(f"CompiledLaw.function takes t (1) and y ({N_QUATERNION_STATES}), got "
                             f"{f.sparsity_in(0).numel()} and {f.sparsity_in(1).numel()}")
        if f.sparsity_in(2).numel() != c0.size or f.sparsity_out(1).numel() != c0.size:
            raise InputError(f"CompiledLaw.initial_state has {c0.size} entries; the law's controller state has "
                             f"{f.sparsity_in(2).numel()} in and {f.sparsity_out(1).numel()} out")
        if f.sparsity_out(2).numel() < 1 or not self.statuses:
            raise InputError("CompiledLaw needs a status code diag[0] and its statuses")
        object.__setattr__(self, "initial_state", c0)
        if not self.key:  # the identity of the law for this process's cache of compiled blocks
            object.__setattr__(self, "key", hashlib.sha256(f.serialize().encode()).hexdigest()[:24])

    @property
    def n_state(self) -> int:
        return int(self.initial_state.size)

    @property
    def n_reference(self) -> int:
        return int(self.function.sparsity_in(3).numel())

    @property
    def n_rotors(self) -> int:
        return int(self.function.sparsity_out(0).numel())

    @property
    def n_diagnostics(self) -> int:
        return int(self.function.sparsity_out(2).numel())

    def reference_rows(self, times: np.ndarray) -> np.ndarray:
        """(M, nr) reference rows at the control instants ``times``, checked finite and shaped."""
        nr = self.n_reference
        if nr == 0:
            return np.zeros((times.size, 0))
        rows = np.asarray(self.reference(times), dtype=float)
        if rows.shape != (times.size, nr) or not np.all(np.isfinite(rows)):
            raise InputError(f"the {self.name} law's reference rows must be finite ({times.size}, {nr}), got "
                             f"shape {rows.shape}")
        return rows


@dataclass(frozen=True)
class PlantStep:
    """The plant step the compiled block integrates with: ``step(x, u, wind, disturbance[, p]) -> x_next``
    (``parametric``: the last input is :func:`mrctrl.plant.parameter_vector`); ``motors``: the state carries the
    rotor speeds after the 13 rigid-body states; ``key``: identity for the cache."""

    step: ca.Function
    parametric: bool
    motors: bool
    key: tuple[Any, ...]


_lock = threading.Lock()
_blocks: dict[tuple[Any, ...], ca.Function] = {}
_BLOCKS_KEPT = 64  # compiled blocks kept loaded in this process


def block_function(law: CompiledLaw, plant: PlantStep, lower: np.ndarray, upper: np.ndarray, k: int, m: int,
                   delay: int = 0, latency: int | None = None) -> ca.Function:
    """The compiled block of ``m`` control periods of ``k`` plant steps each (module docstring); the command
    is clipped to ``[lower, upper]`` and reaches the plant ``delay`` plant steps after its control instant
    (the previous one held until then; before the first command arrives, the first command: the Python
    loop's rules). ``latency``: None, the law sees the true state; else sensors (:class:`mrctrl.plant.Sensors`):
    the law sees the state of ``latency`` plant steps before its instant (0 <= latency <= k; the first state
    before the run has one) with the noise of the block's input ``noise``. Cached in this process by (law, plant,
    limits, k, m, delay, latency) and on disk by :func:`mrctrl.codegen.compile_function`."""
    key = (law.key, plant.key, lower.tobytes(), upper.tobytes(), int(k), int(m), int(delay), latency)
    with _lock:
        cached = _blocks.get(key)
    if cached is not None:
        return cached
    if latency is not None and not 0 <= latency <= k:
        raise InputError(f"latency must be 0..{k} plant steps (one control period), got {latency}")
    f = _build_block(law, plant, lower, upper, int(k), int(m), int(delay), latency)
    compiled = compile_function(f, law.flags, law.patch)
    with _lock:
        if len(_blocks) >= _BLOCKS_KEPT:
            _blocks.pop(next(iter(_blocks)))  # the oldest (a runner still using it keeps it alive)
        _blocks[key] = compiled
    return compiled


def delay_line_size(n: int, k: int, delay: int) -> int:
    """Entries of the delay line carried after the plant state: the last ``delay // k + 1`` commands (none
    without a delay)."""
    return 0 if delay == 0 else n * (delay // k + 1)


def measured_state(x: Any, noise: Any) -> Any:
    """The 13-state the sensors report for the true 13-state ``x`` with one row of
    :meth:`mrctrl.plant.Sensors.noise_rows` (``noise``, 13): :meth:`mrctrl.plant.Sensors.measure`'s arithmetic."""
    w1, x1, y1, z1 = (x[3 + i] for i in range(4))
    w2, x2, y2, z2 = (noise[3 + i] for i in range(4))
    q = ca.vertcat(w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                   w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)
    return ca.vertcat(x[0:3] + noise[0:3], q / ca.norm_2(q), x[7:10] + noise[7:10], x[10:13] + noise[10:13])


def sensor_slot_size(latency: int | None) -> int:
    """Entries carried after the plant state and the delay line for sensors with a latency (the sampled state)."""
    return 0 if latency is None or latency == 0 else N_QUATERNION_STATES


def _build_block(law: CompiledLaw, plant: PlantStep, lower: np.ndarray, upper: np.ndarray, k: int, m: int,
                 delay: int, latency: int | None = None) -> ca.Function:
    step = plant.step
    nx = step.size1_in(0)
    n = law.n_rotors
    if step.size1_in(1) != n:
        raise InputError(f"the {law.name} law commands {n} rotors, the plant has {step.size1_in(1)}")
    nc, nr = law.n_state, law.n_reference
    nl = delay_line_size(n, k, delay)
    ns = sensor_slot_size(latency)
    z = ca.MX.sym("z", nx + nl + ns)  # the plant state, the delay line (commands sent, not yet all applied), the
    x = z[:nx]                        # sensors' sample of `latency` steps ago
    c = ca.MX.sym("c", max(nc, 1))
    t = ca.MX.sym("t")
    r = ca.MX.sym("r", max(nr, 1))
    init = ca.MX.sym("init", 2)  # [first control period of the run, rotor speeds start at sqrt(first command)]
    W = ca.MX.sym("W", 3, k)
    D = ca.MX.sym("D", 6, k)
    # inputs never have size 0 (CasADi 3.8 generates invalid C for mapped empty inputs): a dummy entry instead
    p = ca.MX.sym("p", step.size1_in(4) if plant.parametric else 1)
    noise = ca.MX.sym("noise", N_QUATERNION_STATES)
    if latency is None:
        y = x[:N_QUATERNION_STATES]
    else:  # the first period sees the initial state (the Python loop's sample of step max(k - latency, 0))
        sampled = x[:N_QUATERNION_STATES] if ns == 0 else ca.if_else(init[0], x[:N_QUATERNION_STATES],
                                                                     z[nx + nl:])
        y = measured_state(sampled, noise)
    raw, c_next, diag = law.function(t, y, c[:nc], r[:nr])
    if nc == 0:
        c_next = ca.MX.zeros(1)
    u = ca.fmin(ca.fmax(raw, ca.DM(lower)), ca.DM(upper))  # (the law's own output is returned, to be checked)
    if plant.motors:  # the first command is the one the vehicle was already flying with (the Python loop's rule)
        speeds = ca.if_else(init[1], ca.sqrt(ca.fmax(u, 0)), x[N_QUATERNION_STATES:])
        x_start = ca.vertcat(x[:N_QUATERNION_STATES], speeds)
    else:
        x_start = x
    if delay == 0:
        applied = ca.repmat(u, 1, k)
        line_next = ca.MX.zeros(0)
    else:  # full[j] = the command of j periods ago; it applies from step `delay - j k` of this period on
        q, rest = divmod(delay, k)
        line = ca.if_else(init[0], ca.repmat(u, q + 1, 1), z[nx:])
        full = ca.vertcat(u, line)
        newer, older = full[q * n:(q + 1) * n], full[(q + 1) * n:(q + 2) * n]
        applied = ca.horzcat(*([ca.repmat(older, 1, rest)] if rest else []), ca.repmat(newer, 1, k - rest))
        line_next = full[:(q + 1) * n]
    acc = step.mapaccum("plant_steps", k)
    args = [x_start, applied, W, D] + ([ca.repmat(p, 1, k)] if plant.parametric else [])
    X = acc(*args)
    # the sample the next period's sensors report: the state `latency` steps before its instant
    slot = [] if ns == 0 else [x_start[:N_QUATERNION_STATES] if latency == k else X[:N_QUATERNION_STATES,
                                                                                    k - 1 - latency]]
    ins, names = [z, c, t, r, init, W, D, p], ["z", "c", "t", "r", "init", "W", "D", "p"]
    if latency is not None:
        ins, names = ins + [noise], names + ["noise"]
    period = ca.Function("closed_loop_period", ins, [ca.vertcat(X[:, k - 1], line_next, *slot), c_next, X, raw,
                                                     applied, diag],
                         names, ["z_end", "c_next", "X", "u", "applied", "diag"])
    periods = period.mapaccum("closed_loop_periods", m, 2)
    z0, c0 = ca.MX.sym("z0", nx + nl + ns), ca.MX.sym("c0", max(nc, 1))
    T, R, INIT = ca.MX.sym("T", 1, m), ca.MX.sym("R", max(nr, 1), m), ca.MX.sym("init", 2, m)
    WW, DD = ca.MX.sym("W", 3, k * m), ca.MX.sym("D", 6, k * m)
    P = ca.MX.sym("p", p.numel())
    block_in = [z0, c0, T, R, INIT, WW, DD, P]
    call = [z0, c0, T, R, INIT, WW, DD, ca.repmat(P, 1, m)]
    if latency is not None:
        NOISE = ca.MX.sym("noise", N_QUATERNION_STATES, m)
        block_in, call = block_in + [NOISE], call + [NOISE]
    outs = periods(*call)
    name = f"closed_loop_{law.name}_{k}x{m}" + (f"_d{delay}" if delay else "") + (
        "" if latency is None else f"_s{latency}")
    block_names = ["z0", "c0", "T", "R", "init", "W", "D", "p"] + ([] if latency is None else ["noise"])
    return ca.Function(name, block_in, list(outs), block_names, ["z_ends", "c", "X", "U", "applied", "diag"])


class BlockRunner:
    """Calls a compiled block through ``Function.buffer()`` on preallocated arrays (C-ordered (cols, rows)
    arrays are the column-major (rows, cols) matrices CasADi expects). Keeps the Function alive."""

    def __init__(self, function: ca.Function, nx: int, nc: int, nr: int, n: int, nd: int, k: int, m: int,
                 n_params: int, n_line: int = 0, n_slot: int = 0, sensors: bool = False) -> None:
        self.function = function
        self.k, self.m = k, m
        self.z0 = np.zeros(nx + n_line + n_slot)
        self.c0 = np.zeros(max(nc, 1))
        self.T = np.zeros(m)
        self.R = np.zeros((m, max(nr, 1)))
        self.init = np.zeros((m, 2))
        self.W = np.zeros((k * m, 3))
        self.D = np.zeros((k * m, 6))
        self.p = np.zeros(max(n_params, 1))
        self.noise = np.zeros((m, N_QUATERNION_STATES)) if sensors else None
        self.z_ends = np.zeros((m, nx + n_line + n_slot))
        self.c = np.zeros((m, max(nc, 1)))
        self.X = np.zeros((k * m, nx))
        self.U = np.zeros((m, n))
        self.applied = np.zeros((k * m, n))
        self.diag = np.zeros((m, nd))
        self._buffer, self._trigger = function.buffer()
        args = (self.z0, self.c0, self.T, self.R, self.init, self.W, self.D, self.p) + (
            () if self.noise is None else (self.noise,))
        for i, a in enumerate(args):
            self._buffer.set_arg(i, memoryview(a.reshape(-1)))
        for i, a in enumerate((self.z_ends, self.c, self.X, self.U, self.applied, self.diag)):
            self._buffer.set_res(i, memoryview(a.reshape(-1)))

    def __call__(self) -> int:
        """One compiled call; its return code (0: the outputs are written)."""
        self._trigger()
        return int(self._buffer.ret())
