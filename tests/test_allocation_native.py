"""The compiled C allocation of redundant and unique layouts (controllers/allocation/native.py, issue 12 item 4;
unique layouts and the form embedded in compiled loops: issue 22 items 3 and 4).

On rings of 8-32 rotors (random tangential tilt, phase and spins) every answer is finite, within the limits, has
the right status and equals an independent exact reference to 1e-9 of the hover command: attainable requests the
command closest to the preferred one among those meeting the request, saturated ones scipy BVLS's least-squares
optimum with the same tie-break (quadprog in null-space coordinates). The C path must actually answer (not fall
back to DAQP on most calls), must not depend on earlier requests, and the slew, batch, compiled and portable
(CasADi + DAQP only) variants agree with it.
"""

import functools

import casadi as ca
import numpy as np
import pytest
import quadprog
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import lsq_linear

from controllers.allocation import AllocationStatus, QPAllocator
from controllers.allocation.native import native_function
from mrctrl import airframes
from mrctrl.airframe import airframe_from_layout
from mrctrl.geometry import Layout

EXACT = 1e-9  # of max(hover command)
COUNTS = (8, 9, 12, 16, 20, 24, 32)


@functools.cache
def ring(n, tilt_deg=20.0, phase_deg=0.0, spins=None):
    spins = tuple(1 if i % 2 == 0 else -1 for i in range(n)) if spins is None else spins
    layout = Layout(chi_deg=tuple(phase_deg + 360.0 * i / n for i in range(n)), arm_length=airframes.ARM_LENGTH,
                    spins=spins, tilt_deg=tilt_deg, scheme="tangential")
    params = airframes._vehicle_params(mass=airframes.DEFAULT_MASS * n / 6)
    return airframe_from_layout(layout, name=f"ring{n}", **params)


@functools.cache
def allocator(af, **kwargs):
    return QPAllocator(af, **kwargs)


def tie_break(p, x0):
    """Among the commands with the weighted wrench of x0 (scaled, within the limits) the one closest to the
    preferred command: quadprog in null-space coordinates (numpy's SVD). Scaled units."""
    working = p.u_max > p.u_min
    Aw = p.A[:, working]
    _, s, vt = np.linalg.svd(Aw)
    N = vt[int(np.sum(s > 1e-10 * s[0])):].T
    x = x0.copy()
    if N.shape[1]:
        xw, lo, hi, xp = x0[working], p.x_min[working], p.x_max[working], p.x_pref[working]
        C = np.hstack([N.T, -N.T])
        b = np.concatenate([lo - xw, xw - hi])
        for slack in (0.0, 1e-13, 1e-11):
            try:
                z = quadprog.solve_qp(np.eye(N.shape[1]), N.T @ (xp - xw), C, np.minimum(b, 0.0) - slack, 0)[0]
                break
            except ValueError:
                continue
        else:
            raise AssertionError("the reference tie-break failed")
        x[working] = xw + N @ z
    return x


def reference(p, w):
    """(exact answer [rad^2/s^2], attainable) for the request w: BVLS's least-squares optimum, then the tie-break."""
    w_s = w / p.wrench_scale
    working = p.u_max > p.u_min  # a failed rotor is held at zero, not a variable (BVLS misreads a [0, 0] box)
    sol = lsq_linear(p.A[:, working], w_s, bounds=(p.x_min[working], p.x_max[working]), method="bvls", tol=1e-15,
                     max_iter=5000)
    x = np.zeros(p.n)
    x[working] = np.clip(sol.x, p.x_min[working], p.x_max[working])
    return tie_break(p, x) * p.u_scale, bool(np.max(np.abs(p.A @ x - w_s)) <= 1e-9)


def requests(p, rng, count):
    """Half E u (u within the limits: attainable), half E u plus a random wrench (mostly saturating)."""
    out = []
    for i in range(count):
        u = p.u_min + rng.uniform(size=p.n) * (p.u_max - p.u_min)
        w = p.E @ u
        if i % 2:
            w = w + rng.normal(size=6) * p.wrench_scale * rng.uniform(0.05, 0.5)
        out.append(w)
    return np.array(out)


def native_ok(alloc, w):
    """Whether the C function itself certified its answer to w (ok flag), without the DAQP fallback."""
    p, ex = alloc.problem, alloc.problem.exact
    f = native_function(p.n, ex.k, ex.rank, False)
    out = np.array(f(w, ca.DM(alloc.solver._native_data()))).ravel()
    return out[-1] == 1, out[:p.n]


def have_native():
    return native_function(8, 7, 6, False) is not None


pytestmark = pytest.mark.skipif(not have_native(), reason="no C compiler: the native allocation is not built")


@settings(max_examples=25, deadline=None)
@given(n=st.sampled_from(COUNTS), tilt=st.floats(10.0, 35.0), phase=st.floats(0.0, 90.0),
       flip=st.integers(0, 1000), seed=st.integers(0, 2**32 - 1))
def test_random_rings_answer_exactly_within_the_limits(n, tilt, phase, flip, seed):
    spins = [1 if i % 2 == 0 else -1 for i in range(n)]
    if flip % 2:  # break the symmetry of the ring: two neighbours swap their spins
        j = flip % n
        spins[j], spins[(j + 1) % n] = spins[(j + 1) % n], spins[j]
    spins = tuple(spins)
    af = ring(n, round(tilt, 3), round(phase, 3), spins)
    alloc = allocator(af)
    p = alloc.problem
    assert alloc.solver.native, "the native allocation must apply to a ring of rank 6"
    hover = float(np.max(p.hover_command))
    rng = np.random.default_rng(seed)
    native_answers = 0
    slow = 0
    for w in requests(p, rng, 8):
        ref, attainable = reference(p, w)
        r = alloc.allocate(w)
        assert np.all(np.isfinite(r.omega_squared))
        assert np.all(r.omega_squared >= p.u_min) and np.all(r.omega_squared <= p.u_max)
        assert r.status is (AllocationStatus.OPTIMAL if attainable else AllocationStatus.SATURATED), r.message
        assert np.max(np.abs(r.omega_squared - ref)) / hover <= EXACT
        ok, u = native_ok(alloc, w)
        if ok:
            np.testing.assert_array_equal(u, r.omega_squared)  # the C answer is the answer
            native_answers += 1
        slow += 1
    assert native_answers >= slow - 2, f"the C path answered {native_answers} of {slow}"


@pytest.mark.parametrize("n", [8, 24, 32])
def test_the_c_path_answers_saturated_requests_itself_and_exactly(n):
    """Most saturated requests are certified by the C solver (not handed to DAQP), and match the reference."""
    alloc = allocator(ring(n))
    p = alloc.problem
    hover = float(np.max(p.hover_command))
    rng = np.random.default_rng(n)
    total = certified = 0
    for w in requests(p, rng, 80)[1::2]:
        ref, attainable = reference(p, w)
        if attainable:
            continue
        total += 1
        ok, u = native_ok(alloc, w)
        certified += ok
        r = alloc.allocate(w)
        assert r.status is AllocationStatus.SATURATED
        assert np.max(np.abs(r.omega_squared - ref)) / hover <= EXACT
        if ok:
            np.testing.assert_array_equal(u, r.omega_squared)
    assert total >= 30 and certified >= 0.95 * total, (certified, total)


def test_the_answer_does_not_depend_on_earlier_requests():
    alloc = allocator(ring(24))
    p, af = alloc.problem, alloc.airframe
    rng = np.random.default_rng(5)
    reqs = np.vstack([requests(p, rng, 16), af.weight * rng.normal(size=(8, 6)) * 3.0])
    absurd = [np.array([1e300, 0, 0, 0, 0, 0]), np.array([0, 0, -1e200, 0, 0, 1e100]), rng.normal(size=6) * 1e12,
              np.array([-1.7e308, 1.7e308, 0, 0, 0, 0])]
    first = [alloc.allocate(w).omega_squared for w in reqs]
    for i, w in enumerate(reqs):
        alloc.allocate(absurd[i % len(absurd)])
        alloc.allocate(reqs[(i + 7) % len(reqs)])
        np.testing.assert_array_equal(alloc.allocate(w).omega_squared, first[i])  # bit for bit
    fresh = QPAllocator(af)
    for w, u in zip(reqs[::-1], first[::-1], strict=True):  # another order, another allocator
        np.testing.assert_array_equal(fresh.allocate(w).omega_squared, u)


def test_portable_batch_compiled_and_slew_variants_agree():
    af = ring(16)
    alloc = allocator(af)
    p = alloc.problem
    hover = float(np.max(p.hover_command))
    W = requests(p, np.random.default_rng(8), 40)
    single = np.array([alloc.allocate(w).omega_squared for w in W])
    batch = alloc.allocate_batch(W)
    np.testing.assert_array_equal(batch.omega_squared, single)
    portable = alloc.solver.portable_function
    assert portable is not alloc.solver.function
    U_portable = np.array([np.array(portable(w)).ravel()[:p.n] for w in W])
    assert np.max(np.abs(U_portable - single)) / hover <= EXACT
    compiled = QPAllocator(af, compiled=True)
    assert compiled.solver.native
    U_compiled = np.array([compiled.allocate(w).omega_squared for w in W])
    assert np.max(np.abs(U_compiled - single)) / hover <= EXACT
    # slew limits: the C path (with the slew bounds) against the DAQP-only Function
    slew = QPAllocator(af, slew_rate=0.05 * p.u_scale)
    assert slew.solver.native
    dq = slew.solver.build_function(True, native=False)
    rng = np.random.default_rng(9)
    for w in W:
        prev = p.u_min + rng.uniform(size=p.n) * (p.u_max - p.u_min)
        r = slew.allocate(w, previous=prev)
        assert np.all(np.abs(r.omega_squared - prev) <= 0.05 * p.u_scale * (1 + 1e-12))
        ref = np.array(dq(w, prev)).ravel()[:p.n]
        assert np.max(np.abs(r.omega_squared - ref)) / hover <= EXACT
        assert r.status in (AllocationStatus.OPTIMAL, AllocationStatus.SATURATED)


def test_without_a_compiler_the_daqp_levels_answer(monkeypatch):
    monkeypatch.setenv("MRCTRL_NO_COMPILE", "1")
    native_function.cache_clear()
    try:
        af = ring(12, 17.0)
        plain = QPAllocator(af)
        assert not plain.solver.native
        assert plain.solver.portable_function is plain.solver.function
    finally:
        monkeypatch.delenv("MRCTRL_NO_COMPILE")
        native_function.cache_clear()
    alloc = QPAllocator(af)
    assert alloc.solver.native
    p = alloc.problem
    W = requests(p, np.random.default_rng(2), 30)
    a = np.array([alloc.allocate(w).omega_squared for w in W])
    b = np.array([plain.allocate(w).omega_squared for w in W])
    assert np.max(np.abs(a - b)) / float(np.max(p.hover_command)) <= EXACT


UNIQUE = {"tangential hexa (6 rotors, rank 6)": airframes.default(tilt_deg=20, scheme="tangential"),
          "radial hexa (6, rank 6)": airframes.default(tilt_deg=20),
          "quad X (4, rank 4)": airframes.quad_x(),
          "tangential hexa, motor 2 failed (5, rank 5)":
              airframes.default(tilt_deg=20, scheme="tangential").with_failed_rotors([1])}


@pytest.mark.parametrize("name", list(UNIQUE))
def test_unique_layouts_are_answered_by_the_c_path_exactly(name):
    """One command per wrench (rank = working rotors): the C path answers (L1 by Lawson-Hanson, unique) and
    matches the independent reference, and the DAQP QP in wrench coordinates, to 1e-9 of hover."""
    alloc = QPAllocator(UNIQUE[name])
    p = alloc.problem
    assert p.exact.unique and alloc.solver.native
    hover = float(np.max(p.hover_command))
    W = requests(p, np.random.default_rng(3), 80)
    portable = alloc.solver.portable_function
    certified = 0
    for w in W:
        ref, attainable = reference(p, w)
        r = alloc.allocate(w)
        assert r.status is (AllocationStatus.OPTIMAL if attainable else AllocationStatus.SATURATED), r.message
        assert np.max(np.abs(r.omega_squared - ref)) / hover <= EXACT
        assert np.max(np.abs(np.array(portable(w)).ravel()[:p.n] - r.omega_squared)) / hover <= EXACT
        ok, u = native_ok(alloc, w)
        certified += ok
        if ok:
            np.testing.assert_array_equal(u, r.omega_squared)
    assert certified >= 0.95 * len(W), certified


@pytest.mark.parametrize("af", [ring(8), airframes.default(), airframes.default(tilt_deg=20, scheme="tangential")],
                         ids=["ring 8 (redundant)", "flat hexa (redundant)", "tangential hexa (unique)"])
def test_the_embedded_solver_gives_allocate_bit_for_bit(af):
    """What compiled closed loops embed (issue 22 item 3): embeddable_function with codegen_patch, compiled as one
    generated file, answers as QPAllocator's fast path does, bit for bit, on attainable and saturated requests;
    evaluated without the patch it is the CasADi/DAQP path."""
    from controllers.compiled_loop import daqp_flags, patch_daqp_codegen
    from mrctrl.codegen import compile_function

    alloc = QPAllocator(af)
    solver, p = alloc.solver, alloc.problem
    assert solver.native
    f = solver.embeddable_function
    embedded = compile_function(f, daqp_flags(), lambda code: solver.codegen_patch(patch_daqp_codegen(code)))
    assert embedded is not f, "not compiled"
    W = requests(p, np.random.default_rng(12), 60)
    for w in W:
        np.testing.assert_array_equal(np.array(embedded(w)).ravel(), np.array(solver.function(w)).ravel())
        np.testing.assert_array_equal(np.array(f(w)).ravel(), np.array(solver.portable_function(w)).ravel())
