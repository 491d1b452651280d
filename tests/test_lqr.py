"""LQR baseline: gains against an independent Riccati solution, structure (the verdict's choice of law on the
flat, the tangential and the paper's radial tilt), hover, fallbacks."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from controllers.allocation import PseudoInverseAllocator
from controllers.common import ControlStatus, default_allocator
from controllers.lqr import LQRController, LQRWeights
from mrctrl import airframes
from mrctrl.conventions import euler_state_to_quaternion_state
from mrctrl.errors import InputError
from mrctrl.protocols import Controller, ControlOutput
from mrctrl.references import Hover
from mrctrl.simulation import simulate
from mrctrl.trim import hover_trim
from mrctrl.wind import parse_wind_spec

FLAT = airframes.default()
TILTED = airframes.default(tilt_deg=20, scheme="tangential")
RADIAL = airframes.default(tilt_deg=20)  # the paper's case: rank 6 but effectively under-actuated


@pytest.mark.parametrize("af", [FLAT, TILTED, RADIAL], ids=["flat", "tangential", "radial"])
def test_gain_matches_an_independent_riccati_solution_and_is_stabilising(af):
    c = LQRController(af)
    Q = c.weights.state_matrix()
    R = c.weights.input_matrix(af)
    S = scipy.linalg.solve_continuous_are(c.A, c.B, Q, R)
    np.testing.assert_allclose(c.K, np.linalg.solve(R, c.B.T @ S), rtol=1e-6, atol=1e-8)
    assert np.all(np.linalg.eigvals(c.A - c.B @ c.K).real < 0)
    assert c.K.shape == (6, 12)


def test_wrench_input_matrix_is_exact_and_flat_gets_no_lateral_force_gain():
    c = LQRController(FLAT)
    np.testing.assert_allclose(c.K[0:2], 0.0, atol=1e-12)  # a flat hexarotor has no Fx, Fy
    # B_w from the pseudo-inverse equals the physics: dv/dF = R/m (level: I/m), dw/dtau = J^-1
    np.testing.assert_allclose(c.B[8, 2], 1.0 / FLAT.mass, rtol=1e-9)
    np.testing.assert_allclose(c.B[9:12, 3:6], np.linalg.inv(FLAT.inertia_matrix), rtol=1e-9, atol=1e-12)
    t = LQRController(TILTED)
    assert t.full_pose and not c.full_pose
    np.testing.assert_allclose(t.B[6:9, 0:3], np.eye(3) / TILTED.mass, rtol=1e-9, atol=1e-12)
    assert np.abs(t.K[0:2]).max() > 1.0
    # the radial tilt has rank 6 but 0.6 % of its weight laterally: the verdict says vector the thrust, so the
    # LQR gets no lateral-force input (before, it asked for lateral force and saturated the rotors)
    r = LQRController(RADIAL)
    assert not r.full_pose
    np.testing.assert_allclose(r.K[0:2], 0.0, atol=0)
    np.testing.assert_allclose(r.B[:, 0:2], 0.0, atol=0)
    assert LQRController(RADIAL, authority_threshold=0.005).full_pose


@pytest.mark.parametrize("allocator", [None, "pinv"], ids=["qp-allocator", "pinv+clip"])
def test_lqr_hovers_from_an_offset(allocator):
    alloc = PseudoInverseAllocator(FLAT) if allocator == "pinv" else None
    c = LQRController(FLAT, reference=Hover(position=(0.0, 0.0, 1.0)), allocator=alloc)
    x0 = np.zeros(12)
    x0[0:3] = (0.3, -0.2, 1.2)
    x0[3] = np.radians(5.0)
    res = simulate(FLAT, 6.0, x0=x0, controller=c)
    assert res.completed
    err = np.linalg.norm(res.position - np.array([0.0, 0.0, 1.0]), axis=1)
    assert err[0] > 0.3 and err[res.t >= 5.0].max() < 0.01
    assert np.abs(res.euler[res.t >= 5.0]).max() < np.radians(0.5)


def test_lqr_with_observer_holds_position_in_steady_wind():
    res_no = simulate(FLAT, 6.0, controller=LQRController(FLAT, observer=False), wind=parse_wind_spec("steady:2,1,0"))
    res_obs = simulate(FLAT, 6.0, controller=LQRController(FLAT, observer=True), wind=parse_wind_spec("steady:2,1,0"))
    off_no = np.linalg.norm(res_no.position[-1])
    off_obs = np.linalg.norm(res_obs.position[-1])
    assert off_no > 0.02 and off_obs < 0.1 * off_no


def test_invalid_state_gives_hover_and_protocol_output():
    c = LQRController(FLAT)
    assert isinstance(c, Controller)
    out = c.step(0.0, np.full(13, np.nan))
    assert isinstance(out, ControlOutput) and out.fallback and out.status is ControlStatus.INVALID_STATE
    np.testing.assert_allclose(out.omega_squared, hover_trim(FLAT).omega_squared)
    ok = c.step(0.0, euler_state_to_quaternion_state(np.zeros(12)))
    assert not ok.fallback and np.allclose(ok.omega_squared, hover_trim(FLAT).omega_squared, rtol=1e-6)


def test_bad_arguments():
    with pytest.raises(InputError, match="period must be > 0 s"):
        LQRController(FLAT, period=0.0)
    with pytest.raises(InputError, match="LQRWeights.force must be 1 or 3 finite numbers > 0"):
        LQRWeights(force=0.0)
    with pytest.raises(InputError, match="state must have 13"):
        LQRController(FLAT).step(0.0, np.zeros(3))
    assert hasattr(default_allocator(FLAT), "allocate")
