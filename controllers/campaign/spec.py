"""The campaign spec (:class:`CampaignSpec`, loaded from TOML by :func:`load_spec`) and the runs it expands to
(:class:`CampaignRun`: a :class:`~controllers.tracking.TrackingScenario`, its run key and the ``mrctrl track``
command that reproduces it).

A campaign is the product of its axes (airframes x plants x delays x failures x controllers x trajectories x
gusts x seeds), minus the combinations an ``[[exclude]]`` table names; at most :data:`MAX_RUNS`
(100,000) before the exclusions. Keys (unknown keys are errors naming the entry)::

    name = "gusts"                 # optional label (default: the spec file's name)
    duration = 4.0                 # s, simulated time of every run (default: each trajectory's own)
    seeds = 3                      # a count (seeds 0, 1, 2) or a list of distinct integers >= 0, e.g. [1, 5, 9]
    trajectories = ["figure8"]     # hover, step, circle, figure8, lateral or a reference .csv file (relative to
                                   #   the spec file; mrctrl.tabulated) (default ["figure8"])
    gusts = ["dryden:moderate"]    # wind specs of `mrctrl track --gust` (default ["none"])
    controllers = ["mpc", "lqr"]   # mpc (= mpc:fast), mpc:SOLVER (fast, rti, ipopt, sqp, fatrop), lqr, se3
    plants = ["ideal"]             # ideal, realistic or a plant .toml file (relative to the spec file)
    delays = ["none"]              # none, measured or seconds (default ["none"])
    failures = ["none", "1@2", "3@2:coast"]  # rotor failures: none, or `mrctrl track --fail-rotor` specs
                                   #   (N@T[:off|coast|stuck|efficiency=K]) joined by "+" (default ["none"])
    detection = "oracle"           # oracle: told detection_delay after the failure; detect: the detector decides
    detection_delay = 0.05         # s, the oracle's (default 0)
    observer = true                # the disturbance observer (default true)
    latency_compensation = true    # predict over sensor latency and delay (controllers.latency; default true)
    lost_threshold = 1.0           # m: a larger position error ends the run as tracking_lost (default 1)
    [[airframes]]                  # default: one entry, the paper's Hexa X
    preset = "default"             # a preset name, or:  file = "my_hexa.toml" (relative to the spec file)
    tilt = 20                      # optional, deg (presets and [layout] files)
    scheme = "tangential"          # optional: radial | tangential
    configuration = "inward"       # optional (radial tilt): inward | outward
    label = "tangential 20"        # optional: the value in the table's airframe column (default: its name)
    [[exclude]]                    # optional, repeatable: drop the runs matching every key given
    plant = "realistic"            # axis = value or [values]; axes: airframe, plant, delay, failure,
    delay = "none"                 #   controller, trajectory, gust, seed

Reproducibility: a run's scenario depends only on its axis values (and the spec's scalars): its seed is the
``seeds`` value itself and seeds the turbulence, the plant's dispersion and the sensor noise exactly as
``mrctrl track --seed`` does, so runs that differ only in controller or airframe fly through the same gust
realisation (paired comparisons), and :attr:`CampaignRun.command` run from the spec file's folder gives the same
metrics (``measured`` delays aside: they depend on the machine's speed). The run key is
``run-`` + the first 16 hex digits of the SHA-256 of the canonical JSON of those values (the failure axis and
the detection settings only when they are not the defaults, so the keys of a campaign without failures are those
it had before the axis existed); the params hash adds the content of the airframe and plant files, so an edited
file re-runs its runs.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import shlex
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mrctrl.airframe import Airframe
from mrctrl.airframe_io import airframe_to_dict, resolve_airframe
from mrctrl.errors import InputError, MrctrlError, did_you_mean
from mrctrl.plant import PLANTS, PlantModel, get_plant, parse_delay, parse_fail_rotor
from mrctrl.progress import progress as progress_report
from mrctrl.references import ALIASES
from mrctrl.results import json_safe
from mrctrl.tabulated import load_reference_csv
from mrctrl.tomlfile import read_toml
from mrctrl.wind import parse_wind_spec

from ..mpc.config import SOLVER_NAMES
from ..tracking import TRAJECTORIES, TrackingScenario

if sys.version_info >= (3, 11):
    pass
else:  # pragma: no cover
    pass

SPEC_KEYS: tuple[str, ...] = ("name", "duration", "seeds", "trajectories", "gusts", "controllers", "plants",
                              "delays", "failures", "detection", "detection_delay", "observer",
                              "latency_compensation", "lost_threshold", "airframes", "exclude")
"""The top-level keys of a campaign spec."""
AIRFRAME_KEYS: tuple[str, ...] = ("preset", "file", "tilt", "scheme", "configuration", "label")
"""The keys of an ``[[airframes]]`` entry."""
AXES: tuple[str, ...] = ("airframe", "plant", "delay", "failure", "controller", "trajectory", "gust", "seed")
MAX_RUNS: int = 100_000
"""The most runs one campaign may hold (the product of its axes before exclusions): a campaign of this size takes
days on a workstation; a larger spec is refused when it loads, before anything is expanded (a seed count of
2**63 - 1 used to end in a MemoryError). Split a larger study into several campaigns."""
"""The axes of the product, outermost first (also the table's axis columns and the ``[[exclude]]`` keys)."""
CONTROLLER_NAMES: tuple[str, ...] = ("mpc", *(f"mpc:{s}" for s in SOLVER_NAMES), "lqr", "se3", "lqr+indi",
                                     "se3+indi")
"""The accepted ``controllers`` entries."""


def canonical_json(obj: Any) -> bytes:
    """Strict JSON with sorted keys and no spaces: the bytes every hash of a campaign is taken over."""
    return json.dumps(json_safe(obj), sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def sha256(obj: Any) -> str:
    """SHA-256 (hex) of :func:`canonical_json` of ``obj``."""
    return hashlib.sha256(canonical_json(obj)).hexdigest()


@dataclass(frozen=True)
class AirframeEntry:
    """One ``[[airframes]]`` entry: how it was given (``preset`` or ``file`` as written, relative to the spec's
    folder), the tilt options, its ``label`` and the resolved :class:`~mrctrl.airframe.Airframe`."""

    label: str
    airframe: Airframe = field(repr=False)
    preset: str | None = None
    file: str | None = None
    tilt: float | None = None
    scheme: str | None = None
    configuration: str | None = None

    @property
    def digest(self) -> str:
        """SHA-256 of the resolved airframe's parameters (an edited file changes it)."""
        return sha256(airframe_to_dict(self.airframe))

    def options(self) -> list[str]:
        """The ``mrctrl track`` options that select this airframe."""
        opts = ["--airframe", self.file if self.file is not None else (self.preset or "default")]
        if self.tilt is not None:
            opts += ["--tilt", f"{self.tilt:g}"]
        if self.scheme is not None:
            opts += ["--scheme", self.scheme]
        if self.configuration is not None:
            opts += ["--configuration", self.configuration]
        return opts

    def to_dict(self) -> dict[str, Any]:
        """The entry as written into ``campaign.json`` (with the airframe's digest)."""
        return {"label": self.label, "preset": self.preset, "file": self.file, "tilt": self.tilt,
                "scheme": self.scheme, "configuration": self.configuration, "name": self.airframe.name,
                "sha256": self.digest}


@dataclass(frozen=True)
class PlantEntry:
    """One ``plants`` entry: ``spec`` as written (a built-in name or a file relative to the spec's folder), its
    ``label`` (the plant's name) and the resolved :class:`~mrctrl.plant.PlantModel`."""

    label: str
    spec: str
    plant: PlantModel = field(repr=False)

    @property
    def digest(self) -> str:
        """SHA-256 of the plant's parameters."""
        return sha256(self.plant.to_dict())

    def to_dict(self) -> dict[str, Any]:
        """The entry as written into ``campaign.json``."""
        return {"label": self.label, "spec": self.spec, "sha256": self.digest}


@dataclass(frozen=True)
class CampaignRun:
    """One run of a campaign.

    Attributes
        key: the run key (``run-`` + 16 hex digits, module docstring); index: its position in the product.
        axes: {axis: value} for every name of :data:`AXES` (the airframe and plant by label, the controller as
            ``mpc:SOLVER``, ``lqr`` or ``se3``, the delay as ``none``, ``measured`` or seconds).
        params: everything the result depends on (the axes, the spec's scalars, the file digests);
            params_sha256 its hash.  scenario: the :class:`TrackingScenario`.
        command: the ``mrctrl track`` command that reproduces the run (from the spec file's folder).
    """

    key: str
    index: int
    axes: dict[str, Any]
    params: dict[str, Any]
    params_sha256: str
    scenario: TrackingScenario = field(repr=False)
    command: str

    def describe(self) -> str:
        """A one-line description of the run (its axis values)."""
        return ", ".join(f"{k} {self.axes[k]}" for k in AXES)


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign spec (module docstring); :meth:`runs` expands it. Build it with :func:`load_spec`
    (a TOML file) or :meth:`from_dict` (the same keys as a dict)."""

    name: str
    seeds: tuple[int, ...]
    airframes: tuple[AirframeEntry, ...]
    plants: tuple[PlantEntry, ...]
    delays: tuple[str, ...] = ("none",)
    failures: tuple[str, ...] = ("none",)
    detection: str = "oracle"
    detection_delay: float = 0.0
    controllers: tuple[str, ...] = ("mpc:fast",)
    trajectories: tuple[str, ...] = ("figure8",)
    gusts: tuple[str, ...] = ("none",)
    duration: float | None = None
    observer: bool = True
    lost_threshold: float = 1.0
    latency_compensation: bool = True
    exclude: tuple[tuple[tuple[str, tuple[Any, ...]], ...], ...] = ()
    base_dir: Path = field(default=Path("."), compare=False)

    @classmethod
    def from_dict(cls, data: dict[str, Any], base_dir: str | Path = ".", source: str = "campaign spec",
                  name: str | None = None) -> CampaignSpec:
        """Validate ``data`` (the TOML keys) into a spec; files are relative to ``base_dir``. InputError naming
        ``source`` and the entry (``gusts[1]``, ``airframes[0].file``, ...) for anything wrong."""
        return _from_dict(data, Path(base_dir), source, name)

    def axis_values(self) -> dict[str, tuple[Any, ...]]:
        """{axis: values} in product order (airframes and plants by label)."""
        return {"airframe": tuple(a.label for a in self.airframes), "plant": tuple(p.label for p in self.plants),
                "delay": self.delays, "failure": self.failures, "controller": self.controllers,
                "trajectory": self.trajectories, "gust": self.gusts, "seed": self.seeds}

    def to_dict(self) -> dict[str, Any]:
        """The normalised spec (what ``campaign.json`` stores and :func:`spec_differences` compares)."""
        return json_safe({
            "name": self.name, "duration": self.duration, "seeds": list(self.seeds),
            "trajectories": list(self.trajectories), "gusts": list(self.gusts), "controllers": list(self.controllers),
            "plants": [p.to_dict() for p in self.plants], "delays": list(self.delays), "observer": self.observer,
            "latency_compensation": self.latency_compensation, "lost_threshold": self.lost_threshold,
            "airframes": [a.to_dict() for a in self.airframes],
            "exclude": [{k: list(v) for k, v in entry} for entry in self.exclude],
            # the failure keys only when set, so that the folder of a campaign from before them still resumes
            **({"failures": list(self.failures)} if self.failures != ("none",) else {}),
            **({"detection": self.detection} if self.detection != "oracle" else {}),
            **({"detection_delay": self.detection_delay} if self.detection_delay != 0.0 else {})})

    def _excluded(self, axes: dict[str, Any]) -> bool:
        return any(all(axes[k] in values for k, values in entry) for entry in self.exclude)

    def runs(self, progress: bool = False) -> list[CampaignRun]:
        """Every run of the campaign in product order (:data:`AXES`, outermost first). Expanded once per spec
        object (about 0.3 ms per run: each run's scenario is built and validated), then kept; ``progress``: a
        report on stderr when that takes longer than 2 s (:func:`mrctrl.progress.progress`)."""
        kept = self.__dict__.get("_runs")
        if kept is None:
            kept = tuple(self._expand(progress))
            object.__setattr__(self, "_runs", kept)  # not a field: equality and to_dict are unchanged
        return list(kept)

    def _expand(self, progress: bool) -> list[CampaignRun]:
        runs: list[CampaignRun] = []
        af_by = {a.label: a for a in self.airframes}
        plant_by = {p.label: p for p in self.plants}
        values = self.axis_values()
        total = math.prod(len(values[a]) for a in AXES)
        with progress_report(total, "expanding the campaign", enabled=progress, unit="run") as bar:
            for combo in itertools.product(*(values[a] for a in AXES)):
                bar.update()
                axes = dict(zip(AXES, combo, strict=True))
                if self._excluded(axes):
                    continue
                runs.append(self._run(len(runs), axes, af_by[axes["airframe"]], plant_by[axes["plant"]]))
        return runs

    def _run(self, index: int, axes: dict[str, Any], af: AirframeEntry, plant: PlantEntry) -> CampaignRun:
        identity = {**axes, "duration": self.duration, "observer": self.observer,
                    "lost_threshold": self.lost_threshold, "latency_compensation": self.latency_compensation}
        if axes["failure"] == "none":
            del identity["failure"]  # the keys of a campaign without failures do not change with the axis
        elif self.detection == "oracle":
            identity["detection_delay"] = self.detection_delay
        if self.detection != "oracle":
            identity["detection"] = self.detection
        key = "run-" + sha256(identity)[:16]
        params = {**identity, "airframe_sha256": af.digest, "plant_sha256": plant.digest}
        trajectory = axes["trajectory"]
        if trajectory.lower().endswith(".csv"):  # a reference file: its content is part of what the run depends on
            path = self.base_dir / trajectory
            params["trajectory_sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()
            trajectory = str(path)
        ctrl, _, solver = axes["controller"].partition(":")
        scenario = TrackingScenario(trajectory=trajectory, gust=axes["gust"], seed=axes["seed"],
                                    controller=ctrl, solver=solver or "fast", airframe=af.airframe,
                                    duration=self.duration, observer=self.observer, plant=plant.plant,
                                    delay=axes["delay"], lost_threshold=self.lost_threshold,
                                    latency_compensation=self.latency_compensation,
                                    failures=failure_events(axes["failure"], self.detection_delay),
                                    failure_detection=self.detection)
        argv = ["mrctrl", "track", "--trajectory", axes["trajectory"], "--gust", axes["gust"], "--seed",
                str(axes["seed"]), "--controller", ctrl]
        if solver:
            argv += ["--solver", solver]
        argv += af.options()
        if self.duration is not None:
            argv += ["--duration", f"{self.duration:g}"]
        argv += ["--plant", plant.spec, "--delay", axes["delay"]]
        for ev in failure_events(axes["failure"], self.detection_delay):
            argv += ["--fail-rotor", ev.describe()]
        if self.detection == "detect":
            argv += ["--detection-delay", "detect"]
        elif axes["failure"] != "none":
            argv += ["--detection-delay", f"{self.detection_delay:g}"]
        if not self.observer:
            argv.append("--no-observer")
        if not self.latency_compensation:
            argv.append("--no-latency-compensation")
        if self.lost_threshold != 1.0:
            argv += ["--lost-threshold", f"{self.lost_threshold:g}"]
        argv += ["--quiet", "--out", key]
        return CampaignRun(key, index, dict(axes), params, sha256(params), scenario, shlex.join(argv))


def failure_events(value: str, detection_delay: float) -> tuple[Any, ...]:
    """The :class:`~mrctrl.plant.RotorFailureEvent` s of a ``failures`` value (``none`` or specs joined by ``+``)."""
    if value == "none":
        return ()
    return tuple(parse_fail_rotor(part, None, detection_delay) for part in value.split("+"))


def load_spec(path: str | Path, progress: bool = False) -> CampaignSpec:
    """Read a campaign spec TOML file (module docstring); InputError naming the file and the entry. Every run is
    expanded (and its scenario validated) now, with ``progress`` on stderr for a long expansion."""
    p = Path(path)
    data = read_toml(p, "campaign spec")
    return _from_dict(data, p.resolve().parent, str(p), p.stem, progress)


def spec_differences(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """What differs between two :meth:`CampaignSpec.to_dict` forms, one phrase per key (``name`` ignored)."""
    out = []
    for key in sorted(set(old) | set(new)):
        if key == "name" or old.get(key) == new.get(key):
            continue
        a, b = old.get(key), new.get(key)
        if key in ("airframes", "plants") and isinstance(a, list) and isinstance(b, list):
            la, lb = [e.get("label") for e in a], [e.get("label") for e in b]
            if la != lb:
                out.append(f"{key} {la} -> {lb}")
            else:
                for i, (ea, eb) in enumerate(zip(a, b, strict=True)):
                    for k in sorted(set(ea) | set(eb)):
                        if ea.get(k) != eb.get(k):
                            what = "content changed" if k == "sha256" else f"{ea.get(k)!r} -> {eb.get(k)!r}"
                            out.append(f"{key}[{i}] ({la[i]}).{k}: {what}")
            continue
        out.append(f"{key}: {json.dumps(a)} -> {json.dumps(b)}")
    return out


# ---------------------------------------------------------------------------------------------- validation
def _error(source: str, entry: str, message: str) -> InputError:
    return InputError(f"{source}: {entry}: {message}")


def _list(source: str, data: dict[str, Any], key: str, default: list[Any]) -> list[Any]:
    value = data.get(key, default)
    if not isinstance(value, list) or not value:
        raise _error(source, key, f"must be a non-empty list, got {value!r}")
    return value


def _string(source: str, entry: str, value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise _error(source, entry, f"must be a non-empty string, got {value!r}")
    return value.strip()


def _unique(source: str, key: str, values: list[Any]) -> None:
    seen: set[Any] = set()
    for i, v in enumerate(values):
        if v in seen:
            raise _error(source, f"{key}[{i}]", f"{v!r} is listed twice")
        seen.add(v)


def _seeds(source: str, value: Any) -> tuple[int, ...]:
    if isinstance(value, bool):
        raise _error(source, "seeds", f"must be a count or a list of integers >= 0, got {value!r}")
    if isinstance(value, int):
        if value < 1:
            raise _error(source, "seeds", f"a count must be >= 1, got {value!r}")
        if value > MAX_RUNS:
            raise _error(source, "seeds", f"{value} seeds is more than the {MAX_RUNS} runs a campaign may hold")
        return tuple(range(value))
    if isinstance(value, list) and len(value) > MAX_RUNS:
        raise _error(source, "seeds", f"{len(value)} seeds is more than the {MAX_RUNS} runs a campaign may hold")
    if not isinstance(value, list) or not value:
        raise _error(source, "seeds", f"must be a count or a non-empty list of integers >= 0, got {value!r}")
    for i, s in enumerate(value):
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise _error(source, f"seeds[{i}]", f"must be an integer >= 0, got {s!r}")
    _unique(source, "seeds", value)
    return tuple(value)


def _controller(source: str, entry: str, value: Any) -> str:
    text = _string(source, entry, value).lower()
    if text not in CONTROLLER_NAMES:
        raise _error(source, entry, f"unknown controller {value!r}{did_you_mean(text, CONTROLLER_NAMES)}; choose "
                                    f"from {', '.join(CONTROLLER_NAMES)}")
    return "mpc:fast" if text == "mpc" else text


def _trajectory(source: str, entry: str, value: Any, base: Path | None = None) -> str:
    text = _string(source, entry, value)
    text = ALIASES.get(text, text)
    if text.lower().endswith(".csv") and base is not None:  # a reference file, relative to the spec's folder
        try:
            load_reference_csv(base / text)
        except MrctrlError as exc:
            raise _error(source, entry, str(exc)) from exc
        return text
    if text not in TRAJECTORIES:
        raise _error(source, entry, f"unknown trajectory {value!r}{did_you_mean(text, TRAJECTORIES)}; choose from "
                                    f"{', '.join(TRAJECTORIES)}")
    return text


def _gust(source: str, entry: str, value: Any) -> str:
    text = _string(source, entry, value)
    try:
        parse_wind_spec(text, 0)
    except MrctrlError as exc:
        raise _error(source, entry, f"{value!r}: {exc}") from exc
    return text


def _delay(source: str, entry: str, value: Any) -> str:
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        raise _error(source, entry, f"must be 'none', 'measured' or seconds >= 0, got {value!r}")
    try:
        return parse_delay(value).describe()
    except MrctrlError as exc:
        raise _error(source, entry, str(exc)) from exc


def _failure(source: str, entry: str, value: Any) -> str:
    text = _string(source, entry, value)
    if text.lower() == "none":
        return "none"
    try:
        events = [parse_fail_rotor(part) for part in text.split("+")]
    except MrctrlError as exc:
        raise _error(source, entry, str(exc)) from exc
    motors = [ev.motor for ev in events]
    if len(set(motors)) != len(motors):
        raise _error(source, entry, f"{value!r} fails motor(s) {sorted({m for m in motors if motors.count(m) > 1})} "
                                    "twice")
    return "+".join(ev.describe() for ev in sorted(events, key=lambda e: (e.time, e.motor)))


def _plant(source: str, entry: str, value: Any, base: Path) -> PlantEntry:
    text = _string(source, entry, value)
    if text in PLANTS:
        return PlantEntry(text, text, PLANTS[text])
    path = base / text
    if not path.is_file():
        raise _error(source, entry, f"{value!r} is neither a built-in plant ({', '.join(PLANTS)}) nor a file "
                                    f"(looked for {str(path)!r})")
    try:
        plant = get_plant(str(path))
    except MrctrlError as exc:
        raise _error(source, entry, str(exc)) from exc
    return PlantEntry(plant.name, text, plant)


def _airframe(source: str, i: int, value: Any, base: Path) -> AirframeEntry:
    entry = f"airframes[{i}]"
    if not isinstance(value, dict):
        raise _error(source, entry, f"must be a table (preset = ... or file = ...), got {value!r}")
    unknown = sorted(set(value) - set(AIRFRAME_KEYS))
    if unknown:
        raise _error(source, entry, f"unknown key(s) {unknown}{did_you_mean(unknown[0], AIRFRAME_KEYS)}; allowed: "
                                    f"{', '.join(AIRFRAME_KEYS)}")
    if "preset" in value and "file" in value:
        raise _error(source, entry, "give preset or file, not both")
    preset = _string(source, f"{entry}.preset", value["preset"]) if "preset" in value else None
    file = _string(source, f"{entry}.file", value["file"]) if "file" in value else None
    tilt = None
    if "tilt" in value:
        t = value["tilt"]
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
            raise _error(source, f"{entry}.tilt", f"must be a number of degrees, got {t!r}")
        tilt = float(t)
    scheme = value.get("scheme")
    if scheme is not None and scheme not in ("radial", "tangential"):
        raise _error(source, f"{entry}.scheme", f"must be 'radial' or 'tangential', got {scheme!r}")
    configuration = value.get("configuration")
    if configuration is not None and configuration not in ("inward", "outward"):
        raise _error(source, f"{entry}.configuration", f"must be 'inward' or 'outward', got {configuration!r}")
    if file is not None:
        path = base / file
        if not path.is_file():
            raise _error(source, f"{entry}.file", f"{file!r}: no such file (looked for {str(path)!r})")
        spec = str(path)
    else:
        preset = preset or "default"
        spec = preset
    try:
        af = resolve_airframe(spec, tilt, scheme, configuration)
    except MrctrlError as exc:
        raise _error(source, entry, str(exc)) from exc
    label = _string(source, f"{entry}.label", value["label"]) if "label" in value else af.name
    return AirframeEntry(label, af, preset, file, tilt, scheme, configuration)


def _exclude(source: str, value: Any, axis_values: dict[str, tuple[Any, ...]],
             normalise: dict[str, Any]) -> tuple[tuple[tuple[str, tuple[Any, ...]], ...], ...]:
    if not isinstance(value, list):
        raise _error(source, "exclude", f"must be a list of tables ([[exclude]]), got {value!r}")
    out = []
    for i, table in enumerate(value):
        entry = f"exclude[{i}]"
        if not isinstance(table, dict) or not table:
            raise _error(source, entry, f"must be a non-empty table of axis = value(s), got {table!r}")
        unknown = sorted(set(table) - set(AXES))
        if unknown:
            raise _error(source, entry, f"unknown axis(es) {unknown}{did_you_mean(unknown[0], AXES)}; axes: "
                                        f"{', '.join(AXES)}")
        items = []
        for axis in AXES:
            if axis not in table:
                continue
            raw = table[axis] if isinstance(table[axis], list) else [table[axis]]
            if not raw:
                raise _error(source, f"{entry}.{axis}", "is an empty list: give a value or a list of values")
            vals = []
            for v in raw:
                nv = normalise[axis](f"{entry}.{axis}", v)
                if nv not in axis_values[axis]:
                    raise _error(source, f"{entry}.{axis}", f"{v!r} is not among the campaign's {axis} values "
                                                            f"{list(axis_values[axis])}")
                if nv in vals:
                    raise _error(source, f"{entry}.{axis}", f"{v!r} is listed twice")
                vals.append(nv)
            items.append((axis, tuple(vals)))
        out.append(tuple(items))
    return tuple(out)


def _from_dict(data: Any, base: Path, source: str, default_name: str | None, progress: bool = False) -> CampaignSpec:
    if not isinstance(data, dict):
        raise InputError(f"{source}: a campaign spec is a table of keys, got {type(data).__name__}")
    unknown = sorted(set(data) - set(SPEC_KEYS))
    if unknown:
        raise InputError(f"{source}: unknown key(s) {unknown}{did_you_mean(unknown[0], SPEC_KEYS)}; allowed: "
                         f"{', '.join(SPEC_KEYS)}")
    if "seeds" not in data:
        raise _error(source, "seeds", "missing: give a count (seeds = 10) or a list (seeds = [1, 5, 9])")
    name = _string(source, "name", data["name"]) if "name" in data else (default_name or "campaign")
    duration = data.get("duration")
    if duration is not None:
        if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not math.isfinite(duration) \
                or duration <= 0:
            raise _error(source, "duration", f"must be a number of seconds > 0, got {duration!r}")
        duration = float(duration)
    observer = data.get("observer", True)
    if not isinstance(observer, bool):
        raise _error(source, "observer", f"must be true or false, got {observer!r}")
    compensate = data.get("latency_compensation", True)
    if not isinstance(compensate, bool):
        raise _error(source, "latency_compensation", f"must be true or false, got {compensate!r}")
    lost = data.get("lost_threshold", 1.0)
    if isinstance(lost, bool) or not isinstance(lost, (int, float)) or not math.isfinite(lost) or lost <= 0:
        raise _error(source, "lost_threshold", f"must be a distance in metres > 0, got {lost!r}")
    seeds = _seeds(source, data["seeds"])

    def each(key: str, default: list[Any], fn: Any) -> tuple[Any, ...]:
        values = [fn(source, f"{key}[{i}]", v) for i, v in enumerate(_list(source, data, key, default))]
        _unique(source, key, values)
        return tuple(values)

    trajectories = each("trajectories", ["figure8"], lambda s, e, v: _trajectory(s, e, v, base))
    gusts = each("gusts", ["none"], _gust)
    controllers = each("controllers", ["mpc"], _controller)
    delays = each("delays", ["none"], _delay)
    failures = each("failures", ["none"], _failure)
    detection = data.get("detection", "oracle")
    if detection not in ("oracle", "detect"):
        raise _error(source, "detection", f"must be 'oracle' or 'detect', got {detection!r}")
    detection_delay = data.get("detection_delay", 0.0)
    if isinstance(detection_delay, bool) or not isinstance(detection_delay, (int, float)) or \
            not math.isfinite(detection_delay) or detection_delay < 0:
        raise _error(source, "detection_delay", f"must be a number of seconds >= 0, got {detection_delay!r}")
    plants = tuple(_plant(source, f"plants[{i}]", v, base)
                   for i, v in enumerate(_list(source, data, "plants", ["ideal"])))
    _unique(source, "plants", [p.label for p in plants])
    raw_afs = data.get("airframes", [{"preset": "default"}])
    if not isinstance(raw_afs, list) or not raw_afs:
        raise _error(source, "airframes", f"must be a non-empty list of tables ([[airframes]]), got {raw_afs!r}")
    afs = tuple(_airframe(source, i, v, base) for i, v in enumerate(raw_afs))
    labels = [a.label for a in afs]
    for i, label in enumerate(labels):
        if labels.index(label) != i:
            raise _error(source, f"airframes[{i}]", f"label {label!r} is also airframes[{labels.index(label)}]'s: "
                                                    "give one of them a label")
    axis_values = {"airframe": tuple(labels), "plant": tuple(p.label for p in plants), "delay": delays,
                   "failure": failures, "controller": controllers, "trajectory": trajectories, "gust": gusts,
                   "seed": seeds}

    def same(entry: str, v: Any) -> Any:
        return v

    def seed(entry: str, v: Any) -> Any:  # True == 1 and 1.0 == 1 in Python: an exclusion names a seed exactly
        if isinstance(v, bool) or not isinstance(v, int):
            raise _error(source, entry, f"a seed is an integer >= 0, got {v!r}")
        return v

    normalise = {"airframe": same, "plant": same, "seed": seed, "gust": lambda e, v: _string(source, e, v),
                 "delay": lambda e, v: _delay(source, e, v), "failure": lambda e, v: _failure(source, e, v),
                 "controller": lambda e, v: _controller(source, e, v),
                 "trajectory": lambda e, v: _trajectory(source, e, v, base)}
    total = math.prod(len(v) for v in axis_values.values())
    if total > MAX_RUNS:
        sizes = " x ".join(f"{len(v)} {axis}" for axis, v in axis_values.items() if len(v) > 1)
        raise _error(source, "seeds", f"the axes make {total} runs ({sizes}), more than the {MAX_RUNS} a campaign may "
                                      "hold: split the study into several campaigns")
    exclude = _exclude(source, data.get("exclude", []), axis_values, normalise)
    spec = CampaignSpec(name=name, seeds=seeds, airframes=afs, plants=plants, delays=delays, failures=failures,
                        detection=detection, detection_delay=float(detection_delay), controllers=controllers,
                        trajectories=trajectories, gusts=gusts, duration=duration, observer=observer,
                        latency_compensation=compensate,
                        lost_threshold=float(lost), exclude=exclude, base_dir=base)
    try:  # every run's scenario is built (validated) now, not when the run starts
        runs = spec.runs(progress)
    except InputError as exc:
        entry = next((key for field, key in (("duration", "duration"), ("delay", "delays"), ("failures", "failures"))
                      if f"TrackingScenario.{field}" in str(exc)), "runs")
        raise _error(source, entry, f"a run of this campaign would be refused: {exc}") from exc
    if not runs:
        raise _error(source, "exclude", "excludes every run of the campaign")
    return spec

