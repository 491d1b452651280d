"""Campaign specs: the product of the axes, run keys, the reproducing command, and errors that name the entry.
No cluster here (the runs are in tests/test_campaign.py)."""

from __future__ import annotations

import shlex
import textwrap

import pytest

from controllers.campaign import CampaignSpec, load_spec, run_campaign, spec_differences
from controllers.campaign.spec import sha256
from mrctrl import airframes
from mrctrl.airframe_io import save_airframe
from mrctrl.cli import build_parser, main
from mrctrl.cli.track import scenario_from_args
from mrctrl.errors import InputError
from mrctrl.plant import REALISTIC, save_plant

SPEC = """\
name = "spec-test"
duration = 2.0
seeds = [1, 5]
trajectories = ["figure-eight"]
gusts = ["dryden:moderate", "1cos:3,1,0.5"]
controllers = ["mpc", "mpc:ipopt", "se3"]
plants = ["ideal", "lag.toml"]
delays = ["none", "measured"]

[[airframes]]
preset = "default"
tilt = 20
scheme = "tangential"

[[airframes]]
file = "my_hexa.toml"
label = "mine"

[[exclude]]
plant = "ideal"
delay = "measured"

[[exclude]]
controller = "mpc:ipopt"
gust = "1cos:3,1,0.5"
"""


@pytest.fixture
def spec_dir(tmp_path):
    save_airframe(airframes.default(tilt_deg=20), tmp_path / "my_hexa.toml")
    save_plant(REALISTIC.replace(name="lag"), tmp_path / "lag.toml")
    (tmp_path / "spec.toml").write_text(SPEC)
    return tmp_path


def test_the_spec_expands_to_the_product_minus_the_excluded_runs(spec_dir):
    spec = load_spec(spec_dir / "spec.toml")
    runs = spec.runs()
    # 2 airframes x (ideal x none + lag x {none, measured}) x 3 controllers x 2 gusts x 2 seeds, minus ipopt x 1cos
    assert len(runs) == 2 * 3 * (3 * 2 - 1) * 2
    assert not any(r.axes["plant"] == "ideal" and r.axes["delay"] == "measured" for r in runs)
    assert not any(r.axes["controller"] == "mpc:ipopt" and r.axes["gust"].startswith("1cos") for r in runs)
    assert {r.axes["controller"] for r in runs} == {"mpc:fast", "mpc:ipopt", "se3"}
    assert {r.axes["airframe"] for r in runs} == {"default-tangential-20deg", "mine"}
    assert {r.axes["trajectory"] for r in runs} == {"figure8"}
    keys = [r.key for r in runs]
    assert len(set(keys)) == len(keys) and all(k.startswith("run-") and len(k) == 20 for k in keys)
    assert [r.index for r in runs] == list(range(len(runs)))
    again = load_spec(spec_dir / "spec.toml").runs()
    assert [r.key for r in again] == keys and [r.params_sha256 for r in again] == [r.params_sha256 for r in runs]
    run = next(r for r in runs if r.axes["controller"] == "mpc:ipopt")
    assert run.scenario.solver == "ipopt" and run.scenario.controller == "mpc" and run.scenario.seed in (1, 5)
    assert run.scenario.duration == 2.0 and run.scenario.plant.name in ("ideal", "lag")


def test_every_command_rebuilds_exactly_the_runs_scenario(spec_dir, monkeypatch):
    monkeypatch.chdir(spec_dir)  # commands name files relative to the spec's folder
    parser = build_parser()
    runs = load_spec(spec_dir / "spec.toml").runs()
    for run in runs[::7]:
        argv = shlex.split(run.command)
        assert argv[:2] == ["mrctrl", "track"]
        assert scenario_from_args(parser.parse_args(argv[1:])) == run.scenario, run.command


def test_an_edited_airframe_file_keeps_the_key_and_changes_the_params_hash(spec_dir):
    before = {r.key: r.params_sha256 for r in load_spec(spec_dir / "spec.toml").runs()}
    old = load_spec(spec_dir / "spec.toml").to_dict()
    save_airframe(airframes.default(tilt_deg=25), spec_dir / "my_hexa.toml")
    spec = load_spec(spec_dir / "spec.toml")
    after = {r.key: r.params_sha256 for r in spec.runs()}
    assert before.keys() == after.keys()
    changed = {k for k in before if before[k] != after[k]}
    assert changed == {r.key for r in spec.runs() if r.axes["airframe"] == "mine"}
    assert any("airframes[1] (mine)" in d and "content changed" in d for d in spec_differences(old, spec.to_dict()))


def _write(tmp_path, text):
    (tmp_path / "s.toml").write_text(textwrap.dedent(text))
    return tmp_path / "s.toml"


@pytest.mark.parametrize(("text", "match"), [
    ("seeds = 2\ncolour = 1\n", r"unknown key\(s\) \['colour'\]"),
    ("duration = 1\n", r"seeds: missing"),
    ("seeds = 0\n", r"seeds: a count must be >= 1"),
    ("seeds = [1, -2]\n", r"seeds\[1\]: must be an integer >= 0"),
    ("seeds = [3, 3]\n", r"seeds\[1\]: 3 is listed twice"),
    ("seeds = 1\ngusts = [\"none\", \"1cos:5,2\"]\n", r"gusts\[1\]: '1cos:5,2': bad wind spec token"),
    ("seeds = 1\ngusts = \"none\"\n", r"gusts: must be a non-empty list"),
    ("seeds = 1\ncontrollers = [\"lqr\", \"pid\"]\n", r"controllers\[1\]: unknown controller 'pid'"),
    ("seeds = 1\ncontrollers = [\"mpc:acados\"]\n", r"controllers\[0\]: unknown controller 'mpc:acados'"),
    ("seeds = 1\ntrajectories = [\"spiral\"]\n", r"trajectories\[0\]: unknown trajectory 'spiral'"),
    ("seeds = 1\nplants = [\"ideal\", \"nope.toml\"]\n", r"plants\[1\]: 'nope.toml' is neither a built-in plant"),
    ("seeds = 1\ndelays = [\"sometimes\"]\n", r"delays\[0\]: --delay must be"),
    ("seeds = 1\nduration = -1\n", r"duration: must be a number of seconds > 0"),
    ("seeds = 1\n[[airframes]]\nfile = \"missing_hexa.toml\"\n",
     r"airframes\[0\]\.file: 'missing_hexa.toml': no such file"),
    ("seeds = 1\n[[airframes]]\npreset = \"default\"\ntlt = 20\n", r"airframes\[0\]: unknown key\(s\) \['tlt'\]"),
    ("seeds = 1\n[[airframes]]\npreset = \"hexa_y\"\n", r"airframes\[0\]: unknown airframe preset 'hexa_y'"),
    ("seeds = 1\n[[airframes]]\npreset = \"default\"\nscheme = \"diagonal\"\n", r"airframes\[0\]\.scheme: must be"),
    ("seeds = 1\n[[airframes]]\npreset = \"default\"\n[[airframes]]\npreset = \"default\"\n",
     r"airframes\[1\]: label 'default' is also airframes\[0\]'s"),
    ("seeds = 1\n[[exclude]]\nplnt = \"ideal\"\n", r"exclude\[0\]: unknown axis\(es\) \['plnt'\]"),
    ("seeds = 1\n[[exclude]]\nplant = \"realstic\"\n", r"exclude\[0\]\.plant: 'realstic' is not among"),
    ("seeds = 1\n[[exclude]]\nseed = 0\n", r"exclude: excludes every run"),
    ("seeds = [1\n", r"invalid TOML"),
    # issue 24 S1: values that passed the spec's checks and then every run rejected (exit 4, error rows)
    ("seeds = 1\nduration = 1e308\n", r"duration: a run of this campaign would be refused: .*plant steps"),
    ("seeds = 1\nduration = 1e30\n", r"duration: a run of this campaign would be refused: .*plant steps"),
    ("seeds = 1\nduration = 5e-324\n", r"duration: a run .*shorter than half a plant step"),
    ("seeds = 1\nduration = 2\ndelays = [1e308]\n", r"delays: a run .*not shorter than the run"),
    # issue 24 S2: an exclusion's seed compared with == (True and 1.0 excluded seed 1), empty or repeated lists
    ("seeds = 3\n[[exclude]]\nseed = true\n", r"exclude\[0\]\.seed: a seed is an integer >= 0, got True"),
    ("seeds = 3\n[[exclude]]\nseed = 1.0\n", r"exclude\[0\]\.seed: a seed is an integer >= 0, got 1\.0"),
    ("seeds = 3\n[[exclude]]\nseed = []\n", r"exclude\[0\]\.seed: is an empty list"),
    ("seeds = 3\n[[exclude]]\nseed = [0, 0]\n", r"exclude\[0\]\.seed: 0 is listed twice"),
    # issue 24 S3: a MemoryError traceback (2**63 - 1 seeds) or minutes of silent expansion
    ("seeds = 9223372036854775807\n", r"seeds: 9223372036854775807 seeds is more than the 100000 runs"),
    ("seeds = 100000000\n", r"seeds: 100000000 seeds is more than the 100000 runs"),
    ("seeds = 60000\ncontrollers = [\"lqr\", \"se3\"]\n", r"the axes make 120000 runs \(2 controller x 60000 seed"),
])
def test_spec_errors_name_the_entry(tmp_path, text, match):
    path = _write(tmp_path, text)
    with pytest.raises(InputError, match=match):
        load_spec(path)


@pytest.mark.parametrize(("text", "entry"), [
    ("seeds = 2\nspeed = 3\n", "unknown key(s) ['speed']"),
    ("seeds = 1\ngusts = [\"dryden:hurricane\"]\n", "gusts[0]"),
    ("seeds = 1\ncontrollers = [\"pid\"]\n", "controllers[0]: unknown controller 'pid'"),
    ("seeds = 1\n[[airframes]]\nfile = \"my_hexa.toml\"\n", "airframes[0].file: 'my_hexa.toml': no such file"),
])
def test_the_command_line_exits_2_with_the_entry_and_writes_nothing(tmp_path, capsys, text, entry):
    path = _write(tmp_path, text)
    assert main(["campaign", "run", str(path), "--out", str(tmp_path / "out"), "--workers", "0", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mrctrl: error: ") and entry in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


HOVER = """\
duration = 0.3
seeds = 2
trajectories = ["hover"]
controllers = ["se3"]
"""


def test_a_changed_spec_is_refused_naming_the_difference_unless_forced(tmp_path, capsys):
    path = _write(tmp_path, HOVER)
    out = tmp_path / "out"
    first = run_campaign(path, out, workers=0, progress=False)
    assert (first.executed, first.total) == (2, 2) and first.ok
    path.write_text(HOVER.replace("seeds = 2", "seeds = 3").replace("duration = 0.3", "duration = 0.3\n"
                                                                                        "lost_threshold = 0.5"))
    with pytest.raises(InputError, match=r"another spec: lost_threshold: 1\.0 -> 0\.5; seeds: \[0, 1\] -> \[0, 1, 2\]"):
        run_campaign(path, out, workers=0, progress=False)
    assert main(["campaign", "run", str(path), "--out", str(out), "--workers", "0", "--quiet"]) == 2
    assert "--force" in capsys.readouterr().err
    path.write_text(HOVER.replace("seeds = 2", "seeds = [1, 2]"))
    forced = run_campaign(path, out, workers=0, progress=False, force=True)
    assert (forced.total, forced.skipped, forced.executed) == (2, 1, 1)  # seed 1 kept, seed 0 dropped, 2 new
    assert sorted(p.stem for p in (out / "runs").glob("run-*.json")) == sorted(r.key for r in load_spec(path).runs())


def test_the_spec_is_expanded_once_per_campaign_run(tmp_path, monkeypatch):
    """Issue 24 S3: the spec was expanded three times before the first run (0.3 ms per run each time); the runs
    are now kept by the spec object after the one expansion that validates them, and a long one reports
    progress."""
    calls = []
    expand = CampaignSpec._expand

    def counted(self, progress):
        calls.append(progress)
        return expand(self, progress)

    monkeypatch.setattr(CampaignSpec, "_expand", counted)
    path = _write(tmp_path, HOVER)
    assert main(["campaign", "run", str(path), "--out", str(tmp_path / "out"), "--workers", "0", "--quiet"]) == 0
    assert calls == [False]  # --quiet
    spec = load_spec(path, progress=True)
    assert calls == [False, True] and spec.runs() == spec.runs() and len(calls) == 2


def test_a_folder_of_other_files_is_refused(tmp_path):
    path = _write(tmp_path, HOVER)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="not empty") as err:
        run_campaign(path, tmp_path / "out", workers=0, progress=False)
    assert "--overwrite" not in str(err.value)  # issue 24 C4: an option campaign run does not have


def test_from_dict_and_defaults(tmp_path):
    spec = CampaignSpec.from_dict({"seeds": 1}, base_dir=tmp_path)
    (run,) = spec.runs()
    assert run.axes == {"airframe": "default", "plant": "ideal", "delay": "none", "failure": "none",
                        "controller": "mpc:fast", "trajectory": "figure8", "gust": "none", "seed": 0}
    assert run.scenario.duration is None and "--duration" not in run.command
    # a campaign without failures keeps the run keys it had before the failure axis (resumes over the change)
    before = {k: v for k, v in run.axes.items() if k != "failure"}
    assert run.key == "run-" + sha256({**before, "duration": None, "observer": True, "lost_threshold": 1.0,
                                       "latency_compensation": True})[:16]
    with pytest.raises(InputError, match="give at most one of client, workers and scheduler"):
        run_campaign(spec, tmp_path / "o", workers=1, scheduler="tcp://127.0.0.1:1")
    with pytest.raises(InputError, match="workers must be an integer >= 0"):
        run_campaign(spec, tmp_path / "o", workers=-1)


# ---------------------------------------------------------------------------------------------- the failure axis
FAILURES = """\
duration = 0.4
seeds = 1
trajectories = ["hover"]
controllers = ["se3"]
failures = ["none", "1@0.2", "3@0.2:coast", "2@0.1+4@0.3:efficiency=0.5"]
detection_delay = 0.05
[[exclude]]
failure = "3@0.2:coast"
"""


def test_the_failures_axis_builds_the_scenarios_and_their_track_commands(tmp_path):
    spec = load_spec(_write(tmp_path, FAILURES))
    runs = {r.axes["failure"]: r for r in spec.runs()}
    assert list(runs) == ["none", "1@0.2", "2@0.1+4@0.3:efficiency=0.5"]  # the excluded one is gone
    assert runs["none"].scenario.failures == () and "--fail-rotor" not in runs["none"].command
    two = runs["2@0.1+4@0.3:efficiency=0.5"].scenario.failures
    assert [(ev.motor, ev.time, ev.detection_delay, ev.mode) for ev in two] == [(2, 0.1, 0.05, "off"),
                                                                              (4, 0.3, 0.05, "efficiency")]
    for run in runs.values():  # each command rebuilds the same scenario
        args = build_parser().parse_args(shlex.split(run.command)[1:])
        assert scenario_from_args(args) == run.scenario, run.command
    assert len({r.key for r in runs.values()}) == 3


@pytest.mark.parametrize(("text", "match"), [
    ("seeds = 1\nfailures = [\"9@1\"]\n", r"motor 9 does not exist"),
    ("seeds = 1\nfailures = [\"1@1:melt\"]\n", r"failures\[0\]: --fail-rotor '1@1:melt': the mode must be"),
    ("seeds = 1\nfailures = [\"1@1+1@2\"]\n", r"failures\[0\]: '1@1\+1@2' fails motor\(s\) \[1\] twice"),
    ("seeds = 1\nfailures = [\"1@1\", \"1@1:off\"]\n", r"failures\[1\]: '1@1' is listed twice"),
    ("seeds = 1\ndetection = \"guess\"\n", r"detection: must be 'oracle' or 'detect'"),
    ("seeds = 1\ndetection_delay = -1\n", r"detection_delay: must be a number of seconds >= 0"),
])
def test_failure_axis_errors_name_the_entry(tmp_path, text, match):
    with pytest.raises(InputError, match=match):
        load_spec(_write(tmp_path, text))


def test_the_failures_axis_resumes_like_every_other_axis(tmp_path):
    text = FAILURES.split("[[exclude]]")[0].replace(
        'failures = ["none", "1@0.2", "3@0.2:coast", "2@0.1+4@0.3:efficiency=0.5"]',
        'failures = ["none", "1@0.2"]\ndetection = "detect"')
    path = _write(tmp_path, text)
    out = tmp_path / "out"
    first = run_campaign(path, out, workers=0, progress=False)
    assert (first.executed, first.total) == (2, 2) and first.ok
    again = run_campaign(path, out, workers=0, progress=False)
    assert (again.skipped, again.executed) == (2, 0)
    path.write_text(path.read_text().replace('["none", "1@0.2"]', '["none", "1@0.2", "2@0.2"]'))
    grown = run_campaign(path, out, workers=0, progress=False, force=True)
    assert (grown.total, grown.skipped, grown.executed) == (3, 2, 1)  # only the new failure value runs
