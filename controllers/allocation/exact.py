"""The exact formulation of the fast path: least squares in wrench coordinates, ties in null-space coordinates.

Why (issue 9, class 2). The earlier fast path solved ``min ||W^1/2 (A x - w)||^2`` over the box in the rotor
variables x, i.e. with the Hessian A'WA. Its condition number is the square of A's: ~3e9 on a 1-degree radially
tilted hexarotor, ~1e12 on a 0.25-degree octorotor. DAQP factors that Hessian, so an attainable request came
back up to 7e-5 of the hover command off on the 1-degree hexarotor (its wrench met to 1e-9, the weak direction
not), and on rank-deficient layouts (an octorotor: 8 rotors, rank 6) the semidefinite first level needed DAQP's
proximal iteration, which along directions of curvature 1e-10 stopped far from the optimum: up to 95 % of
attainable requests came back SATURATED on octo_x radial 0.25-2 degrees, with errors of order the hover command.

The formulation here never forms A'A. With the weighted rows of A on the working rotors, A_w (m x k, rank r),
an orthonormal basis U (m x r) of its range, the accurate map Cy = A_w^+ U (k x r; A_w Cy = U), an orthonormal
basis Q (k x r) of its row space and N (k x (k - r)) of its null space (all from :mod:`mrctrl.linalg`, i.e.
LAPACK's SVD), every command is x = Cy y + N z, its weighted wrench is U y, and

    ||W^1/2 (A x - w)||^2 = ||y - c||^2 + const,       c = U' W^1/2 w_s          (w_s: the scaled request)

so the least-squares objective has the identity Hessian in y, whatever the layout. The QPs solved:

* ``unique`` layouts (r = k: tilted hexarotors, quadrotors, failed rotors): one QP in y,
  ``min 0.5 ||y - c||^2  s.t.  lb <= Cy y <= ub`` (DAQP, general constraints; no proximal iteration). An
  attainable request is its unconstrained optimum: DAQP returns y = c exactly and x = Cy c is the backward
  stable solution (errors ~1e-16 cond(A), 3e-11 of hover at 1 degree, instead of 7e-5).
* redundant layouts (r < k: octorotors, flat layouts, rings): the lexicographic problem (least squares first,
  then the command closest to the preferred one) in well-conditioned QPs:

  ``L1``: ``min 0.5 ||y - c||^2  s.t.  lb <= Cy y + N z <= ub`` in (y, z): Hessian diag(I, 0), solved by DAQP's
  proximal iteration, which with curvature exactly 1 or 0 converges in a few outer iterations (the earlier
  curvatures down to 1e-12 were what stalled it). Always feasible. On layouts with ``weakest_direction`` >= 1e-3
  the same problem is solved in the pivoted form (:attr:`ExactForm.G`): r "pivot" rotors (chosen by QR with
  column pivoting) carry the wrench, x_P = M_P^-1 (c + s - M_O x_O) with M = U'A_w, variables (x_O, s), Hessian
  diag(0, I), simple bounds on the other rotors and r general rows: cheaper DAQP iterations, but M_P^-1 is as
  ill-conditioned as A, so weaker layouts keep the (y, z) form. The tie-break level L2 is solved in the
  null-space coordinates zeta (up to 12 rotors at rank 6) or, for more rotors, in x with the r orthonormal
  equality rows Q'x = Q'x1 and bounds widened to contain x1 (cheaper iterations).

  ``stage A``, when L1 met the request (to the attainment tolerance): the exact command of an attainable
  request, ``min 0.5 ||x - x_pref||^2  s.t.  Q'x = Q'Cy c,  lb <= x <= ub`` (identity Hessian, r equality
  rows with orthonormal rows, simple bounds: well conditioned whatever A). Feasible exactly when the
  least-squares wrench U c is attainable, and then the lexicographic optimum itself, exact to ~1e-16 cond(A)
  whatever L1's own accuracy (5e-7 in wrench coordinates at 0.25 degrees, 1e-14 on well-conditioned layouts).

  ``L2`` otherwise (the request is not attainable, or stage A was infeasible): the command closest to the
  preferred one with L1's wrench, ``x = x1 + N zeta``, ``min 0.5 ||x1 + N zeta - x_pref||^2  s.t.
  lb <= x1 + N zeta <= ub`` (identity Hessian, feasible at zeta = 0 by construction).

  L1 comes first because generated C code (:mod:`controllers.export_c`) fails the whole Function on any QP that
  DAQP does not solve to optimality, and stage A is infeasible for every unattainable request; run only when
  L1 found the request attained, it is infeasible only for requests unattainable by less than the tolerance.

The branches are chosen inside the CasADi Function (short-circuit ``if_else``): an attainable request costs
L1 and stage A, an unattainable one L1 and L2. None of these QPs keeps state between calls (CasADi 3.8's daqp
interface sets DAQP up and frees it on every call, and DAQP's proximal iteration starts from zero), so an
answer does not depend on earlier requests. On layouts with ``weakest_direction`` >= 1e-3 the same lexicographic
problem is first solved by the compiled C call of :mod:`.native` (a Lawson-Hanson L1 and a dual Newton projection,
warm-started from x_S of the request itself); these QPs run only when it has no certified answer.

Why not one QP with a weighted preference term (issue 12, item 4, suggested it). ``min 0.5 ||y - c||^2 +
0.5 eps ||z - z_pref||^2`` in (y, z) is one definite QP, but it is not the lexicographic optimum: with f(y) the
least-squares term (curvature 1) and v(y) the preference term minimised over the commands of wrench y, the
weighted optimum y_eps satisfies 0.5 |y_eps - y*|^2 <= f(y_eps) - f(y*) <= eps (v(y*) - v(y_eps)) <= eps D^2 / 2
(D: the diameter of the box in z), i.e. |y_eps - y*| <= sqrt(eps) D, and in x that is amplified by |Cy| =
1/sigma_min. It is tight when the optimal command is unique (v jumps where the family shrinks to a point),
i.e. on most saturated requests. Measured on the flat Hexa X, octo_x flat and radial 20 degrees and rings of
12 and 32 rotors, the saturated commands differed from the lexicographic optimum by up to 1.9e-5 / 7e-3 of
hover at eps = 1e-6, 1.9e-7 / 7e-5 at 1e-8, and 2e-7 / 7e-7 at 1e-10 (where DAQP's own accuracy, on a
Hessian conditioned like 1/eps, took over), against 4e-11 / 8e-9 for the two exact levels; attainable requests
are biased too whenever the preferred command's projection is held by a limit. The exact levels cost one QP
more only on unattainable requests.

Huge requests. A request whose scaled magnitude exceeds :attr:`ExactForm.request_limit` (10^4 times the
largest attainable scaled component) is allocated along its own direction at that magnitude: the same
saturated command as the exact least-squares optimum whenever that optimum has stopped changing along the ray
(it is piecewise linear in the magnitude and eventually constant: on 500 random rays over five layouts every
optimum at 10^4 times the reach equalled the one at 10^8 to 1e-9, at 10^3 three still moved), the QPs stay
well scaled (at 10^6 DAQP's proximal level left the bounds by 5e-6), and no overflow anywhere for any finite
input (a physical request beyond 1e250 is first scaled down along its direction, so that dividing it by the
wrench scale cannot overflow).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg

from mrctrl.linalg import null_space, pseudo_inverse, range_basis

EXACT_RANK_RTOL: float = 1e-10
"""Singular values of the weighted movement matrix below this fraction of the largest one count as zero in
the exact formulation (its null space then gets the preferred command). At 1e-10 the map Cy has entries of at
most 1e10 / sigma_max: a direction that weak would cost the whole rotor range for 1e-10 of the weight."""

REQUEST_LIMIT_FACTOR: float = 1e4
"""Requests beyond this many times the largest attainable scaled wrench component are scaled down along their
direction before the allocation (see the module docstring)."""

PHYSICAL_LIMIT: float = 1e250
"""Physical requests [N, N m] larger than this are first scaled by a power of two so that dividing by the
wrench scale cannot overflow."""

STAGE_A_TOLERANCE: float = 1e-9
"""Largest violation (scaled, of an equality row or a bound) for which stage A's answer is accepted: a request
whose stage A is infeasible comes out of DAQP with violations of order 1e-2..1; a feasible one at ~1e-13."""

PRIORITY_RESIDUAL_TOLERANCE: float = 1e-12
"""With priorities, stage A answers only requests whose weighted wrench lies in the range of A to this
relative tolerance (then every priority level is met exactly and the levels cannot disagree)."""


@dataclass(frozen=True, eq=False)
class ExactForm:
    """The data of the exact formulation (see the module docstring), scaled units, built once per problem.

    Attributes
        working: indices of the working rotors (k); failed rotors are held at zero and are not variables.
        rows: the weighted wrench rows (m); sqrt_weights (m,): their weights' square roots.
        U (m, r), Cy (k, r), Q (k, r), T = Q'Cy (r, r), N (k, k - r): see the module docstring.
        request_limit: scaled magnitude beyond which a request is scaled down along its direction.
    """

    working: tuple[int, ...]
    rows: tuple[int, ...]
    sqrt_weights: np.ndarray
    U: np.ndarray
    Cy: np.ndarray
    Q: np.ndarray
    T: np.ndarray
    N: np.ndarray
    request_limit: float
    pivots: tuple[int, ...] = ()
    others: tuple[int, ...] = ()
    MPinv: np.ndarray | None = None
    G: np.ndarray | None = None

    @property
    def rank(self) -> int:
        """r, the rank of the weighted movement matrix on the working rotors (at :data:`EXACT_RANK_RTOL`)."""
        return int(self.Cy.shape[1])

    @property
    def k(self) -> int:
        """The number of working rotors."""
        return len(self.working)

    @property
    def unique(self) -> bool:
        """True when every wrench has one least-squares command (r = k): one QP in y solves everything."""
        return self.rank == self.k

    @classmethod
    def build(cls, A: np.ndarray, weights: np.ndarray, working: np.ndarray, x_min: np.ndarray,
              x_max: np.ndarray) -> ExactForm:
        """The formulation for the scaled movement matrix ``A`` (6, n), the row ``weights`` (6,), the mask of
        ``working`` rotors and the scaled limits."""
        rows = tuple(int(i) for i in np.flatnonzero(weights > 0))
        sw = np.sqrt(weights[list(rows)])
        k_idx = np.flatnonzero(working)
        Aw = sw[:, None] * A[list(rows)][:, k_idx]
        U = range_basis(Aw, rtol=EXACT_RANK_RTOL)
        P = pseudo_inverse(Aw, rcond=EXACT_RANK_RTOL)
        Cy = P @ U
        Q = range_basis(Aw.T, rtol=EXACT_RANK_RTOL)
        if Q.shape[1] != U.shape[1]:  # both from the same singular values: cannot differ, but never trust it
            raise ArithmeticError(f"rank decisions disagree: {U.shape[1]} vs {Q.shape[1]}")
        r, k = U.shape[1], k_idx.size
        N = null_space(Aw, rtol=EXACT_RANK_RTOL) if r < k else np.zeros((k, 0))
        if N.shape[1] != k - r:
            raise ArithmeticError(f"null space of dimension {N.shape[1]}, expected {k - r}")
        reach = float(np.max(np.abs(A) @ np.maximum(np.abs(x_min), np.abs(x_max)))) if A.size else 1.0
        pivots: tuple[int, ...] = ()
        others: tuple[int, ...] = ()
        MPinv = G = None
        if 0 < r < k:
            # the pivoted form of L1: r rotors (best conditioned by QR with column pivoting) carry the wrench
            M = U.T @ Aw
            _, _, perm = scipy.linalg.qr(M, pivoting=True, mode="economic")
            P, O = np.sort(perm[:r]), np.sort(perm[r:])
            MPinv = np.linalg.inv(M[:, P])
            G = MPinv @ np.hstack([-M[:, O], np.eye(r)])
            pivots, others = tuple(int(i) for i in P), tuple(int(i) for i in O)
            MPinv, G = _ro(MPinv), _ro(G)
        return cls(working=tuple(int(i) for i in k_idx), rows=rows, sqrt_weights=_ro(sw), U=_ro(U), Cy=_ro(Cy),
                   Q=_ro(Q), T=_ro(Q.T @ Cy), N=_ro(N), request_limit=REQUEST_LIMIT_FACTOR * max(reach, 1.0),
                   pivots=pivots, others=others, MPinv=MPinv, G=G)


def condition_request(wrench: np.ndarray, wrench_scale: np.ndarray, limit: float) -> np.ndarray:
    """The scaled request w_s = wrench / wrench_scale, scaled down along its direction to ``limit`` if larger
    (max-norm); finite for every finite ``wrench`` (numpy, the same arithmetic as :func:`condition_request_sx`)."""
    w = np.asarray(wrench, dtype=float)
    big = float(np.max(np.abs(w))) if w.size else 0.0
    if big > PHYSICAL_LIMIT:
        w = w * (PHYSICAL_LIMIT / big)
    w_s = w / wrench_scale
    size = float(np.max(np.abs(w_s))) if w_s.size else 0.0
    return w_s * (limit / size) if size > limit else w_s


def condition_request_sx(w: Any, wrench_scale: np.ndarray, limit: float) -> Any:
    """:func:`condition_request` as a CasADi expression (SX or MX)."""
    big = ca.mmax(ca.fabs(w))
    w = w * ca.fmin(1.0, PHYSICAL_LIMIT / big)  # big = 0 gives inf, fmin picks 1
    w_s = w / ca.DM(wrench_scale)
    size = ca.mmax(ca.fabs(w_s))
    return w_s * ca.fmin(1.0, limit / size)


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=float)
    a.flags.writeable = False
    return a
