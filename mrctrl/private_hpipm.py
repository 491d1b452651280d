"""Private copies of the HPIPM and BLASFEO libraries CasADi ships, and of its ``hpipm`` plugin, that no other
build of HPIPM loaded in the process can take over.

Why: another build of HPIPM may be loaded in the process. acados' ``libhpipm.so`` and ``libblasfeo.so`` are the
common case: acados users preload them with ``RTLD_GLOBAL``, and researchers run acados beside mrctrl to
compare. Such a build has CasADi's sonames and symbol names. The dynamic loader reuses a library already loaded
under the soname a library asks for, and it resolves a symbol in the global scope first. So the NMPC's
compiled step, and CasADi's ``hpipm`` plugin that builds it, would call acados' HPIPM, which has another ABI:
the process exits ("wrong set default mode") or crashes.

The fix is private copies that nothing else can replace:

- Every symbol HPIPM and BLASFEO export is renamed with the prefix :data:`PREFIX`
  (``d_ocp_qp_ipm_solve`` -> ``mrctrl_d_ocp_qp_ipm_solve``), in the copies and in the copies' references to
  each other. Each copy gets a soname of its own (``libmrctrl_hpipm.so``, ``libmrctrl_blasfeo.so``).
- The copy of the plugin, ``libcasadi_conic_hpipm.so``, calls the renamed names. CasADi loads it through its
  plugin path (:func:`use_private_hpipm_plugin`).
- Compiled code reaches the copies through a forced include (``-include <folder>/rename.h``, one ``#define``
  per symbol) and :func:`hpipm_link_flags`.

Nothing else in the process defines the renamed names, so they bind to the copies, whatever is loaded before
or after. ``RTLD_DEEPBIND``, which sanitizer runtimes refuse, is not needed. The copies are bit for bit
CasADi's code apart from the names, so results are unchanged.

``patchelf`` makes the copies once (``--rename-dynamic-symbols``, ``--set-soname``, ``--replace-needed``,
``--set-rpath``); its wheel is a dependency on Linux. ``nm -D`` lists the symbols. The copies live in the codegen
cache (:func:`mrctrl.codegen.cache_dir`), in ``private-hpipm-<key>/``. The key hashes the source libraries, their
folder, the CasADi version and this layout. The folder is built in a temporary folder, checked by loading
the copy, and renamed into place, so a reader sees either no folder or a complete one. Concurrent builders
each build, and the first rename wins.

Limits:

- If the copies cannot be made (no ``patchelf`` or ``nm``, not Linux, a failing tool, no writable folder),
  CasADi's own libraries are used, as before. A :class:`mrctrl.codegen.CodegenWarning` then says that another
  HPIPM loaded in the process would be called instead.
- The copy of the plugin is used only if CasADi had not loaded its own ``hpipm`` plugin before mrctrl's
  first NMPC in the process.
- The C export (:mod:`controllers.export_mpc_c`) ships CasADi's libraries under their own names, for
  firmware builds.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any

import casadi as ca

from .codegen import _private_dir_create, _reason, _warn_once, cache_dir

PREFIX = "mrctrl_"
"""Prefix of every symbol the private copies export."""
LIBRARIES: tuple[str, ...] = ("hpipm", "blasfeo")
"""The libraries copied, in link order (a library before those it needs)."""
PLUGIN = "libcasadi_conic_hpipm.so"
"""CasADi's ``hpipm`` plugin, copied under its own file name (CasADi looks plugins up by file name)."""
_LAYOUT = "mrctrl-private-hpipm-1"
_TOOL_TIMEOUT = 60.0  # seconds per patchelf / nm run
_lock = threading.Lock()
_folder: list[Path | None] = []  # the result of private_hpipm_folder, once it ran in this process
_plugin_used = False


def casadi_library_dir() -> Path:
    """The folder of the CasADi wheel's own shared libraries (``libhpipm.so``, ``libblasfeo.so.0``, ...)."""
    return Path(os.path.dirname(ca.__file__))


def private_hpipm_folder() -> Path | None:
    """The folder of the private copies (built on first use), or None if they cannot be made (then a
    :class:`mrctrl.codegen.CodegenWarning` says why). The answer is kept for the process."""
    with _lock:
        if _folder:
            return _folder[0]
    notes: list[str] = []
    folder: Path | None
    try:
        folder = _private_folder(notes)
    except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
        detail = _reason(exc) if isinstance(exc, OSError) else str(exc)
        notes.append(f"cannot make private copies of CasADi's HPIPM and BLASFEO ({detail}): the NMPC uses "
                     f"CasADi's own copies, so another build of HPIPM loaded in this process (acados', for one) "
                     f"would be called instead")
        folder = None
    for msg in notes:
        _warn_once(msg)
    with _lock:
        if not _folder:
            _folder.append(folder)
        return _folder[0]


def hpipm_link_flags() -> tuple[str, ...]:
    """Compiler and linker flags that make generated C call the private copies of HPIPM and BLASFEO (CasADi's
    own libraries if :func:`private_hpipm_folder` is None). Put them before the source file."""
    folder = private_hpipm_folder()
    if folder is None:
        root = casadi_library_dir()
        return (f"-L{root}", f"-Wl,-rpath,{root}", *(f"-l{n}" for n in LIBRARIES))
    return ("-include", str(folder / "rename.h"), f"-L{folder}", f"-Wl,-rpath,{folder}",
            *(f"-l{PREFIX}{n}" for n in LIBRARIES))


class _Prefixed:
    """A loaded library whose functions are looked up under :data:`PREFIX` + the name asked for."""

    def __init__(self, lib: ctypes.CDLL, prefix: str) -> None:
        self._lib, self._prefix = lib, prefix

    def __getattr__(self, name: str) -> Any:
        return getattr(self._lib, self._prefix + name)


def hpipm_library() -> Any:
    """HPIPM loaded for calls from Python through ctypes (its functions by their own names, e.g.
    ``hpipm_library().d_ocp_qp_memsize``): the private copy when there is one, else CasADi's ``libhpipm.so``."""
    folder = private_hpipm_folder()
    if folder is None:
        return ctypes.CDLL(str(casadi_library_dir() / "libhpipm.so"))
    return _Prefixed(ctypes.CDLL(str(folder / f"lib{PREFIX}hpipm.so")), PREFIX)


def use_private_hpipm_plugin() -> None:
    """Put the private copy of CasADi's ``hpipm`` plugin first on CasADi's plugin path (once per process; no
    effect if the copies cannot be made). Call before the plugin is first loaded."""
    global _plugin_used
    with _lock:
        if _plugin_used:
            return
        _plugin_used = True
    folder = private_hpipm_folder()
    if folder is not None:
        current = ca.GlobalOptions.getCasadiPath()
        ca.GlobalOptions.setCasadiPath(os.pathsep.join(p for p in (str(folder), current) if p))


def _private_folder(notes: list[str]) -> Path:
    """The folder holding the private copies (built if missing)."""
    if not sys.platform.startswith("linux"):
        raise RuntimeError(f"private copies are made for ELF libraries on Linux, not on {sys.platform}")
    patchelf, nm = _tool("patchelf"), _tool("nm")
    root_dir = casadi_library_dir()
    sources = [_source(f"lib{n}.so") for n in LIBRARIES]
    plugin = _source(PLUGIN)
    digest = hashlib.sha256("\n".join([_LAYOUT, ca.__version__, str(root_dir), *LIBRARIES]).encode())
    for src in (*sources, plugin):
        digest.update(src.read_bytes())
    stem = f"private-hpipm-{digest.hexdigest()[:16]}"
    try:
        root = cache_dir()
    except OSError as exc:
        private = _private_dir_create(notes)
        if private is None:
            raise
        notes.append(f"cannot use the cache folder ({_reason(exc)}): the private HPIPM copies go to {private}")
        root = private
    final = root / stem
    if _complete(final):
        return final
    tmp = Path(tempfile.mkdtemp(prefix=f".{stem}-", dir=root))
    try:
        _build(tmp, sources, plugin, patchelf, nm)
        try:
            os.rename(tmp, final)
        except OSError:
            if not _complete(final):  # not a concurrent builder's complete folder
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return final


def _tool(name: str) -> str:
    """A command-line tool: beside this Python (a venv's ``bin``, where the patchelf wheel puts it) or on PATH."""
    beside = Path(sys.executable).parent / name
    if beside.is_file() and os.access(beside, os.X_OK):
        return str(beside)
    found = shutil.which(name)
    if found is None:
        raise RuntimeError(f"{name!r} is not installed (pip install patchelf; nm comes with binutils)")
    return found


def _source(file_name: str) -> Path:
    """A library of the CasADi wheel (its real file)."""
    path = casadi_library_dir() / file_name
    if not path.is_file():
        raise RuntimeError(f"the CasADi wheel has no {file_name} in {path.parent}")
    return path.resolve()


def _complete(folder: Path) -> bool:
    files = ["rename.h", PLUGIN, *(f"lib{PREFIX}{n}.so" for n in LIBRARIES)]
    return all((folder / f).is_file() for f in files)


def _run(cmd: list[str]) -> str:
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=_TOOL_TIMEOUT, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[:2])} ... failed: {(done.stderr or done.stdout).strip()[:300]}")
    return done.stdout


def _exported(nm: str, lib: Path) -> list[str]:
    """The symbols ``lib`` defines in its dynamic symbol table (reserved ``_`` names left alone)."""
    names = set()
    for line in _run([nm, "-D", "--defined-only", "--format=posix", str(lib)]).splitlines():
        parts = line.split()
        if len(parts) >= 2 and not parts[0].startswith("_"):
            names.add(parts[0].split("@")[0])
    return sorted(names)


def _build(folder: Path, sources: list[Path], plugin: Path, patchelf: str, nm: str) -> None:
    symbols = sorted({s for src in sources for s in _exported(nm, src)})
    if not symbols:
        raise RuntimeError(f"nm found no exported symbols in {', '.join(map(str, sources))}")
    rename_map = folder / "symbols.map"
    rename_map.write_text("".join(f"{s} {PREFIX}{s}\n" for s in symbols))
    renamed = {_run([patchelf, "--print-soname", str(src)]).strip(): f"lib{PREFIX}{n}.so"
               for n, src in zip(LIBRARIES, sources, strict=True)}
    copies = [(src, folder / renamed_name, renamed_name, "$ORIGIN")
              for src, renamed_name in zip(sources, renamed.values(), strict=True)]
    copies.append((plugin, folder / PLUGIN, f"{PREFIX}{PLUGIN}", f"$ORIGIN:{casadi_library_dir()}"))
    for src, copy, soname, rpath in copies:
        shutil.copyfile(src, copy)
        cmd = [patchelf, "--rename-dynamic-symbols", str(rename_map), "--set-soname", soname, "--set-rpath", rpath]
        for needed in _run([patchelf, "--print-needed", str(src)]).split():
            if needed in renamed:
                cmd += ["--replace-needed", needed, renamed[needed]]
        _run([*cmd, str(copy)])
    header = "".join(f"#define {s} {PREFIX}{s}\n" for s in symbols)
    (folder / "rename.h").write_text(f"/* mrctrl: CasADi's HPIPM and BLASFEO under private names "
                                     f"(mrctrl.private_hpipm) */\n{header}")
    first = folder / f"lib{PREFIX}{LIBRARIES[0]}.so"
    lib = ctypes.CDLL(str(first), mode=os.RTLD_LOCAL)  # the copy and its renamed dependency load
    probe = f"{PREFIX}d_ocp_qp_ipm_arg_set_default"
    if not hasattr(lib, probe):
        raise RuntimeError(f"the renamed copy {first} does not export {probe!r}")
    leftover = [s for s in _undefined(nm, folder / PLUGIN) if s in set(symbols)]
    if leftover:
        raise RuntimeError(f"the plugin copy still calls {leftover[:3]} under their own names")


def _undefined(nm: str, lib: Path) -> list[str]:
    out = _run([nm, "-D", "--undefined-only", "--format=posix", str(lib)])
    return [line.split()[0].split("@")[0] for line in out.splitlines() if line.split()]
