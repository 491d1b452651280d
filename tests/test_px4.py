"""PX4 control-allocation export/import: PX4's own effectiveness formula, exact round trips, PX4 motor numbering
(against PX4's ROMFS airframes), malformed files, atomic writes, the README example."""

import math
import os
import re
import stat
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mrctrl import Airframe, AirframeError, Rotor, airframes
from mrctrl import px4 as px4_module
from mrctrl.airframes import BODY_DRAG, DEFAULT_MASS, INERTIA, MAX_RPM, PRESETS, ROTOR_INERTIA
from mrctrl.conventions import CCW, CW, rpm_to_rad_s
from mrctrl.px4 import (
    PX4_MAX_ROTORS,
    SCHEMA_VERSION,
    airframe_from_px4,
    px4_parameters,
    px4_params_text,
    read_px4_params,
    rotor_param,
    write_px4_params,
)

ROOT = Path(__file__).resolve().parents[1]
TILTS = [
    (0.0, "radial", "inward"),
    (10.0, "radial", "inward"),
    (20.0, "radial", "inward"),
    (10.0, "radial", "outward"),
    (20.0, "radial", "outward"),
    (10.0, "tangential", "inward"),
    (20.0, "tangential", "inward"),
]
CASES = [(preset, *tilt) for preset in PRESETS for tilt in TILTS]
CASE_IDS = [f"{p}-{s}-{c}-{t:g}" for p, t, s, c in CASES]
FRD = np.diag([1.0, -1.0, -1.0])


def _airframe(preset, tilt, scheme, configuration):
    return PRESETS[preset](tilt_deg=tilt, scheme=scheme, configuration=configuration)


def _close(actual, expected, rtol=1e-12):
    """Equal to ``rtol`` relative to the largest entry of ``expected``."""
    np.testing.assert_allclose(actual, expected, rtol=0, atol=rtol * float(np.max(np.abs(expected))))


def px4_effectiveness_independent(params):
    """PX4's ActuatorEffectivenessRotors::computeEffectivenessMatrix written out independently of mrctrl.px4:
    rows [Mx, My, Mz, Fx, Fy, Fz] in FRD per unit motor output c^2; thrust = CT a, moment = CT p x a - CT KM a."""
    n = params["CA_ROTOR_COUNT"]
    eff = np.zeros((6, n))
    for i in range(n):
        def g(field, i=i):
            return params[f"CA_ROTOR{i}_{field}"]
        axis = np.array([g("AX"), g("AY"), g("AZ")])
        axis = axis / np.linalg.norm(axis)
        pos = np.array([g("PX"), g("PY"), g("PZ")])
        ct, km = g("CT"), g("KM")
        eff[0:3, i] = ct * np.cross(pos, axis) - ct * km * axis
        eff[3:6, i] = ct * axis
    return eff


def _px4_to_mrctrl(eff, omega_max):
    """PX4 effectiveness -> mrctrl E_B: rows reordered to [F; tau], FRD -> FLU, per unit omega^2
    (c = omega / omega_max, so c^2 = omega^2 / omega_max^2)."""
    wrench_frd = np.vstack([eff[3:6], eff[0:3]])
    return np.kron(np.eye(2), FRD) @ wrench_frd / omega_max**2


# ------------------------------------------------------------------------------------- (a) PX4's formula
@pytest.mark.parametrize(("preset", "tilt", "scheme", "configuration"), CASES, ids=CASE_IDS)
def test_px4_effectiveness_of_exported_parameters_is_mrctrl_movement_matrix(preset, tilt, scheme, configuration):
    af = _airframe(preset, tilt, scheme, configuration)
    eff = px4_effectiveness_independent(px4_parameters(af))
    _close(_px4_to_mrctrl(eff, af.omega_max), af.movement_matrix())


def test_default_motor_1_numbers_by_hand():
    """Flat default Hexa X, motor 1 (right arm, CW): PY = +l in FRD, axis up = -Z_FRD, CT = b omega_max^2, KM = -d/b."""
    p = px4_parameters(airframes.default())
    omega_max = 5200 * math.pi / 30
    assert p["CA_AIRFRAME"] == 0 and p["CA_ROTOR_COUNT"] == 6
    assert p["CA_ROTOR0_PX"] == pytest.approx(0.0, abs=1e-15)
    assert p["CA_ROTOR0_PY"] == pytest.approx(0.275, rel=1e-15)
    assert (p["CA_ROTOR0_PZ"], p["CA_ROTOR0_AX"], p["CA_ROTOR0_AY"], p["CA_ROTOR0_AZ"]) == (0.0, 0.0, 0.0, -1.0)
    assert p["CA_ROTOR0_CT"] == pytest.approx(3.13e-5 * omega_max**2, rel=1e-14)
    assert p["CA_ROTOR0_CT"] == pytest.approx(9.2813, rel=1e-4)  # N per rotor at 5200 rpm
    assert p["CA_ROTOR0_KM"] == pytest.approx(-7.5e-7 / 3.13e-5, rel=1e-14)
    assert all(isinstance(p[k], int) for k in ("CA_AIRFRAME", "CA_ROTOR_COUNT"))
    assert len(p) == 2 + 8 * 6


@pytest.mark.parametrize("preset", list(PRESETS))
def test_ccw_rotors_yaw_the_nose_right_in_px4(preset):
    """Physics, not formula: a CCW propeller's reaction turns the body CW seen from above, i.e. +yaw about Z_FRD."""
    af = PRESETS[preset]()
    params = px4_parameters(af)
    yaw = px4_effectiveness_independent(params)[2]
    for i, rotor in enumerate(af.rotors):
        assert np.sign(yaw[i]) == (1 if rotor.spin == CCW else -1)
        assert np.sign(params[rotor_param(i, "KM")]) == (1 if rotor.spin == CCW else -1)


# ------------------------------------------------------------------------------------- (b) round trips
def _assert_same_airframe(back, af, rtol=1e-12):
    _close(back.movement_matrix(), af.movement_matrix(), rtol)
    assert back.layout is None and back.n_rotors == af.n_rotors
    np.testing.assert_allclose(back.positions, af.positions, rtol=0, atol=rtol)
    np.testing.assert_allclose(back.axes, af.axes, rtol=0, atol=rtol)
    np.testing.assert_array_equal(back.spins, af.spins)
    assert back.thrust_coefficient == pytest.approx(af.thrust_coefficient, rel=rtol)
    assert back.drag_coefficient == pytest.approx(af.drag_coefficient, rel=rtol)


@pytest.mark.parametrize(("preset", "tilt", "scheme", "configuration"), CASES, ids=CASE_IDS)
def test_round_trip_through_file_is_exact(tmp_path, preset, tilt, scheme, configuration):
    af = _airframe(preset, tilt, scheme, configuration)
    path = write_px4_params(af, tmp_path / "vehicle.params")
    back = airframe_from_px4(path)
    _assert_same_airframe(back, af)
    # the vehicle parameters PX4 does not hold come back bit for bit from the comment lines
    for field in ("mass", "inertia", "omega_max", "omega_min", "rotor_inertia", "body_drag", "failed_rotors", "name"):
        assert getattr(back, field) == getattr(af, field), field


@pytest.mark.parametrize(("preset", "tilt", "scheme", "configuration"), CASES, ids=CASE_IDS)
def test_round_trip_without_metadata_with_options(tmp_path, preset, tilt, scheme, configuration):
    af = _airframe(preset, tilt, scheme, configuration)
    path = tmp_path / "stripped.params"
    text = px4_params_text(af)
    path.write_text("".join(line for line in text.splitlines(True) if not line.startswith("# mrctrl.")))
    assert not any(k.startswith("mrctrl.") for k in read_px4_params(path))
    back = airframe_from_px4(path, mass=af.mass, inertia=af.inertia, max_rpm=af.max_rpm, min_rpm=0.0,
                             rotor_inertia=af.rotor_inertia, body_drag=af.body_drag, name=af.name)
    _assert_same_airframe(back, af)
    assert (back.mass, back.inertia, back.rotor_inertia, back.body_drag, back.name) == \
        (af.mass, af.inertia, af.rotor_inertia, af.body_drag, af.name)
    assert back.omega_max == pytest.approx(af.omega_max, rel=1e-15)


def test_round_trip_through_the_parameter_dict():
    af = airframes.hexa_x(tilt_deg=20, scheme="tangential")
    back = airframe_from_px4(px4_parameters(af), max_rpm=af.max_rpm)
    _assert_same_airframe(back, af)
    assert back.name == "px4"


def test_without_metadata_or_options_the_default_vehicle_applies(tmp_path):
    af = airframes.quad_x().replace(mass=1.2, omega_max=900.0)
    params = px4_parameters(af)
    back = airframe_from_px4(params)
    assert back.mass == DEFAULT_MASS and back.inertia_matrix.tolist() == np.diag(INERTIA).tolist()
    assert back.omega_max == pytest.approx(float(rpm_to_rad_s(MAX_RPM)), rel=1e-15) and back.omega_min == 0.0
    assert back.rotor_inertia == ROTOR_INERTIA and back.body_drag == BODY_DRAG and back.failed_rotors == ()
    # CT = b omega_max^2 is the invariant: with another omega_max, b scales so that full-command thrust is kept
    assert back.thrust_coefficient * back.omega_max**2 == pytest.approx(af.thrust_coefficient * 900.0**2, rel=1e-14)
    path = tmp_path / "my-quad.params"
    path.write_text("\n".join(f"1\t1\t{k}\t{v!r}\t{6 if isinstance(v, int) else 9}" for k, v in params.items()))
    assert airframe_from_px4(path).name == "my-quad"


def test_options_override_the_metadata(tmp_path):
    af = airframes.hexa_x(tilt_deg=10)
    path = write_px4_params(af, tmp_path / "h.params")
    back = airframe_from_px4(path, mass=3.0, max_rpm=6000, min_rpm=1000, body_drag=(0.1, 0.2, 0.3), name="heavy",
                             inertia=(0.05, 0.05, 0.09), rotor_inertia=1e-4)
    assert (back.mass, back.body_drag, back.name, back.rotor_inertia) == (3.0, (0.1, 0.2, 0.3), "heavy", 1e-4)
    assert np.diag(back.inertia_matrix).tolist() == [0.05, 0.05, 0.09]
    assert back.max_rpm == pytest.approx(6000) and back.omega_min == pytest.approx(1000 * math.pi / 30)
    assert back.thrust_coefficient == pytest.approx(af.thrust_coefficient * (5200 / 6000) ** 2, rel=1e-14)


@pytest.mark.parametrize(("option", "value", "message"), [
    ("max_rpm", -5.0, r"max_rpm \[rpm\] must be > 0 and finite, got -5.0"),
    ("max_rpm", "fast", r"max_rpm \[rpm\] must be a number, got 'fast'"),
    ("min_rpm", float("nan"), r"min_rpm \[rpm\] must be >= 0 and finite, got nan"),
    ("mass", 0.0, r"Airframe.mass \[kg\] must be > 0"),
    ("min_rpm", 9000.0, r"omega_max must exceed omega_min"),
])
def test_bad_options_raise_naming_the_option(option, value, message):
    with pytest.raises(AirframeError, match=message):
        airframe_from_px4(px4_parameters(airframes.default()), **{option: value})


def test_failed_rotors_and_zero_drag_round_trip(tmp_path):
    af = airframes.hexa_x().with_failed_rotors([2]).replace(drag_coefficient=0.0)
    params = px4_parameters(af)
    # KM = -PR d / b is a signed zero: -0.0 for CW, 0.0 for CCW, so the spin survives d = 0
    assert [math.copysign(1, params[rotor_param(i, "KM")]) for i in range(6)] == [-s for s in af.spins]
    back = airframe_from_px4(write_px4_params(af, tmp_path / "f.params"))
    assert back.failed_rotors == (2,) and back.drag_coefficient == 0.0
    np.testing.assert_array_equal(back.spins, af.spins)


def test_values_rounded_to_real32_on_the_vehicle_still_import(tmp_path):
    """A file saved back from the vehicle holds REAL32 values: same geometry to ~1e-7, CT/KM still 'equal'."""
    af = airframes.octo_x(tilt_deg=20, scheme="tangential")
    params = {k: (v if isinstance(v, int) else float(np.float32(v))) for k, v in px4_parameters(af).items()}
    back = airframe_from_px4(params, max_rpm=af.max_rpm)
    _close(back.movement_matrix(), af.movement_matrix(), rtol=1e-6)


def test_full_vehicle_dump_only_the_geometry_is_read(tmp_path):
    af = airframes.hexa_x(tilt_deg=20)
    text = px4_params_text(af)
    extra = ["1\t1\tMC_ROLLRATE_P\t0.15000000596046448\t9", "1\t1\tSYS_AUTOSTART\t6001\t6",
             "1\t100\tCAM_SOMETHING\t3\t6", "1\t1\tCA_ROTOR0_TILT\t0\t6", "1\t1\tCA_R_REV\t0\t6"]
    # PX4 reports all 12 rotor slots; the ones past CA_ROTOR_COUNT are ignored (PX4 ignores them too)
    extra += [f"1\t1\tCA_ROTOR{i}_{f}\t{v}\t9" for i in range(6, PX4_MAX_ROTORS)
              for f, v in zip(("PX", "PY", "PZ", "AX", "AY", "AZ", "CT", "KM"), (0, 0, 0, 0, 0, -1, 6.5, 0.05),
                              strict=True)]
    path = tmp_path / "dump.params"
    path.write_text(text.replace("1\t1\tCA_ROTOR0_PX", "\n".join(extra) + "\n1\t1\tCA_ROTOR0_PX"))
    values = read_px4_params(path)
    assert set(values) == set(px4_parameters(af)) | {f"mrctrl.{k}" for k in (
        "schema", "version", "name", "mass", "inertia", "omega_max", "omega_min", "rotor_inertia", "body_drag",
        "failed_rotors", "motor", "rotor_aerodynamics", "rotor_radius")}
    assert values["mrctrl.version"] == px4_module._mrctrl_version() != ""
    assert values["mrctrl.schema"] == SCHEMA_VERSION
    _assert_same_airframe(airframe_from_px4(path), af)


def test_spaces_and_crlf_are_accepted(tmp_path):
    af = airframes.quad_plus()
    path = tmp_path / "w.params"
    path.write_bytes(px4_params_text(af).replace("\t", "  ").replace("\n", "\r\n").encode())
    _assert_same_airframe(airframe_from_px4(path), af)


# ------------------------------------------------------------------------------------- (c) PX4 numbering
# PX4's own default geometries (PX4/PX4-Autopilot, ROMFS/px4fmu_common/init.d/airframes): (PX, PY, sign of KM)
# per CA_ROTOR index; KM not set there is the module.yaml default +0.05 (CCW).
#   4001_quad_x @ 37091fe9ca9a, 6001_hexa_x @ 517f6f0051fc, 7001_hexa_+ @ b250b6300b64, 8001_octo_x @ 15c4f0887da9
PX4_ROMFS_GEOMETRY = {
    "quad_x": [(0.15, 0.15, 1), (-0.15, -0.15, 1), (0.15, -0.15, -1), (-0.15, 0.15, -1)],
    "hexa_x": [(0.0, 0.5, -1), (0.0, -0.5, 1), (0.43, -0.25, -1), (-0.43, 0.25, 1), (0.43, 0.25, 1),
               (-0.43, -0.25, -1)],
    "hexa_plus": [(0.5, 0.0, -1), (-0.5, 0.0, 1), (-0.25, -0.43, -1), (0.25, 0.43, 1), (0.25, -0.43, 1),
                  (-0.25, 0.43, -1)],
    "octo_x": [(0.46, 0.19, -1), (-0.46, -0.19, -1), (0.19, 0.46, 1), (-0.46, 0.19, 1), (0.46, -0.19, 1),
               (-0.19, -0.46, 1), (0.19, -0.46, -1), (-0.19, 0.46, -1)],
}


@pytest.mark.parametrize("preset", list(PX4_ROMFS_GEOMETRY))
def test_export_matches_px4s_default_airframe_geometry(preset):
    params = px4_parameters(PRESETS[preset]())
    expected = PX4_ROMFS_GEOMETRY[preset]
    assert params["CA_ROTOR_COUNT"] == len(expected)
    for i, (px, py, km_sign) in enumerate(expected):
        ours = math.degrees(math.atan2(params[rotor_param(i, "PY")], params[rotor_param(i, "PX")]))
        theirs = math.degrees(math.atan2(py, px))
        assert abs((ours - theirs + 180) % 360 - 180) < 1.0, f"motor {i + 1}: {ours:.1f} vs PX4 {theirs:.1f} deg"
        assert np.sign(params[rotor_param(i, "KM")]) == km_sign, f"motor {i + 1} spin"


def test_motor_one_of_each_preset():
    hexa = px4_parameters(airframes.hexa_x())
    assert hexa["CA_ROTOR0_PY"] > 0.27 and abs(hexa["CA_ROTOR0_PX"]) < 1e-12 and hexa["CA_ROTOR0_KM"] < 0  # right, CW
    quad = px4_parameters(airframes.quad_x())
    assert quad["CA_ROTOR0_PX"] > 0 and quad["CA_ROTOR0_PY"] > 0 and quad["CA_ROTOR0_KM"] > 0  # front-right, CCW
    plus = px4_parameters(airframes.quad_plus())
    assert plus["CA_ROTOR0_PY"] > 0.27 and plus["CA_ROTOR0_KM"] > 0  # right, CCW (mrctrl's table)


@pytest.mark.parametrize("preset", list(PRESETS))
def test_parameter_index_is_motor_number_minus_one(preset):
    af = PRESETS[preset](tilt_deg=20, scheme="tangential")
    params = px4_parameters(af)
    for i, rotor in enumerate(af.rotors):
        np.testing.assert_allclose([params[rotor_param(i, f)] for f in ("PX", "PY", "PZ")],
                                   FRD @ rotor.position, rtol=0, atol=1e-15)
        np.testing.assert_allclose([params[rotor_param(i, f)] for f in ("AX", "AY", "AZ")],
                                   FRD @ rotor.axis, rtol=0, atol=1e-15)
        assert np.sign(params[rotor_param(i, "KM")]) == -rotor.spin
    assert rotor_param(5, "KM") == "CA_ROTOR5_KM"
    with pytest.raises(AirframeError, match=r"field must be one of .* got 'QQ'"):
        rotor_param(0, "QQ")


def test_more_rotors_than_px4_holds_raise():
    rotors = tuple(Rotor((math.cos(a), math.sin(a), 0.0), (0, 0, 1), CW if k % 2 else CCW)
                   for k, a in enumerate(np.linspace(0, 2 * np.pi, 13, endpoint=False)))
    af = Airframe(mass=2.0, inertia=(0.1, 0.1, 0.2), rotors=rotors, thrust_coefficient=3e-5, drag_coefficient=7e-7)
    with pytest.raises(AirframeError, match=r"PX4 holds at most 12 rotors .* has 13"):
        px4_parameters(af)


# ------------------------------------------------------------------------------------- (d) malformed files
BASE = px4_params_text(airframes.hexa_x(tilt_deg=20))
BASE_LINES = BASE.splitlines()


def _line_of(prefix):
    """1-based line number of the first line starting with ``prefix``."""
    return next(n for n, line in enumerate(BASE_LINES, start=1) if line.startswith(prefix))


def _set(name, value, mav_type=None):
    def edit(lines):
        n = _line_of(f"1\t1\t{name}\t") - 1
        fields = lines[n].split("\t")
        fields[3] = value
        if mav_type is not None:
            fields[4] = mav_type
        lines[n] = "\t".join(fields)
    return edit, _line_of(f"1\t1\t{name}\t")


def _delete(prefix):
    def edit(lines):
        del lines[_line_of(prefix) - 1]
    return edit


def _replace(prefix, new):
    def edit(lines):
        lines[_line_of(prefix) - 1] = new
    return edit, _line_of(prefix)


def _km2_magnitude(lines):
    n = _line_of("1\t1\tCA_ROTOR2_KM\t") - 1
    lines[n] = lines[n].replace("-0.0239", "-0.0300")


def _all_ct_negative(lines):
    for n, line in enumerate(lines):
        if re.match(r"1\t1\tCA_ROTOR\d+_CT\t", line):
            lines[n] = re.sub(r"_CT\t[^\t]+", "_CT\t-1.0", line)


BAD_FILES = [
    (*_set("CA_ROTOR2_CT", "abc"), r"CA_ROTOR2_CT = 'abc' is not a number"),
    (*_set("CA_ROTOR2_CT", "1_0"), r"CA_ROTOR2_CT = '1_0' is not a number"),
    (*_set("CA_ROTOR3_PX", "nan"), r"CA_ROTOR3_PX = 'nan' is not finite"),
    (*_set("CA_ROTOR3_PY", "-inf"), r"CA_ROTOR3_PY = '-inf' is not finite"),
    (*_set("CA_ROTOR3_PZ", "1e999"), r"CA_ROTOR3_PZ = '1e999' is not finite"),
    # issue 24 X1: 1e308 overflowed the axis' norm (axis [0, 0, 0] imported, a file that cannot be loaded)
    (*_set("CA_ROTOR0_AX", "1e308"), r"CA_ROTOR0_AX = '1e308' is beyond PX4's REAL32 range"),
    (*_set("CA_ROTOR2_CT", "-3.5e38"), r"CA_ROTOR2_CT = '-3.5e38' is beyond PX4's REAL32 range"),
    (*_set("CA_ROTOR_COUNT", "7"), r"CA_ROTOR_COUNT = 7 .* but CA_ROTOR6_PX, .*CA_ROTOR6_KM are missing"),
    (*_set("CA_ROTOR_COUNT", "3"), r"CA_ROTOR_COUNT = 3 is out of range; mrctrl needs at least 4"),
    (*_set("CA_ROTOR_COUNT", "13"), r"CA_ROTOR_COUNT = 13 is out of range; .* at most 12"),
    (*_set("CA_ROTOR_COUNT", "6.5"), r"CA_ROTOR_COUNT = '6.5' must be an integer"),
    (*_set("CA_ROTOR0_PX", "0.0", "6"), r"CA_ROTOR0_PX must have MAV_PARAM_TYPE 9 \(REAL32\), got 6"),
    (*_set("CA_ROTOR_COUNT", "6", "9"), r"CA_ROTOR_COUNT must have an integer MAV_PARAM_TYPE"),
    (*_set("CA_ROTOR0_PX", "0.0", "x"), r"the MAV_PARAM_TYPE must be an integer, got 'x'"),
    (*_set("CA_ROTOR0_PX", "0.0", "42"), r"MAV_PARAM_TYPE must be 1..10 .* got 42"),
    (*_set("CA_AIRFRAME", "1"), r"CA_AIRFRAME = 1 is not a multirotor"),
    (*_set("CA_ROTOR4_CT", "9.0"), r"CA_ROTOR4_CT = 9.0 differs from CA_ROTOR0_CT = 9.28.*one CT for all rotors"),
    (_km2_magnitude, _line_of("1\t1\tCA_ROTOR2_KM\t"), r"CA_ROTOR2_KM = -0.03.* differs .*one \|KM\|"),
    (_all_ct_negative, _line_of("1\t1\tCA_ROTOR0_CT\t"), r"CA_ROTOR0_CT = -1.0 must be > 0"),
    (*_replace("1\t1\tCA_ROTOR1_PY\t", "1\t1\tCA_ROTOR1_PY\t0.5"), r"expected 5 tab-separated fields .* got 4"),
    (*_replace("1\t1\tCA_ROTOR1_PY\t", "one\t1\tCA_ROTOR1_PY\t0.5\t9"), r"the vehicle id must be an integer"),
    (*_replace("1\t1\tCA_ROTOR1_PY\t", "1\t1\tCA ROTOR\t0.5\t9"), r"expected 5 .* got 6"),
    (*_replace("1\t1\tCA_ROTOR1_PY\t", "1\t1\tCA_ROTOR1_PY!\t0.5\t9"), r"'CA_ROTOR1_PY!' is not a parameter name"),
    (*_replace("1\t1\tCA_ROTOR1_PY\t", "1\t1\tCA_ROTOR1_PX\t0.5\t9"), r"CA_ROTOR1_PX given twice \(first on line"),
    (*_replace("# mrctrl.mass", "# mrctrl.mass = heavy"), r"mrctrl.mass = 'heavy' is not valid JSON"),
    (*_replace("# mrctrl.mass", '# mrctrl.mass = "heavy"'), r"mrctrl.mass must be a number, got 'heavy'"),
    (*_replace("# mrctrl.mass", "# mrctrl.mass = -1"), r"Airframe.mass \[kg\] must be > 0 and finite, got -1"),
    (*_replace("# mrctrl.mass", "# mrctrl.mass = 1e308"), r"Airframe.mass \[kg\] = 1e\+308 is too large"),
    (*_replace("# mrctrl.mass", "# mrctrl.masss = 1"), r"unknown key mrctrl.masss"),
    (*_replace("# mrctrl.mass", "# mrctrl.mass 2.5"), r"malformed mrctrl comment"),
    (*_replace("# mrctrl.mass", "# mrctrl.schema = 1"), r"mrctrl.schema given twice"),
    (*_replace("# mrctrl.schema", "# mrctrl.schema = 2"), r"mrctrl.schema = 2 was written by a newer mrctrl"),
    (*_replace("# mrctrl.schema", "# mrctrl.schema = 0"), r"mrctrl.schema must be an integer >= 1, got 0"),
    (*_replace("# mrctrl.omega_max", "# mrctrl.omega_max = 1e-200"), r"omega_max = 1e-200 rad/s is out of range"),
    (*_replace("# mrctrl.inertia", "# mrctrl.inertia = [1, 2]"), r"mrctrl.inertia must be 3 numbers or a 3x3"),
    (*_replace("# mrctrl.failed_rotors", '# mrctrl.failed_rotors = ["a"]'), r"mrctrl.failed_rotors must be a list"),
    (*_replace("# mrctrl.failed_rotors", "# mrctrl.failed_rotors = [9]"), r"Airframe.failed_rotors must be 0-based"),
    (*_replace("# mrctrl.mass", "# mrctrl.mass = 1" + "0" * 400), r"mrctrl.mass must be a number, got 10{400}"),
    (*_replace("# mrctrl.omega_max", "# mrctrl.omega_max = -3"), r"mrctrl.omega_max must be > 0 rad/s, got -3"),
]


@pytest.mark.parametrize(("edit", "line", "message"), BAD_FILES, ids=[m[:40] for _, _, m in BAD_FILES])
def test_malformed_file_names_file_line_and_value(tmp_path, edit, line, message):
    lines = list(BASE_LINES)
    edit(lines)
    path = tmp_path / "bad.params"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(AirframeError, match=message) as info:
        airframe_from_px4(path)
    assert str(path) in str(info.value)
    where = re.search(re.escape(str(path)) + r":(\d+)", str(info.value))
    if "Airframe." not in message:  # those come from the Airframe constructor, which has no line to name
        assert where is not None and int(where.group(1)) == line, str(info.value)


@pytest.mark.parametrize(("prefix", "message"), [
    ("1\t1\tCA_ROTOR3_KM\t", r"CA_ROTOR_COUNT = 6 \(at .*:\d+\) but CA_ROTOR3_KM is missing"),
    ("1\t1\tCA_ROTOR_COUNT\t", r"CA_ROTOR_COUNT is missing"),
])
def test_missing_entries(tmp_path, prefix, message):
    lines = list(BASE_LINES)
    _delete(prefix)(lines)
    path = tmp_path / "missing.params"
    path.write_text("\n".join(lines))
    with pytest.raises(AirframeError, match=message):
        read_px4_params(path)


def test_zero_axis_names_the_motor(tmp_path):
    text = BASE
    for f in ("AX", "AY", "AZ"):
        text = re.sub(rf"(1\t1\tCA_ROTOR1_{f}\t)[^\t]+", r"\g<1>0.0", text)
    path = tmp_path / "axis.params"
    path.write_text(text)
    with pytest.raises(AirframeError, match=r"axis.params:\d+: rotor CA_ROTOR1 \(motor 2\): Rotor.axis must be a "
                                            r"nonzero vector"):
        airframe_from_px4(path)


def test_non_utf8_bytes_name_the_line(tmp_path):
    raw = BASE.encode().split(b"\n")
    raw[4] = raw[4] + b" \xff\xfe"
    path = tmp_path / "latin.params"
    path.write_bytes(b"\n".join(raw))
    with pytest.raises(AirframeError, match=r"latin.params:5: not UTF-8 text \(byte\(s\) b'\\xff'"):
        read_px4_params(path)


def test_unreadable_and_empty_files(tmp_path):
    with pytest.raises(AirframeError, match=r"cannot read PX4 parameter file .*nope.params"):
        airframe_from_px4(tmp_path / "nope.params")
    (tmp_path / "empty.params").write_text("")
    with pytest.raises(AirframeError, match=r"empty.params: CA_ROTOR_COUNT is missing"):
        airframe_from_px4(tmp_path / "empty.params")
    with pytest.raises(AirframeError, match=r"needs a .params path or a dict"):
        airframe_from_px4(42)


def test_bad_dict_values():
    params = px4_parameters(airframes.default())
    with pytest.raises(AirframeError, match=r"CA_ROTOR2_CT must be a number, got '9'"):
        airframe_from_px4({**params, "CA_ROTOR2_CT": "9"})
    with pytest.raises(AirframeError, match=r"CA_ROTOR2_KM = nan is not finite"):
        airframe_from_px4({**params, "CA_ROTOR2_KM": float("nan")})
    with pytest.raises(AirframeError, match=r"unknown key mrctrl.weight"):
        airframe_from_px4({**params, "mrctrl.weight": 2})


_GEOMETRY_NAMES = ["CA_AIRFRAME", "CA_ROTOR_COUNT", "CA_ROTOR0_PX", "CA_ROTOR1_KM", "CA_ROTOR5_CT", "CA_ROTOR7_AZ",
                   "MC_ROLL_P", "CA_ROTOR2_TILT"]
_VALUES = ["0", "6", "7", "-0.0", "1e999", "nan", "abc", "", "0.5", "1_0", "-1", "4", "12", "\u00e9"]
_structured = st.builds(lambda *f: "\t".join(f), st.sampled_from(["1", "x", ""]), st.sampled_from(["1", "2"]),
                        st.sampled_from(_GEOMETRY_NAMES), st.sampled_from(_VALUES),
                        st.sampled_from(["6", "9", "0", "x"]))
_metadata = st.builds(lambda k, v: f"# mrctrl.{k} = {v}",
                      st.sampled_from(["mass", "inertia", "omega_max", "name", "schema", "failed_rotors", "bogus"]),
                      st.sampled_from(["1", "-1", "[1, 2, 3]", "[[1,0,0],[0,1,0],[0,0,1]]", '"x"', "NaN", "[",
                                       "1e400", "[7]", "true", "null", "{}", "[[[[[[[[1]]]]]]]]"]))
JUNK_LINES = st.one_of(st.text(max_size=40), _structured, _metadata)


@given(st.lists(st.tuples(st.integers(0, len(BASE_LINES)), JUNK_LINES, st.booleans()), min_size=1, max_size=4))
def test_junk_lines_give_airframe_error_or_a_valid_airframe(tmp_path_factory, edits):
    lines = list(BASE_LINES)
    for position, junk, replace in edits:
        if replace and position < len(lines):
            lines[position] = junk
        else:
            lines.insert(position, junk)
    path = tmp_path_factory.mktemp("junk") / "junk.params"
    path.write_bytes("\n".join(lines).encode("utf-8", "surrogatepass"))
    try:
        af = airframe_from_px4(path)
    except AirframeError as exc:
        assert str(path) in str(exc)
    else:
        assert isinstance(af, Airframe) and np.all(np.isfinite(af.movement_matrix()))


@given(st.binary(max_size=200), st.integers(0, len(BASE)))
def test_random_bytes_give_airframe_error_or_a_valid_airframe(tmp_path_factory, junk, at):
    path = tmp_path_factory.mktemp("bytes") / "bytes.params"
    raw = BASE.encode()
    path.write_bytes(raw[:at] + junk + raw[at:])
    try:
        airframe_from_px4(path)
    except AirframeError:
        pass


# ------------------------------------------------------------------------------------- (e) atomic writes
def test_write_leaves_exactly_the_target_and_replaces_it(tmp_path):
    target = tmp_path / "sub" / "v.params"
    write_px4_params(airframes.default(), target)
    assert os.listdir(target.parent) == ["v.params"]
    assert stat.S_IMODE(target.stat().st_mode) == 0o644
    target.chmod(0o600)
    write_px4_params(airframes.quad_x(), target, vehicle_id=3)
    assert os.listdir(target.parent) == ["v.params"] and stat.S_IMODE(target.stat().st_mode) == 0o600
    assert read_px4_params(target)["CA_ROTOR_COUNT"] == 4
    assert target.read_text().startswith("# Onboard parameters for Vehicle 3\n")
    assert all(line.startswith("3\t1\t") for line in target.read_text().splitlines() if not line.startswith("#"))


@pytest.mark.parametrize("fail_in", ["fsync", "replace"])
def test_failed_write_keeps_the_old_file_and_removes_the_temporary(tmp_path, monkeypatch, fail_in):
    target = tmp_path / "v.params"
    target.write_text("old content\n")

    def boom(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(px4_module.os, fail_in, boom)
    with pytest.raises(OSError, match="No space left"):
        write_px4_params(airframes.default(), target)
    assert target.read_text() == "old content\n"
    assert os.listdir(tmp_path) == ["v.params"]


def test_invalid_arguments_write_nothing(tmp_path):
    with pytest.raises(AirframeError, match=r"vehicle_id must be a MAVLink id, an integer in 1..255, got 0"):
        write_px4_params(airframes.default(), tmp_path / "v.params", vehicle_id=0)
    with pytest.raises(AirframeError, match=r"px4_parameters needs an Airframe, got str"):
        write_px4_params("default", tmp_path / "v.params")
    assert os.listdir(tmp_path) == []


def test_file_format_is_qgroundcontrols():
    """Five tab-separated fields, INT32 (6) for the integers, REAL32 (9) with an exact decimal for the rest."""
    af = airframes.default(tilt_deg=20)
    params = px4_parameters(af)
    rows = [line.split("\t") for line in px4_params_text(af).splitlines() if not line.startswith("#")]
    assert [r[2] for r in rows] == list(params)
    for vehicle, component, name, value, mav_type in rows:
        assert (vehicle, component) == ("1", "1")
        assert mav_type == ("6" if name in ("CA_AIRFRAME", "CA_ROTOR_COUNT") else "9")
        assert float(value) == params[name]


# ------------------------------------------------------------------------------------- README example
README_EXAMPLE = '''\
from mrctrl import airframes
from mrctrl.px4 import airframe_from_px4, write_px4_params

af = airframes.hexa_x(tilt_deg=20, scheme="tangential")
write_px4_params(af, "hexa_x_tilted.params")      # QGroundControl: Parameters > Tools > Load from file
back = airframe_from_px4("hexa_x_tilted.params")  # mass, inertia, rpm limits... come back from the '#' lines
E, E_back = af.movement_matrix(), back.movement_matrix()
assert abs(E_back - E).max() <= 1e-12 * abs(E).max()
'''


def _readme_px4_examples():
    """The python blocks of README.md and of the docs' Markdown pages that write a PX4 file named as above."""
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*/*.md")), *sorted((ROOT / "docs").glob("*.md"))]
    return [b for page in pages for b in re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S)
            if "write_px4_params" in b and "hexa_x_tilted.params" in b]


@pytest.mark.parametrize("block", [README_EXAMPLE, *_readme_px4_examples()])
def test_readme_example_runs(tmp_path, monkeypatch, block):
    """The example of the PX4 page (docs/guide/px4.md, the README's PX4 section before the docs site) and any
    README or docs block writing hexa_x_tilted.params runs."""
    monkeypatch.chdir(tmp_path)
    exec(compile(block, "<README PX4 example>", "exec"), {})
    assert (tmp_path / "hexa_x_tilted.params").is_file()


def test_library_effectiveness_matches_the_independent_formula():
    """mrctrl.px4.px4_effectiveness / movement_matrix_from_px4 (used by the paper) against this file's own."""
    from mrctrl.px4 import movement_matrix_from_px4, px4_effectiveness

    for af in (airframes.default(), airframes.hexa_x(20, "tangential"), airframes.octo_x(10, "radial")):
        params = px4_parameters(af)
        np.testing.assert_array_equal(px4_effectiveness(params), px4_effectiveness_independent(params))
        E = af.movement_matrix()
        assert np.max(np.abs(movement_matrix_from_px4(params, af.omega_max) - E)) <= 1e-12 * np.max(np.abs(E))
