"""Design search (issue 14): every objective recomputed by a second formulation, the issue's figures, the
symmetry reduction against the full enumeration, refinement, files and the command line.

The independent formulations here use plain numpy / scipy on the movement matrix (tests may; the library may
not): basic-solution enumeration + Qhull for the zero-moment polytope, a HiGHS LP written from scratch for the
lateral authority and the torque margins, a failure check by enumerating the vertices of the zero-moment
command set, ``numpy.linalg.solve`` / ``cond`` for the hover command and the condition number.
"""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import ConvexHull

from analysis.design import (
    Constraints,
    Design,
    DesignSpace,
    SymmetryGroup,
    Vehicle,
    evaluate_airframe,
    evaluate_design,
    pareto_front,
    refine,
    ring_arm_angles,
    search,
    symbolic_movement_matrix,
)
from analysis.design.files import SCHEMA, prepare_output_dir, read_csv
from analysis.design.search import DesignSearchResult
from mrctrl import airframes
from mrctrl.airframe_io import load_airframe
from mrctrl.capability import capability
from mrctrl.capability.hover import static_hover_of_set
from mrctrl.cli import main
from mrctrl.errors import InputError
from mrctrl.geometry import rotor_axis, rotor_axis_from_angles

HEXA = ring_arm_angles(6)
PNPNPN = (1, -1, 1, -1, 1, -1)
PPNNPN = (1, 1, -1, -1, 1, -1)


@pytest.fixture(scope="module")
def vehicle() -> Vehicle:
    return Vehicle.from_airframe()


# ---------------------------------------------------------------------- independent formulations
def _vertices(A: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Vertices of {u : A u = 0, lo <= u <= hi} by enumerating basic solutions (A has full row rank)."""
    n = A.shape[1]
    r = np.linalg.matrix_rank(A)
    out = []
    span = float(np.max(hi))
    for basis in itertools.combinations(range(n), r):
        M = A[:, basis]
        if np.linalg.matrix_rank(M) < r:
            continue
        rest = [j for j in range(n) if j not in basis]
        for corner in itertools.product(*[(lo[j], hi[j]) for j in rest]):
            x = np.linalg.lstsq(M, -A[:, rest] @ np.array(corner, dtype=float), rcond=None)[0]
            if np.all(x >= lo[list(basis)] - 1e-9 * span) and np.all(x <= hi[list(basis)] + 1e-9 * span):
                u = np.zeros(n)
                u[list(basis)] = x
                u[rest] = corner
                out.append(u)
    return np.array(out)


def independent_volume(af) -> float:
    E = af.movement_matrix()
    lo, hi = af.rotor_limits()
    V = _vertices(E[3:], lo, hi)
    F = V @ E[:3].T
    if np.linalg.matrix_rank(F - F.mean(axis=0), tol=1e-9 * np.abs(F).max()) < 3:
        return 0.0
    return float(ConvexHull(F).volume)


def independent_authority(af) -> float:
    """min over +-x, +-y of max f_d with the weight held, the other lateral force and every torque zero."""
    E = af.movement_matrix()
    lo, hi = af.rotor_limits()
    s = float(np.max(hi))
    W = af.weight
    best = math.inf
    for axis, sign in ((0, 1), (0, -1), (1, 1), (1, -1)):
        rows = np.vstack([E[3:], E[1 - axis], E[2]]) * s  # v = u / s
        b = np.array([0.0, 0.0, 0.0, 0.0, W])
        res = linprog(-sign * E[axis] * s, A_eq=rows / W, b_eq=b / W, bounds=list(zip(lo / s, hi / s, strict=True)),
                      method="highs")
        best = min(best, -res.fun if res.status == 0 else 0.0)
    return max(best, 0.0) / W


def independent_survived(af) -> set[int]:
    """Motors (1-based) whose loss leaves a zero-moment command strictly inside the limits of the others with
    |force| able to exceed the weight, and a rank-3 moment map: a controllable static hover at some attitude."""
    E = af.movement_matrix()
    lo, hi = af.rotor_limits()
    out = set()
    for i in range(af.n_rotors):
        keep = [j for j in range(af.n_rotors) if j != i]
        Et, Ef = E[3:, keep], E[:3, keep]
        if np.linalg.matrix_rank(Et) < 3:
            continue
        V = _vertices(Et, lo[keep], hi[keep])
        c = V.mean(axis=0)
        slack = min(np.min(c - lo[keep]), np.min(hi[keep] - c)) / np.max(hi)
        max_norm = max(np.linalg.norm(Ef @ v) for v in V)
        if slack > 1e-6 and max_norm > af.weight * (1 + 1e-9):
            out.add(i + 1)
        else:
            assert slack < 1e-8 or max_norm < af.weight * (1 + 1e-6), "borderline case: the check is ambiguous"
    return out


def independent_margin(af, rotor: int) -> float:
    """Torque margin after losing ``rotor`` (1-based) at the core's least-tilted hover force, by 6 LPs."""
    wset = capability(af).wrench_set.with_failed([rotor - 1])
    f = static_hover_of_set(wset).force_body
    d = f / np.linalg.norm(f)
    E = af.movement_matrix()
    lo, hi = wset.lo, wset.hi
    s = float(np.max(hi))
    scale = af.weight * 0.275
    best = math.inf
    for axis in range(3):
        for sign in (1, -1):
            others = [3 + k for k in range(3) if k != axis]
            A = np.vstack([d @ E[:3], E[others]]) * s
            b = np.array([af.weight, 0.0, 0.0])
            res = linprog(-sign * E[3 + axis] * s / scale, A_eq=A / af.weight, b_eq=b / af.weight,
                          bounds=list(zip(lo / s, hi / s, strict=True)), method="highs")
            best = min(best, -res.fun * scale if res.status == 0 else 0.0)
    return max(best, 0.0)


def independent_thrust(af) -> float:
    """max F_z at zero moment and zero lateral force / weight (an LP written here)."""
    E = af.movement_matrix()
    lo, hi = af.rotor_limits()
    s = float(np.max(hi))
    res = linprog(-E[2] * s / af.weight, A_eq=np.vstack([E[:2], E[3:] / 0.275]) * s / af.weight, b_eq=np.zeros(5),
                  bounds=list(zip(lo / s, hi / s, strict=True)), method="highs")
    return -res.fun


def independent_hover(af) -> tuple[float, float]:
    """(sum u^1.5, sum u) relative to the ideal flat ring, of the least sum u^1.5 with E u = hover: E^-1 w when
    E is well conditioned, else a search over the null space (z in u = u_p + N z), a different parametrisation
    from the library's."""
    from scipy.linalg import null_space
    from scipy.optimize import minimize

    E = af.movement_matrix()
    lo, hi = af.rotor_limits()
    w = np.array([0, 0, af.weight, 0, 0, 0])
    n = af.n_rotors
    ideal = n * (af.weight / (n * af.thrust_coefficient)) ** 1.5
    if n == 6 and np.linalg.cond(E) < 1e8:
        u = np.linalg.solve(E, w)
        assert np.all(u >= -1e-9 * np.max(hi))  # attainable (rotors may sit on their idle limit)
        return float(np.sum(np.maximum(u, 0.0) ** 1.5)) / ideal, float(np.sum(u)) * af.thrust_coefficient / af.weight
    s = float(np.max(hi))
    N = null_space(E * s / np.array([af.weight] * 3 + [af.weight * 0.275] * 3)[:, None], rcond=1e-9)
    u_p = np.linalg.lstsq(E, w, rcond=None)[0] / s

    def f(z):
        return float(np.sum(np.maximum(u_p + N @ z, 0.0) ** 1.5))

    cons = [{"type": "ineq", "fun": lambda z: u_p + N @ z - lo / s},
            {"type": "ineq", "fun": lambda z: hi / s - u_p - N @ z}]
    best = min((minimize(f, z0, constraints=cons, method="SLSQP", options={"ftol": 1e-14, "maxiter": 500})
                for z0 in (np.zeros(N.shape[1]), np.linalg.lstsq(N, np.full(n, 0.3) - u_p, rcond=None)[0])),
               key=lambda r: r.fun if r.success else math.inf)
    u = np.maximum(u_p + N @ best.x, 0.0) * s
    np.testing.assert_allclose(E @ u, w, atol=1e-7 * af.weight)
    return float(np.sum(u**1.5)) / ideal, float(np.sum(u)) * af.thrust_coefficient / af.weight


def check_independently(e) -> None:
    """Every objective of evaluation ``e`` recomputed by the second formulations above."""
    af = e.airframe
    assert af is not None
    np.testing.assert_allclose(e.zero_moment_volume, independent_volume(af), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(e.lateral_authority, independent_authority(af), rtol=1e-6, atol=1e-8)
    survived = independent_survived(af)
    assert set(e.survived_motors) == survived, (e.design.label, e.survived_motors, survived)
    assert e.losses_survived == len(survived)
    if survived:
        margin = min(independent_margin(af, m) for m in survived)
        np.testing.assert_allclose(e.failure_torque_margin, margin, rtol=1e-5, atol=1e-8)
    else:
        assert e.failure_torque_margin == 0.0
    power, effort = independent_hover(af)
    np.testing.assert_allclose(e.hover_power, power, rtol=1e-7)
    np.testing.assert_allclose(e.hover_effort, effort, rtol=1e-6)
    np.testing.assert_allclose(e.thrust_to_weight, independent_thrust(af), rtol=1e-7)
    E = af.movement_matrix()
    if np.linalg.matrix_rank(E) == 6:
        np.testing.assert_allclose(e.condition_number, np.linalg.cond(E), rtol=1e-8)
    else:
        assert math.isinf(e.condition_number)


# ---------------------------------------------------------------------- geometry and symmetry
def test_rotor_axis_from_angles_contains_both_schemes_and_is_unit():
    rng = np.random.default_rng(1)
    for chi, g in rng.uniform(-3, 3, size=(20, 2)) * [1, 0.5]:
        np.testing.assert_allclose(rotor_axis_from_angles(chi, g, 0.0), rotor_axis(chi, g, "radial", "outward"))
        np.testing.assert_allclose(rotor_axis_from_angles(chi, -g, 0.0), rotor_axis(chi, g, "radial", "inward"))
        for s in (1, -1):
            np.testing.assert_allclose(rotor_axis_from_angles(chi, 0.0, s * g),
                                       rotor_axis(chi, g, "tangential", sign=s))
        a, b = rng.uniform(-1, 1, 2)
        n = rotor_axis_from_angles(chi, a, b)
        assert abs(np.linalg.norm(n) - 1) < 1e-14
        assert abs(n[2] - np.cos(a) * np.cos(b)) < 1e-14  # tilt = arccos(cos a cos b)


def test_ring_group_is_d6_and_maps_the_wrench_as_a_rigid_motion(vehicle):
    g = SymmetryGroup.of_ring(HEXA)
    g.check_closed()
    assert g.order == 12 and len(g.axis_preserving) == 4
    d = Design(HEXA, PPNNPN, (20, -15, 5, 20, -7, 12), (0, 5, -3, 0, 2, 8))
    E = d.airframe(vehicle).movement_matrix()
    for el in g.elements:
        E2 = el.apply(d).airframe(vehicle).movement_matrix()
        np.testing.assert_allclose(E2[:, list(el.permutation)], el.wrench_map() @ E, atol=1e-18)
        np.testing.assert_allclose(np.linalg.svd(E2, compute_uv=False), np.linalg.svd(E, compute_uv=False),
                                   rtol=1e-12)


def test_orbit_count_matches_burnside():
    """124 classes of the 1280 balanced spin x cant-sign designs at one tilt: (1280 + 2*8 + 3*64) / 12."""
    space = DesignSpace.ring(6, cant_deg=(20.0,))
    g = SymmetryGroup.of_ring(space.chi_deg)
    designs = list(space.designs())
    assert len(designs) == 1280
    assert len({g.canonical(x).key for x in designs}) == (1280 + 2 * 8 + 3 * 64) // 12 == 124
    assert sum(len(g.orbit(x)) for x in designs) / len(designs) > 11  # almost every orbit is full


def test_symmetric_images_share_every_frame_free_number(vehicle):
    g = SymmetryGroup.of_ring(HEXA)
    d = Design.uniform(HEXA, PNPNPN, (1, 1, -1, 1, 1, -1), 10.0)
    base = evaluate_design(d, vehicle)
    for el in g.elements:
        e = evaluate_design(el.apply(d), vehicle)
        assert e.losses_survived == base.losses_survived == 5
        np.testing.assert_allclose([e.hover_power, e.condition_number, e.zero_moment_volume],
                                   [base.hover_power, base.condition_number, base.zero_moment_volume], rtol=1e-9)
        if el.preserves_axes:
            np.testing.assert_allclose(e.lateral_authority, base.lateral_authority, rtol=1e-7, atol=1e-9)


# ---------------------------------------------------------------------- the issue's figures
@pytest.fixture(scope="module")
def hexa_search(vehicle) -> DesignSearchResult:
    return search(DesignSpace.ring(6, cant_deg=(10.0, 20.0, 30.0)), vehicle)


def _first_fixed(d: Design) -> bool:
    return d.spins[0] == 1 and d.cant_deg[0] > 0


@pytest.mark.slow
def test_issue_figures_come_out_of_the_exhaustive_search(hexa_search):
    r = hexa_search
    assert r.n_labelled == 3 * 1280 and len(r.evaluations) == 3 * 124

    def at(angle):
        return lambda d: d.uniform_cant_deg == angle and _first_fixed(d)

    h10, h20 = r.losses_histogram(at(10.0)), r.losses_histogram(at(20.0))
    assert sum(h10.values()) == sum(h20.values()) == 320
    assert max(h10) == 5 and h10[5] == 31  # best 5 of 6 at 10 deg, 31 designs
    assert max(h20) == 4  # best 4 of 6 at 20 deg
    assert h10 == {0: 93, 2: 51, 3: 38, 4: 107, 5: 31}
    # PX4's spin order (PNPNPN around the ring) with any cant signs: 5 of 6 at 10 deg, 4 of 6 at 20 and 30
    px4 = {a: max(e.losses_survived for e in r.evaluations if e.orbit[0].uniform_cant_deg == a
                  and SymmetryGroup.of_ring(HEXA).canonical(Design(HEXA, e.design.spins, (0,) * 6, (0,) * 6))
                  .spin_string == "PNPNPN") for a in (10.0, 20.0, 30.0)}
    assert px4 == {10.0: 5, 20.0: 4, 30.0: 4}
    # the 5-of-6 designs at 10 deg are effectively under-actuated; the fully actuated best is 4 of 6
    fa = [e for e in r.feasible if e.full_pose]
    assert max(e.losses_survived for e in fa) == 4
    assert all(not e.full_pose for e in r.evaluations if e.losses_survived == 5 and e.feasible)


@pytest.mark.slow
def test_px4_order_by_the_presets_themselves():
    """The PX4-order figure at 10 deg from the presets (PX4 motor numbering, tangential scheme, per-rotor signs)."""
    for tilt, expected in ((10.0, 5),):
        best = max(capability(airframes.hexa_x(tilt, "tangential", tilt_signs=tuple(float(c) for c in signs)))
                   .rotor_failures_survived for signs in itertools.product((1, -1), repeat=6))
        assert best == expected


def test_flat_rings(vehicle):
    flat = evaluate_design(Design.uniform(HEXA, PNPNPN), vehicle)
    assert flat.losses_survived == 0 and flat.verdict == "under-actuated" and flat.hover_power == pytest.approx(1.0)
    assert evaluate_design(Design.uniform(HEXA, PPNNPN), vehicle).losses_survived == 4
    # the preset itself (PX4 numbering) says the same
    assert evaluate_airframe(airframes.default()).losses_survived == 0


@pytest.mark.slow
def test_every_reported_design_recomputed_independently(hexa_search):
    assert hexa_search.pareto
    for e in hexa_search.pareto:
        check_independently(e)
    # and a few more of the landscape: the best-surviving ones, one that cannot hover level
    extra = sorted(hexa_search.evaluations, key=lambda e: -(e.losses_survived or 0))[:3]
    for e in extra:
        assert set(e.survived_motors) == independent_survived(e.airframe)


# ---------------------------------------------------------------------- reduction loses nothing
def test_reduced_search_equals_full_enumeration(vehicle):
    """A closed space: the spin orders of PNPNPN's orbit x all 64 cant signs at 20 deg, 128 labelled designs."""
    space = DesignSpace.ring(6, spins=["PNPNPN", "NPNPNP"], cant_deg=(20.0,))
    reduced = search(space, vehicle)
    full = search(space, vehicle, reduce=False)
    assert len(full.labelled) == reduced.n_labelled == 128
    assert reduced.n_failure_studies < len(full.labelled) / 5
    key = [(e.design.key, e.losses_survived, round(e.lateral_authority, 9), round(e.hover_power, 12))
           for e in reduced.evaluations]
    assert key == [(e.design.key, e.losses_survived, round(e.lateral_authority, 9), round(e.hover_power, 12))
                   for e in full.evaluations]
    assert [e.design.key for e in reduced.pareto] == [e.design.key for e in full.pareto]
    # the front taken over all 128 labelled designs as they are holds the same objective vectors
    front_all = pareto_front(full.labelled, reduced.objectives)
    vec = {(e.losses_survived, round(e.lateral_authority, 8), round(e.hover_power, 10),
            round(e.failure_torque_margin, 8)) for e in reduced.pareto}
    assert vec == {(e.losses_survived, round(e.lateral_authority, 8), round(e.hover_power, 10),
                    round(e.failure_torque_margin, 8)) for e in front_all}
    # invariance: every member of an orbit has the orbit's frame-free numbers
    g = SymmetryGroup.of_ring(HEXA)
    by_key = {e.design.key: e for e in full.labelled}
    for e in reduced.evaluations:
        for d in g.orbit(e.design):
            m = by_key[d.key]
            assert m.losses_survived == e.losses_survived
            assert m.hover_power == pytest.approx(e.hover_power, rel=1e-9, abs=0) or math.isinf(e.hover_power)


# ---------------------------------------------------------------------- refinement
def test_symbolic_movement_matrix_and_its_derivative(vehicle):
    d = Design(HEXA, PPNNPN, (20, -15, 5, 20, -7, 12), (0, 5, -3, 0, 2, 8))
    f, m = symbolic_movement_matrix(d, vehicle)
    theta = np.radians(np.array(d.cant_deg + d.dihedral_deg))
    np.testing.assert_allclose(np.array(f(theta)), d.airframe(vehicle).movement_matrix(), atol=1e-18)
    import casadi as ca

    t = ca.SX.sym("t", m)
    jac = ca.Function("j", [t], [ca.jacobian(ca.vec(f(t)), t)])
    h = 1e-6
    for k in (0, 4, 7, 11):
        e = np.zeros(m)
        e[k] = h
        fd = (np.array(f(theta + e)) - np.array(f(theta - e))).reshape(-1, order="F") / (2 * h)
        np.testing.assert_allclose(np.array(jac(theta))[:, k], fd, rtol=1e-6, atol=1e-13)


def test_gradient_refinement_gives_a_fully_actuated_five_of_six_design(vehicle):
    """From the 5-of-6 design at 10 deg (0.13 % authority) per-rotor angles reach full actuation, 5 losses kept."""
    start = evaluate_design(Design.uniform(HEXA, PNPNPN, (1, 1, -1, 1, 1, -1), 10.0), vehicle)
    assert start.losses_survived == 5 and not start.full_pose
    r = refine(start, vehicle, objective="condition", max_tilt_deg=30.0, hold=("authority", "power", "losses"))
    assert r.ok and r.best is not start and r.solver == "ipopt"
    b = r.best
    assert b.losses_survived == 5 and b.full_pose and b.max_tilt_deg <= 30.0 + 1e-9
    assert b.hover_power <= start.hover_power and b.lateral_authority > 0.05
    check_independently(b)
    # the pattern search improves the authority of the same start too, confirmed by the core
    p = refine(start, vehicle, objective="authority", method="pattern", max_tilt_deg=30.0, budget=120)
    assert p.best.lateral_authority >= start.lateral_authority and p.best.losses_survived == 5


def test_refine_rejects_bad_input(vehicle):
    e = evaluate_design(Design.uniform(HEXA, PPNNPN, (1, -1, 1, -1, 1, -1), 20.0), vehicle)
    with pytest.raises(InputError, match="objective"):
        refine(e, vehicle, objective="speed")
    with pytest.raises(InputError, match="method"):
        refine(e, vehicle, method="newton")
    flat = evaluate_design(Design.uniform(HEXA, PNPNPN), vehicle)
    with pytest.raises(InputError, match="rank"):
        refine(flat, vehicle, objective="condition", max_tilt_deg=20)


# ---------------------------------------------------------------------- space, vehicle, constraints
def test_space_and_vehicle_validation(vehicle):
    with pytest.raises(InputError, match="spin"):
        DesignSpace.ring(6, spins=["PNPNP"])
    with pytest.raises(InputError, match="cant_deg"):
        DesignSpace.ring(6, cant_deg=(95.0,))
    with pytest.raises(InputError, match="n_rotors"):
        ring_arm_angles(3)
    with pytest.raises(InputError, match="thrust_to_weight"):
        Vehicle.from_airframe(thrust_to_weight=0.5)
    with pytest.raises(InputError, match="min_authority"):
        Constraints(min_authority=2.0)
    v3 = vehicle.scaled(thrust_to_weight=3.0)
    assert v3.flat_thrust_to_weight(6) == pytest.approx(3.0) and v3.mass == vehicle.mass
    assert ring_arm_angles(4) == (45.0, 135.0, 225.0, 315.0)
    # max tilt filters, "separate" gives the tangential and the radial family
    sp = DesignSpace.ring(6, spins=["PNPNPN"], cant_signs="spins", cant_deg=(10, 40), dihedral_deg=(-20,),
                          combine="separate", max_tilt_deg=30)
    assert sorted((d.uniform_cant_deg, d.uniform_dihedral_deg) for d in sp.designs()) == [(0.0, -20.0), (10.0, 0.0)]


def test_constraints_make_designs_infeasible(vehicle):
    space = DesignSpace.ring(6, spins=["PPNNPN"], cant_signs=["+-+-+-", "++-++-"], cant_deg=(10.0, 20.0))
    r = search(space, vehicle, constraints=Constraints(min_authority=0.1))
    assert all(e.lateral_authority >= 0.1 for e in r.feasible)
    assert any(e.status.value == "violates constraints" for e in r.evaluations)
    none = search(space, vehicle, constraints=Constraints(min_losses_survived=6))
    assert none.status.value == "no feasible design" and none.failed and none.chosen is None


def test_design_layouts_and_files_round_trip(vehicle, tmp_path):
    from mrctrl.airframe_io import save_airframe

    uniform = Design.uniform(HEXA, PPNNPN, (1, -1, 1, -1, 1, -1), 20.0)
    mixed = Design(HEXA, PPNNPN, (20, -15, 5, 20, -7, 12), (0, 5, -3, 0, 2, 8))
    radial = Design(HEXA, PNPNPN, (0,) * 6, (-20,) * 6)
    assert uniform.layout(0.275).scheme == "tangential" and radial.layout(0.275).configuration == "inward"
    assert mixed.layout(0.275) is None
    px4_radial = airframes.from_motor_table("hexa_x", 20, "radial").movement_matrix()
    np.testing.assert_allclose(radial.airframe(vehicle).movement_matrix(), px4_radial[:, [0, 4, 2, 1, 5, 3]],
                               atol=1e-18)
    for d in (uniform, mixed, radial):
        af = d.airframe(vehicle)
        back = load_airframe(save_airframe(af, tmp_path / f"{d.spin_string}.toml"))
        np.testing.assert_allclose(back.movement_matrix(), af.movement_matrix(), rtol=1e-12, atol=1e-20)
        again = Design.from_airframe(back)
        np.testing.assert_allclose(again.cant_deg, d.cant_deg, atol=1e-9)
        np.testing.assert_allclose(again.dihedral_deg, d.dihedral_deg, atol=1e-9)


# ---------------------------------------------------------------------- command line and files
@pytest.mark.slow
def test_cli_end_to_end(tmp_path, capsys):
    out = tmp_path / "d"
    code = main(["design", "--spins", "PPNNPN,PNPNPN", "--cant-signs", "+-+-+-,++-++-", "--cant", "10,20",
                 "--max-tilt", "25", "--refine", "condition,authority", "--quiet", "--out", str(out)])
    assert code == 0
    files = {p.name for p in out.iterdir()}
    assert {"pareto.csv", "classes.csv", "pareto.png", "report.md", "manifest.json", "designs"} <= files
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["schema"] == SCHEMA and manifest["mrctrl_version"]
    assert set(manifest["files"]) >= {"pareto.csv", "report.md"}
    rows = read_csv(out / "pareto.csv")
    assert rows and sum(r["chosen"] == "1" for r in rows) == 1
    report = (out / "report.md").read_text()
    assert SCHEMA in report and "upper rotor limit removed" in report and "thrust-to-weight 3" in report
    assert "How the answer changes with the rotor limits" in report
    # the recommended design was flown through every loss the analysis certifies (issue 20)
    (chosen,) = [r for r in rows if r["chosen"] == "1"]
    flown = manifest["flights"][0]
    assert flown["design"] == chosen["label"] and flown["claimed"] == [int(m) for m in
                                                                         chosen["survived_motors"].split(";")]
    assert chosen["flight_verified_losses"] == f"{len(flown['verified'])}/{len(flown['claimed'])}"
    assert all(r["flight_verified_losses"] == "" for r in rows if r["chosen"] == "0")  # not flown
    assert "## Flight verification" in report and flown["summary"] in report
    assert all(f["runs"] == 6 for f in flown["losses"] if f["status"] in ("level", "tilted"))  # 2 plants x 3
    assert all(f["runs"] == 0 and not f["verified"] for f in flown["losses"] if f["status"] not in ("level", "tilted"))
    # every design file loads, and the core gives the numbers of the CSV (the independent checks too)
    for row in rows:
        af = load_airframe(out / row["file"])
        e = evaluate_airframe(af)
        assert e.losses_survived == int(row["losses_survived"])
        np.testing.assert_allclose(e.lateral_authority, float(row["lateral_authority"]), rtol=1e-7, atol=1e-10)
        np.testing.assert_allclose(e.hover_power, float(row["hover_power"]), rtol=1e-9)
        check_independently(e)
        capsys.readouterr()
        assert main(["info", "--airframe", str(out / row["file"]), "--json"]) == 0
        info = json.loads(capsys.readouterr().out)
        assert json.dumps(info)  # strict JSON
    # a re-run into the same folder replaces the files and removes stale design files
    stale = out / "designs" / "99-old.toml"
    manifest["files"]["designs/99-old.toml"] = "x"
    (out / "manifest.json").write_text(json.dumps(manifest))
    stale.write_text("# old")
    assert main(["design", "--spins", "PPNNPN", "--cant-signs", "+-+-+-", "--cant", "10", "--refine", "none",
                 "--no-sensitivity", "--no-figure", "--fly", "none", "--quiet", "--out", str(out)]) == 0
    assert not stale.exists()
    assert "were not flown here" in (out / "report.md").read_text()


def test_cli_errors_exit_2_naming_the_value(tmp_path, capsys):
    afile = tmp_path / "file"
    afile.write_text("x")
    assert main(["design", "--out", str(afile), "--quiet"]) == 2
    assert "exists and is not a folder" in capsys.readouterr().err
    assert main(["design", "--out", str(afile / "sub"), "--quiet"]) == 2
    assert "not a writable folder" in capsys.readouterr().err
    assert main(["design", "--cant", "ten", "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "'ten'" in capsys.readouterr().err
    assert main(["design", "--spins", "PPX", "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "PPX" in capsys.readouterr().err
    assert main(["design", "--objective", "beauty", "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "beauty" in capsys.readouterr().err
    assert main(["design", "--fly-seeds", "0", "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "--fly-seeds must be an integer >= 1, got 0" in capsys.readouterr().err
    assert main(["design", "--cant", "40", "--max-tilt", "30", "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "empty" in capsys.readouterr().err
    with pytest.raises(InputError, match="not a folder"):
        prepare_output_dir(afile)


def test_results_are_strict_json(vehicle):
    space = DesignSpace.ring(6, spins=["PPNNPN"], cant_signs=["+-+-+-"], cant_deg=(10.0,))
    r = search(space, vehicle)
    assert r.ok and r.chosen is not None and r.chosen.ok
    json.dumps(r.to_dict(), allow_nan=False)
    json.dumps(r.chosen.to_dict(), allow_nan=False)
    flat = evaluate_design(Design.uniform(HEXA, PNPNPN), vehicle)
    json.dumps(flat.to_dict(), allow_nan=False)  # infinite condition number -> null


def test_the_search_on_a_dask_cluster_gives_the_in_process_answer(vehicle, dask_client):
    """The reduced search's orbits evaluated in chunks by the workers of a LocalCluster of 2 processes: the same
    evaluations, orbit for orbit and in the same order, the same counts, front and recommended design."""
    space = DesignSpace.ring(6, spins=["PNPNPN", "NPNPNP", "PPNNPN"], cant_deg=(10.0, 20.0))
    here = search(space, vehicle)
    there = search(space, vehicle, client=dask_client)
    assert [e.design.key for e in there.evaluations] == [e.design.key for e in here.evaluations]
    assert [e.orbit_size for e in there.evaluations] == [e.orbit_size for e in here.evaluations]
    for a, b in zip(here.evaluations, there.evaluations, strict=True):
        assert (a.losses_survived, a.feasible) == (b.losses_survived, b.feasible)
        assert a.lateral_authority == pytest.approx(b.lateral_authority, rel=1e-12, abs=1e-15)
    assert (there.n_capabilities, there.n_failure_studies) == (here.n_capabilities, here.n_failure_studies)
    assert [e.design.key for e in there.pareto] == [e.design.key for e in here.pareto]
    assert there.chosen.design.key == here.chosen.design.key
    with pytest.raises(InputError, match="client must be a Dask"):
        search(space, vehicle, client="tcp://localhost:8786")


def test_design_cli_refuses_negative_workers(tmp_path, capsys):
    assert main(["design", "--workers", "-1", "--cant", "10", "--out", str(tmp_path / "d"), "--quiet"]) == 2
    assert "--workers must be an integer >= 0" in capsys.readouterr().err


def test_the_design_tables_are_plain_csv_with_their_units_in_the_manifest(tmp_path):
    """Issue 21: pareto.csv opens with pandas.read_csv and csv.reader as it is (no comment lines)."""
    import csv

    import pandas as pd

    out = tmp_path / "d"
    assert main(["design", "--spins", "PPNNPN", "--cant-signs", "+-+-+-", "--cant", "10", "--refine", "none",
                 "--no-sensitivity", "--no-figure", "--fly", "none", "--quiet", "--out", str(out)]) == 0
    for name in ("pareto.csv", "classes.csv"):
        df = pd.read_csv(out / name)
        with open(out / name, newline="") as fh:
            rows = list(csv.reader(fh))
        assert list(df.columns) == rows[0] and len(df) == len(rows) - 1 >= 1
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["csv"]["units"]["cant_deg"] == "deg" and "flight_verified_losses" in manifest["csv"]["columns"]
    assert read_csv(out / "pareto.csv")[0]["id"] == "1"
    (out / "other.csv").write_text("a,b\n1,2\n")
    with pytest.raises(InputError, match="not a mrctrl.design/1 design table"):
        read_csv(out / "other.csv")
