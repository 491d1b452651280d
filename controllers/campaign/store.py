"""The files of a campaign folder: the spec it belongs to, one verified file per run, the Parquet table.

    DIR/campaign.json        {"schema": 1, "kind": "mrctrl-campaign", "mrctrl_version", "spec": {...}, "runs": N}
    DIR/runs/RUN_KEY.json    one per finished run, written by the client as soon as the run ends
    DIR/results.parquet      one row per run (:data:`COLUMNS`), rebuilt from the verified run files
    DIR/.lock                the advisory lock of the campaign run writing the folder (its process id)

A run file is ``{"schema": 1, "kind": "mrctrl-campaign-run", "mrctrl_version", "run_key", "params_sha256",
"params", "axes", "command", "row", "sha256"}`` in canonical JSON (sorted keys), where ``sha256`` is the hash
of the rest. It is written to a temporary file in ``runs/``, flushed, fsynced and renamed into place, so a
killed campaign leaves either the whole file or none. A run counts as done only if its file parses, has this
schema and kind, names the run's key, carries the run's current params hash (an edited airframe or plant file
changes it) and its checksum verifies; anything else is redone. A run file is opened without following links
or blocking and read up to :data:`MAX_RUN_FILE_BYTES`; an entry there that is not a regular file (a folder, a
link, a pipe, a device) is refused, naming it, and so is a ``runs`` that is not a folder. One ``campaign run``
writes a folder at a time (:func:`folder_lock`).

The table has an explicit pyarrow schema (:func:`table_schema`) and the metadata ``mrctrl.kind``
(``mrctrl-campaign-results``), ``mrctrl.schema`` (1), ``mrctrl.version`` and ``mrctrl.spec`` (the spec as
JSON), so a reader (:func:`analysis.load_campaign`) needs nothing else. It is written to a temporary file and
renamed; it is removed when a campaign starts executing runs and rebuilt when it ends, so it never
describes a campaign other than the one the folder holds.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import json
import os
import secrets
import stat
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from mrctrl.errors import InputError
from mrctrl.output import check_output_folder, document, mrctrl_version, read_document, write_bytes, write_json

from ..tracking import TrackingMetrics
from .spec import CampaignRun, CampaignSpec, canonical_json, sha256, spec_differences

RUNS_DIR = "runs"
MAX_RUN_FILE_BYTES = 16 * 2**20
"""A run file is a few kB; a larger one is read no further and counts as corrupt (the run is redone)."""
SPEC_FILE = "campaign.json"
LOCK_FILE = ".lock"
"""Held (``fcntl.flock``, exclusive) by the ``campaign run`` that writes the folder; it holds that process's id."""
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
@contextlib.contextmanager
def folder_lock(out: str | Path) -> Iterator[Path]:
    """Hold ``out``'s advisory lock (:data:`LOCK_FILE`) while a ``campaign run`` writes it: a second run on the same
    folder is refused naming the process that holds it (two runs used to delete each other's temporary files).
    The folder is checked (as :func:`open_folder` does) and created first. InputError for a folder that cannot be
    written (read-only: ``campaign report`` reads a finished campaign there) or that another run holds."""
    p = Path(out).expanduser()
    if not (p / SPEC_FILE).is_file() and not _only_the_lock(p):
        # a file, under a file, unwritable, or someone else's files (campaign run has no --overwrite: it resumes)
        check_output_folder(p, option="--out", replace_option=None)
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd = os.open(p / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        if exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
            raise InputError(f"--out {str(p)!r} cannot be written ({exc.strerror}): campaign run records its "
                             "progress there; `mrctrl campaign report` reads a finished campaign from a read-only "
                             "folder") from exc
        raise
    try:
        try:
            import fcntl
        except ImportError:  # not POSIX: no advisory locks
            fcntl = None  # type: ignore[assignment]
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "unknown"
                raise InputError(f"--out {str(p)!r} is being written by another campaign run (process {holder}): "
                                 "wait for it to finish, or choose another --out") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        yield p
    finally:
        os.close(fd)  # releases the lock


def _only_the_lock(p: Path) -> bool:
    """``p`` is a folder that holds the lock file and nothing else (a run stopped before it wrote the spec)."""
    return p.is_dir() and not p.is_symlink() and [f.name for f in p.iterdir()] == [LOCK_FILE]


def open_folder(out: str | Path, spec: CampaignSpec, force: bool = False) -> Path:
    """Check ``out`` for ``spec`` and record the spec in it (``campaign.json``); returns the folder.

    Called inside :func:`folder_lock`, which checks the folder and creates it: an empty or new folder is taken, a
    folder with files but no ``campaign.json`` refused. A campaign of another spec is refused naming the
    differences, unless ``force``: then the new spec is adopted, the runs both specs share are kept and the other
    runs' files deleted. Left-over temporary files are removed."""
    p = Path(out).expanduser()
    if (p / SPEC_FILE).is_file():  # (a folder without it was checked by folder_lock, which holds this call)
        old = read_document(p / SPEC_FILE, SPEC_KIND, SPEC_SCHEMA).get("spec", {})
        diffs = spec_differences(old, spec.to_dict())
        if diffs and not force:
            raise InputError(f"--out {str(p)!r} holds a campaign of another spec: " + "; ".join(diffs)
                             + ". Pass --force to adopt the new spec (the runs both share are kept, the others' "
                               "results deleted) or choose another --out")
    runs_dir = p / RUNS_DIR
    if runs_dir.is_symlink() or (runs_dir.exists() and not runs_dir.is_dir()):
        raise InputError(f"--out {str(p)!r}: {str(runs_dir)!r} is not a folder ({_file_kind(runs_dir)}); a campaign "
                         "keeps its run files in a folder there: move it away or choose another --out")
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
    try:  # never follow a link, never block (a FIFO), never read without a bound (/dev/zero)
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        return "missing", None
    except OSError:
        if path.is_symlink() or (path.exists() and not path.is_file()):
            raise _not_a_run_file(path) from None
        return "corrupt", None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise _not_a_run_file(path)
        with os.fdopen(fd, "rb", closefd=False) as fh:
            data = fh.read(MAX_RUN_FILE_BYTES + 1)
    except OSError:
        return "corrupt", None
    finally:
        os.close(fd)
    if len(data) > MAX_RUN_FILE_BYTES:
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


def _file_kind(path: Path) -> str:
    if path.is_symlink():
        return "a symbolic link"
    mode = path.lstat().st_mode
    return ("a folder" if stat.S_ISDIR(mode) else "a named pipe" if stat.S_ISFIFO(mode) else
            "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "a socket" if stat.S_ISSOCK(mode) else
            "a file")


def _not_a_run_file(path: Path) -> InputError:
    return InputError(f"{str(path)!r} is {_file_kind(path)}, not a run file: a campaign's run files are regular "
                      "files; remove it (the run is then redone) or choose another --out")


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
