"""Export the exact QP control allocator of an airframe as a self-contained C99 library.

:func:`export_allocator_c` writes a folder that builds with ``make`` (any C99 compiler, GNU make) into
``lib<prefix>.a`` and the program ``allocate_cli``; nothing of Python is needed at run time. The
computation is the one of :class:`controllers.allocation.QPAllocator` with the ``"fast"`` backend:

* ``<prefix>_qp.c``: CasADi's C code generator applied to ``QPAllocator(...).solver.portable_function`` (the
  fast Function without its natively compiled part of :mod:`controllers.allocation.native`) -- the same graph
  (scaling, the DAQP QP or the priority sequence of QPs, clipping, the optimality certificate, the achieved
  wrench) as the Python fast path, so the export follows the allocator.
* ``<prefix>_native.c`` (redundant and unique layouts, where the fast path uses it): that native C solver with the
  layout's data as a constant, tried first exactly as the Python Function does, the QPs only when it has no
  certified answer: the commands are the Python ones bit for bit (the DAQP levels alone were up to 5e-6 of
  hover off on extreme requests).
* DAQP: CasADi 3.8's ``daqp`` plugin is built from DAQP 0.5.1 (its shipped headers are those of the
  ``daqp==0.5.1`` sdist), so the export bundles that version's C sources, found by
  :func:`find_daqp_source` (a path, ``$MRCTRL_DAQP_SOURCE``, the mrctrl cache, or ``pip download`` of the
  sdist from PyPI into the cache). Same solver, same settings: the commands agree with Python to ~1e-15 of
  the hover command, not just to the solver tolerance.
* No heap inside the call. CasADi's generated glue sets each QP up and frees it on every call, and DAQP's
  setup allocates with ``malloc``; ``daqp_static.c`` replaces DAQP's three setup/teardown entry points by
  versions that bind the same arrays to static storage (DAQP's own ``api.c`` is compiled with its heap
  functions renamed away and ``malloc``/``free`` defined to nothing, so no object of the library refers to
  them). CasADi's work vectors are static arrays of the sizes the generator reports.
* Safety as in Python: the command is always finite and within the rotor limits; a DAQP failure, a failed
  optimality/feasibility check or a non-finite request returns the safe command (the hover trim, clipped)
  with status ``solver_error`` / ``invalid_input``. Python answers a failed check by a scipy BVLS recovery
  (status FALLBACK); C has no such recovery, so those (rare: none on the tested layouts) calls differ.

One change is made to CasADi's generated code, checked (the export fails if the pattern is not found):
``d_qp.success`` is initialised (CasADi 3.8 reads it uninitialised when DAQP's setup fails). The export also
fails if the generated code refers to malloc/calloc/realloc/free.

Not supported (yet): slew limits (``previous``), several allocators in one program (DAQP's symbols are
global: link one export per program), a BVLS-style recovery.

Example::

    from mrctrl import airframes
    from controllers.export_c import export_allocator_c

    export = export_allocator_c(airframes.default(tilt_deg=20, scheme="tangential"), "alloc_c")
    export.build()                                     # make (needs cc and make)
    U, status = export.run_cli([[0, 0, 30, 0, 0, 0]])  # through ./allocate_cli
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tarfile
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from controllers.allocation import QPAllocator
from controllers.allocation.problem import (
    DEFAULT_FEASIBILITY_TOLERANCE,
    DEFAULT_KKT_TOLERANCE,
    DEFAULT_REGULARIZATION,
    DEFAULT_TOLERANCE,
)
from mrctrl.airframe import Airframe
from mrctrl.codegen import cache_dir, compiler
from mrctrl.conventions import WRENCH_LABELS
from mrctrl.errors import InputError, MrctrlError
from mrctrl.output import write_bytes

from . import export_c_templates as T

EXPORT_FORMAT_VERSION: int = 1
"""Version of the exported folder's layout and C API (in the header, the Makefile and the manifest)."""

DAQP_VERSION: str = "0.5.1"
"""The DAQP release CasADi 3.8's daqp plugin is built from (its headers are identical to that sdist's)."""
DAQP_SDIST_SHA256: str = "2e81a0bfa2f6e36e53c6fcc55d962c5b7f61d93a97909f6350c1fe26ce37af58"
"""SHA-256 of PyPI's daqp-0.5.1.tar.gz: a downloaded sdist is kept only when it matches."""

DAQP_HEADERS: tuple[str, ...] = ("api.h", "auxiliary.h", "bnb.h", "constants.h", "daqp.h", "daqp_prox.h",
                                 "factorization.h", "types.h", "utils.h")
DAQP_SOURCES: tuple[str, ...] = ("api.c", "auxiliary.c", "bnb.c", "daqp.c", "daqp_prox.c", "factorization.c",
                                 "utils.c")
"""The DAQP files bundled (``api.c`` is compiled through ``daqp_static.c``)."""
UNUSED_PARAMETERS_OFF = """#if defined(__GNUC__)
/* mrctrl: CasADi's generated functions (and DAQP's api.c) take arguments they do not all use, and CasADi emits
   helpers and scratch pointers a Function may not need; silenced here, at their source, so that the export
   builds with -Wall -Wextra -Werror */
#if defined(__clang__)
#pragma clang diagnostic ignored "-Wunknown-warning-option"
#endif
#pragma GCC diagnostic ignored "-Wunused-parameter"
#pragma GCC diagnostic ignored "-Wunused-function"
#pragma GCC diagnostic ignored "-Wunused-but-set-variable"
#endif
"""

MANIFEST_NAME: str = "mrctrl_export.json"
CHECK_TOLERANCE: float = 1e-9
"""``make check`` passes when every command is within this fraction of the largest hover command of Python's."""
STATUS_NAMES: tuple[str, ...] = ("optimal", "saturated", "solver_error", "invalid_input")
"""C status codes 0..3 in order; the words are the values of :class:`~controllers.allocation.AllocationStatus`."""

_PREFIX_RE = re.compile(r"[a-z][a-z0-9_]{0,39}")


class ExportError(MrctrlError, RuntimeError):
    """The export could not be produced or built (missing DAQP sources, an unexpected CasADi output, a failed
    compilation); the message says what and how to fix it."""


# ====================================================================== DAQP sources
def _daqp_cache() -> Path:
    path = cache_dir() / "sources"
    path.mkdir(parents=True, exist_ok=True)
    return path


def _sdist_name() -> str:
    return f"daqp-{DAQP_VERSION}.tar.gz"


def find_daqp_source(daqp_source: str | os.PathLike[str] | None = None, *, download: bool = True) -> Path:
    """The DAQP 0.5.1 sources to bundle: a ``daqp-0.5.1.tar.gz`` sdist or an unpacked DAQP folder (one with
    ``include/`` and ``src/``, or ``csrc/include`` and ``csrc/src``).

    Looked up in this order: ``daqp_source``; ``$MRCTRL_DAQP_SOURCE``; ``<mrctrl cache>/sources/``; else,
    with ``download``, ``pip download daqp==0.5.1 --no-binary daqp --no-deps`` into that cache (the package index
    pip is configured for; the only network access, at export time), kept only when its SHA-256 is the one of
    the PyPI sdist (:data:`DAQP_SDIST_SHA256`). ``--no-binary daqp`` and not ``:all:``: pip prepares the sdist's
    metadata, and with ``:all:`` it first builds setuptools and Cython from source (3 minutes here, against 8 s).
    Raises :class:`ExportError` naming what was tried.
    """
    tried = []
    for cand in (daqp_source, os.environ.get("MRCTRL_DAQP_SOURCE") or None):
        if cand is None:
            continue
        path = Path(cand).expanduser()
        if not path.exists():
            raise InputError(f"daqp_source {str(path)!r} does not exist (a daqp-{DAQP_VERSION}.tar.gz sdist or "
                             f"an unpacked DAQP {DAQP_VERSION} folder)")
        return path
    cached = _daqp_cache() / _sdist_name()
    if cached.exists():
        return cached
    tried.append(str(cached))
    if download:
        with tempfile.TemporaryDirectory() as tmp:
            cmd = [sys.executable, "-m", "pip", "download", f"daqp=={DAQP_VERSION}", "--no-binary", "daqp",
                   "--no-deps", "--quiet", "-d", tmp]
            try:
                proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
                ok = proc.returncode == 0 and (Path(tmp) / _sdist_name()).exists()
                detail = proc.stderr.strip()[-400:]
                if ok:
                    digest = hashlib.sha256((Path(tmp) / _sdist_name()).read_bytes()).hexdigest()
                    ok, detail = digest == DAQP_SDIST_SHA256, f"sha256 {digest}, expected {DAQP_SDIST_SHA256}"
            except (OSError, subprocess.TimeoutExpired) as exc:
                ok, detail = False, str(exc)
            if ok:  # atomic: parallel exports may download the same file
                return write_bytes(cached, (Path(tmp) / _sdist_name()).read_bytes())
            tried.append(f"`{' '.join(cmd[2:])}` ({detail or 'failed'})")
    raise ExportError(f"DAQP {DAQP_VERSION} sources not found (tried: {'; '.join(tried)}). Get them with "
                      f"`pip download daqp=={DAQP_VERSION} --no-binary daqp --no-deps -d DIR` and pass "
                      f"daqp_source=DIR/{_sdist_name()} (or set MRCTRL_DAQP_SOURCE)")


def _read_daqp(source: Path) -> dict[str, bytes]:
    """{"include/x.h" | "src/x.c" | "LICENSE": bytes} from an sdist or a folder."""
    wanted = [f"include/{h}" for h in DAQP_HEADERS] + [f"src/{s}" for s in DAQP_SOURCES]
    files: dict[str, bytes] = {}
    if source.is_dir():
        base = source / "csrc" if (source / "csrc" / "include").is_dir() else source
        for rel in wanted:
            if (base / rel).is_file():
                files[rel] = (base / rel).read_bytes()
        for lic in (base / "LICENSE", source / "LICENSE"):
            if lic.is_file():
                files["LICENSE"] = lic.read_bytes()
                break
    else:
        try:
            with tarfile.open(source) as tar:  # read the members, extract nothing
                for member in tar.getmembers():
                    parts = member.name.split("/")
                    if not member.isfile() or len(parts) < 2:
                        continue
                    rel = "/".join(parts[2:]) if parts[1] == "csrc" else "/".join(parts[1:])
                    if rel in wanted or rel == "LICENSE":
                        fh = tar.extractfile(member)
                        if fh is not None:
                            files[rel] = fh.read()
        except (tarfile.TarError, OSError) as exc:
            raise InputError(f"daqp_source {str(source)!r} is not a readable DAQP sdist ({exc})") from exc
    missing = [rel for rel in [*wanted, "LICENSE"] if rel not in files]
    if missing:
        raise InputError(f"daqp_source {str(source)!r} lacks {', '.join(missing)} (expected the DAQP "
                         f"{DAQP_VERSION} sources: daqp-{DAQP_VERSION}.tar.gz from PyPI)")
    _check_daqp_headers(files, source)
    return files


def _check_daqp_headers(files: dict[str, bytes], source: Path) -> None:
    """The bundled headers must be the ones CasADi's daqp plugin was built with (whitespace aside): the
    generated glue is compiled against them and must behave as the plugin Python uses."""
    shipped = Path(ca.__file__).parent / "include" / "daqp"
    if not shipped.is_dir():
        return  # a CasADi without the headers: nothing to compare with (the build will tell)
    for header in DAQP_HEADERS:
        ref = shipped / header
        if not ref.is_file():
            continue
        if b"".join(ref.read_bytes().split()) != b"".join(files[f"include/{header}"].split()):
            raise InputError(f"daqp_source {str(source)!r}: {header} differs from CasADi {ca.__version__}'s "
                             f"DAQP header ({ref}): the bundled DAQP must be the release CasADi's daqp plugin "
                             f"is built from (DAQP {DAQP_VERSION} for CasADi 3.8: daqp-{DAQP_VERSION}.tar.gz)")


# ====================================================================== the result
@dataclass(frozen=True)
class CBuild:
    """What ``make`` built: the static library, ``allocate_cli`` and (``bench``) ``allocate_bench``."""

    library: Path
    cli: Path
    bench: Path | None
    log: str = field(repr=False, default="")


@dataclass(frozen=True)
class CExport:
    """An exported allocator folder (see :func:`export_allocator_c`).

    Attributes
        out_dir: the folder; ``files``: every file written, relative to it (the manifest last).
        prefix: the C prefix of the API (``<prefix>_allocate``, ``<PREFIX>_U_MAX``, ...); ``header``: the
            public header ``<prefix>.h``.
        airframe_name, n_rotors, failed_rotors (0-based), priorities (levels of wrench rows, () for none).
        u_min, u_max, safe_command: (n,) [rad^2/s^2] as in the C constants; ``format_version``.
        allocator: the Python :class:`QPAllocator` the C code was generated from (same settings).
    """

    out_dir: Path
    prefix: str
    header: Path
    files: tuple[str, ...]
    airframe_name: str
    n_rotors: int
    failed_rotors: tuple[int, ...]
    priorities: tuple[tuple[int, ...], ...]
    u_min: np.ndarray = field(repr=False)
    u_max: np.ndarray = field(repr=False)
    safe_command: np.ndarray = field(repr=False)
    format_version: int = EXPORT_FORMAT_VERSION
    allocator: QPAllocator | None = field(default=None, repr=False, compare=False)

    @property
    def library(self) -> Path:
        """``lib<prefix>.a`` (after :meth:`build`)."""
        return self.out_dir / f"lib{self.prefix}.a"

    @property
    def cli(self) -> Path:
        """``allocate_cli`` (after :meth:`build`)."""
        return self.out_dir / "allocate_cli"

    @property
    def bench_program(self) -> Path:
        """``allocate_bench`` (after ``build(bench=True)``)."""
        return self.out_dir / "allocate_bench"

    def build(self, *, bench: bool = False, cflags: str | None = None, jobs: int = 2) -> CBuild:
        """Run ``make`` in the folder (``make bench`` with ``bench``); ``cflags`` overrides CFLAGS (default
        -O2). Raises :class:`ExportError` with the compiler output if it fails, or if no C compiler or
        make is found (see :func:`missing_build_tools`)."""
        missing = missing_build_tools()
        if missing:
            raise ExportError(f"cannot build {self.out_dir}: {missing}")
        cmd = [shutil.which("make") or "make", "-C", str(self.out_dir), f"-j{max(1, int(jobs))}",
               "bench" if bench else "all", f"CC={compiler()}"]
        if cflags is not None:
            cmd.append(f"CFLAGS={cflags}")
        proc = subprocess.run(cmd, capture_output=True, text=True)
        log = proc.stdout + proc.stderr
        if proc.returncode != 0:
            raise ExportError(f"building {self.out_dir} failed ({' '.join(cmd)}):\n{log[-3000:]}")
        return CBuild(self.library, self.cli, self.bench_program if bench else None, log)

    def run_cli(self, wrenches: Any, *, achieved: bool = False, timeout: float = 300.0
                ) -> tuple[np.ndarray, ...]:
        """Allocate each row of ``wrenches`` (N, 6) [N, N m] through the built ``allocate_cli``.

        Returns ``(omega_squared (N, n) [rad^2/s^2], status (N,) str)``, with ``achieved`` also the achieved
        wrenches (N, 6) [N, N m] between them. Rows are written with 17 significant digits (exact doubles).
        """
        W = np.asarray(wrenches, dtype=float).reshape(-1, 6)
        if not self.cli.exists():
            raise ExportError(f"{self.cli} is not built: call build() first")
        text = "".join(" ".join(repr(float(v)) for v in row) + "\n" for row in W)
        proc = subprocess.run([str(self.cli)] + (["-a"] if achieved else []), input=text, capture_output=True,
                              text=True, timeout=timeout)
        lines = proc.stdout.splitlines()
        if len(lines) != W.shape[0]:
            raise ExportError(f"allocate_cli answered {len(lines)} lines for {W.shape[0]} wrenches "
                              f"(exit {proc.returncode}): {proc.stderr[-500:]}")
        n = self.n_rotors
        fields = [line.split() for line in lines]
        status = np.array([f[-1] for f in fields])
        numbers = np.array([[float(v) for v in f[:-1]] for f in fields]).reshape(W.shape[0], -1)
        if achieved:
            return numbers[:, :n], numbers[:, n:n + 6], status
        return numbers[:, :n], status


def missing_build_tools() -> str | None:
    """None when a C compiler (``$CC``, gcc, cc, clang) and ``make`` are on PATH, else what is missing."""
    missing = [name for name, ok in (("a C compiler ($CC, gcc, cc or clang)", compiler() is not None),
                                     ("make", shutil.which("make") is not None)) if not ok]
    return f"no {' and no '.join(missing)} on PATH" if missing else None


# ====================================================================== the export
def _c_number(x: float) -> str:
    if not np.isfinite(x):
        raise ExportError(f"non-finite constant {x!r} in the export")
    return repr(float(x))


def _c_array(values: Any) -> str:
    return ", ".join(_c_number(v) for v in np.ravel(values))


def _c_text(text: str) -> str:
    """Safe inside a C string literal and a comment."""
    clean = "".join(ch if 32 <= ord(ch) < 127 and ch not in '"\\' else "?" for ch in text)
    return clean.replace("*/", "* /").replace("/*", "/ *")


def _patch_generated(code: str) -> str:
    """The one change to CasADi's generated code: initialise d_qp.success, which CasADi 3.8's daqp glue
    reads uninitialised when DAQP's setup fails. Checks the patterns, refuses code that allocates."""
    solves = code.count("casadi_daqp_solve(d, arg, res, iw, w);")
    anchor = "  d_qp.prob = &p_qp;\n"
    if solves == 0 or code.count(anchor) != solves:
        raise ExportError(f"CasADi {ca.__version__}'s generated code does not have the expected daqp glue "
                          f"({solves} solves, {code.count(anchor)} QP set-ups); this exporter knows CasADi 3.8")
    code = code.replace(anchor, anchor + "  d_qp.success = 0; /* mrctrl: read below even if DAQP's setup fails */\n")
    for word in ("malloc", "calloc", "realloc", "free("):
        if re.search(r"\b" + re.escape(word), code.replace("free_daqp_", "")):
            raise ExportError(f"CasADi's generated code calls {word.rstrip('(')}: it would allocate at run time")
    return code


def _generate_casadi(f: ca.Function, name: str) -> tuple[str, str]:
    """(C source, header) of ``f`` renamed ``name`` (a wrapper Function: the exported symbol is its name)."""
    w = ca.MX.sym("wrench", 6)
    g = ca.Function(name, [w], [f(w)], ["wrench"], ["out"])
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": True, "with_export": False})
        gen.add(g)
        cwd = os.getcwd()
        try:
            os.chdir(tmp)
            gen.generate()
        finally:
            os.chdir(cwd)
        return (Path(tmp) / f"{name}.c").read_text(), (Path(tmp) / f"{name}.h").read_text()


_NATIVE_PART = """
/* QPAllocator's fast path first runs its compiled C solver (${{prefix}}_native.c, from
   controllers/allocation/native.c) and the CasADi + DAQP allocation only when that has no certified answer. */
int {prefix}_native(const double wrench[6], double out[{n} + 16]);
static double s_native_out[{n} + 16];
static int use_native(void) {{
    int i;
    if ({prefix}_native(s_in, s_native_out) != 0 || !(s_native_out[{n} + 15] > 0.5)) return 0;
    for (i = 0; i < {n} + 15; ++i) s_out[i] = s_native_out[i];
    return 1;
}}
""".replace("${{prefix}}", "{prefix}")


def _native_code(alloc: QPAllocator, prefix: str) -> str | None:
    """The C of :mod:`controllers.allocation.native` for this allocator (its sizes, its layout's data as a
    constant), or None when its fast path does not use it (unique layouts, priorities, regularisation)."""
    backend = alloc.solver
    if not getattr(backend, "native", False):
        return None
    from .allocation.native import native_source

    ex = alloc.problem.exact
    data = backend._native_data()
    return (f"/* Generated by mrctrl (controllers.export_c): the native allocation of controllers/allocation/native.c\n"
            f"   for this airframe ({alloc.problem.n} rotors, {ex.k} working, rank {ex.rank}); MIT, like mrctrl. */\n"
            f"#include <math.h>\n#define N {alloc.problem.n}\n#define K {ex.k}\n#define R {ex.rank}\n#define SLEW 0\n"
            + native_source() +
            f"\nstatic const double s_native_data[{data.size}] = {{{_c_array(data)}}};\n"
            f"int {prefix}_native(const double wrench[6], double out[{alloc.problem.n} + 16]);\n"
            f"int {prefix}_native(const double wrench[6], double out[{alloc.problem.n} + 16]) {{\n"
            f"  return mrctrl_native_call(wrench, 0, s_native_data, out);\n}}\n")


def _prepare_out_dir(out_dir: Path) -> list[str]:
    """Files of a previous export in ``out_dir`` (to remove if no longer written); refuses foreign folders."""
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"out_dir {str(out_dir)!r} exists and is not a folder")
    if not out_dir.exists():
        return []
    manifest = out_dir / MANIFEST_NAME
    if manifest.is_file():
        try:
            return list(json.loads(manifest.read_text()).get("files", {}))
        except (ValueError, OSError):
            return []
    if any(out_dir.iterdir()):
        raise InputError(f"out_dir {str(out_dir)!r} is not empty and holds no mrctrl export ({MANIFEST_NAME}): "
                         f"refusing to write into it; choose an empty or new folder")
    return []


def _check_files(alloc: QPAllocator, safe_command: np.ndarray, n_each: int = 100, seed: int = 0) -> dict[str, bytes]:
    """check/wrenches.txt and check/expected.txt for ``make check``: attainable requests (E_B u, u uniform within
    the limits), perturbations of hover (mostly saturating), extremes and a non-finite one, with the Python
    answers in C's terms (a BVLS recovery -> solver_error + the safe command)."""
    p = alloc.problem
    rng = np.random.default_rng(seed)
    weight = alloc.airframe.weight
    attainable = rng.uniform(p.u_min, p.u_max, size=(n_each, p.n)) @ p.E.T
    around = (np.r_[0, 0, weight, 0, 0, 0] + rng.normal(size=(n_each, 6)) * np.r_[6, 6, 12, 1.5, 1.5, 0.6]
              * rng.uniform(0.2, 3.0, size=(n_each, 1)))
    extremes = np.array([np.zeros(6), [0, 0, 100 * weight, 0, 0, 0], [0, 0, -weight, 0, 0, 0],
                         [0, 0, weight, 0, 0, 50.0], [1e6, -1e6, 1e6, 1e5, -1e5, 1e5], [np.nan, 0, weight, 0, 0, 0]])
    W = np.vstack([attainable, around, extremes])
    ref = alloc.allocate_batch(W, on_invalid="fallback")
    wrench_lines, expected_lines = [], []
    for i in range(W.shape[0]):
        status = ref.status[i].value
        u = ref.omega_squared[i]
        if status not in ("optimal", "saturated", "invalid_input"):
            status, u = "solver_error", safe_command
        elif status == "invalid_input":
            u = safe_command
        wrench_lines.append(" ".join(repr(float(v)) for v in W[i]))
        expected_lines.append(" ".join(repr(float(v)) for v in u) + " " + status)
    return {"check/wrenches.txt": ("\n".join(wrench_lines) + "\n").encode(),
            "check/expected.txt": ("\n".join(expected_lines) + "\n").encode()}


def export_allocator_c(airframe: Airframe, out_dir: str | os.PathLike[str], *, priorities: Any = None,
                       weights: Any = None, regularization: float = DEFAULT_REGULARIZATION, preferred: Any = None,
                       tolerance: float = DEFAULT_TOLERANCE, kkt_tolerance: float = DEFAULT_KKT_TOLERANCE,
                       feasibility_tolerance: float = DEFAULT_FEASIBILITY_TOLERANCE,
                       backend_options: dict[str, Any] | None = None, prefix: str = "mrctrl_alloc",
                       daqp_source: str | os.PathLike[str] | None = None, download: bool = True) -> CExport:
    """Write the C99 library of ``QPAllocator(airframe, ...)`` into ``out_dir`` and return a :class:`CExport`.

    The allocator settings (``priorities``, ``weights``, ``regularization``, ``preferred``, the three
    tolerances, ``backend_options`` = DAQP settings) mean what they mean for
    :class:`~controllers.allocation.QPAllocator`; failed rotors come with the airframe
    (``airframe.with_failed_rotors([i])``). ``prefix``: lower-case C identifier (up to 40
    characters) of the API and of the generated files. ``daqp_source``/``download``: see
    :func:`find_daqp_source`.

    Files (each written atomically; the manifest ``mrctrl_export.json`` -- format version, airframe, settings,
    SHA-256 of every file -- last, so its presence marks a complete export): ``<prefix>.h`` (the API:
    wrench [N, N m] in B (FLU) -> omega^2 [rad^2/s^2], status, achieved wrench), ``<prefix>.c``,
    ``<prefix>_qp.c/.h`` (CasADi-generated), ``daqp_static.c``, ``daqp_static_config.h``, ``daqp/`` (DAQP
    sources, MIT), ``allocate_cli.c``, ``allocate_bench.c``, ``allocate_check.c`` with ``check/`` (~200
    wrenches and the Python answers: ``make check`` verifies a build, e.g. with another compiler, against
    them), ``Makefile``, ``README.md``. An existing ``out_dir`` must be empty or hold an earlier export
    (whose stale files are removed).
    """
    if not isinstance(airframe, Airframe):
        raise InputError(f"airframe must be an mrctrl Airframe, got {type(airframe).__name__}")
    if not isinstance(prefix, str) or not _PREFIX_RE.fullmatch(prefix) or prefix.startswith(("daqp", "casadi")):
        raise InputError(f"prefix must be a lower-case C identifier of 1-40 characters (letters, digits, _), not "
                         f"starting with 'daqp' or 'casadi', got {prefix!r}")
    out = Path(out_dir).expanduser()
    old_files = _prepare_out_dir(out)
    alloc = QPAllocator(airframe, weights=weights, regularization=regularization, preferred=preferred,
                        priorities=priorities, tolerance=tolerance, kkt_tolerance=kkt_tolerance,
                        feasibility_tolerance=feasibility_tolerance, backend_options=backend_options)
    source = find_daqp_source(daqp_source, download=download)
    daqp_files = _read_daqp(source)
    p = alloc.problem
    n = p.n
    f = alloc.solver.portable_function  # CasADi + DAQP only: generated into C as a whole (the native part: below)
    if f.n_in() != 1 or f.size_in(0) != (6, 1) or f.n_out() != 1 or f.size_out(0) != (n + 15, 1):
        raise ExportError(f"QPAllocator's fast Function has an unexpected signature {f}: expected "
                          f"(wrench[6]) -> (out[{n + 15}]) = [u, achieved, certificate, violation, error, wrench]")
    qp_code, qp_header = _generate_casadi(f, f"{prefix}_qp")
    qp_code = UNUSED_PARAMETERS_OFF + _patch_generated(qp_code)
    native = _native_code(alloc, prefix)  # where QPAllocator's fast path calls its C solver first

    levels = p.priorities
    labels = WRENCH_LABELS
    if levels:
        allocator_note = "priorities " + " > ".join("(" + ", ".join(labels[r] for r in lv) + ")" for lv in levels)
        problem_note = ("as a lexicographic sequence of QPs, one per priority level (" + allocator_note[11:]
                        + "),\n * then the command closest to the preferred command (the hover trim by default).")
    else:
        allocator_note = "one QP, no priorities"
        problem_note = "(one QP; ties, if any, broken towards the preferred command, the hover trim by default)."
    failed_note = f", failed rotors (0-based) {list(airframe.failed_rotors)}" if airframe.failed_rotors else ""
    safe_command = np.clip(np.array(p.hover_command), p.u_min, p.u_max)
    values = {
        "prefix": prefix, "PREFIX": prefix.upper(), "n": n, "format_version": EXPORT_FORMAT_VERSION,
        "airframe": _c_text(airframe.name), "failed_note": failed_note, "allocator_note": allocator_note,
        "problem_note": problem_note,
        "daqp_version": DAQP_VERSION, "casadi_version": ca.__version__,
        "tolerance": _c_number(p.tolerance), "kkt_tolerance": _c_number(p.kkt_tolerance),
        "feasibility_tolerance": _c_number(p.feasibility_tolerance),
        "u_min": _c_array(p.u_min), "u_max": _c_array(p.u_max), "safe_command": _c_array(safe_command),
        "safe_wrench": _c_array(p.E @ safe_command),
        "movement_matrix": ", ".join("{" + _c_array(row) + "}" for row in p.E),
        "n_max": n, "m_max": 2 * n,
        "daqp_objects": " ".join(f"daqp/src/{s[:-2]}.o" for s in DAQP_SOURCES if s != "api.c"),
        "hover_fz": f"{airframe.weight:.6g}",
        "check_tolerance": _c_number(CHECK_TOLERANCE * float(np.max(p.hover_command))),
        "hover_max": _c_number(float(np.max(p.hover_command))),
        "native_object": f"{prefix}_native.o " if native else "",
        "native_first": "use_native() ? 0 : " if native else "",
        "native_part": _NATIVE_PART.format(prefix=prefix, n=n) if native else "",
        "native_readme": (f"`{prefix}_native.c` (the layout's C solver, tried before the QPs: "
                          "mrctrl's `controllers/allocation/native.c`), ") if native else "",
    }
    values["banner"] = T.BANNER.substitute(values)
    files: dict[str, bytes] = {
        f"{prefix}.h": T.HEADER.substitute(values).encode(),
        f"{prefix}.c": T.WRAPPER.substitute(values).encode(),
        f"{prefix}_qp.c": qp_code.encode(),
        f"{prefix}_qp.h": qp_header.encode(),
        **({f"{prefix}_native.c": native.encode()} if native else {}),
        "daqp_static.c": T.DAQP_STATIC.substitute(values).replace(
            "#include <stdlib.h>\n", UNUSED_PARAMETERS_OFF + "#include <stdlib.h>\n", 1).encode(),
        "daqp_static_config.h": T.DAQP_STATIC_CONFIG.substitute(values).encode(),
        "allocate_cli.c": T.CLI.substitute(values).encode(),
        "allocate_bench.c": T.BENCH.substitute(values).encode(),
        "allocate_check.c": T.CHECK.substitute(values).encode(),
        **_check_files(alloc, safe_command),
        "Makefile": T.MAKEFILE.substitute(values).encode(),
        "README.md": T.README.substitute(values).encode(),
        "daqp/LICENSE": daqp_files["LICENSE"],
    }
    for h in DAQP_HEADERS:
        files[f"daqp/{h}"] = daqp_files[f"include/{h}"]
    for s in DAQP_SOURCES:
        files[f"daqp/src/{s}"] = daqp_files[f"src/{s}"]

    out.mkdir(parents=True, exist_ok=True)
    for rel, data in files.items():
        write_bytes(out / rel, data)
    for rel in old_files:  # stale files of an earlier export (another prefix)
        target = (out / rel).resolve()
        if rel not in files and out.resolve() in target.parents and target.is_file():
            target.unlink()
    manifest = {
        "schema": "mrctrl.export_c", "format_version": EXPORT_FORMAT_VERSION, "airframe": airframe.name,
        "n_rotors": n, "failed_rotors": list(airframe.failed_rotors), "prefix": prefix,
        "priorities": [[labels[r] for r in lv] for lv in levels],
        "settings": {"weights": np.asarray(p.weights).tolist(), "regularization": p.regularization,
                     "preferred": np.asarray(p.preferred).tolist(), "tolerance": p.tolerance,
                     "kkt_tolerance": p.kkt_tolerance, "feasibility_tolerance": p.feasibility_tolerance,
                     "backend_options": backend_options or {}},
        "u_min": p.u_min.tolist(), "u_max": p.u_max.tolist(), "safe_command": safe_command.tolist(),
        "status_codes": dict(enumerate(STATUS_NAMES)),
        "casadi_version": ca.__version__, "daqp_version": DAQP_VERSION,
        "daqp_source_sha256": hashlib.sha256(source.read_bytes()).hexdigest() if source.is_file() else None,
        "files": {rel: hashlib.sha256(data).hexdigest() for rel, data in sorted(files.items())},
    }
    write_bytes(out / MANIFEST_NAME, (json.dumps(manifest, indent=2, default=str) + "\n").encode())
    return CExport(out_dir=out, prefix=prefix, header=out / f"{prefix}.h", files=(*sorted(files), MANIFEST_NAME),
                   airframe_name=airframe.name, n_rotors=n, failed_rotors=tuple(airframe.failed_rotors),
                   priorities=tuple(levels), u_min=p.u_min, u_max=p.u_max, safe_command=safe_command,
                   allocator=alloc)


def status_codes() -> dict[int, str]:
    """The C status codes and their names (``0: "optimal"`` ... ``3: "invalid_input"``)."""
    return dict(enumerate(STATUS_NAMES))


__all__ = ["export_allocator_c", "find_daqp_source", "missing_build_tools", "status_codes", "CExport",
                          "CBuild", "ExportError", "EXPORT_FORMAT_VERSION", "DAQP_VERSION", "STATUS_NAMES"]
