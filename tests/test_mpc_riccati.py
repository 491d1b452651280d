"""The RTI's QP by Riccati recursions (controllers.mpc.riccati): the C code against its CasADi form, against the
KKT system of the QP without inequalities solved densely by numpy and against DAQP on the box-constrained QP
(dense, independent); the compiled step takes its answer only when certified (HPIPM otherwise, then polished),
and gives the HPIPM-only step's iterate where HPIPM is exact, the dense RTI's (DAQP) everywhere."""

from __future__ import annotations

import collections
import warnings

import casadi as ca
import numpy as np
import pytest
import qpsolvers

from controllers.mpc import NMPC, MPCStatus
from controllers.mpc.riccati import LQ_FUNCTION_NAME, lq_function, lq_source, patch_lq
from mrctrl import airframes
from mrctrl.codegen import CodegenWarning, compile_function
from mrctrl.references import FigureEight, Hover, Step
from mrctrl.simulation import simulate
from mrctrl.wind import parse_wind_spec


def _problem(rng, N, nx=12, nw=6):
    A = np.zeros((nx, nx * N))
    for k in range(N):
        A[:, k * nx:(k + 1) * nx] = np.eye(nx) + 0.05 * rng.standard_normal((nx, nx))
    B = 0.2 * rng.standard_normal((nx, nw * N))
    c, q, r = rng.standard_normal((nx, N)), rng.standard_normal((nx, N)), rng.standard_normal((nw, N))
    Q, R = rng.uniform(0.1, 10.0, nx), rng.uniform(0.01, 1.0, nw)
    M = rng.standard_normal((nx, nx))
    P = M @ M.T + nx * np.eye(nx)
    return A, B, c, q, r, Q, R, P


def _dense(A, B, c, q, r, Q, R, P, N):
    """The QP in the variables (du_0, dx_1, du_1, ..., dx_N) as dense matrices: H, g, Aeq, beq and the columns
    of the inputs."""
    nx, nw = Q.size, R.size
    nv = N * (nx + nw)
    ux = lambda k: k * (nx + nw)  # noqa: E731  du_k's first column
    xx = lambda k: (k - 1) * (nx + nw) + nw  # noqa: E731  dx_k's first column (k >= 1)
    H, g = np.zeros((nv, nv)), np.zeros(nv)
    Aeq, beq = np.zeros((N * nx, nv)), np.zeros(N * nx)
    for k in range(N):
        H[ux(k):ux(k) + nw, ux(k):ux(k) + nw] = np.diag(R)
        g[ux(k):ux(k) + nw] = r[:, k]
        x1 = xx(k + 1)
        H[x1:x1 + nx, x1:x1 + nx] = P if k == N - 1 else np.diag(Q)
        g[x1:x1 + nx] = q[:, k]
        rows = slice(k * nx, (k + 1) * nx)  # A_k dx_k + B_k du_k - dx_{k+1} = -c_k
        if k > 0:
            Aeq[rows, xx(k):xx(k) + nx] = A[:, k * nx:(k + 1) * nx]
        Aeq[rows, ux(k):ux(k) + nw] = B[:, k * nw:(k + 1) * nw]
        Aeq[rows, x1:x1 + nx] = -np.eye(nx)
        beq[rows] = -c[:, k]
    u_cols = np.concatenate([ux(k) + np.arange(nw) for k in range(N)])
    x_cols = np.concatenate([xx(k) + np.arange(nx) for k in range(1, N + 1)])
    return H, g, Aeq, beq, u_cols, x_cols


def _kkt(A, B, c, q, r, Q, R, P, N):
    """The QP without inequalities, its KKT system solved densely: an independent reference (no recursion)."""
    nx = Q.size
    H, g, Aeq, beq, u_cols, x_cols = _dense(A, B, c, q, r, Q, R, P, N)
    K = np.block([[H, Aeq.T], [Aeq, np.zeros((N * nx, N * nx))]])
    sol = np.linalg.solve(K, np.concatenate([-g, beq]))
    z, lam = sol[:H.shape[0]], sol[H.shape[0]:]
    return z[x_cols].reshape(N, nx).T, z[u_cols].reshape(N, R.size).T, lam.reshape(N, nx).T


def _compiled_lq(N, Q, R, iterations=0):
    return compile_function(lq_function(N, Q, R, iterations, placeholder=True),
                            patch=lambda src: patch_lq(src, lq_source(N, Q, R, iterations)))


def _call(f, *args):
    return [np.array(v) for v in f(*args)]


@pytest.mark.parametrize("N, nw, seed", [(1, 6, 0), (7, 6, 1), (20, 5, 2), (9, 8, 3)])
def test_c_recursion_equals_its_casadi_form_and_the_dense_kkt_solution(N, nw, seed):
    rng = np.random.default_rng(seed)
    A, B, c, q, r, Q, R, P = _problem(rng, N, nw=nw)
    dX, dU, lam = _kkt(A, B, c, q, r, Q, R, P, N)
    free = [np.full((nw, N), -1e9), np.full((nw, N), 1e9), np.zeros((nw, N))]  # bounds never active, no seed
    for iterations in (0, 10):
        compiled = _compiled_lq(N, Q, R, iterations)
        casadi_out = _call(lq_function(N, Q, R, iterations), A, B, c, q, r, *free, iterations, P)
        c_out = _call(compiled, A, B, c, q, r, *free, iterations, P)
        scale = max(1.0, np.abs(dX).max(), np.abs(lam).max())
        for out in (casadi_out, c_out):
            for got, want in zip(out[:3], (dX, dU, lam), strict=True):
                np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * scale)
            assert np.all(out[3] == 0.0) and out[4][0].item() == 1.0 and out[4][1].item() == 0.0
        for a, b in zip(casadi_out[:3], c_out[:3], strict=True):
            np.testing.assert_allclose(b, a, rtol=1e-11, atol=1e-11 * scale)


@pytest.mark.parametrize("N, nw, seed", [(6, 6, 10), (15, 6, 11), (12, 5, 12), (10, 8, 13)])
def test_active_set_solver_gives_daqps_box_constrained_minimiser(N, nw, seed):
    """Bounds that cut the unconstrained minimiser: the active-set solver (C and CasADi, from an empty and from a
    wrong seed) against DAQP on the same QP written densely."""
    rng = np.random.default_rng(seed)
    A, B, c, q, r, Q, R, P = _problem(rng, N, nw=nw)
    r *= 5.0
    dX0, dU0, _ = _kkt(A, B, c, q, r, Q, R, P, N)
    width = 0.5 * np.abs(dU0).mean()
    lo, hi = np.full((nw, N), -width), np.full((nw, N), width)
    lo[:, ::3] = -2 * width  # some stages looser
    H, g, Aeq, beq, u_cols, x_cols = _dense(A, B, c, q, r, Q, R, P, N)
    lb, ub = np.full(H.shape[0], -np.inf), np.full(H.shape[0], np.inf)
    lb[u_cols], ub[u_cols] = lo.T.ravel(), hi.T.ravel()
    z = qpsolvers.solve_qp(H, g, A=Aeq, b=beq, lb=lb, ub=ub, solver="daqp", primal_tol=1e-12)
    dU_ref = z[u_cols].reshape(N, nw).T
    active = np.isclose(dU_ref, lo, atol=1e-10) | np.isclose(dU_ref, hi, atol=1e-10)
    assert 0.2 < active.mean() < 0.9, active.mean()  # a real active set, not all or nothing
    compiled = _compiled_lq(N, Q, R, 20)
    wrong = np.where(rng.random((nw, N)) < 0.5, 1.0, -1.0)
    for seed_set in (np.zeros((nw, N)), wrong):
        for f in (compiled, lq_function(N, Q, R, 20)):
            dX, dU, lam, lam_u, info = _call(f, A, B, c, q, r, lo, hi, seed_set, 20, P)
            assert info[0].item() == 1.0 and info[1].item() >= 1
            np.testing.assert_allclose(dU, dU_ref, rtol=0, atol=1e-9 * np.abs(dU_ref).max())
            np.testing.assert_allclose(dX, z[x_cols].reshape(N, Q.size).T, rtol=0, atol=1e-8 * np.abs(dX).max())
            assert np.all(dU >= lo - 1e-12) and np.all(dU <= hi + 1e-12)
            # the multipliers: zero on free inputs, the bound's sign on fixed ones (> 0 at hi, < 0 at lo)
            at_hi, at_lo = dU == hi, dU == lo
            assert np.all(lam_u[~(at_hi | at_lo)] == 0) and np.all(lam_u[at_hi] >= 0) and np.all(lam_u[at_lo] <= 0)
    # too few changes allowed, at build time or by the call's limit: not ok (the step then hands the QP to HPIPM)
    assert _call(_compiled_lq(N, Q, R, 1), A, B, c, q, r, lo, hi, wrong, 20, P)[4][0].item() == 0.0
    for f in (compiled, lq_function(N, Q, R, 20)):
        assert _call(f, A, B, c, q, r, lo, hi, wrong, 1, P)[4][0].item() == 0.0
        assert _call(f, A, B, c, q, r, lo, hi, wrong, 0, P)[4][0].item() == 1.0  # one solve, not checked


@pytest.mark.parametrize("N, nw, seed, width",
                         [(15, 6, 21, 0.5), (30, 6, 22, 0.1), (20, 5, 23, 0.05), (12, 8, 24, 0.2)])
def test_interior_point_phase_gives_daqps_minimiser_when_the_changes_run_out(N, nw, seed, width):
    """One active-set change allowed from a wrong seed: without the interior-point phase not ok; with it the
    answer is DAQP's minimiser (dense, independent) and meets the KKT conditions with its multipliers; boxes down
    to 5 % of the unconstrained step (most bounds active) and some narrow boxes (lo = hi) that the method holds
    at their value."""
    rng = np.random.default_rng(seed)
    A, B, c, q, r, Q, R, P = _problem(rng, N, nw=nw)
    r *= 5.0
    _, dU0, _ = _kkt(A, B, c, q, r, Q, R, P, N)
    w = width * np.abs(dU0).mean()
    lo, hi = np.full((nw, N), -w), np.full((nw, N), w)
    lo[:, ::3] = -2 * w
    lo[0, 2] = hi[0, 2] = 0.3 * w  # narrow boxes
    lo[1, 4] = hi[1, 4] = -0.7 * w
    H, g, Aeq, beq, u_cols, x_cols = _dense(A, B, c, q, r, Q, R, P, N)
    lb, ub = np.full(H.shape[0], -np.inf), np.full(H.shape[0], np.inf)
    lb[u_cols], ub[u_cols] = lo.T.ravel(), hi.T.ravel()
    z = qpsolvers.solve_qp(H, g, A=Aeq, b=beq, lb=lb, ub=ub, solver="daqp", primal_tol=1e-12)
    dU_ref = z[u_cols].reshape(N, nw).T
    wrong = np.where(rng.random((nw, N)) < 0.5, 1.0, -1.0)
    assert _call(_compiled_lq(N, Q, R, 1), A, B, c, q, r, lo, hi, wrong, 1, P)[4][0].item() == 0.0
    ipm = compile_function(lq_function(N, Q, R, 1, placeholder=True),
                           patch=lambda src: patch_lq(src, lq_source(N, Q, R, 1, interior_point=30)))
    dX, dU, lam, lam_u, info = _call(ipm, A, B, c, q, r, lo, hi, wrong, 1, P)
    assert info[0].item() == 1.0 and info[2].item() >= 1  # answered, by the interior-point phase
    scale = np.abs(dU_ref).max()
    np.testing.assert_allclose(dU, dU_ref, rtol=0, atol=1e-8 * scale)
    np.testing.assert_allclose(dX, z[x_cols].reshape(N, Q.size).T, rtol=0, atol=1e-7 * np.abs(dX).max())
    assert np.all(dU >= lo - 1e-12) and np.all(dU <= hi + 1e-12)
    assert dU[0, 2] == lo[0, 2] and dU[1, 4] == lo[1, 4]
    # the KKT conditions with the returned multipliers (the step's certificate checks the same): complementarity
    # (the polished answer is exact at its bounds, with zero multipliers elsewhere; where the polish needs more
    # changes than it is given, the tight interior point is the answer, its multipliers within rounding of it)
    lam_scale = max(1.0, np.abs(lam).max())
    narrow = lo == hi
    gap = np.where(lam_u > 0, lam_u * (hi - dU), -lam_u * (dU - lo))
    assert np.abs(gap[~narrow]).max() <= 1e-9 * lam_scale * w
    for k in range(N):
        Bk = B[:, k * nw:(k + 1) * nw]
        np.testing.assert_allclose(R * dU[:, k] + r[:, k] + Bk.T @ lam[:, k] + lam_u[:, k], 0,
                                   atol=1e-9 * max(1.0, np.abs(lam).max()))


def _structured(rng, N, nw=6):
    """A problem whose A_k and B_k have the motor-state OCP's kind of structural zeros (18 states: the last nw
    rows of A diagonal, columns of the first three states unit vectors; B's last rows diagonal) and their
    patterns."""
    nx = 12 + nw
    a_pat = np.ones((nx, nx), bool)
    a_pat[12:, :] = np.eye(nx, dtype=bool)[12:, :]
    a_pat[:, :3] = np.eye(nx, dtype=bool)[:, :3]
    a_pat[3:6, 5:9] = False
    b_pat = np.ones((nx, nw), bool)
    b_pat[12:, :] = np.eye(nw, dtype=bool)
    A, B, c, q, r, Q, R, P = _problem(rng, N, nx=nx, nw=nw)
    A *= np.tile(a_pat, (1, N))
    B *= np.tile(b_pat, (1, N))
    return (A, B, c, q, r, Q, R, P), a_pat, b_pat


@pytest.mark.parametrize("N, nw, seed", [(6, 6, 31), (20, 4, 32)])
def test_jacobian_patterns_skip_only_exact_zeros(N, nw, seed):
    """With the stage matrices' patterns the recursions skip their structural zeros: the same numbers bit for bit
    as without them, in the QP without inequalities (against the dense KKT solution too) and in the active-set
    method and its interior-point phase with most bounds active; a pattern of the wrong shape is refused."""
    rng = np.random.default_rng(seed)
    (A, B, c, q, r, Q, R, P), a_pat, b_pat = _structured(rng, N, nw)
    dX, dU, lam = _kkt(A, B, c, q, r, Q, R, P, N)
    free = [np.full((nw, N), -1e9), np.full((nw, N), 1e9), np.zeros((nw, N))]
    w = 0.1 * np.abs(dU).mean()
    tight = [np.full((nw, N), -w), np.full((nw, N), w), np.where(rng.random((nw, N)) < 0.5, 1.0, -1.0)]

    def compiled(**patterns):
        return compile_function(lq_function(N, Q, R, 1, placeholder=True), patch=lambda src: patch_lq(
            src, lq_source(N, Q, R, 1, interior_point=30, **patterns)))

    plain, masked = compiled(), compiled(a_pattern=a_pat, b_pattern=b_pat)
    for bounds in (free, tight):
        want, got = _call(plain, A, B, c, q, r, *bounds, 1, P), _call(masked, A, B, c, q, r, *bounds, 1, P)
        assert got[4][0].item() == 1.0
        for a, b in zip(want, got, strict=True):
            assert np.array_equal(a, b)
    got = _call(masked, A, B, c, q, r, *free, 1, P)
    scale = max(1.0, np.abs(dX).max(), np.abs(lam).max())
    for g, ref in zip(got[:3], (dX, dU, lam), strict=True):
        np.testing.assert_allclose(g, ref, rtol=0, atol=1e-9 * scale)
    assert "MRCTRL_LQ_A_COLUMNS" in lq_source(N, Q, R, a_pattern=a_pat)
    with pytest.raises(ValueError, match="MRCTRL_LQ_B_COLUMNS"):
        lq_source(N, Q, R, b_pattern=b_pat[:, :-1])


def test_c_recursion_reports_a_non_positive_input_hessian_and_non_finite_data():
    rng = np.random.default_rng(5)
    N = 4
    A, B, c, q, r, Q, R, P = _problem(rng, N)
    free = [np.full((6, N), -1e9), np.full((6, N), 1e9), np.zeros((6, N))]
    R_bad = R.copy()
    R_bad[2] = -1e6  # R + B' P B is indefinite
    assert _call(_compiled_lq(N, Q, R_bad), A, B, c, q, r, *free, 0, P)[4][0].item() == 0.0
    good = _compiled_lq(N, Q, R, 10)
    A_nan = A.copy()
    A_nan[3, 5] = np.nan
    assert _call(good, A_nan, B, c, q, r, *free, 10, P)[4][0].item() == 0.0
    assert _call(good, A, B, c, q, r, *free, 10, P)[4][0].item() == 1.0
    # the placeholder: never ok, also for NaN data
    ph = lq_function(N, Q, R, 10, placeholder=True)
    assert _call(ph, A, B, c, q, r, *free, 10, P)[4][0].item() == 0.0
    assert not _call(ph, A_nan, B, c, q, r, *free, 10, P)[4][0].item() > 0.5


def test_patch_leaves_other_code_alone_and_refuses_an_unknown_form():
    assert patch_lq("int main(void) { return 0; }\n", "/* c */") == "int main(void) { return 0; }\n"
    f = lq_function(3, np.ones(12), np.ones(6), placeholder=True)
    gen = ca.CodeGenerator("probe_lq.c", {"with_header": False})
    gen.add(ca.Function("outer", f.mx_in(), f(*f.mx_in())))
    code = gen.dump()
    assert code.count(f"/* {LQ_FUNCTION_NAME}:(") == 1
    patched = patch_lq(code, lq_source(3, np.ones(12), np.ones(6)))
    assert "return mrctrl_lq_riccati(arg, res);" in patched and "MRCTRL_LQ_N 3" in patched
    with pytest.raises(RuntimeError, match="expected form"):
        patch_lq(code.replace("casadi_real* w, int mem) {", "casadi_real* w, int m) {"), "/* c */")


AF = {
    "radial20": airframes.default(tilt_deg=20),
    "tangential20": airframes.default(tilt_deg=20, scheme="tangential"),
    "flat": airframes.default(),
}


def _with_path(mpc: NMPC, path: str) -> NMPC:
    mpc._backend.use_qp_path(path, mpc.reference)
    return mpc


def _lockstep(af, reference, duration, drive, other, **kwargs):
    """A closed loop driven by ``drive`` (an NMPC); ``other`` sees the same states. The largest difference of
    their applied inputs / omega_max^2 and the other's raw statuses (their first words)."""
    worst, raws = [0.0], collections.Counter()

    class Both:
        period = 0.02

        def step(self, t, x):
            ra, rb = other.step(t, x), drive.step(t, x)
            assert ra.status is MPCStatus.SUCCESS and rb.status is MPCStatus.SUCCESS
            raws[ra.raw_status.split(":")[0]] += 1
            worst[0] = max(worst[0], float(np.abs(ra.omega_squared - rb.omega_squared).max()))
            return rb

    simulate(af, duration, x0=reference.initial_state(), controller=Both(), wind=parse_wind_spec("dryden:moderate", 3),
             **kwargs)
    return worst[0] / af.omega_max**2, raws


@pytest.mark.parametrize("name", list(AF))
def test_step_with_the_active_set_solver_first_gives_the_hpipm_iterate(name):
    """Tracking (figure-eight, moderate turbulence), no bound active: the HPIPM-only step drives the loop, the
    default step answers the same QPs with the Riccati active-set solver, to 1e-8 of omega_max^2 (HPIPM's
    tolerance)."""
    af, ref = AF[name], FigureEight(period=6.0)
    kw = dict(reference=ref, control_period=0.02, observer=True)
    err, raws = _lockstep(af, ref, 2.0, _with_path(NMPC(af, **kw), "hpipm"), NMPC(af, **kw))
    assert err < 1e-8 and raws == {"riccati active set": 100}


@pytest.mark.parametrize("name", ["flat", "tangential20"])
def test_active_bounds_exactly_as_the_dense_rti(name):
    """The stress case of bench/bench_acados.py: the lower rotor limit at the hover trim (idle speed fraction
    0.7), so that input bounds are active on most steps. The dense RTI (DAQP, an active-set method) drives the
    loop; the default step (active-set solver first) and the HPIPM-first step polished by it both give its
    inputs to 1e-8 of omega_max^2, 4e-12 on the flat airframe (HPIPM alone is 2e-7 off there and 5e-4 on the
    tangential one: an interior point near weakly active bounds)."""
    af, ref = AF[name], FigureEight(period=6.0)
    kw = dict(reference=ref, control_period=0.02, observer=True, idle_speed_fraction=0.7)
    for path in ("active-set", "hpipm+polish"):
        err, raws = _lockstep(af, ref, 2.0, NMPC(af, solver="rti-dense", **kw), _with_path(NMPC(af, **kw), path))
        assert err < (1e-10 if name == "flat" else 1e-8), (path, err, raws)
        if path == "active-set":
            assert raws["riccati active set"] >= 90, raws
        else:
            assert sum(v for k, v in raws.items() if k.endswith("active-set polish")) >= 50, raws


def test_step_takes_the_interior_point_phase_or_hpipm_when_the_active_set_method_gives_up(monkeypatch):
    """A hard QP (far off, rotor limits active): the active-set changes run out; the compiled solver's interior-
    point phase answers, its answer certified; without that phase HPIPM answers (polished); both are the QP's
    minimiser, so the steps agree."""
    import controllers.mpc.step as step

    af = AF["radial20"]
    x = np.array([3.0, -3.0, -3.0, 1, 0, 0, 0, 0, 0, 4, 0, 0, 0])
    r = NMPC(af, reference=Hover(), control_period=0.02).solve(0.0, x)
    assert r.status is MPCStatus.SUCCESS and r.raw_status == "riccati interior point + active-set polish: KKT certified"
    assert np.isclose(r.predicted_inputs.max(), af.omega_max**2, rtol=1e-9)  # rotor limits are active
    monkeypatch.setattr(step, "INTERIOR_POINT_ITERATIONS", 0)
    h = NMPC(af, reference=Hover(), control_period=0.02).solve(0.0, x)
    assert h.status is MPCStatus.SUCCESS and h.raw_status.startswith("hpipm") and "polish" in h.raw_status
    np.testing.assert_allclose(r.predicted_inputs, h.predicted_inputs, rtol=0, atol=1e-7 * af.omega_max**2)
    assert NMPC(af, reference=Hover()).solve(0.0, np.zeros(12)).raw_status.startswith("riccati active set")


def test_coupled_constraints_try_the_qp_without_inequalities_first():
    """With a rate limit between stages (and with a tilt bound) the step tries the QP without inequalities, and
    HPIPM answers when that violates a constraint: both happen on a 2 m climb."""
    af = AF["tangential20"]
    ref = Step(target=(0.0, 0.0, 2.0), time=0.0)
    kw = dict(reference=ref, control_period=0.02, observer=True, rate_limit=2e5)
    err, raws = _lockstep(af, ref, 3.0, NMPC(af, solver="rti-dense", **kw), NMPC(af, **kw))
    # HPIPM's tolerance on the coupled QPs (as in test_mpc_step's rate-limit lockstep)
    assert err < 3e-8 and raws["riccati active set"] >= 50 and raws["hpipm"] >= 5, raws
    tilted = NMPC(AF["flat"], reference=Hover(), max_tilt_deg=30.0)
    assert tilted._backend.active_set_iterations == 0
    assert tilted.solve(0.0, np.zeros(12)).raw_status.startswith("riccati")


def test_unpatched_placeholder_leaves_every_qp_to_hpipm():
    """Code the Riccati patch does not fit (another CasADi version): the step is compiled without it, with a
    warning, and the placeholder's ok = 0 sends every QP to HPIPM (the same answers)."""
    af = AF["tangential20"]
    ref = Hover(position=(0.0, 0.0, 0.05))
    mpc = NMPC(af, reference=ref)
    backend = mpc._backend
    reference = mpc.solve(0.0, np.zeros(12))
    assert reference.raw_status.startswith("riccati")
    original = backend.codegen_patch

    def other_form(source, persistent=True):
        return original(source.replace(f"/* {LQ_FUNCTION_NAME}:(", f"/* {LQ_FUNCTION_NAME} :("), persistent)

    backend.codegen_patch = other_form
    backend._functions.clear()
    backend._compiled.clear()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        backend.set_reference(ref)
    assert any(issubclass(w.category, CodegenWarning) and "patch_lq" in str(w.message) for w in caught)
    mpc.reset()
    r = mpc.solve(0.0, np.zeros(12))
    assert r.status is MPCStatus.SUCCESS and r.raw_status.startswith("hpipm")
    np.testing.assert_allclose(r.predicted_inputs, reference.predicted_inputs, rtol=0, atol=1e-8 * af.omega_max**2)
