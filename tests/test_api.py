"""Tests of the API itself: public names documented, random airframes behave, protocols are satisfied."""

import importlib
import inspect

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from mrctrl import Airframe, Rotor
from mrctrl.geometry import movement_matrix_from_geometry
from mrctrl.model import build_model

CORE_MODULES = ["mrctrl.airframe", "mrctrl.airframes", "mrctrl.airframe_io", "mrctrl.geometry", "mrctrl.model",
                "mrctrl.simulation", "mrctrl.trim", "mrctrl.conventions", "mrctrl.protocols", "mrctrl.codegen",
                "mrctrl.scenarios", "mrctrl.errors", "mrctrl.wind", "mrctrl.references", "mrctrl.validation"]


def test_public_api_is_documented():
    missing = []
    for name in CORE_MODULES:
        mod = importlib.import_module(name)
        assert mod.__doc__, name
        for attr, obj in vars(mod).items():
            if attr.startswith("_") or getattr(obj, "__module__", None) != name:
                continue
            if (inspect.isfunction(obj) or inspect.isclass(obj)) and not inspect.getdoc(obj):
                missing.append(f"{name}.{attr}")
    assert not missing, f"undocumented public names: {missing}"


vec = st.tuples(*[st.floats(-1, 1, allow_nan=False)] * 3)
axis = vec.filter(lambda v: np.linalg.norm(v) > 0.1)


@st.composite
def random_airframes(draw):
    n = draw(st.integers(4, 8))
    rotors = tuple(Rotor(draw(vec), draw(axis), draw(st.sampled_from([1, -1]))) for _ in range(n))
    return Airframe(mass=draw(st.floats(0.2, 20)), inertia=np.diag(draw(st.tuples(*[st.floats(0.01, 1)] * 3))),
                    rotors=rotors, thrust_coefficient=draw(st.floats(1e-6, 1e-4)),
                    drag_coefficient=draw(st.floats(0, 1e-5)))


@given(random_airframes())
def test_random_airframe_movement_matrix_and_model_agree(af):
    E = af.movement_matrix()
    assert E.shape == (6, af.n_rotors) and np.all(np.isfinite(E))
    # superposition: the wrench of all rotors is the sum of single-rotor wrenches (eqs. 14-15)
    u = np.arange(1, af.n_rotors + 1) * 1e4
    singles = sum(movement_matrix_from_geometry(af.positions[:, [i]], af.axes[:, [i]], af.spins[[i]],
                                                af.thrust_coefficient, af.drag_coefficient)[:, 0] * u[i]
                  for i in range(af.n_rotors))
    np.testing.assert_allclose(E @ u, singles, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.array(build_model(af).wrench(u)).ravel(), E @ u, rtol=1e-12, atol=1e-12)
    # thrust force magnitude of each rotor is b regardless of its axis
    np.testing.assert_allclose(np.linalg.norm(E[:3], axis=0), af.thrust_coefficient, rtol=1e-12)
