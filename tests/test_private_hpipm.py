"""The NMPC keeps its own HPIPM when another build of HPIPM is loaded in the process (issue 24: acados'
``libhpipm.so`` / ``libblasfeo.so`` preloaded with RTLD_GLOBAL made the fast step exit or crash).

The foreign libraries here have CasADi's sonames and define every symbol CasADi's HPIPM and BLASFEO export;
each one ends the process with exit code 86 when called. A step that reaches any of them fails the test."""

from __future__ import annotations

import ctypes
import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from mrctrl import codegen, private_hpipm
from mrctrl.codegen import CodegenWarning, compiler

FOREIGN_EXIT = 86

SCRIPT = r"""
import ctypes, os, sys
for path in sys.argv[1:]:
    ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
import numpy as np
from controllers.mpc import NMPC
from mrctrl import airframes
from mrctrl.references import Hover

x = np.array([0.3, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0.0])
fast = NMPC(airframes.default(), reference=Hover())
fast._backend.use_qp_path("hpipm", Hover())  # every QP through HPIPM (the compiled step)
r = fast.step(0.0, x)
sqp = NMPC(airframes.default(), reference=Hover(), solver="sqp")  # CasADi's hpipm plugin at run time
s = sqp.step(0.0, x)
print(r.raw_status, s.status)
print(r.omega_squared.tobytes().hex(), r.cost.hex())
print(s.omega_squared.tobytes().hex(), s.cost.hex())
"""


def _nm_defined(lib: Path) -> list[str]:
    out = subprocess.run(["nm", "-D", "--defined-only", "--format=posix", str(lib)], capture_output=True,
                         text=True, check=True).stdout
    return sorted({line.split()[0].split("@")[0] for line in out.splitlines() if line.split()
                   and not line.startswith("_")})


def _foreign(tmp: Path, source: Path, soname: str) -> Path:
    """A library named ``soname`` that defines every symbol ``source`` exports, each exiting the process."""
    body = "".join(f"void {s}(void) {{ foreign(\"{s}\"); }}\n" for s in _nm_defined(source))
    src = tmp / f"{soname}.c"
    src.write_text("#include <stdio.h>\n#include <unistd.h>\n"
                   "static void foreign(const char* s) { fprintf(stderr, \"foreign HPIPM/BLASFEO called: %s\\n\", s);"
                   f" _exit({FOREIGN_EXIT}); }}\n{body}")
    out = tmp / soname
    subprocess.run([compiler(), "-shared", "-fPIC", "-O0", f"-Wl,-soname,{soname}", str(src), "-o", str(out)],
                   check=True, capture_output=True)
    return out


def foreign_libraries(tmp: Path) -> list[str]:
    """The foreign libraries, built in ``tmp``, in preload order (also used by ``bench/hostile_inputs.py``):
    BLASFEO under acados' soname (``libblasfeo.so``) and CasADi's (``libblasfeo.so.0``), then HPIPM."""
    root = private_hpipm.casadi_library_dir()
    return [str(_foreign(tmp, root / "libblasfeo.so", "libblasfeo.so")),
            str(_foreign(tmp, root / "libblasfeo.so", "libblasfeo.so.0")),
            str(_foreign(tmp, root / "libhpipm.so", "libhpipm.so"))]


@pytest.fixture(scope="module")
def foreign(tmp_path_factory) -> list[str]:
    return foreign_libraries(tmp_path_factory.mktemp("foreign"))


def _run(args: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", SCRIPT, *args], capture_output=True, text=True, timeout=600,
                          env={**os.environ, "PYTHONWARNINGS": "ignore"})


def test_a_foreign_hpipm_loaded_first_is_never_called(foreign):
    """With the foreign libraries preloaded RTLD_GLOBAL, the fast step (HPIPM for every QP) and the SQP
    solver (CasADi's hpipm plugin) run and give bit for bit the answers of a process without them."""
    with_foreign, alone = _run(foreign), _run([])
    assert alone.returncode == 0, alone.stderr[-2000:]
    assert with_foreign.returncode == 0, (with_foreign.returncode, with_foreign.stderr[-2000:])
    assert "foreign" not in with_foreign.stderr
    assert with_foreign.stdout == alone.stdout
    assert alone.stdout.startswith("hpipm")


def test_the_foreign_library_is_reached_without_the_private_copies(foreign):
    """The check of the test above can fail: linked against CasADi's own HPIPM (the fallback), the step
    calls the foreign one and the process exits with its code."""
    code = ("import mrctrl.private_hpipm as p; p._folder.append(None); exec(open(0).read())")
    done = subprocess.run([sys.executable, "-c", code, *foreign], input=SCRIPT, capture_output=True, text=True,
                          timeout=600, env={**os.environ, "PYTHONWARNINGS": "ignore"})
    assert done.returncode == FOREIGN_EXIT, (done.returncode, done.stderr[-2000:])
    assert "foreign HPIPM/BLASFEO called" in done.stderr


def test_the_copies_export_only_renamed_symbols():
    folder = private_hpipm.private_hpipm_folder()
    assert folder is not None and folder.name.startswith("private-hpipm-")
    root = private_hpipm.casadi_library_dir()
    for name in private_hpipm.LIBRARIES:
        names = _nm_defined(folder / f"lib{private_hpipm.PREFIX}{name}.so")
        assert names and all(s.startswith(private_hpipm.PREFIX) for s in names), name
        assert len(names) == len(_nm_defined(root / f"lib{name}.so"))
    lib = ctypes.CDLL(str(folder / f"lib{private_hpipm.PREFIX}hpipm.so"))
    assert hasattr(lib, "mrctrl_d_ocp_qp_ipm_solve") and not hasattr(lib, "d_ocp_qp_ipm_solve")
    header = (folder / "rename.h").read_text()
    assert "#define d_ocp_qp_ipm_solve mrctrl_d_ocp_qp_ipm_solve\n" in header
    flags = private_hpipm.hpipm_link_flags()
    assert flags[:2] == ("-include", str(folder / "rename.h")) and "-lmrctrl_hpipm" in flags


def test_without_patchelf_the_flags_fall_back_with_a_warning(monkeypatch):
    monkeypatch.setattr(private_hpipm, "_folder", [])
    monkeypatch.setattr(codegen, "_warned", set())
    monkeypatch.setattr(private_hpipm.shutil, "which", lambda name: None)
    monkeypatch.setattr(private_hpipm.sys, "executable", "/nonexistent/python")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        flags = private_hpipm.hpipm_link_flags()
    root = private_hpipm.casadi_library_dir()
    assert flags == (f"-L{root}", f"-Wl,-rpath,{root}", "-lhpipm", "-lblasfeo")
    messages = [str(w.message) for w in caught if issubclass(w.category, CodegenWarning)]
    assert any("'patchelf' is not installed" in m and "acados" in m for m in messages), messages


def test_a_second_builder_uses_the_folder_the_first_one_published(monkeypatch, tmp_path):
    """Two processes build at once: the second one's rename fails on the first one's complete folder, which it
    then uses, and its own temporary folder is removed."""
    monkeypatch.setenv("MRCTRL_CACHE_DIR", str(tmp_path))
    first = private_hpipm._private_folder([])
    calls: list[Path] = []
    real = private_hpipm._complete

    def complete(folder: Path) -> bool:  # the first look finds nothing: the folder is published meanwhile
        calls.append(folder)
        return real(folder) if len(calls) > 1 else False

    monkeypatch.setattr(private_hpipm, "_complete", complete)
    assert private_hpipm._private_folder([]) == first
    assert calls == [first, first]
    assert [p.name for p in tmp_path.iterdir()] == [first.name]


MEMSIZE = r"""
import ctypes, sys
for path in sys.argv[2:]:
    ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
from mrctrl import private_hpipm
lib = private_hpipm.hpipm_library() if sys.argv[1] == "private" else \
    ctypes.CDLL(str(private_hpipm.casadi_library_dir() / "libhpipm.so"))
for name in ("d_ocp_qp_dim_strsize", "d_ocp_qp_dim_memsize", "d_ocp_qp_memsize", "d_ocp_qp_sol_memsize"):
    getattr(lib, name).restype = ctypes.c_size_t
N = 20
ints = ctypes.c_int * (N + 1)
nx, nu, zeros = ints(*[12] * (N + 1)), ints(*([6] * N + [0])), ints(*[0] * (N + 1))
dim = ctypes.create_string_buffer(int(lib.d_ocp_qp_dim_strsize()))
mem = ctypes.create_string_buffer(int(lib.d_ocp_qp_dim_memsize(N)))
lib.d_ocp_qp_dim_create(N, dim, mem)
lib.d_ocp_qp_dim_set_all(nx, nu, nx, nu, zeros, zeros, dim)
print(int(lib.d_ocp_qp_memsize(dim)), int(lib.d_ocp_qp_sol_memsize(dim)))
"""


def test_the_exporters_hpipm_calls_from_python_take_the_private_copy(foreign):
    """controllers.export_mpc_c sizes HPIPM's workspace by calling HPIPM through ctypes: through hpipm_library
    (the private copy) a foreign HPIPM / BLASFEO loaded first is not reached; CasADi's own library is (its calls
    into BLASFEO resolve to the foreign one), so the check can fail."""
    def run(which, preload):
        return subprocess.run([sys.executable, "-c", MEMSIZE, which, *preload], capture_output=True, text=True,
                              timeout=300)

    alone, private, plain = run("private", []), run("private", foreign), run("casadi", foreign)
    assert alone.returncode == 0 and alone.stdout.split() and private.returncode == 0, private.stderr[-1000:]
    assert private.stdout == alone.stdout
    assert plain.returncode == FOREIGN_EXIT, (plain.returncode, plain.stdout, plain.stderr[-500:])
