"""A user's own reference trajectory: :class:`TabulatedReference` (arrays, or a CSV file by
:func:`load_reference_csv`), with the interface of :mod:`mrctrl.references`.

Given: times t (N,) [s], strictly increasing; positions (N, 3) in E [m]; optionally yaw (N,) [rad] (0), velocities
(N, 3) [m/s] and accelerations (N, 3) [m/s^2]. What is not given is differentiated from a not-a-knot cubic spline
(scipy's ``CubicSpline``) of the positions (of the yaw, for its rate), so the samples between the rows are smooth;
given velocities and accelerations are interpolated linearly. Before ``t[0]`` the reference holds the first row,
after ``t[-1]`` the last, at rest. The attitude is level at the yaw (roll = pitch = 0), like the built-in ones.

CSV: a header row naming the columns, ``t, x, y, z`` and optionally ``yaw``, ``vx, vy, vz``, ``ax, ay, az`` (in
any order; a unit in brackets after a name, ``t [s]``, is allowed), then one row per time.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from .errors import InputError, did_you_mean
from .references import Reference, ReferenceSample

COLUMNS: tuple[str, ...] = ("t", "x", "y", "z", "yaw", "vx", "vy", "vz", "ax", "ay", "az")
"""The column names a reference CSV may have (``t, x, y, z`` required)."""


class TabulatedReference(Reference):
    """A reference through tabulated positions (module docstring). ``label``: its name in reports."""

    name: ClassVar[str] = "tabulated"

    def __init__(self, t: Any, position: Any, yaw: Any = None, velocity: Any = None, acceleration: Any = None,
                 label: str = "tabulated") -> None:
        from scipy.interpolate import CubicSpline

        times = np.asarray(t, dtype=float).reshape(-1)
        n = times.size
        if n < 2:
            raise InputError(f"TabulatedReference needs at least 2 rows, got {n}")
        if not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0):
            bad = int(np.argmax(~np.isfinite(times[1:]) | (np.diff(times) <= 0))) + 1
            raise InputError(f"TabulatedReference.t must be finite and strictly increasing; row {bad} has t = "
                             f"{float(times[bad])!r} after {float(times[bad - 1])!r}")
        pos = self._rows("position [m]", position, n)
        assert pos is not None
        self.t, self.position, self.label = times, pos, str(label)
        psi = np.zeros(n) if yaw is None else np.asarray(yaw, dtype=float).reshape(-1)
        if psi.shape != (n,) or not np.all(np.isfinite(psi)):
            raise InputError(f"TabulatedReference.yaw must be {n} finite angles [rad], got shape {psi.shape}")
        self.yaw = float(psi[0])
        psi = np.unwrap(psi)
        kind = "not-a-knot" if n >= 4 else "natural"
        self._spline = CubicSpline(times, pos, axis=0, bc_type=kind)
        self._yaw = CubicSpline(times, psi, bc_type=kind)
        self._velocity = self._rows("velocity [m/s]", velocity, n)
        self._acceleration = self._rows("acceleration [m/s^2]", acceleration, n)

    @staticmethod
    def _rows(name: str, value: Any, n: int) -> np.ndarray | None:
        if value is None:
            return None
        arr = np.asarray(value, dtype=float)
        if arr.shape != (n, 3) or not np.all(np.isfinite(arr)):
            raise InputError(f"TabulatedReference.{name} must be ({n}, 3) finite values, got shape {arr.shape}")
        return arr

    def _clamped(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        inside = (times >= self.t[0]) & (times <= self.t[-1])
        return np.clip(times, self.t[0], self.t[-1]), inside

    def _translation(self, t: Any) -> tuple[Any, Any, Any]:
        times = np.asarray(t, dtype=float).reshape(-1)
        tc, inside = self._clamped(times)
        p = self._spline(tc)
        if self._velocity is None:
            v = self._spline(tc, 1)
        else:
            v = np.column_stack([np.interp(tc, self.t, self._velocity[:, i]) for i in range(3)])
        if self._acceleration is None:
            a = self._spline(tc, 2)
        else:
            a = np.column_stack([np.interp(tc, self.t, self._acceleration[:, i]) for i in range(3)])
        v[~inside] = 0.0  # at rest outside the table
        a[~inside] = 0.0
        return p, v, a

    def _attitude(self, t: Any) -> tuple[Any, Any]:
        times = np.asarray(t, dtype=float).reshape(-1)
        tc, inside = self._clamped(times)
        zeros = np.zeros_like(tc)
        rate = np.where(inside, self._yaw(tc, 1), 0.0)
        return np.column_stack([zeros, zeros, self._yaw(tc)]), np.column_stack([zeros, zeros, rate])

    def sample(self, t: Any) -> ReferenceSample:
        """The reference at times t, scalar or (N,) [s]."""
        return super().sample(t)

    @property
    def suggested_duration(self) -> float:
        """The table's span [s] (from t = 0, as every run starts there)."""
        return float(self.t[-1])

    def describe(self) -> str:
        """A one-line description for reports."""
        return f"{self.label}: {self.t.size} rows over {self.t[0]:g}..{self.t[-1]:g} s"


def load_reference_csv(path: str | Path) -> TabulatedReference:
    """The :class:`TabulatedReference` of a CSV file (module docstring); InputError naming the file, the row and
    the column for anything wrong."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise InputError(f"cannot read the reference file {str(p)!r}: {exc}") from exc
    rows = [r for r in csv.reader(text.splitlines()) if r and any(c.strip() for c in r)]
    if len(rows) < 3:
        raise InputError(f"{p}: a reference CSV needs a header row (t, x, y, z[, yaw, ...]) and at least 2 rows")
    header = [re.sub(r"\s*\[.*\]\s*$", "", c).strip().lower() for c in rows[0]]
    unknown = [c for c in header if c not in COLUMNS]
    if unknown:
        raise InputError(f"{p}: unknown column(s) {unknown}{did_you_mean(unknown[0], COLUMNS)}; allowed: "
                         f"{', '.join(COLUMNS)}")
    missing = [c for c in ("t", "x", "y", "z") if c not in header]
    if missing:
        raise InputError(f"{p}: the header lacks column(s) {missing} (t, x, y, z are required)")
    values = np.empty((len(rows) - 1, len(header)))
    for i, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise InputError(f"{p}:{i}: {len(row)} values for {len(header)} columns")
        for j, cell in enumerate(row):
            try:
                values[i - 2, j] = float(cell)
            except ValueError as exc:
                raise InputError(f"{p}:{i}: column {header[j]!r}: {cell!r} is not a number") from exc
    col = {name: values[:, j] for j, name in enumerate(header)}

    def triple(names: tuple[str, str, str]) -> np.ndarray | None:
        present = [n in col for n in names]
        if not any(present):
            return None
        if not all(present):
            raise InputError(f"{p}: give all of {', '.join(names)} or none")
        return np.column_stack([col[n] for n in names])

    try:
        return TabulatedReference(col["t"], np.column_stack([col["x"], col["y"], col["z"]]), col.get("yaw"),
                                  triple(("vx", "vy", "vz")), triple(("ax", "ay", "az")), label=p.name)
    except InputError as exc:
        raise InputError(f"{p}: {exc}") from exc
