"""The QP allocator: rotor limits, slew limits, priorities and rotor failures, instead of E_B^-1 (eq. 17).

::

    minimise   || W (E_B u - w) ||^2 + eps || u - u_pref ||^2     s.t.  u_min <= u <= u_max
                                                                         |u - u_previous| <= slew_rate
    (eps -> 0+ by default: the exact least-squares optimum, ties broken towards u_pref)

in the scaled units of :mod:`controllers.allocation.problem` (which also explains the priority sequence).
Example::

    from mrctrl import airframes
    from controllers.allocation import QPAllocator

    alloc = QPAllocator(airframes.default(tilt_deg=20, scheme="tangential"))
    res = alloc.allocate([1.0, 0.0, 30.0, 0.0, 0.2, 0.0])      # [Fx, Fy, Fz, tau_x, tau_y, tau_z]
    res.rpm, res.status, res.wrench_error

Failed rotors: build the allocator for ``airframe.with_failed_rotors([...])``; their bounds are [0, 0] and
their command is exactly zero. :func:`controllers.allocation.failures.attainability_report` tells which
wrenches remain attainable.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from time import perf_counter
from typing import Any

import numpy as np

from mrctrl.airframe import Airframe
from mrctrl.errors import InputError

from .backends import FAST_BACKEND, Backend, BackendSolution, CasadiDaqpBackend, make_backend
from .base import ON_INVALID, SATURATED_MESSAGE, Allocator, all_finite, as_command, as_wrench, readonly
from .problem import (
    DEFAULT_FEASIBILITY_TOLERANCE,
    DEFAULT_KKT_TOLERANCE,
    DEFAULT_REGULARIZATION,
    DEFAULT_TOLERANCE,
    AllocationProblem,
)
from .results import AllocationResult, AllocationStatus, BatchAllocationResult

_OPTIMAL, _SATURATED = AllocationStatus.OPTIMAL, AllocationStatus.SATURATED


class QPAllocator(Allocator):
    """Weighted least-squares allocation with bounds, solved exactly by a QP backend.

    Not thread-safe: the ``"fast"`` backend reads and writes preallocated buffers; use one allocator per
    thread. Building one takes a few milliseconds (the hover trim and the CasADi Function).

    Parameters
        airframe: the vehicle (failed rotors are kept at zero).
        backend: ``"fast"`` (default: CasADi + DAQP through ``Function.buffer()``, a few microseconds per
            call), or any name in ``qpsolvers.available_solvers`` (``"daqp"``, ``"osqp"``, ``"quadprog"``,
            ...), or a callable ``(AllocationProblem) -> Backend`` (see :mod:`.backends`). Unknown names
            raise InputError listing the installed ones.
        weights: (6,) >= 0 weights of the wrench error in scaled units (forces / weight, torques /
            (weight x mean arm length)); default ones.
        regularization: eps (scaled units); default 0, the limit eps -> 0+: the exact least-squares optimum,
            ties broken towards ``preferred`` (see :mod:`.problem`).
        preferred: (n,) u_pref [rad^2/s^2]; default the hover trim.
        slew_rate: max |u - previous| per call [rad^2/s^2] (scalar or (n,)); applied when ``previous``
            is passed to :meth:`allocate`.
        priorities: ``None`` (one level), ``"default"`` (roll/pitch torque > force > yaw torque), or a
            sequence of groups of component names ("Fx" ... "tau_z"); solved as a lexicographic sequence.
        tolerance: a request is attained (OPTIMAL) when every weighted scaled component is met within it.
        kkt_tolerance, feasibility_tolerance: a backend's answer is accepted when its optimality residual
            and its bound violation (scaled, before clipping) are below these; otherwise a recovery answers
            and the status is FALLBACK: scipy BVLS on the same problem (level by level with priorities);
            if that fails too, SOLVER_ERROR with the safe command.
        backend_options: solver settings passed to the backend (qpsolvers keyword arguments; DAQP settings
            for ``"fast"``).
        compiled: ``"fast"`` only: compile the code around the QP to C once (cached under
            ``$MRCTRL_CACHE_DIR``, ~0.1 s the first time; falls back without a C compiler), ~0.8 us faster
            per call. Worth it for a long-lived allocator in a loop; the default builds in milliseconds.
    """

    def __init__(self, airframe: Airframe, backend: str | Callable[[AllocationProblem], Backend] = FAST_BACKEND,
                 *, weights: Any = None, regularization: float = DEFAULT_REGULARIZATION, preferred: Any = None,
                 slew_rate: Any = None, priorities: Any = None, tolerance: float = DEFAULT_TOLERANCE,
                 kkt_tolerance: float = DEFAULT_KKT_TOLERANCE,
                 feasibility_tolerance: float = DEFAULT_FEASIBILITY_TOLERANCE,
                 backend_options: dict[str, Any] | None = None, compiled: bool = False) -> None:
        problem = AllocationProblem(airframe, weights=weights, regularization=regularization, preferred=preferred,
                                    slew_rate=slew_rate, priorities=priorities, tolerance=tolerance,
                                    kkt_tolerance=kkt_tolerance, feasibility_tolerance=feasibility_tolerance)
        if callable(backend) and not isinstance(backend, str):
            self._backend = backend(problem)
            if not (isinstance(getattr(self._backend, "name", None), str) and hasattr(self._backend, "solve")):
                raise InputError(f"backend factory {backend!r} must return an object with a str 'name' and a "
                                 f"'solve(wrench, previous)' method, got {self._backend!r}")
        else:
            if compiled and backend != FAST_BACKEND:
                raise InputError(f"compiled=True applies to backend 'fast' only, got backend {backend!r}")
            self._backend = make_backend(backend, problem, backend_options, compiled)
        super().__init__(problem, self._backend.name)
        self._kkt_tolerance = problem.kkt_tolerance
        self._feasibility_tolerance = problem.feasibility_tolerance
        self._fast = self._backend if isinstance(self._backend, CasadiDaqpBackend) else None
        self._has_slew = problem.slew_x is not None
        self._n = problem.n

    @property
    def backend(self) -> str:
        """The backend's name."""
        return self._backend.name

    @property
    def solver(self) -> Backend:
        """The backend object (for ``"fast"`` a :class:`.CasadiDaqpBackend`, whose ``function`` is the
        allocation as one CasADi Function, e.g. to embed or to benchmark)."""
        return self._backend

    # ------------------------------------------------------------------ the hot path
    def allocate(self, wrench: Any, previous: Any = None, *, on_invalid: str = "raise") -> AllocationResult:
        """Rotor command for ``wrench`` (6,) [N, N m] in B; see :meth:`Allocator.allocate` for
        ``previous`` and ``on_invalid``. Always finite and within the limits, whatever the status."""
        fast = self._fast
        if fast is None:
            return super().allocate(wrench, previous, on_invalid=on_invalid)
        # The fast path, inlined: every statement here is on the per-call budget (a few microseconds).
        try:
            w = np.asarray(wrench, dtype=float)
        except (TypeError, ValueError):
            w = as_wrench(wrench)  # raises the InputError that names the value
        if w.shape != (6,):
            w = as_wrench(wrench)
        slew = False
        if previous is not None:
            previous = as_command(previous, self.problem.n)
            if not all_finite(previous):
                return self._invalid(w, previous, on_invalid)
            slew = self._has_slew
        if not all_finite(w):
            return self._invalid(w, previous, on_invalid)
        if on_invalid != "raise" and on_invalid != "fallback":
            raise InputError(f"on_invalid must be one of {ON_INVALID}, got {on_invalid!r}")
        fast.wrench_in[:] = w
        if slew:
            fast.previous_in[:] = previous
        trigger = fast.triggers[slew]
        t0 = perf_counter()
        trigger()
        elapsed = perf_counter() - t0
        out = np.frombuffer(fast.out.tobytes())  # an owned, read-only copy in one step
        n = self._n
        if out.item(n + 6) <= self._kkt_tolerance and out.item(n + 7) <= self._feasibility_tolerance:
            attained = out.item(n + 8) <= self._tolerance
            return AllocationResult._trusted(out[:n], out[n + 9:], out[n:n + 6], _OPTIMAL if attained else _SATURATED,
                                             FAST_BACKEND, -1, elapsed, self._u_min, self._u_max,
                                             "" if attained else SATURATED_MESSAGE, attained)
        sol = BackendSolution(out[:n], out[n:n + 6], out.item(n + 6), out.item(n + 7), out.item(n + 8), -1, True, "")
        return self._recover(w, previous, sol, elapsed)

    def _solve(self, wrench: np.ndarray, previous: np.ndarray | None) -> BackendSolution:
        return self._backend.solve(wrench, previous)

    def _result(self, w: np.ndarray, previous: np.ndarray | None, sol: BackendSolution,
                elapsed: float) -> AllocationResult:
        # NaN fails the comparisons
        if sol.found and sol.certificate <= self._kkt_tolerance and sol.violation <= self._feasibility_tolerance:
            attained = sol.error <= self._tolerance
            return AllocationResult._trusted(
                readonly(sol.u), readonly(w.copy()), readonly(sol.achieved), _OPTIMAL if attained else _SATURATED,
                self.backend_name, sol.iterations, elapsed, self._u_min, self._u_max,
                "" if attained else SATURATED_MESSAGE, attained)
        return self._recover(w, previous, sol, elapsed)

    # ------------------------------------------------------------------ when the backend fails its checks
    def _recover(self, w: np.ndarray, previous: np.ndarray | None, sol: BackendSolution,
                 elapsed: float) -> AllocationResult:
        p = self.problem
        if not sol.found:
            reason = sol.message or "the solver reported failure"
        else:
            reason = (f"optimality residual {sol.certificate:.3g} (kkt_tolerance {self._kkt_tolerance:g}), "
                      f"bound violation {sol.violation:.3g} (feasibility_tolerance {self._feasibility_tolerance:g})")
        why = f"backend {self.backend_name!r} failed its checks ({reason})"
        t0 = time.perf_counter()
        try:
            w_s = p.scaled_request(w)
            lb, ub = p.bounds(previous)
            with np.errstate(all="ignore"):  # huge finite requests may overflow inside BVLS: checked below
                x = p.solve_reference(w_s, lb, ub)
            # a lexicographic answer is optimal for its first level only, so that is what is checked; there
            # the method of weighting leaves ~1e-8, hence the looser bound (the check catches garbage)
            single = len(p.levels) == 1
            residual = p.natural_residual(x, w_s, lb, ub, None if single else p.levels[0])
            if not (np.all(np.isfinite(x)) and residual <= (self._kkt_tolerance if single else 1e-6)):
                raise ArithmeticError(f"recovery residual {residual:.3g}")
        except Exception as exc:  # the recovery must never raise into a control loop
            return self._safe_result(w, previous, AllocationStatus.SOLVER_ERROR,
                                     f"{why}; recovery by BVLS failed too ({type(exc).__name__}: {exc})",
                                     elapsed + time.perf_counter() - t0, sol.iterations)
        u = np.clip(x * p.u_scale, p.u_min, p.u_max)
        attained = p.attainment_error(x, w_s) <= self._tolerance
        note = " level by level (priorities applied)" if p.prioritized else ""
        return AllocationResult._trusted(
            readonly(u), readonly(w.copy()), readonly(p.E @ u), AllocationStatus.FALLBACK, "bvls (recovery)",
            sol.iterations, elapsed + time.perf_counter() - t0, self._u_min, self._u_max,
            f"{why}; recovered with scipy BVLS{note}; request {'attained' if attained else 'not attainable'}",
            attained)

    # ------------------------------------------------------------------ many wrenches
    def allocate_batch(self, wrenches: Any, *, on_invalid: str = "raise") -> BatchAllocationResult:
        """Allocate each row of ``wrenches`` (N, 6) [N, N m] independently (no slew limits between rows);
        returns a :class:`BatchAllocationResult`. Non-finite rows: as ``on_invalid`` in :meth:`allocate`."""
        W = self._as_batch(wrenches, on_invalid)
        if not isinstance(self._backend, CasadiDaqpBackend):
            return super().allocate_batch(W, on_invalid=on_invalid)
        p, n = self.problem, self.problem.n
        t0 = time.perf_counter()
        finite = np.all(np.isfinite(W), axis=1)
        rows = self._backend.solve_many(np.where(finite[:, None], W, 0.0))
        U, achieved = rows[:, :n], rows[:, n:n + 6]
        certificate, violation, error = rows[:, n + 6], rows[:, n + 7], rows[:, n + 8]
        ok = finite & (certificate <= self._kkt_tolerance) & (violation <= self._feasibility_tolerance)
        attained = ok & (error <= self._tolerance)
        status: list[AllocationStatus] = [_OPTIMAL if a else _SATURATED for a in attained]
        messages = ["" if a else SATURATED_MESSAGE for a in attained]
        U, achieved = U.copy(), achieved.copy()
        for i in np.flatnonzero(~ok):
            if finite[i]:
                sol = BackendSolution(U[i], achieved[i], float(certificate[i]), float(violation[i]),
                                      float(error[i]), -1, True, "")
                r = self._recover(W[i], None, sol, 0.0)
            else:
                r = self._invalid(W[i], None, "fallback")
            U[i], achieved[i], status[i], messages[i], attained[i] = (r.omega_squared, r.achieved_wrench,
                                                                      r.status, r.message, r.attained)
        return BatchAllocationResult(U, W, achieved, tuple(status), self.backend_name,
                                     np.full(W.shape[0], -1, dtype=int), time.perf_counter() - t0,
                                     p.u_min, p.u_max, tuple(messages), attained)
