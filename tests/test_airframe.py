"""Airframes: validation (table-driven, matched on the message), presets and PX4 numbering, TOML files."""

import math

import numpy as np
import pytest

from mrctrl import Airframe, AirframeError, Rotor, UnknownPresetError, airframes
from mrctrl.airframe_io import airframe_from_dict, airframe_to_dict, load_airframe, save_airframe
from mrctrl.conventions import CCW, CW, GRAVITY, rpm_to_rad_s


def _rotors(n=6):
    return tuple(Rotor((math.cos(a), math.sin(a), 0.0), (0, 0, 1), CW if i % 2 else CCW)
                 for i, a in enumerate(np.linspace(0, 2 * np.pi, n, endpoint=False)))


def _kw(**over):
    kw = dict(mass=2.0, inertia=np.diag([0.03, 0.03, 0.06]), rotors=_rotors(), thrust_coefficient=3e-5,
              drag_coefficient=7e-7)
    kw.update(over)
    return kw


BAD_AIRFRAMES = [
    ({"mass": -1.0}, r"Airframe.mass \[kg\] must be > 0 .*-1.0"),
    ({"mass": 0.0}, r"Airframe.mass .* got 0.0"),
    ({"mass": float("nan")}, r"Airframe.mass .* got nan"),
    ({"inertia": [[0.03, 0.01, 0], [0, 0.03, 0], [0, 0, 0.06]]}, r"inertia must be symmetric"),
    ({"inertia": np.diag([0.03, -0.002, 0.06])}, r"symmetric positive definite \(smallest eigenvalue -0.002\)"),
    ({"inertia": np.diag([0.03, np.nan, 0.06])}, r"inertia must be finite"),
    ({"inertia": np.eye(2)}, r"inertia must be 3x3"),
    ({"thrust_coefficient": 0.0}, r"thrust_coefficient .* got 0.0"),
    ({"drag_coefficient": -1e-7}, r"drag_coefficient .* >= 0 .*-1e-07"),
    ({"rotor_inertia": float("inf")}, r"rotor_inertia .* got inf"),
    ({"omega_max": 0.0}, r"omega_max .* got 0.0"),
    ({"omega_min": 700.0, "omega_max": 600.0}, r"omega_max must exceed omega_min"),
    ({"rotors": _rotors(3)}, r"at least 4 rotors .* got 3"),
    ({"body_drag": (0.1, -0.1, 0.1)}, r"body_drag must be >= 0"),
    ({"failed_rotors": (6,)}, r"failed_rotors must be 0-based indices in \[0, 5\], got \[6\]"),
    ({"name": ""}, r"name must be a non-empty string"),
    # finite values whose products overflow (a mass of 1e308 kg gave an infinite weight, refused later and unnamed)
    ({"mass": 1e308}, r"Airframe.mass \[kg\] = 1e\+308 is too large: its weight m g overflows"),
    ({"omega_max": 1e200}, r"Airframe.omega_max \[rad/s\] = 1e\+200 is too large: omega_max\^2 overflows"),
    ({"thrust_coefficient": 1e303}, r"thrust_coefficient \[N s\^2\] = 1e\+303 is too large"),
    ({"drag_coefficient": 1e303}, r"drag_coefficient \[N m s\^2\] = 1e\+303 is too large"),
]


@pytest.mark.parametrize(("change", "message"), BAD_AIRFRAMES)
def test_invalid_airframe_raises_naming_field_and_value(change, message):
    with pytest.raises(AirframeError, match=message):
        Airframe(**_kw(**change))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"position": (0, 0, float("nan")), "axis": (0, 0, 1), "spin": 1}, r"Rotor.position must be finite"),
        ({"position": (0, 0, 0), "axis": (0, 0, 0), "spin": 1}, r"Rotor.axis must be a nonzero vector"),
        ({"position": (0, 0, 0), "axis": (0, 0, 1), "spin": 0}, r"Rotor.spin must be \+1 \(CW\) or -1"),
        ({"position": (0, 0), "axis": (0, 0, 1), "spin": 1}, r"Rotor.position must have length 3"),
    ],
)
def test_invalid_rotor(kwargs, message):
    with pytest.raises(AirframeError, match=message):
        Rotor(**kwargs)


def test_errors_are_value_errors():
    with pytest.raises(ValueError):
        Airframe(**_kw(mass=-1))
    with pytest.raises(ValueError, match=r"unknown airframe preset 'hexa_y' \(did you mean 'hexa_x'\?\); "
                                         "known presets: default, hexa_x"):
        airframes.get("hexa_y")
    with pytest.raises(UnknownPresetError):
        airframes.get("hexa_y")
    with pytest.raises(AirframeError, match="scheme must be one of .* got 'spiral'"):
        airframes.hexa_x(10, scheme="spiral")
    with pytest.raises(AirframeError, match="tilt_deg must be finite"):
        airframes.hexa_x(float("nan"))


def test_rotor_axis_is_normalised():
    r = Rotor((0, 0, 0), (0, 0, 2), CW)
    assert r.axis == (0.0, 0.0, 1.0)


def test_default_hovers_at_exactly_3480_rpm():
    af = airframes.default()
    omega = rpm_to_rad_s(3480.0)
    thrust = af.movement_matrix() @ np.full(6, omega**2)
    np.testing.assert_allclose(thrust, [0, 0, af.mass * GRAVITY, 0, 0, 0], atol=1e-12)
    assert af.thrust_coefficient == 3.13e-5 and af.drag_coefficient == 7.5e-7 and af.rotor_inertia == 6e-5
    assert 2.0 < af.mass < 3.0


# PX4 Hexa X: 1 right CW, 2 left CCW, 3 front-left CW, 4 rear-right CCW, 5 front-right CCW, 6 rear-left CW
PX4_HEXA_X = [("right", CW), ("left", CCW), ("front-left", CW), ("rear-right", CCW), ("front-right", CCW),
              ("rear-left", CW)]


def _where(p):
    x, y = p[0], p[1]
    fb = "front" if x > 1e-9 else "rear" if x < -1e-9 else ""
    lr = "left" if y > 1e-9 else "right" if y < -1e-9 else ""
    return "-".join(s for s in (fb, lr) if s)


def test_hexa_x_px4_numbering():
    af = airframes.hexa_x()
    assert [(_where(r.position), r.spin) for r in af.rotors] == PX4_HEXA_X


@pytest.mark.parametrize(
    ("preset", "expected"),
    [
        ("quad_x", [("front-right", CCW), ("rear-left", CCW), ("front-left", CW), ("rear-right", CW)]),
        ("quad_plus", [("right", CCW), ("left", CCW), ("front", CW), ("rear", CW)]),
        ("hexa_plus", [("front", CW), ("rear", CCW), ("rear-left", CW), ("front-right", CCW), ("front-left", CCW),
                       ("rear-right", CW)]),
    ],
)
def test_other_presets_px4_numbering(preset, expected):
    af = airframes.get(preset)
    assert [(_where(r.position), r.spin) for r in af.rotors] == expected


@pytest.mark.parametrize("preset", ["hexa_x", "hexa_plus", "quad_x", "quad_plus", "octo_x"])
def test_presets_balance_spins_and_sit_on_a_circle(preset):
    af = airframes.get(preset)
    assert af.spins.sum() == 0
    np.testing.assert_allclose(np.linalg.norm(af.positions, axis=0), airframes.ARM_LENGTH)


def test_tilted_default_needs_more_rpm():
    from mrctrl.trim import hover_trim

    flat, tilted = hover_trim(airframes.default()), hover_trim(airframes.default(tilt_deg=20))
    np.testing.assert_allclose(flat.rpm, 3480.0, rtol=1e-12)
    # every rotor's vertical thrust is b w^2 cos(20 deg)
    np.testing.assert_allclose(tilted.rpm, 3480.0 / math.sqrt(math.cos(math.radians(20))), rtol=1e-9)


def test_radial_inward_is_cr_eq11():
    af = airframes.hexa_x(10)  # inward: axes lean towards the centre
    for r in af.rotors:
        assert np.dot(r.axis[:2], r.position[:2]) < 0
    af = airframes.hexa_x(10, configuration="outward")
    for r in af.rotors:
        assert np.dot(r.axis[:2], r.position[:2]) > 0


def test_failed_rotors_have_zero_bounds():
    af = airframes.default().with_failed_rotors([2])
    lo, hi = af.rotor_limits()
    assert lo[2] == hi[2] == 0.0 and hi[0] > 0
    assert af.movement_matrix().shape == (6, 6)


@pytest.mark.parametrize("af", [airframes.default(), airframes.hexa_x(15, "tangential"),
                                airframes.octo_x(10).replace(layout=None, name="explicit")])
def test_toml_round_trip(tmp_path, af):
    path = save_airframe(af, tmp_path / "a.toml")
    back = load_airframe(path)
    assert back == af
    np.testing.assert_array_equal(back.movement_matrix(), af.movement_matrix())


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("mass = [", "invalid TOML"),
        ('mass = 1.0\nmas = 2.0\n', r"unknown key\(s\) \['mas'\]"),
        ("mass = 1.0\n", r"missing required key\(s\)"),
    ],
)
def test_bad_toml(tmp_path, text, message):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(AirframeError, match=message):
        load_airframe(p)


def test_bad_dict_keys_and_missing_file(tmp_path):
    d = airframe_to_dict(airframes.default())
    d["layout"]["tilt"] = 3.0
    with pytest.raises(AirframeError, match=r"unknown \[layout\] key\(s\) \['tilt'\]"):
        airframe_from_dict(d)
    d = airframe_to_dict(airframes.default())
    d["mass"] = -2.0
    with pytest.raises(AirframeError, match="mass .* -2.0"):
        airframe_from_dict(d)
    with pytest.raises(AirframeError, match="cannot read airframe file"):
        load_airframe(tmp_path / "missing.toml")
