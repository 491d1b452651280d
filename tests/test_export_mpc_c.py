"""The C export of the NMPC step (controllers.export_mpc_c): built with the system compiler, closed in the loop
with the Python plant through ctypes and held to the Python NMPC's applied inputs (1e-9 of omega_max^2) on
the flat default airframe, the tangential 20 deg tilt (with sampled references from C) and the paper's
radial 20 deg tilt; the fallback on a malformed state or reference; no heap allocation inside the call
(nm on the library, and allocations counted at run time through HPIPM and BLASFEO); the header, manifest,
make check, the programs and the command line.

The exports are built once per test session (-O0 except the flat one, an optimised -O1 build); without a
C compiler or make, or off Linux, the tests that need a build skip.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from controllers.export_c import MANIFEST_NAME, ExportError, missing_build_tools
from controllers.export_mpc_c import (
    BLASFEO_COMMIT,
    EXPORT_FORMAT_VERSION,
    FALLBACK_NAMES,
    HPIPM_COMMIT,
    REFERENCE_COLUMNS,
    SCHEMA,
    STATUS_NAMES,
    MPCExport,
    export_mpc_c,
    patch_static_workspace,
    reference_samples,
)
from controllers.mpc import NMPC, FallbackSource, MPCStatus
from mrctrl import airframes
from mrctrl.cli import main
from mrctrl.codegen import compiler
from mrctrl.errors import InputError
from mrctrl.plant import PlantModel
from mrctrl.references import FigureEight, Hover, Step
from mrctrl.simulation import simulate
from mrctrl.wind import parse_wind_spec

EXACT = 1e-9  # of omega_max^2, the agreement asked for
PERIOD = 0.02
REFERENCE = FigureEight(period=6.0)  # the NMPCs of tests/test_mpc_step.py: their compiled steps are shared
RATE = 2e5  # rad^2/s^3: shapes a 2 m climb (tests/test_mpc_step.py's rate-limit case)
CASES = {  # airframe, sampled reference from C, reference, other NMPC settings
    "flat": (airframes.default(), False, REFERENCE, {}),
    "tangential20": (airframes.default(tilt_deg=20, scheme="tangential"), True, REFERENCE, {}),  # targets tilt
    # the level full-pose targets (no lateral relief) ask more than the rotors give: hard QPs, HPIPM's 2nd attempt
    "tangential20_level": (airframes.default(tilt_deg=20, scheme="tangential"), True, REFERENCE,
                           {"lateral_force_share": None}),
    "radial20": (airframes.default(tilt_deg=20), False, REFERENCE, {}),  # the paper's case: effectively under-actuated
    "rate_limit": (airframes.default(tilt_deg=20, scheme="tangential"), False, Step(target=(0.0, 0.0, 2.0), time=0.0),
                   {"rate_limit": RATE}),  # the C side hands the previous command to the step
    # motor states (18 states) and the rotor aerodynamics in the model and the observer: the C side keeps the motor
    # estimate; flown with the airframe's lag, rotor drag and inflow
    "motor_aero": (airframes.default(tilt_deg=20, scheme="tangential"), False, REFERENCE,
                   {"motor_model": True, "rotor_aerodynamics": True}),
}
LOOP_SECONDS = 3.0
GUST = "1cos:6,1,1"  # a 6 m/s gust of 1 s from t = 1 s


def _skip_without_tools() -> None:
    missing = missing_build_tools()
    if missing:
        pytest.skip(f"cannot build the C export: {missing}")
    if not sys.platform.startswith("linux"):
        pytest.skip("the MPC export bundles the CasADi wheel's HPIPM for Linux only")


@pytest.fixture(scope="session")
def built(tmp_path_factory) -> dict[str, MPCExport]:
    _skip_without_tools()
    root = tmp_path_factory.mktemp("export_mpc_c")
    exports = {}
    for name, (af, sampled, reference, settings) in CASES.items():
        mpc = NMPC(af, reference=reference, control_period=PERIOD, observer=True, recovery=(), **settings)
        exports[name] = export_mpc_c(mpc, root / name, prefix=f"mpc_{name}", sampled_reference=sampled)
    # the flat one optimised, the others quick; all with every warning an error (issue 24 E1: the generated code
    # gave 25-51 -Wunused-* warnings)
    with ThreadPoolExecutor(2) as pool:
        list(pool.map(lambda kv: kv[1].build(jobs=1, bench=kv[0] == "radial20", cflags=(
            "-O1" if kv[0] == "flat" else "-O0") + " -Wall -Wextra -Werror"), exports.items()))
    return exports


def _lockstep(export: MPCExport) -> dict:
    """The export closed in the loop with the plant through ctypes (the C command is applied), the Python NMPC
    fed the same measurements in lockstep: per step the time, state, reference samples and both results."""
    mpc = export.controller
    reference = mpc.reference
    c = export.load(reference=reference)
    mpc.reset()
    c.reset()
    rows = []

    class Lockstep:
        period = PERIOD

        def step(self, t, x):
            ref = reference_samples(reference, t, export.horizon, export.dt) if export.sampled_reference else None
            rp = mpc.step(t, x)
            rc = c.step(t, x, reference=ref)
            rows.append({"t": t, "x": np.array(x), "ref": ref, "py": rp, "c": rc, "d_py": mpc.observer.estimate,
                         "d_c": c.disturbance_estimate})
            return rc

    plant = PlantModel(name="motors_aero", motors=None, aerodynamics=None) if mpc.config.motor_model else None
    sim = simulate(mpc.airframe, LOOP_SECONDS, x0=reference.initial_state(), controller=Lockstep(),
                   wind=parse_wind_spec(GUST), plant=plant)
    return {"rows": rows, "sim": sim}


@pytest.fixture(scope="session")
def loops(built) -> dict[str, dict]:
    return {name: _lockstep(export) for name, export in built.items()}


# ---------------------------------------------------------------------------------------------- closed loop
@pytest.mark.parametrize("name", list(CASES))
def test_c_step_in_the_loop_applies_the_python_nmpc_inputs(loops, built, name):
    export, rows = built[name], loops[name]["rows"]
    scale = export.omega_max_squared
    assert len(rows) == round(LOOP_SECONDS / PERIOD)
    err = max(float(np.max(np.abs(r["py"].omega_squared - r["c"].omega_squared))) for r in rows) / scale
    assert err <= EXACT, f"max |u_c - u_py| / omega_max^2 = {err:.3g}"
    assert [r["c"].status for r in rows] == [r["py"].status for r in rows]
    assert [r["c"].fallback_source for r in rows] == [r["py"].fallback_source for r in rows]
    assert all(r["c"].status is MPCStatus.SUCCESS for r in rows)
    # the observer is in the C step and saw the gust (several newtons), like Python's
    d_c, d_py = np.array([r["d_c"] for r in rows]), np.array([r["d_py"] for r in rows])
    assert np.max(np.abs(d_c[:, :3])) > 1.0
    np.testing.assert_allclose(d_c, d_py, rtol=0, atol=1e-9 * export.controller.airframe.weight)
    # the plan and its cost too, not only the first input
    t0, X, U = built[name].load().plan()
    last = rows[-1]["py"]
    assert t0 == pytest.approx(last.t, abs=0) and np.max(np.abs(U - last.predicted_inputs)) / scale <= EXACT
    assert X.shape == (export.horizon + 1, export.n_states) == (export.horizon + 1, export.controller.ocp.nx)
    np.testing.assert_allclose(X[:, :12], last.predicted_states, rtol=0, atol=1e-8)
    np.testing.assert_allclose(X, export.controller._plan.X, rtol=0, atol=1e-8)  # the motor states too
    assert rows[-1]["c"].cost == pytest.approx(last.cost, rel=1e-9)
    # and the loop closed through C tracks the reference (within 0.15 m after 2 s, through the gust)
    sim = loops[name]["sim"]
    assert sim.ok, sim.message
    late = sim.t >= 2.0
    ref = export.controller.reference.sample(sim.t[late]).position
    assert np.max(np.linalg.norm(sim.states[late, :3] - ref, axis=1)) < 0.15
    if name == "rate_limit":  # the previous command reaches the C step: the rate limit holds and is active
        U = np.array([r["c"].omega_squared for r in rows])
        steps = np.abs(np.diff(U, axis=0)).max(axis=1)
        assert steps.max() <= RATE * PERIOD * (1 + 1e-6) and steps.max() >= 0.5 * RATE * PERIOD


def test_make_check_passes_on_every_build(built):
    for export in built.values():
        summary = export.check()
        assert f"{export.check_steps} steps, 0 status mismatches, 0 commands off" in summary, summary
        expected = (export.out_dir / "check" / "expected.txt").read_text().splitlines()
        assert expected[-2].endswith("invalid_state previous_plan") and expected[-1].endswith("success none")


# ---------------------------------------------------------------------------------------------- fallback
def test_malformed_state_gives_the_fallback_command_and_status(built):
    export = built["flat"]
    c, mpc = export.load(), export.controller
    af = mpc.airframe
    nan = np.full(13, np.nan)
    for ctrl in (c, mpc):
        ctrl.reset()
    # no plan yet: the hover trim
    r = c.step(0.0, nan)
    assert r.status is MPCStatus.INVALID_STATE and r.fallback_source is FallbackSource.HOVER and r.fallback
    np.testing.assert_array_equal(r.omega_squared, export.hover_command)
    assert np.isnan(r.cost) and r.iterations == 0
    np.testing.assert_array_equal(r.omega_squared, mpc.step(0.0, nan).omega_squared)
    # a few good steps, then malformed states: the previous plan's input at t, as in Python
    x = REFERENCE.initial_state()
    for k in range(5):
        assert c.step(k * PERIOD, x).status is MPCStatus.SUCCESS
        mpc.step(k * PERIOD, x)
    t0, _, U = c.plan()
    zero_q = x.copy()
    zero_q[3:7] = 0.0
    for t, bad in ((0.1, nan), (0.13, zero_q), (0.17, np.where(np.arange(13) == 9, np.inf, x))):
        r, rp = c.step(t, bad), mpc.step(t, bad)
        assert r.status is MPCStatus.INVALID_STATE and rp.status is MPCStatus.INVALID_STATE
        assert r.fallback_source is FallbackSource.PREVIOUS_PLAN is rp.fallback_source
        np.testing.assert_allclose(r.omega_squared, rp.omega_squared, rtol=0, atol=EXACT * export.omega_max_squared)
        k = int(np.floor((t - t0) / export.dt + 1e-9))
        np.testing.assert_allclose(r.omega_squared, np.clip(U[k], export.u_min, export.u_max), rtol=0, atol=1e-6)
    # a non-finite time (a C-side check): refused too, and beyond the plan's horizon it is the hover trim
    r = c.step(float("nan"), x)
    assert r.status is MPCStatus.INVALID_STATE and r.fallback_source is FallbackSource.HOVER
    assert c.step(5.0, nan).fallback_source is FallbackSource.HOVER
    # and the controller recovers on the next good measurement
    assert c.step(0.2, x).status is MPCStatus.SUCCESS
    assert np.all(np.isfinite(r.omega_squared)) and np.all(r.omega_squared <= af.rotor_limits()[1])


def test_missing_or_non_finite_reference_samples_give_the_fallback(built):
    export = built["tangential20"]
    c = export.load(reference=REFERENCE)
    c.reset()
    x = REFERENCE.initial_state()
    assert c.step(0.0, x).status is MPCStatus.SUCCESS
    bad = reference_samples(REFERENCE, PERIOD, export.horizon, export.dt)
    bad[3, 5] = np.nan
    r = c.step(PERIOD, x, reference=bad)
    assert r.status is MPCStatus.INVALID_REFERENCE and r.fallback_source is FallbackSource.PREVIOUS_PLAN
    # NULL samples (the raw C call)
    res = c._Result()
    c._step(2 * PERIOD, c._ptr(np.ascontiguousarray(x)), None, ctypes.byref(res))
    assert STATUS_NAMES[res.status] == "invalid_reference" and FALLBACK_NAMES[res.fallback] == "previous_plan"
    with pytest.raises(InputError, match="x 15 numbers"):
        c.step(0.0, x, reference=np.zeros(7))


WORKSPACE_DRIVER = r"""
#include <stdio.h>
#include "PREFIX.h"
int main(void) {
    double x[13] = {STATE};
    PREFIX_result r;
    PREFIX_step(0.0, x, 0, &r);
    printf("%s %s %lu %lu %d\n", PREFIX_status_name(r.status), PREFIX_fallback_name(r.fallback),
           (unsigned long) PREFIX_workspace_bytes(), (unsigned long) PREFIX_workspace_peak(), r.riccati);
    return 0;
}
"""


@pytest.mark.parametrize("name, state, expected", [
    # with a rate limit (no active-set solver, only the QP without inequalities) 3 m off and climbing at 4 m/s:
    # that answer is outside the rotor limits, so HPIPM must run, and cannot
    ("rate_limit", "3, -3, -3, 1, 0, 0, 0, 0, 0, 4, 0, 0, 0", ("solver_failed", "hover", 4096, 0)),
    # the Riccati solver's answers need no HPIPM workspace: at the hover point (its active-set method), 0.5 m and
    # 3 m off (18 and more rotor limits active in the plan: more changes than the active-set method is given, so
    # its interior-point phase answers)
    ("radial20", "0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0", ("success", "none", 4096, 1)),
    ("radial20", "0.5, -0.5, -0.5, 1, 0, 0, 0, 0, 0, 1.3, 0, 0, 0", ("success", "none", 4096, 3)),
    ("radial20", "3, -3, -3, 1, 0, 0, 0, 0, 0, 4, 0, 0, 0", ("success", "none", 4096, 3)),
])
def test_too_small_a_workspace_is_a_solver_failure_not_a_crash(built, tmp_path, name, state, expected):
    export = built[name]
    p, d = export.prefix, export.out_dir
    (tmp_path / "drive.c").write_text(WORKSPACE_DRIVER.replace("PREFIX", p).replace("STATE", state))
    exe = tmp_path / "drive"
    subprocess.run([compiler(), "-std=c99", "-O0", f"-I{d}", f"-D{p.upper()}_HPIPM_WORKSPACE_BYTES=4096",
                    str(tmp_path / "drive.c"), str(d / f"{p}.c"), str(d / f"{p}_generated.o"), f"-L{d / 'hpipm/lib'}",
                    "-lhpipm", f"-Wl,-rpath-link,{d / 'hpipm/lib'}", f"-Wl,-rpath,{d / 'hpipm/lib'}", "-lm", "-o",
                    str(exe)], check=True, capture_output=True)
    status, fallback, size, peak, riccati = subprocess.run([str(exe)], capture_output=True, text=True, check=True,
                                                           timeout=60).stdout.split()
    assert (status, fallback, int(size), int(riccati)) == expected and int(peak) <= 4096


# ---------------------------------------------------------------------------------------------- no heap
ALLOWED_UNDEFINED = {"sqrt", "fmax", "fmin", "fabs", "fmod", "floor", "rint", "exp", "sin", "cos", "tan", "asin",
                     "acos", "atan", "atan2", "sincos", "hypot", "pow", "memset", "memcpy", "memmove",
                     "_GLOBAL_OFFSET_TABLE_"}
HEAP = {"malloc", "calloc", "realloc", "free", "posix_memalign", "aligned_alloc", "memalign", "valloc"}

HEAP_PROBE = r"""
#define _GNU_SOURCE
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "PREFIX.h"

/* count every allocation made while `counting` is set, whoever makes it (glibc's allocator underneath; these
   definitions interpose the calls of the shared HPIPM and BLASFEO libraries too) */
extern void *__libc_malloc(size_t), *__libc_calloc(size_t, size_t), *__libc_realloc(void *, size_t);
extern void *__libc_memalign(size_t, size_t);
extern void __libc_free(void *);
extern void blasfeo_malloc_align(void **ptr, size_t size);
extern void blasfeo_free_align(void *ptr);
static int counting;
static long calls;
void *malloc(size_t n) { calls += counting; return __libc_malloc(n); }
void *calloc(size_t a, size_t b) { calls += counting; return __libc_calloc(a, b); }
void *realloc(void *p, size_t n) { calls += counting; return __libc_realloc(p, n); }
void free(void *p) { calls += counting && p != NULL; __libc_free(p); }
void *memalign(size_t a, size_t n) { calls += counting; return __libc_memalign(a, n); }
void *aligned_alloc(size_t a, size_t n) { calls += counting; return __libc_memalign(a, n); }
int posix_memalign(void **p, size_t a, size_t n) { calls += counting; *p = __libc_memalign(a, n); return *p ? 0 : 12; }

int main(int argc, char **argv) {
    static char line[1 << 16];
    static double row[14 + 15 * (MACRO_HORIZON + 1)];
    long steps = 0, control;
    int i, n = 14 + MACRO_SAMPLED_REFERENCE * MACRO_REFERENCE_SIZE, retries = 0;
    void *mem;
    PREFIX_result r;
    FILE *f = fopen(argv[1], "r");
    if (argc != 2 || f == NULL) return 2;
    counting = 1;                      /* the control: BLASFEO's own allocation is seen */
    blasfeo_malloc_align(&mem, 4096);
    blasfeo_free_align(mem);
    counting = 0;
    control = calls;
    calls = 0;
    while (fgets(line, sizeof line, f) != NULL) {
        char *p = line, *end;
        for (i = 0; i < n; ++i) { row[i] = strtod(p, &end); p = end; }
        counting = 1;
        PREFIX_step(row[0], row + 1, MACRO_SAMPLED_REFERENCE ? row + 14 : NULL, &r);
        counting = 0;
        retries += r.second_attempt;
        ++steps;
    }
    printf("%ld %ld %ld %d\n", control, steps, calls, retries);
    return 0;
}
"""


def test_library_objects_refer_to_no_allocator(built):
    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("nm (binutils) not on PATH")
    for export in built.values():
        out = subprocess.run([nm, str(export.library)], capture_output=True, text=True, check=True).stdout
        defined = {line.split()[-1] for line in out.splitlines() if len(line.split()) == 3}
        undefined = {line.split()[-1] for line in out.splitlines() if line.split()[:1] == ["U"]} - defined
        hpipm = {s for s in undefined if s.startswith("d_ocp_qp_")}
        assert hpipm and undefined - hpipm <= ALLOWED_UNDEFINED, undefined - hpipm
        assert not undefined & HEAP
        assert not {s for s in defined if s in HEAP}


def test_no_allocation_inside_the_call_through_hpipm_and_blasfeo(built, loops, tmp_path):
    """Every step of the tangential closed loop (sampled references; the Riccati active-set solver answers
    them) and, first, two far-off states on which the active-set solver gives up, HPIPM's first attempt fails and
    its robust second attempt runs (then the polish), replayed in a program that counts allocations: none."""
    if not sys.platform.startswith("linux"):
        pytest.skip("the allocation counter relies on glibc")
    export = built["tangential20_level"]
    rows = loops["tangential20_level"]["rows"]
    far = [np.array([d, -d, -d, 1, 0, 0, 0, 0, 0, 4, 0, 0, 0], dtype=float) for d in (3.0, 5.0)]
    lines = [[0.0, *x, *rows[0]["ref"].ravel()] for x in far] + [[r["t"], *r["x"], *r["ref"].ravel()] for r in rows]
    inputs = tmp_path / "inputs.txt"
    inputs.write_text("".join(" ".join(repr(float(v)) for v in line) + "\n" for line in lines))
    p, d = export.prefix, export.out_dir
    src = tmp_path / "probe.c"
    src.write_text(HEAP_PROBE.replace("MACRO", p.upper()).replace("PREFIX", p))
    exe = tmp_path / "probe"
    lib = d / "hpipm" / "lib"
    subprocess.run([compiler(), "-std=c99", "-O0", f"-I{d}", str(src), str(export.library), str(lib / "libhpipm.so"),
                    str(lib / "libblasfeo.so.0"), f"-Wl,-rpath,{lib}", "-lm", "-o", str(exe)], check=True,
                   capture_output=True)
    control, steps, calls, c_retries = map(int, subprocess.run([str(exe), str(inputs)], capture_output=True,
                                                               text=True, check=True, timeout=120).stdout.split())
    assert control >= 1, "the counter does not see the shared libraries' allocations"
    assert steps == len(lines) and calls == 0
    assert c_retries >= 1  # the robust attempt (a second HPIPM set-up per step) is covered


# ---------------------------------------------------------------------------------------------- folder
def test_header_manifest_and_bundled_hpipm(built):
    export = built["tangential20"]
    P = export.prefix.upper()
    header = export.header.read_text()
    assert f"export format {EXPORT_FORMAT_VERSION}" in header and export.airframe_name in header
    for text in (f"#define {P}_HORIZON 20", f"#define {P}_N_ROTORS 6", f"#define {P}_SAMPLED_REFERENCE 1",
                 f"#define {P}_OBSERVER 1", "[x, y, z,  qw, qx, qy, qz,  vx, vy, vz,  p, q, r]", "rad^2/s^2",
                 "FLU", "ax, ay, az", "No heap allocation"):
        assert text in header, text
    for code, name in enumerate(STATUS_NAMES):  # the C codes are MPCStatus in order
        assert f"{P}_{name.upper()} = {code}" in header
    assert [s.value for s in MPCStatus] == list(STATUS_NAMES) and len(FALLBACK_NAMES) == len(FallbackSource)
    manifest = json.loads((export.out_dir / MANIFEST_NAME).read_text())
    assert manifest["schema"] == SCHEMA and manifest["format_version"] == EXPORT_FORMAT_VERSION
    assert manifest["reference"]["sampled"] is True and len(manifest["reference"]["columns"]) == REFERENCE_COLUMNS
    assert manifest["controller"]["horizon"] == 20 and manifest["controller"]["period"] == PERIOD
    assert manifest["hpipm"]["hpipm_commit"] == HPIPM_COMMIT and manifest["hpipm"]["blasfeo_commit"] == BLASFEO_COMMIT
    # one HPIPM call site (the "robust" mode, after the active-set solver); with a rate limit two ("speed", then
    # "robust")
    blocks = manifest["qp"]["hpipm_blocks_bytes"]
    assert len(blocks) == 1 and manifest["qp"]["workspace_bytes"] == export.workspace_bytes > max(map(sum, blocks))
    coupled = json.loads((built["rate_limit"].out_dir / MANIFEST_NAME).read_text())
    assert len(coupled["qp"]["hpipm_blocks_bytes"]) == 2
    for rel, digest in manifest["files"].items():
        assert hashlib.sha256((export.out_dir / rel).read_bytes()).hexdigest() == digest, rel
    assert list(manifest["files"]) == sorted(manifest["files"]) and MANIFEST_NAME not in manifest["files"]
    assert "HPIPM" in (export.out_dir / "hpipm" / "LICENSE-hpipm.txt").read_text()
    assert "BLASFEO" in (export.out_dir / "hpipm" / "LICENSE-blasfeo.txt").read_text()
    code = (export.out_dir / f"{export.prefix}_generated.c").read_text()
    assert "memset(&p, 0, sizeof(p));" in code and f"{export.prefix}_hpipm_take(ipm_size)" in code
    built_in = built["flat"].header.read_text()
    assert "#define MPC_FLAT_SAMPLED_REFERENCE 0" in built_in and "figure-eight" in built_in


def test_patch_refuses_unexpected_code():
    with pytest.raises(ExportError, match="casadi_hpipm_solve"):
        patch_static_workspace("int main(void) { return 0; }", "p")


def test_export_refusals(tmp_path):
    af = airframes.default()
    with pytest.raises(InputError, match="NMPC"):
        export_mpc_c("mpc", tmp_path / "a")
    dense = NMPC(af, solver="rti-dense", compile=False, observer=False)
    with pytest.raises(InputError, match="'fast' solver"):
        export_mpc_c(dense, tmp_path / "a")
    with pytest.raises(InputError, match="no recovery stage"):
        export_mpc_c(NMPC(af, compile=False, observer=False), tmp_path / "a")
    fast = NMPC(af, compile=False, observer=False, recovery=())
    for bad in ("Bad", "1abc", "casadi_x", "a-b", ""):
        with pytest.raises(InputError, match="prefix"):
            export_mpc_c(fast, tmp_path / "a", prefix=bad)
    with pytest.raises(InputError, match="check_duration"):
        export_mpc_c(fast, tmp_path / "a", check_duration=0)
    with pytest.raises(InputError, match="gale"):
        export_mpc_c(fast, tmp_path / "a", check_wind="gale:9")
    with pytest.raises(InputError, match="raise_on_failure"):
        export_mpc_c(NMPC(af, compile=False, observer=False, raise_on_failure=True), tmp_path / "a")

    class Mine(Hover):  # a subclass has no symbolic form: only samples
        pass

    with pytest.raises(InputError, match="only be exported as samples"):
        export_mpc_c(NMPC(af, compile=False, observer=False, reference=Mine(), recovery=()), tmp_path / "a",
                     sampled_reference=False)
    (tmp_path / "foreign").mkdir()
    (tmp_path / "foreign" / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="not empty"):
        export_mpc_c(fast, tmp_path / "foreign")
    assert (tmp_path / "foreign" / "notes.txt").read_text() == "mine"


# ---------------------------------------------------------------------------------------------- programs
def test_cli_program_and_bench_program(built):
    export = built["radial20"]
    x = " ".join(repr(float(v)) for v in REFERENCE.initial_state())
    text = f"# comment\n\n0 {x}\n0.02 {x}\n0.04 nan {x[4:]}\n1 2 3\nreset\n0.06 {x}\n"
    proc = subprocess.run([str(export.cli)], input=text, capture_output=True, text=True, timeout=60)
    lines = [line.split() for line in proc.stdout.splitlines()]
    assert [line[-2:] for line in lines] == [["success", "none"], ["success", "none"],
                                            ["invalid_state", "previous_plan"], ["invalid_state", "previous_plan"],
                                            ["success", "none"]]
    assert proc.returncode == 1 and "line 6 is not 14 numbers" in proc.stderr
    assert all(len(line) == export.n_rotors + 2 for line in lines)
    # issue 24 E1: a NUL byte made the program skip the next line (the answers no longer lined up)
    nul = subprocess.run([str(export.cli)], input=f"0 {x[:5]}\0{x[5:]}\n0.02 {x}\n".encode(), capture_output=True,
                         timeout=60)
    assert [line.split()[-2] for line in nul.stdout.decode().splitlines()] == ["invalid_state", "success"]
    with (export.out_dir / "check" / "inputs.txt").open() as fh:
        report = json.loads(subprocess.run([str(export.bench_program), "2"], stdin=fh, capture_output=True,
                                           text=True, timeout=120, check=True).stdout)
    assert report["steps"] == export.check_steps and len(report["us_per_call_repeat_means"]) == 2
    assert report["us_per_call_median"] > 0 and report["status_counts"]["success"] == export.check_steps - 1
    assert report["status_counts"]["invalid_state"] == 1
    # the check run is tracking: the Riccati recursion answers its QPs, HPIPM (and its workspace) only where a
    # bound is active
    assert 0 < report["riccati_steps"] <= export.check_steps - 1
    assert report["workspace_peak"] > 0 or report["riccati_steps"] == export.check_steps - 1


def test_command_line_export_build_and_check(tmp_path, capsys, monkeypatch):
    _skip_without_tools()
    monkeypatch.setenv("CFLAGS", "-O0")  # make's CFLAGS ?= -O2 yields to the environment: a quick build
    out = tmp_path / "c"
    args = ["export", "c", "--mpc", "--trajectory", "figure8", "--build", "--out", str(out)]
    monkeypatch.setenv("CFLAGS", "--not-a-flag")  # the C build fails (mrctrl's own compiles ignore CFLAGS): exit 4
    assert main(args) == 4
    assert "the build or its check failed" in capsys.readouterr().err
    monkeypatch.setenv("CFLAGS", "-O0")
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "observer on" in text and "make check passed" in text and "0 commands off" in text
    assert (out / "mpc_cli").exists() and (out / "libmrctrl_mpc.so").exists()
    assert "#define MRCTRL_MPC_SAMPLED_REFERENCE 0" in (out / "mrctrl_mpc.h").read_text()


@pytest.mark.parametrize(("args", "message"), [
    (["--mpc", "--priorities", "default"], "--priorities does not apply to export c --mpc"),
    (["--mpc", "--daqp-source", "x", "--no-download"], "--daqp-source, --no-download do not apply"),
    (["--allocator", "--horizon", "10", "--observer", "off"], "--horizon, --observer do not apply"),
    (["--mpc", "--horizon", "0"], "--horizon must be a positive integer"),
    (["--mpc", "--prefix", "Bad"], "prefix must be"),
])
def test_command_line_refuses_options_of_the_other_export(tmp_path, capsys, args, message):
    assert main(["export", "c", *args, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mrctrl: error:") and message in err, err


def test_export_is_written_atomically_manifest_last_and_reexport_replaces(built, tmp_path):
    export = built["flat"]
    again = export_mpc_c(export.controller, tmp_path / "out", prefix="first", check_duration=0.2)
    second = export_mpc_c(export.controller, tmp_path / "out", prefix="second", check_duration=0.2)
    assert not (tmp_path / "out" / "first.h").exists() and second.header.exists()  # stale files removed
    assert again.files[-1] == MANIFEST_NAME == second.files[-1]
    assert not list((tmp_path / "out").rglob("*.tmp"))
    manifest = json.loads((tmp_path / "out" / MANIFEST_NAME).read_text())
    assert manifest["prefix"] == "second" and manifest["check"]["steps"] == second.check_steps == 12
    assert Path(tmp_path / "out" / "hpipm" / "lib" / "libhpipm.so").stat().st_size > 100_000
