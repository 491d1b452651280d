"""A design study on disk: ``pareto.csv``, ``classes.csv``, ``pareto.png``, ``designs/*.toml``, ``report.md``,
``manifest.json`` (what ``mrctrl design --out DIR`` writes).

=================== ======================================================================================
file                content
=================== ======================================================================================
``pareto.csv``      one row per design on the final Pareto front (discrete and refined): spins, cant signs
                    and angles, dihedrals, every objective, the verdict, the flight-verified losses; a plain
                    CSV (``pandas.read_csv`` and ``csv.reader`` read it as it is), its schema and the
                    columns' units in ``manifest.json`` (``csv``)
``classes.csv``     one row per symmetry class of the discrete space (every design searched), same columns
``pareto.png``      lateral authority against single rotor losses survived and against hover power
``designs/*.toml``  each Pareto design as an airframe file (``[layout]`` when the paper's parametrisation
                    expresses it, else ``[[rotors]]``) that every command loads (``--airframe FILE``)
``report.md``       the verdict of each design and why it wins, the space, refinement, sensitivity
``manifest.json``   schema, mrctrl version, the options, the CSV columns with their units, the flights, the files
                    with their SHA-256
=================== ======================================================================================

Every file is written atomically (a temporary file in the folder, then ``os.replace``); the folder is checked
(:func:`prepare_output_dir`) before the search starts, and design files a previous run listed in its
manifest but this one does not write are removed.
"""

from __future__ import annotations

import csv
import datetime
import hashlib
import importlib.metadata
import io
import json
import math
import os
import re
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from mrctrl.airframe_io import airframe_to_dict
from mrctrl.conventions import rad_s_to_rpm
from mrctrl.errors import InputError
from mrctrl.output import write_bytes
from mrctrl.results import json_safe

from .objectives import OBJECTIVES, DesignEvaluation
from .study import DesignStudy, why_on_front

SCHEMA: str = "mrctrl.design/1"
"""Schema of every file of a design study folder (pareto.csv, classes.csv, report.md, manifest.json)."""

MANIFEST_NAME: str = "manifest.json"

CSV_COLUMNS: tuple[str, ...] = (
    "id", "label", "method", "file", "chosen", "verdict", "spin_order", "cant_signs", "cant_deg", "dihedral_deg",
    "max_tilt_deg", "lateral_authority", "lateral_force_N", "losses_survived", "survived_motors",
    "failure_torque_margin_Nm", "failure_margins_Nm", "robust_losses", "hover_power", "hover_effort", "hover_rpm",
    "condition_number",
    "zero_moment_volume_N3", "thrust_to_weight", "orbit_size", "status", "equivalent_to", "flight_verified_losses",
    "flight_verified_motors",
)
"""Columns of ``pareto.csv`` / ``classes.csv`` (lists joined by ``;``; angles [deg], rotor numbers 1-based)."""


def mrctrl_version() -> str:
    """The installed mrctrl version (``importlib.metadata``), "unknown" when not installed."""
    try:
        return importlib.metadata.version("mrctrl")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def prepare_output_dir(out_dir: str | os.PathLike[str]) -> Path:
    """Create ``out_dir`` if needed and check it can be written (before any long work): InputError naming the
    path when it is an existing file, cannot be created, or is not writable."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {str(out)!r} exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out, prefix=".mrctrl-write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InputError(f"--out {str(out)!r} is not a writable folder: {exc.strerror or exc}") from exc
    return out


def write_atomic(path: Path, data: str | bytes) -> Path:
    """Write ``data`` (text as UTF-8) to ``path`` atomically, mode 0o644 (:func:`mrctrl.output.write_bytes`)."""
    return write_bytes(path, data.encode("utf-8") if isinstance(data, str) else data, mode=0o644)


def _fmt(x: Any, digits: int = 4) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    x = float(x)
    if math.isnan(x):
        return "-"
    if math.isinf(x):
        return "∞"
    return f"{x:.{digits}g}"


def _num(x: float) -> str:
    return "" if x is None or (isinstance(x, float) and not math.isfinite(x)) else repr(float(x))


def slug(e: DesignEvaluation) -> str:
    """A file-name-safe name of a design (spin order, cant signs and angle, or "refined")."""
    d = e.design
    cant = d.uniform_cant_deg
    dih = d.uniform_dihedral_deg
    parts = [d.spin_string]
    if cant is not None and cant > 0:
        parts += [d.cant_sign_string.replace("+", "p").replace("-", "m"), f"{cant:.4g}deg"]
    elif cant is None:
        parts.append("percant")
    if dih is None:
        parts.append("perdihedral")
    elif dih != 0:
        parts.append(f"dihedral{dih:+.4g}")
    if e.method.startswith("refined"):
        parts.append("refined")
    return re.sub(r"[^A-Za-z0-9+.-]", "_", "-".join(parts))


def _row(i: int | str, e: DesignEvaluation, file: str, chosen: bool, equivalent_to: str = "",
         flight: dict[str, Any] | None = None) -> dict[str, str]:
    d = e.design
    return {"equivalent_to": equivalent_to,
        "flight_verified_losses": "" if flight is None else f"{len(flight['verified'])}/{len(flight['claimed'])}",
        "flight_verified_motors": "" if flight is None else ";".join(str(m) for m in flight["verified"]),
        "id": str(i), "label": d.label, "method": e.method, "file": file, "chosen": "1" if chosen else "0",
        "verdict": e.verdict, "spin_order": d.spin_string, "cant_signs": d.cant_sign_string,
        "cant_deg": ";".join(f"{c:.6g}" for c in d.cant_deg),
        "dihedral_deg": ";".join(f"{a:.6g}" for a in d.dihedral_deg),
        "max_tilt_deg": _num(e.max_tilt_deg), "lateral_authority": _num(e.lateral_authority),
        "lateral_force_N": _num(e.lateral_force),
        "losses_survived": "" if e.losses_survived is None else str(e.losses_survived),
        "survived_motors": ";".join(str(m) for m in e.survived_motors),
        "failure_torque_margin_Nm": _num(e.failure_torque_margin),
        "failure_margins_Nm": ";".join(f"{m:.6g}" for m in e.failure_margins),
        "robust_losses": "" if e.robust_losses is None else str(e.robust_losses), "hover_power": _num(e.hover_power),
        "hover_effort": _num(e.hover_effort), "hover_rpm": ";".join(f"{r:.1f}" for r in e.hover_rpm),
        "condition_number": _num(e.condition_number), "zero_moment_volume_N3": _num(e.zero_moment_volume),
        "thrust_to_weight": _num(e.thrust_to_weight), "orbit_size": str(e.orbit_size), "status": e.status.value,
    }


CSV_UNITS: dict[str, str] = {
    "max_tilt_deg": "deg", "cant_deg": "deg", "dihedral_deg": "deg", "lateral_authority": "fraction of the weight",
    "lateral_force_N": "N", "failure_torque_margin_Nm": "N m", "failure_margins_Nm": "N m",
    "hover_power": "sum omega^3 / ideal flat", "hover_effort": "sum omega^2 / ideal flat", "hover_rpm": "rpm",
    "zero_moment_volume_N3": "N^3", "thrust_to_weight": "1", "survived_motors": "motor numbers (ring order, 1-based)",
    "flight_verified_motors": "motor numbers (ring order, 1-based)", "flight_verified_losses": "verified/certified",
}
"""The units of the CSV columns that have one (written into ``manifest.json``; lists are ``;``-separated)."""


def csv_text(rows: Sequence[dict[str, str]], what: str = "") -> str:
    """The CSV text: a header row of :data:`CSV_COLUMNS` and the rows (no comment lines: any CSV reader reads it;
    the schema and units are in the manifest)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def read_csv(path: str | os.PathLike[str]) -> list[dict[str, str]]:
    """Rows of a ``pareto.csv`` / ``classes.csv``; InputError when its header is not this schema's columns (or
    the folder's manifest names another schema). Files of the earlier form, with ``#`` lines first, still read."""
    p = Path(path)
    manifest = p.parent / MANIFEST_NAME
    if manifest.is_file():
        try:
            schema = json.loads(manifest.read_text()).get("schema")
        except (OSError, ValueError, AttributeError):
            schema = None
        if schema not in (None, SCHEMA):
            raise InputError(f"{path}: its folder's manifest is schema {schema!r}, not {SCHEMA}")
    body = "\n".join(line for line in p.read_text().splitlines() if not line.startswith("#"))
    rows = list(csv.DictReader(io.StringIO(body)))
    header = next(csv.reader(io.StringIO(body)), [])
    missing = [c for c in ("id", "label", "verdict", "losses_survived") if c not in header]
    if missing:
        raise InputError(f"{path}: not a {SCHEMA} design table (no column(s) {missing})")
    return rows


def design_toml(e: DesignEvaluation, name: str) -> str:
    """The airframe file of a design: its airframe as TOML with a comment block describing the design."""
    if e.airframe is None:
        raise InputError(f"design {e.design.label!r} has no airframe to write")
    af = e.airframe.replace(name=name)
    d = e.design
    lines = [
        f"# mrctrl airframe {name!r} written by `mrctrl design` ({SCHEMA}, mrctrl {mrctrl_version()})",
        f"# design: {d.label} ({e.method}); rotors in ring order, arm angles chi = {list(d.chi_deg)} deg",
        f"# spins {d.spin_string} (P = CW); cant [deg] {[round(c, 4) + 0.0 for c in d.cant_deg]}; dihedral [deg] "
        f"{[round(a, 4) + 0.0 for a in d.dihedral_deg]}",
        f"# lateral authority {100 * e.lateral_authority:.4g} % of the weight; single rotor losses survived "
        f"{e.losses_survived}/{d.n} (motors {list(e.survived_motors)}); hover power {e.hover_power:.5g} x ideal flat",
        f"# SI units (kg, m, s, rad); max speed {float(rad_s_to_rpm(af.omega_max)):.0f} rpm; conventions in "
        "mrctrl/conventions.py",
        "",
    ]
    return "\n".join(lines) + tomli_w.dumps(_plain(airframe_to_dict(af)))


def _plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if hasattr(obj, "item"):
        return obj.item()
    return obj


@dataclass(frozen=True)
class StudyFiles:
    """Paths written by :func:`write_study`."""

    pareto_csv: Path
    classes_csv: Path
    report_md: Path
    manifest: Path
    figure: Path | None
    designs: tuple[Path, ...] = field(default_factory=tuple)


def write_study(study: DesignStudy, out_dir: str | os.PathLike[str], *, figure: bool = True,
                cli_options: dict[str, Any] | None = None) -> StudyFiles:
    """Write every file of the module docstring into ``out_dir`` (checked by :func:`prepare_output_dir`);
    ``cli_options`` (the command line's parsed options) go into the manifest."""
    if not isinstance(study, DesignStudy):
        raise InputError(f"study must be a DesignStudy, got {type(study).__name__}")
    out = prepare_output_dir(out_dir)
    previous = _previous_files(out)
    names = design_file_names(study)
    files: dict[str, Path] = {}
    design_paths = []
    for e, rel in names:
        path = write_atomic(out / rel, design_toml(e, Path(rel).stem))
        files[rel] = path
        design_paths.append(path)
    reps = _representatives(study, names)
    rows = [_row(i + 1, e, rel, e is study.chosen, "" if reps[i] == i else str(reps[i] + 1), study.flight_of(e))
            for i, (e, rel) in enumerate(names)]
    files["pareto.csv"] = write_atomic(out / "pareto.csv", csv_text(rows, "pareto.csv"))
    class_rows = [_row(i + 1, e, "", False) for i, e in enumerate(study.search.evaluations)]
    files["classes.csv"] = write_atomic(out / "classes.csv", csv_text(class_rows, "classes.csv"))
    fig_path = None
    if figure:
        from .figure import pareto_figure_png

        fig_path = write_atomic(out / "pareto.png", pareto_figure_png(study))
        files["pareto.png"] = fig_path
    report = render_report(study, names, figure="pareto.png" if figure else None)
    files["report.md"] = write_atomic(out / "report.md", report)
    for rel in previous:
        if rel not in files and rel.startswith("designs/") and (out / rel).is_file():
            (out / rel).unlink()
    manifest = {
        "schema": SCHEMA, "mrctrl_version": mrctrl_version(),
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "cli_options": cli_options, "options": study.options, "status": study.status.value, "message": study.message,
        "counts": {"labelled": study.search.n_labelled, "classes": len(study.search.evaluations),
                   "feasible": len(study.search.feasible), "pareto": len(study.pareto),
                   "refined": len(study.refined), "capabilities": study.search.n_capabilities,
                   "failure_studies": study.search.n_failure_studies},
        "elapsed_s": study.elapsed_s, "flights": [{"design": k, **v} for k, v in study.flights],
        "csv": {"columns": list(CSV_COLUMNS), "units": CSV_UNITS, "lists": "';'-separated",
                "rotors": "the design's order (ring order, 1-based)"},
        "files": {rel: hashlib.sha256(p.read_bytes()).hexdigest() for rel, p in sorted(files.items())},
    }
    mpath = write_atomic(out / MANIFEST_NAME, json.dumps(json_safe(manifest), indent=2, allow_nan=False) + "\n")
    return StudyFiles(files["pareto.csv"], files["classes.csv"], files["report.md"], mpath, fig_path,
                      tuple(design_paths))


def flight_section(study: DesignStudy, h: str = "#") -> list[str]:
    """The report's 'Flight verification' section (markdown lines): per flown design, every loss with the
    analysis' status, the runs, the worst max error and what did not fly."""
    first = study.flights[0][1].get("settings", {})
    lines = [f"{h}# Flight verification", "",
             f"Each loss the analysis certifies (a static hover strictly inside the rotor limits) is flown: "
             f"{first.get('trajectory', 'hover')} {first.get('duration_s', '?')} s, the rotor stops at "
             f"{first.get('failure_time_s', '?')} s and the controller is told "
             f"{1000 * first.get('detection_delay_s', 0):.0f} ms later, {first.get('gust', '')} turbulence, "
             f"plants {', '.join(first.get('plants', []))}, controllers {', '.join(first.get('controllers', []))}, "
             f"seeds {first.get('seeds', [])}. A loss is flight-verified when every run completes within "
             + ", ".join(f"{100 * v:.0f} cm ({k})" for k, v in first.get("limits_m", {}).items())
             + " of maximum position error. A loss the analysis calls marginal or none is never flown and never "
             "verified.", ""]
    for label, fc in study.flights:
        lines += [f"**{label}**: {fc['summary']}.", "", "| motor lost | analysis | runs | completed | worst max "
                  "error [cm] | flight-verified | what did not fly |", "|---|---|---|---|---|---|---|"]
        for f in fc["losses"]:
            err = "" if f["worst_max_error_m"] is None else f"{100 * f['worst_max_error_m']:.1f}"
            lines.append(f"| {f['motor']} | {f['status']} | {f['runs']} | {f['completed']} | {err} | "
                         f"{'yes' if f['verified'] else 'no'} | {'; '.join(f['problems'])} |")
        lines.append("")
    return lines


def _previous_files(out: Path) -> list[str]:
    m = out / MANIFEST_NAME
    if not m.is_file():
        return []
    try:
        data = json.loads(m.read_text())
    except (OSError, ValueError):
        return []
    return list(data.get("files", {})) if isinstance(data, dict) and data.get("schema") == SCHEMA else []


def _representatives(study: DesignStudy, names: Sequence[tuple[DesignEvaluation, str]]) -> list[int]:
    """For each design of ``names``, the index of the first design equal to it in every objective."""
    from .objectives import equivalent

    out = []
    for i, (e, _) in enumerate(names):
        out.append(next(j for j in range(i + 1) if equivalent(names[j][0], e, study.objectives)))
    return out


def design_file_names(study: DesignStudy) -> list[tuple[DesignEvaluation, str]]:
    """(evaluation, ``designs/NN-slug.toml``) for every design on the front, the recommended one first."""
    front = list(study.pareto)
    if study.chosen is not None and study.chosen in front:
        front.remove(study.chosen)
        front.insert(0, study.chosen)
    return [(e, f"designs/{i + 1:02d}-{slug(e)}.toml") for i, e in enumerate(front)]


# ---------------------------------------------------------------------- report.md
def _objective_cells(e: DesignEvaluation) -> str:
    losses = "-" if e.losses_survived is None else f"{e.losses_survived}/{e.design.n}"
    robust = "-" if e.robust_losses is None else str(e.robust_losses)
    return (f"{_fmt(100 * e.lateral_authority, 3)} | {losses} | {robust} | {_fmt(e.failure_torque_margin, 3)} | "
            f"{_fmt(e.hover_power, 5)} | {_fmt(e.condition_number, 3)} | {_fmt(e.zero_moment_volume, 3)} | "
            f"{_fmt(e.thrust_to_weight, 3)} | {_fmt(e.max_tilt_deg, 3)}")


_TABLE_HEAD = ("lateral authority [% W] | losses survived | ... with margin | failure torque margin [N m] | "
               "hover power [× flat] | cond E_B | zero-moment volume [N³] | thrust / weight | max tilt [°]")


def pareto_table(study: DesignStudy, names: Sequence[tuple[DesignEvaluation, str]] | None = None) -> str:
    """The Markdown table of the front (one row per design, with its file)."""
    names = design_file_names(study) if names is None else names
    reps = _representatives(study, names)
    rows = ["| # | design | found by | verdict | " + _TABLE_HEAD + " | file |", "|" + "---|" * 15]
    for i, (e, rel) in enumerate(names):
        star = " **(recommended)**" if e is study.chosen else ""
        same = "" if reps[i] == i else f" (= #{reps[i] + 1} in every objective)"
        rows.append(f"| {i + 1} | {e.design.label}{star}{same} | {e.method} | {e.verdict} | {_objective_cells(e)} | "
                    f"[{Path(rel).name}]({rel}) |")
    return "\n".join(rows)


def _angles_of(d: Any) -> tuple[float | None, float | None]:
    return d.uniform_cant_deg, d.uniform_dihedral_deg


def _histogram_lines(study: DesignStudy) -> list[str]:
    s = study.search
    pairs = sorted({_angles_of(d) for e in s.evaluations for d in e.orbit}, key=lambda p: (p[1] or 0, p[0] or 0))
    n = s.space.n_rotors
    lines = ["| cant [°] | dihedral [°] | labelled designs | " + " | ".join(f"{k} lost ok" for k in range(n + 1)) +
             " | best, hovering level | best, fully actuated | best with margin, fully actuated |",
             "|" + "---|" * (n + 7)]
    for pair in pairs:
        def at(d: Any, pair: tuple = pair) -> bool:
            return _angles_of(d) == pair
        hist = s.losses_histogram(at)
        total = sum(hist.values())
        level = [e for e in s.evaluations if e.losses_survived is not None and e.orbit and at(e.orbit[0])
                 and math.isfinite(e.hover_power)]
        best_level = max((e.losses_survived for e in level), default=None)
        best_fa = max((e.losses_survived for e in level if e.full_pose), default=None)
        best_rob = max((e.robust_losses or 0 for e in level if e.full_pose), default=None)
        lines.append(f"| {_fmt(pair[0])} | {_fmt(pair[1])} | {total} | " +
                     " | ".join(str(hist.get(k, 0)) for k in range(n + 1)) +
                     f" | {_fmt(best_level)} | {_fmt(best_fa)} | {_fmt(best_rob)} |")
    return lines


def _spin_order_lines(study: DesignStudy) -> list[str]:
    """Best losses and authority per spin-order class (spin orders equal up to rotation and mirror)."""
    from .symmetry import SymmetryGroup

    s = study.search
    group = SymmetryGroup.of_ring(s.space.chi_deg)

    def spin_class(spins: tuple[int, ...]) -> str:
        from .space import Design

        n = len(spins)
        d = Design(s.space.chi_deg, spins, (0.0,) * n, (0.0,) * n)
        return group.canonical(d).spin_string

    best: dict[str, list[DesignEvaluation]] = {}
    for e in s.evaluations:
        best.setdefault(spin_class(e.design.spins), []).append(e)
    lines = ["| spin order (up to symmetry) | classes | most losses survived | ... hovering level | most lateral "
             "authority [% W] | with the most losses among fully actuated |", "|---|---|---|---|---|---|"]
    for name, evs in sorted(best.items()):
        level = [e for e in evs if math.isfinite(e.hover_power)]
        fa = [e for e in level if e.full_pose]
        top_fa = max(fa, key=lambda e: (e.losses_survived or 0, e.lateral_authority), default=None)
        lines.append(f"| {name} | {len(evs)} | {_fmt(max((e.losses_survived or 0 for e in evs), default=0))} | "
                     f"{_fmt(max((e.losses_survived or 0 for e in level), default=None))} | "
                     f"{_fmt(max((100 * e.lateral_authority for e in level), default=None), 3)} | "
                     f"{'-' if top_fa is None else f'{top_fa.design.label}: {top_fa.losses_survived} lost ok, '}"
                     f"{'' if top_fa is None else f'{100 * top_fa.lateral_authority:.3g} %'} |")
    return lines


DEFINITIONS = """\
* **lateral authority**: the smallest force along ±X_B, ±Y_B available at zero moment with the weight held,
  within the rotor limits, / weight (the core's `Capability.lateral_authority`; the actuation verdict is
  *fully actuated* from 5 %).
* **losses survived**: single rotor losses (the rotor stopped) after which a controllable static hover remains at
  some attitude with every other rotor strictly inside its limits (`Capability.rotor_failures_survived`).
* **failure torque margin**: the least, over the survived losses, of the smallest torque about ±X, ±Y, ±Z
  available at the least-tilted hover with the thrust held (`RotorFailure.torque_margin`); 0 when none survived.
  **with margin**: the survived losses whose own torque margin is at least 1 % of m g L (the threshold of the
  recommendation): a loss can be "survived" strictly with a vanishing margin (a hover that cannot hold its
  attitude against any disturbance).
* **hover power**: Σω³ of the least-power level hover command over that of n equal vertical rotors carrying the
  weight (power ∝ ω³ at fixed propeller); 1 for the flat ring.
* **cond E_B**: largest / smallest singular value of the movement matrix (SI units; ∞ below rank 6).
* **zero-moment volume**: volume of `{E_f u : E_τ u = 0, u in box}` (exact vertex enumeration).
* **thrust / weight**: the largest F_z at zero moment and zero lateral force / weight.
* **angles**: cant β (tangential, positive CCW seen from above), dihedral α (radial, positive outward); a
  rotor's tilt from +Z_B is arccos(cos α cos β). Rotors are numbered in ring order (rotor 1 at the first arm
  angle, then CCW), not in PX4 motor order. P = CW (PR = +1), N = CCW.
* **symmetry classes**: designs equal up to a rotation of the ring or a mirror (a mirror reverses every spin and
  cant). Within a class, every frame-free number is the same; the lateral authority and the torque margins
  depend on where X_B points, so each class is reported in the orientation with the most lateral authority.
"""


def render_report(study: DesignStudy, names: Sequence[tuple[DesignEvaluation, str]] | None = None, *,
                  figure: str | None = "pareto.png", heading_level: int = 1, with_title: bool = True) -> str:
    """The Markdown of ``report.md``; headings start at ``heading_level`` (the title) and its parts one level
    deeper; ``with_title=False`` leaves the title out (a paper section)."""
    h = "#" * heading_level
    s = study.search
    names = design_file_names(study) if names is None else names
    v = study.vehicle
    lines: list[str] = []
    if with_title:
        lines += [f"{h} Design search: {s.space.n_rotors}-rotor ring on {v.name}", ""]
    lines += [f"*{SCHEMA}, mrctrl {mrctrl_version()}.* Vehicle: mass {v.mass:.4g} kg, weight {v.weight:.4g} N, "
              f"arm {v.arm_length:g} m, b = {v.thrust_coefficient:.4g} N s², d = {v.drag_coefficient:.4g} N m s², "
              f"rotor speed {float(rad_s_to_rpm(v.omega_min)):.0f}..{float(rad_s_to_rpm(v.omega_max)):.0f} rpm "
              f"(flat thrust-to-weight {v.flat_thrust_to_weight(s.space.n_rotors):.3g}). Every number below is the "
              "core's capability object (`mrctrl.capability.capability`) of the design's airframe file.", ""]
    lines += [f"{h}# Verdict", ""]
    c = study.chosen
    if c is None:
        lines += [f"No design is feasible: {s.message}. Relax the constraints "
                  f"({', '.join(f'{k} = {val}' for k, val in s.constraints.to_dict().items() if val is not None)}).",
                  ""]
    else:
        rel = next(r for e, r in names if e is c)
        lines += [f"**Recommended: {c.design.label}** ({c.method}; [{Path(rel).name}]({rel})): {c.verdict}, "
                  f"survives {c.losses_survived} of {c.design.n} single rotor losses (motors "
                  f"{', '.join(str(m) for m in c.survived_motors) or 'none'}), lateral authority "
                  f"{100 * c.lateral_authority:.3g} % of the weight ({c.lateral_force:.3g} N), hover power "
                  f"{c.hover_power:.4g} × the flat design, largest rotor tilt {c.max_tilt_deg:.3g}°.", "",
                  "Why: among the feasible designs on the Pareto front that are fully actuated (lateral authority at "
                  f"least {100 * s.authority_threshold:g} % of the weight), it survives the most single rotor losses "
                  f"with a torque margin of at least {100 * s.constraints.margin_threshold:g} % of m g L "
                  f"({c.robust_losses} here; least margin {c.failure_torque_margin:.3g} N m); ties go to the most "
                  "losses survived at all, the most lateral authority, then the least hover power.", ""]
        flight = study.flight_of(c)
        if flight is None:
            lines += ["Its losses were not flown here (`mrctrl design` flies them unless `--fly none`): the loss "
                      "count is the analysis' (static hover strictly inside the limits), not a flight.", ""]
        else:
            missing = [m for m in flight["claimed"] if m not in flight["verified"]]
            lines += [f"Flight check: {flight['summary']}." + (
                f" **It is recommended by the analysis, but the loss of motor(s) {missing} did not fly**; see "
                "'Flight verification' below before relying on it." if missing else
                " Every loss the analysis certifies flew (see 'Flight verification')."), ""]
        best_any = s.best_losses()
        fa = [e for e in list(s.feasible) + list(study.refined) if e.full_pose]
        n = s.space.n_rotors
        fa_best = max((e.losses_survived or 0 for e in fa), default=0)
        fa_robust = max((e.robust_losses or 0 for e in fa), default=0)
        lines += [f"Over the {s.n_labelled} designs of the discrete space the most single rotor losses survived is "
                  f"{best_any}/{n} (all designs, also those that cannot hover level), "
                  f"{s.best_losses(feasible_only=True)}/{n} among the feasible ones and "
                  f"{max((e.losses_survived or 0 for e in s.feasible if e.full_pose), default=0)}/{n} among the "
                  f"fully actuated ones; with the refined designs, {fa_best}/{n} fully actuated, {fa_robust}/{n} "
                  f"of them with a torque margin of at least {100 * s.constraints.margin_threshold:g} % of m g L.", ""]
    if study.references:
        lines += ["References, evaluated the same way:", "",
                  "| airframe | verdict | " + _TABLE_HEAD + " |", "|" + "---|" * 11]
        for name, e in study.references:
            lines.append(f"| {name} | {e.verdict} | {_objective_cells(e)} |")
        lines.append("")
    if study.flights:
        lines += flight_section(study, h)
    lines += [f"{h}# Pareto front", "",
              f"Objectives: {', '.join(OBJECTIVES[o].label for o in study.objectives)}. A design is on the front "
              "when no other feasible design is at least as good in every objective and better in one.", "",
              pareto_table(study, names), ""]
    reps = _representatives(study, names)
    for i, (e, _) in enumerate(names):
        if reps[i] != i:
            continue
        twins = [str(j + 1) for j in range(len(names)) if reps[j] == i and j != i]
        lines.append(f"{i + 1}. **{e.design.label}**: {why_on_front(e, study.pareto, study.objectives)}; "
                     f"{e.verdict}; {e.message}" + (f"; equal in every objective: #{', #'.join(twins)}" if twins
                                                    else "") + ".")
    lines.append("")
    if figure:
        cap = ("Lateral authority against the single rotor losses survived (left) and against the hover power "
               "(right); grey: every feasible symmetry class, coloured: the Pareto front, star: recommended, "
               "diamonds: refined.")
        lines += [f"![{cap}]({figure})", "", f"*{cap}*", ""]
    lines += [f"{h}# The space", "",
              f"{s.n_labelled} labelled designs ({s.space.n_rotors} arms at "
              f"{', '.join(f'{x:g}' for x in s.space.chi_deg)}°; "
              f"{len(s.space.spin_orders)} spin orders; cant signs "
              f"{s.space.cant_signs if isinstance(s.space.cant_signs, str) else len(s.space.cant_signs)}; cant "
              f"{', '.join(f'{x:g}' for x in s.space.cant_deg)}°; dihedral "
              f"{', '.join(f'{x:g}' for x in s.space.dihedral_deg)}° ({s.space.combine})"
              f"{'' if s.space.max_tilt_deg is None else f'; max tilt {s.space.max_tilt_deg:g}°'}) fall into "
              f"{len(s.evaluations)} symmetry classes under the ring's {s.group_order} rotations and mirrors; "
              f"{len(s.feasible)} are feasible. The search ran {s.n_capabilities} capability objects and "
              f"{s.n_failure_studies} rotor-failure studies in {s.elapsed_s:.1f} s.", "",
              "Single rotor losses survived, counted over the labelled designs:", ""]
    lines += _histogram_lines(study) + [""]
    lines += ["By spin order:", ""] + _spin_order_lines(study) + [""]
    if study.refinements:
        lines += [f"{h}# Refinement (per-rotor angles)", "",
                  f"The first {study.options.get('refine_starts')} designs of the discrete front (the most losses "
                  "survived first; one per group equal in every objective) were refined in turn for "
                  f"{', '.join(study.options.get('refine', []))} (per-rotor cant and dihedral within "
                  f"{_fmt(study.options.get('refine_max_tilt_deg'))}°, the survived losses and the Pareto objectives "
                  "held): a gradient method (IPOPT, exact derivatives of the symbolic E_B) with the LP quantities "
                  "lifted into the program, every result confirmed by the core.", "",
                  "| start | steps | result | lateral authority [% W] | losses | hover power |",
                  "|---|---|---|---|---|---|"]
        for steps in study.refinements:
            if not steps:
                continue
            st, fin = steps[0].start, steps[-1].best
            desc = ", ".join(f"{r.objective}: {r.status.value}" for r in steps)
            lines.append(f"| {st.design.label} | {desc} | {fin.design.label if fin is not st else 'unchanged'} | "
                         f"{_fmt(100 * st.lateral_authority, 3)} → {_fmt(100 * fin.lateral_authority, 3)} | "
                         f"{st.losses_survived} → {fin.losses_survived} | {_fmt(st.hover_power, 5)} → "
                         f"{_fmt(fin.hover_power, 5)} |")
        lines.append("")
    if study.sensitivity:
        lines += [f"{h}# How the answer changes with the rotor limits", "",
                  "The same discrete search (failure studies of the level-hovering designs) on other vehicles, and "
                  "the recommended design evaluated on them:", "",
                  "| vehicle | most losses survived (feasible) | ... fully actuated | most lateral authority [% W] | "
                  "recommended there | the recommended design here, on that vehicle |", "|---|---|---|---|---|---|"]
        base_fa = max((e.losses_survived or 0 for e in s.feasible if e.full_pose), default=0)
        lines.append(f"| this vehicle | {s.best_losses(feasible_only=True)} | {base_fa} | "
                     f"{_fmt(100 * max((e.lateral_authority for e in s.feasible), default=0.0), 3)} | "
                     f"{'-' if s.chosen is None else s.chosen.design.label} | "
                     f"{'-' if c is None else _short(c)} |")
        for sens in study.sensitivity:
            d = sens.to_dict()
            there = sens.chosen_there
            lines.append(f"| {sens.name} | {d['best_losses_feasible']} | {d['best_losses_fully_actuated']} | "
                         f"{_fmt(100 * d['best_authority'], 3)} | {'-' if there is None else there.design.label} | "
                         f"{'-' if sens.base_chosen is None else _short(sens.base_chosen)} |")
        lines += ["", sensitivity_paragraph(study), ""]
    lines += [f"{h}# Definitions", "", DEFINITIONS]
    return "\n".join(lines)


def _short(e: DesignEvaluation) -> str:
    return (f"{e.losses_survived} lost ok, {100 * e.lateral_authority:.3g} % authority, power "
            f"{e.hover_power:.4g}")


def sensitivity_paragraph(study: DesignStudy) -> str:
    """The sensitivity result in words (how the best counts and the recommendation change)."""
    s = study.search
    base_feasible = s.best_losses(feasible_only=True)
    base_fa = max((e.losses_survived or 0 for e in s.feasible if e.full_pose), default=0)
    parts = []
    for sens in study.sensitivity:
        d = sens.to_dict()
        change_f = d["best_losses_feasible"] - base_feasible
        change_fa = d["best_losses_fully_actuated"] - base_fa
        auth = d["best_authority"] - max((e.lateral_authority for e in s.feasible), default=0.0)
        same = (sens.chosen_there is not None and s.chosen is not None
                and sens.chosen_there.design.key == s.chosen.design.key)
        parts.append(
            f"With the {sens.name}, the most losses survived by a feasible discrete design "
            f"{'rises by ' + str(change_f) if change_f > 0 else 'is unchanged' if change_f == 0 else 'falls'} "
            f"({d['best_losses_feasible']}), by a fully actuated one "
            f"{'rises by ' + str(change_fa) if change_fa > 0 else 'is unchanged' if change_fa == 0 else 'falls'} "
            f"({d['best_losses_fully_actuated']}); the best lateral authority changes by {100 * auth:+.3g} points "
            f"of the weight{' (the idle limit omega >= 0, not omega_max, bounds it)' if abs(auth) < 1e-6 else ''}; "
            f"the discrete recommendation {'stays the same' if same else 'changes'}.")
    return " ".join(parts)
