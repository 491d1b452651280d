"""The compiled control laws of the LQR (:mod:`controllers.lqr`) and the geometric SE(3) controller
(:mod:`controllers.geometric`): the whole control step -- measurement check, disturbance observer, control
law, QP allocation with its checks, safe command -- as one CasADi Function, which
:func:`mrctrl.simulation.simulate` runs with the plant for blocks of control periods in one compiled call
(:mod:`mrctrl.closed_loop`). ``controller.compiled_law()`` builds it.

The step is the Python step's, formula by formula (the same :mod:`mrctrl.flatness`,
:mod:`controllers.targets` and :mod:`mrctrl.conventions` sources, written once for numpy and CasADi; the
same RK4 step Function in the observer; the allocator's own CasADi Function, ``QPAllocator.solver.function``):

1. a measured state that is not finite (or, for the SE(3), has a zero quaternion) gives the hover trim with
   status ``invalid_state``, the observer not updated;
2. the observer (:class:`~controllers.observer.DisturbanceObserver`) updates its estimate from the previous
   measurement and the last command (:class:`SymbolicObserver`);
   with a latency predictor (:mod:`controllers.latency`), the measurement predicted over the sensor latency
   through the last two commands (:class:`SymbolicPredictor`; no computation delay, a latency of at most one
   period);
3. the controller's wrench law on the reference row of this instant (sampled in Python for the whole run);
4. the allocation (:class:`SymbolicAllocator`): a non-finite wrench gives the allocator's safe command (the
   hover trim, clipped) with status ``allocation_failed`` (the Python allocator's ``invalid_input``); an answer
   that fails the certificate checks the fast Function outputs (KKT residual, bound violation) gives the same
   safe command with status ``allocation_failed`` (``solver_error``): the Python allocator would recover with
   scipy's BVLS (status ``allocation_fallback``), which has no compiled form. Otherwise ``ok`` (attained within
   the allocator's tolerance) or ``saturated``. No NaN reaches a rotor: every branch yields a finite command
   (the QP gets a zero wrench when the request is not finite, the unselected branches are masked, not
   multiplied).

Status codes (``diag[0]``) are the indices of :data:`STATUS_ORDER`; ``diag[1:4]`` are the allocation's
certificate, bound violation and attainment error (scaled units, NaN-free: 0 when no QP answer was used).

The generated C calls DAQP: it is linked against the library CasADi ships (:func:`daqp_flags`), and
:func:`patch_daqp_codegen` removes the generated early return on a DAQP failure (CasADi 3.8 ignores
``error_on_fail=False`` in generated code, which would abort a whole block); the certificate judges the
answer instead, as in the Python allocator. Where the Python fast path first calls its compiled C solver
(:mod:`controllers.allocation.native`: unique and redundant layouts), the generated C does too: the allocator's
``embeddable_function`` holds a placeholder whose body ``codegen_patch`` replaces by that solver, so a compiled
loop's allocation is ``QPAllocator.allocate``'s bit for bit (before, the CasADi + DAQP path, within 1e-9).

Applies when the controller's allocator is the default loop-safe QP allocator on the ``"fast"`` backend
(without ``compiled=True``, whose pieces are already external libraries) and its observer a
:class:`~controllers.observer.DisturbanceObserver` (or none); otherwise ``compiled_law()`` raises
:class:`mrctrl.closed_loop.NotCompilable` and the simulator runs the Python loop.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import threading
from collections import deque
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from mrctrl.closed_loop import CompiledLaw, NotCompilable
from mrctrl.codegen import DEFAULT_FLAGS
from mrctrl.conventions import N_QUATERNION_STATES, Q_RATES, Q_VEL
from mrctrl.plant import plant_rk4_step

from .common import ControlStatus, LoopSafeAllocator
from .latency import MEASURED, LatencyPredictor
from .observer import DisturbanceObserver

STATUS_ORDER: tuple[ControlStatus, ...] = (ControlStatus.OK, ControlStatus.SATURATED,
                                           ControlStatus.ALLOCATION_FALLBACK, ControlStatus.ALLOCATION_FAILED,
                                           ControlStatus.INVALID_STATE)
"""The status of each code ``diag[0]`` of a compiled law."""
CODE: dict[ControlStatus, int] = {s: i for i, s in enumerate(STATUS_ORDER)}


def daqp_flags() -> tuple[str, ...]:
    """Compiler flags that build a Function containing CasADi's daqp conic against the DAQP library shipped
    with CasADi."""
    root = os.path.dirname(ca.__file__)
    return (*DEFAULT_FLAGS, "-Wl,--no-as-needed", f"-I{os.path.join(root, 'include')}", f"-L{root}",
            f"-Wl,-rpath,{root}", "-ldaqp")


_DAQP_FAIL = re.compile(r"if \(!d_qp\.success\) \{\s*return -1;\s*\}")


def patch_daqp_codegen(source: str) -> str:
    """Let a generated DAQP call finish when DAQP reports failure (``error_on_fail=False``, which CasADi 3.8's
    generated code ignores): the outputs are then written and the allocation's certificate judges them."""
    return _DAQP_FAIL.sub("/* DAQP status judged by the allocation's certificate */", source)


def all_finite(v: Any) -> Any:
    """1 when every entry of the CasADi vector ``v`` is finite, else 0 (NaN fails every comparison; a sum
    or a max would let a NaN or an overflow through)."""
    ok = ca.fabs(v[0]) < ca.inf
    for i in range(1, v.numel()):
        ok = ca.logic_and(ok, ca.fabs(v[i]) < ca.inf)
    return ok


class SymbolicObserver:
    """:meth:`DisturbanceObserver.update` as an expression. State (21,): estimate (6), previous measurement
    (13), its time [s], and whether there is one. The model step is the observer's own at the nominal interval
    ``round(period, 9)`` (in the simulator the control instants are exactly one period apart)."""

    size = 6 + N_QUATERNION_STATES + 2

    def __init__(self, observer: DisturbanceObserver, period: float) -> None:
        self.observer = observer
        self.period = round(float(period), 9)
        self.step = observer._model.rk4_step(round(float(period), 9), observer.substeps, attitude="quaternion")
        cfg = observer.config
        self._tau_f, self._tau_t, self._torque = observer.force_time_constant, observer.torque_time_constant, \
            cfg.estimate_torque
        self._mass = float(observer._mass)
        self._inertia = np.asarray(observer._inertia, dtype=float)
        self._max_f, self._max_t = float(observer._max_force), float(observer._max_torque)

    def initial_state(self) -> np.ndarray:
        """The observer's present state as the law's state block."""
        o = self.observer
        x_prev = np.array([0, 0, 0, 1.0] + [0.0] * 9) if o._x_prev is None else np.asarray(o._x_prev, dtype=float)
        t_prev = 0.0 if o._t_prev is None else float(o._t_prev)
        has = 0.0 if (o._x_prev is None or o._t_prev is None) else 1.0
        return np.concatenate([o._estimate, x_prev, [t_prev, has]])

    def store(self, s: np.ndarray) -> None:
        """Write a state block back into the observer."""
        o = self.observer
        o._estimate = np.array(s[:6], dtype=float)
        if s[20] > 0.5:
            o._x_prev, o._t_prev = np.array(s[6:19], dtype=float), float(s[19])
        else:
            o._x_prev, o._t_prev = None, None

    def update(self, t: Any, x: Any, has_last: Any, last: Any, s: Any) -> tuple[Any, Any]:
        """(estimate (6), next state (21)) after the measurement ``x`` (13, finite) at ``t``; ``last`` (n) the
        command applied since the previous update (valid when ``has_last``)."""
        est, x_prev, t_prev, has_prev = s[0:6], s[6:19], s[19], s[20]
        h = t - t_prev
        valid = ca.logic_and(ca.logic_and(has_prev > 0.5, has_last > 0.5), h > 1e-9)
        valid = ca.logic_and(valid, all_finite(last))
        x_pred = self.step(x_prev, last, ca.DM.zeros(3), est)
        h_safe = ca.if_else(valid, h, 1.0)
        gain_f = 1.0 - ca.exp(-h_safe / self._tau_f)
        force = est[0:3] + gain_f * self._mass * (x[Q_VEL] - x_pred[Q_VEL]) / h_safe
        force = ca.fmin(ca.fmax(force, -self._max_f), self._max_f)
        if self._torque:
            gain_t = 1.0 - ca.exp(-h_safe / self._tau_t)
            torque = est[3:6] + gain_t * ca.mtimes(ca.DM(self._inertia), x[Q_RATES] - x_pred[Q_RATES]) / h_safe
            torque = ca.fmin(ca.fmax(torque, -self._max_t), self._max_t)
        else:
            torque = est[3:6]
        new = ca.if_else(valid, ca.vertcat(force, torque), est)
        return new, ca.vertcat(new, x, t, 1.0)


class SymbolicPredictor:
    """:meth:`controllers.latency.LatencyPredictor.predict` and ``record`` as an expression, for what a compiled
    loop runs: a sensor latency L with 0 < L <= one control period and no computation delay (D = 0; a configured
    or measured D keeps the Python loop). Then the commands the prediction needs are the last two recorded (the
    law's last command and :attr:`u2`), and its pieces are those the Python predictor computes: the rotor-speed
    estimate advanced from the previous prediction's start through the zero-order-hold pieces of the commands
    (:func:`controllers.latency.motor_response`), then RK4 over [t - L, t] in ``ceil(L / max_step)`` steps with
    the last command. State (2 n + 3): the command before the last (n), the rotor-speed estimate (n), the time it
    holds for, the last control instant, and whether the estimate exists.

    Exact for a run whose measurements are all valid (an invalid one ends a simulated run: the plant state is then
    not finite); the Python predictor also skips its rotor-speed update on an invalid step, which this does too,
    but after one its next update spans two periods, which this does not reproduce."""

    def __init__(self, predictor: Any, period: float, n: int) -> None:
        if not isinstance(predictor, LatencyPredictor):
            raise NotCompilable(f"the latency predictor is a {type(predictor).__name__}, not a LatencyPredictor")
        cfg = predictor.config
        if cfg.computation_delay == MEASURED or float(cfg.computation_delay) != 0.0:
            raise NotCompilable("the latency predictor compensates a computation delay (configured or measured): "
                                "its command history runs in Python")
        latency = float(cfg.sensor_latency)
        if not 0.0 < latency <= float(period):
            raise NotCompilable(f"the latency predictor's sensor latency {latency:g} s is not within one control "
                                f"period ({period:g} s)")
        if predictor._history or predictor._omega is not None:
            raise NotCompilable("the latency predictor already holds commands (a compiled loop starts it fresh)")
        self.predictor, self.n, self.latency = predictor, int(n), latency
        self.motor = predictor.motor
        self.substeps = max(1, int(math.ceil(latency / cfg.max_step - 1e-9)))
        self.step = plant_rk4_step(self.n, None, motors=self.motor is not None, aerodynamics=False,
                                   slew=self.motor is not None and self.motor.slew_limit is not None)
        self.params = ca.DM(predictor._params)
        self.size = 2 * self.n + 3

    def initial_state(self) -> np.ndarray:
        """The law's state block of a fresh predictor (no command recorded, no rotor-speed estimate)."""
        return np.zeros(self.size)

    def store(self, s: np.ndarray, last: np.ndarray | None) -> None:
        """Write a state block back into the predictor, so that its next Python prediction is the one the compiled
        law would have made: the last command (at the last instant), the one before it (at the rotor-speed
        estimate's time, where it is in force for that prediction) and the estimate."""
        p, n = self.predictor, self.n
        p._history = deque()
        if s[2 * n + 2] > 0.5 and p.motor is not None:  # an estimate exists: two commands were recorded
            p._omega, p._omega_time = np.array(s[n:2 * n], dtype=float), float(s[2 * n])
            p._history.append((float(s[2 * n]), np.array(s[0:n], dtype=float)))
        if last is not None:
            p._history.append((float(s[2 * n + 1]), np.array(last, dtype=float)))

    def _response(self, omega: Any, target: Any, h: Any) -> Any:
        m = self.motor
        tau = ca.if_else(target > omega, m.time_constant_up, m.time_constant_down)
        out = target + (omega - target) * ca.exp(-h / tau)
        if m.slew_limit is not None:
            ramp = omega + ca.fmin(ca.fmax(out - omega, -m.slew_limit * h), m.slew_limit * h)
            out = ca.if_else(ca.fabs(target - omega) / tau > m.slew_limit, ramp, out)
        return out

    def predict(self, t: Any, x: Any, d: Any, has_last: Any, last: Any, s: Any) -> tuple[Any, Any]:
        """(the predicted 13-state, the next state block) for the valid measurement ``x`` at ``t`` with the
        disturbance estimate ``d``, ``last`` the last command (valid when ``has_last``)."""
        n = self.n
        u2, omega, a_prev, t_prev, has_omega = s[0:n], s[n:2 * n], s[2 * n], s[2 * n + 1], s[2 * n + 2]
        has = has_last > 0.5
        a = t - self.latency
        xs = x
        omega_next = omega
        if self.motor is not None:
            # the first estimate: sqrt of the command in force at t - L; then the zero-order-hold pieces since the
            # previous prediction's start: the command before the last until the last one's instant, then the last
            seed = ca.sqrt(ca.fmax(last, 0))
            inside = t_prev < a
            h1 = ca.if_else(inside, t_prev - a_prev, a - a_prev)
            first = self._response(omega, ca.sqrt(ca.fmax(u2, 0)), h1)
            second = self._response(first, seed, a - t_prev)
            advanced = ca.if_else(a > a_prev, ca.if_else(inside, second, first), omega)
            omega_next = ca.if_else(has_omega > 0.5, advanced, seed)
            xs = ca.vertcat(x, omega_next)
        d_safe = ca.if_else(all_finite(d), d, ca.DM.zeros(6))
        h = (t - a) / self.substeps
        for _ in range(self.substeps):
            xs = self.step(xs, last, ca.DM.zeros(3), d_safe, self.params, h)
        out = xs[:N_QUATERNION_STATES]
        predicted = ca.if_else(ca.logic_and(has, all_finite(out)), out, x)
        predicted_state = ca.vertcat(last, omega_next, a, t, 1.0 if self.motor is not None else 0.0)
        return predicted, ca.if_else(has, predicted_state, self.record(t, last, s))

    def record(self, t: Any, last: Any, s: Any) -> Any:
        """The state block after a step whose measurement was not used (no prediction): the command recorded only."""
        n = self.n
        return ca.vertcat(last, s[n:2 * n], s[2 * n], t, s[2 * n + 2])


class SymbolicAllocator:
    """The loop-safe QP allocation (:class:`~controllers.common.LoopSafeAllocator`) as an expression around the
    allocator's own Function; see the module docstring for the statuses."""

    def __init__(self, allocator: Any) -> None:
        if not isinstance(allocator, LoopSafeAllocator):
            raise NotCompilable(f"the allocator is a {type(allocator).__name__}, not the default loop-safe QP "
                                "allocator")
        qp = allocator.qp
        solver = qp.solver
        # the Function with the native solver as a placeholder (its body patched into the loop's generated C, so
        # that the loop answers as QPAllocator.allocate does, bit for bit), or the plain one
        f = getattr(solver, "embeddable_function", None) or getattr(solver, "function", None)
        self.patch: Callable[[str], str] = getattr(solver, "codegen_patch", lambda code: code)
        n = qp.problem.n
        if not isinstance(f, ca.Function) or f.n_in() != 1 or f.sparsity_out(0).numel() != n + 15:
            raise NotCompilable(f"the QP allocator's backend {qp.backend!r} has no CasADi Function of the fast "
                                "path")
        if getattr(solver, "compiled", False):
            raise NotCompilable("the QP allocator was built with compiled=True (its pieces are external "
                                "libraries, which cannot be generated into a closed loop)")
        p = qp.problem
        self.function, self.n = f, n
        self.kkt, self.feasibility, self.tolerance = p.kkt_tolerance, p.feasibility_tolerance, p.tolerance
        self.safe = np.array(qp.safe_command(None), dtype=float)

    def __call__(self, wrench: Any, hover: np.ndarray) -> tuple[Any, Any, Any]:
        """(command (n), status code, diagnostics (3)) for the MX ``wrench`` (6); ``hover`` is the
        controller's command for an answer that passed the checks but is not finite
        (:func:`controllers.common.allocate_wrench`)."""
        n = self.n
        finite = all_finite(wrench)
        out = self.function(ca.if_else(finite, wrench, ca.DM.zeros(6)))
        u, certificate, violation, error = out[0:n], out[n + 6], out[n + 7], out[n + 8]
        accepted = ca.logic_and(finite, ca.logic_and(certificate <= self.kkt, violation <= self.feasibility))
        usable = ca.logic_and(accepted, all_finite(u))
        attained = error <= self.tolerance
        code = ca.if_else(usable, ca.if_else(attained, CODE[ControlStatus.OK], CODE[ControlStatus.SATURATED]),
                          CODE[ControlStatus.ALLOCATION_FAILED])
        command = ca.if_else(accepted, ca.if_else(usable, u, ca.DM(hover)), ca.DM(self.safe))
        diag = ca.if_else(usable, ca.vertcat(certificate, violation, error), ca.DM.zeros(3))
        return command, code, diag


_LAWS: dict[tuple[Any, ...], tuple[ca.Function, str]] = {}
_LAWS_KEPT = 64  # laws kept in this process (a dict in insertion order: the oldest is dropped first)
_LAWS_LOCK = threading.Lock()


def _allocator_key(allocation: SymbolicAllocator) -> tuple[Any, ...]:
    text = allocation.function.serialize()
    return (hashlib.sha256(text.encode()).hexdigest(), allocation.kkt, allocation.feasibility, allocation.tolerance,
            allocation.safe.tobytes())


def _observer_key(obs: SymbolicObserver | None) -> tuple[Any, ...]:
    if obs is None:
        return ()
    o = obs.observer
    return (o.airframe, o.config, o.substeps, obs.period, obs._max_f, obs._max_t)


def build_law(controller: Any, name: str, key: tuple[Any, ...], wrench_law: Callable[[Any, Any, Any, Any], Any],
              n_reference: int, reference: Callable[[np.ndarray], np.ndarray],
              valid_state: Callable[[Any], Any]) -> CompiledLaw:
    """The :class:`~mrctrl.closed_loop.CompiledLaw` of a wrench-commanding controller (module docstring).

    ``wrench_law(t, y, d_hat, r)`` gives the body wrench (6) as an SX expression of the time, the measured
    13-state, the observer's estimate (6) and the reference row (``n_reference``); ``reference(times)`` the
    rows; ``valid_state(y)`` 1 when the measurement may be used. The controller provides ``allocator``,
    ``observer``, ``period``, ``hover_command`` (the command on an invalid state) and ``_last_command``.
    ``key``: everything else the wrench law depends on (hashable): the Function is built once per process
    for a key, the allocator and the observer (whose settings are added to the key here)."""
    base = _defining_class(controller)
    if "step" in vars(controller) or type(controller).step is not base.step or \
            getattr(type(controller), "_step", None) is not getattr(base, "_step", None):
        raise NotCompilable(f"{type(controller).__name__}.step is not {base.__name__}.step (a subclass or an "
                            "instance replaced it): the compiled law would not compute what it computes")
    allocation = SymbolicAllocator(controller.allocator)
    observer = controller.observer
    if observer is not None and not isinstance(observer, DisturbanceObserver):
        raise NotCompilable(f"the observer is a {type(observer).__name__}, not a DisturbanceObserver")
    if getattr(observer, "motor", None) is not None:
        raise NotCompilable("the observer's motor model (DisturbanceObserver motor_model=True) keeps a rotor-speed "
                            "estimate that the compiled law does not carry")
    obs = None if observer is None else SymbolicObserver(observer, controller.period)
    n = allocation.n
    predictor = getattr(controller, "predictor", None)
    pred = None if predictor is None else SymbolicPredictor(predictor, controller.period, n)
    hover = np.asarray(controller.hover_command, dtype=float)
    n_obs = 0 if obs is None else obs.size
    nc = n + 1 + n_obs + (0 if pred is None else pred.size)
    pred_key = () if pred is None else (pred.latency, pred.substeps, predictor.config.max_step, pred.motor,
                                        tuple(pred.params.nonzeros()))
    full_key = (name, key, n_reference, hover.tobytes(), _allocator_key(allocation), _observer_key(obs), pred_key)
    with _LAWS_LOCK:
        cached = _LAWS.get(full_key)
    if cached is None:
        law = _law_function(name, allocation, obs, hover, nc, n_reference, wrench_law, valid_state, pred)
        cached = (law, hashlib.sha256(law.serialize().encode()).hexdigest()[:24])
        with _LAWS_LOCK:
            if len(_LAWS) >= _LAWS_KEPT:
                _LAWS.pop(next(iter(_LAWS)))
            _LAWS[full_key] = cached
    law, law_key = cached

    last0 = controller._last_command
    c0 = np.concatenate([np.zeros(n) if last0 is None else np.asarray(last0, dtype=float),
                         [0.0 if last0 is None else 1.0],
                         np.zeros(0) if obs is None else obs.initial_state(),
                         np.zeros(0) if pred is None else pred.initial_state()])

    def store(state: np.ndarray, command: np.ndarray) -> None:
        controller._last_command = np.array(state[0:n], dtype=float) if state[n] > 0.5 else None
        if obs is not None:
            obs.store(state[n + 1:n + 1 + n_obs])
        if pred is not None:
            pred.store(state[n + 1 + n_obs:], controller._last_command)

    def patch(code: str, native: Callable[[str], str] = allocation.patch) -> str:
        return native(patch_daqp_codegen(code))

    return CompiledLaw(law, c0, reference, tuple((s.value, s.fallback) for s in STATUS_ORDER), store,
                       daqp_flags(), patch, name, law_key)


def _defining_class(controller: Any) -> type:
    """The class whose ``compiled_law`` the controller uses (its ``step`` must be that class's)."""
    for cls in type(controller).__mro__:
        if "compiled_law" in vars(cls):
            return cls
    return type(controller)


def _law_function(name: str, allocation: SymbolicAllocator, obs: SymbolicObserver | None, hover: np.ndarray,
                  nc: int, n_reference: int, wrench_law: Callable[[Any, Any, Any, Any], Any],
                  valid_state: Callable[[Any], Any], pred: SymbolicPredictor | None = None) -> ca.Function:
    n = allocation.n
    # the SX part before the allocation: measurement check, observer, wrench law
    t, y = ca.SX.sym("t"), ca.SX.sym("y", N_QUATERNION_STATES)
    c, r = ca.SX.sym("c", nc), ca.SX.sym("r", n_reference)
    last, has_last = c[0:n], c[n]
    valid = valid_state(y)
    y_safe = ca.if_else(valid, y, ca.DM([0, 0, 0, 1.0] + [0.0] * 9))
    n_obs = 0 if obs is None else obs.size
    if obs is None:
        d_hat, obs_next = ca.SX.zeros(6), ca.SX.zeros(0)
    else:
        s = c[n + 1:n + 1 + n_obs]
        d_hat, s_upd = obs.update(t, y_safe, has_last, last, s)
        obs_next = ca.if_else(valid, s_upd, s)
    y_law, pred_next = y_safe, ca.SX.zeros(0)
    if pred is not None:  # the latency predictor: after the observer (which takes the measurement), before the law
        sp = c[n + 1 + n_obs:]
        x_pred, sp_upd = pred.predict(t, y_safe, d_hat, has_last, last, sp)
        y_law = ca.if_else(valid, x_pred, y_safe)
        pred_next = ca.if_else(valid, sp_upd, pred.record(t, last, sp))
    wrench = wrench_law(t, y_law, d_hat, r)
    pre = ca.Function(f"{name}_law_pre", [t, y, c, r], [wrench, valid, ca.vertcat(obs_next, pred_next)],
                      {"cse": True})

    tm, ym, cm, rm = ca.MX.sym("t"), ca.MX.sym("y", N_QUATERNION_STATES), ca.MX.sym("c", nc), \
        ca.MX.sym("r", n_reference)
    w_m, valid_m, obs_m = pre(tm, ym, cm, rm)
    u_alloc, code_alloc, diag_alloc = allocation(w_m, hover)
    u = ca.if_else(valid_m, u_alloc, ca.DM(hover))
    code = ca.if_else(valid_m, code_alloc, CODE[ControlStatus.INVALID_STATE])
    diag = ca.vertcat(code, ca.if_else(valid_m, diag_alloc, ca.DM.zeros(3)))
    c_next = ca.vertcat(u, 1.0, obs_m)
    return ca.Function(f"{name}_law", [tm, ym, cm, rm], [u, c_next, diag], ["t", "y", "c", "r"],
                       ["u", "c_next", "diag"])


def yaw_wrap(x: Any, ref: Any) -> Any:
    """``x + 2 pi round((ref - x) / (2 pi))``: the angle x on the branch of ``ref`` (round half up)."""
    return x + 2 * math.pi * ca.floor((ref - x) / (2 * math.pi) + 0.5)
