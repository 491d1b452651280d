"""Compile CasADi Functions to C once and cache the shared library between runs.

The cache key is a SHA-256 of the generated C source, the CasADi version and the compiler flags, so a
second run (or a test) loads the library instead of paying the build. Cache folder: ``$MRCTRL_CACHE_DIR``
or ``~/.cache/mrctrl``. Set ``MRCTRL_NO_COMPILE=1`` to always use the (slower) CasADi virtual machine.
Without a C compiler the Function is returned uncompiled, with a warning: results are identical.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca

DEFAULT_FLAGS: tuple[str, ...] = ("-O2", "-fPIC", "-shared")


def cache_dir() -> Path:
    """The folder of cached compiled libraries (created if missing)."""
    root = os.environ.get("MRCTRL_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache", "mrctrl")
    path = Path(root)
    path.mkdir(parents=True, exist_ok=True)
    return path


def compiler() -> str | None:
    """The C compiler used (``$CC``, else gcc/cc on PATH), or None."""
    for cand in (os.environ.get("CC"), "gcc", "cc", "clang"):
        if cand and shutil.which(cand):
            return cand
    return None


def compile_function(f: ca.Function, flags: tuple[str, ...] = DEFAULT_FLAGS) -> ca.Function:
    """A compiled equivalent of ``f`` (same name, inputs and outputs), built once and cached on disk."""
    cc = compiler()
    if os.environ.get("MRCTRL_NO_COMPILE") or cc is None:
        if cc is None and not os.environ.get("MRCTRL_NO_COMPILE"):
            warnings.warn("no C compiler found: using uncompiled CasADi functions (slower)", stacklevel=2)
        return f
    name = f.name()
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        gen.add(f)
        cwd = os.getcwd()
        try:
            os.chdir(tmp)
            gen.generate()
        finally:
            os.chdir(cwd)
        src = Path(tmp) / f"{name}.c"
        code = src.read_text()
        key = hashlib.sha256("\n".join([code, ca.__version__, cc, *flags]).encode()).hexdigest()[:20]
        lib = cache_dir() / f"{name}_{key}.so"
        if not lib.exists():
            tmp_lib = Path(tmp) / "lib.so"
            proc = subprocess.run([cc, *flags, str(src), "-o", str(tmp_lib), "-lm"], capture_output=True, text=True)
            if proc.returncode != 0:
                warnings.warn(f"compiling {name} failed, using the uncompiled function: {proc.stderr[-500:]}",
                              stacklevel=2)
                return f
            # atomic publish: parallel test workers may build the same library
            fd, staged = tempfile.mkstemp(dir=cache_dir(), suffix=".so.tmp")
            os.close(fd)
            shutil.copyfile(tmp_lib, staged)
            os.replace(staged, lib)
    return ca.external(name, str(lib))
