"""The core commands: mrctrl info, mrctrl simulate (and the paper job in tests/test_paper.py)."""

import csv
import json

import numpy as np
import pytest

from mrctrl import airframes
from mrctrl.airframe_io import save_airframe
from mrctrl.cli import main


def test_info_json(capsys):
    assert main(["info", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("movement_matrix", "rank", "singular_values", "hover_rpm", "mass"):
        assert key in d
    np.testing.assert_allclose(d["movement_matrix"], airframes.default().movement_matrix())
    assert d["rank"] == 4
    np.testing.assert_allclose(d["hover_rpm"], 3480.0)


def test_info_tilted_and_from_file(capsys, tmp_path):
    assert main(["info", "--tilt", "20", "--scheme", "tangential", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["rank"] == 6 and d["scheme"] == "tangential" and d["tilt_deg"] == 20
    path = save_airframe(airframes.octo_x(10), tmp_path / "octo.toml")
    assert main(["info", "--airframe", str(path), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["n_rotors"] == 8
    assert main(["info"]) == 0
    assert "rank 4" in capsys.readouterr().out


def test_info_gives_thrust_to_weight_and_loss_tolerance_and_warns_on_wrong_units(capsys, tmp_path):
    """Issue 21, item 6: a vehicle given in grams (or max_rpm in rad/s) used to print only a verdict, exit 0."""
    assert main(["info"]) == 0
    out = capsys.readouterr()
    assert "thrust-to-weight: 2.23" in out.out and "survived (a static hover strictly inside the limits remains): 0/6" \
        in out.out and out.err == ""
    assert main(["info", "--tilt", "20", "--scheme", "radial", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["single_losses_survived"] == [1, 2, 3, 4, 5, 6] and d["warnings"] == []
    grams = save_airframe(airframes.default().replace(mass=2543.0, name="grams"), tmp_path / "grams.toml")
    assert main(["info", "--airframe", str(grams)]) == 0
    err = capsys.readouterr().err
    assert "mrctrl: warning: the rotors lift only 0.00223 x the weight" in err and "grams" in err
    assert main(["info", "--tilt", "0.35", "--scheme", "radial"]) == 0
    assert "the tilt is 0.35 deg: tilts are in degrees" in capsys.readouterr().err


def test_info_bad_preset_is_a_clear_error(capsys):
    assert main(["info", "--airframe", "hexa_y"]) == 2
    assert "unknown airframe preset 'hexa_y'" in capsys.readouterr().err


def test_simulate_paper_table2(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--scenario", "paper-table2", "--out", str(out)]) == 0
    with open(out / "trajectory.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {"t_s", "x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad"} <= set(rows[0])  # units in the names
    assert float(rows[-1]["t_s"]) == pytest.approx(10.0)
    assert float(rows[-1]["x_m"]) > 2.0 and float(rows[-1]["z_m"]) < -0.3
    assert (out / "position.png").exists()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["outcome"] == "completed"
    assert summary["schema"] == 1 and summary["kind"] == "mrctrl-simulation-summary" and summary["mrctrl_version"]
    assert (out / "manifest.json").exists()


def test_python_dash_m_runs_the_command_line():
    import subprocess
    import sys

    for module in ("mrctrl", "mrctrl.cli"):
        proc = subprocess.run([sys.executable, "-m", module, "--version"], capture_output=True, text=True)
        assert proc.returncode == 0 and proc.stdout.startswith("mrctrl "), proc.stderr


def test_cli_choices_mirror_the_library():
    """The parser's literal choices (mrctrl/cli/choices.py) are the library's constants."""
    from controllers.mpc.config import SOLVER_NAMES
    from controllers.tracking import CONTROLLERS, TRAJECTORIES
    from mrctrl import airframes
    from mrctrl.cli import choices
    from mrctrl.wind import SPEC_FORMS

    assert choices.PRESETS == tuple(airframes.PRESETS)
    assert choices.TRAJECTORIES == TRAJECTORIES
    assert choices.CONTROLLERS == CONTROLLERS
    assert choices.SOLVER_NAMES == SOLVER_NAMES
    assert choices.WIND_SPEC_FORMS == SPEC_FORMS


def test_help_imports_no_numerical_library():
    """``mrctrl --help`` and building every sub-parser stay light (issue 12: the CLI starts at once)."""
    import subprocess
    import sys

    code = ("import sys; from mrctrl.cli import build_parser; build_parser(); "
            "heavy = sorted(m for m in ('numpy', 'casadi', 'scipy', 'matplotlib', 'control', 'qpsolvers', "
            "'controllers', 'analysis') if m in sys.modules); print(','.join(heavy))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "", f"building the parser imported {proc.stdout.strip()}"


@pytest.mark.parametrize("argv", [
    ["track", "--trajectory", "hover", "--duration", "0.5", "--controller", "lqr"],
    ["report", "controllability"], ["simulate", "--scenario", "paper-table2"], ["export", "px4"],
    ["export", "c", "--allocator"], ["export", "c", "--mpc"], ["paper", "--only", "model"]],
    ids=lambda a: " ".join(a[:3]))
def test_an_out_folder_that_cannot_be_written_is_refused_before_any_work(argv, tmp_path, capsys):
    """Issue 21 item 3: --out under a regular file is one line naming it, exit 2, for every command that
    writes (export c gave a NotADirectoryError traceback after generating the code)."""
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    assert main([*argv, "--out", str(blocker / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "which is a file" in err[0] and str(blocker) in err[0]


@pytest.mark.parametrize(("argv", "hint"), [
    (["trak"], "(did you mean 'track'?)"),
    (["track", "--trajectory", "hover", "--controller", "mcp", "--out", "x"], "(did you mean 'mpc'?)"),
    (["track", "--trajectory", "hover", "--detction-delay", "1", "--out", "x"], "(did you mean '--detection-delay'?)"),
])
def test_a_mistyped_choice_or_option_gets_a_did_you_mean(argv, hint, capsys):
    """Issue 21, item 8: the one-line usage errors name the closest choice (difflib)."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2 and hint in capsys.readouterr().err


def test_mistyped_presets_keys_and_plants_get_a_did_you_mean(capsys, tmp_path):
    from controllers.campaign import load_spec
    from mrctrl.errors import InputError, did_you_mean
    from mrctrl.plant import get_plant, parse_fail_rotor

    assert main(["info", "--airframe", "hexa_xx"]) == 2
    assert "unknown airframe preset 'hexa_xx' (did you mean 'hexa_x'?)" in capsys.readouterr().err
    with pytest.raises(InputError, match=r"unknown plant 'realstic' \(did you mean 'realistic'\?\)"):
        get_plant("realstic")
    with pytest.raises(InputError, match=r"\(did you mean 'coast'\?\)"):
        parse_fail_rotor("1@2:cost")
    (tmp_path / "s.toml").write_text('seeds = 1\ncontrolers = ["lqr"]\n')
    with pytest.raises(InputError, match=r"unknown key\(s\) \['controlers'\] \(did you mean 'controllers'\?\)"):
        load_spec(tmp_path / "s.toml")
    assert did_you_mean("zzz", ["mpc", "lqr"]) == ""  # nothing close: no hint


def test_a_refused_file_operation_is_one_line_and_exit_5(tmp_path, capsys, monkeypatch):
    """Issue 24 X2 and C6: an --out the system cannot create (under /proc) and a full disk gave tracebacks (exit
    1). Now one line naming the file and the reason, exit 5 (README's exit codes)."""
    params = tmp_path / "hexa.params"
    assert main(["export", "px4", "--out", str(params), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["import", "px4", str(params), "--out", "/proc/mrctrl-nope/x.toml", "--quiet"]) == 5
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "refused a file operation" in err[0] and "/proc/mrctrl-nope" in err[0]
    import errno
    import os

    import mrctrl.output as output

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(tmp_path / "sim" / "trajectory.csv"))

    monkeypatch.setattr(output.os, "replace", full)
    assert main(["simulate", "--scenario", "paper-table2", "--quiet", "--out", str(tmp_path / "sim")]) == 5
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and os.strerror(errno.ENOSPC) in err[0] and "Traceback" not in err[0]


def test_design_checks_its_options_before_creating_out(tmp_path, capsys):
    """Issue 24 X3: every rejected `mrctrl design` call left an empty --out folder."""
    for bad in (["--max-tilt", "-5"], ["--workers", "-1"], ["--fly-seeds", "0"]):
        out = tmp_path / f"design{bad[0]}"
        assert main(["design", "--rotors", "6", *bad, "--quiet", "--out", str(out)]) == 2
        assert not out.exists()
        capsys.readouterr()
