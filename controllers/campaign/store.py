"""The files of a campaign folder: the spec it belongs to, one verified file per run, the Parquet table.

    DIR/campaign.json        {"schema": 1, "kind": "mrctrl-campaign", "mrctrl_version", "spec": {...}, "runs": N}
    DIR/runs/RUN_KEY.json    one per finished run, written by the client as soon as the run ends
    DIR/results.parquet      one row per run (:data:`COLUMNS`), rebuilt from the verified run files

A run file is ``{"schema": 1, "kind": "mrctrl-campaign-run", "mrctrl_version", "run_key", "params_sha256",
"params", "axes", "command", "row", "sha256"}`` in canonical JSON (sorted keys), where ``sha256`` is the hash
of the rest. It is written to a temporary file in ``runs/``, flushed, fsynced and renamed into place, so a
killed campaign leaves either the whole file or none. A run counts as done only if its file parses, has this
schema and kind, names the run's key, carries the run's current params hash (an edited airframe or plant file
changes it) and its checksum verifies; anything else is redone.

The table has an explicit pyarrow schema (:func:`table_schema`) and the metadata ``mrctrl.kind``
(``mrctrl-campaign-results``), ``mrctrl.schema`` (1), ``mrctrl.version`` and ``mrctrl.spec`` (the spec as
JSON), so a reader (:func:`analysis.load_campaign`) needs nothing else. It is written to a temporary file and
renamed; it is removed when a campaign starts executing runs and rebuilt when it ends, so it never
describes a campaign other than the one the folder holds.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import secrets
from pathlib import Path
from typing import Any

from mrctrl.errors import InputError
from mrctrl.output import check_output_folder, document, mrctrl_version, read_document, write_bytes, write_json

from ..tracking import TrackingMetrics
from .spec import CampaignRun, CampaignSpec, canonical_json, sha256, spec_differences

RUNS_DIR = "runs"
SPEC_FILE = "campaign.json"
RESULTS_FILE = "results.parquet"
SPEC_KIND, SPEC_SCHEMA = "mrctrl-campaign", 1
RUN_KIND, RUN_SCHEMA = "mrctrl-campaign-run", 1
TABLE_KIND, TABLE_SCHEMA = "mrctrl-campaign-results", 1

_ARROW = {"float": "float64", "float | None": "float64", "int": "int64", "bool": "bool", "str": "string"}
METRIC_COLUMNS: tuple[tuple[str, str], ...] = tuple(
    (f.name, _ARROW[str(f.type)]) for f in dataclasses.fields(TrackingMetrics))
"""Every :class:`~controllers.tracking.TrackingMetrics` field with its column type (null for a run without
metrics)."""
COLUMNS: tuple[tuple[str, str], ...] = (
    ("index", "int64"), ("run_key", "string"),
    ("airframe", "string"), ("plant", "string"), ("delay", "string"), ("failure", "string"), ("controller", "string"),
    ("trajectory", "string"), ("gust", "string"), ("seed", "int64"),
    ("airframe_name", "string"), ("tilt_deg", "float64"), ("scheme", "string"), ("requested_duration", "float64"),
    ("status", "string"), ("severity", "string"),
    *METRIC_COLUMNS,
    ("wall_time", "float64"), ("worker", "string"), ("mrctrl_version", "string"), ("error", "string"),
    ("command", "string"),
)
"""The table's columns and pyarrow types: the run's index in the product and key, its axis values, the
airframe's name, tilt [deg] and scheme, the requested duration [s] (null: the trajectory's own), the run's
``status`` (``ok``, ``error``: it raised, ``worker_died``), the outcome's ``severity``, every metric (units in
:data:`controllers.tracking.METRIC_UNITS`; ``duration`` is the simulated time actually flown), the run's
wall time [s] on its worker, the worker (host:pid), the mrctrl version that ran it, the error text of a run
that raised, and the ``mrctrl track`` command that reproduces it (run from the spec file's folder)."""


def table_schema(metadata: dict[str, str] | None = None) -> Any:
    """The pyarrow schema of ``results.parquet`` (:data:`COLUMNS`)."""
    import pyarrow as pa

    types = {"float64": pa.float64(), "int64": pa.int64(), "bool": pa.bool_(), "string": pa.string()}
    return pa.schema([pa.field(name, types[t]) for name, t in COLUMNS], metadata=metadata)


# ---------------------------------------------------------------------------------------------- the folder
def open_folder(out: str | Path, spec: CampaignSpec, force: bool = False) -> Path:
    """Check ``out`` for ``spec`` and record the spec in it (``campaign.json``); returns the folder.

    An empty or new folder is taken; a folder with files but no ``campaign.json`` is refused; a campaign of
    another spec is refused naming the differences, unless ``force``: then the new spec is adopted, the runs
    both specs share are kept and the other runs' files deleted. Left-over temporary files are removed."""
    p = Path(out).expanduser()
    if not (p / SPEC_FILE).is_file():
        check_output_folder(p, option="--out")  # a file, under a file, unwritable, or someone else's files
    else:
        old = read_document(p / SPEC_FILE, SPEC_KIND, SPEC_SCHEMA).get("spec", {})
        diffs = spec_differences(old, spec.to_dict())
        if diffs and not force:
            raise InputError(f"--out {str(p)!r} holds a campaign of another spec: " + "; ".join(diffs)
                             + ". Pass --force to adopt the new spec (the runs both share are kept, the others' "
                               "results deleted) or choose another --out")
    runs_dir = p / RUNS_DIR
    runs_dir.mkdir(parents=True, exist_ok=True)
    for stale in runs_dir.glob(".*.tmp"):
        with contextlib.suppress(OSError):
            stale.unlink()
    keys = {r.key for r in spec.runs()}
    if force:
        for f in runs_dir.glob("run-*.json"):
            if f.stem not in keys:
                f.unlink()
    write_json(p / SPEC_FILE, document(SPEC_KIND, SPEC_SCHEMA, spec=spec.to_dict(), runs=len(keys)))
    return p


# ---------------------------------------------------------------------------------------------- run files
def run_path(out: Path, key: str) -> Path:
    """The run file of ``key``."""
    return Path(out) / RUNS_DIR / f"{key}.json"


def write_run(out: Path, run: CampaignRun, row: dict[str, Any]) -> Path:
    """Write ``row`` as the run's file atomically (temporary file, fsync, rename); returns its path."""
    doc = {"schema": RUN_SCHEMA, "kind": RUN_KIND, "mrctrl_version": mrctrl_version(), "run_key": run.key,
           "params_sha256": run.params_sha256, "params": run.params, "axes": run.axes, "command": run.command,
           "row": row}
    doc["sha256"] = sha256(doc)
    return write_bytes(run_path(out, run.key), canonical_json(doc))


def read_run(out: Path, run: CampaignRun) -> tuple[str, dict[str, Any] | None]:
    """(state, row) of the run's file: ``("ok", row)``, ``("missing", None)``, ``("corrupt", None)`` (does not
    parse, wrong schema, kind or key, checksum mismatch: truncated or edited) or ``("stale", None)`` (a valid
    file of other params: an airframe or plant file changed)."""
    path = run_path(out, run.key)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return "missing", None
    except OSError:
        return "corrupt", None
    try:
        doc = json.loads(data)
        checksum = doc.pop("sha256")
        valid = (doc.get("schema") == RUN_SCHEMA and doc.get("kind") == RUN_KIND and doc.get("run_key") == run.key
                 and isinstance(doc.get("row"), dict) and sha256(doc) == checksum)
    except (ValueError, TypeError, AttributeError, KeyError, InputError):
        return "corrupt", None
    if not valid:
        return "corrupt", None
    if doc.get("params_sha256") != run.params_sha256:
        return "stale", None
    return "ok", doc["row"]


# ---------------------------------------------------------------------------------------------- the table
def table_rows(spec: CampaignSpec, runs: list[CampaignRun], rows: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """The table's rows (:data:`COLUMNS`) of the runs that have a row, in product order."""
    afs = {a.label: a.airframe for a in spec.airframes}
    names = [name for name, _ in COLUMNS]
    out = []
    for run in runs:
        row = rows.get(run.key)
        if row is None:
            continue
        af = afs[run.axes["airframe"]]
        full = {**row, "index": run.index, "run_key": run.key, **run.axes, "airframe_name": af.name,
                "tilt_deg": af.tilt_deg, "scheme": None if af.layout is None else af.layout.scheme,
                "requested_duration": spec.duration, "command": run.command}
        out.append({n: full.get(n) for n in names})
    return out


def write_table(out: Path, spec: CampaignSpec, runs: list[CampaignRun], rows: dict[str, dict[str, Any]]) -> Path:
    """Rebuild ``results.parquet`` from ``rows`` ({run key: row}) atomically; returns its path."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    metadata = {"mrctrl.kind": TABLE_KIND, "mrctrl.schema": str(TABLE_SCHEMA), "mrctrl.version": mrctrl_version(),
                "mrctrl.spec": json.dumps(spec.to_dict(), sort_keys=True)}
    table = pa.Table.from_pylist(table_rows(spec, runs, rows), schema=table_schema(metadata))
    path = Path(out) / RESULTS_FILE
    tmp = path.parent / f".{RESULTS_FILE}.{os.getpid()}-{secrets.token_hex(3)}.tmp"
    try:
        pq.write_table(table, tmp)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def remove_table(out: Path) -> None:
    """Delete ``results.parquet`` (before runs execute: a table never describes another state)."""
    with contextlib.suppress(FileNotFoundError):
        (Path(out) / RESULTS_FILE).unlink()
