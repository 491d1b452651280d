"""Export the real-time-iteration NMPC step (solver ``"fast"``) as self-contained C99.

:func:`export_mpc_c` writes a folder that builds with ``make`` (any C99 compiler, GNU make) into
``lib<prefix>.a``, ``lib<prefix>.so`` and the program ``mpc_cli``; nothing of Python is needed at run time.
The computation is :meth:`controllers.mpc.NMPC.step` of the NMPC it is given:

* ``<prefix>_generated.c``: CasADi's C code generator applied to the NMPC's own compiled step
  (:meth:`controllers.mpc.step.StructuredRTI.build_function`: measured state -> Euler, reference and
  targets on the horizon, shifted warm start, mapped linearisation, QP data, HPIPM "speed" solve, KKT
  certificate, "robust" retry, full step) - the same graph the Python fast path compiles - and the
  observer's model prediction (the quaternion RK4 step of :class:`controllers.observer.DisturbanceObserver`
  with the interval as an input). CasADi 3.8's generated HPIPM call is patched as in Python
  (:meth:`controllers.mpc.step.StructuredRTI.codegen_patch`: the CasADi 3.8 fixes, no box on free states)
  and, in addition, to a static workspace (below).
* ``<prefix>.c``: what :class:`~controllers.mpc.NMPC` does around the compiled call, in C - the observer
  update, the checks of the measured state (and of the reference samples), the plan kept between calls,
  the SQP iterations when ``max_iterations`` > 1, the status from the certificate (:class:`MPCStatus`
  values), the fallback (the previous usable plan shifted to the current time, else the hover trim), the
  clip of the plan to the MPC's bounds and of the command to the rotor limits.
* References: a built-in one (:func:`mrctrl.references.has_symbolic_form`) is compiled into the step
  (its formulas are constants of the code); any other - or any, with ``sampled_reference=True`` - is passed
  to ``<prefix>_step`` as samples on the horizon: (N+1) rows of [12 Euler states, 3 accelerations in E],
  :func:`mrctrl.references.reference_states` at ``t + k dt``.

HPIPM and BLASFEO. CasADi 3.8.2 builds its ``hpipm`` plugin from HPIPM commit :data:`HPIPM_COMMIT` (the
jgillis/hpipm fork) and BLASFEO commit :data:`BLASFEO_COMMIT` (giaf/blasfeo, generic target), fetched from
their git repositories at build time: neither CasADi's sdist nor any package of the registries this project
reaches (PyPI, Debian, npm) holds their sources. The export therefore bundles the CasADi wheel's own
``libhpipm.so`` and ``libblasfeo.so.0`` (BSD-2-Clause, licences copied beside them) and their headers in
``hpipm/``, linked with a relative run path - the exact binaries the Python NMPC runs, so the C step
agrees with Python to rounding. Caveat: those binaries are for this platform (Linux, the wheel's
architecture); for a flight controller, build HPIPM and BLASFEO from the two commits and override the
Makefile's ``HPIPM_INC``/``HPIPM_LIBS`` (the bundled README says how).

No heap inside the call. The generated HPIPM call sets up and frees five HPIPM blocks (dimensions, QP,
solution, options, IPM workspace) with ``malloc``/``free`` on every QP; the patch takes them from one static
workspace instead (a bump allocator reset at the start of each QP), sized at export time from HPIPM's own
``*_memsize`` functions of the bundled library, called through ctypes with the generated options (the
larger of the two attempts, plus a margin). If a build's HPIPM asks for more (another HPIPM build), the QP
is not run and the step returns SOLVER_FAILED with the fallback command; ``<prefix>_workspace_peak()``
tells what was used. The export fails if the generated code refers to malloc/calloc/realloc/free after
patching; HPIPM's solve and BLASFEO's routines it calls allocate nothing (tests count allocations).

Motor states (``MPCConfig.motor_model``) are exported: the C step keeps the motor estimate from the commands
it applied (``NMPC.motor_estimate``), and ``<prefix>_plan`` returns the 12 + n model states per node.

Not exported: a 12-state (Euler) measurement (the C API takes the 13-state quaternion one), several
controllers per program (the generated code and the controller memory are static), the Python solvers
other than ``"fast"``, ``raise_on_failure``, the latency predictor (:mod:`controllers.latency`: an NMPC with one
is refused; predict in the flight code's estimator).

Example::

    from controllers.mpc import NMPC
    from controllers.export_mpc_c import export_mpc_c
    from mrctrl import airframes
    from mrctrl.references import get_reference

    mpc = NMPC(airframes.default(), reference=get_reference("figure8"), control_period=0.02, recovery=())
    export = export_mpc_c(mpc, "mpc_c")
    export.build()                        # make (needs cc and make)
    c = export.load()                     # the C controller through ctypes (a Controller for simulate)
    r = c.step(0.0, get_reference("figure8").initial_state())
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from mrctrl.airframe import Airframe
from mrctrl.codegen import compiler
from mrctrl.conventions import N_EULER_STATES, N_QUATERNION_STATES
from mrctrl.errors import InputError
from mrctrl.model import build_model
from mrctrl.output import write_bytes
from mrctrl.private_hpipm import hpipm_library
from mrctrl.references import has_symbolic_form, reference_states
from mrctrl.results import json_safe

from . import export_mpc_c_templates as T
from .export_c import (
    MANIFEST_NAME,
    UNUSED_PARAMETERS_OFF,
    CBuild,
    ExportError,
    _c_array,
    _c_number,
    _c_text,
    _prepare_out_dir,
    missing_build_tools,
)
from .mpc import NMPC, FallbackSource, MPCStatus
from .mpc.step import HPIPM_NO_ANSWER_C, HPIPM_RETRY, StructuredRTI
from .observer import DisturbanceObserver

EXPORT_FORMAT_VERSION: int = 1
"""Version of the exported folder's layout and C API (in the header, the Makefile and the manifest)."""

SCHEMA: str = "mrctrl.export_mpc_c"
"""The manifest's ``schema``."""

HPIPM_COMMIT: str = "5aac723660da0e1c9c47a9b98a0a80c5789aaed4"
"""The HPIPM commit (jgillis/hpipm) CasADi 3.8.2 builds its hpipm plugin from (``BUILD_HPIPM_VERSION``)."""

BLASFEO_COMMIT: str = "fb39d77a8c2d87805d38d41635a1402b5bcb9e18"
"""The BLASFEO commit (giaf/blasfeo) CasADi 3.8.2 builds against (``BUILD_BLASFEO_VERSION``), generic target."""

CHECK_TOLERANCE: float = 1e-9
"""``make check`` passes when every command is within this fraction of omega_max^2 of Python's."""

STATUS_NAMES: tuple[str, ...] = tuple(s.value for s in MPCStatus)
"""C status codes 0..8 in order: the values of :class:`~controllers.mpc.MPCStatus`."""

FALLBACK_NAMES: tuple[str, ...] = tuple(f.value for f in FallbackSource)
"""C fallback codes in order: the values of :class:`~controllers.mpc.FallbackSource` (the C step returns
none, previous_plan or hover: it has no recovery stage, so ``reseeded``/``robust_solve`` never occur)."""

REFERENCE_COLUMNS: int = 15
"""Numbers per reference sample of a sampled-reference export: 12 Euler states, 3 accelerations in E."""

_PREFIX_RE = re.compile(r"[a-z][a-z0-9_]{0,39}")
_WORKSPACE_MARGIN = 1.125  # HPIPM's exact need on this platform, plus 12.5 % and a page, for other builds

# (name, C type, length or None, comment): the C result struct and its ctypes mirror, written once
_RESULT_FIELDS: tuple[tuple[str, str, str | None, str], ...] = (
    ("omega_squared", "double", "n", "command u = omega^2 per rotor [rad^2/s^2], within the limits"),
    ("disturbance", "double", "6", "disturbance used by the prediction [N (E), N m (B)]"),
    ("t", "double", None, "time of the step [s]"),
    ("cost", "double", None, "cost of the new plan; NaN on a fallback"),
    ("primal_residual", "double", None, "KKT certificate of the last QP (primal); NaN when none ran"),
    ("dual_residual", "double", None, "KKT certificate of the last QP (dual); NaN when none ran"),
    ("status", "int", None, "a <prefix>_status"),
    ("fallback", "int", None, "a <prefix>_fallback: where the command came from"),
    ("iterations", "int", None, "QPs solved (SQP iterations); 0 when the state was refused"),
    ("second_attempt", "int", None, "1 when the last QP ran HPIPM's robust mode"),
    ("riccati", "int", None,
     "1: the last QP was answered by the Riccati active-set solver; 3: by its interior-point phase (polished); "
     "2: HPIPM's answer, polished by it; 0: HPIPM's"),
)


# ====================================================================== HPIPM and BLASFEO of the CasADi wheel
def _casadi_root() -> Path:
    return Path(ca.__file__).resolve().parent


def hpipm_bundle() -> dict[str, bytes]:
    """The files of ``hpipm/`` in an export: the CasADi wheel's ``libhpipm.so`` and ``libblasfeo.so.0``
    (``lib/``), their headers (``include/``) and licences. Raises :class:`ExportError` on a platform or CasADi
    build without them."""
    root = _casadi_root()
    if not sys.platform.startswith("linux"):
        raise ExportError(f"the MPC export bundles the CasADi wheel's HPIPM and BLASFEO shared libraries, which it "
                          f"knows for Linux only (this is {sys.platform}); build HPIPM {HPIPM_COMMIT[:10]} and "
                          f"BLASFEO {BLASFEO_COMMIT[:10]} yourself and export on Linux")
    libs = {"lib/libhpipm.so": root / "libhpipm.so", "lib/libblasfeo.so.0": root / "libblasfeo.so.0"}
    lic = root / "include" / "licenses"
    extra = {"LICENSE-hpipm.txt": lic / "hpipm-external" / "LICENSE.txt",
             "LICENSE-blasfeo.txt": lic / "blasfeo-external" / "LICENSE.txt"}
    missing = [str(p) for p in (*libs.values(), *extra.values()) if not p.is_file()]
    headers = _header_closure(root / "include", _GENERATED_INCLUDES)
    if missing or not headers:
        raise ExportError(f"CasADi {ca.__version__} at {root} lacks HPIPM/BLASFEO files the export bundles: "
                          f"{', '.join(missing) or 'the headers'} (a CasADi wheel with the hpipm plugin has them)")
    files = {rel: path.read_bytes() for rel, path in {**libs, **extra}.items()}
    files.update({f"include/{h.name}": h.read_bytes() for h in headers})
    return files


_GENERATED_INCLUDES = ("blasfeo_d_aux_ext_dep.h", "hpipm_d_ocp_qp_ipm.h", "hpipm_d_ocp_qp_dim.h", "hpipm_d_ocp_qp.h",
                       "hpipm_d_ocp_qp_sol.h", "hpipm_d_ocp_qp_utils.h")
"""The HPIPM/BLASFEO headers CasADi 3.8's generated HPIPM call includes."""
_INCLUDE = re.compile(r'^\s*#\s*include\s*[<"]([^>"]+)[>"]', re.M)


def _header_closure(folder: Path, names: tuple[str, ...]) -> list[Path]:
    """``names`` and every header of ``folder`` they include, transitively (system headers aside)."""
    todo, seen = list(names), set()
    while todo:
        name = todo.pop()
        path = folder / name
        if name in seen or not path.is_file():
            continue
        seen.add(name)
        todo.extend(_INCLUDE.findall(path.read_text(errors="replace")))
    return sorted(folder / name for name in seen)


def _arg_struct() -> type[ctypes.Structure]:
    """``struct d_ocp_qp_ipm_arg`` of the bundled header as a ctypes Structure (field by field, so that the
    generated options can be set by name)."""
    text = (_casadi_root() / "include" / "hpipm_d_ocp_qp_ipm.h").read_text()
    match = re.search(r"struct d_ocp_qp_ipm_arg\s*\{(.*?)\};", text, re.S)
    types = {"double": ctypes.c_double, "int": ctypes.c_int, "hpipm_size_t": ctypes.c_size_t}
    fields = []
    for line in (match.group(1) if match else "").splitlines():
        line = line.split("//")[0].strip()
        if not line:
            continue
        m = re.fullmatch(r"(\w+)\s+(\w+);", line)
        if m is None or m.group(1) not in types:
            raise ExportError(f"cannot read HPIPM's struct d_ocp_qp_ipm_arg (line {line!r})")
        fields.append((m.group(2), types[m.group(1)]))
    if not fields:
        raise ExportError("HPIPM's header has no struct d_ocp_qp_ipm_arg")
    return type("d_ocp_qp_ipm_arg", (ctypes.Structure,), {"_fields_": fields})


_OPTIONS = re.compile(r"d_ocp_qp_ipm_arg_set_default\(\(enum hpipm_mode\) (\d+), &p\.hpipm_options\);(.*?)"
                      r"casadi_hpipm_solve\(", re.S)


def hpipm_workspace_bytes(code: str, structure: dict[str, Any]) -> tuple[int, list[list[int]]]:
    """The static workspace the patched generated code needs [bytes], with HPIPM's five block sizes of each QP
    attempt: HPIPM's ``*_memsize`` functions of the CasADi wheel's library, called through ctypes with the OCP
    dimensions and the options the generated code sets (every QP call of ``code``). Through the private copy of
    :mod:`mrctrl.private_hpipm` (the same code), so that another HPIPM loaded in the process is not called."""
    lib = hpipm_library()
    for name in ("d_ocp_qp_dim_strsize", "d_ocp_qp_dim_memsize", "d_ocp_qp_memsize", "d_ocp_qp_sol_memsize",
                 "d_ocp_qp_ipm_arg_memsize", "d_ocp_qp_ipm_ws_memsize"):
        getattr(lib, name).restype = ctypes.c_size_t
    N = int(structure["N"])
    ints = ctypes.c_int * (N + 1)
    nx, nu, ng = (ints(*map(int, structure[k])) for k in ("nx", "nu", "ng"))
    zeros = ints(*([0] * (N + 1)))
    dim = ctypes.create_string_buffer(int(lib.d_ocp_qp_dim_strsize()))
    dim_mem = ctypes.create_string_buffer(int(lib.d_ocp_qp_dim_memsize(N)))
    lib.d_ocp_qp_dim_create(N, dim, dim_mem)
    free_states = "p.nbx = zeros;" in code  # controllers.mpc.step.patch_hpipm_free_states: no state boxed
    # nbu = nu (every input boxed); nbx = nx, or 0 when the states are free
    lib.d_ocp_qp_dim_set_all(nx, nu, zeros if free_states else nx, nu, ng, zeros, dim)
    Arg = _arg_struct()
    names = {f[0] for f in Arg._fields_}
    blocks = _OPTIONS.findall(code)
    if not blocks or ("p.nbx = nx;" in code) == free_states or "p.nbu = nu;" not in code or f"p.N = {N};" not in code:
        raise ExportError(f"CasADi {ca.__version__}'s generated HPIPM call does not have the expected form; "
                          f"this exporter knows CasADi 3.8")
    sizes = []
    for mode, body in blocks:
        arg = Arg()
        lib.d_ocp_qp_ipm_arg_set_default(int(mode), ctypes.byref(arg))
        for name, value in re.findall(r"p\.hpipm_options\.(\w+) = ([^;]+);", body):
            if name not in names:
                raise ExportError(f"the generated code sets HPIPM option {name!r}, unknown to the header")
            setattr(arg, name, float(value) if isinstance(getattr(arg, name), float) else int(float(value)))
        sizes.append([int(lib.d_ocp_qp_dim_memsize(N)), int(lib.d_ocp_qp_memsize(dim)),
                      int(lib.d_ocp_qp_sol_memsize(dim)), int(lib.d_ocp_qp_ipm_arg_memsize(dim)),
                      int(lib.d_ocp_qp_ipm_ws_memsize(dim, ctypes.byref(arg)))])
    need = max(sum((s + 63) // 64 * 64 for s in block) for block in sizes)
    return int(math.ceil(need * _WORKSPACE_MARGIN / 4096.0) + 1) * 4096, sizes


# ====================================================================== the generated code
_MALLOC = re.compile(r"void \*(\w+) = malloc\((\w+)\);")
_FREE = re.compile(r"^\s*free\((\w+)\);\n", re.M)
_SOLVE = ("int casadi_hpipm_solve(struct casadi_hpipm_data* d, const double** arg, double** res, casadi_int* iw, "
          "double* w) {")


def patch_static_workspace(code: str, prefix: str) -> str:
    """Make CasADi 3.8's generated HPIPM call take its five blocks from ``<prefix>_hpipm_take`` (the export's
    static workspace, reset by ``<prefix>_hpipm_reset`` at the start of each QP) instead of malloc, and free
    nothing; when the workspace is too small the QP is not run and its solution is NaN (the certificate then
    fails; the controller reports SOLVER_FAILED). Checks the patterns; refuses code that still allocates."""
    start = code.find(_SOLVE)
    end = code.find("\n}\n", start)
    if start < 0 or end < 0:
        raise ExportError(f"CasADi {ca.__version__}'s generated code has no casadi_hpipm_solve of the expected form; "
                          f"this exporter knows CasADi 3.8")
    body = code[start:end]
    blocks = _MALLOC.findall(body)
    freed = _FREE.findall(body)
    if len(blocks) != 5 or sorted(b for b, _ in blocks) != sorted(freed):
        raise ExportError(f"CasADi {ca.__version__}'s generated HPIPM call allocates {len(blocks)} blocks and frees "
                          f"{len(freed)} (expected 5 and the same 5); this exporter knows CasADi 3.8")
    body = body.replace(_SOLVE, _SOLVE + f"\n    {prefix}_hpipm_reset();", 1)
    body = _MALLOC.sub(lambda m: f"void *{m.group(1)} = {prefix}_hpipm_take({m.group(2)});\n"
                                 f"    if ({m.group(1)} == NULL) return {prefix}_hpipm_no_workspace(d);", body)
    body = _FREE.sub("", body)
    helper = f"""\
/* mrctrl: HPIPM's blocks come from the export's static workspace ({prefix}.c), not the heap */
void {prefix}_hpipm_reset(void);
void *{prefix}_hpipm_take(size_t bytes);
""" + HPIPM_NO_ANSWER_C.replace("mrctrl_hpipm_no_blocks", f"{prefix}_hpipm_no_workspace")
    code = code[:start] + helper + body + code[end:]
    for word in ("malloc", "calloc", "realloc", "free"):
        if re.search(r"\b" + word + r"\s*\(", code):
            raise ExportError(f"the generated code still calls {word}: it would allocate at run time")
    return code


def observer_function(airframe: Airframe, substeps: int, name: str, rotor_aerodynamics: bool = False
                      ) -> ca.Function:
    """The observer's prediction ``(x (13), u (n) [rad^2/s^2], wind (3), disturbance (6), h [s]) -> x_next``:
    :meth:`mrctrl.model.Model.rk4_step` (``substeps`` RK4 steps of the quaternion model, with the rotor
    aerodynamics when the observer has them, quaternion re-normalised) with the interval ``h`` an input instead
    of a constant (the same operations)."""
    f = build_model(airframe, rotor_aerodynamics).dynamics_quaternion
    x = ca.SX.sym("x", N_QUATERNION_STATES)
    u = ca.SX.sym("u", airframe.n_rotors)
    wind = ca.SX.sym("wind", 3)
    dist = ca.SX.sym("disturbance", 6)
    h = ca.SX.sym("h")
    step = h / int(substeps)
    xk = x
    for _ in range(int(substeps)):
        k1 = f(xk, u, wind, dist)
        k2 = f(xk + step / 2 * k1, u, wind, dist)
        k3 = f(xk + step / 2 * k2, u, wind, dist)
        k4 = f(xk + step * k3, u, wind, dist)
        xk = xk + step / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    q = xk[3:7]
    xk = ca.vertcat(xk[0:3], q / ca.norm_2(q), xk[7:])
    return ca.Function(name, [x, u, wind, dist, h], [xk], ["x", "u", "wind", "disturbance", "h"], ["x_next"],
                       {"cse": True})


def _rti_function(backend: StructuredRTI, reference: Any, name: str) -> tuple[ca.Function, dict[str, Any]]:
    """The NMPC's step Function renamed ``name``, always with the ten inputs (scalars, x_measured,
    disturbance, wind, u_previous, plan_X, plan_U, configuration, refs, acc; the last two unused with a
    built-in reference), and the OCP structure of its QP."""
    f = backend.build_function(reference)
    structure = dict(backend.structure)
    N = backend.N
    ins = [ca.MX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    names = [f.name_in(i) for i in range(f.n_in())]
    if reference is not None:
        ins += [ca.MX.sym("refs", N_EULER_STATES * (N + 1)), ca.MX.sym("acc", 3 * (N + 1))]
        names += ["refs", "acc"]
    outs = f.call(ins[:f.n_in()])
    return ca.Function(name, ins, outs, names, [f.name_out(i) for i in range(f.n_out())]), structure


def _generate(functions: list[ca.Function], name: str) -> tuple[str, str]:
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": True, "with_export": False})
        for f in functions:
            gen.add(f)
        cwd = os.getcwd()
        try:
            os.chdir(tmp)
            gen.generate()
        finally:
            os.chdir(cwd)
        return (Path(tmp) / f"{name}.c").read_text(), (Path(tmp) / f"{name}.h").read_text()


# ====================================================================== check data
def reference_samples(reference: Any, t: float, horizon: int, dt: float) -> np.ndarray:
    """The reference samples a sampled-reference export takes at time ``t`` [s]: (N+1, 15) rows of [12 Euler
    states, 3 accelerations in E] at ``t + k dt`` (:func:`mrctrl.references.reference_states`, as the NMPC
    samples a reference without a symbolic form)."""
    refs, acc = reference_states(reference, t + dt * np.arange(horizon + 1))
    return np.hstack([refs, acc])


def _triple(values: Any) -> str:
    return "(" + ", ".join(f"{float(v):g}" for v in values) + ")"


def _fmt(values: Any) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _check_files(mpc: NMPC, reference: Any, sampled: bool, duration: float, wind: str) -> tuple[dict[str, bytes],
                                                                                                     dict[str, Any]]:
    """check/inputs.txt and check/expected.txt: the Python NMPC in closed loop on the plant for ``duration``
    seconds under the ``wind`` spec, then a non-finite state and the last state again, with its commands."""
    from mrctrl.simulation import simulate
    from mrctrl.wind import parse_wind_spec

    N, dt = mpc.config.horizon, mpc.config.dt
    inputs, expected = [], []
    counts: dict[str, int] = {}

    def record(t: float, x: np.ndarray) -> Any:
        result = mpc.step(t, x)
        row = [_fmt([t]), _fmt(x)]
        if sampled:
            row.append(_fmt(reference_samples(reference, t, N, dt)))
        inputs.append(" ".join(row))
        expected.append(f"{_fmt(result.omega_squared)} {result.status.value} {result.fallback_source.value}")
        counts[result.status.value] = counts.get(result.status.value, 0) + 1
        return result

    class Recorder:
        period = mpc.period

        def __init__(self) -> None:
            self.last: tuple[float, np.ndarray] = (0.0, np.zeros(N_QUATERNION_STATES))

        def step(self, t: float, x: np.ndarray) -> Any:
            self.last = (float(t), np.array(x, dtype=float))
            return record(float(t), np.array(x, dtype=float))

    mpc.reset()
    rec = Recorder()
    x0 = reference.initial_state() if callable(getattr(reference, "initial_state", None)) else None
    try:
        simulate(mpc.airframe, duration, x0=x0, controller=rec, wind=parse_wind_spec(wind))
        t_last, x_last = rec.last
        record(t_last + mpc.period, np.full(N_QUATERNION_STATES, np.nan))  # refused: the previous plan
        record(t_last + 2 * mpc.period, x_last)  # and back
    finally:
        mpc.reset()
    files = {"check/inputs.txt": ("\n".join(inputs) + "\n").encode(),
             "check/expected.txt": ("\n".join(expected) + "\n").encode()}
    return files, {"steps": len(inputs), "duration": duration, "wind": wind, "status_counts": counts}


# ====================================================================== the result
@dataclass(frozen=True)
class MPCExport:
    """An exported NMPC folder (see :func:`export_mpc_c`).

    Attributes
        out_dir: the folder; ``files``: every file written, relative to it (the manifest last).
        prefix: the C prefix of the API (``<prefix>_step``, ``<PREFIX>_HORIZON``, ...); ``header``: ``<prefix>.h``.
        airframe_name, n_rotors, failed_rotors (0-based); horizon, dt [s], period [s].
        sampled_reference: whether ``<prefix>_step`` takes reference samples; ``reference``: the
            description of the built-in reference (or of the one the check data sampled).
        observer: whether the step updates the disturbance observer.
        u_min, u_max, hover_command: (n,) [rad^2/s^2] as in the C constants; ``omega_max_squared``.
        workspace_bytes: the static HPIPM workspace; ``check_steps``: rows of ``check/``.
        n_states: model states per plan node (12 Euler; 12 + n with ``MPCConfig.motor_model``).
        controller: the Python :class:`~controllers.mpc.NMPC` the C code was generated from.
    """

    out_dir: Path
    prefix: str
    header: Path
    files: tuple[str, ...]
    airframe_name: str
    n_rotors: int
    failed_rotors: tuple[int, ...]
    horizon: int
    dt: float
    period: float
    sampled_reference: bool
    reference: str
    observer: bool
    u_min: np.ndarray = field(repr=False)
    u_max: np.ndarray = field(repr=False)
    hover_command: np.ndarray = field(repr=False)
    omega_max_squared: float = field(repr=False, default=1.0)
    workspace_bytes: int = 0
    check_steps: int = 0
    n_states: int = 12
    format_version: int = EXPORT_FORMAT_VERSION
    controller: NMPC | None = field(default=None, repr=False, compare=False)

    @property
    def library(self) -> Path:
        """``lib<prefix>.a`` (after :meth:`build`)."""
        return self.out_dir / f"lib{self.prefix}.a"

    @property
    def shared_library(self) -> Path:
        """``lib<prefix>.so`` (after :meth:`build`), what :meth:`load` opens."""
        return self.out_dir / f"lib{self.prefix}.so"

    @property
    def cli(self) -> Path:
        """``mpc_cli`` (after :meth:`build`)."""
        return self.out_dir / "mpc_cli"

    @property
    def bench_program(self) -> Path:
        """``mpc_bench`` (after ``build(bench=True)``)."""
        return self.out_dir / "mpc_bench"

    def build(self, *, bench: bool = False, cflags: str | None = None, jobs: int = 2) -> CBuild:
        """Run ``make`` in the folder (``make bench`` with ``bench``); ``cflags`` overrides CFLAGS (default
        -O2). Raises :class:`ExportError` with the compiler output if it fails, or if no C compiler or make is
        found."""
        log = _make(self.out_dir, ["bench" if bench else "all"], cflags, jobs)
        return CBuild(self.library, self.cli, self.bench_program if bench else None, log)

    def check(self, *, cflags: str | None = None) -> str:
        """``make check``: this build against the Python NMPC's commands in ``check/``; returns its summary line.
        Raises :class:`ExportError` when it fails."""
        lines = _make(self.out_dir, ["check"], cflags, 1).strip().splitlines()
        return lines[-1] if lines else ""

    def load(self, reference: Any = None) -> CompiledMPC:
        """The built ``lib<prefix>.so`` through ctypes, as a :class:`CompiledMPC` (a Controller for
        :func:`mrctrl.simulation.simulate`); ``reference``: what it samples for a sampled-reference export."""
        return CompiledMPC(self, reference)


def _make(out_dir: Path, targets: list[str], cflags: str | None, jobs: int) -> str:
    """Run ``make TARGETS`` in ``out_dir``; its output, or :class:`ExportError` with it."""
    missing = missing_build_tools()
    if missing:
        raise ExportError(f"cannot build {out_dir}: {missing}")
    cmd = [shutil.which("make") or "make", "-s", "-C", str(out_dir), f"-j{max(1, int(jobs))}", *targets,
           f"CC={compiler()}"]
    if cflags is not None:
        cmd.append(f"CFLAGS={cflags}")
    proc = subprocess.run(cmd, capture_output=True, text=True)
    log = proc.stdout + proc.stderr
    if proc.returncode != 0:
        raise ExportError(f"`make {' '.join(targets)}` in {out_dir} failed ({' '.join(cmd)}):\n{log[-3000:]}")
    return log


@dataclass(frozen=True)
class CStepResult:
    """One step of the C controller (a :class:`~mrctrl.protocols.ControlOutput`): the command (n,)
    [rad^2/s^2], its :class:`MPCStatus` and :class:`FallbackSource`, the disturbance used (6,), the cost, QPs
    solved, the certificate's residuals, whether HPIPM's robust mode ran, where the last QP's answer came from
    (``riccati``: 1 the Riccati active-set solver of :mod:`controllers.mpc.riccati`, 3 its interior-point phase
    (polished), 2 HPIPM's polished by it, 0 HPIPM's), and the wall time of the ctypes call [s]."""

    omega_squared: np.ndarray
    status: MPCStatus
    fallback_source: FallbackSource
    disturbance: np.ndarray
    t: float
    cost: float
    iterations: int
    primal_residual: float
    dual_residual: float
    second_attempt: bool
    riccati: int
    solve_time: float

    @property
    def fallback(self) -> bool:
        """True when the command is not the new plan's (the status is a failure)."""
        return self.fallback_source is not FallbackSource.NONE


class CompiledMPC:
    """The exported C controller loaded through ctypes (``lib<prefix>.so``): ``step(t, state)`` as
    :meth:`controllers.mpc.NMPC.step`, ``solve(t, state, disturbance)``, ``reset()``, ``plan()``, ``period``
    - a :class:`~mrctrl.protocols.Controller`. For a sampled-reference export, ``reference`` (an object with
    ``sample(t)``) is sampled in Python (:func:`reference_samples`) unless samples are given to ``step``.
    The library's memory is static: every CompiledMPC of one export shares one controller."""

    def __init__(self, export: MPCExport, reference: Any = None) -> None:
        if not export.shared_library.exists():
            raise ExportError(f"{export.shared_library} is not built: call build() first")
        if export.sampled_reference and reference is not None and not callable(getattr(reference, "sample", None)):
            raise InputError(f"reference must have a sample(t) method, got {type(reference).__name__}")
        self.export = export
        self.reference = reference
        self.period = export.period
        n, p = export.n_rotors, export.prefix
        fields = []
        for name, ctype, length, _ in _RESULT_FIELDS:
            base = ctypes.c_double if ctype == "double" else ctypes.c_int
            fields.append((name, base if length is None else base * (n if length == "n" else int(length))))
        self._Result = type(f"{p}_result", (ctypes.Structure,), {"_fields_": fields})
        self._lib = ctypes.CDLL(str(export.shared_library))
        dbl = ctypes.POINTER(ctypes.c_double)
        self._step = getattr(self._lib, f"{p}_step")
        self._step.argtypes = [ctypes.c_double, dbl, dbl, ctypes.POINTER(self._Result)]
        self._solve = getattr(self._lib, f"{p}_solve")
        self._solve.argtypes = [ctypes.c_double, dbl, dbl, dbl, ctypes.POINTER(self._Result)]
        self._plan = getattr(self._lib, f"{p}_plan")
        self._plan.argtypes = [dbl, dbl, dbl]
        self._estimate = getattr(self._lib, f"{p}_disturbance_estimate")
        self._estimate.argtypes = [dbl]
        self._reset = getattr(self._lib, f"{p}_reset")
        for name in ("workspace_bytes", "workspace_peak"):
            getattr(self._lib, f"{p}_{name}").restype = ctypes.c_size_t
        self._result = self._Result()
        self._state = np.zeros(N_QUATERNION_STATES)
        self._reference = np.zeros((export.horizon + 1) * REFERENCE_COLUMNS)
        self._disturbance = np.zeros(6)

    @staticmethod
    def _ptr(a: np.ndarray) -> Any:
        return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))

    def reset(self) -> None:
        """Forget the plan, the last command and the observer."""
        self._reset()

    def _inputs(self, t: float, state: Any, reference: Any) -> Any:
        x = np.asarray(state, dtype=float).reshape(-1)
        if x.shape != (N_QUATERNION_STATES,):
            raise InputError(f"state must have 13 elements (the quaternion state), got shape {x.shape}")
        np.copyto(self._state, x)
        if not self.export.sampled_reference:
            return None
        if reference is None:
            if self.reference is None:
                raise InputError("this export takes reference samples: give reference= to load() or to step()")
            reference = reference_samples(self.reference, t, self.export.horizon, self.export.dt)
        samples = np.asarray(reference, dtype=float).reshape(-1)
        if samples.size != self._reference.size:
            raise InputError(f"reference must have {(self.export.horizon + 1)} x {REFERENCE_COLUMNS} numbers, got "
                             f"{samples.size}")
        np.copyto(self._reference, samples)
        return self._ptr(self._reference)

    def _wrap(self, start: float) -> CStepResult:
        r = self._result
        n = self.export.n_rotors
        return CStepResult(np.array(r.omega_squared[:n]), MPCStatus(STATUS_NAMES[r.status]),
                           FallbackSource(FALLBACK_NAMES[r.fallback]), np.array(r.disturbance[:6]), float(r.t),
                           float(r.cost), int(r.iterations), float(r.primal_residual), float(r.dual_residual),
                           bool(r.second_attempt), int(r.riccati), time.perf_counter() - start)

    def step(self, t: float, state: Any, reference: Any = None) -> CStepResult:
        """``<prefix>_step``: observer update (when exported) and one RTI step at ``t`` [s] from the 13-state
        measurement; ``reference``: (N+1, 15) samples for a sampled-reference export (default: sample the
        ``reference`` given to :meth:`MPCExport.load`)."""
        ref = self._inputs(float(t), state, reference)
        start = time.perf_counter()
        self._step(float(t), self._ptr(self._state), ref, ctypes.byref(self._result))
        return self._wrap(start)

    def solve(self, t: float, state: Any, disturbance: Any, reference: Any = None) -> CStepResult:
        """``<prefix>_solve``: the step with the disturbance (6,) [N (E), N m (B)] given (the observer is not
        updated)."""
        ref = self._inputs(float(t), state, reference)
        d = np.asarray(disturbance, dtype=float).reshape(-1)
        if d.shape != (6,):
            raise InputError(f"disturbance must be 6 numbers, got shape {d.shape}")
        np.copyto(self._disturbance, d)
        start = time.perf_counter()
        self._solve(float(t), self._ptr(self._state), ref, self._ptr(self._disturbance), ctypes.byref(self._result))
        return self._wrap(start)

    def plan(self) -> tuple[float, np.ndarray, np.ndarray] | None:
        """The last usable plan: (t0 [s], model states (N+1, nx: 12 Euler, then the motor states of a motor
        model), inputs omega^2 (N, n) [rad^2/s^2]) or None."""
        N, n = self.export.horizon, self.export.n_rotors
        t0, X, U = np.zeros(1), np.zeros((N + 1, self.export.n_states)), np.zeros((N, n))
        if not self._plan(self._ptr(t0), self._ptr(X), self._ptr(U)):
            return None
        return float(t0[0]), X, U

    @property
    def disturbance_estimate(self) -> np.ndarray:
        """The observer's current estimate (6,) [N (E), N m (B)]."""
        d = np.zeros(6)
        self._estimate(self._ptr(d))
        return d

    @property
    def workspace(self) -> tuple[int, int]:
        """(HPIPM's static workspace [bytes], the most any QP of this process took from it)."""
        p = self.export.prefix
        return int(getattr(self._lib, f"{p}_workspace_bytes")()), int(getattr(self._lib, f"{p}_workspace_peak")())


# ====================================================================== the export
def _observer_settings(mpc: NMPC) -> dict[str, Any]:
    obs = mpc.observer
    if obs is None:
        return {"observer": 0, "mass": 1.0, "tau_force": 1.0, "tau_torque": 1.0, "estimate_torque": 0,
                "max_force": 0.0, "max_torque": 0.0, "inertia": np.eye(3), "substeps": 1, "rotor_aerodynamics": False}
    if type(obs) is not DisturbanceObserver:
        raise InputError(f"the NMPC's observer must be a controllers.observer.DisturbanceObserver to be exported, "
                         f"got {type(obs).__name__}")
    if obs.motor is not None:
        raise InputError("the NMPC's observer has a motor model (DisturbanceObserver motor_model=True; an NMPC with "
                         "motor_model builds one for vehicles like the 30 g quadrotor, controllers.observer."
                         "fast_torque_observer), which the C export does not carry: export an NMPC built with "
                         "observer=ObserverConfig() (the observer without it) or observer=False")
    cfg = obs.config
    return {"observer": 1, "mass": float(obs.airframe.mass), "tau_force": obs.force_time_constant,
            "tau_torque": obs.torque_time_constant, "estimate_torque": int(bool(cfg.estimate_torque)),
            # the clamps the Python observer uses (its defaults resolved at construction)
            "max_force": float(obs._max_force), "max_torque": float(obs._max_torque),
            "inertia": np.asarray(obs.airframe.inertia_matrix, dtype=float), "substeps": int(obs.substeps),
            "rotor_aerodynamics": obs.rotor_aerodynamics}


def export_mpc_c(mpc: NMPC, out_dir: str | os.PathLike[str], *, prefix: str = "mrctrl_mpc",
                 sampled_reference: bool | None = None, check_duration: float = 1.0,
                 check_wind: str = "1cos:4,0.6,0.3") -> MPCExport:
    """Write the C99 NMPC of ``mpc`` (an :class:`~controllers.mpc.NMPC` with solver ``"fast"``) into
    ``out_dir`` and return an :class:`MPCExport`.

    Everything the controller does comes from ``mpc``: airframe (failed rotors included), horizon, dt,
    control period, weights, bounds (idle speed, tilt, rate limit), iteration limit, wind, observer (its
    settings, or none) and reference. ``sampled_reference``: None - built in when ``mpc.reference`` has a
    symbolic form (:func:`mrctrl.references.has_symbolic_form`), else sampled; True - always sampled (the C
    caller passes (N+1) x 15 samples each step; ``mpc.reference`` is what the check data sample); False -
    built in (InputError if it cannot be). ``prefix``: lower-case C identifier (up to 40 characters).
    ``check_duration`` [s] and ``check_wind`` (a ``mrctrl.wind`` spec): the closed loop of ``check/``, run
    with ``mpc`` at export time (``mpc`` is reset before and after).

    Files (each written atomically; the manifest ``mrctrl_export.json`` -- format version, airframe, settings,
    HPIPM/BLASFEO origin, SHA-256 of every file -- last, so its presence marks a complete export):
    ``<prefix>.h`` (the API and its state/reference/parameter interface), ``<prefix>.c``,
    ``<prefix>_generated.c/.h`` (CasADi-generated, patched), ``hpipm/`` (HPIPM and BLASFEO: libraries,
    headers, licences), ``mpc_cli.c``, ``mpc_check.c`` with ``check/``, ``mpc_bench.c``, ``Makefile``,
    ``README.md``. An existing ``out_dir`` must be empty or hold an earlier export (whose stale files are
    removed).
    """
    if not isinstance(mpc, NMPC):
        raise InputError(f"mpc must be a controllers.mpc.NMPC, got {type(mpc).__name__}")
    if mpc.predictor is not None:
        raise InputError("the NMPC has a latency predictor (controllers.latency), which the C export does not carry "
                         "yet: export an NMPC built with latency=None and predict in the flight code's estimator")
    if not isinstance(prefix, str) or not _PREFIX_RE.fullmatch(prefix) or prefix.startswith(("casadi", "hpipm",
                                                                                                "blasfeo", "d_")):
        raise InputError(f"prefix must be a lower-case C identifier of 1-40 characters (letters, digits, _), not "
                         f"starting with 'casadi', 'hpipm', 'blasfeo' or 'd_', got {prefix!r}")
    if not (isinstance(check_duration, (int, float)) and math.isfinite(check_duration) and check_duration > 0):
        raise InputError(f"check_duration must be > 0 s, got {check_duration!r}")
    from mrctrl.wind import parse_wind_spec

    parse_wind_spec(check_wind)  # InputError naming a bad spec, before any work
    backend = mpc._backend  # the NMPC's own "fast" step (one source for Python and C)
    if not isinstance(backend, StructuredRTI):
        raise InputError(f"only the NMPC's 'fast' solver (the compiled RTI on HPIPM) can be exported, this one uses "
                         f"{mpc.solver!r}")
    cfg = mpc.config
    if cfg.raise_on_failure:
        raise InputError("raise_on_failure has no C equivalent (the C step always returns a command): export an "
                         "NMPC with raise_on_failure=False")
    if cfg.recovery:
        raise InputError(f"the C step has no recovery stage (this NMPC has recovery={cfg.recovery!r}: after a failed "
                         "step Python would re-seed the iteration, C applies the previous plan); export an NMPC "
                         "with recovery=() so that Python and C behave alike")
    reference = mpc.reference
    symbolic = has_symbolic_form(reference)
    if sampled_reference is None:
        sampled = not symbolic
    elif sampled_reference is False and not symbolic:
        raise InputError(f"the reference {type(reference).__name__} has no symbolic form: it can only be exported as "
                         f"samples (sampled_reference=True or None)")
    else:
        sampled = bool(sampled_reference)
    obs = _observer_settings(mpc)
    out = Path(out_dir).expanduser()
    old_files = _prepare_out_dir(out)
    hpipm_files = hpipm_bundle()

    ocp = mpc.ocp
    af = mpc.airframe
    n, N = af.n_rotors, ocp.N
    rti, structure = _rti_function(backend, None if sampled else reference, f"{prefix}_rti")
    observer = observer_function(af, obs["substeps"], f"{prefix}_observer", obs["rotor_aerodynamics"])
    code, gen_header = _generate([rti, observer], f"{prefix}_generated")
    code = UNUSED_PARAMETERS_OFF + patch_static_workspace(backend.codegen_patch(code, persistent=False), prefix)
    unknown = [h for h in _INCLUDE.findall(code)
               if h.startswith(("hpipm", "blasfeo")) and f"include/{h}" not in hpipm_files]
    if unknown:
        raise ExportError(f"the generated code includes {', '.join(unknown)}, which the export does not bundle")
    workspace, block_sizes = hpipm_workspace_bytes(code, structure)
    check, check_info = _check_files(mpc, reference, sampled, float(check_duration), check_wind)

    lower, upper = af.rotor_limits()
    u_scale = float(ocp.u_scale)
    hover_n = np.asarray(ocp.u_hover_n, dtype=float)
    hover_command = np.clip(hover_n * u_scale, lower, upper)
    describe = reference.describe() if callable(getattr(reference, "describe", None)) else type(reference).__name__
    if sampled:
        reference_note = "sampled, passed to each step"
        reference_doc = (f"sampled - each call of {prefix}_step takes {N + 1} x 15 numbers, row k the\n"
                         f" * reference at t + k {cfg.dt:g} s (k = 0..{N}): [x, y, z (E, m), roll, pitch, yaw (ZYX, "
                         f"rad, yaw continuous\n * over the rows), vx, vy, vz (E, m/s), p, q, r (B, rad/s), "
                         f"ax, ay, az (E, m/s^2)] - as\n * mrctrl.references.reference_states gives them "
                         f"(body rates from the Euler rates).")
    else:
        reference_note = f"built in: {describe}"
        reference_doc = (f"built in - {_c_text(describe)} (its formulas are constants of\n * {prefix}_generated.c; "
                         f"times are the t given to {prefix}_step); pass NULL.")
    failed_note = f", failed rotors (0-based) {list(af.failed_rotors)}" if af.failed_rotors else ""
    w = cfg.weights
    settings_note = (f"weights position {_triple(w.position)}, attitude {_triple(w.attitude)}, velocity "
                     f"{_triple(w.velocity)}, rates {_triple(w.rates)}, input {w.input:g}, terminal {w.terminal};\n"
                     f" * rotors planned above {cfg.idle_speed_fraction:g} omega_max (idle); rate limit "
                     f"{'none' if cfg.rate_limit is None else f'{cfg.rate_limit:g} rad^2/s^3'}; tilt bound "
                     f"{'none' if cfg.max_tilt_deg is None else f'{cfg.max_tilt_deg:g} deg'}; "
                     f"{cfg.iteration_limit} QP(s) per step")
    static_bytes = (8 * (rti.sz_w() + rti.sz_iw() + observer.sz_w() + observer.sz_iw()) + workspace
                    + 8 * ((N + 1) * ocp.nx * 3 + (N + 1) * N_EULER_STATES * 2 + N * n * 4 + 3 * (N + 1)))
    result_fields = "\n".join(
        f"    {ctype} {name}{'' if length is None else '[' + (str(n) if length == 'n' else length) + ']'};"
        f"  /* {comment.replace('<prefix>', prefix)} */" for name, ctype, length, comment in _RESULT_FIELDS)
    values = {
        "prefix": prefix, "PREFIX": prefix.upper(), "n": n, "format_version": EXPORT_FORMAT_VERSION,
        "n_motor": ocp.n_motor, "nx_model": ocp.nx, "motor_tau": _c_number(ocp.motor_time_constant or 1.0),
        "airframe": _c_text(af.name), "failed_note": failed_note, "horizon": N, "dt": _c_number(cfg.dt),
        "period": _c_number(cfg.period), "reference_note": _c_text(reference_note), "reference_doc": reference_doc,
        "observer_note": "on" if obs["observer"] else "off", "casadi_version": ca.__version__,
        "sampled": int(sampled), "observer": obs["observer"], "u_scale": _c_number(u_scale),
        "result_fields": result_fields, "static_kib": f"{static_bytes / 1024:.0f}",
        "hpipm_kib": f"{workspace / 1024:.0f}", "hpipm_bytes": str(workspace),
        "iteration_limit": cfg.iteration_limit, "sqp_tolerance": _c_number(cfg.tolerance),
        "certificate_tolerance": _c_number(backend.certificate_tolerance),
        "u_min": _c_array(lower), "u_max": _c_array(upper), "hover_command": _c_array(hover_command),
        "configuration": _c_array(backend.configuration_in), "n_configuration": str(backend.configuration_in.size),
        "wind": _c_array(mpc.wind), "hover_n": _c_array(hover_n), "lower_n": _c_array(ocp.bounds.u_lower),
        "upper_n": _c_array(ocp.bounds.u_upper), "mass": _c_number(obs["mass"]),
        "tau_force": _c_number(obs["tau_force"]), "tau_torque": _c_number(obs["tau_torque"]),
        "estimate_torque": obs["estimate_torque"], "max_force": _c_number(obs["max_force"]),
        "max_torque": _c_number(obs["max_torque"]), "inertia": _c_array(obs["inertia"]),
        "status_names": ", ".join(f'"{s}"' for s in STATUS_NAMES),
        "fallback_names": ", ".join(f'"{s}"' for s in FALLBACK_NAMES),
        "check_tolerance": _c_number(CHECK_TOLERANCE * u_scale),
        "reference_row_note": f", then the {N + 1} x 15 reference samples" if sampled else "",
        "hpipm_commit": HPIPM_COMMIT, "blasfeo_commit": BLASFEO_COMMIT, "settings_note": settings_note,
    }
    values["status_enum"] = ",\n".join(f"    {prefix.upper()}_{name.upper()} = {i}"
                                       for i, name in enumerate(STATUS_NAMES))
    values["fallback_enum"] = ",\n".join(f"    {prefix.upper()}_FALLBACK_{name.upper()} = {i}"
                                         for i, name in enumerate(FALLBACK_NAMES))
    values["banner"] = T.BANNER.substitute(values)
    files: dict[str, bytes] = {
        f"{prefix}.h": T.HEADER.substitute(values).encode(),
        f"{prefix}.c": T.WRAPPER.substitute(values).encode(),
        f"{prefix}_generated.c": code.encode(),
        f"{prefix}_generated.h": gen_header.encode(),
        "mpc_cli.c": T.CLI.substitute(values).encode(),
        "mpc_check.c": T.CHECK.substitute(values).encode(),
        "mpc_bench.c": T.BENCH.substitute(values).encode(),
        **check,
        "Makefile": T.MAKEFILE.substitute(values).encode(),
        "README.md": T.README.substitute(values).encode(),
        **{f"hpipm/{rel}": data for rel, data in hpipm_files.items()},
    }
    out.mkdir(parents=True, exist_ok=True)
    for rel, data in files.items():
        write_bytes(out / rel, data)
    for rel in old_files:  # stale files of an earlier export (another prefix)
        target = (out / rel).resolve()
        if rel not in files and out.resolve() in target.parents and target.is_file():
            target.unlink()
    manifest = {
        "schema": SCHEMA, "format_version": EXPORT_FORMAT_VERSION, "airframe": af.name, "n_rotors": n,
        "n_states": ocp.nx, "motor_model": bool(ocp.n_motor), "rotor_aerodynamics": cfg.rotor_aerodynamics,
        "failed_rotors": list(af.failed_rotors), "prefix": prefix,
        "controller": {"solver": "fast", "horizon": N, "dt": cfg.dt, "period": cfg.period, "substeps": cfg.substeps,
                       "weights": {"position": list(w.position), "attitude": list(w.attitude),
                                   "velocity": list(w.velocity), "rates": list(w.rates), "input": w.input,
                                   "terminal": w.terminal, "terminal_scale": w.terminal_scale},
                       "rate_limit": cfg.rate_limit, "max_tilt_deg": cfg.max_tilt_deg,
                       "idle_speed_fraction": cfg.idle_speed_fraction, "iteration_limit": cfg.iteration_limit,
                       "tolerance": cfg.tolerance, "authority_threshold": cfg.authority_threshold,
                       "wind": mpc.wind.tolist(), "certificate_tolerance": backend.certificate_tolerance,
                       "hpipm_tolerance": backend.hpipm_tolerance, "retry_mode": HPIPM_RETRY[0]},
        "reference": {"sampled": sampled, "description": describe, "type": type(reference).__name__,
                      "columns": ["x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz", "p", "q", "r", "ax", "ay",
                                  "az"] if sampled else None},
        "observer": None if not obs["observer"] else {
            k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in obs.items() if k != "observer"},
        "u_min": lower.tolist(), "u_max": upper.tolist(), "hover_command": hover_command.tolist(),
        "omega_max_squared": u_scale, "status_codes": dict(enumerate(STATUS_NAMES)),
        "fallback_codes": dict(enumerate(FALLBACK_NAMES)),
        "qp": {"structure": structure, "hpipm_blocks_bytes": block_sizes, "workspace_bytes": workspace},
        "casadi_version": ca.__version__,
        "hpipm": {"origin": f"the CasADi {ca.__version__} wheel's shared libraries (BLASFEO generic target)",
                  "hpipm_commit": HPIPM_COMMIT, "blasfeo_commit": BLASFEO_COMMIT, "licence": "BSD-2-Clause",
                  "platform": sys.platform},
        "check": {**check_info, "tolerance_of_omega_max_squared": CHECK_TOLERANCE},
        "files": {rel: hashlib.sha256(data).hexdigest() for rel, data in sorted(files.items())},
    }
    write_bytes(out / MANIFEST_NAME, (json.dumps(json_safe(manifest), indent=2, allow_nan=False) + "\n").encode())
    return MPCExport(out_dir=out, prefix=prefix, header=out / f"{prefix}.h", files=(*sorted(files), MANIFEST_NAME),
                     airframe_name=af.name, n_rotors=n, failed_rotors=tuple(af.failed_rotors), horizon=N, dt=cfg.dt,
                     period=cfg.period, sampled_reference=sampled, reference=describe, observer=bool(obs["observer"]),
                     u_min=lower, u_max=upper, hover_command=hover_command, omega_max_squared=u_scale,
                     workspace_bytes=workspace, check_steps=check_info["steps"], n_states=ocp.nx, controller=mpc)


__all__ = ["export_mpc_c", "MPCExport", "CompiledMPC", "CStepResult", "hpipm_bundle", "hpipm_workspace_bytes",
           "patch_static_workspace", "observer_function", "reference_samples", "EXPORT_FORMAT_VERSION", "SCHEMA",
           "HPIPM_COMMIT", "BLASFEO_COMMIT", "CHECK_TOLERANCE", "STATUS_NAMES", "FALLBACK_NAMES",
           "REFERENCE_COLUMNS", "ExportError"]
