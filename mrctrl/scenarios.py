"""Built-in scenarios. ``paper-table2``: the paper's Table 2 RPM-driven run (its Fig. 9)."""

from __future__ import annotations

from .airframe import Airframe
from .airframes import PAPER_HOVER_RPM, default
from .errors import InputError
from .simulation import RpmSchedule, SimulationResult, simulate

PAPER_TABLE2_RPM: tuple[tuple[float, ...], tuple[float, ...]] = (
    (PAPER_HOVER_RPM,) * 6,
    (3480.0, 3480.0, 3479.0, 3481.0, 3479.0, 3481.0),
)
"""Table 2: motors M1..M6 (PX4 Hexa X numbering), 0-5 s and 5-10 s."""


def paper_table2_schedule() -> RpmSchedule:
    """The rpm schedule of Table 2 as an :class:`RpmSchedule`."""
    return RpmSchedule((0.0, 5.0), PAPER_TABLE2_RPM)


def run_paper_table2(airframe: Airframe | None = None, dt: float = 1e-3, method: str = "rk4",
                     progress: bool = False) -> SimulationResult:
    """0-5 s all rotors at 3480 rpm, 5-10 s front rotors 1 rpm slower and rear rotors 1 rpm faster.

    On the default airframe the vehicle holds its position for 5 s, then pitches nose down and moves
    forward (+X) with a drop in height, without lateral drift or yaw (the paper's Fig. 9).
    """
    af = default() if airframe is None else airframe
    if af.n_rotors != 6:
        raise InputError(f"the Table 2 scenario needs a 6-rotor airframe, got {af.n_rotors} rotors ({af.name})")
    return simulate(af, 10.0, dt=dt, rpm_schedule=paper_table2_schedule(), method=method, progress=progress)


SCENARIOS = {"paper-table2": run_paper_table2}
