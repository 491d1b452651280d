"""Controllability against the tilt angle gamma: :func:`sweep` -> :class:`SweepResult`.

Each design is built by the factory with its own defaults, ``factory(tilt_deg=g, scheme=s)`` (plus
``configuration=c`` for the radial scheme), and analysed by :func:`analysis.controllability`.

Scheme names::

    ``"radial"``          the paper's eq. 9 tilt with the sweep's ``configuration`` (default ``"inward"``,
                          CR of eq. 11: the paper's analysed case);
    ``"radial-inward"``,
    ``"radial-outward"``  the radial tilt with that configuration, whatever ``configuration`` says;
    ``"tangential"``      the alternating cant about the arm (:mod:`mrctrl.geometry`).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mrctrl import airframes
from mrctrl.airframe import Airframe
from mrctrl.errors import AirframeError, InputError, NoHoverError
from mrctrl.output import document, read_document, write_text
from mrctrl.progress import progress as progress_bar

from .controllability import ControllabilityReport, controllability

SUMMARY_KIND = "mrctrl-controllability-summary"
SUMMARY_SCHEMA = 1


def load_summary(path: str | Path) -> list[dict[str, Any]]:
    """The rows (one dict per design) of a ``summary.json`` written by :meth:`SweepResult.to_json` (or of the
    report folder holding it); InputError naming the file when it is not one or of a newer schema."""
    p = Path(path)
    if p.is_dir():
        p = p / "summary.json"
    return list(read_document(p, SUMMARY_KIND, SUMMARY_SCHEMA)["rows"])


TABLE1_TILTS_DEG: tuple[float, ...] = (0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 15.0, 18.0, 20.0)
"""The paper's Table 1 tilt angles [deg]."""

SCHEMES: tuple[str, ...] = ("radial", "radial-inward", "radial-outward", "tangential")
CONFIGURATIONS: tuple[str, ...] = ("inward", "outward")

CSV_COLUMNS: tuple[str, ...] = (
    "scheme", "configuration", "tilt_deg", "actuation", "rank", "condition_number", "kalman_rank", "coupling_class",
    "lateral_authority", "lateral_force_at_hover",
    "fzm_+x", "fzm_-x", "fzm_+y", "fzm_-y", "fzm_+z",
    "fmax_+x", "fmax_-x", "fmax_+y", "fmax_-y", "fmax_+z",
    "tmax_+x", "tmax_-x", "tmax_+y", "tmax_-y", "tmax_+z", "tmax_-z",
    "tdec_+x", "tdec_-x", "tdec_+y", "tdec_-y", "tdec_+z", "tdec_-z",
    "torque_margin", "force_zonotope_volume", "zero_moment_force_polytope_volume", "torque_zonotope_volume",
    "gramian_min_eigenvalue", "gramian_trace", "hover_rpm_mean", "thrust_ratio", "rotor_failures_survived",
)
"""Columns of :meth:`SweepResult.to_csv` (fzm: max force at zero moment, fmax: unconstrained force,
tmax: unconstrained torque, tdec: decoupled torque; N, N m)."""


def resolve_scheme(scheme: str, configuration: str) -> tuple[str, str]:
    """``(geometry scheme, configuration)`` for a sweep scheme name (see the module docstring)."""
    if scheme not in SCHEMES:
        raise InputError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
    if configuration not in CONFIGURATIONS:
        raise InputError(f"configuration must be one of {CONFIGURATIONS}, got {configuration!r}")
    if scheme.startswith("radial-"):
        return "radial", scheme.split("-", 1)[1]
    return scheme, configuration


def check_tilts(tilts: Iterable[float]) -> tuple[float, ...]:
    """Tilt angles [deg] as floats; each must be finite and in (-90, 90)."""
    if isinstance(tilts, (str, bytes)):
        raise InputError(f"tilts must be a list of numbers [deg], got the string {tilts!r}")
    try:
        values = list(tilts)
    except TypeError as exc:
        raise InputError(f"tilts must be a list of numbers [deg], got {tilts!r}") from exc
    if not values:
        raise InputError("tilts must hold at least one angle [deg], got an empty list")
    out = []
    for t in values:
        try:
            v = float(t)
        except (TypeError, ValueError) as exc:
            raise InputError(f"tilts must be numbers [deg], got {t!r} in {values!r}") from exc
        if not math.isfinite(v) or abs(v) >= 90:
            raise InputError(f"each tilt must be finite and in (-90, 90) deg, got {t!r} in {values!r}")
        out.append(v)
    return tuple(out)


@dataclass(frozen=True)
class SweepResult:
    """The reports of a sweep, in (scheme, tilt) order.

    Attributes
        reports: one :class:`~analysis.controllability.ControllabilityReport` per design.
        schemes: the sweep scheme names; tilts: the angles [deg]; factory_name: the airframe factory.
    """

    reports: tuple[ControllabilityReport, ...]
    schemes: tuple[str, ...]
    tilts: tuple[float, ...]
    factory_name: str

    def __len__(self) -> int:
        return len(self.reports)

    def by_scheme(self, scheme: str) -> tuple[ControllabilityReport, ...]:
        """The reports of one sweep scheme name, in tilt order."""
        if scheme not in self.schemes:
            raise InputError(f"scheme {scheme!r} is not in this sweep; it has {self.schemes}")
        k = self.schemes.index(scheme)
        n = len(self.tilts)
        return self.reports[k * n:(k + 1) * n]

    def series(self, scheme: str, key: str) -> np.ndarray:
        """A number against tilt for one scheme: an attribute name (``"lateral_authority"``) or
        ``"<mapping>:<direction>"`` (``"max_force_zero_moment:+x"``)."""
        values = []
        for r in self.by_scheme(scheme):
            if ":" in key:
                name, direction = key.split(":", 1)
                values.append(getattr(r, name)[direction])
            else:
                values.append(getattr(r, key))
        return np.asarray(values, dtype=float)

    def to_records(self) -> list[dict[str, Any]]:
        """The ``summary.json`` list: one :meth:`ControllabilityReport.to_dict` per design, plus its
        ``sweep_scheme`` name."""
        out = []
        n = len(self.tilts)
        for i, r in enumerate(self.reports):
            d = r.to_dict()
            d["sweep_scheme"] = self.schemes[i // n] if n else r.scheme
            out.append(d)
        return out

    def to_json(self, path: str | Path | None = None) -> str:
        """The ``summary.json`` document, strict JSON: ``{"schema": 1, "kind": "mrctrl-controllability-summary",
        "mrctrl_version", "factory", "schemes", "tilts_deg", "rows": [one to_dict() per design]}`` (written
        atomically to ``path`` too when given; :func:`load_summary` reads it back)."""
        doc = document(SUMMARY_KIND, SUMMARY_SCHEMA, factory=self.factory_name, schemes=list(self.schemes),
                       tilts_deg=list(self.tilts), motor_numbering="rotor_failure[].rotor is the 1-based motor",
                       rows=self.to_records())
        text = json.dumps(doc, indent=2, allow_nan=False)
        if path is not None:
            write_text(path, text + "\n")
        return text

    def to_csv(self, path: str | Path | None = None) -> str:
        """One row per design with :data:`CSV_COLUMNS` (written to ``path`` too when given)."""
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(CSV_COLUMNS)
        for r in self.reports:
            row: list[Any] = [r.scheme, r.configuration or "", r.tilt_deg, r.actuation.value, r.rank,
                              r.condition_number if math.isfinite(r.condition_number) else "inf",
                              r.kalman_rank, r.coupling_class.value, r.lateral_authority, r.lateral_force_at_hover]
            row += [r.max_force_zero_moment[k] for k in ("+x", "-x", "+y", "-y", "+z")]
            row += [r.max_force_unconstrained[k] for k in ("+x", "-x", "+y", "-y", "+z")]
            row += [r.max_torque_unconstrained[k] for k in ("+x", "-x", "+y", "-y", "+z", "-z")]
            row += [r.max_torque_decoupled[k] for k in ("+x", "-x", "+y", "-y", "+z", "-z")]
            row += [r.torque_margin, r.force_zonotope_volume, r.zero_moment_force_polytope_volume,
                    r.torque_zonotope_volume, r.gramian_min_eigenvalue, r.gramian_trace, r.hover_rpm_mean,
                    r.thrust_ratio, r.rotor_failures_survived]
            writer.writerow([f"{v:.10g}" if isinstance(v, float) else v for v in row])
        text = buf.getvalue()
        if path is not None:
            write_text(path, text)
        return text


def sweep(
    factory: Callable[..., Airframe] = airframes.hexa_x,
    tilts: Iterable[float] = TABLE1_TILTS_DEG,
    schemes: Sequence[str] = ("radial", "tangential"),
    configuration: str = "inward",
    *,
    progress: bool = False,
    rotor_failures: bool = True,
    horizon: float = 1.0,
    authority_threshold: float | None = None,
) -> SweepResult:
    """Analyse ``factory(tilt_deg=g, scheme=s[, configuration=c])`` for every scheme and tilt.

    ``progress`` reports on stderr (:func:`mrctrl.progress.progress`: a bar in a terminal, plain lines
    otherwise); ``authority_threshold`` is the actuation verdict's threshold
    (:func:`mrctrl.capability.capability`). Raises :class:`InputError` for a bad tilt list or scheme,
    :class:`AirframeError` when the factory rejects a design, :class:`NoHoverError` (naming the design)
    when a design cannot hover level.
    """
    if not callable(factory):
        raise InputError(f"factory must be callable (tilt_deg=..., scheme=...) -> Airframe, got {factory!r}")
    tilt_values = check_tilts(tilts)
    if isinstance(schemes, str):
        schemes = (schemes,)
    scheme_list = tuple(schemes)
    if not scheme_list:
        raise InputError("schemes must name at least one scheme, got an empty list")
    resolved = [resolve_scheme(s, configuration) for s in scheme_list]
    name = getattr(factory, "__name__", None) or getattr(getattr(factory, "func", None), "__name__", "factory")
    reports = []
    total = len(scheme_list) * len(tilt_values)
    with progress_bar(total, f"controllability {name}", enabled=progress, unit="design") as bar:
        for label, (scheme, config) in zip(scheme_list, resolved, strict=True):
            for tilt in tilt_values:
                kwargs: dict[str, Any] = {"tilt_deg": tilt, "scheme": scheme}
                if scheme == "radial":
                    kwargs["configuration"] = config
                try:
                    af = factory(**kwargs)
                except AirframeError:
                    raise
                except TypeError as exc:
                    raise InputError(f"factory {name} does not accept {kwargs}: {exc}") from exc
                if not isinstance(af, Airframe):
                    raise InputError(f"factory {name} must return an Airframe, got {type(af).__name__}")
                try:
                    reports.append(controllability(af, horizon=horizon, rotor_failures=rotor_failures,
                                                   authority_threshold=authority_threshold))
                except NoHoverError as exc:
                    raise NoHoverError(f"sweep {label} tilt {tilt:g} deg: {exc}") from exc
                bar.update(1)
    return SweepResult(tuple(reports), scheme_list, tilt_values, name)


def layout_factory(af: Airframe) -> Callable[..., Airframe]:
    """A factory (tilt_deg, scheme, configuration) -> Airframe that re-tilts the paper layout of ``af`` (e.g. an
    airframe file with a ``[layout]`` table), every other parameter kept (:func:`mrctrl.airframes.retilt`)."""
    if af.layout is None:
        raise InputError(f"airframe {af.name!r} has no paper layout to re-tilt (it lists its rotors explicitly)")

    def factory(tilt_deg: float, scheme: str, configuration: str | None = None) -> Airframe:
        new = airframes.retilt(af, tilt_deg, scheme, configuration)
        suffix = f"{scheme}{'-' + new.layout.configuration if scheme == 'radial' else ''}-{tilt_deg:g}deg"
        return new.replace(name=f"{af.name}-{suffix}")

    factory.__name__ = af.name
    return factory
