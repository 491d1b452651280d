"""Campaigns on a Dask LocalCluster of 2 worker processes (the session's ``dask_client``): every row, the
same numbers as a direct run and as the ``mrctrl track`` command, resume, a killed worker, corrupt files,
failed runs, Ctrl-C, exit codes, and a report whose numbers are the table's."""

from __future__ import annotations

import json
import math
import os
import shlex
import shutil
import signal
import threading
import time

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import analysis
from controllers.campaign import COLUMNS, CampaignInterrupted, CampaignStatus, load_spec, run_campaign
from controllers.campaign import run as campaign_run
from controllers.tracking import TrackingMetrics, load_metrics, run_scenario
from controllers.tracking.metrics import TIMING_METRICS
from mrctrl.cli import main
from mrctrl.errors import InputError
from mrctrl.outcome import Outcome
from mrctrl.statistics import wilson_interval

SPEC = """\
name = "two-workers"
duration = 1.0
seeds = 2
trajectories = ["figure8"]
gusts = ["dryden:moderate"]
controllers = ["mpc", "se3"]

[[airframes]]
preset = "default"

[[airframes]]
preset = "default"
tilt = 20
scheme = "tangential"
"""
TIMING = TIMING_METRICS | {"deadline_misses", "deadline_miss_fraction"}
"""Metrics that depend on the machine's speed (the rest must be identical)."""
SAME = [f for f in TrackingMetrics.__dataclass_fields__ if f not in TIMING]


def _close(a, b):
    if a is None or b is None:  # a null metric (no detector) is a null cell of the table (NaN in pandas)
        return all(v is None or (isinstance(v, float) and math.isnan(v)) for v in (a, b))
    if isinstance(a, float) or isinstance(b, float):
        return math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-15)
    return a == b


@pytest.fixture(scope="module")
def campaign(dask_client, tmp_path_factory):
    folder = tmp_path_factory.mktemp("campaign")
    (folder / "spec.toml").write_text(SPEC)
    result = run_campaign(folder / "spec.toml", folder / "out", client=dask_client, progress=False)
    return folder, result


def test_every_run_has_a_row_with_a_valid_outcome(campaign):
    folder, result = campaign
    runs = load_spec(folder / "spec.toml").runs()
    assert (result.total, result.executed, result.skipped, result.failed_runs) == (8, 8, 0, 0)
    assert result.status is CampaignStatus.COMPLETED and result.workers == 2
    table = pq.read_table(result.results)
    assert table.schema.names == [name for name, _ in COLUMNS]
    assert table.schema.metadata[b"mrctrl.kind"] == b"mrctrl-campaign-results"
    df = table.to_pandas()
    assert sorted(df["run_key"]) == sorted(r.key for r in runs)
    assert set(df["status"]) == {"ok"} and set(df["outcome"]) <= {o.value for o in Outcome}
    assert df["error"].isna().all() and (df["wall_time"] > 0).all()
    assert set(df["controller"]) == {"mpc:fast", "se3"} and sorted(df["seed"].unique()) == [0, 1]
    assert df["position_rmse"].between(1e-4, 0.5).all()
    for run in runs:  # the run files carry the same rows
        doc = json.loads((folder / "out" / "runs" / f"{run.key}.json").read_text())
        assert doc["run_key"] == run.key and doc["params_sha256"] == run.params_sha256


def test_a_campaign_run_equals_the_direct_run_and_its_track_command(campaign, monkeypatch):
    folder, result = campaign
    df = pd.read_parquet(result.results).set_index("run_key")
    run = next(r for r in load_spec(folder / "spec.toml").runs()
               if r.axes["controller"] == "mpc:fast" and r.axes["seed"] == 1 and "tangential" in r.axes["airframe"])
    row = df.loc[run.key]
    direct = run_scenario(run.scenario).metrics
    for name in SAME:
        assert _close(getattr(direct, name), row[name].item() if hasattr(row[name], "item") else row[name]), name
    monkeypatch.chdir(folder)
    argv = shlex.split(run.command)
    assert argv[-2:] == ["--out", run.key]
    assert main(argv[1:]) == 0
    tracked, scenario = load_metrics(folder / run.key)
    for name in SAME:
        assert _close(getattr(tracked, name), getattr(direct, name)), name
    assert scenario["seed"] == 1 and scenario["solver"] == "fast"


def test_resume_executes_nothing_and_corrupt_files_are_redone(campaign, dask_client, tmp_path):
    folder, _ = campaign
    out = tmp_path / "out"
    shutil.copytree(folder / "out", out)
    again = run_campaign(folder / "spec.toml", out, client=dask_client, progress=False)
    assert (again.executed, again.skipped, again.redone) == (0, 8, 0)
    files = sorted((out / "runs").glob("run-*.json"))
    text = files[0].read_text()
    files[0].write_text(text[: len(text) // 2])  # truncated: a partial write
    doc = json.loads(files[1].read_text())
    doc["row"]["position_rmse"] *= 0.5  # edited by hand: the checksum no longer matches
    files[1].write_text(json.dumps(doc))
    files[2].unlink()
    (out / "runs" / ".run-x.123.tmp").write_text("{")  # a temporary file of a killed campaign
    before = pd.read_parquet(out / "results.parquet").set_index("run_key")
    redo = run_campaign(folder / "spec.toml", out, client=dask_client, progress=False)
    assert (redo.executed, redo.skipped, redo.redone) == (3, 5, 2)
    assert not list((out / "runs").glob(".*.tmp"))
    after = pd.read_parquet(out / "results.parquet").set_index("run_key")
    assert len(after) == 8
    for key in (files[0].stem, files[1].stem, files[2].stem):
        assert after.loc[key, "position_rmse"] == pytest.approx(before.loc[key, "position_rmse"], rel=1e-12)


KILL_SPEC = """\
duration = 4.0
seeds = 6
trajectories = ["figure8"]
gusts = ["dryden:light"]
controllers = ["mpc", "lqr"]
"""


def test_a_killed_worker_loses_no_run(dask_client, tmp_path):
    (tmp_path / "spec.toml").write_text(KILL_SPEC)
    runs_dir = tmp_path / "out" / "runs"
    victim = next(iter(dask_client.run(os.getpid).values()))
    seen: dict[str, int] = {}

    def kill_after_two_runs():
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            done = len(list(runs_dir.glob("run-*.json"))) if runs_dir.is_dir() else 0
            if done >= 2:
                seen["done_at_kill"] = done
                os.kill(victim, signal.SIGKILL)
                return
            time.sleep(0.02)

    killer = threading.Thread(target=kill_after_two_runs)
    killer.start()
    result = run_campaign(tmp_path / "spec.toml", tmp_path / "out", client=dask_client, progress=False)
    killer.join()
    assert 2 <= seen["done_at_kill"] < 12, seen  # the kill happened mid-campaign
    assert (result.total, result.executed, result.failed_runs, result.worker_died) == (12, 12, 0, 0)
    df = pd.read_parquet(result.results)
    assert len(df) == 12 and set(df["status"]) == {"ok"}
    assert not df["worker"].str.endswith(f":{victim}").all()
    dask_client.wait_for_workers(2, timeout=60)
    assert victim not in dask_client.run(os.getpid).values()


HOVER = """\
duration = 0.3
seeds = 4
trajectories = ["hover"]
controllers = ["se3"]
"""


def test_a_run_that_raises_is_recorded_and_retried_only_when_asked(tmp_path, monkeypatch, capsys):
    (tmp_path / "spec.toml").write_text(HOVER)
    real = campaign_run.run_scenario

    def flaky(scenario, progress=False):
        if scenario.seed == 2:
            raise RuntimeError("solver exploded on seed 2")
        return real(scenario)

    monkeypatch.setattr(campaign_run, "run_scenario", flaky)
    args = ["campaign", "run", str(tmp_path / "spec.toml"), "--out", str(tmp_path / "out"), "--workers", "0",
            "--json", "--quiet"]
    assert main(args) == 4
    out = capsys.readouterr()
    summary = json.loads(out.out)
    assert (summary["total"], summary["executed"], summary["failed"]) == (4, 4, 1)
    assert summary["results"].endswith("results.parquet") and summary["status"] == "incomplete"
    assert "1 of 4 runs have no result" in out.err and "--retry-failed" in out.err
    df = pd.read_parquet(tmp_path / "out" / "results.parquet")
    bad = df[df["status"] == "error"]
    assert bad["seed"].tolist() == [2] and "RuntimeError: solver exploded on seed 2" in bad["error"].iloc[0]
    assert bad["outcome"].isna().all() and df[df["status"] == "ok"]["outcome"].eq("completed").all()
    assert main(args) == 4  # not retried without --retry-failed
    assert json.loads(capsys.readouterr().out)["executed"] == 0
    monkeypatch.setattr(campaign_run, "run_scenario", real)
    assert main([*args, "--retry-failed"]) == 0
    assert json.loads(capsys.readouterr().out)["executed"] == 1


def test_hostile_entries_in_the_folder_are_refused_without_a_traceback_or_a_hang(tmp_path, capsys):
    """Issue 24 C2: a folder where a run file belongs (IsADirectoryError), ``runs`` as a file (FileExistsError), a
    link to /dev/zero (read forever) and a FIFO (a hang) in ``runs/``: now a clear exit 2 naming the entry. An
    oversized run file is read no further and the run redone."""
    (tmp_path / "spec.toml").write_text(HOVER.replace("seeds = 4", "seeds = 1"))
    out = tmp_path / "out"
    args = ["campaign", "run", str(tmp_path / "spec.toml"), "--out", str(out), "--workers", "0", "--quiet"]
    assert main(args) == 0
    capsys.readouterr()
    run_file = next((out / "runs").glob("run-*.json"))
    good = run_file.read_bytes()

    def hostile(make, kind):
        run_file.unlink()
        make()
        assert main(args) == 2
        err = capsys.readouterr().err
        assert err.startswith("mrctrl: error: ") and run_file.name in err and kind in err and "Traceback" not in err
        if run_file.is_dir() and not run_file.is_symlink():
            run_file.rmdir()
        else:
            run_file.unlink()
        run_file.write_bytes(good)

    hostile(run_file.mkdir, "a folder")
    hostile(lambda: run_file.symlink_to("/dev/zero"), "a symbolic link")
    hostile(lambda: os.mkfifo(run_file), "a named pipe")
    run_file.write_bytes(b" " * (17 * 2**20))  # larger than any run file: corrupt, redone
    assert main([*args, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["executed"] == 1 and run_file.stat().st_size < 2**20
    shutil.rmtree(out / "runs")
    (out / "runs").write_text("not a folder")
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "is not a folder (a file)" in err and "Traceback" not in err


def test_a_second_run_on_the_same_folder_and_a_read_only_folder_are_refused(tmp_path, capsys, monkeypatch):
    """Issue 24 C3 and C5: two `campaign run` on one --out removed each other's temporary files (one died with
    FileNotFoundError); a read-only folder of a finished campaign gave an EROFS traceback. Now the second run is
    refused naming the process that holds the folder's lock, and a folder that cannot be written is exit 2."""
    import errno

    from controllers.campaign import store

    (tmp_path / "spec.toml").write_text(HOVER.replace("seeds = 4", "seeds = 1"))
    out = tmp_path / "out"
    args = ["campaign", "run", str(tmp_path / "spec.toml"), "--out", str(out), "--workers", "0", "--quiet"]
    with store.folder_lock(out):
        assert main(args) == 2
        err = capsys.readouterr().err
        assert f"being written by another campaign run (process {os.getpid()})" in err and "Traceback" not in err
    assert main(args) == 0  # the lock is released with its holder; a folder holding only the lock file is taken
    assert main(args) == 0  # and a finished campaign is re-checked
    capsys.readouterr()
    real_open = store.os.open

    def read_only(path, *a, **k):
        if str(path).endswith(store.LOCK_FILE):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))
        return real_open(path, *a, **k)

    monkeypatch.setattr(store.os, "open", read_only)
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "cannot be written" in err and "campaign report" in err and "Traceback" not in err


def test_lost_flights_make_a_complete_campaign_exit_3(tmp_path, capsys):
    (tmp_path / "spec.toml").write_text(HOVER.replace("seeds = 4", "seeds = 2\nlost_threshold = 1e-9\n"
                                                      "gusts = [\"steady:2,0,0\"]"))
    assert main(["campaign", "run", str(tmp_path / "spec.toml"), "--out", str(tmp_path / "out"), "--workers", "0",
                 "--quiet"]) == 3
    out = capsys.readouterr()
    assert "campaign runs_not_completed: every run has a result, but 2 of 2 runs did not complete their flight: " \
           "2 tracking_lost" in out.err
    assert "outcomes: tracking_lost 2" in out.out


def test_ctrl_c_saves_the_finished_runs_and_exits_130(tmp_path, monkeypatch, capsys):
    (tmp_path / "spec.toml").write_text(HOVER)
    real = campaign_run.run_one
    calls = []

    def counting(run, interrupt_at=None):
        calls.append(run.key)
        if len(calls) == interrupt_at:
            raise KeyboardInterrupt
        return real(run)

    monkeypatch.setattr(campaign_run, "run_one", lambda run: counting(run, interrupt_at=3))
    with pytest.raises(CampaignInterrupted, match="2/4 runs saved"):
        run_campaign(tmp_path / "spec.toml", tmp_path / "out", workers=0, progress=False)
    assert len(list((tmp_path / "out" / "runs").glob("run-*.json"))) == 2
    assert not (tmp_path / "out" / "results.parquet").exists()  # no table of a half-done campaign
    calls.clear()
    monkeypatch.setattr(campaign_run, "run_one", counting)
    args = ["campaign", "run", str(tmp_path / "spec.toml"), "--out", str(tmp_path / "out"), "--workers", "0",
            "--quiet"]
    assert main(args) == 0 and len(calls) == 2  # the resume runs only the 2 unsaved runs
    next((tmp_path / "out" / "runs").glob("run-*.json")).unlink()
    calls.clear()
    monkeypatch.setattr(campaign_run, "run_one", lambda run: counting(run, interrupt_at=1))
    assert main(args) == 130
    assert "interrupted: 3/4 runs saved" in capsys.readouterr().err


def test_ctrl_c_on_a_cluster_cancels_the_remaining_runs(dask_client, tmp_path, monkeypatch):
    (tmp_path / "spec.toml").write_text(HOVER)
    real, calls = campaign_run.store.write_run, []

    def interrupted_second(out, run, row):
        calls.append(run.key)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(out, run, row)

    monkeypatch.setattr(campaign_run.store, "write_run", interrupted_second)
    with pytest.raises(CampaignInterrupted, match="1/4 runs saved"):
        run_campaign(tmp_path / "spec.toml", tmp_path / "out", client=dask_client, progress=False)
    deadline = time.monotonic() + 30
    while any(dask_client.processing().values()) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(dask_client.processing().values())  # nothing left running on the shared cluster


def test_a_campaign_on_a_running_cluster_by_its_scheduler_address(dask_client, tmp_path, capsys):
    """--scheduler: a second client on the session's cluster (its workers' mrctrl version is checked)."""
    (tmp_path / "spec.toml").write_text(HOVER)
    address = dask_client.scheduler.address
    assert address.startswith("tcp://127.0.0.1:")
    assert main(["campaign", "run", str(tmp_path / "spec.toml"), "--out", str(tmp_path / "out"), "--scheduler",
                 address, "--json", "--quiet"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert (summary["executed"], summary["workers"], summary["status"]) == (4, 2, "completed")
    assert len(dask_client.scheduler_info()["workers"]) == 2  # the cluster is left running
    with pytest.raises(InputError, match="--scheduler must be a scheduler address"):
        run_campaign(tmp_path / "spec.toml", tmp_path / "o2", scheduler=" ")
    assert not (tmp_path / "o2").exists()  # refused before anything is written


def test_the_report_numbers_are_the_tables(campaign, tmp_path):
    folder, result = campaign
    df = pd.read_parquet(result.results)
    report = analysis.write_campaign_report(folder / "out", tmp_path / "report")
    summary = json.loads((tmp_path / "report" / "summary.json").read_text())
    assert summary["kind"] == "mrctrl-campaign-report" and summary["schema"] == 1 and summary["runs"] == 8
    assert summary["group_by"] == ["controller", "airframe"]
    md = (tmp_path / "report" / "report.md").read_text()
    for g in summary["groups"]:
        sel = df[(df["controller"] == g["controller"]) & (df["airframe"] == g["airframe"])]
        assert g["runs"] == len(sel) == 2
        assert g["rmse_median"] == pytest.approx(float(np.median(sel["position_rmse"])), rel=1e-12)
        assert g["max_error_max"] == pytest.approx(float(sel["max_position_error"].max()), rel=1e-12)
        assert g["solve_p99_max"] == pytest.approx(float(sel["solve_time_p99"].max()), rel=1e-12)
        assert g["deadline_misses"] == int(sel["deadline_misses"].sum())
        k = int((sel["outcome"] == "completed").sum())
        assert g["completed"] == k
        assert (g["low_completed"], g["high_completed"]) == pytest.approx(wilson_interval(k, len(sel)), rel=1e-12)
        assert f"| {g['controller']} | {g['airframe']} | 2 | {100 * g['rmse_median']:.2f} / " in md
    worst = summary["worst"][0]
    assert worst["max_position_error"] == pytest.approx(df["max_position_error"].max(), rel=1e-12)
    assert worst["command"] in md and worst["command"].startswith("mrctrl track ")
    for name in ("ecdf_position_rmse", "ecdf_max_position_error", "box_position", "outcomes", "solve_times"):
        assert (tmp_path / "report" / f"{name}.png").stat().st_size > 5000 and f"]({name}.png)" in md
    assert list(report.statistics["runs"]) == [2, 2, 2, 2]
    loaded = analysis.load_campaign(folder / "out")
    assert loaded.attrs["spec"]["name"] == "two-workers" and len(loaded) == 8


def test_report_of_a_folder_without_a_table_exits_2(tmp_path, capsys):
    assert main(["campaign", "report", str(tmp_path)]) == 2
    assert "no campaign table" in capsys.readouterr().err


@pytest.mark.slow
def test_the_command_line_end_to_end_on_its_own_cluster(tmp_path, capsys):
    """The real CLI path: its own LocalCluster of 2 processes, JSON summary, report; no process left."""
    import psutil

    def _children():
        return [c for c in psutil.Process().children(recursive=True)
                if "resource_tracker" not in " ".join(c.cmdline())]

    before = {c.pid for c in _children()}
    (tmp_path / "spec.toml").write_text(HOVER)
    args = ["campaign", "run", str(tmp_path / "spec.toml"), "--out", str(tmp_path / "out"), "--workers", "2",
            "--json", "--quiet"]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert {k: summary[k] for k in ("total", "executed", "skipped", "failed")} == \
        {"total": 4, "executed": 4, "skipped": 0, "failed": 0}
    assert summary["workers"] == 2 and summary["results"] == str(tmp_path / "out" / "results.parquet")
    assert main(args) == 0 and json.loads(capsys.readouterr().out)["executed"] == 0
    assert main(["campaign", "report", str(tmp_path / "out"), "--quiet"]) == 0
    assert main(["campaign", "report", str(tmp_path / "out"), "--quiet"]) == 0  # the default folder is replaced
    assert (tmp_path / "out" / "report" / "report.md").is_file()
    left = [c for c in _children() if c.pid not in before]
    psutil.wait_procs(left, timeout=10)
    assert [c for c in _children() if c.pid not in before] == []


@pytest.mark.slow
def test_a_run_whose_worker_dies_is_recorded_and_retried(dask_client, tmp_path):
    """With allowed-failures = 0 the scheduler gives up on a run at its worker's first death (KilledWorker): the
    run becomes a worker_died row (exit 4), and --retry-failed runs it again."""
    import dask

    from controllers.campaign import local_client

    (tmp_path / "spec.toml").write_text(KILL_SPEC.replace("seeds = 6", "seeds = 2"))
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), local_client(2) as client:
        victim = next(iter(client.run(os.getpid).values()))
        runs_dir = tmp_path / "out" / "runs"

        def kill_after_one_run():
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:
                if runs_dir.is_dir() and any(runs_dir.glob("run-*.json")):
                    os.kill(victim, signal.SIGKILL)
                    return
                time.sleep(0.02)

        killer = threading.Thread(target=kill_after_one_run)
        killer.start()
        result = run_campaign(tmp_path / "spec.toml", tmp_path / "out", client=client, progress=False)
        killer.join()
    assert result.status is CampaignStatus.INCOMPLETE and result.worker_died >= 1
    assert result.failed_runs == result.worker_died and "lost their worker" in result.message
    df = pd.read_parquet(result.results)
    died = df[df["status"] == "worker_died"]
    assert len(died) == result.worker_died and died["error"].str.startswith("KilledWorker").all()
    again = run_campaign(tmp_path / "spec.toml", tmp_path / "out", client=dask_client, progress=False,
                         retry_failed=True)
    assert again.executed == result.worker_died and again.status is CampaignStatus.COMPLETED
