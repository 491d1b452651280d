"""The battery of the realistic plant (:class:`Battery`): its voltage sags as it discharges, and the rotors' thrust
and drag-torque coefficients with it.

Model (SI units; :mod:`mrctrl.plant` for the rest of the plant)
    * Open-circuit voltage ``V_oc(s) = cells * v(s)`` with ``v`` the per-cell curve ``voltage_curve`` (pairs of
      state of charge s in [0, 1] and volts, interpolated linearly).
    * The rotors' thrust and drag-torque coefficients scale with ``(V / V_nominal)^2`` (``V`` the terminal voltage,
      ``V_nominal = cells * nominal_cell_voltage``, the voltage at which the airframe's b and d hold): the motors
      spin the propellers more slowly on a sagging battery, and the controllers must ask for more.
    * The mechanical power is ``P_m = sum_i d_i (V / V_nominal)^2 omega_i^3`` and the electrical power
      ``P_m / efficiency``; writing ``Q = sum_i d_i omega_i^3 / (efficiency V_nominal^2)`` it is ``V^2 Q``, so the
      current is ``I = V Q`` and the terminal voltage ``V = V_oc - I R`` solves to ``V = V_oc / (1 + Q R)``
      (``R = internal_resistance``).
    * The state of charge falls as ``ds/dt = -I / (3600 capacity)`` (capacity in Ah).
    * The run ends ``battery_empty`` when ``V`` reaches ``cells * cutoff_cell_voltage``.

The simulator holds the voltage over each integration block (a control period in the Python loop, 10 plant steps
in an open-loop run) and integrates the charge with the per-step current (:func:`mrctrl.simulation.simulate`); a
run with a battery runs the Python loop.

Defaults: a LiPo cell (4.2 V full, 3.7 V nominal, 3.3 V cut-off under load, the open-circuit curve of a typical
LiPo cell as tabulated by battery makers and e.g. Chen and Rincon-Mora 2006's model shape), efficiency 0.8 (motor
and ESC; engineering).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import InputError
from .propulsion import checked_number

LIPO_CURVE: tuple[tuple[float, float], ...] = (
    (0.0, 3.27), (0.05, 3.61), (0.10, 3.69), (0.20, 3.73), (0.30, 3.77), (0.40, 3.79), (0.50, 3.82),
    (0.60, 3.87), (0.70, 3.92), (0.80, 3.98), (0.90, 4.06), (1.00, 4.20))
"""Open-circuit voltage of a LiPo cell [V] against its state of charge (module docstring)."""


@dataclass(frozen=True)
class Battery:
    """A battery pack (module docstring): ``cells`` in series, ``capacity`` [Ah], ``internal_resistance`` of the
    pack [ohm], the per-cell ``voltage_curve`` ((state of charge, V) pairs, increasing in both), the
    ``nominal_cell_voltage`` [V] at which the airframe's coefficients hold, the ``cutoff_cell_voltage`` [V],
    the propulsion ``efficiency`` (0, 1] and the ``initial_charge`` (state of charge at t = 0)."""

    cells: int = 4
    capacity: float = 5.0
    internal_resistance: float = 0.02
    voltage_curve: tuple[tuple[float, float], ...] = LIPO_CURVE
    nominal_cell_voltage: float = 3.7
    cutoff_cell_voltage: float = 3.3
    efficiency: float = 0.8
    initial_charge: float = 1.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if isinstance(self.cells, bool) or not isinstance(self.cells, (int, np.integer)) or self.cells < 1:
            raise InputError(f"Battery.cells must be an integer >= 1, got {self.cells!r}")
        set_(self, "cells", int(self.cells))
        set_(self, "capacity", checked_number("Battery", "capacity [Ah]", self.capacity, strict=True))
        set_(self, "internal_resistance", checked_number("Battery", "internal_resistance [ohm]",
                                                         self.internal_resistance))
        set_(self, "nominal_cell_voltage", checked_number("Battery", "nominal_cell_voltage [V]",
                                                          self.nominal_cell_voltage, strict=True))
        set_(self, "cutoff_cell_voltage", checked_number("Battery", "cutoff_cell_voltage [V]",
                                                         self.cutoff_cell_voltage, strict=True))
        eff = checked_number("Battery", "efficiency", self.efficiency, strict=True)
        if eff > 1:
            raise InputError(f"Battery.efficiency must be in (0, 1], got {self.efficiency!r}")
        set_(self, "efficiency", eff)
        charge = checked_number("Battery", "initial_charge", self.initial_charge)
        if charge > 1:
            raise InputError(f"Battery.initial_charge must be a state of charge in [0, 1], got {charge!r}")
        set_(self, "initial_charge", charge)
        try:
            curve = tuple((float(s), float(v)) for s, v in self.voltage_curve)
        except (TypeError, ValueError) as exc:
            raise InputError("Battery.voltage_curve must be (state of charge, volts) pairs, got "
                             f"{self.voltage_curve!r}") from exc
        soc, volts = np.array([c[0] for c in curve]), np.array([c[1] for c in curve])
        if (len(curve) < 2 or not np.all(np.isfinite(soc)) or not np.all(np.isfinite(volts))
                or soc[0] != 0.0 or soc[-1] != 1.0 or np.any(np.diff(soc) <= 0) or np.any(np.diff(volts) < 0)
                or volts[0] <= 0):
            raise InputError("Battery.voltage_curve must run from state of charge 0 to 1, increasing, with positive "
                             f"volts that do not fall as the charge rises, got {self.voltage_curve!r}")
        set_(self, "voltage_curve", curve)
        if self.cutoff_cell_voltage >= volts[-1]:
            raise InputError(f"Battery.cutoff_cell_voltage {self.cutoff_cell_voltage!r} V must be below the full "
                             f"cell's {volts[-1]:g} V")

    @property
    def nominal_voltage(self) -> float:
        """The pack voltage at which the airframe's coefficients hold [V]."""
        return self.cells * self.nominal_cell_voltage

    @property
    def cutoff_voltage(self) -> float:
        """The pack's cut-off voltage [V]."""
        return self.cells * self.cutoff_cell_voltage

    def open_circuit_voltage(self, charge: Any) -> Any:
        """The pack's open-circuit voltage [V] at state(s) of charge ``charge``."""
        soc = np.array([c[0] for c in self.voltage_curve])
        volts = np.array([c[1] for c in self.voltage_curve])
        return self.cells * np.interp(np.clip(charge, 0.0, 1.0), soc, volts)

    def load(self, drag_coefficients: np.ndarray, rotor_speeds: np.ndarray) -> np.ndarray:
        """``Q = sum_i d_i omega_i^3 / (efficiency V_nominal^2)`` [A/V] for rotor speeds (k, n) [rad/s]."""
        omega = np.maximum(np.asarray(rotor_speeds, dtype=float), 0.0)
        return (omega**3 @ np.asarray(drag_coefficients, dtype=float)) / (self.efficiency * self.nominal_voltage**2)

    def terminal_voltage(self, charge: Any, load: Any) -> Any:
        """The terminal voltage [V] at state of charge ``charge`` under ``load`` Q (:meth:`load`)."""
        return self.open_circuit_voltage(charge) / (1.0 + np.asarray(load) * self.internal_resistance)

    def hover_endurance(self, hover_power: float) -> float:
        """Seconds of hover until the cut-off, for the mechanical hover power ``hover_power`` [W] at the nominal
        voltage (``n d (m g / (n b))^(3/2)``): the energy integral of the module docstring. Hover needs thrust
        ``m g`` whatever the voltage, so the mechanical power is ``P_h V_nominal / V`` and the current
        ``P_h V_nominal / (efficiency V^2)``, with ``V + R P_h V_nominal / (efficiency V^2) = V_oc(s)``."""
        from scipy.integrate import quad
        from scipy.optimize import brentq

        p = checked_number("Battery.hover_endurance", "hover_power [W]", hover_power, strict=True)
        a = self.internal_resistance * p * self.nominal_voltage / self.efficiency

        def voltage(s: float) -> float:
            v_oc = float(self.open_circuit_voltage(s))
            if a == 0:
                return v_oc
            low = (2.0 * a) ** (1.0 / 3.0)  # the minimum of v + a / v^2: the operating root lies above it
            if 1.5 * low >= v_oc:
                raise InputError(f"the battery cannot deliver the hover power {p:g} W at state of charge {s:.3g}")
            return brentq(lambda v: v + a / v**2 - v_oc, low, v_oc, xtol=1e-14, rtol=1e-15)

        def current(s: float) -> float:
            v = voltage(s)
            return p * self.nominal_voltage / (self.efficiency * v**2)

        s_end = brentq(lambda s: voltage(s) - self.cutoff_voltage, 0.0, self.initial_charge) \
            if voltage(0.0) < self.cutoff_voltage else 0.0
        knots = sorted({s_end, self.initial_charge, *(c[0] for c in self.voltage_curve
                                                       if s_end < c[0] < self.initial_charge)})
        total = 0.0
        for lo, hi in zip(knots, knots[1:], strict=False):
            total += quad(lambda s: 1.0 / current(s), lo, hi, epsabs=0, epsrel=1e-12)[0]
        return 3600.0 * self.capacity * total


__all__ = ["Battery", "LIPO_CURVE"]
