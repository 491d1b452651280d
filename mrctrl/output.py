"""Outputs a user keeps: checked before the work starts, written atomically, with a schema version.

A command that writes a folder of results (``mrctrl track``, ``simulate``, ``report``, ``paper``, ...) uses
:class:`RunFolder`:

* :func:`check_output_folder` runs *before* the work: a path that is a file, lies under a file, cannot be
  created or written, or is a non-empty folder (unless ``overwrite`` and the folder holds an earlier mrctrl
  run) is refused with an :class:`~mrctrl.errors.InputError` naming it -- no result is computed and then
  lost;
* every file is written into a private staging folder next to the target (``.NAME.partial-*``), then
  ``manifest.json`` is written last (:data:`MANIFEST`: schema, kind, mrctrl version, command, every file with
  its size and SHA-256), and the staging folder is renamed into place. A run that is killed leaves the target
  untouched (and a ``.partial`` folder that names itself); a re-run with ``--overwrite`` replaces the whole
  folder, so no stale file of an earlier run survives next to new ones.

Single files (``summary.json`` inside the folder, airframe files, ...) are written with :func:`write_text` /
:func:`write_json` (temporary file in the same folder, then ``os.replace``). JSON documents carry
``{"schema": N, "kind": ..., "mrctrl_version": ...}`` (:func:`document`); loaders check them with
:func:`read_document`.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import os
import secrets
import shutil
import sys
from pathlib import Path
from typing import Any

from .errors import InputError
from .results import json_safe
from .version import mrctrl_version

MANIFEST = "manifest.json"
"""The file written last into every run folder: its presence means the folder is complete."""
MANIFEST_SCHEMA = 1


def document(kind: str, schema: int, **content: Any) -> dict[str, Any]:
    """A JSON document with its header: ``{"schema", "kind", "mrctrl_version", **content}`` (strict JSON)."""
    return json_safe({"schema": int(schema), "kind": kind, "mrctrl_version": mrctrl_version(), **content})


def read_document(path: str | Path, kind: str, schema: int) -> dict[str, Any]:
    """Load a JSON document written by :func:`document`; InputError naming the file when it is missing,
    not JSON, of another kind, or of a newer schema than this mrctrl reads."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(f"cannot read {str(p)!r}: {exc.strerror or exc}") from exc
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{str(p)!r} is not a JSON document: {exc}") from exc
    if not isinstance(data, dict) or data.get("kind") != kind:
        found = data.get("kind") if isinstance(data, dict) else type(data).__name__
        raise InputError(f"{str(p)!r} is not an mrctrl {kind!r} document (kind {found!r})")
    got = data.get("schema")
    if not isinstance(got, int) or isinstance(got, bool) or got > schema or got < 1:
        raise InputError(f"{str(p)!r}: schema {got!r} of {kind!r} is not readable by this mrctrl "
                         f"(reads schema <= {schema}; written by mrctrl {data.get('mrctrl_version')!r})")
    return data


def _staging(path: Path) -> Path:
    return path.parent / f".{path.name}.partial-{os.getpid()}-{secrets.token_hex(3)}"


def write_bytes(path: str | Path, data: bytes, *, mode: int | None = None) -> Path:
    """Write ``data`` to ``path`` atomically: a unique temporary file beside it (created exclusively, mode 0o666
    minus the umask, or ``mode``), flushed to disk, then ``os.replace``; nothing is left behind on failure.
    The one atomic writer of the files mrctrl keeps (results, reports, exports, the compiled-code cache)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.parent / f".{p.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o666)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        if mode is not None:
            os.chmod(tmp, mode)
        os.replace(tmp, p)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return p


def write_text(path: str | Path, text: str, *, mode: int | None = None) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`write_bytes`)."""
    return write_bytes(path, text.encode("utf-8"), mode=mode)


def save_figure(fig: Any, path: str | Path, **savefig_kwargs: Any) -> Path:
    """Save a matplotlib figure atomically (a temporary file with the same suffix, then ``os.replace``)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.parent / f".{p.stem}.tmp-{os.getpid()}-{secrets.token_hex(3)}{p.suffix or '.png'}"
    try:
        fig.savefig(tmp, **savefig_kwargs)
        os.replace(tmp, p)
    finally:
        if tmp.exists():
            tmp.unlink()
    return p


def write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` as strict JSON (NaN and infinities as null), atomically."""
    return write_text(path, json.dumps(json_safe(data), indent=2, allow_nan=False) + "\n")


def _is_run(path: Path) -> bool:
    try:
        data = json.loads((path / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and data.get("kind") == "mrctrl-run"


def check_output_folder(path: str | Path, overwrite: bool = False, option: str = "--out",
                        replace_option: str | None = "--overwrite") -> Path:
    """Raise InputError naming ``path`` unless a run can be written there (module docstring); returns it.
    ``replace_option``: the command's option that replaces an earlier run, named in the advice (None: the
    command has none, and the advice is another folder)."""
    if path is None or str(path).strip() == "":
        raise InputError(f"{option} must name a folder, got {path!r}")
    p = Path(path).expanduser()
    if p.exists() and not p.is_dir():
        raise InputError(f"{option} {str(p)!r} is an existing file, not a folder")
    parent = p.parent if not p.exists() else p
    probe = parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise InputError(f"{option} {str(p)!r} lies under {str(probe)!r}, which is a file")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(f"{option} {str(p)!r}: the folder {str(probe)!r} is not writable")
    if p.is_dir() and any(p.iterdir()):
        if not overwrite:
            what = "an earlier mrctrl run" if _is_run(p) else "other files"
            advice = "choose another folder" if replace_option is None else \
                f"choose another folder or pass {replace_option} to replace an earlier run"
            raise InputError(f"{option} {str(p)!r} is not empty (it holds {what}); {advice}")
        if not _is_run(p):
            raise InputError(f"{option} {str(p)!r} holds files that are not an mrctrl run (no {MANIFEST}); "
                             "--overwrite only replaces an earlier mrctrl run: choose another folder")
        if not os.access(p.parent, os.W_OK | os.X_OK):
            raise InputError(f"{option} {str(p)!r}: its parent folder is not writable")
    return p


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


class RunFolder:
    """A results folder written in one piece (module docstring). Use as a context manager::

        with RunFolder(args.out, overwrite=args.overwrite, command="track") as run:
            write_files(run.dir)        # into the staging folder
        run.path                        # the published folder

    ``command`` and ``details`` go into the manifest. On an exception the staging folder is removed and the
    target is left as it was.
    """

    def __init__(self, path: str | Path, *, overwrite: bool = False, command: str = "",
                 details: dict[str, Any] | None = None, option: str = "--out") -> None:
        self.path = check_output_folder(path, overwrite, option)
        self.overwrite = bool(overwrite)
        self.command = command
        self.details = dict(details or {})
        self.dir: Path = _staging(self.path)

    def __enter__(self) -> RunFolder:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.dir.mkdir()
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is not None:
            shutil.rmtree(self.dir, ignore_errors=True)
            return
        try:
            self._publish()
        except BaseException:
            shutil.rmtree(self.dir, ignore_errors=True)
            raise

    def _publish(self) -> None:
        files = {str(p.relative_to(self.dir)): {"bytes": p.stat().st_size, "sha256": _sha256(p)}
                 for p in sorted(self.dir.rglob("*")) if p.is_file()}
        manifest = document("mrctrl-run", MANIFEST_SCHEMA, command=self.command,
                            argv=[Path(sys.argv[0]).name, *sys.argv[1:]],
                            created=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                            motor_numbering="motor numbers in files are 1-based (PX4); Python indices 0-based",
                            details=self.details, files=files)
        write_json(self.dir / MANIFEST, manifest)
        old = None
        if self.path.exists():  # replace an earlier run (check_output_folder allowed it): keep it until done
            old = self.path.parent / f".{self.path.name}.old-{os.getpid()}-{secrets.token_hex(3)}"
            os.replace(self.path, old)
        try:
            os.replace(self.dir, self.path)
        except BaseException:
            if old is not None:
                os.replace(old, self.path)
            raise
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def verify_run_folder(path: str | Path) -> dict[str, Any]:
    """The manifest of a complete run folder, after checking every listed file's size and SHA-256;
    InputError naming the first problem (no manifest: incomplete or not a run)."""
    p = Path(path)
    manifest = read_document(p / MANIFEST, "mrctrl-run", MANIFEST_SCHEMA)
    for name, info in manifest.get("files", {}).items():
        f = p / name
        if not f.is_file() or f.stat().st_size != info.get("bytes") or _sha256(f) != info.get("sha256"):
            raise InputError(f"{str(p)!r}: {name} does not match the manifest (changed or incomplete)")
    return manifest
