"""The controllability report of one airframe: :func:`controllability` -> :class:`ControllabilityReport`.

The report answers, number by number, whether a design is *usefully* fully actuated - not only whether
E_B has rank 6. Its :meth:`ControllabilityReport.to_dict` is the ``summary.json`` object of the
``mrctrl report controllability`` command (one per design). Units: N, N m, N^3, (N m)^3, rad^2/s^2, rpm,
deg; forces and torques in the body frame B; "hover" means the level hover trim of
:func:`mrctrl.trim.hover_trim`.

Definitions of the headline numbers
    ``decoupled``: the position can be moved with the attitude held - a nonzero lateral force at zero
    moment, weight supported, within the rotor limits, along each of +X, -X, +Y, -Y (threshold
    ``decoupling_tol`` times the weight, default 1e-6).
    ``lateral_authority``: the smallest of those four forces divided by the weight (the quantitative margin
    of ``decoupled``; 0 for a flat multirotor, a few thousandths for a radially tilted hexarotor, tenths
    for a tangentially tilted one).
    ``torque_margin``: the smallest of the six decoupled torques (about +-X, +-Y, +-Z, force held at hover,
    other torques zero) [N m].
    ``thrust_ratio``: total rotor thrust at hover / weight (1/cos gamma for a symmetric tilt): the thrust
    lost to tilt is ``1 - 1/thrust_ratio`` of what the rotors produce.
    ``gramian_*``: eigenvalues of the finite-horizon controllability Gramian of the linearisation with the
    inputs normalised by the rotor range, ``v = (u - u_hover) / (u_max - u_min)`` (dimensionless); states in
    SI (m, rad, m/s, rad/s). ``gramian_position_min_eigenvalue`` [m^2] concerns the 3 position states.
    ``rotor_failure``: for each rotor stopped in turn, static hover strictly inside the limits at some
    attitude / level (:mod:`analysis.trim`: Michieletto, Ryll & Franchi's realisability, so that a flat
    hexarotor, whose only zero-moment commands then also stop the opposite rotor, is *not* fail-safe), the
    least body tilt of an equilibrium [deg] and the torque margin there [N m] (0 when there is none).
"""

from __future__ import annotations

import math
import types
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mrctrl.airframe import Airframe
from mrctrl.conventions import rad_s_to_rpm
from mrctrl.errors import InputError

from .coupling import ActuationClass, CouplingClass, ThrustClass, coupling_analysis
from .gramian import controllability_gramian, kalman_rank
from .linearize import linearize_hover
from .trim import HoverStatus, level_hover_trim, static_hover_of_set
from .wrench_set import FORCE_DIRECTIONS, WrenchSet

USEFUL_LATERAL_AUTHORITY: float = 0.05
"""Below this lateral authority (fraction of the weight) the verdict calls a rank-6 design effectively
under-actuated: it cannot hold even a 3 deg equivalent lateral acceleration without tilting."""


def _frozen_map(d: Mapping[str, float]) -> Mapping[str, float]:
    return types.MappingProxyType({k: float(v) for k, v in d.items()})


@dataclass(frozen=True)
class RotorFailure:
    """Robustness to the loss of one rotor (stopped: omega = 0), in the sense of :mod:`analysis.trim`.

    Attributes
        rotor: motor number (1-based, the airframe's numbering); index: 0-based column of E_B.
        status: :class:`~analysis.trim.HoverStatus` of the vehicle without that rotor.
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
        """A JSON-ready dict (infinite or NaN values as None)."""
        return {
            "rotor": self.rotor,
            "status": self.status.value,
            "hover_possible": self.hover_possible,
            "hover_level": self.hover_level,
            "equilibrium": self.equilibrium,
            "hover_tilt_deg": _json_float(self.hover_tilt_deg),
            "torque_margin": self.torque_margin,
            "hover_rpm": list(self.hover_rpm),
        }


def _json_float(x: float) -> float | None:
    """JSON has no NaN/inf: they become null (documented per key)."""
    return float(x) if math.isfinite(x) else None


@dataclass(frozen=True)
class ControllabilityReport:
    """Controllability of one airframe at hover (see the module docstring for each definition)."""

    airframe_name: str
    scheme: str
    configuration: str | None
    tilt_deg: float
    n_rotors: int
    weight: float
    singular_values: tuple[float, ...]
    rank: int
    condition_number: float
    actuation_class: ActuationClass
    thrust_class: ThrustClass
    coupling_class: CouplingClass
    decoupled_force_dimension: int
    kalman_rank: int
    decoupled: bool
    lateral_authority: float
    lateral_force_at_hover: float
    max_force_zero_moment: Mapping[str, float]
    max_force_unconstrained: Mapping[str, float]
    max_torque_unconstrained: Mapping[str, float]
    max_torque_decoupled: Mapping[str, float]
    torque_margin: float
    force_zonotope_volume: float
    zero_moment_force_polytope_volume: float
    torque_zonotope_volume: float
    gramian_horizon: float
    gramian_min_eigenvalue: float
    gramian_trace: float
    gramian_position_min_eigenvalue: float
    hover_omega_squared: tuple[float, ...]
    hover_rpm: tuple[float, ...]
    hover_residual: float
    thrust_ratio: float
    rotor_failure: tuple[RotorFailure, ...]
    airframe: Airframe | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("max_force_zero_moment", "max_force_unconstrained", "max_torque_unconstrained",
                     "max_torque_decoupled"):
            object.__setattr__(self, name, _frozen_map(getattr(self, name)))

    # ------------------------------------------------------------------ derived
    @property
    def fully_actuated(self) -> bool:
        return self.actuation_class is ActuationClass.FULLY_ACTUATED

    @property
    def hover_rpm_mean(self) -> float:
        return float(np.mean(self.hover_rpm))

    @property
    def thrust_lost_to_tilt(self) -> float:
        """Fraction of the total rotor thrust at hover that does not lift (1 - cos gamma when symmetric)."""
        return 1.0 - 1.0 / self.thrust_ratio

    @property
    def rotor_failures_survived(self) -> int:
        return sum(1 for f in self.rotor_failure if f.hover_possible)

    @property
    def verdict(self) -> str:
        """One plain-language sentence about the design."""
        lat = self.lateral_force_at_hover
        if self.rank < 6:
            core = (f"under-actuated (rank {self.rank}): no lateral force at zero moment, "
                    "it must tilt to move sideways")
        elif self.lateral_authority < USEFUL_LATERAL_AUTHORITY:
            core = (f"rank 6 but only {100 * self.lateral_authority:.2g} % of weight laterally "
                    f"({lat:.3g} N) at zero moment: effectively under-actuated")
        else:
            core = (f"fully actuated with {lat:.3g} N lateral force at hover "
                    f"({100 * self.lateral_authority:.0f} % of weight)")
        tail = self._failure_sentence()
        return f"{core}; {tail}."

    def _failure_sentence(self) -> str:
        failures = self.rotor_failure
        if not failures:
            return "rotor failures not studied"
        if all(f.hover_possible for f in failures):
            margin = min(f.torque_margin for f in failures)
            return f"hovers still after losing any single rotor (least torque margin {margin:.2g} N m)"
        lost = [f for f in failures if not f.hover_possible]
        which = "any single rotor" if len(lost) == len(failures) else \
            f"rotor {', '.join(str(f.rotor) for f in lost)}"
        if all(f.equilibrium for f in lost):
            return (f"after losing {which} only equilibria with rotors on their limits remain "
                    "(no controllable static hover)")
        return f"cannot hover still after losing {which}"

    def to_dict(self) -> dict[str, Any]:
        """The ``summary.json`` object (strict JSON: infinities and NaN become null)."""
        return {
            "airframe": self.airframe_name,
            "scheme": self.scheme,
            "configuration": self.configuration,
            "tilt_deg": self.tilt_deg,
            "n_rotors": self.n_rotors,
            "weight": self.weight,
            "rank": self.rank,
            "singular_values": list(self.singular_values),
            "condition_number": _json_float(self.condition_number),
            "actuation_class": self.actuation_class.value,
            "thrust_class": self.thrust_class.value,
            "coupling_class": self.coupling_class.value,
            "decoupled_force_dimension": self.decoupled_force_dimension,
            "kalman_rank": self.kalman_rank,
            "decoupled": self.decoupled,
            "lateral_authority": self.lateral_authority,
            "lateral_force_at_hover": self.lateral_force_at_hover,
            "max_force_zero_moment": dict(self.max_force_zero_moment),
            "max_force_unconstrained": dict(self.max_force_unconstrained),
            "max_torque_unconstrained": dict(self.max_torque_unconstrained),
            "max_torque_decoupled": dict(self.max_torque_decoupled),
            "torque_margin": self.torque_margin,
            "force_zonotope_volume": self.force_zonotope_volume,
            "zero_moment_force_polytope_volume": self.zero_moment_force_polytope_volume,
            "torque_zonotope_volume": self.torque_zonotope_volume,
            "gramian_horizon": self.gramian_horizon,
            "gramian_min_eigenvalue": self.gramian_min_eigenvalue,
            "gramian_trace": self.gramian_trace,
            "gramian_position_min_eigenvalue": self.gramian_position_min_eigenvalue,
            "hover_rpm": list(self.hover_rpm),
            "hover_rpm_mean": self.hover_rpm_mean,
            "hover_residual": self.hover_residual,
            "thrust_ratio": self.thrust_ratio,
            "thrust_lost_to_tilt": self.thrust_lost_to_tilt,
            "rotor_failures_survived": self.rotor_failures_survived,
            "rotor_failure": [f.to_dict() for f in self.rotor_failure],
            "verdict": self.verdict,
        }


def _design_labels(airframe: Airframe) -> tuple[str, str | None, float]:
    lay = airframe.layout
    if lay is None:
        return "custom", None, 0.0
    return lay.scheme, (lay.configuration if lay.scheme == "radial" else None), float(lay.tilt_deg)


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


def controllability(airframe: Airframe, *, horizon: float = 1.0, decoupling_tol: float = 1e-6,
                    rotor_failures: bool = True) -> ControllabilityReport:
    """The controllability report of ``airframe`` at its level hover.

    ``horizon`` [s] is the Gramian horizon T; ``decoupling_tol`` the fraction of the weight below which a
    lateral force counts as zero; ``rotor_failures=False`` skips the failure study (an empty tuple).
    Raises :class:`~mrctrl.errors.NoHoverError` when the airframe cannot hover level.
    """
    if not isinstance(airframe, Airframe):
        raise InputError(f"airframe must be an mrctrl Airframe, got {type(airframe).__name__}")
    if not (np.isfinite(horizon) and horizon > 0):
        raise InputError(f"horizon must be > 0 s, got {horizon!r}")
    if not (np.isfinite(decoupling_tol) and 0 < decoupling_tol < 1):
        raise InputError(f"decoupling_tol must be in (0, 1), got {decoupling_tol!r}")
    trim = level_hover_trim(airframe)
    E = airframe.movement_matrix()
    lo, hi = airframe.rotor_limits()
    active = hi > 0
    sv = np.linalg.svd(E, compute_uv=False)
    classes = coupling_analysis(E, active=active)
    cond = float(sv[0] / sv[-1]) if classes.rank == 6 and sv[-1] > 0 else math.inf

    lin = linearize_hover(airframe, trim)
    B_normalised = lin.B * (hi - lo)[None, :]
    k_rank = kalman_rank(lin.A, B_normalised)
    W = controllability_gramian(lin.A, B_normalised, horizon)
    w_eig = np.linalg.eigvalsh(W)
    w_pos = np.linalg.eigvalsh(W[:3, :3])

    wset = WrenchSet(E, lo, hi, airframe.weight, airframe.name)
    f_zm = wset.max_force_zero_moment()
    lateral = min(f_zm[k] for k in FORCE_DIRECTIONS[:4])
    t_dec = wset.max_torque_decoupled()
    z0 = wset.zero_moment_force_polytope()
    thrust = float(np.sum(airframe.thrust_coefficient * trim.omega_squared))
    scheme, configuration, tilt = _design_labels(airframe)
    return ControllabilityReport(
        airframe_name=airframe.name,
        scheme=scheme,
        configuration=configuration,
        tilt_deg=tilt,
        n_rotors=airframe.n_rotors,
        weight=airframe.weight,
        singular_values=tuple(float(s) for s in sv),
        rank=classes.rank,
        condition_number=cond,
        actuation_class=classes.actuation_class,
        thrust_class=classes.thrust_class,
        coupling_class=classes.coupling_class,
        decoupled_force_dimension=classes.decoupled_force_dimension,
        kalman_rank=k_rank,
        decoupled=bool(lateral > decoupling_tol * airframe.weight),
        lateral_authority=float(lateral / airframe.weight),
        lateral_force_at_hover=float(lateral),
        max_force_zero_moment=f_zm,
        max_force_unconstrained=wset.max_unconstrained("force"),
        max_torque_unconstrained=wset.max_unconstrained("torque"),
        max_torque_decoupled=t_dec,
        torque_margin=float(min(t_dec.values())),
        force_zonotope_volume=wset.force_zonotope_volume(),
        zero_moment_force_polytope_volume=z0.volume,
        torque_zonotope_volume=wset.torque_zonotope_volume(),
        gramian_horizon=float(horizon),
        gramian_min_eigenvalue=float(max(w_eig[0], 0.0)),
        gramian_trace=float(np.trace(W)),
        gramian_position_min_eigenvalue=float(max(w_pos[0], 0.0)),
        hover_omega_squared=tuple(float(v) for v in trim.omega_squared),
        hover_rpm=tuple(float(v) for v in trim.rpm),
        hover_residual=float(trim.residual_norm),
        thrust_ratio=thrust / airframe.weight,
        rotor_failure=rotor_failure_study(wset) if rotor_failures else (),
        airframe=airframe,
    )
