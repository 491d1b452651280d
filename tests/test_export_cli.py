"""``mrctrl export px4``, ``mrctrl import px4`` and ``mrctrl export c --allocator`` from the command line."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.allocation import QPAllocator
from controllers.export_c import ExportError, find_daqp_source, missing_build_tools
from mrctrl import airframes
from mrctrl.airframe_io import load_airframe
from mrctrl.cli import main
from mrctrl.px4 import read_px4_params


@pytest.mark.parametrize("args", [[], ["--tilt", "20", "--scheme", "tangential"], ["--tilt", "20"],
                                  ["--airframe", "octo_x", "--tilt", "10", "--scheme", "tangential"]])
def test_export_then_import_is_exact(tmp_path, capsys, args):
    params, toml = tmp_path / "a.params", tmp_path / "a.toml"
    assert main(["export", "px4", *args, "--out", str(params)]) == 0
    assert "set THR_MDL_FAC = 1" in capsys.readouterr().out
    assert main(["import", "px4", str(params), "--out", str(toml)]) == 0
    out = capsys.readouterr().out
    af = load_airframe(toml)
    ref = airframes.default() if not args else None
    if args:
        from mrctrl.cli import build_parser
        from mrctrl.cli.common import airframe_from_args

        ref = airframe_from_args(build_parser().parse_args(["export", "px4", *args, "--out", "x"]))
    E, E_back = ref.movement_matrix(), af.movement_matrix()
    assert np.max(np.abs(E_back - E)) <= 1e-12 * np.max(np.abs(E))
    assert af.mass == ref.mass and af.omega_max == pytest.approx(ref.omega_max, rel=1e-15)
    assert f"{ref.n_rotors} rotors" in out and ("actuated" in out)


def test_import_options_override_and_files_are_not_clobbered(tmp_path, capsys):
    params, toml = tmp_path / "a.params", tmp_path / "a.toml"
    assert main(["export", "px4", "--out", str(params)]) == 0
    assert main(["export", "px4", "--out", str(params)]) == 2
    assert "exists; pass --overwrite" in capsys.readouterr().err
    assert main(["export", "px4", "--tilt", "10", "--scheme", "tangential", "--overwrite", "--out", str(params)]) == 0
    assert read_px4_params(params)["CA_ROTOR_COUNT"] == 6
    assert main(["import", "px4", str(params), "--mass", "3.0", "--max-rpm", "6000", "--inertia", "0.04,0.04,0.08",
                 "--body-drag", "0.3,0.3,0.4", "--name", "mine", "--out", str(toml)]) == 0
    af = load_airframe(toml)
    ct = read_px4_params(params)["CA_ROTOR0_CT"]
    assert af.name == "mine" and af.mass == 3.0 and af.max_rpm == pytest.approx(6000)
    assert af.thrust_coefficient == pytest.approx(ct / af.omega_max ** 2, rel=1e-12)
    assert af.inertia[2][2] == 0.08 and tuple(af.body_drag) == (0.3, 0.3, 0.4)
    assert main(["import", "px4", str(params), "--out", str(toml)]) == 2
    assert "exists; pass --overwrite" in capsys.readouterr().err
    # issue 21, item 7: the options that change the vehicle say what they changed, and name it after its file
    renamed = tmp_path / "heavier.toml"
    assert main(["import", "px4", str(params), "--mass", "3.0", "--max-rpm", "6000", "--out", str(renamed)]) == 0
    line = capsys.readouterr().out
    assert "--max-rpm 6000 sets b = CT / omega_max^2 = " in line and "thrust-to-weight" in line
    assert load_airframe(renamed).name == "heavier"
    assert main(["import", "px4", str(params), "--overwrite", "--out", str(renamed)]) == 0
    assert "sets b" not in capsys.readouterr().out and load_airframe(renamed).name != "heavier"


@pytest.mark.parametrize(("args", "message"), [
    (["import", "px4", "{missing}", "--out", "{out}"], "cannot read"),
    (["import", "px4", "{bad}", "--out", "{out}"], "bad.params:1: CA_ROTOR_COUNT"),
    (["import", "px4", "{good}", "--inertia", "1,2", "--out", "{out}"], "--inertia takes 3 or 9 numbers"),
    (["import", "px4", "{good}", "--body-drag", "a,b,c", "--out", "{out}"], "--body-drag must be"),
    (["import", "px4", "{good}", "--mass", "-1", "--out", "{out}"], "mass"),
    (["export", "px4", "--out", "{folder}"], "is a folder"),
    (["export", "px4", "--airframe", "hexa_y", "--out", "{out}"], "unknown airframe preset"),
])
def test_bad_input_exits_2_naming_it(tmp_path, capsys, args, message):
    good = tmp_path / "good.params"
    assert main(["export", "px4", "--out", str(good)]) == 0
    bad = tmp_path / "bad.params"
    bad.write_text("1\t1\tCA_ROTOR_COUNT\tsix\t6\n")
    (tmp_path / "folder").mkdir()
    fill = {"missing": tmp_path / "nope.params", "bad": bad, "good": good, "out": tmp_path / "o.toml",
            "folder": tmp_path / "folder"}
    capsys.readouterr()
    assert main([a.format(**{k: str(v) for k, v in fill.items()}) for a in args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mrctrl: error:") and message in err, err
    assert "Traceback" not in err


@pytest.fixture(scope="module")
def daqp_source():
    try:
        return find_daqp_source()
    except ExportError as exc:
        pytest.skip(f"DAQP sources unavailable (not cached, download failed): {exc}")


def test_export_c_allocator_builds_checks_and_matches_python(tmp_path, capsys, daqp_source):
    missing = missing_build_tools()
    if missing:
        pytest.skip(f"cannot build the C export: {missing}")
    out = tmp_path / "c"
    assert main(["export", "c", "--allocator", "--tilt", "20", "--scheme", "tangential", "--failed", "3",
                 "--daqp-source", str(daqp_source), "--build", "--out", str(out)]) == 0
    assert "make check passed" in capsys.readouterr().out
    import subprocess

    af = airframes.default(tilt_deg=20, scheme="tangential").with_failed_rotors([2])
    alloc = QPAllocator(af)
    rng = np.random.default_rng(3)
    W = np.array([0, 0, af.weight, 0, 0, 0]) + rng.normal(scale=[2, 2, 5, 0.3, 0.3, 0.1], size=(50, 6))
    proc = subprocess.run([str(out / "allocate_cli")], input="\n".join(" ".join(repr(float(v)) for v in w) for w in W),
                          capture_output=True, text=True, check=True)
    rows = [line.split() for line in proc.stdout.strip().splitlines()]
    U = np.array([[float(v) for v in r[:6]] for r in rows])
    ref = np.array([alloc.allocate(w).omega_squared for w in W])
    assert np.max(np.abs(U - ref)) <= 1e-9 * np.max(ref)
    assert np.all(U[:, 2] == 0.0)  # motor 3 failed


def test_export_c_refuses_a_folder_of_other_files(tmp_path, capsys, daqp_source):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    assert main(["export", "c", "--allocator", "--daqp-source", str(daqp_source), "--out", str(out)]) == 2
    assert (out / "notes.txt").read_text() == "keep me"
    assert "mrctrl: error:" in capsys.readouterr().err
