"""Wind fields for the plant: no wind, steady wind, the discrete "1-cosine" gust and Dryden turbulence.

Every field is a frozen, validated dataclass satisfying :class:`mrctrl.protocols.WindField`:
``velocity(t)`` takes a time grid t (N,) [s] and returns the air velocity in E (N, 3) [m/s], Z up.
Fields compose with ``+`` (the velocities add): ``OneMinusCosineGust(3, 2, 1) + DrydenTurbulence('light')``.
``parse_wind_spec`` reads the command-line grammar (``none``, ``steady:VX,VY,VZ``,
``1cos:AMPLITUDE,DURATION,START[,DX,DY,DZ]``, ``dryden:SEVERITY[,ALTITUDE[,AIRSPEED]]``, joined by ``+``)
and ``field.to_spec()`` writes it back.

Dryden turbulence (MIL-F-8785C, MIL-HDBK-1797, low-altitude model, h < 1000 ft)
    Intensities: W20 = 15 / 30 / 45 kt (light / moderate / severe) is the wind speed at 20 ft;
    sigma_w = 0.1 W20, sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4.
    Scale lengths: L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2.
    Both formulas take h in feet (the ratio is dimensionless, the length comes out in feet); the code
    converts the altitude from metres (1 ft = 0.3048 m, 1 kt = 1852/3600 m/s) and returns SI values.
    Spectra (one-sided, temporal frequency omega [rad/s], T = L / V)::

        Phi_u(omega) = 2 sigma_u^2 T / pi / (1 + (T omega)^2)
        Phi_{v,w}(omega) = sigma^2 T / pi (1 + 3 (T omega)^2) / (1 + (T omega)^2)^2

    each integrating to sigma^2 over omega in [0, inf).

    Frozen turbulence (Taylor's hypothesis): the spatial field is carried past the vehicle at the speed
    V, so a spatial frequency Omega [rad/m] is seen at omega = V Omega. For an aircraft V is its airspeed;
    for a hovering multirotor the eddies are carried by the mean wind, and V -> 0 breaks the model (the
    correlation time L / V grows without bound). Rule used here: ``airspeed`` if given, else
    max(|mean_wind|, NOMINAL_AIRSPEED = 5 m/s).

    Axes (a simplification of the standard's body/mean-wind axes): u along the horizontal mean-wind
    direction when the mean wind has a horizontal part, otherwise along X_E; v horizontal, perpendicular to
    u (Z_E x u); w along Z_E. The axes do not follow the vehicle's attitude.

    Realisation on the given grid, exact for any step: u is a first-order Gauss-Markov process sampled
    exactly, u_{k+1} = a u_k + sigma sqrt(1 - a^2) e_k with a = exp(-dt / T); v and w are the
    second-order Dryden shaping filter (1 + sqrt(3) T s) / (1 + T s)^2 in state-space form, discretised with
    the exact transition matrix and the exact covariance of the integrated white noise (closed form
    through the regularised incomplete gamma function). Each process starts from a draw of its
    stationary distribution, so every sample, at every step size, has the specified standard deviation:
    there is no 1/sqrt(dt) noise scaling to get wrong, the step size enters only through the exact
    transition and noise covariance.

    Randomness: ``numpy.random.default_rng(seed)`` draws a (N, 5) array of standard normals, one row
    per grid point in time order (u, v, v, w, w columns). The same seed and grid give the same series;
    another grid with the same seed is realised deterministically from the same stream; a grid that
    extends another (same first points) reproduces its first values. Realise the whole run's grid in
    one call: a single-point grid is one draw of the stationary distribution.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.signal import lfilter
from scipy.special import gammainc

from .errors import InputError
from .protocols import WindField
from .validation import finite as _finite
from .validation import positive as _positive
from .validation import vector3 as _vector3

FOOT: float = 0.3048
"""One foot [m]."""
KNOT: float = 1852.0 / 3600.0
"""One knot [m/s]."""
W20_KNOTS: dict[str, float] = {"light": 15.0, "moderate": 30.0, "severe": 45.0}
"""Wind speed at 20 ft [kt] per turbulence severity (MIL-F-8785C low-altitude model)."""
LOW_ALTITUDE_LIMIT: float = 1000.0 * FOOT
"""Upper altitude of the low-altitude Dryden model [m] (1000 ft)."""
NOMINAL_AIRSPEED: float = 5.0
"""Minimum convection speed V [m/s] of the frozen turbulence field when no airspeed is given."""
DEFAULT_ALTITUDE: float = 10.0
"""Default altitude of the Dryden model [m]."""

SPEC_FORMS: tuple[str, ...] = (
    "none",
    "steady:VX,VY,VZ",
    "1cos:AMPLITUDE,DURATION,START[,DX,DY,DZ]",
    "dryden:light|moderate|severe[,ALTITUDE[,AIRSPEED]]",
)
"""Accepted forms of one wind-spec token (m/s, s, s, direction in E; altitude m, airspeed m/s)."""

_SQRT3 = math.sqrt(3.0)


# ----------------------------------------------------------------------------------------- helpers



def _time_grid(t: Any) -> np.ndarray:
    try:
        arr = np.asarray(t, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"t must be an array of times [s], got {t!r}") from exc
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise InputError(f"t must be a 1-D array of times [s], got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError("t must be finite, got non-finite times")
    return arr


def _num(x: float) -> str:
    """Shortest text that reads back as the same float."""
    return repr(float(x))


# ----------------------------------------------------------------------------------------- base class
class _WindBase:
    """Composition by ``+`` for every wind field."""

    def velocity(self, t: np.ndarray) -> np.ndarray:  # pragma: no cover - overridden
        raise NotImplementedError

    def describe(self) -> str:  # pragma: no cover - overridden
        raise NotImplementedError

    def to_spec(self) -> str:  # pragma: no cover - overridden
        raise NotImplementedError

    def __add__(self, other: Any) -> CompositeWind:
        if not isinstance(other, WindField):
            return NotImplemented
        return CompositeWind(self, other)

    def __radd__(self, other: Any) -> Any:
        if isinstance(other, (int, float)) and other == 0:  # lets sum(fields) work
            return self
        if not isinstance(other, WindField):
            return NotImplemented
        return CompositeWind(other, self)


@dataclass(frozen=True)
class NoWind(_WindBase):
    """Still air: zero air velocity everywhere."""

    def velocity(self, t: np.ndarray) -> np.ndarray:
        """Air velocity in E [m/s], (N, 3) zeros for t (N,) [s]."""
        return np.zeros((_time_grid(t).size, 3))

    def describe(self) -> str:
        """A one-line description of the field for reports."""
        return "no wind"

    def to_spec(self) -> str:
        """The ``--gust`` spec that :func:`parse_wind_spec` turns back into this field."""
        return "none"


@dataclass(frozen=True, init=False)
class SteadyWind(_WindBase):
    """Constant air velocity (vx, vy, vz) in E [m/s] (the direction the air moves to).

    Constructed as ``SteadyWind(velocity=(vx, vy, vz))``; stored as ``air_velocity`` because
    ``velocity`` is the WindField method.
    """

    air_velocity: tuple[float, float, float]

    def __init__(self, velocity: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        object.__setattr__(self, "air_velocity", _vector3("SteadyWind.velocity [m/s]", velocity))

    def velocity(self, t: np.ndarray) -> np.ndarray:
        """Air velocity in E [m/s], (N, 3), the same in every row, for t (N,) [s]."""
        return np.tile(np.asarray(self.air_velocity), (_time_grid(t).size, 1))

    def describe(self) -> str:
        """A one-line description of the field for reports."""
        vx, vy, vz = self.air_velocity
        return f"steady wind ({vx:g}, {vy:g}, {vz:g}) m/s in E"

    def to_spec(self) -> str:
        """The ``--gust`` spec that :func:`parse_wind_spec` turns back into this field."""
        return "steady:" + ",".join(_num(v) for v in self.air_velocity)


@dataclass(frozen=True)
class OneMinusCosineGust(_WindBase):
    """The discrete "1-cosine" gust.

    v(t) = amplitude / 2 (1 - cos(2 pi (t - start) / duration)) along the unit vector of ``direction``
    for start <= t <= start + duration, zero elsewhere; the peak, ``amplitude`` [m/s], is reached at
    t = start + duration / 2, and the time integral is amplitude * duration / 2 [m].

    Attributes
        amplitude: peak air speed [m/s], finite (negative reverses the direction).
        duration: gust length in time [s], > 0 (a gust of spatial length H crossed at speed V has H / V).
        start: onset time [s].
        direction: direction in E (any nonzero length; normalised when used, stored as given).
    """

    amplitude: float
    duration: float
    start: float = 0.0
    direction: tuple[float, float, float] = (1.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "amplitude", _finite("OneMinusCosineGust.amplitude [m/s]", self.amplitude))
        set_(self, "duration", _positive("OneMinusCosineGust.duration [s]", self.duration))
        set_(self, "start", _finite("OneMinusCosineGust.start [s]", self.start))
        direction = _vector3("OneMinusCosineGust.direction", self.direction)
        if math.hypot(*direction) < 1e-12:
            raise InputError(f"OneMinusCosineGust.direction must be a nonzero vector, got {self.direction!r}")
        set_(self, "direction", direction)

    @property
    def unit_direction(self) -> np.ndarray:
        """The gust direction in E, unit length, (3,)."""
        d = np.asarray(self.direction)
        return d / np.linalg.norm(d)

    def speed(self, t: np.ndarray) -> np.ndarray:
        """Signed gust speed along the direction [m/s], (N,), for t (N,) [s]."""
        t = _time_grid(t)
        phase = (t - self.start) / self.duration
        inside = (phase >= 0.0) & (phase <= 1.0)
        return np.where(inside, 0.5 * self.amplitude * (1.0 - np.cos(2.0 * np.pi * phase)), 0.0)

    def velocity(self, t: np.ndarray) -> np.ndarray:
        """Air velocity in E [m/s], (N, 3), for t (N,) [s]."""
        return self.speed(t)[:, None] * self.unit_direction[None, :]

    def describe(self) -> str:
        """A one-line description of the field for reports."""
        d = self.unit_direction
        return (f"1-cosine gust {self.amplitude:g} m/s over {self.duration:g} s from t = {self.start:g} s "
                f"along ({d[0]:.3g}, {d[1]:.3g}, {d[2]:.3g})")

    def to_spec(self) -> str:
        """The ``--gust`` spec that :func:`parse_wind_spec` turns back into this field."""
        parts = [self.amplitude, self.duration, self.start]
        if self.direction != (1.0, 0.0, 0.0):
            parts += list(self.direction)
        return "1cos:" + ",".join(_num(v) for v in parts)


# ----------------------------------------------------------------------------------------- Dryden
def dryden_low_altitude(severity: str, altitude: float) -> tuple[np.ndarray, np.ndarray]:
    """Intensities (sigma_u, sigma_v, sigma_w) [m/s] and scale lengths (L_u, L_v, L_w) [m] of the
    MIL-F-8785C low-altitude Dryden model for ``severity`` in {'light', 'moderate', 'severe'} at
    ``altitude`` [m] (0 < h <= 304.8 m = 1000 ft)."""
    if severity not in W20_KNOTS:
        raise InputError(f"Dryden severity must be one of {sorted(W20_KNOTS)}, got {severity!r}")
    h_ft = _low_altitude_ft(altitude)
    sigma_w = 0.1 * W20_KNOTS[severity] * KNOT
    return _sigma_ratios(h_ft) * sigma_w, _scale_lengths(h_ft)


def _low_altitude_ft(altitude: Any) -> float:
    h = _positive("DrydenTurbulence.altitude [m]", altitude)
    if h > LOW_ALTITUDE_LIMIT:
        raise InputError(
            f"DrydenTurbulence.altitude must be <= {LOW_ALTITUDE_LIMIT:g} m (1000 ft, the low-altitude "
            f"model), got {altitude!r}"
        )
    return h / FOOT


def _sigma_ratios(h_ft: float) -> np.ndarray:
    ratio = 1.0 / (0.177 + 0.000823 * h_ft) ** 0.4  # sigma_u / sigma_w = sigma_v / sigma_w
    return np.array([ratio, ratio, 1.0])


def _scale_lengths(h_ft: float) -> np.ndarray:
    l_uv_ft = h_ft / (0.177 + 0.000823 * h_ft) ** 1.2
    return np.array([l_uv_ft, l_uv_ft, h_ft]) * FOOT


# Second-order Dryden filter (1 + sqrt(3) T s) / (1 + T s)^2 in time normalised by T, as a cascade of
# two unit lags: x1' = -x1 + n, x2' = -x2 + x1, y = sqrt(3) x1 + (1 - sqrt(3)) x2, n unit white noise.
# Its stationary covariance (solution of A P + P A^T + B B^T = 0) has C P C^T = 1.
_P2 = np.array([[0.5, 0.25], [0.25, 0.25]])
_C2 = np.array([_SQRT3, 1.0 - _SQRT3])


def _second_order_step(h: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Exact discretisation over normalised steps h = dt / T: decay a = exp(-h), coupling c = a h
    (x2 += c x1), and the Cholesky factor [[g11, 0], [g21, g22]] of the noise covariance
    Q = int_0^h e^{-2s} [[1, s], [s, s^2]] ds = [[P(1,2h)/2, P(2,2h)/4], [P(2,2h)/4, P(3,2h)/4]],
    with P the regularised lower incomplete gamma function (accurate at small h)."""
    a = np.exp(-h)
    q11 = 0.5 * gammainc(1, 2 * h)
    q12 = 0.25 * gammainc(2, 2 * h)
    q22 = 0.25 * gammainc(3, 2 * h)
    g11 = np.sqrt(q11)
    g21 = np.divide(q12, g11, out=np.zeros_like(q12), where=g11 > 0)
    g22 = np.sqrt(np.maximum(q22 - g21**2, 0.0))
    return a, a * h, g11, g21, g22


def _first_order(h: np.ndarray, e: np.ndarray, uniform: bool) -> np.ndarray:
    """Unit-variance Gauss-Markov process exp(-|tau| / T) on steps h = dt / T, noise e (N,)."""
    n = e.size
    a = np.exp(-h)
    g = np.sqrt(-np.expm1(-2 * h))
    if uniform:
        drive = np.concatenate([e[:1], g[0] * e[1:]])
        return lfilter([1.0], [1.0, -a[0]], drive)
    x = np.empty(n)
    x[0] = e[0]
    for k in range(n - 1):
        x[k + 1] = a[k] * x[k] + g[k] * e[k + 1]
    return x


def _second_order(h: np.ndarray, e1: np.ndarray, e2: np.ndarray, uniform: bool) -> np.ndarray:
    """Unit-variance Dryden v/w process on steps h = dt / T, noises e1, e2 (N,)."""
    n = e1.size
    chol_p = np.linalg.cholesky(_P2)
    x1_0, x2_0 = chol_p @ np.array([e1[0], e2[0]])
    a, c, g11, g21, g22 = _second_order_step(h)
    if uniform:
        x1 = lfilter([1.0], [1.0, -a[0]], np.concatenate([[x1_0], g11[0] * e1[1:]]))
        drive2 = c[0] * x1[:-1] + g21[0] * e1[1:] + g22[0] * e2[1:]
        x2 = lfilter([1.0], [1.0, -a[0]], np.concatenate([[x2_0], drive2]))
    else:
        x1 = np.empty(n)
        x2 = np.empty(n)
        x1[0], x2[0] = x1_0, x2_0
        for k in range(n - 1):
            x1[k + 1] = a[k] * x1[k] + g11[k] * e1[k + 1]
            x2[k + 1] = a[k] * x2[k] + c[k] * x1[k] + g21[k] * e1[k + 1] + g22[k] * e2[k + 1]
    return _C2[0] * x1 + _C2[1] * x2


@dataclass(frozen=True)
class DrydenTurbulence(_WindBase):
    """Continuous Dryden turbulence (MIL-F-8785C / MIL-HDBK-1797 low-altitude model), realised exactly on
    the given time grid from seeded white noise; see the module docstring for the model, the frozen-field
    convention, the axes and the discretisation.

    Attributes
        severity: 'light', 'moderate' or 'severe' (W20 = 15, 30, 45 kt); the default when ``sigma`` is
            not given is 'light'.
        sigma: explicit intensities (sigma_u, sigma_v, sigma_w) [m/s], >= 0, instead of a severity.
        altitude: height above ground h [m], 0 < h <= 304.8 (sets scale lengths and sigma ratios).
        airspeed: convection speed V of the frozen field [m/s], > 0; None: max(|mean_wind|, 5 m/s).
        mean_wind: mean air velocity in E [m/s] added to the turbulence (also orients u, see above).
        seed: seed of the white noise (int >= 0).
    """

    severity: str | None = None
    sigma: tuple[float, float, float] | None = None
    altitude: float = DEFAULT_ALTITUDE
    airspeed: float | None = None
    mean_wind: tuple[float, float, float] = (0.0, 0.0, 0.0)
    seed: int = 0
    _axes: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if self.sigma is not None and self.severity is not None:
            raise InputError(
                f"DrydenTurbulence takes severity or sigma, not both (got severity={self.severity!r}, "
                f"sigma={self.sigma!r})"
            )
        if self.sigma is None:
            severity = "light" if self.severity is None else str(self.severity).strip().lower()
            if severity not in W20_KNOTS:
                raise InputError(
                    f"DrydenTurbulence.severity must be one of {list(W20_KNOTS)}, got {self.severity!r}"
                )
            set_(self, "severity", severity)
        else:
            sigma = _vector3("DrydenTurbulence.sigma [m/s]", self.sigma)
            if min(sigma) < 0:
                raise InputError(f"DrydenTurbulence.sigma must be >= 0, got {self.sigma!r}")
            set_(self, "sigma", sigma)
        set_(self, "altitude", _finite("DrydenTurbulence.altitude [m]", self.altitude))
        _low_altitude_ft(self.altitude)
        if self.airspeed is not None:
            set_(self, "airspeed", _positive("DrydenTurbulence.airspeed [m/s]", self.airspeed))
        set_(self, "mean_wind", _vector3("DrydenTurbulence.mean_wind [m/s]", self.mean_wind))
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise InputError(f"DrydenTurbulence.seed must be an integer >= 0, got {self.seed!r}")
        set_(self, "seed", int(self.seed))
        set_(self, "_axes", self._turbulence_axes())

    # ------------------------------------------------------------------ parameters
    @property
    def intensities(self) -> np.ndarray:
        """(sigma_u, sigma_v, sigma_w) [m/s]."""
        if self.sigma is not None:
            return np.asarray(self.sigma)
        return dryden_low_altitude(self.severity, self.altitude)[0]  # type: ignore[arg-type]

    @property
    def scale_lengths(self) -> np.ndarray:
        """(L_u, L_v, L_w) [m] at the altitude."""
        return _scale_lengths(self.altitude / FOOT)

    @property
    def convection_speed(self) -> float:
        """V [m/s]: ``airspeed``, or max(|mean_wind|, NOMINAL_AIRSPEED) when it is None."""
        if self.airspeed is not None:
            return self.airspeed
        return max(float(np.linalg.norm(self.mean_wind)), NOMINAL_AIRSPEED)

    @property
    def time_constants(self) -> np.ndarray:
        """(T_u, T_v, T_w) = L / V [s]."""
        return self.scale_lengths / self.convection_speed

    @property
    def axes(self) -> np.ndarray:
        """(3, 3): rows are the unit vectors of u, v, w in E."""
        return self._axes.copy()

    def _turbulence_axes(self) -> np.ndarray:
        horizontal = np.array([self.mean_wind[0], self.mean_wind[1], 0.0])
        norm = np.linalg.norm(horizontal)
        u_axis = horizontal / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])
        w_axis = np.array([0.0, 0.0, 1.0])
        return np.vstack([u_axis, np.cross(w_axis, u_axis), w_axis])

    def psd(self, frequency: np.ndarray) -> np.ndarray:
        """Theoretical one-sided PSDs of (u, v, w) [(m/s)^2/Hz] at frequencies [Hz], (N, 3);
        S(f) = 2 pi Phi(2 pi f), integrating to sigma^2 over f in [0, inf)."""
        f = np.asarray(frequency, dtype=float).reshape(-1)
        tu, tv, tw = self.time_constants
        su, sv, sw = self.intensities
        def second(s: float, t: float) -> np.ndarray:
            x = (2 * np.pi * f * t) ** 2
            return 2 * s**2 * t * (1 + 3 * x) / (1 + x) ** 2
        first = 4 * su**2 * tu / (1 + (2 * np.pi * f * tu) ** 2)
        return np.column_stack([first, second(sv, tv), second(sw, tw)])

    # ------------------------------------------------------------------ realisation
    def components(self, t: np.ndarray) -> np.ndarray:
        """Turbulence (u, v, w) along :attr:`axes` [m/s], (N, 3), without the mean wind, for t (N,) [s]
        in any order (realised in time order)."""
        t = _time_grid(t)
        n = t.size
        order = np.argsort(t, kind="stable")
        ts = t[order]
        dt = np.diff(ts)
        uniform = n < 2 or bool(np.ptp(dt) <= 1e-6 * max(float(np.max(dt)), 1e-300))
        if uniform and n >= 2:
            dt = np.full(n - 1, float(np.mean(dt)))
        e = np.random.default_rng(self.seed).standard_normal((n, 5))
        tu, tv, tw = self.time_constants
        su, sv, sw = self.intensities
        sorted_out = np.column_stack([
            su * _first_order(dt / tu, e[:, 0], uniform),
            sv * _second_order(dt / tv, e[:, 1], e[:, 2], uniform),
            sw * _second_order(dt / tw, e[:, 3], e[:, 4], uniform),
        ])
        out = np.empty_like(sorted_out)
        out[order] = sorted_out
        return out

    def velocity(self, t: np.ndarray) -> np.ndarray:
        """Air velocity in E [m/s], (N, 3): mean wind + turbulence, for t (N,) [s]."""
        return np.asarray(self.mean_wind)[None, :] + self.components(t) @ self._axes

    def describe(self) -> str:
        """A one-line description of the field for reports."""
        su, sv, sw = self.intensities
        lu, lv, lw = self.scale_lengths
        kind = f"{self.severity}, " if self.sigma is None else ""
        mean = "" if not any(self.mean_wind) else " + mean ({:g}, {:g}, {:g}) m/s".format(*self.mean_wind)
        return (f"Dryden turbulence ({kind}h = {self.altitude:g} m, V = {self.convection_speed:g} m/s, "
                f"sigma_u,v,w = {su:.3g}, {sv:.3g}, {sw:.3g} m/s, L_u,v,w = {lu:.3g}, {lv:.3g}, {lw:.3g} m, "
                f"seed {self.seed}){mean}")

    def to_spec(self) -> str:
        """The ``--gust`` spec that :func:`parse_wind_spec` turns back into this field."""
        if self.sigma is not None or any(self.mean_wind):
            raise InputError(
                "DrydenTurbulence with explicit sigma or a mean wind has no wind-spec form; accepted forms: "
                + ", ".join(SPEC_FORMS)
            )
        parts = [str(self.severity)]
        if self.altitude != DEFAULT_ALTITUDE or self.airspeed is not None:
            parts.append(_num(self.altitude))
        if self.airspeed is not None:
            parts.append(_num(self.airspeed))
        return "dryden:" + ",".join(parts)


# ----------------------------------------------------------------------------------------- composition
@dataclass(frozen=True, init=False)
class CompositeWind(_WindBase):
    """The sum of wind fields: velocity(t) = sum of the fields' velocities. Nested composites are flattened.

    ``CompositeWind(gust, turbulence)`` equals ``gust + turbulence``.
    """

    fields: tuple[Any, ...]

    def __init__(self, *fields: Any) -> None:
        flat: list[Any] = []
        for f in fields:
            if isinstance(f, CompositeWind):
                flat.extend(f.fields)
            elif isinstance(f, WindField):
                flat.append(f)
            else:
                raise InputError(f"CompositeWind takes wind fields (with velocity(t)), got {f!r}")
        if not flat:
            raise InputError("CompositeWind needs at least one wind field, got none")
        object.__setattr__(self, "fields", tuple(flat))

    def velocity(self, t: np.ndarray) -> np.ndarray:
        """Air velocity in E [m/s], (N, 3): the sum over the fields, for t (N,) [s]."""
        t = _time_grid(t)
        total = np.zeros((t.size, 3))
        for f in self.fields:
            v = np.asarray(f.velocity(t), dtype=float)
            if v.shape != total.shape:
                raise InputError(f"{f!r}.velocity(t) must return shape {total.shape}, got {v.shape}")
            total += v
        return total

    def describe(self) -> str:
        """A one-line description of the field for reports."""
        return " + ".join(_describe(f) for f in self.fields)

    def to_spec(self) -> str:
        """The ``--gust`` spec that :func:`parse_wind_spec` turns back into this field."""
        return "+".join(_to_spec(f) for f in self.fields)


def _describe(f: Any) -> str:
    return f.describe() if hasattr(f, "describe") else repr(f)


def _to_spec(f: Any) -> str:
    if not hasattr(f, "to_spec"):
        raise InputError(f"{f!r} has no wind-spec form; accepted forms: " + ", ".join(SPEC_FORMS))
    return f.to_spec()


# ----------------------------------------------------------------------------------------- CLI grammar
# Split on '+' except inside a number's exponent ("1e+3").
_TOKEN_SPLIT = re.compile(r"(?<![0-9.][eE])\+")


def _spec_error(token: str, why: str) -> InputError:
    return InputError(f"bad wind spec token {token!r}: {why}; accepted forms: " + ", ".join(SPEC_FORMS)
                      + " (joined by '+')")


def _numbers(token: str, body: str, counts: tuple[int, ...]) -> list[float]:
    items = [s.strip() for s in body.split(",")] if body.strip() else []
    if len(items) not in counts:
        want = " or ".join(str(c) for c in counts)
        raise _spec_error(token, f"expected {want} comma-separated numbers, got {len(items)}")
    values = []
    for item in items:
        try:
            v = float(item)
        except ValueError:
            raise _spec_error(token, f"{item!r} is not a number") from None
        if not math.isfinite(v):
            raise _spec_error(token, f"{item!r} is not finite")
        values.append(v)
    return values


def parse_wind_spec(spec: str, seed: int = 0) -> WindField:
    """Wind field from the command-line grammar.

    Tokens (m/s, s, s, direction in E; altitude m, airspeed m/s), joined by '+' to add them:
        ``none``; ``steady:VX,VY,VZ``; ``1cos:AMPLITUDE,DURATION,START[,DX,DY,DZ]`` (+X when the
        direction is omitted); ``dryden:light|moderate|severe[,ALTITUDE[,AIRSPEED]]`` (defaults 10 m and
        the nominal convection speed, see :class:`DrydenTurbulence`).

    The k-th ``dryden`` token (k = 0, 1, ...) is seeded with ``seed + k``. Example: ``1cos:3,2,1+dryden:light``.
    One token gives that field, several a :class:`CompositeWind`. Raises InputError naming the bad token.
    """
    if not isinstance(spec, str):
        raise InputError(f"wind spec must be a string, got {spec!r}; accepted forms: " + ", ".join(SPEC_FORMS))
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be an integer >= 0, got {seed!r}")
    fields: list[WindField] = []
    n_dryden = 0
    for raw in _TOKEN_SPLIT.split(spec):
        token = raw.strip()
        if not token:
            raise _spec_error(spec, "empty token")
        kind, sep, body = token.partition(":")
        kind = kind.strip().lower()
        if kind == "none":
            if sep:
                raise _spec_error(token, "'none' takes no arguments")
            fields.append(NoWind())
        elif kind == "steady":
            fields.append(SteadyWind(_numbers(token, body, (3,))))
        elif kind == "1cos":
            v = _numbers(token, body, (3, 6))
            direction = tuple(v[3:]) if len(v) == 6 else (1.0, 0.0, 0.0)
            try:
                fields.append(OneMinusCosineGust(v[0], v[1], v[2], direction))  # type: ignore[arg-type]
            except InputError as exc:
                raise _spec_error(token, str(exc)) from None
        elif kind == "dryden":
            items = [s.strip() for s in body.split(",")]
            severity = items[0].lower()
            if severity not in W20_KNOTS:
                raise _spec_error(token, f"severity must be one of {list(W20_KNOTS)}, got {items[0]!r}")
            extra = _numbers(token, ",".join(items[1:]), (0, 1, 2))
            altitude = extra[0] if extra else DEFAULT_ALTITUDE
            airspeed = extra[1] if len(extra) == 2 else None
            try:
                fields.append(DrydenTurbulence(severity=severity, altitude=altitude, airspeed=airspeed,
                                               seed=int(seed) + n_dryden))
            except InputError as exc:
                raise _spec_error(token, str(exc)) from None
            n_dryden += 1
        else:
            raise _spec_error(token, f"unknown kind {kind!r}")
    return fields[0] if len(fields) == 1 else CompositeWind(*fields)


__all__ = [
    "FOOT", "KNOT", "W20_KNOTS", "LOW_ALTITUDE_LIMIT", "NOMINAL_AIRSPEED", "DEFAULT_ALTITUDE", "SPEC_FORMS",
    "NoWind", "SteadyWind", "OneMinusCosineGust", "DrydenTurbulence", "CompositeWind",
    "dryden_low_altitude", "parse_wind_spec",
]
