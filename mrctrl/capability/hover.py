"""Static hover at some attitude, the notion of Michieletto, Ryll & Franchi (2018) used for rotor-failure
robustness, and the single-rotor-failure study built on it (level hover trims: :mod:`mrctrl.trim`).

Static hover at some attitude (exact condition)
    At rest (no velocity, no body rate, no wind) the body wrench must be ``[R^T (0, 0, m g); 0]``: zero
    moment, and a body force ``f`` of norm exactly ``m g`` that the attitude R turns to the vertical. Any
    direction of ``f`` in B can be turned to +Z_E, so a static hover exists at *some* attitude iff the
    zero-moment force set ``Z0 = {E_f u : E_tau u = 0, lo <= u <= hi}`` meets the sphere ``|f| = m g``.
    Z0 is a convex polytope, so the norm takes on Z0 every value between its minimum and its maximum:

        hover possible  <=>  min_{Z0} |f|  <=  m g  <=  max_{Z0} |f|.

    The maximum of the convex function |f| is attained at a vertex of Z0 (exact vertex enumeration); the
    minimum is 0 when ``lo = 0`` (u = 0 is a zero-moment command) and otherwise the distance from the
    origin to Z0. It is not enough that Z0 contains a force *larger* than the weight when the rotors
    cannot idle (``omega_min > 0``): a force of norm exactly m g is needed, and Z0 may lie entirely outside
    that sphere. ``hover_level`` is the special case ``f = (0, 0, m g)`` (an LP feasibility test).

Strictly inside the limits (the sense of Michieletto et al.)
    An equilibrium that needs a working rotor exactly at a limit (typically: stopped) cannot be held,
    because no correction is available in one direction. Following Michieletto, Ryll & Franchi (2018),
    whose realisability condition asks for a zero-moment command u > 0, a hover counts as *possible* only if
    (i) the moment matrix of the working rotors has rank 3 and (ii) the hover wrench is reachable with every
    working rotor strictly inside its limits (an LP maximising the slack to the limits; slack > 1e-6 of
    omega_max^2). For the tilted case (ii) reads: a zero-moment command strictly inside the limits exists
    and ``min |f| < m g < max |f|`` over Z0 (the image of the relative interior of the command polytope
    is the relative interior of Z0, on which |f| takes every value strictly between its extremes).
    Equilibria that exist only on the limits get the status MARGINAL. This is what makes a flat
    hexarotor that lost a rotor "not hoverable": its only zero-moment commands stop the opposite rotor too.

Least-tilted hover
    Among the hover forces the one closest to +Z_B (smallest body tilt) maximises f_z on
    ``Z0 ∩ {|f| = m g}``. The maximiser lies either on an edge of Z0 (found exactly as the sphere crossings
    of the segments between vertices) or inside a facet (the highest point of the circle cut from the
    sphere by the facet's plane, kept if it lies in the facet); both candidate sets are enumerated, so the
    result is exact up to round-off. The attitude is then ``pitch = -asin(f_x/|f|)``,
    ``roll = atan2(f_y, f_z)``, yaw 0 (ZYX, :mod:`mrctrl.conventions`), and the rotor command comes from an
    LP at that wrench.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..airframe import Airframe
from ..conventions import rad_s_to_rpm
from ..errors import InputError, NoHoverError
from ..linalg import numerical_rank
from ..results import Result, Severity, Status
from ..trim import HoverTrim, hover_trim
from .polytope import ConvexSet
from .wrench_set import WrenchSet

__all__ = ["HoverStatus", "StaticHover", "RotorFailure", "FlightTrim", "flight_trim", "hover_level", "hover_possible",
           "static_hover", "static_hover_of_set", "euler_for_body_force", "rotor_failure_study", "STRICT_SLACK"]


class HoverStatus(Status):
    """Whether and how the vehicle can hover still (see the module docstring; severities as in
    :mod:`mrctrl.results`: a hover is ok, an equilibrium only on the limits degraded, none failed)."""

    LEVEL = ("level", Severity.OK)  # hover with the attitude level, strictly inside the limits
    TILTED = ("tilted", Severity.OK)  # hover only with the body tilted, strictly inside the limits
    MARGINAL = ("marginal", Severity.DEGRADED)  # an equilibrium exists only with rotors on their limits
    NONE = ("none", Severity.FAILED)  # no static equilibrium at any attitude


_HOVER_MESSAGES = {
    "level": "hovers level strictly inside the rotor limits",
    "tilted": "hovers only tilted (least tilt {tilt:.3g} deg), strictly inside the rotor limits",
    "marginal": "an equilibrium exists only with rotors on their limits (no controllable static hover)",
    "none": "no static equilibrium at any attitude within the rotor limits",
}


@dataclass(frozen=True, eq=False)
class StaticHover(Result):
    """The least-tilted static hover of an airframe (or its absence); a :class:`~mrctrl.results.Result`.

    Attributes
        status: :class:`HoverStatus`.
        force_body: (3,) hover force in B [N] (norm m g) of the least-tilted equilibrium; zeros when NONE.
        euler: (3,) attitude [roll, pitch, yaw] [rad] that turns force_body to +Z_E (yaw 0); zeros if NONE.
        tilt_deg: angle between force_body and +Z_B [deg]; NaN when NONE.
        omega_squared: (n,) rotor command [rad^2/s^2] (the lower limits - rotors idle, the safe value - when NONE).
        residual: (6,) ``E_B u - [force_body; 0]`` [N, N m].
        min_force_norm, max_force_norm: range of |f| over the zero-moment force set [N].
    """

    status: HoverStatus
    force_body: np.ndarray
    euler: np.ndarray
    tilt_deg: float
    omega_squared: np.ndarray
    residual: np.ndarray
    min_force_norm: float
    max_force_norm: float

    _dict_fields: ClassVar[tuple[str, ...]] = ("status", "force_body", "euler", "tilt_deg", "omega_squared",
                                               "min_force_norm", "max_force_norm")

    @property
    def message(self) -> str:
        """The status in words."""
        return _HOVER_MESSAGES[self.status.value].format(tilt=self.tilt_deg)

    @property
    def possible(self) -> bool:
        """A hover strictly inside the limits exists (LEVEL or TILTED)."""
        return self.status in (HoverStatus.LEVEL, HoverStatus.TILTED)

    @property
    def equilibrium(self) -> bool:
        """A static equilibrium exists at all (possibly with rotors on their limits)."""
        return self.status is not HoverStatus.NONE

    @property
    def level(self) -> bool:
        return self.status is HoverStatus.LEVEL


def euler_for_body_force(force_body: np.ndarray) -> np.ndarray:
    """ZYX attitude [roll, pitch, 0] [rad] whose rotation R turns the body vector ``force_body`` to +Z_E.

    The third row of R is ``R^T e_z = (-sin pitch, cos pitch sin roll, cos pitch cos roll)``.
    """
    f = np.asarray(force_body, dtype=float).reshape(3)
    norm = float(np.linalg.norm(f))
    if not norm > 0:
        raise InputError(f"force_body must be a nonzero vector, got {f.tolist()}")
    d = f / norm
    return np.array([np.arctan2(d[1], d[2]), -np.arcsin(np.clip(d[0], -1.0, 1.0)), 0.0])


def hover_level(airframe: Airframe) -> bool:
    """True iff the airframe hovers level strictly inside its rotor limits (see the module docstring)."""
    return static_hover(airframe).level


def hover_possible(airframe: Airframe) -> bool:
    """True iff a static hover strictly inside the limits exists at some attitude (module docstring)."""
    return static_hover(airframe).possible


def static_hover(airframe: Airframe) -> StaticHover:
    """The least-tilted static hover of ``airframe`` (status NONE if there is none)."""
    return static_hover_of_set(WrenchSet.from_airframe(airframe))


def _min_norm(z0: ConvexSet, wset: WrenchSet) -> float:
    """Distance [N] from the origin to the zero-moment force set (0 if it contains the origin)."""
    if bool(z0.contains(np.zeros(3))[0]):
        return 0.0
    # Frank-Wolfe-free exact route: minimise |V^T w| over the simplex with a tiny QP in the weights.
    from ..qp import solve_qp_daqp  # local: only needed when the rotors cannot idle

    V = z0.vertices / wset.weight
    k = V.shape[0]
    P = V @ V.T + 1e-12 * np.eye(k)
    w = solve_qp_daqp(P, np.zeros(k), A=np.ones((1, k)), b=np.ones(1), lb=np.zeros(k))
    if w is None:
        return float(np.min(np.linalg.norm(z0.vertices, axis=1)))
    return float(np.linalg.norm(V.T @ w)) * wset.weight


def _sphere_candidates(z0: ConvexSet, radius: float) -> np.ndarray:
    """Points of Z0 with |f| = radius that contain the maximiser of f_z (see module docstring)."""
    V = z0.points if z0.points.shape[0] <= 400 else z0.vertices
    norms = np.linalg.norm(V, axis=1)
    cands = [V[np.abs(norms - radius) <= 1e-12 * radius]]
    # crossings of the segments between point pairs (covers every edge)
    inside, outside = V[norms < radius], V[norms > radius]
    if inside.size and outside.size:
        a = inside[:, None, :]
        d = outside[None, :, :] - a  # (i, o, 3)
        aa = np.sum(a * a, axis=2)
        ad = np.sum(a * d, axis=2)
        dd = np.sum(d * d, axis=2)
        t = (-ad + np.sqrt(np.maximum(ad * ad - dd * (aa - radius**2), 0.0))) / np.maximum(dd, 1e-300)
        cands.append((a + t[..., None] * d).reshape(-1, 3))
    # the highest point of the circle cut by each facet plane (dimension 3) or the hull plane (dimension 2)
    if z0.dimension >= 2:
        if z0.dimension == 3:
            normals = z0.equations[:, :3] @ z0.basis.T  # hull coords -> B (basis is orthonormal)
            offsets = z0.equations[:, 3] * z0.scale - normals @ z0.origin
        else:
            n = np.cross(z0.basis[:, 0], z0.basis[:, 1])
            normals = np.vstack([n, -n])
            offsets = np.array([-n @ z0.origin, n @ z0.origin])
        for nrm, off in zip(normals, offsets, strict=True):
            c = -off  # plane nrm . f = c
            if abs(c) > radius:
                continue
            centre = c * nrm
            r = np.sqrt(max(radius**2 - c * c, 0.0))
            up = np.array([0.0, 0.0, 1.0]) - nrm[2] * nrm
            if np.linalg.norm(up) < 1e-12:  # horizontal plane: every circle point is equally high
                up = np.array([1.0, 0.0, 0.0]) - nrm[0] * nrm
            cands.append((centre + r * up / np.linalg.norm(up))[None, :])
    pts = np.vstack(cands) if cands else np.zeros((0, 3))
    if pts.size == 0:
        return pts
    return pts[z0.contains(pts, tol=1e-7)]


STRICT_SLACK: float = 1e-6
"""Slack to the rotor limits (fraction of omega_max^2) above which a command is strictly inside them."""


def static_hover_of_set(wset: WrenchSet) -> StaticHover:
    """The least-tilted static hover for a :class:`~mrctrl.capability.WrenchSet` (see :func:`static_hover`)."""
    weight = wset.weight
    active = wset.hi > wset.lo
    moment_rank_ok = numerical_rank(wset.E[3:, active]) == 3 if active.any() else False
    z0 = wset.zero_moment_force_polytope()

    def none(min_norm: float = float("nan"), max_norm: float = float("nan")) -> StaticHover:
        return StaticHover(HoverStatus.NONE, np.zeros(3), np.zeros(3), float("nan"), wset.lo.copy(),
                           -wset.hover_wrench, min_norm, max_norm)

    if z0.is_empty:
        return none()
    max_norm = float(np.max(np.linalg.norm(z0.vertices, axis=1)))
    min_norm = _min_norm(z0, wset)
    level = wset.feasible(wset.hover_wrench)
    if level.ok:
        strict = moment_rank_ok and wset.max_slack(dict(enumerate(wset.hover_wrench))) > STRICT_SLACK
        status = HoverStatus.LEVEL if strict else HoverStatus.MARGINAL
        if status is HoverStatus.LEVEL or not _strict_tilted(wset, min_norm, max_norm, moment_rank_ok):
            return StaticHover(status, np.array([0.0, 0.0, weight]), np.zeros(3), 0.0, level.omega_squared,
                               level.wrench - wset.hover_wrench, min_norm, max_norm)
    if not (min_norm <= weight * (1 + 1e-9) and max_norm >= weight * (1 - 1e-9)):
        return none(min_norm, max_norm)
    cands = _sphere_candidates(z0, weight)
    if level.ok:  # the level force is attainable, only not strictly: it is the infimum of the tilt
        cands = np.vstack([[0.0, 0.0, weight], cands])
    if cands.shape[0] == 0:  # only possible through round-off at a tangency: report no hover
        return none(min_norm, max_norm)
    f = cands[int(np.argmax(cands[:, 2]))]
    f = f * (weight / np.linalg.norm(f))
    target = np.concatenate([f, np.zeros(3)])
    lp = wset.feasible(target)
    if not lp.ok:  # a boundary point HiGHS judges marginally infeasible: hold only the thrust along f
        rows = np.vstack([np.concatenate([f / weight, np.zeros(3)]), np.eye(6)[3:]])
        lp = wset.maximize_linear(np.zeros(6), rows, [weight, 0.0, 0.0, 0.0])
    tilt = float(np.degrees(np.arccos(np.clip(f[2] / weight, -1.0, 1.0))))
    status = HoverStatus.TILTED if _strict_tilted(wset, min_norm, max_norm, moment_rank_ok) else HoverStatus.MARGINAL
    return StaticHover(status, f, euler_for_body_force(f), tilt, lp.omega_squared, lp.wrench - target,
                       min_norm, max_norm)


def _strict_tilted(wset: WrenchSet, min_norm: float, max_norm: float, moment_rank_ok: bool) -> bool:
    """A zero-moment command strictly inside the limits exists and m g lies strictly between the norms."""
    if not moment_rank_ok or not (min_norm < wset.weight < max_norm):
        return False
    return wset.max_slack({3: 0.0, 4: 0.0, 5: 0.0}) > STRICT_SLACK


@dataclass(frozen=True)
class FlightTrim(HoverTrim):
    """The equilibrium a controller is built about (:func:`flight_trim`): a :class:`~mrctrl.trim.HoverTrim`
    (``euler`` its attitude, ``thrust_axis`` the body direction of its force) with the analysis' verdict.

    Attributes (besides those of HoverTrim)
        status: the :class:`HoverStatus` of the airframe (LEVEL, TILTED or MARGINAL; never NONE).
        tilt_deg: angle between the hover force and +Z_B [deg] (0 when level).
    """

    status: HoverStatus
    tilt_deg: float

    @property
    def level(self) -> bool:
        """The trim attitude is level (the hover force along +Z_B)."""
        return self.tilt_deg == 0.0

    def describe(self) -> str:
        """One line for a run's notes: the trim's tilt and attitude."""
        if self.level:
            return "level hover trim"
        roll, pitch = np.degrees(self.euler[:2])
        return (f"hover trim tilted {self.tilt_deg:.3g} deg (roll {roll:+.3g}, pitch {pitch:+.3g} deg), the "
                f"analysis' least-tilted static hover ({self.status.value})")


def flight_trim(airframe: Airframe, wrench_set: WrenchSet | None = None) -> FlightTrim:
    """The trim every controller flies about: the level hover trim (:func:`mrctrl.trim.hover_trim`, rotors
    closest to equal) when the airframe hovers level within its rotor limits; otherwise the least-tilted static
    hover of :func:`static_hover` (a tilted design after a rotor loss), at its attitude and, with the rotors
    closest to equal at that attitude, its rotor command (the analysis' own when the QP finds none). Raises
    :class:`~mrctrl.errors.NoHoverError` when there is no static equilibrium at any attitude.
    ``wrench_set``: the airframe's :class:`WrenchSet` when already built (``capability(af).wrench_set``)."""
    try:
        level = hover_trim(airframe)
    except NoHoverError:
        level = None
    if level is not None:
        status = HoverStatus.LEVEL if not airframe.failed_rotors else static_hover_of_set(
            wrench_set if wrench_set is not None else WrenchSet.from_airframe(airframe)).status
        if status in (HoverStatus.TILTED, HoverStatus.NONE):  # level only on the limits: not a strict hover
            status = HoverStatus.MARGINAL
        return FlightTrim(level.omega_squared, level.omega, level.rpm, level.euler, level.wrench_required,
                          level.residual, status, 0.0)
    hover = static_hover_of_set(wrench_set if wrench_set is not None else WrenchSet.from_airframe(airframe))
    if not hover.equilibrium:
        raise NoHoverError(f"airframe {airframe.name!r} has no static equilibrium at any attitude within its rotor "
                           f"limits (failed rotors {[i + 1 for i in airframe.failed_rotors]}): {hover.message}")
    try:
        trim = hover_trim(airframe, hover.euler)
        u = trim.omega_squared
    except NoHoverError:  # the least tilt lies on the limits: keep the analysis' LP command
        u = np.asarray(hover.omega_squared, dtype=float)
    E = airframe.movement_matrix()
    wrench = np.concatenate([hover.force_body, np.zeros(3)])
    omega = np.sqrt(np.maximum(u, 0.0))
    return FlightTrim(u, omega, rad_s_to_rpm(omega), np.asarray(hover.euler, dtype=float), wrench, E @ u - wrench,
                      hover.status, float(hover.tilt_deg))


@dataclass(frozen=True)
class RotorFailure:
    """Robustness to the loss of one rotor (stopped: omega = 0), in the sense of this module.

    Attributes
        rotor: motor number (1-based, the airframe's numbering); index: 0-based column of E_B.
        status: :class:`HoverStatus` of the vehicle without that rotor.
        hover_possible: a static hover strictly inside the limits exists at some attitude (LEVEL/TILTED).
        hover_level: the same with the attitude level.
        equilibrium: a static equilibrium exists at all, possibly only with rotors on their limits.
        hover_tilt_deg: least body tilt of a static equilibrium [deg] (NaN when none).
        torque_margin: at that least-tilted equilibrium, the smallest over +-X, +-Y, +-Z of the largest torque
            [N m] with the thrust along the hover force held at m g and the other two torques zero (the
            force across the hover direction is left free); 0 when there is no equilibrium.
        hover_rpm: rotor speeds of that equilibrium [rpm] (zeros when none).
    """

    rotor: int
    index: int
    status: HoverStatus
    hover_possible: bool
    hover_level: bool
    equilibrium: bool
    hover_tilt_deg: float
    torque_margin: float
    hover_rpm: tuple[float, ...]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (a NaN tilt becomes None)."""
        return {
            "rotor": self.rotor,
            "status": self.status.value,
            "hover_possible": self.hover_possible,
            "hover_level": self.hover_level,
            "equilibrium": self.equilibrium,
            "hover_tilt_deg": float(self.hover_tilt_deg) if np.isfinite(self.hover_tilt_deg) else None,
            "torque_margin": self.torque_margin,
            "hover_rpm": list(self.hover_rpm),
        }


def rotor_failure_study(wset: WrenchSet) -> tuple[RotorFailure, ...]:
    """Static-hover robustness to the loss of each rotor in turn (see :class:`RotorFailure`)."""
    out = []
    for i in range(wset.n):
        failed = wset.with_failed([i])
        hover = static_hover_of_set(failed)
        if hover.equilibrium:
            margin = min(failed.max_torque_at_thrust_exact(hover.force_body, wset.weight).values())
            rpm = tuple(float(v) for v in rad_s_to_rpm(np.sqrt(np.maximum(hover.omega_squared, 0.0))))
        else:
            margin, rpm = 0.0, tuple(0.0 for _ in range(wset.n))
        out.append(RotorFailure(i + 1, i, hover.status, hover.possible, hover.level, hover.equilibrium,
                                hover.tilt_deg, float(margin), rpm))
    return tuple(out)
