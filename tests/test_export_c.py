"""The C export of the QP allocator: built with the system compiler, run through ``allocate_cli`` and compared
with the Python :class:`QPAllocator` (same DAQP, so the commands agree far inside the 1e-9 of hover asked).

The builds are made once per test session (one folder per allocator); without a C compiler or make, or
without the DAQP 0.5.1 sources (cached, else downloaded from PyPI once), the tests that need them skip.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from controllers.allocation import AllocationStatus, QPAllocator
from controllers.export_c import (
    DAQP_VERSION,
    EXPORT_FORMAT_VERSION,
    MANIFEST_NAME,
    CExport,
    ExportError,
    export_allocator_c,
    find_daqp_source,
    missing_build_tools,
)
from mrctrl import airframes
from mrctrl.codegen import compiler
from mrctrl.errors import InputError
from mrctrl.trim import hover_wrench

EXACT = 1e-9  # of max(hover command), the agreement asked for
HEXA = airframes.default(tilt_deg=20, scheme="tangential")
CASES = {
    "nominal": (HEXA, None),
    "priorities": (HEXA, "default"),
    "failed": (HEXA.with_failed_rotors([0]), None),
    "failed_priorities": (HEXA.with_failed_rotors([3]), "default"),
    # redundant (rank 4 < 6 rotors): Python's fast path takes its native C solver, the export the DAQP levels
    "flat": (airframes.default(), None),
}
N_PER_CASE = 3000  # 5 cases x 3000 = 15,000 wrenches through the C program


def wrench_set(alloc: QPAllocator, n: int, seed: int) -> np.ndarray:
    """Half attainable by construction (E_B u for u uniform within the limits), half around hover with large
    perturbations (mostly saturating), and a few extremes."""
    rng = np.random.default_rng(seed)
    p = alloc.problem
    n_att = n // 2
    attainable = rng.uniform(p.u_min, p.u_max, size=(n_att, p.n)) @ p.E.T
    around = hover_wrench(alloc.airframe) + (rng.normal(size=(n - n_att - 6, 6)) * np.r_[6, 6, 12, 1.5, 1.5, 0.6]
                                             * rng.uniform(0.2, 3.0, size=(n - n_att - 6, 1)))
    weight = alloc.airframe.weight
    extremes = np.array([np.zeros(6), [0, 0, 100 * weight, 0, 0, 0], [0, 0, -weight, 0, 0, 0],
                         [0, 0, weight, 0, 0, 50.0], [1e6, -1e6, 1e6, 1e5, -1e5, 1e5], [0, 0, weight, 0, 0, 0]])
    W = np.vstack([attainable, around, extremes])
    return W[rng.permutation(W.shape[0])]


@pytest.fixture(scope="session")
def daqp_source() -> Path:
    try:
        return find_daqp_source()
    except ExportError as exc:
        pytest.skip(f"DAQP {DAQP_VERSION} sources unavailable (not cached, download failed): {exc}")


@pytest.fixture(scope="session")
def built(tmp_path_factory, daqp_source) -> dict[str, CExport]:
    missing = missing_build_tools()
    if missing:
        pytest.skip(f"cannot build the C export: {missing}")
    root = tmp_path_factory.mktemp("export_c")
    exports = {name: export_allocator_c(af, root / name, priorities=prio, daqp_source=daqp_source)
               for name, (af, prio) in CASES.items()}
    # every check fails at kkt_tolerance 1e-300: Python recovers by BVLS (FALLBACK), C returns the safe command
    exports["strict"] = export_allocator_c(HEXA, root / "strict", kkt_tolerance=1e-300, daqp_source=daqp_source,
                                           prefix="strict_alloc")
    # the strict one at -O0 (quicker to build; its exact rows then also check another optimisation level) and with
    # every warning an error (issue 24 E1: the generated code gave 25-51 -Wunused-* warnings)
    with ThreadPoolExecutor(2) as pool:
        list(pool.map(lambda e: e.build(jobs=1, bench=e.prefix == "strict_alloc",
                                        cflags="-O0 -Wall -Wextra -Werror" if e.prefix == "strict_alloc" else None),
                          exports.values()))
    return exports


@pytest.mark.parametrize("case", list(CASES))
def test_c_matches_python_allocator(built, case):
    export = built[case]
    alloc = export.allocator
    W = wrench_set(alloc, N_PER_CASE, seed=len(case))
    U, achieved, status = export.run_cli(W, achieved=True)
    ref = alloc.allocate_batch(W)
    py_status = np.array([s.value for s in ref.status])
    answered = np.isin(py_status, ["optimal", "saturated"])
    # both kinds of request are there in numbers (else the comparison would prove little)
    assert np.sum(py_status == "optimal") > 0.3 * len(W) and np.sum(py_status == "saturated") > 0.3 * len(W)
    assert np.mean(answered) > 0.99, dict(zip(*np.unique(py_status, return_counts=True), strict=True))
    hover = float(np.max(alloc.problem.hover_command))
    err = np.max(np.abs(U[answered] - ref.omega_squared[answered])) / hover
    assert err <= EXACT, f"max |u_c - u_py| / max(u_hover) = {err:.3g}"
    np.testing.assert_array_equal(status[answered], py_status[answered])
    np.testing.assert_allclose(achieved[answered], ref.achieved_wrench[answered], rtol=0,
                               atol=EXACT * alloc.airframe.weight)
    # where Python needed its recovery, C gives the safe command (C has no BVLS)
    assert np.all(status[~answered] == "solver_error")
    np.testing.assert_array_equal(U[~answered], np.broadcast_to(export.safe_command, U[~answered].shape))
    # always within the limits, failed rotors exactly off
    assert np.all(np.isfinite(U)) and np.all(U >= export.u_min) and np.all(U <= export.u_max)
    for i in alloc.airframe.failed_rotors:
        assert np.all(U[:, i] == 0.0)


def test_failed_checks_give_the_safe_command(built):
    export = built["strict"]
    W = wrench_set(export.allocator, 2000, seed=7)
    U, status = export.run_cli(W)
    ref = export.allocator.allocate_batch(W)
    fallback = np.array([s is AllocationStatus.FALLBACK for s in ref.status])
    # certificates that are not exactly 0 fail the tiny kkt_tolerance (~10 % of these calls)
    assert fallback.sum() > 50 and (~fallback).sum() > 50
    assert np.all(status[fallback] == "solver_error")
    np.testing.assert_array_equal(U[fallback], np.broadcast_to(export.safe_command, U[fallback].shape))
    ok = ~fallback
    hover = float(np.max(export.allocator.problem.hover_command))
    assert np.max(np.abs(U[ok] - ref.omega_squared[ok]), initial=0.0) / hover <= EXACT


def test_invalid_and_malformed_lines(built):
    export = built["nominal"]
    text = ("# comment\n\n0 0 25 0 0 0\nnan 0 0 0 0 0\n0 0 inf 0 0 0\n1 2 3\n0,0,25,0,0,0\n"
            "0 0 25 0 0 0 7\n")
    proc = subprocess.run([str(export.cli)], input=text, capture_output=True, text=True, timeout=30)
    lines = [line.split() for line in proc.stdout.splitlines()]
    assert [line[-1] for line in lines] == ["optimal", "invalid_input", "invalid_input", "invalid_input", "optimal",
                                            "invalid_input"]
    assert proc.returncode == 1 and "line 6 is not 6 numbers" in proc.stderr
    safe = np.array([[float(v) for v in line[:-1]] for line in lines[1:4]])
    np.testing.assert_array_equal(safe, np.broadcast_to(export.safe_command, safe.shape))
    clean = subprocess.run([str(export.cli)], input="0 0 25 0 0 0\n", capture_output=True, text=True, timeout=30)
    assert clean.returncode == 0
    # issue 24 E1: a NUL byte made the CLI skip the next line, so that the answers no longer lined up
    nul = subprocess.run([str(export.cli)], input=b"0 0 25\x00 0 0 0\n0 0 25 0 0 0\n0 0 24 0 0 0\n",
                         capture_output=True, timeout=30)
    answers = [line.split()[-1] for line in nul.stdout.decode().splitlines()]
    assert answers == ["invalid_input", "optimal", "optimal"] and nul.returncode == 1


def test_library_has_no_heap_allocation(built):
    """No object of the library refers to an allocator: the only external symbols are libm's and memset."""
    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("nm (binutils) not on PATH")
    for name in ("nominal", "priorities"):
        lib = built[name].library
        out = subprocess.run([nm, str(lib)], capture_output=True, text=True, check=True).stdout
        defined = {line.split()[-1] for line in out.splitlines() if len(line.split()) == 3}
        undefined = {line.split()[-1] for line in out.splitlines() if line.split()[:1] == ["U"]} - defined
        assert undefined <= {"sqrt", "fmax", "fmin", "fabs", "memset", "memcpy", "memmove"}, undefined


def test_bench_program_runs(built):
    export = built["strict"]
    text = "0 0 25 0 0 0\n1 0 25 0 0.2 0\n"
    proc = subprocess.run([str(export.bench_program), "1000", "2"], input=text, capture_output=True, text=True,
                          timeout=60, check=True)
    report = json.loads(proc.stdout)
    assert report["calls"] == 1000 and len(report["ns_per_call"]) == 2 and report["ns_per_call_min"] > 0
    assert sum(report["status_counts"].values()) == 2


def test_export_folder_header_and_manifest(built):
    export = built["failed"]
    header = export.header.read_text()
    assert f"export format {EXPORT_FORMAT_VERSION}" in header and HEXA.with_failed_rotors([0]).name in header
    assert "#define MRCTRL_ALLOC_N_ROTORS 6" in header and "rad^2/s^2" in header and "FLU" in header
    manifest = json.loads((export.out_dir / MANIFEST_NAME).read_text())
    assert manifest["format_version"] == EXPORT_FORMAT_VERSION and manifest["airframe"] == export.airframe_name
    assert manifest["failed_rotors"] == [0] and manifest["daqp_version"] == DAQP_VERSION
    for rel, digest in manifest["files"].items():
        assert hashlib.sha256((export.out_dir / rel).read_bytes()).hexdigest() == digest, rel
    assert (export.out_dir / "daqp" / "LICENSE").read_text().startswith("MIT License")
    assert "d_qp.success = 0;" in (export.out_dir / "mrctrl_alloc_qp.c").read_text()


def test_reexport_and_refusals(tmp_path, daqp_source):
    first = export_allocator_c(HEXA, tmp_path / "out", daqp_source=daqp_source, prefix="first")
    again = export_allocator_c(HEXA, tmp_path / "out", daqp_source=daqp_source, prefix="second")
    assert not (tmp_path / "out" / "first.h").exists() and again.header.exists()  # stale files removed
    assert first.files != again.files
    (tmp_path / "foreign").mkdir()
    (tmp_path / "foreign" / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="not empty"):
        export_allocator_c(HEXA, tmp_path / "foreign", daqp_source=daqp_source)
    for bad in ("Bad", "1abc", "daqp_x", "a-b", ""):
        with pytest.raises(InputError, match="prefix"):
            export_allocator_c(HEXA, tmp_path / "p", prefix=bad, daqp_source=daqp_source)
    with pytest.raises(InputError, match="does not exist"):
        export_allocator_c(HEXA, tmp_path / "q", daqp_source=tmp_path / "missing.tar.gz")
    with pytest.raises(InputError, match="Airframe"):
        export_allocator_c("hexa", tmp_path / "r", daqp_source=daqp_source)


def test_daqp_source_of_another_version_is_refused(tmp_path, daqp_source):
    src = tmp_path / "daqp"
    export_allocator_c(HEXA, tmp_path / "ok", daqp_source=daqp_source)
    (src / "include").mkdir(parents=True)
    (src / "src").mkdir()
    for h in (tmp_path / "ok" / "daqp").glob("*.h"):
        shutil.copy(h, src / "include" / h.name)
    for c in (tmp_path / "ok" / "daqp" / "src").glob("*.c"):
        shutil.copy(c, src / "src" / c.name)
    shutil.copy(tmp_path / "ok" / "daqp" / "LICENSE", src / "LICENSE")
    export_allocator_c(HEXA, tmp_path / "from_folder", daqp_source=src)  # an unpacked folder works
    types = src / "include" / "types.h"
    types.write_text(types.read_text().replace("c_float eta_prox;", "c_float eta_prox; c_float extra;"))
    with pytest.raises(InputError, match="types.h differs"):
        export_allocator_c(HEXA, tmp_path / "bad", daqp_source=src)


STATIC_DAQP_CHECK = r"""
#include <stdio.h>
#include "daqp/api.h"
#include "daqp_static_config.h"

/* min 0.5 x'Hx + f'x s.t. -1 <= x <= 1, H = [[2, 1], [1, 2]], f = [-6, 0]: x = (1, -0.5) */
int main(void) {
    double H[4] = {2, 1, 1, 2}, f[2] = {-6, 0}, lo[2] = {-1, -1}, hi[2] = {1, 1}, x[2], lam[2];
    int sense[2] = {0, 0}, busy, big, again;
    DAQPProblem qp = {.n = 2, .m = 2, .ms = 2, .H = H, .f = f, .A = NULL, .bupper = hi, .blower = lo,
                      .sense = sense};
    DAQPProblem large = qp;
    DAQPWorkspace work = {0}, other = {0};
    DAQPSettings settings;
    DAQPResult res;
    daqp_default_settings(&settings);
    work.settings = &settings;
    other.settings = &settings;
    res.x = x;
    res.lam = lam;
    if (setup_daqp(&qp, &work, NULL) != 1) return 10;
    busy = setup_daqp(&qp, &other, NULL);          /* the static workspace is taken */
    daqp_solve(&res, &work);
    work.settings = NULL;
    free_daqp_workspace(&work);
    free_daqp_ldp(&work);
    large.n = large.m = large.ms = MRCTRL_DAQP_N_MAX + 1;
    big = setup_daqp(&large, &other, NULL);        /* larger than the static workspace */
    work.settings = &settings;
    again = setup_daqp(&qp, &work, NULL);          /* free again after release */
    printf("%d %d %d %d %.17g %.17g\n", busy, big, again, res.exitflag, x[0], x[1]);
    return 0;
}
"""


def test_static_daqp_workspace_solves_and_guards(built, tmp_path):
    """The static replacement of DAQP's setup: solves a small QP, refuses a second set-up while the workspace
    is taken and a problem larger than it (the glue then reports a solver error)."""
    export = built["nominal"]
    src = tmp_path / "check.c"
    src.write_text(STATIC_DAQP_CHECK)
    exe = tmp_path / "check"
    subprocess.run([compiler(), "-std=c99", f"-I{export.out_dir}", f"-I{export.out_dir / 'daqp'}", str(src),
                    str(export.library), "-lm", "-o", str(exe)], check=True, capture_output=True)
    busy, big, again, exitflag, x0, x1 = subprocess.run([str(exe)], capture_output=True, text=True, check=True,
                                                        timeout=30).stdout.split()
    assert (int(busy), int(big), int(again), int(exitflag)) == (-100, -100, 1, 1)
    assert float(x0) == pytest.approx(1.0, abs=1e-12) and float(x1) == pytest.approx(-0.5, abs=1e-12)


def test_missing_daqp_source_is_explained(tmp_path, monkeypatch):
    monkeypatch.setenv("MRCTRL_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("MRCTRL_DAQP_SOURCE", raising=False)
    with pytest.raises(ExportError, match=r"pip download daqp==0\.5\.1 --no-binary daqp --no-deps"):
        find_daqp_source(download=False)
    with pytest.raises(InputError, match="not a readable DAQP sdist"):
        bad = tmp_path / "daqp-0.5.1.tar.gz"
        bad.write_bytes(b"not a tarball")
        export_allocator_c(HEXA, tmp_path / "out", daqp_source=bad)


def test_make_check_reproduces_the_python_answers(built):
    """``make check`` (written for users porting the build) passes on every build, -O0 included."""
    for export in built.values():
        proc = subprocess.run(["make", "-s", "-C", str(export.out_dir), "check", f"CC={compiler()}"],
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        assert "0 status mismatches, 0 commands off" in proc.stdout
        rows = (export.out_dir / "check" / "expected.txt").read_text().splitlines()
        assert len(rows) > 200 and rows[-1].endswith("invalid_input")


@pytest.mark.parametrize("name", ["flat", "nominal"])
def test_the_native_solver_is_exported_and_gives_the_python_commands_bit_for_bit(built, name):
    """The flat Hexa X (rank 4 < 6 rotors, redundant) and the tangential one (rank 6 = 6 rotors, unique):
    QPAllocator's fast path tries its native C solver first, so the export does too (the DAQP levels alone are
    up to 5e-6 of hover off on extreme requests)."""
    export = built[name]
    assert export.allocator.solver.native
    assert any(f.endswith("_native.c") for f in export.files)
    W = wrench_set(export.allocator, 1000, seed=11)
    U, _ = export.run_cli(W)
    np.testing.assert_array_equal(U, export.allocator.allocate_batch(W).omega_squared)
