"""Airframe description: frozen, validated dataclasses ``Rotor`` and ``Airframe``.

Units: SI throughout (kg, m, s, rad). Frames and signs: :mod:`mrctrl.conventions`.
Rotor indices in the API are 0-based array indices; motor *numbers* (PX4, CLI) are 1-based.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .conventions import CCW, CW, GRAVITY, rad_s_to_rpm
from .errors import AirframeError
from .geometry import Layout, movement_matrix_from_geometry
from .propulsion import MotorDynamics, RotorAerodynamics, estimated_rotor_radius, scaled_rotor_aerodynamics


def is_real_number(value: Any) -> bool:
    """True for an int or float (numpy's too), False for bools, strings and everything else: a value read
    from a file as ``true`` or ``"1.5"`` is not a number."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def _number(name: str, value: Any) -> float:
    if not is_real_number(value):
        raise AirframeError(f"{name} must be a number, got {value!r} ({type(value).__name__})")
    try:
        return float(value)
    except OverflowError as exc:  # an int too large for a float
        raise AirframeError(f"{name} must be finite, got an integer of {len(str(value))} digits") from exc


def _finite_vector(name: str, value: Any, length: int) -> tuple[float, ...]:
    if isinstance(value, np.ndarray):
        items = list(value.reshape(-1)) if value.dtype.kind in "fiu" else [value]
    elif isinstance(value, (list, tuple)):
        items = list(value)
    else:
        raise AirframeError(f"{name} must be {length} numbers, got {value!r}")
    if len(items) != length:
        raise AirframeError(f"{name} must have length {length}, got {len(items)} ({value!r})")
    arr = np.array([_number(name, v) for v in items], dtype=float)
    if not np.all(np.isfinite(arr)):
        raise AirframeError(f"{name} must be finite, got {value!r}")
    return tuple(float(v) for v in arr)


def _no_overflow(af: Airframe) -> None:
    """Refuse finite parameters whose products overflow: the weight m g, the thrust b omega_max^2 and drag torque
    d omega_max^2 of a rotor at full speed (a mass of 1e308 kg gave an infinite weight)."""
    w2 = af.omega_max * af.omega_max
    if not math.isfinite(w2):
        raise AirframeError(f"Airframe.omega_max [rad/s] = {af.omega_max!r} is too large: omega_max^2 overflows")
    for name, value, product in (("mass [kg]", af.mass, af.mass * GRAVITY),
                                 ("thrust_coefficient [N s^2]", af.thrust_coefficient, af.thrust_coefficient * w2),
                                 ("drag_coefficient [N m s^2]", af.drag_coefficient, af.drag_coefficient * w2)):
        if not math.isfinite(product):
            what = "its weight m g" if name.startswith("mass") else "its value times omega_max^2 (full speed)"
            raise AirframeError(f"Airframe.{name} = {value!r} is too large: {what} overflows")


def _positive(name: str, value: Any, allow_zero: bool = False) -> float:
    v = _number(name, value)
    ok = np.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        raise AirframeError(f"{name} must be {'>= 0' if allow_zero else '> 0'} and finite, got {value!r}")
    return v


def as_index(name: str, value: Any) -> int:
    """An integral number as an int (``1.0`` is 1); AirframeError naming ``name`` for 1.5, bools, strings."""
    if not is_real_number(value) or not np.isfinite(float(value)) or float(value) != int(value):
        raise AirframeError(f"{name} must be an integer, got {value!r}")
    return int(value)


COLOCATED_DISTANCE: float = 1e-4
"""Two rotors closer than this [m] are the same place: an airframe with them is refused."""


@dataclass(frozen=True)
class Rotor:
    """One propulsion unit.

    Attributes
        position: rotor centre in B [m] (xi_Pi of eq. 8).
        axis: thrust direction in B, normalised on construction (eta_Pi of eq. 9).
        spin: PR, +1 for clockwise seen from above (CW), -1 counter-clockwise (CCW).
    """

    position: tuple[float, float, float]
    axis: tuple[float, float, float]
    spin: int

    def __post_init__(self) -> None:
        pos = _finite_vector("Rotor.position", self.position, 3)
        axis = np.array(_finite_vector("Rotor.axis", self.axis, 3))
        norm = float(np.linalg.norm(axis))
        if norm < 1e-9:
            raise AirframeError(f"Rotor.axis must be a nonzero vector, got {self.axis!r} (length {norm:g})")
        if not is_real_number(self.spin) or self.spin not in (CW, CCW):
            raise AirframeError(f"Rotor.spin must be +1 (CW) or -1 (CCW), got {self.spin!r}")
        object.__setattr__(self, "position", pos)
        object.__setattr__(self, "axis", tuple(float(a) for a in axis / norm))
        object.__setattr__(self, "spin", int(self.spin))


@dataclass(frozen=True)
class Airframe:
    """A multirotor: rigid body + rotors + propeller coefficients + limits.

    Attributes
        mass: total mass m [kg].
        inertia: 3x3 inertia about the centre of gravity in B [kg m^2], symmetric positive definite.
        rotors: the rotors, in the airframe's numbering (column order of E_B).
        thrust_coefficient: b [N s^2], thrust = b omega^2 (eq. 12).
        drag_coefficient: d [N m s^2], drag torque = d omega^2 (eq. 13).
        rotor_inertia: J_r [kg m^2] of one rotor + propeller about its axis (gyroscopic torque).
        omega_min, omega_max: rotor speed limits [rad/s], the same for all rotors.
        body_drag: linear aerodynamic drag coefficients of the body along X_B, Y_B, Z_B [N s/m];
            the drag force in B is -diag(body_drag) v_air, v_air the air-relative velocity in B.
        failed_rotors: 0-based indices of rotors that produce nothing (their speed bounds are zero).
        motor: the nominal motor dynamics (:class:`mrctrl.propulsion.MotorDynamics`: rotor-speed time
            constants [s], slew limit [rad/s^2]), or None when not known. The realistic plant flies them; the
            controllers' filter bandwidths and latency predictor derive from them.
        rotor_aerodynamics: the nominal rotor drag and axial inflow [kg/rad]
            (:class:`mrctrl.propulsion.RotorAerodynamics`), or None: scaled from the thrust coefficient and the
            rotor radius (:meth:`nominal_rotor_aerodynamics`).
        rotor_radius: propeller radius [m], or None: estimated from the hub spacing
            (:func:`mrctrl.propulsion.estimated_rotor_radius`).
        name: a label.
        layout: the paper parametrisation the rotors came from, if any (enables E_B(gamma)).
    """

    mass: float
    inertia: Any
    rotors: tuple[Rotor, ...]
    thrust_coefficient: float
    drag_coefficient: float
    rotor_inertia: float = 0.0
    omega_min: float = 0.0
    omega_max: float = 600.0
    body_drag: tuple[float, float, float] = (0.0, 0.0, 0.0)
    failed_rotors: tuple[int, ...] = ()
    motor: MotorDynamics | None = None
    rotor_aerodynamics: RotorAerodynamics | None = None
    rotor_radius: float | None = None
    name: str = "custom"
    layout: Layout | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "mass", _positive("Airframe.mass [kg]", self.mass))
        raw = np.asarray(self.inertia, dtype=object) if not isinstance(self.inertia, np.ndarray) else self.inertia
        if raw.dtype == object and not all(is_real_number(v) for v in np.ravel(raw)):
            raise AirframeError(f"Airframe.inertia must be a 3x3 matrix (or 3 diagonal entries) of numbers, got "
                                f"{self.inertia!r}")
        try:
            inertia = np.asarray(self.inertia, dtype=float)
        except (TypeError, ValueError, OverflowError) as exc:
            raise AirframeError(f"Airframe.inertia must be a 3x3 matrix, got {self.inertia!r}") from exc
        if inertia.shape == (3,):
            inertia = np.diag(inertia)
        if inertia.shape != (3, 3):
            raise AirframeError(f"Airframe.inertia must be 3x3 (or 3 diagonal entries), got shape {inertia.shape}")
        if not np.all(np.isfinite(inertia)):
            raise AirframeError(f"Airframe.inertia must be finite, got {inertia.tolist()}")
        asym = float(np.max(np.abs(inertia - inertia.T)))
        if asym > 1e-9 * max(1.0, float(np.max(np.abs(inertia)))):
            raise AirframeError(f"Airframe.inertia must be symmetric, got asymmetry {asym:g} in {inertia.tolist()}")
        eig_min = float(np.min(np.linalg.eigvalsh(inertia)))
        if eig_min <= 0:
            raise AirframeError(
                f"Airframe.inertia must be symmetric positive definite (smallest eigenvalue {eig_min:g})"
            )
        set_(self, "inertia", tuple(tuple(float(v) for v in row) for row in inertia))
        rotors = tuple(self.rotors)
        if not all(isinstance(r, Rotor) for r in rotors):
            raise AirframeError("Airframe.rotors must be Rotor objects")
        if len(rotors) < 4:
            raise AirframeError(
                f"Airframe.rotors must hold at least 4 rotors (thrust + 3 torques), got {len(rotors)}"
            )
        pos = np.array([r.position for r in rotors])
        for i in range(len(rotors)):
            d = np.linalg.norm(pos[i + 1:] - pos[i], axis=1)
            if d.size and d.min() < COLOCATED_DISTANCE:
                j = i + 1 + int(np.argmin(d))
                raise AirframeError(f"Airframe.rotors: motors {i + 1} and {j + 1} are at the same place "
                                    f"{list(rotors[i].position)} m (closer than {COLOCATED_DISTANCE:g} m)")
        set_(self, "rotors", rotors)
        set_(self, "thrust_coefficient", _positive("Airframe.thrust_coefficient [N s^2]", self.thrust_coefficient))
        set_(self, "drag_coefficient",
             _positive("Airframe.drag_coefficient [N m s^2]", self.drag_coefficient, allow_zero=True))
        set_(self, "rotor_inertia", _positive("Airframe.rotor_inertia [kg m^2]", self.rotor_inertia, allow_zero=True))
        set_(self, "omega_min", _positive("Airframe.omega_min [rad/s]", self.omega_min, allow_zero=True))
        set_(self, "omega_max", _positive("Airframe.omega_max [rad/s]", self.omega_max))
        if self.omega_max <= self.omega_min:
            raise AirframeError(
                f"Airframe.omega_max must exceed omega_min, got omega_max={self.omega_max!r} "
                f"<= omega_min={self.omega_min!r}"
            )
        _no_overflow(self)
        drag = _finite_vector("Airframe.body_drag [N s/m]", self.body_drag, 3)
        if min(drag) < 0:
            raise AirframeError(f"Airframe.body_drag must be >= 0, got {self.body_drag!r}")
        set_(self, "body_drag", drag)
        if isinstance(self.failed_rotors, (str, bytes)) or not hasattr(self.failed_rotors, "__iter__"):
            raise AirframeError(f"Airframe.failed_rotors must be a list of 0-based rotor indices, got "
                                f"{self.failed_rotors!r}")
        failed = tuple(sorted({as_index("Airframe.failed_rotors", i) for i in self.failed_rotors}))
        bad = [i for i in failed if not 0 <= i < len(rotors)]
        if bad:
            raise AirframeError(
                f"Airframe.failed_rotors must be 0-based indices in [0, {len(rotors) - 1}], got {bad}"
            )
        set_(self, "failed_rotors", failed)
        if self.motor is not None and not isinstance(self.motor, MotorDynamics):
            raise AirframeError(f"Airframe.motor must be a MotorDynamics or None, got {self.motor!r}")
        if self.rotor_aerodynamics is not None and not isinstance(self.rotor_aerodynamics, RotorAerodynamics):
            raise AirframeError(f"Airframe.rotor_aerodynamics must be a RotorAerodynamics or None, got "
                                f"{self.rotor_aerodynamics!r}")
        if self.rotor_radius is not None:
            set_(self, "rotor_radius", _positive("Airframe.rotor_radius [m]", self.rotor_radius))
        if not isinstance(self.name, str) or not self.name:
            raise AirframeError(f"Airframe.name must be a non-empty string, got {self.name!r}")

    # ----------------------------------------------------------------- derived quantities
    @property
    def n_rotors(self) -> int:
        return len(self.rotors)

    @property
    def weight(self) -> float:
        """m g [N]."""
        return self.mass * GRAVITY

    @property
    def inertia_matrix(self) -> np.ndarray:
        return np.array(self.inertia)

    @property
    def positions(self) -> np.ndarray:
        """(3, n) rotor positions in B [m]."""
        return np.array([r.position for r in self.rotors]).T

    @property
    def axes(self) -> np.ndarray:
        """(3, n) unit thrust axes in B."""
        return np.array([r.axis for r in self.rotors]).T

    @property
    def spins(self) -> np.ndarray:
        """(n,) spin signs PR."""
        return np.array([r.spin for r in self.rotors], dtype=float)

    @property
    def tilt_deg(self) -> float:
        """The layout's tilt angle gamma [deg] (0 when the airframe has no paper layout)."""
        return self.layout.tilt_deg if self.layout is not None else 0.0

    def movement_matrix(self) -> np.ndarray:
        """E_B (6, n): rows [Fx, Fy, Fz, tau_x, tau_y, tau_z] in B per unit omega_i^2 [N/(rad/s)^2, N m/(rad/s)^2].

        Failed rotors keep their column: they are switched off through their bounds
        (:meth:`rotor_limits`), so that column indices always match the rotor numbering.
        """
        return movement_matrix_from_geometry(
            self.positions, self.axes, self.spins, self.thrust_coefficient, self.drag_coefficient
        )

    def rotor_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds on the inputs u = omega^2 [rad^2/s^2], shape (n,) each; failed rotors get [0, 0]."""
        lo = np.full(self.n_rotors, self.omega_min**2)
        hi = np.full(self.n_rotors, self.omega_max**2)
        for i in self.failed_rotors:
            lo[i] = hi[i] = 0.0
        return lo, hi

    @property
    def arm_length(self) -> float:
        """The layout's arm length [m], else the mean distance of the rotor hubs from the body Z axis."""
        if self.layout is not None:
            return float(self.layout.arm_length)
        return float(np.mean(np.linalg.norm(self.positions[0:2], axis=0)))

    @property
    def propeller_radius(self) -> float:
        """``rotor_radius`` [m], or its estimate from the hub spacing when not given."""
        return self.rotor_radius if self.rotor_radius is not None else estimated_rotor_radius(self.positions)

    def nominal_rotor_aerodynamics(self) -> RotorAerodynamics:
        """``rotor_aerodynamics``, or when not given the coefficients scaled from the thrust coefficient,
        :attr:`propeller_radius` and :attr:`arm_length` (:func:`mrctrl.propulsion.scaled_rotor_aerodynamics`);
        the effects a given one leaves None (translational lift, parasitic drag, ground effect) are the scaled
        ones."""
        scaled = scaled_rotor_aerodynamics(self.thrust_coefficient, self.propeller_radius, self.arm_length)
        if self.rotor_aerodynamics is not None:
            return self.rotor_aerodynamics.completed_with(scaled)
        return scaled

    @property
    def max_rpm(self) -> float:
        return float(rad_s_to_rpm(self.omega_max))

    def replace(self, **changes: Any) -> Airframe:
        """A copy with some fields changed (validated again); AirframeError naming an unknown field."""
        known = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise AirframeError(f"Airframe has no field(s) {unknown}; known: {sorted(known)}")
        return dataclasses.replace(self, **changes)

    def with_failed_rotors(self, indices: Sequence[int]) -> Airframe:
        """A copy with the rotors at these 0-based indices failed (in addition to already failed ones);
        AirframeError for an index that is not an integer in range."""
        if isinstance(indices, (str, bytes)) or not hasattr(indices, "__iter__"):
            raise AirframeError(f"with_failed_rotors takes a list of 0-based rotor indices, got {indices!r}")
        idx = tuple(as_index("with_failed_rotors index", i) for i in indices)
        return self.replace(failed_rotors=tuple(self.failed_rotors) + idx,
                            name=f"{self.name}-failed-{'-'.join(str(i + 1) for i in idx)}")

    def describe(self) -> str:
        """A multi-line human-readable summary (rotors numbered 1..n)."""
        lines = [
            f"Airframe {self.name!r}: {self.n_rotors} rotors, mass {self.mass:.4g} kg, weight {self.weight:.4g} N",
            f"  inertia diag [kg m^2]: [{', '.join(f'{v:.4g}' for v in np.diag(self.inertia_matrix))}]",
            f"  b = {self.thrust_coefficient:.4g} N s^2, d = {self.drag_coefficient:.4g} N m s^2, "
            f"J_r = {self.rotor_inertia:.3g} kg m^2",
            f"  rotor speed limits: {rad_s_to_rpm(self.omega_min):.0f}..{self.max_rpm:.0f} rpm",
        ]
        m = self.motor
        if m is None:
            lines.append("  motor dynamics: not given")
        else:
            lines.append(f"  motor time constants: {1e3 * m.time_constant_up:.4g} ms up, "
                         f"{1e3 * m.time_constant_down:.4g} ms down"
                         + ("" if m.slew_limit is None else f", slew limit {m.slew_limit:.4g} rad/s^2"))
        aero = self.nominal_rotor_aerodynamics()
        lines.append(f"  rotor drag k_d = {aero.rotor_drag:.4g} kg/rad, inflow k_z = {aero.inflow:.4g} kg/rad"
                     + ("" if self.rotor_aerodynamics is not None else
                        f" (scaled from b and rotor radius {1e3 * self.propeller_radius:.4g} mm)"))
        c_d = aero.drag_coefficients
        lines.append(f"  translational lift k_h = {aero.translational_lift or 0.0:.4g} kg/m, frame drag c_D = "
                     f"{c_d[0]:.3g}/{c_d[1]:.3g}/{c_d[2]:.3g} N/(m/s)^2, ground effect "
                     f"{'on' if aero.ground_effect else 'off'} (the realistic plant's)")
        if self.layout is not None:
            lay = self.layout
            lines.append(f"  layout: l = {lay.arm_length} m, tilt {lay.tilt_deg} deg, scheme {lay.scheme}"
                         + (f" ({lay.configuration})" if lay.scheme == "radial" else ""))
        if self.failed_rotors:
            lines.append(f"  failed rotors (motor numbers): {[i + 1 for i in self.failed_rotors]}")
        for i, r in enumerate(self.rotors):
            lines.append(f"  motor {i + 1}: p = {np.round(r.position, 4).tolist()} m, "
                         f"axis = {np.round(r.axis, 4).tolist()}, {'CW' if r.spin == CW else 'CCW'}")
        return "\n".join(lines)


def airframe_from_layout(layout: Layout, **params: Any) -> Airframe:
    """An Airframe whose rotors follow a paper-style ``Layout``; ``params`` are the other Airframe fields."""
    pos, ax = layout.positions(), layout.axes()
    rotors = tuple(Rotor(tuple(pos[:, i]), tuple(ax[:, i]), int(s)) for i, s in enumerate(layout.spins))
    return Airframe(rotors=rotors, layout=layout, **params)
