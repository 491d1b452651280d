"""Rotor failures: failed rotors stay at zero, the attainability report, hover margins cross-checked."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from controllers.allocation import AllocationStatus, QPAllocator, attainability_report, hover_margins
from controllers.allocation.failures import STANDARD_FRACTION, standard_wrenches
from mrctrl import airframes
from mrctrl.errors import InputError
from mrctrl.trim import hover_wrench

FLAT = airframes.default()
TILTED = airframes.default(tilt_deg=20, scheme="tangential")


@given(st.sets(st.integers(0, 5), min_size=1, max_size=3), st.lists(st.floats(-20, 20), min_size=6, max_size=6),
       st.booleans())
def test_failed_rotors_are_held_at_zero(failed, dw, prioritized):
    af = TILTED.with_failed_rotors(sorted(failed))
    r = QPAllocator(af, priorities="default" if prioritized else None).allocate(hover_wrench(af) + np.array(dw))
    assert np.all(r.omega_squared[sorted(failed)] == 0.0)
    assert not np.any(r.saturated[sorted(failed)])  # failed rotors are not reported as saturating


def test_flat_hexa_with_one_failed_rotor_still_hovers():
    report = attainability_report(FLAT.with_failed_rotors([0]))
    assert report.failed_motors == (1,) and report.can_hover
    assert report.attainable["hover"]
    hover = next(c for c in report.checks if c.name == "hover")
    assert hover.rpm[0] == 0.0 and hover.rpm[1] < 1.0  # the opposite rotor stops too (to 1e-11 of omega_max^2)
    # yaw towards the failed rotor's reaction is lost: one sign of tau_z has no margin left
    lo, hi = report.torque_margins["tau_z"]
    assert min(abs(lo), abs(hi)) < 1e-9 < max(abs(lo), abs(hi))
    assert not all(report.attainable.values())
    assert "**no**" in report.to_markdown() and "failed motors: 1" in str(report)


def test_tilted_hexa_with_a_failed_rotor_cannot_hover_level():
    # rank-6 E_B and five rotors: six equations, five unknowns
    report = attainability_report(TILTED.with_failed_rotors([0]))
    assert not report.can_hover and report.torque_margins is None
    assert not report.attainable["hover"]
    assert "not attainable" in report.to_markdown()


def test_healthy_margins_match_the_qp_at_the_boundary():
    margins = hover_margins(FLAT)
    alloc = QPAllocator(FLAT)
    for k, name in ((3, "tau_x"), (4, "tau_y"), (5, "tau_z")):
        lo, hi = margins[name]
        assert lo < 0 < hi
        for bound in (lo, hi):
            w = hover_wrench(FLAT)
            w[k] = 0.99 * bound
            assert alloc.allocate(w).status is AllocationStatus.OPTIMAL
            w[k] = 1.01 * bound
            assert alloc.allocate(w).status is AllocationStatus.SATURATED
    # symmetry of the Hexa X: roll and yaw margins are symmetric about zero
    assert margins["tau_x"][0] == pytest.approx(-margins["tau_x"][1], rel=1e-6)


def test_standard_set_is_hover_plus_a_tenth_of_the_healthy_margins():
    ws = standard_wrenches(TILTED)
    assert "hover" in ws and len(ws) == 1 + 2 * 5  # 3 torques + Fx, Fy (rank 6), both signs
    healthy = hover_margins(TILTED)
    w = ws["hover +10% tau_y margin"]
    assert w[4] == pytest.approx(STANDARD_FRACTION * healthy["tau_y"][1])
    report = attainability_report(TILTED)  # healthy: everything attainable
    assert all(report.attainable.values())
    assert len(standard_wrenches(FLAT)) == 7  # no lateral force on a flat layout


def test_report_accepts_named_or_array_wrenches():
    w = hover_wrench(FLAT)
    named = attainability_report(FLAT, {"hover": w, "too much": 3 * w})
    assert named.attainable == {"hover": True, "too much": False}
    arr = attainability_report(FLAT, np.vstack([w, 3 * w]), backend="daqp")
    assert arr.attainable == {"wrench 1": True, "wrench 2": False}
    with pytest.raises(InputError, match=r"\(N, 6\) array"):
        attainability_report(FLAT, np.zeros((2, 5)))
