"""The compiled structured real-time iteration (solver "fast", controllers.mpc.step) against the dense RTI from
Python (solver "rti-dense"): the same iterate - applied inputs within 1e-8 of omega_max^2 - over closed-loop
runs on the three airframes, with a failed rotor, a rate limit and a tilt bound; one source for the symbolic
and numeric reference and target formulas; the work-arounds in CasADi's generated HPIPM call."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from controllers.mpc import NMPC, MPCStatus
from controllers.mpc.step import StructuredRTI, hpipm_flags, patch_hpipm_codegen, patch_inline_helpers
from controllers.targets import TargetGenerator
from mrctrl import airframes
from mrctrl.codegen import compile_function
from mrctrl.references import (
    Circle,
    FigureEight,
    Hover,
    Lateral,
    Step,
    has_symbolic_form,
    reference_states,
    symbolic_reference_states,
)
from mrctrl.simulation import simulate
from mrctrl.wind import parse_wind_spec

AIRFRAMES = {
    "flat": airframes.default(),
    "tangential20": airframes.default(tilt_deg=20, scheme="tangential"),
    "radial20": airframes.default(tilt_deg=20),  # the paper's case: effectively under-actuated
}
PERIOD = 0.02


def _lockstep(af, reference, duration, **kwargs):
    """Closed loop on the plant driven by the dense RTI; the compiled one sees the same states each step.
    Returns the largest difference of the applied inputs / omega_max^2, and the two NMPCs."""
    fast = NMPC(af, reference=reference, control_period=PERIOD, observer=True, **kwargs)
    dense = NMPC(af, reference=reference, control_period=PERIOD, observer=True, solver="rti-dense", **kwargs)
    worst = [0.0]
    statuses = []

    class Both:
        period = PERIOD

        def step(self, t, x):
            rf, rd = fast.step(t, x), dense.step(t, x)
            statuses.append((rf.status, rd.status))
            worst[0] = max(worst[0], float(np.abs(rf.omega_squared - rd.omega_squared).max()))
            return rd

    simulate(af, duration, x0=reference.initial_state(), controller=Both(), wind=parse_wind_spec("dryden:moderate", 3))
    assert all(a is b for a, b in statuses), "both solvers must report the same status at every step"
    return worst[0] / af.omega_max**2, fast, dense, statuses


@pytest.mark.parametrize("name", list(AIRFRAMES))
def test_compiled_step_applies_the_dense_rti_inputs_over_a_closed_loop(name):
    af = AIRFRAMES[name]
    err, fast, dense, statuses = _lockstep(af, FigureEight(period=6.0), 2.0)
    assert fast.solver == "fast" and dense.solver == "rti-dense"
    assert all(s is MPCStatus.SUCCESS for s, _ in statuses)
    assert err < 1e-8
    # the plans agree too, not only their first inputs
    r_f, r_d = fast.last_result, dense.last_result
    np.testing.assert_allclose(r_f.predicted_inputs / af.omega_max**2, r_d.predicted_inputs / af.omega_max**2,
                               atol=1e-8)
    np.testing.assert_allclose(r_f.predicted_states, r_d.predicted_states, atol=1e-8)
    assert r_f.cost == pytest.approx(r_d.cost, rel=1e-6)


def test_failed_rotor_stays_stopped_and_matches_the_dense_rti():
    af = AIRFRAMES["flat"].with_failed_rotors([0])
    err, fast, _, statuses = _lockstep(af, Hover(position=(0.0, 0.0, 0.3)), 1.0)
    assert err < 1e-8 and all(s.usable for s, _ in statuses)
    # the failed rotor stays a QP variable, decoupled by its configuration (no authority, input held at zero)
    assert fast._backend.structure["nu"][0] == 6 and fast._backend.configuration.alive.tolist() == [0, 1, 1, 1, 1, 1]
    assert np.all(fast.last_result.predicted_inputs[:, 0] == 0.0)


def test_rate_limit_matches_the_dense_rti_and_holds():
    rate = 2e5  # rad^2/s^3, what shapes a 2 m climb
    af = AIRFRAMES["tangential20"]
    err, fast, _, statuses = _lockstep(af, Step(target=(0.0, 0.0, 2.0), time=0.0), 0.6, rate_limit=rate)
    # 3e-8 of omega_max^2: HPIPM answers these coupled QPs to its tolerance; with the position weight of 400
    # (was 60-80) the climb's QPs are stiffer and the two solvers' answers 1.4e-8 apart
    assert err < 3e-8 and all(s is MPCStatus.SUCCESS for s, _ in statuses)
    structure = fast._backend.structure
    assert structure["nx"][1] == 12 + 6 and structure["ng"][1] == 6  # du_{k-1} carried as a state
    steps = np.abs(np.diff(fast.last_result.predicted_inputs, axis=0))
    assert steps.max() <= rate * fast.config.dt * (1 + 1e-6)
    assert steps.max() >= 0.5 * rate * fast.config.dt


def test_active_tilt_bound_matches_the_dense_rti():
    """A fast sideways step that a flat hexarotor would take at more than 8 degrees, each step's QP from rest at
    the state the dense RTI predicts (the same QP for both): every certified answer is the dense RTI's (DAQP on
    the condensed QP) and keeps the bound, which is active. HPIPM answers these QPs (the Riccati solver has no
    state bounds), and from a state at the bound the feasible set is thin: it now and then stops at an answer the
    certificate rejects (dual residual ~0.1 in every mode and barrier start; 1 of the 12 steps here, 1 of 80 in a
    closed loop with either form of the stage Jacobians, which differ by rounding only). Such a step says so and
    applies its fallback."""
    af = AIRFRAMES["flat"]
    ref = Step(target=(1.5, 0.0, 0.0), time=0.0)
    fast = NMPC(af, reference=ref, max_tilt_deg=8.0)
    dense = NMPC(af, reference=ref, max_tilt_deg=8.0, solver="rti-dense")
    x = np.zeros(12)
    certified = active = 0
    for k in range(12):
        fast.reset()
        dense.reset()
        rf, rd = fast.solve(k * 0.05, x), dense.solve(k * 0.05, x)
        assert rd.status is MPCStatus.SUCCESS
        if rf.status is MPCStatus.SUCCESS:
            certified += 1
            assert np.abs(rf.omega_squared - rd.omega_squared).max() < 1e-9 * af.omega_max**2
            assert np.abs(rf.predicted_states[1:, 3:5]).max() <= np.radians(8.0) + 1e-9
        else:
            assert rf.fallback and "dual residual" in rf.message
        active += np.abs(rd.predicted_states[1:, 3:5]).max() > np.radians(8.0) - 1e-6
        x = rd.predicted_states[1]
    assert certified >= 11 and active == 12


class _UserReference:
    """Not a built-in reference: the NMPC samples it in Python and passes the samples to the compiled step."""

    def __init__(self, inner):
        self.inner = inner

    def sample(self, t):
        return self.inner.sample(t)

    def initial_state(self):
        return self.inner.initial_state()


def test_user_reference_goes_through_the_sampled_path_with_the_same_result():
    af = AIRFRAMES["tangential20"]
    ref = Circle(radius=0.5, period=4.0)
    builtin = NMPC(af, reference=ref, control_period=PERIOD)
    user = NMPC(af, reference=_UserReference(ref), control_period=PERIOD)
    assert not builtin._backend.external_reference and user._backend.external_reference
    x = ref.initial_state()
    for k in range(5):
        r_b, r_u = builtin.solve(k * PERIOD + 1.0, x), user.solve(k * PERIOD + 1.0, x)
        assert r_b.status is MPCStatus.SUCCESS
        np.testing.assert_allclose(r_u.omega_squared, r_b.omega_squared, rtol=0, atol=1e-9 * af.omega_max**2)
        x = r_b.predicted_states[1]


def test_changing_the_reference_rebuilds_the_step():
    mpc = NMPC(AIRFRAMES["flat"], reference=Hover())
    first = mpc._backend.function
    mpc.reference = Hover(position=(0.0, 0.0, 1.0))
    assert mpc._backend.function is not first
    r = mpc.solve(0.0, np.zeros(12))
    assert r.status is MPCStatus.SUCCESS and r.predicted_states[-1, 2] > 0.05  # climbing to the new target


def test_uncompiled_step_gives_the_compiled_answer():
    af = AIRFRAMES["radial20"]
    ref = Lateral(start_time=0.0)
    a, b = NMPC(af, reference=ref), NMPC(af, reference=ref, compile=False)
    x = np.zeros(12)
    for k in range(3):
        ra, rb = a.solve(0.05 * k + 0.5, x), b.solve(0.05 * k + 0.5, x)
        np.testing.assert_allclose(ra.predicted_inputs, rb.predicted_inputs, rtol=0, atol=1e-10 * af.omega_max**2)
        x = ra.predicted_states[1]


def test_quaternion_and_euler_measurements_give_the_same_step():
    af = AIRFRAMES["flat"]
    ref = FigureEight()
    a, b = NMPC(af, reference=ref), NMPC(af, reference=ref)
    x13 = ref.initial_state()
    x13[3:7] = [0.995, 0.05, -0.03, 0.08]  # not normalised: the step normalises it
    from mrctrl.conventions import quaternion_state_to_euler_state

    ra, rb = a.solve(0.3, x13), b.solve(0.3, quaternion_state_to_euler_state(x13))
    np.testing.assert_allclose(ra.omega_squared, rb.omega_squared, rtol=0, atol=1e-12 * af.omega_max**2)
    np.testing.assert_allclose(ra.predicted_states[0], quaternion_state_to_euler_state(x13), atol=1e-12)


# ------------------------------------------------------------------------------------------ one source
@pytest.mark.parametrize("ref", [Hover(position=(1.0, -2.0, 0.5), yaw=0.4), Step(time=0.7), Circle(center=(1, 1, 0)),
                                 Circle(ramp=0.0), FigureEight(ramp=1.0), Lateral(axis="x", distance=-2.0)],
                         ids=lambda r: type(r).__name__)
def test_symbolic_reference_states_equal_the_numeric_ones(ref):
    assert has_symbolic_form(ref)
    times = np.linspace(-0.5, 6.0, 31)
    t = ca.SX.sym("t", times.size, 1)
    states, acc = symbolic_reference_states(ref, t)
    f = ca.Function("ref", [t], [states, acc])
    s_sym, a_sym = (np.array(v) for v in f(times))
    s_num, a_num = reference_states(ref, times)
    np.testing.assert_allclose(s_sym, s_num, rtol=0, atol=1e-14)
    np.testing.assert_allclose(a_sym, a_num, rtol=0, atol=1e-14)
    assert not has_symbolic_form(_UserReference(ref))


@pytest.mark.parametrize("name", list(AIRFRAMES))
def test_symbolic_targets_equal_the_numeric_ones(name):
    af = AIRFRAMES[name]
    tg = TargetGenerator(af, 0.05, u_scale=af.omega_max**2)
    refs, acc = reference_states(FigureEight(period=5.0), np.linspace(1.0, 2.0, 21))
    d = np.array([1.5, -2.0, 0.5, 0.01, 0.02, -0.03])
    R, A, D = ca.MX.sym("r", 21, 12), ca.MX.sym("a", 21, 3), ca.MX.sym("d", 6)
    f = ca.Function("targets", [R, A, D], list(tg(R, A, D)))
    s_sym, u_sym = (np.array(v) for v in f(refs, acc, d))
    s_num, u_num = tg(refs, acc, d)
    np.testing.assert_allclose(s_sym, s_num, rtol=0, atol=1e-13)
    np.testing.assert_allclose(u_sym, u_num, rtol=0, atol=1e-13)


# ------------------------------------------------------------------------------------------ generated HPIPM call
def test_casadi_generated_hpipm_call_is_patched_and_repeatable():
    mpc = NMPC(AIRFRAMES["flat"], reference=FigureEight(), compile=False)
    backend: StructuredRTI = mpc._backend
    f = backend.build_function(FigureEight(), lq="none")
    gen = ca.CodeGenerator("probe.c", {"with_header": False})
    gen.add(f)
    source = gen.dump()
    patched = patch_hpipm_codegen(source)
    # the patterns the work-arounds rely on are still what CasADi generates
    assert "memset(&p, 0, sizeof(p));" in patched and "d_ocp_qp_ipm_arg_set_default" in patched
    assert "if (d.return_status!=0)" in source and "if (d.return_status!=0)" not in patched
    g = compile_function(f, hpipm_flags(), patch_hpipm_codegen)
    args = [np.array([0.5, 0.0, 0.0, 0.0, 0.0]), np.zeros(13), np.zeros(6), np.zeros(3), np.zeros(6),
            np.zeros(12 * 21), np.zeros(6 * 20), backend.configuration_in]
    reference = [np.array(v) for v in f(*args)]
    for _ in range(4):  # the unpatched library changed its answers from the second call on
        for r, v in zip(reference, g(*args), strict=True):
            np.testing.assert_allclose(np.array(v), r, rtol=0, atol=1e-12)


def test_inline_fmax_and_hidden_helpers_give_libms_answers():
    """patch_inline_helpers: casadi_fmax without libm's call gives libm's fmax for NaNs, infinities and signed
    zeros (bit for bit, the sign of a zero included); with the helpers hidden the library still exports the
    Function; code of another form is refused."""
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    f = ca.Function("probe_fmax", [x, y], [ca.fmax(x, y), ca.fmax(y, x)])
    values = [0.0, -0.0, 1.0, -2.5, np.inf, -np.inf, np.nan]
    plain = compile_function(f)
    for hidden in (False, True):
        patched = compile_function(f, patch=lambda src, hidden=hidden: patch_inline_helpers(src, hidden))
        assert patched is not f
        for a in values:
            for b in values:
                for want, got in zip(plain(a, b), patched(a, b), strict=True):
                    w, g = float(want), float(got)
                    assert (np.isnan(w) and np.isnan(g)) or (w == g and np.signbit(w) == np.signbit(g)), (a, b)
    gen = ca.CodeGenerator("probe_fmax.c", {"with_header": False})
    gen.add(f)
    code = gen.dump()
    assert "visibility push(hidden)" in patch_inline_helpers(code) and "fmax(x, y)" not in patch_inline_helpers(
        code, hidden=False)
    with pytest.raises(RuntimeError, match="casadi_fmax"):
        patch_inline_helpers(code.replace("return fmax(x, y);", "return fmax(y, x);"))


def test_hpipm_per_stage_patches_keep_the_answers():
    """The patches that make the generated HPIPM call cheaper per stage (no boxes on free states, HPIPM's blocks
    kept between QPs, stage blocks projected over their own columns) give the plugin's answers (CasADi's virtual
    machine, every state boxed), call after call; with a tilt bound the states keep their boxes."""
    mpc = NMPC(AIRFRAMES["flat"], reference=FigureEight(), compile=False)
    backend: StructuredRTI = mpc._backend
    f = backend.build_function(FigureEight(), lq="none")
    gen = ca.CodeGenerator("probe.c", {"with_header": False})
    gen.add(f)
    patched = backend.codegen_patch(gen.dump())
    assert patched.count("p.nbx = zeros;") == 2 and "p.nbx = nx;" not in patched  # first attempt and retry
    assert "mrctrl_hpipm_blocks(p)" in patched and patched.count("mrctrl_project_columns(d_qp->a, ") == 5
    export = backend.codegen_patch(gen.dump(), persistent=False)  # the C export's: its own static workspace
    assert "p.nbx = zeros;" in export and "mrctrl_hpipm_blocks" not in export and export.count("malloc(") == 5
    tilted = NMPC(AIRFRAMES["flat"], reference=FigureEight(), compile=False, max_tilt_deg=30)._backend
    gen_t = ca.CodeGenerator("probe_t.c", {"with_header": False})
    gen_t.add(tilted.build_function(FigureEight(), lq="none"))
    assert "p.nbx = nx;" in tilted.codegen_patch(gen_t.dump()) and "p.nbx = zeros;" not in tilted.codegen_patch(
        gen_t.dump())
    g = compile_function(f, hpipm_flags(), backend.codegen_patch)
    x_meas = FigureEight().initial_state()
    x_meas[0:3] += [0.3, -0.2, 0.1]  # off the reference: a QP with a non-trivial step
    x_meas[7:10] += [0.5, 0.0, -0.3]
    args = [np.array([0.5, 0.0, 0.0, 0.0, 1.0]), x_meas, np.array([0.5, -0.3, 1.0, 0.0, 0.0, 0.01]), np.zeros(3),
            np.zeros(6), np.zeros(12 * 21), np.zeros(6 * 20), backend.configuration_in]
    reference = [np.array(v) for v in f(*args)]
    assert np.max(np.abs(reference[1] - reference[1][0])) > 1e-3  # the inputs move along the horizon
    first = [np.array(v) for v in g(*args)]
    for r, v in zip(reference[:2], first[:2], strict=True):  # X, U: the same iterate
        np.testing.assert_allclose(v, r, rtol=0, atol=1e-11)
    assert first[2][0] <= backend.certificate_tolerance and first[2][1] <= backend.certificate_tolerance
    np.testing.assert_allclose(first[2][2], reference[2][2], rtol=1e-10)  # cost
    assert first[2][3] == 1.0 and first[2][4] == reference[2][4]  # finite, the same attempt
    for _ in range(3):  # the kept blocks: bit for bit the same answer on every call
        for a, b in zip(first, g(*args), strict=True):
            np.testing.assert_array_equal(np.array(b), a)


def test_speed_patches_that_do_not_fit_the_generated_code_are_skipped_with_a_warning():
    """Another CasADi version's generated HPIPM call: the speed patches refuse it (RuntimeError), the step is
    compiled without them (a CodegenWarning), the required fixes stay."""
    from mrctrl.codegen import CodegenWarning

    backend: StructuredRTI = NMPC(AIRFRAMES["flat"], reference=FigureEight(), compile=False)._backend
    gen = ca.CodeGenerator("probe_other.c", {"with_header": False})
    gen.add(backend.build_function(FigureEight(), lq="none"))
    code = gen.dump().replace("p.nbx = nx;", "p.nbx = (nx);", 1)  # a layout the patch does not know
    with pytest.warns(CodegenWarning, match="without it"):
        patched = backend.codegen_patch(code)
    assert "p.nbx = zeros;" not in patched  # the free-states patch was skipped
    assert patched.count("mrctrl_project_columns(d_qp->a, ") == 5 and "mrctrl_hpipm_blocks(p)" in patched
