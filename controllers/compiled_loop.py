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
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from mrctrl.closed_loop import CompiledLaw, NotCompilable
from mrctrl.codegen import DEFAULT_FLAGS
from mrctrl.conventions import N_QUATERNION_STATES, Q_RATES, Q_VEL

from .common import ControlStatus, LoopSafeAllocator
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
    if getattr(controller, "predictor", None) is not None:
        raise NotCompilable("the latency predictor (controllers.latency) runs in Python: it keeps the history of "
                            "the commands sent, with its own zero-order-hold intervals")
    allocation = SymbolicAllocator(controller.allocator)
    observer = controller.observer
    if observer is not None and not isinstance(observer, DisturbanceObserver):
        raise NotCompilable(f"the observer is a {type(observer).__name__}, not a DisturbanceObserver")
    if getattr(observer, "motor", None) is not None:
        raise NotCompilable("the observer's motor model (DisturbanceObserver motor_model=True) keeps a rotor-speed "
                            "estimate that the compiled law does not carry")
    obs = None if observer is None else SymbolicObserver(observer, controller.period)
    n = allocation.n
    hover = np.asarray(controller.hover_command, dtype=float)
    nc = n + 1 + (0 if obs is None else obs.size)
    full_key = (name, key, n_reference, hover.tobytes(), _allocator_key(allocation), _observer_key(obs))
    with _LAWS_LOCK:
        cached = _LAWS.get(full_key)
    if cached is None:
        law = _law_function(name, allocation, obs, hover, nc, n_reference, wrench_law, valid_state)
        cached = (law, hashlib.sha256(law.serialize().encode()).hexdigest()[:24])
        with _LAWS_LOCK:
            if len(_LAWS) >= _LAWS_KEPT:
                _LAWS.pop(next(iter(_LAWS)))
            _LAWS[full_key] = cached
    law, law_key = cached

    last0 = controller._last_command
    c0 = np.concatenate([np.zeros(n) if last0 is None else np.asarray(last0, dtype=float),
                         [0.0 if last0 is None else 1.0],
                         np.zeros(0) if obs is None else obs.initial_state()])

    def store(state: np.ndarray, command: np.ndarray) -> None:
        controller._last_command = np.array(state[0:n], dtype=float) if state[n] > 0.5 else None
        if obs is not None:
            obs.store(state[n + 1:])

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
                  valid_state: Callable[[Any], Any]) -> ca.Function:
    n = allocation.n
    # the SX part before the allocation: measurement check, observer, wrench law
    t, y = ca.SX.sym("t"), ca.SX.sym("y", N_QUATERNION_STATES)
    c, r = ca.SX.sym("c", nc), ca.SX.sym("r", n_reference)
    last, has_last = c[0:n], c[n]
    valid = valid_state(y)
    y_safe = ca.if_else(valid, y, ca.DM([0, 0, 0, 1.0] + [0.0] * 9))
    if obs is None:
        d_hat, obs_next = ca.SX.zeros(6), ca.SX.zeros(0)
    else:
        s = c[n + 1:]
        d_hat, s_upd = obs.update(t, y_safe, has_last, last, s)
        obs_next = ca.if_else(valid, s_upd, s)
    wrench = wrench_law(t, y_safe, d_hat, r)
    pre = ca.Function(f"{name}_law_pre", [t, y, c, r], [wrench, valid, obs_next], {"cse": True})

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
