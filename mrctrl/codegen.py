"""Compile CasADi Functions to C once and cache the shared library between runs.

:func:`compile_function` returns a compiled equivalent of a CasADi Function (same name, inputs, outputs and
results); the simulator, the NMPC, the allocator and the observer use it. Whatever goes wrong (no compiler,
a failing, hanging or broken compiler, an unwritable or corrupted cache) it neither raises (only an invalid
``$MRCTRL_COMPILE_TIMEOUT`` does) nor crashes the process: it warns once (:class:`CodegenWarning`, naming
the folder or compiler and the reason) and returns a working Function, if need be the uncompiled one
(slower, identical results).

Cache folder: ``$MRCTRL_CACHE_DIR``, else ``~/.cache/mrctrl`` (created with the normal umask). An entry is
keyed by ``<name>_<key>``, ``key`` = the first 20 hex digits of a SHA-256 of the generated C, the CasADi
version, the compiler and its flags (and a layout tag), and consists of two files:

- ``<name>_<key>-<sha16>.so``: the library, named after the first 16 hex digits of its own SHA-256, so that a
  given path only ever holds one content (concurrent writers of an entry never mix two builds);
- ``<name>_<key>.json``: the manifest (schema 1): function name, key, library file name, size in bytes and
  SHA-256 of the library, CasADi version, compiler, flags and creation time (UTC).

Both are written to a unique temporary file in the cache folder (mode ``0o666`` minus the umask, e.g. 0644,
so that users sharing a cache can read each other's entries), flushed to disk and renamed into place, library
first, manifest last: the manifest is the commit point, and a reader sees either no entry or a complete one.

Cache hit (the fast path: the CasADi code generation for the key, one small manifest read, two stats and one
SHA-256 of the library): the library is loaded only if its size and SHA-256 match the manifest and its
headers are those of a complete shared library (ELF on Linux: every segment and the section table within
the file), so a truncated, empty or junk file is never handed to the dynamic loader (which would kill the
process with a bus error). A bad entry (corrupt or unreadable manifest, library missing, wrong size or hash,
or a verified library that still fails to load or has another signature) is evicted and rebuilt once; if
that fails too, the uncompiled Function is used. A library file replaced while this process has the old one
loaded is opened through an alias path (``folder/./name``), since the loader would return the old mapping.

Cache miss: the C file is compiled in a private temporary folder (``$CC``, else gcc, cc or clang;
``-O2 -fPIC -shared``) with a timeout, after which the compiler and its children are killed. The output is
published only if it is a complete shared library that loads and exports the Function with the expected
signature; otherwise nothing is published and, as after a timeout, the compiler is not used again in this
process. If the cache folder cannot be created or written (read-only, unwritable ``$HOME``, a path under a
regular file, disk full), entries go to a private temporary folder for this process (removed at exit).
Several processes missing the same entry at once (pytest-xdist, Dask workers) build it once: the builder holds
``.<name>_<key>.lock`` in the cache folder (``flock``), the others wait for it and then load its entry (where
locks are not available each builds, publishes by rename and ends with a working Function; the last manifest
wins and every published library is complete).

Environment variables:

- ``MRCTRL_CACHE_DIR``: the cache folder (default ``~/.cache/mrctrl``).
- ``MRCTRL_NO_COMPILE``: set (to anything but ``0``, ``false``, ``no``, ``off`` or empty) to always use the
  uncompiled CasADi virtual machine.
- ``MRCTRL_COMPILE_TIMEOUT``: seconds allowed per compiler run (default 120; ``inf`` for none); a value that
  is not a positive number raises :class:`mrctrl.errors.InputError`.
- ``CC``: the C compiler.

The folder also holds ``private-hpipm-<key>/``, the NMPC's renamed copies of HPIPM and BLASFEO
(:mod:`mrctrl.private_hpipm`).

Files of earlier cache layouts, build locks left by killed processes (``.*.lock``) and their temporary files
(``.*.tmp``) are ignored; delete the folder to reclaim the space.
"""

from __future__ import annotations

import atexit
import contextlib
import datetime
import hashlib
import json
import math
import os
import re
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path

try:
    import fcntl
except ImportError:  # not on Windows: builds are then not serialised between processes
    fcntl = None  # type: ignore[assignment]

import casadi as ca

from .errors import InputError
from .output import write_bytes

DEFAULT_FLAGS: tuple[str, ...] = ("-O2", "-fPIC", "-shared")
DEFAULT_COMPILE_TIMEOUT: float = 120.0
"""Seconds allowed per compiler run unless ``$MRCTRL_COMPILE_TIMEOUT`` says otherwise."""
MANIFEST_SCHEMA = 1
_LAYOUT = "mrctrl-codegen-2"  # part of the key: entries of another layout are never read
_HEX64 = re.compile(r"[0-9a-f]{64}")


class CodegenWarning(UserWarning):
    """Compilation or the cache fell back (uncompiled Function, private cache folder or rebuilt entry)."""


# process-wide state: compilers found broken (timeout, junk output), entries whose build failed, the private
# fallback folder (pid, path), the warnings already given and the files loaded per path
_lock = threading.Lock()
_broken_compilers: dict[str, str] = {}
_failed_entries: dict[str, str] = {}
_private: tuple[int, Path] | None = None
_warned: set[str] = set()
_loaded: dict[str, list[tuple[int, int]]] = {}  # library path -> (device, inode) of each file loaded there


def _cache_root() -> Path:
    """The configured cache folder as an absolute path (not created); OSError if ``~`` cannot be resolved."""
    root = os.environ.get("MRCTRL_CACHE_DIR")
    if not root:
        home = os.path.expanduser("~")
        if home.startswith("~"):
            raise OSError("the home folder is unknown (HOME unset and no password entry)")
        root = os.path.join(home, ".cache", "mrctrl")
    return Path(root).expanduser().absolute()


def cache_dir() -> Path:
    """The folder of cached compiled libraries (created if missing; OSError if it cannot be)."""
    path = _cache_root()
    path.mkdir(parents=True, exist_ok=True)
    return path


def compiler() -> str | None:
    """The C compiler used (``$CC``, else gcc/cc on PATH), or None."""
    for cand in (os.environ.get("CC"), "gcc", "cc", "clang"):
        if cand and shutil.which(cand):
            return cand
    return None


def compile_timeout() -> float | None:
    """Seconds allowed per compiler run: ``$MRCTRL_COMPILE_TIMEOUT`` (``inf``: None, no limit), default 120.

    Raises InputError if the variable is set to something other than a positive number.
    """
    raw = os.environ.get("MRCTRL_COMPILE_TIMEOUT", "").strip()
    if not raw:
        return DEFAULT_COMPILE_TIMEOUT
    try:
        value = float(raw)
    except ValueError:
        value = math.nan
    if not value > 0:  # also rejects nan
        raise InputError(f"MRCTRL_COMPILE_TIMEOUT must be a positive number of seconds (or 'inf' for no limit), "
                         f"got {raw!r}")
    return None if math.isinf(value) else value


def _no_compile() -> bool:
    return os.environ.get("MRCTRL_NO_COMPILE", "").strip().lower() not in ("", "0", "false", "no", "off")


def compile_function(f: ca.Function, flags: tuple[str, ...] = DEFAULT_FLAGS,
                     patch: Callable[[str], str] | None = None) -> ca.Function:
    """A compiled equivalent of ``f`` (same name, inputs and outputs), built once and cached on disk.

    ``flags``: compiler flags (before the source file; include and library options for code that calls an
    external library, e.g. a QP solver's). ``patch``: a deterministic function applied to the generated C
    before it is compiled (and hashed for the cache key), for work-arounds in CasADi's code generation.

    Never raises for compiler or cache trouble: falls back (see the module docstring) with a
    :class:`CodegenWarning`. Raises InputError only for an invalid ``$MRCTRL_COMPILE_TIMEOUT``.
    """
    if _no_compile():
        return f
    timeout = compile_timeout()
    notes: list[str] = []
    try:
        cc = compiler()
        if cc is None:
            notes.append("no C compiler found: using uncompiled CasADi functions (slower, same results)")
            return f
        return _compile(f, tuple(flags), cc, timeout, notes, patch)
    finally:
        for msg in notes:
            _warn_once(msg)


GENERATED_SIGNATURE = "(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem) {"
"""The parameter list of every Function body in CasADi 3.8's generated C (``static int casadi_fN...``)."""


def replace_generated_body(source: str, name: str, body: str, prelude: str = "", owner: str = "") -> str:
    """Replace the generated body of the Function ``name`` (a placeholder: its C is written by hand) in CasADi's
    generated C ``source`` by ``body`` (statements using ``arg``, ``res``, ``iw``, ``w``, ``mem``), with ``prelude``
    (the C it calls) inserted before it. Leaves code that does not mention ``name`` as it is; refuses code of
    another form, or with the placeholder twice (RuntimeError naming ``owner``, the patch that asked)."""
    if name not in source:
        return source
    tag = f"/* {name}:("
    mark = source.find(tag)
    start = source.find("static int casadi_f", mark)
    brace = source.find(GENERATED_SIGNATURE, start)
    end = source.find("\n}\n", brace)
    if mark < 0 or start < 0 or brace < 0 or end < 0 or source.find("\n", mark) + 1 != start \
            or source.count(tag) != 1:
        raise RuntimeError(f"CasADi {ca.__version__}'s generated code of {name} does not have the expected form "
                           f"(one placeholder body); {owner or 'mrctrl.codegen.replace_generated_body'} knows "
                           "CasADi 3.8")
    head = source[start:brace + len(GENERATED_SIGNATURE)]
    return source[:mark] + prelude + "\n" + source[mark:start] + head + body + source[end:]


def _warn_once(msg: str) -> None:
    with _lock:
        if msg in _warned:
            return
        _warned.add(msg)
    warnings.warn(msg, CodegenWarning, stacklevel=3)  # _warn_once <- compile_function <- its caller


def _compile(f: ca.Function, flags: tuple[str, ...], cc: str, timeout: float | None, notes: list[str],
             patch: Callable[[str], str] | None = None) -> ca.Function:
    if cc in _broken_compilers:
        notes.append(_broken_compilers[cc])
        return f
    name = f.name()
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    gen.add(f)
    body = gen.dump()  # the generated C without the fixed preamble (which depends on the CasADi version only)
    if patch is not None:
        body = patch(body)
    key = hashlib.sha256("\n".join([_LAYOUT, body, ca.__version__, cc, *flags]).encode()).hexdigest()[:20]
    stem = f"{name}_{key}"
    if stem in _failed_entries:
        notes.append(_failed_entries[stem])
        return f

    try:
        shared: Path | None = cache_dir()
        shared_problem = ""
    except OSError as exc:
        shared, shared_problem = None, _reason(exc)
    private = _private_dir_if_any()
    for folder in (shared, private):
        if folder is not None:
            g = _load_entry(folder, name, key, f, notes)
            if g is not None:
                return g

    # miss (or a bad entry, evicted): build once, in one process at a time (the others wait, then load it)
    with _build_lock(shared, stem):
        if shared is not None:
            g = _load_entry(shared, name, key, f, notes)
            if g is not None:
                return g
        return _build(f, gen, patch, cc, flags, timeout, notes, shared, shared_problem, stem, key)


def _build(f: ca.Function, gen: ca.CodeGenerator, patch: Callable[[str], str] | None, cc: str,
           flags: tuple[str, ...], timeout: float | None, notes: list[str], shared: Path | None,
           shared_problem: str, stem: str, key: str) -> ca.Function:
    """The miss of :func:`_compile`: build in a private folder, check, publish, load."""
    name = f.name()
    try:
        with tempfile.TemporaryDirectory(prefix="mrctrl-build-") as tmp:
            src = gen.generate(tmp + os.sep)
            if patch is not None:
                Path(src).write_text(patch(Path(src).read_text()))
            out = os.path.join(tmp, "lib.so")
            error, timed_out = _run_compiler([cc, *flags, src, "-o", out, "-lm"], timeout)
            if error:
                if timed_out:
                    msg = (f"the C compiler {cc!r} did not finish {name} within {timeout:g} s "
                           f"(MRCTRL_COMPILE_TIMEOUT) and was killed: CasADi functions stay uncompiled in this "
                           f"process (slower, same results)")
                    _broken_compilers[cc] = msg
                else:
                    msg = f"compiling {name} with {cc!r} failed, using the uncompiled function: {error}"
                    _failed_entries[stem] = msg
                notes.append(msg)
                return f
            try:
                data = Path(out).read_bytes()
            except OSError as exc:
                data, problem = b"", f"no output file ({_reason(exc)})"
            else:
                problem = _check_library(data) or _check_loadable(out, f)
            if problem:
                msg = (f"the C compiler {cc!r} exited with 0 but its output for {name} is not a usable shared "
                       f"library ({problem}): nothing cached, CasADi functions stay uncompiled in this process "
                       f"(slower, same results)")
                _broken_compilers[cc] = msg
                notes.append(msg)
                return f
    except OSError as exc:  # no usable temporary folder
        notes.append(f"cannot build {name} in a temporary folder ({_reason(exc)}): using the uncompiled function")
        return f

    meta = {"name": name, "key": key, "casadi": ca.__version__, "compiler": cc, "flags": list(flags)}
    lib = None
    if shared is not None:
        try:
            lib = _publish(shared, stem, data, meta)
        except OSError as exc:
            shared_problem = _reason(exc)
    if lib is None:
        where = shared if shared is not None else _root_for_message()
        private = _private_dir_create(notes)
        if private is None:
            notes.append(f"cannot use the cache folder {where} ({shared_problem}) nor a private temporary "
                         f"folder: using the uncompiled function {name}")
            return f
        notes.append(f"cannot use the cache folder {where} ({shared_problem}): compiled functions of this "
                     f"process are kept in the private folder {private} (rebuilt next run)")
        try:
            lib = _publish(private, stem, data, meta)
        except OSError as exc:
            notes.append(f"cannot write the private cache folder {private} ({_reason(exc)}): using the "
                         f"uncompiled function {name}")
            return f
    try:
        return _load_external(lib, f)
    except RuntimeError as exc:
        _evict(lib.with_name(f"{stem}.json"), lib)
        notes.append(f"cannot load the freshly built {lib} ({_short(exc)}): evicted, using the uncompiled "
                     f"function {name}")
        return f


@contextlib.contextmanager
def _build_lock(folder: Path | None, stem: str) -> Iterator[None]:
    """Hold ``folder/.<stem>.lock`` (``flock``, exclusive) while the entry is built, so that processes missing the
    same entry at once (pytest-xdist workers, Dask workers) compile it once; removed when done (a process that
    waited on it re-checks the entry, and at worst a late one builds again, as without the lock). No lock (and
    no wait) where the folder or ``fcntl`` is not available."""
    if folder is None or fcntl is None:
        yield
        return
    path = folder / f".{stem}.lock"
    try:
        fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o666)
    except OSError:
        yield
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
        except OSError:
            pass  # a file system without locks: build anyway
        yield
    finally:
        try:  # the entry is two files: the lock goes (if it is still this one), then is released
            if os.stat(path).st_ino == os.fstat(fd).st_ino:
                os.unlink(path)
        except OSError:
            pass
        os.close(fd)


def _reason(exc: OSError) -> str:
    return f"{type(exc).__name__}: {exc.strerror or exc}"


def _short(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) <= 300 else text[:300] + "..."


def _root_for_message() -> str:
    try:
        return str(_cache_root())
    except OSError:
        return "~/.cache/mrctrl"


# --- the cache entry ------------------------------------------------------------------------------------------


def _load_entry(folder: Path, name: str, key: str, f: ca.Function, notes: list[str]) -> ca.Function | None:
    """The verified cached Function, or None (missing; or bad, then evicted with a note)."""
    stem = f"{name}_{key}"
    manifest = folder / f"{stem}.json"
    try:
        raw = manifest.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as exc:
        notes.append(f"cannot read the cache manifest {manifest} ({_reason(exc)}): rebuilding it")
        return None
    try:
        meta = json.loads(raw)
        sha, size = meta["sha256"], meta["size"]
        ok = (meta["schema"] == MANIFEST_SCHEMA and meta["name"] == name and meta["key"] == key
              and isinstance(sha, str) and _HEX64.fullmatch(sha) and type(size) is int and size > 0
              and meta["library"] == f"{stem}-{sha[:16]}.so")
    except (ValueError, KeyError, TypeError):
        ok = False
    if not ok:
        notes.append(f"the cache manifest {manifest} is corrupt: rebuilding the entry")
        _evict(manifest, None)
        return None
    lib = folder / meta["library"]
    try:
        with open(lib, "rb") as fh:
            actual = os.fstat(fh.fileno()).st_size
            data = fh.read() if actual == size else b""
    except FileNotFoundError:  # evicted or half-removed by another process: rebuild quietly
        return None
    except OSError as exc:
        notes.append(f"cannot read the cached library {lib} ({_reason(exc)}): rebuilding it")
        return None
    if actual != size:
        problem = f"{actual} bytes instead of {size}"
    elif hashlib.sha256(data).hexdigest() != sha:
        problem = "SHA-256 differs from the manifest"
    else:
        problem = _check_library(data)
    if problem:
        notes.append(f"the cached library {lib} is corrupt ({problem}): rebuilding it")
        _evict(manifest, lib)
        return None
    try:
        return _load_external(lib, f)
    except RuntimeError as exc:
        notes.append(f"cannot load the cached library {lib} ({_short(exc)}): evicted, rebuilding it")
        _evict(manifest, lib)
        return None


def _load_external(lib: Path, f: ca.Function) -> ca.Function:
    """``ca.external`` of a verified file, checked to have the signature of ``f`` (RuntimeError if not)."""
    g = ca.external(f.name(), _dlopen_path(lib))
    if not _same_signature(f, g):
        raise RuntimeError(f"{lib} exports {f.name()!r} with another signature")
    return g


def _dlopen_path(lib: Path) -> str:
    """The path to hand to dlopen: ``lib``, or an alias of it if this process loaded another file there.

    The dynamic loader returns the library it already loaded under the same path name, even if the file was
    replaced since (after a rebuild of a corrupt entry: the old mapping may be the corrupt one). An alias
    (``folder/./name``, one more ``./`` each time) makes it open the new file.
    """
    try:
        st = os.stat(lib)
    except OSError:
        return str(lib)  # ca.external reports the problem
    ident = (st.st_dev, st.st_ino)
    with _lock:
        seen = _loaded.setdefault(str(lib), [])
        if ident not in seen:
            seen.append(ident)
        depth = seen.index(ident)
    return str(lib) if depth == 0 else os.path.join(str(lib.parent), *["."] * depth, lib.name)


def _same_signature(f: ca.Function, g: ca.Function) -> bool:
    if (f.n_in(), f.n_out(), f.name_in(), f.name_out()) != (g.n_in(), g.n_out(), g.name_in(), g.name_out()):
        return False
    return (all(f.sparsity_in(i) == g.sparsity_in(i) for i in range(f.n_in()))
            and all(f.sparsity_out(i) == g.sparsity_out(i) for i in range(f.n_out())))


def _check_loadable(path: str, f: ca.Function) -> str:
    """'' if the built library loads and exports ``f``'s signature, else the reason."""
    try:
        _load_external(Path(path), f)
    except RuntimeError as exc:
        return f"does not load: {_short(exc)}"
    return ""


def _publish(folder: Path, stem: str, data: bytes, meta: dict[str, object]) -> Path:
    """Write the library then the manifest atomically into ``folder``; returns the library path."""
    sha = hashlib.sha256(data).hexdigest()
    lib = folder / f"{stem}-{sha[:16]}.so"
    manifest = {"schema": MANIFEST_SCHEMA, **meta, "library": lib.name, "size": len(data), "sha256": sha,
                "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}
    _atomic_write(lib, data)
    _atomic_write(folder / f"{stem}.json", (json.dumps(manifest, indent=1, sort_keys=True) + "\n").encode())
    return lib


def _atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (:func:`mrctrl.output.write_bytes`: mode 0o666 minus the umask)."""
    write_bytes(path, data)


def _evict(manifest: Path, lib: Path | None) -> None:
    """Remove a bad entry, manifest first (best effort: a read-only cache keeps it, and we rebuild privately)."""
    for path in (manifest, lib):
        if path is not None:
            try:
                path.unlink()
            except OSError:
                pass


def _private_dir_if_any() -> Path | None:
    with _lock:
        if _private is not None and _private[0] == os.getpid():
            return _private[1]
    return None


def _private_dir_create(notes: list[str]) -> Path | None:
    """This process's private cache folder (created on first use, removed at exit), or None if impossible."""
    global _private
    with _lock:
        if _private is None or _private[0] != os.getpid():  # a forked child gets its own
            try:
                path = Path(tempfile.mkdtemp(prefix="mrctrl-cache-"))
            except OSError as exc:
                notes.append(f"cannot create a private temporary folder ({_reason(exc)})")
                return None
            _private = (os.getpid(), path)
            atexit.register(_remove_private, os.getpid(), path)
        return _private[1]


def _remove_private(pid: int, path: Path) -> None:
    if os.getpid() == pid:
        shutil.rmtree(path, ignore_errors=True)


# --- the compiler -----------------------------------------------------------------------------------------------


def _run_compiler(cmd: list[str], timeout: float | None) -> tuple[str, bool]:
    """Run the compiler: ('', False) on success, else (the reason, whether it was killed after ``timeout`` s)."""
    try:
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, errors="replace", start_new_session=True)
    except OSError as exc:
        return f"cannot run it ({_reason(exc)})", False
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        _kill(proc)
        return f"timeout after {timeout} s", True
    except BaseException:  # e.g. KeyboardInterrupt: leave no compiler behind
        _kill(proc)
        raise
    if proc.returncode != 0:
        return f"exit code {proc.returncode}: {err.strip()[-500:]}", False
    return "", False


def _kill(proc: subprocess.Popen) -> None:
    """Kill the compiler and its children (its own process group, see ``start_new_session``)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (AttributeError, OSError):
        proc.kill()
    proc.wait()
    for pipe in (proc.stdout, proc.stderr):
        if pipe is not None:
            pipe.close()


# --- is it a complete shared library? ---------------------------------------------------------------------------

_MACHO = (b"\xcf\xfa\xed\xfe", b"\xce\xfa\xed\xfe", b"\xfe\xed\xfa\xcf", b"\xfe\xed\xfa\xce", b"\xca\xfe\xba\xbe")


def _check_library(data: bytes) -> str:
    """'' if ``data`` looks like a complete shared library for this platform, else the reason."""
    if not data:
        return "empty file"
    if sys.platform == "darwin":
        return "" if data[:4] in _MACHO else f"not a Mach-O file (starts with {data[:8]!r})"
    if sys.platform in ("win32", "cygwin"):
        return "" if data[:2] == b"MZ" else f"not a PE file (starts with {data[:8]!r})"
    if data[:4] != b"\x7fELF":
        return f"not an ELF file (starts with {data[:8]!r})"
    return _check_elf(data)


def _check_elf(data: bytes) -> str:
    """'' if the ELF header, program headers, segments and section table all lie within ``data``."""
    n = len(data)
    cls, enc = data[4:5], data[5:6]
    if cls not in (b"\x01", b"\x02") or enc not in (b"\x01", b"\x02"):
        return "bad ELF class or byte order"
    end = "<" if enc == b"\x01" else ">"
    wide = cls == b"\x02"
    header = end + ("HHIQQQIHHHHHH" if wide else "HHIIIIIHHHHHH")
    if n < 16 + struct.calcsize(header):
        return f"truncated ELF header ({n} bytes)"
    e_type, _, _, _, phoff, shoff, _, _, phentsize, phnum, shentsize, shnum, _ = struct.unpack_from(header, data, 16)
    if e_type != 3:
        return f"ELF type {e_type}, not a shared object"
    segment = end + ("IIQQQQQQ" if wide else "IIIIIIII")
    if phnum == 0 or phentsize < struct.calcsize(segment):
        return "no program headers"
    if phoff + phnum * phentsize > n or (shnum and shoff + shnum * shentsize > n):
        return f"truncated ({n} bytes; headers beyond the end)"
    for i in range(phnum):
        fields = struct.unpack_from(segment, data, phoff + i * phentsize)
        offset, filesz = (fields[2], fields[5]) if wide else (fields[1], fields[4])
        if offset + filesz > n:
            return f"truncated ({n} bytes; a segment ends at {offset + filesz})"
    return ""
