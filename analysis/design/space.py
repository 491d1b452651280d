"""The design space: rotors on a ring, their spins, cants and dihedrals, on a fixed vehicle.

A :class:`Design` is one rotor layout on a ring of radius ``arm_length``: for every rotor its arm angle chi
[deg] (the paper's eq. 8: CCW from the right arm -Y_B), its spin PR (+1 CW seen from above, "P"; -1 CCW,
"N"), a signed *cant* beta [deg] (the tangential tilt: towards t = z x r, positive CCW seen from above) and
a signed *dihedral* alpha [deg] (the radial tilt in the arm's vertical plane, positive outward), combined as
in :func:`mrctrl.geometry.rotor_axis_from_angles`. The paper's radial-inward tilt gamma is alpha = -gamma;
the tangential scheme with sign s is beta = s gamma. Rotors are numbered in the order given (for the rings
built here: ring order, CCW from the first arm), not in PX4 motor order.

A :class:`Vehicle` holds what the search does not change: mass, inertia, b, d, J_r, rotor speed limits,
body drag and the arm length. :meth:`Vehicle.from_airframe` takes them from an airframe (the default:
:func:`mrctrl.airframes.default`); ``thrust_to_weight`` rescales omega_max so that the *flat* design with
n rotors has that thrust-to-weight ratio (``omega_max = sqrt(T/W * m g / (n b))``, everything else kept),
``omega_max`` sets it directly (a very large value removes the upper rotor limit).

A :class:`DesignSpace` is the discrete set the exhaustive search enumerates: the arm angles, a list of spin
orders, a list of cant-sign patterns, a list of cant magnitudes (the same on every rotor of a design) and a
list of dihedrals (the same on every rotor), filtered by a maximum tilt. Per-rotor angles beyond that come
from the continuous refinement (:mod:`analysis.design.refine`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mrctrl import airframes
from mrctrl.airframe import Airframe, Rotor, airframe_from_layout
from mrctrl.conventions import GRAVITY, rad_s_to_rpm
from mrctrl.errors import AirframeError, InputError
from mrctrl.geometry import Layout, rotor_axis_from_angles, rotor_position
from mrctrl.propulsion import MotorDynamics, RotorAerodynamics

KEY_DECIMALS: int = 9
"""Angles [deg] are compared after rounding to this many decimals (design keys, symmetry matching)."""

SPIN_LETTERS: dict[int, str] = {1: "P", -1: "N"}
"""Spin letters of the labels: P = PR +1 (CW seen from above), N = PR -1 (CCW)."""


def _tuple_of(name: str, values: Any, kind: type, n: int | None = None) -> tuple:
    if isinstance(values, (str, bytes)):
        raise InputError(f"{name} must be a list of numbers, got the string {values!r}")
    try:
        out = tuple(kind(v) for v in values)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a list of {kind.__name__}s, got {values!r}") from exc
    if n is not None and len(out) != n:
        raise InputError(f"{name} must have {n} entries (one per rotor), got {len(out)}: {values!r}")
    return out


def ring_arm_angles(n_rotors: int) -> tuple[float, ...]:
    """Arm angles chi [deg] of n equally spaced arms with none on the nose (the "X" ring of the PX4 presets:
    the Hexa X has arms at 0, 60, ..., 300 deg, the Quad X at 45, 135, ...), in ring order from the smallest."""
    try:
        n = int(n_rotors)
    except (TypeError, ValueError) as exc:
        raise InputError(f"n_rotors must be an integer >= 4, got {n_rotors!r}") from exc
    if isinstance(n_rotors, bool) or n != n_rotors or not 4 <= n <= 12:
        raise InputError(f"n_rotors must be an integer in 4..12, got {n_rotors!r}")
    start = (90.0 - 180.0 / n) % (360.0 / n)
    return tuple(round(start + 360.0 * k / n, KEY_DECIMALS) for k in range(n))


def check_arm_angles(chi_deg: Iterable[float]) -> tuple[float, ...]:
    """Arm angles [deg] as a tuple: 4..12 finite, distinct values (mod 360), each reduced to [0, 360)."""
    values = _tuple_of("chi_deg", chi_deg, float)
    if not 4 <= len(values) <= 12:
        raise InputError(f"chi_deg must hold 4 to 12 arm angles [deg], got {len(values)}: {values!r}")
    if not all(math.isfinite(v) for v in values):
        raise InputError(f"chi_deg must be finite, got {values!r}")
    reduced = tuple(round(v % 360.0, KEY_DECIMALS) % 360.0 for v in values)
    if len(set(reduced)) != len(reduced):
        raise InputError(f"chi_deg must be distinct arm angles (mod 360), got {values!r}")
    return reduced


@dataclass(frozen=True)
class Vehicle:
    """The vehicle parameters a design search holds fixed (see the module docstring).

    Attributes
        mass [kg], inertia (3x3) [kg m^2], thrust_coefficient b [N s^2], drag_coefficient d [N m s^2],
        rotor_inertia J_r [kg m^2], omega_min, omega_max [rad/s], body_drag [N s/m], arm_length [m],
        name: where they came from; motor, rotor_aerodynamics, rotor_radius [m]: the airframe's own (None when
        it gives none), carried into every design so that the realistic plant flies the design files.
    """

    mass: float
    inertia: tuple[tuple[float, float, float], ...]
    thrust_coefficient: float
    drag_coefficient: float
    rotor_inertia: float
    omega_min: float
    omega_max: float
    body_drag: tuple[float, float, float]
    arm_length: float
    name: str = "vehicle"
    motor: MotorDynamics | None = None
    rotor_aerodynamics: RotorAerodynamics | None = None
    rotor_radius: float | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.arm_length, (int, float)) and math.isfinite(self.arm_length)
                and self.arm_length > 0):
            raise AirframeError(f"Vehicle.arm_length must be > 0 m, got {self.arm_length!r}")
        # every other field is validated by the Airframe it builds (errors name the field and the value)
        probe = Airframe(rotors=tuple(Rotor((np.cos(a), np.sin(a), 0.0), (0.0, 0.0, 1.0), 1)
                                      for a in np.linspace(0, 2 * np.pi, 4, endpoint=False)), **self.params())
        object.__setattr__(self, "inertia", probe.inertia)
        object.__setattr__(self, "body_drag", probe.body_drag)
        for name in ("mass", "thrust_coefficient", "drag_coefficient", "rotor_inertia", "omega_min", "omega_max"):
            object.__setattr__(self, name, float(getattr(probe, name)))
        object.__setattr__(self, "arm_length", float(self.arm_length))

    @classmethod
    def from_airframe(cls, airframe: Airframe | None = None, *, n_rotors: int | None = None,
                      thrust_to_weight: float | None = None, omega_max: float | None = None) -> Vehicle:
        """The parameters of ``airframe`` (default :func:`mrctrl.airframes.default`): its arm length is its
        layout's (else the mean rotor distance). ``thrust_to_weight`` rescales omega_max so that the flat design
        with ``n_rotors`` rotors (default: the airframe's count) has that ratio; ``omega_max`` [rad/s] sets it.
        Give at most one of the two."""
        af = airframes.default() if airframe is None else airframe
        if not isinstance(af, Airframe):
            raise InputError(f"airframe must be an mrctrl Airframe, got {type(af).__name__}")
        if thrust_to_weight is not None and omega_max is not None:
            raise InputError("give thrust_to_weight or omega_max, not both")
        n = af.n_rotors if n_rotors is None else int(n_rotors)
        arm = af.layout.arm_length if af.layout is not None else float(np.mean(np.linalg.norm(af.positions, axis=0)))
        w_max = af.omega_max
        if thrust_to_weight is not None:
            try:
                ttw = float(thrust_to_weight)
            except (TypeError, ValueError) as exc:
                raise InputError(f"thrust_to_weight must be a number > 1, got {thrust_to_weight!r}") from exc
            if not (math.isfinite(ttw) and ttw > 1.0):
                raise InputError(f"thrust_to_weight must be finite and > 1 (the flat design must hover), "
                                 f"got {thrust_to_weight!r}")
            w_max = math.sqrt(ttw * af.weight / (n * af.thrust_coefficient))
        elif omega_max is not None:
            try:
                w_max = float(omega_max)
            except (TypeError, ValueError) as exc:
                raise InputError(f"omega_max must be a number [rad/s], got {omega_max!r}") from exc
        name = af.name if thrust_to_weight is None and omega_max is None else \
            f"{af.name} (omega_max {float(rad_s_to_rpm(w_max)):.0f} rpm)"
        return cls(mass=af.mass, inertia=af.inertia, thrust_coefficient=af.thrust_coefficient,
                   drag_coefficient=af.drag_coefficient, rotor_inertia=af.rotor_inertia, omega_min=af.omega_min,
                   omega_max=w_max, body_drag=af.body_drag, arm_length=arm, name=name, motor=af.motor,
                   rotor_aerodynamics=af.rotor_aerodynamics, rotor_radius=af.rotor_radius)

    def params(self) -> dict[str, Any]:
        """The Airframe keyword arguments (everything but the rotors, the name and the layout)."""
        return dict(mass=self.mass, inertia=self.inertia, thrust_coefficient=self.thrust_coefficient,
                    drag_coefficient=self.drag_coefficient, rotor_inertia=self.rotor_inertia,
                    omega_min=self.omega_min, omega_max=self.omega_max, body_drag=self.body_drag,
                    motor=self.motor, rotor_aerodynamics=self.rotor_aerodynamics, rotor_radius=self.rotor_radius)

    @property
    def weight(self) -> float:
        """m g [N]."""
        return self.mass * GRAVITY

    def flat_thrust_to_weight(self, n_rotors: int) -> float:
        """Thrust-to-weight ratio of the flat design with ``n_rotors`` rotors, ``n b omega_max^2 / (m g)``."""
        return n_rotors * self.thrust_coefficient * self.omega_max**2 / self.weight

    def scaled(self, *, thrust_to_weight: float | None = None, omega_max: float | None = None,
               n_rotors: int = 6) -> Vehicle:
        """The same vehicle with omega_max rescaled (see :meth:`from_airframe`)."""
        probe = airframe_from_layout(Layout(ring_arm_angles(n_rotors), self.arm_length,
                                            tuple((-1) ** k for k in range(n_rotors))), name=self.name,
                                     **self.params())
        return Vehicle.from_airframe(probe, thrust_to_weight=thrust_to_weight, omega_max=omega_max)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (SI units)."""
        return {"name": self.name, "mass": self.mass, "inertia": [list(r) for r in self.inertia],
                "thrust_coefficient": self.thrust_coefficient, "drag_coefficient": self.drag_coefficient,
                "rotor_inertia": self.rotor_inertia, "omega_min": self.omega_min, "omega_max": self.omega_max,
                "max_rpm": float(rad_s_to_rpm(self.omega_max)), "body_drag": list(self.body_drag),
                "arm_length": self.arm_length, "weight": self.weight}


def _angle_text(a: float) -> str:
    """A signed angle [deg] for labels, to 0.01 deg (``+0`` below that)."""
    return "+0" if abs(a) < 5e-3 else f"{a:+.3g}"


def design_key(spins: Sequence[int], cant_deg: Sequence[float], dihedral_deg: Sequence[float]) -> tuple:
    """The sort key of :attr:`Design.key` from the per-rotor values."""
    return (tuple(-s for s in spins), tuple(-c for c in cant_deg), tuple(-a for a in dihedral_deg))


@dataclass(frozen=True)
class Design:
    """One rotor layout on a ring (see the module docstring); angles in degrees.

    Attributes
        chi_deg: arm angles [deg]; spins: PR per rotor (+1 CW, -1 CCW); cant_deg: signed cant beta per rotor
        [deg]; dihedral_deg: signed dihedral alpha per rotor [deg] (positive outward).
    """

    chi_deg: tuple[float, ...]
    spins: tuple[int, ...]
    cant_deg: tuple[float, ...]
    dihedral_deg: tuple[float, ...]

    def __post_init__(self) -> None:
        chi = check_arm_angles(self.chi_deg)
        n = len(chi)
        spins = _tuple_of("Design.spins", self.spins, int, n)
        if any(s not in (1, -1) for s in spins):
            raise InputError(f"Design.spins must be +1 (CW) or -1 (CCW), got {self.spins!r}")
        set_ = object.__setattr__
        set_(self, "chi_deg", chi)
        set_(self, "spins", spins)
        for name in ("cant_deg", "dihedral_deg"):
            vals = _tuple_of(f"Design.{name}", getattr(self, name), float, n)
            if not all(math.isfinite(v) and abs(v) < 90.0 for v in vals):
                raise InputError(f"Design.{name} must be finite angles in (-90, 90) deg, got {vals!r}")
            set_(self, name, tuple(round(v, KEY_DECIMALS) + 0.0 for v in vals))

    # ------------------------------------------------------------------ construction
    @classmethod
    def uniform(cls, chi_deg: Sequence[float], spins: Sequence[int], cant_signs: Sequence[int] | None = None,
                cant_deg: float = 0.0, dihedral_deg: float = 0.0) -> Design:
        """A design with one cant magnitude [deg] (signs per rotor, default the spins) and one dihedral [deg]."""
        n = len(tuple(chi_deg))
        signs = tuple(spins) if cant_signs is None else _tuple_of("cant_signs", cant_signs, int, n)
        if any(s not in (1, -1) for s in signs):
            raise InputError(f"cant_signs must be +1 or -1 per rotor, got {cant_signs!r}")
        return cls(tuple(chi_deg), tuple(spins), tuple(s * float(cant_deg) for s in signs),
                   tuple(float(dihedral_deg) for _ in range(n)))

    @classmethod
    def trusted(cls, chi_deg: tuple[float, ...], spins: tuple[int, ...], cant_deg: tuple[float, ...],
                dihedral_deg: tuple[float, ...]) -> Design:
        """A design from values already validated and rounded (the symmetry images of a design): no checks."""
        d = object.__new__(cls)
        for name, value in (("chi_deg", chi_deg), ("spins", spins), ("cant_deg", cant_deg),
                            ("dihedral_deg", dihedral_deg)):
            object.__setattr__(d, name, value)
        return d

    @classmethod
    def from_airframe(cls, airframe: Airframe) -> Design:
        """The angles of an airframe's rotors (positions in the body XY plane, on a ring about the centre):
        chi from the position, alpha and beta from the axis (the inverse of
        :func:`~mrctrl.geometry.rotor_axis_from_angles`)."""
        chi, cant, dih = [], [], []
        for r in airframe.rotors:
            x, y, _ = r.position
            c = math.atan2(x, -y)
            radial = np.array([math.sin(c), -math.cos(c), 0.0])
            tangent = np.array([math.cos(c), math.sin(c), 0.0])
            axis = np.asarray(r.axis)
            beta = math.asin(max(-1.0, min(1.0, float(axis @ tangent))))
            alpha = math.atan2(float(axis @ radial), float(axis[2]))
            chi.append(math.degrees(c) % 360.0)
            cant.append(math.degrees(beta))
            dih.append(math.degrees(alpha))
        return cls(tuple(chi), tuple(int(s) for s in airframe.spins), tuple(cant), tuple(dih))

    # ------------------------------------------------------------------ properties
    @property
    def n(self) -> int:
        """Number of rotors."""
        return len(self.chi_deg)

    @property
    def tilt_deg(self) -> tuple[float, ...]:
        """Angle of each rotor axis from +Z_B [deg]: arccos(cos alpha cos beta)."""
        return tuple(math.degrees(math.acos(max(-1.0, min(1.0, math.cos(math.radians(a)) * math.cos(math.radians(b))))))
                     for a, b in zip(self.dihedral_deg, self.cant_deg, strict=True))

    @property
    def max_tilt_deg(self) -> float:
        """The largest rotor tilt from +Z_B [deg]."""
        return max(self.tilt_deg)

    @property
    def spin_string(self) -> str:
        """Spins as letters in rotor order, e.g. ``"PNPNPN"`` (P = CW)."""
        return "".join(SPIN_LETTERS[s] for s in self.spins)

    @property
    def cant_sign_string(self) -> str:
        """Cant signs as ``+``, ``-`` or ``0`` in rotor order."""
        return "".join("+" if c > 0 else "-" if c < 0 else "0" for c in self.cant_deg)

    @property
    def uniform_cant_deg(self) -> float | None:
        """The cant magnitude [deg] when every rotor has the same one, else None."""
        mags = {abs(c) for c in self.cant_deg}
        return mags.pop() if len(mags) == 1 else None

    @property
    def uniform_dihedral_deg(self) -> float | None:
        """The dihedral [deg] when every rotor has the same one, else None."""
        vals = set(self.dihedral_deg)
        return vals.pop() if len(vals) == 1 else None

    @property
    def key(self) -> tuple:
        """A sortable identity (arm angles equal): P before N, positive cants and dihedrals first."""
        return design_key(self.spins, self.cant_deg, self.dihedral_deg)

    @property
    def label(self) -> str:
        """A short human label, e.g. ``"PPNNPN cant +-+--+ 10° dihedral 0°"``; per-rotor angles listed when
        they differ."""
        cant = self.uniform_cant_deg
        dih = self.uniform_dihedral_deg
        parts = [self.spin_string]
        if cant is not None:
            parts.append("flat-cant" if cant == 0 else f"cant {self.cant_sign_string} {cant:.4g}°")
        else:
            parts.append("cant [" + ", ".join(_angle_text(c) for c in self.cant_deg) + "]°")
        if dih is not None:
            if dih != 0:
                parts.append(f"dihedral {dih:+.4g}°")
        else:
            parts.append("dihedral [" + ", ".join(_angle_text(a) for a in self.dihedral_deg) + "]°")
        if parts[1] == "flat-cant":
            parts[1] = "flat" if dih == 0 else "no cant"
        return " ".join(parts)

    # ------------------------------------------------------------------ airframes
    def layout(self, arm_length: float) -> Layout | None:
        """The paper-style :class:`~mrctrl.geometry.Layout` of this design when one exists (one tilt angle and
        one scheme: flat, radial with one dihedral, or tangential with one cant magnitude and per-rotor signs),
        else None (per-rotor angles, or cant and dihedral on the same rotors)."""
        cant, dih = self.uniform_cant_deg, self.uniform_dihedral_deg
        if cant is not None and dih is not None and (cant == 0 or dih == 0):
            if cant == 0 and dih == 0:
                return Layout(self.chi_deg, arm_length, self.spins, 0.0, "radial")
            if cant == 0:
                return Layout(self.chi_deg, arm_length, self.spins, abs(dih), "radial",
                              "outward" if dih > 0 else "inward")
            return Layout(self.chi_deg, arm_length, self.spins, cant, "tangential",
                          tilt_signs=tuple(1.0 if c > 0 else -1.0 for c in self.cant_deg))
        return None

    def airframe(self, vehicle: Vehicle, name: str | None = None) -> Airframe:
        """The airframe of this design on ``vehicle``: built from its :meth:`layout` when it has one (a
        ``[layout]`` airframe file), else from explicit rotors (``[[rotors]]``)."""
        nm = name or "design-" + self.label.replace(" ", "_").replace("°", "deg")
        lay = self.layout(vehicle.arm_length)
        if lay is not None:
            return airframe_from_layout(lay, name=nm, **vehicle.params())
        return Airframe(rotors=self.rotors(vehicle.arm_length), name=nm, **vehicle.params())

    def rotors(self, arm_length: float) -> tuple[Rotor, ...]:
        """The rotors (positions on the ring, axes of :func:`~mrctrl.geometry.rotor_axis_from_angles`)."""
        out = []
        for c, s, b, a in zip(self.chi_deg, self.spins, self.cant_deg, self.dihedral_deg, strict=True):
            chi = math.radians(c)
            out.append(Rotor(tuple(rotor_position(chi, arm_length)),
                             tuple(rotor_axis_from_angles(chi, math.radians(a), math.radians(b))), s))
        return tuple(out)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"label": self.label, "chi_deg": list(self.chi_deg), "spins": list(self.spins),
                "spin_order": self.spin_string, "cant_signs": self.cant_sign_string,
                "cant_deg": list(self.cant_deg), "dihedral_deg": list(self.dihedral_deg),
                "tilt_deg": list(self.tilt_deg), "max_tilt_deg": self.max_tilt_deg}


def parse_sign_pattern(text: str, n: int, name: str, letters: tuple[str, str]) -> tuple[int, ...]:
    """``"PNPNPN"`` / ``"+-+-+-"`` -> (1, -1, ...); ``letters`` are the (+1, -1) characters."""
    s = str(text).strip().upper() if letters[0].isalpha() else str(text).strip()
    if len(s) != n or any(ch not in letters for ch in s):
        raise InputError(f"{name} pattern must be {n} characters from {letters[0]!r}/{letters[1]!r}, got {text!r}")
    return tuple(1 if ch == letters[0] else -1 for ch in s)


def spin_orders(n: int, spec: str | Iterable[Any] = "balanced") -> tuple[tuple[int, ...], ...]:
    """Spin patterns of an n-rotor design: ``"balanced"`` (as many CW as CCW, one more of either when n is
    odd), ``"all"`` (every pattern with both directions), or a list of patterns (``"PNPNPN"`` strings or
    sequences of +-1)."""
    if isinstance(spec, str) and spec in ("balanced", "all"):
        out = [p for p in itertools.product((1, -1), repeat=n)
               if (abs(sum(p)) <= n % 2 if spec == "balanced" else abs(sum(p)) < n)]
        return tuple(out)
    if isinstance(spec, str):
        spec = [p for p in spec.split(",") if p.strip()]
    out = []
    for p in spec:
        pat = parse_sign_pattern(p, n, "spin", ("P", "N")) if isinstance(p, str) else \
            _tuple_of("spin pattern", p, int, n)
        if any(v not in (1, -1) for v in pat):
            raise InputError(f"spin pattern must hold +1/-1 values, got {p!r}")
        out.append(pat)
    if not out:
        raise InputError(f"spins must name at least one pattern, got {spec!r}")
    return tuple(dict.fromkeys(out))


def cant_sign_patterns(n: int, spec: str | Iterable[Any] = "all") -> tuple[tuple[int, ...], ...] | str:
    """Cant-sign patterns: ``"all"`` (2^n), ``"spins"`` (each rotor's sign = its spin, the core's tangential
    default; returned as the string ``"spins"``), ``"alternating"`` (+-+-...), or a list of ``"+-+-+-"`` strings
    or sequences of +-1."""
    if isinstance(spec, str) and spec == "all":
        return tuple(itertools.product((1, -1), repeat=n))
    if isinstance(spec, str) and spec == "spins":
        return "spins"
    if isinstance(spec, str) and spec == "alternating":
        return (tuple((-1) ** k for k in range(n)),)
    if isinstance(spec, str):
        spec = [p for p in spec.split(",") if p.strip()]
    out = []
    for p in spec:
        pat = parse_sign_pattern(p, n, "cant-sign", ("+", "-")) if isinstance(p, str) else \
            _tuple_of("cant-sign pattern", p, int, n)
        if any(v not in (1, -1) for v in pat):
            raise InputError(f"cant-sign pattern must hold +1/-1 values, got {p!r}")
        out.append(pat)
    if not out:
        raise InputError(f"cant signs must name at least one pattern, got {spec!r}")
    return tuple(dict.fromkeys(out))


def _angles(name: str, values: Iterable[float], signed: bool) -> tuple[float, ...]:
    vals = _tuple_of(name, values, float)
    if not vals:
        raise InputError(f"{name} must hold at least one angle [deg], got an empty list")
    for v in vals:
        if not math.isfinite(v) or abs(v) >= 90 or (not signed and v < 0):
            raise InputError(f"each {name} must be finite and in {'(-90, 90)' if signed else '[0, 90)'} deg, "
                             f"got {v!r} in {vals!r}")
    return tuple(dict.fromkeys(vals))


@dataclass(frozen=True)
class DesignSpace:
    """The discrete design space of the exhaustive search (see the module docstring).

    Attributes
        chi_deg: arm angles [deg]; spin_orders: spin patterns; cant_signs: cant-sign patterns, or ``"spins"``
        (each rotor's sign its spin); cant_deg: cant magnitudes [deg] (>= 0, one per design); dihedral_deg:
        dihedrals [deg] (signed, one per design); max_tilt_deg: designs whose largest rotor tilt exceeds it
        are left out (None: no limit); combine: ``"product"`` (every cant with every dihedral, both on each
        rotor) or ``"separate"`` (each cant with no dihedral and each dihedral with no cant: the tangential and
        the radial family, far fewer designs).
    """

    chi_deg: tuple[float, ...]
    spin_orders: tuple[tuple[int, ...], ...]
    cant_signs: tuple[tuple[int, ...], ...] | str
    cant_deg: tuple[float, ...] = (20.0,)
    dihedral_deg: tuple[float, ...] = (0.0,)
    max_tilt_deg: float | None = None
    combine: str = "product"

    def __post_init__(self) -> None:
        if self.combine not in ("product", "separate"):
            raise InputError(f"combine must be 'product' or 'separate', got {self.combine!r}")
        chi = check_arm_angles(self.chi_deg)
        n = len(chi)
        set_ = object.__setattr__
        set_(self, "chi_deg", chi)
        set_(self, "spin_orders", spin_orders(n, self.spin_orders))
        signs = self.cant_signs if isinstance(self.cant_signs, str) and self.cant_signs == "spins" \
            else cant_sign_patterns(n, self.cant_signs)
        set_(self, "cant_signs", signs)
        set_(self, "cant_deg", _angles("cant_deg", self.cant_deg, signed=False))
        set_(self, "dihedral_deg", _angles("dihedral_deg", self.dihedral_deg, signed=True))
        if self.max_tilt_deg is not None:
            t = float(self.max_tilt_deg)
            if not (math.isfinite(t) and 0 <= t < 90):
                raise InputError(f"max_tilt_deg must be in [0, 90) deg, got {self.max_tilt_deg!r}")
            set_(self, "max_tilt_deg", t)

    @classmethod
    def ring(cls, n_rotors: int = 6, *, spins: str | Iterable[Any] = "balanced",
             cant_signs: str | Iterable[Any] = "all", cant_deg: Iterable[float] = (20.0,),
             dihedral_deg: Iterable[float] = (0.0,), max_tilt_deg: float | None = None,
             chi_deg: Iterable[float] | None = None, combine: str = "product") -> DesignSpace:
        """The space of an n-rotor ring (:func:`ring_arm_angles`, or the given arm angles)."""
        chi = ring_arm_angles(n_rotors) if chi_deg is None else check_arm_angles(chi_deg)
        n = len(chi)
        return cls(chi, spin_orders(n, spins), cant_sign_patterns(n, cant_signs), tuple(cant_deg),
                   tuple(dihedral_deg), max_tilt_deg, combine)

    def angle_pairs(self) -> tuple[tuple[float, float], ...]:
        """The (cant magnitude, dihedral) pairs [deg] of the space (see ``combine``)."""
        if self.combine == "product":
            return tuple((c, a) for c in self.cant_deg for a in self.dihedral_deg)
        pairs = [(c, 0.0) for c in self.cant_deg] + [(0.0, a) for a in self.dihedral_deg]
        return tuple(dict.fromkeys(pairs))

    @property
    def n_rotors(self) -> int:
        """Rotors per design."""
        return len(self.chi_deg)

    def designs(self) -> Iterator[Design]:
        """Every distinct labelled design of the space (a cant magnitude of 0 collapses the sign patterns),
        within the maximum tilt."""
        seen: set[tuple] = set()
        pairs = self.angle_pairs()
        for spins in self.spin_orders:
            patterns = (spins,) if self.cant_signs == "spins" else self.cant_signs
            for cant, dih in pairs:
                for signs in (patterns if cant > 0 else (spins,)):
                    d = Design.uniform(self.chi_deg, spins, signs, cant, dih)
                    if self.max_tilt_deg is not None and d.max_tilt_deg > self.max_tilt_deg + 1e-9:
                        continue
                    if d.key not in seen:
                        seen.add(d.key)
                        yield d

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready description."""
        return {"chi_deg": list(self.chi_deg), "n_rotors": self.n_rotors,
                "spin_orders": ["".join(SPIN_LETTERS[s] for s in p) for p in self.spin_orders],
                "cant_signs": self.cant_signs if isinstance(self.cant_signs, str)
                else ["".join("+" if s > 0 else "-" for s in p) for p in self.cant_signs],
                "cant_deg": list(self.cant_deg), "dihedral_deg": list(self.dihedral_deg),
                "max_tilt_deg": self.max_tilt_deg, "combine": self.combine}
