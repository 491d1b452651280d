"""Running a campaign on Dask: :func:`run_campaign` fans the runs of a :class:`~.spec.CampaignSpec` out to a
Dask cluster (an embedded ``LocalCluster`` of processes, an existing cluster by address, or a given
``Client``), writes each run's file on the client as soon as the run ends and rebuilds the Parquet table.

* Each run is :func:`run_one` on a worker: the scenario is run by :func:`controllers.tracking.run_scenario`;
  a run that raises becomes a row with ``status`` ``error`` and the error text (it never fails the campaign).
* :class:`WarmUp` (a Dask worker plugin) imports mrctrl on every worker, also on a worker the nanny restarts,
  and makes the workers ignore Ctrl-C (only the client reacts). Before the fan-out, compiled code is built
  once: one short run per airframe, controller and plant (:func:`prime`) on one worker per airframe, into the
  shared cache of :mod:`mrctrl.codegen` (safe with concurrent writers); workers of a remote cluster without a
  shared cache build their own on first use.
* A worker that dies (killed, out of memory, segfault) is restarted by its nanny and its runs are rescheduled
  by Dask; a run whose worker died more than ``distributed.scheduler.allowed-failures`` times (default 3:
  a run that crashes its worker does not kill workers forever) is recorded as ``worker_died``.
* Resume: runs whose file verifies are skipped (``executed: 0`` on a second call); failed runs (``error``,
  ``worker_died``) are re-run only with ``retry_failed``; corrupt or stale files are redone.
* Ctrl-C: :class:`CampaignInterrupted` (a ``KeyboardInterrupt``) with the number of runs saved; the cluster
  is closed; the next call resumes.

The campaign's status (:class:`CampaignStatus`, the severities of :mod:`mrctrl.results`): ``completed`` (ok)
when every run has a result and every outcome is ``completed``; ``runs_not_completed`` (degraded) when every
run has a result but some flights did not complete (degraded, tracking lost, crashed, diverged, controller
error); ``incomplete`` (failed) when some runs have no result (they raised or lost their worker). The command
line maps them to exit codes 0, 3 and 4 (:data:`mrctrl.outcome.EXIT_CODES`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import secrets
import socket
import time
import traceback
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin

from mrctrl.errors import InputError, MrctrlError
from mrctrl.outcome import Outcome
from mrctrl.output import mrctrl_version
from mrctrl.progress import progress as progress_bar
from mrctrl.results import Result, Severity, Status, json_safe

from ..tracking import TrackingScenario, run_scenario
from . import store
from .spec import CampaignRun, CampaignSpec, load_spec

PRIME_DURATION = 0.05
"""s: the simulated time of the short runs that build the compiled code before the fan-out."""
_WARM: dict[str, Any] = {}


class RunStatus(Status):
    """Whether a run produced a result (its ``outcome`` then says how the flight went)."""

    OK = ("ok", Severity.OK)
    ERROR = ("error", Severity.FAILED)
    WORKER_DIED = ("worker_died", Severity.FAILED)


class CampaignStatus(Status):
    """How a campaign ended (module docstring)."""

    COMPLETED = ("completed", Severity.OK)
    RUNS_NOT_COMPLETED = ("runs_not_completed", Severity.DEGRADED)
    INCOMPLETE = ("incomplete", Severity.FAILED)


@dataclass(frozen=True)
class CampaignResult(Result):
    """A campaign's result (a :class:`mrctrl.results.Result`).

    Attributes
        status, message: :class:`CampaignStatus` and why.  out: the campaign folder; results: its Parquet table.
        total: runs of the spec; executed: runs run by this call; skipped: runs whose result was kept;
        failed_runs: runs without a result (``error`` or ``worker_died`` rows; ``failed`` is the status's
        severity, as on every :class:`~mrctrl.results.Result`); worker_died: of those, the runs
        whose worker died; redone: runs whose file was corrupt or stale and was redone; outcomes: {outcome:
        count} of the runs with a result; wall_time [s]: of this call; workers: the number of Dask workers
        used (0: in this process).
    """

    status: CampaignStatus
    message: str
    out: Path
    results: Path
    total: int
    executed: int
    skipped: int
    failed_runs: int
    worker_died: int
    redone: int
    outcomes: dict[str, int] = field(default_factory=dict)
    wall_time: float = 0.0
    workers: int = 0

    def summary(self) -> dict[str, Any]:
        """What ``mrctrl campaign run --json`` prints."""
        return json_safe({"total": self.total, "executed": self.executed, "skipped": self.skipped,
                          "failed": self.failed_runs, "results": str(self.results), "status": self.status.value,
                          "severity": self.status.severity.value, "message": self.message,
                          "worker_died": self.worker_died, "redone": self.redone, "outcomes": self.outcomes,
                          "wall_time": round(self.wall_time, 3), "workers": self.workers})


class ClusterError(MrctrlError, RuntimeError):
    """The embedded Dask cluster could not start (the message says why and what to do)."""


class CampaignInterrupted(KeyboardInterrupt):
    """Ctrl-C during a campaign: ``saved`` of ``total`` runs have their file in ``out`` (rerun to resume)."""

    def __init__(self, saved: int, total: int, out: Path) -> None:
        super().__init__(f"interrupted: {saved}/{total} runs saved in {out}; rerun the same command to resume")
        self.saved, self.total, self.out = saved, total, out


# ---------------------------------------------------------------------------------------------- on the workers
def run_one(run: CampaignRun) -> dict[str, Any]:
    """Run one campaign run and return its row (strict-JSON values): ``status`` ``ok`` with every metric, or
    ``error`` with the error text and traceback. Never raises an ``Exception``."""
    t0 = time.perf_counter()
    row: dict[str, Any] = {"status": RunStatus.OK.value, "error": None, "traceback": None,
                           "worker": f"{socket.gethostname()}:{os.getpid()}", "mrctrl_version": mrctrl_version()}
    try:
        metrics = run_scenario(run.scenario).metrics
        row.update(metrics.to_dict())
        row["severity"] = Outcome(metrics.outcome).severity.value
    except Exception as exc:  # recorded in the table; the campaign goes on
        row.update(status=RunStatus.ERROR.value, error=f"{type(exc).__name__}: {exc}",
                   traceback=traceback.format_exc(limit=8))
    row["wall_time"] = time.perf_counter() - t0
    return json_safe(row)


def prime(scenarios: list[TrackingScenario]) -> list[str]:
    """Build the compiled code of each scenario's controller and plant (a :data:`PRIME_DURATION` run without
    wind or delay); returns notes on the scenarios that failed (their runs will record the error)."""
    notes = []
    for s in scenarios:
        try:
            run_scenario(dataclasses.replace(s, duration=PRIME_DURATION, gust="none", delay="none"))
        except Exception as exc:  # the campaign's own run of this scenario records it
            notes.append(f"{s.label()}: {type(exc).__name__}: {exc}")
    return notes


def worker_info() -> dict[str, Any]:
    """What a worker runs (checked against the client before a fan-out to a remote cluster)."""
    import platform

    return {"mrctrl": mrctrl_version(), "python": platform.python_version(), "pid": os.getpid()}


class WarmUp(WorkerPlugin):
    """Worker plugin: ignore SIGINT (Ctrl-C reaches the whole process group; the client handles it) and import
    the simulation stack, on every worker, also on a worker its nanny restarted. Idempotent; an error (mrctrl
    not importable) re-raises on the client in ``register_plugin``."""

    name = "mrctrl-campaign-warmup"

    def setup(self, worker: Any) -> None:
        """Run once per worker process."""
        if "setup_s" in _WARM:
            return
        import signal
        import threading

        t0 = time.perf_counter()
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        import controllers.tracking  # noqa: F401 - the imports a first run would pay

        _WARM["setup_s"] = time.perf_counter() - t0
        _WARM["pid"] = os.getpid()


# ---------------------------------------------------------------------------------------------- clusters
@contextlib.contextmanager
def quiet_dask(level: int = logging.CRITICAL) -> Iterator[None]:
    """Dask's loggers at ``level`` for the duration (mrctrl reports failed runs itself)."""
    names = ("distributed", "tornado", "asyncio")
    old = {n: logging.getLogger(n).level for n in names}
    for n in names:
        logging.getLogger(n).setLevel(level)
    try:
        yield
    finally:
        for n, lv in old.items():
            logging.getLogger(n).setLevel(lv)


@contextlib.contextmanager
def local_client(workers: int | None = None) -> Iterator[Any]:
    """A Dask ``Client`` of an embedded ``LocalCluster`` of ``workers`` processes (default: the cores) with one
    thread each, no dashboard (its HTTP server on a random loopback port), quiet logs; closed on exit."""
    from distributed import Client, LocalCluster

    n = _workers(workers) or os.cpu_count() or 1
    cluster = client = None
    with quiet_dask():
        try:
            try:
                cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                                       scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                                       silence_logs=logging.CRITICAL)
            except RuntimeError as exc:
                raise ClusterError(
                    f"could not start a Dask LocalCluster of {n} worker processes ({exc}). The workers are started "
                    "with 'spawn', which re-imports the main module: a script must run the campaign under "
                    "`if __name__ == \"__main__\":` and cannot be read from stdin; workers=0 runs in this process"
                ) from exc
            client = Client(cluster)
            client.wait_for_workers(n)
            yield client
        finally:  # a Ctrl-C during start-up can leave the cluster half built: closing must not raise over it
            with contextlib.suppress(Exception):
                if client is not None:
                    client.close()
            with contextlib.suppress(Exception):
                if cluster is not None:
                    cluster.close()


@contextlib.contextmanager
def remote_client(address: str) -> Iterator[Any]:
    """A Dask ``Client`` connected to the scheduler at ``address`` (``tcp://HOST:PORT``), with at least one
    worker that runs this mrctrl; InputError naming the address otherwise. Only the client is closed."""
    from distributed import Client

    if not isinstance(address, str) or not address.strip():
        raise InputError(f"--scheduler must be a scheduler address such as tcp://HOST:8786, got {address!r}")
    with quiet_dask():
        try:
            client = Client(address, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise InputError(f"--scheduler {address!r}: cannot connect ({type(exc).__name__}: {exc})") from exc
        try:
            try:
                client.wait_for_workers(1, timeout=30)
            except TimeoutError as exc:
                raise InputError(f"--scheduler {address!r}: no worker joined the scheduler within 30 s") from exc
            try:
                info = client.run(worker_info)
            except Exception as exc:
                raise InputError(f"--scheduler {address!r}: the workers cannot run mrctrl ({type(exc).__name__}: "
                                 f"{exc}); install the same mrctrl on them") from exc
            local = mrctrl_version()
            other = sorted({i["mrctrl"] for i in info.values()} - {local})
            if other:
                raise InputError(f"--scheduler {address!r}: workers run mrctrl {', '.join(other)}, this client "
                                 f"{local}; install the same version everywhere")
            yield client
        finally:
            with contextlib.suppress(Exception):
                client.close()


def _workers(workers: int | None) -> int | None:
    if workers is None:
        return None
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise InputError(f"workers must be an integer >= 0 (0: run in this process), got {workers!r}")
    return workers


# ---------------------------------------------------------------------------------------------- the campaign
def _order(runs: list[CampaignRun]) -> list[CampaignRun]:
    """Submission order: the slow solvers first (better packing on few workers), else product order."""
    def cost(run: CampaignRun) -> int:
        ctrl = run.axes["controller"]
        return 0 if ctrl.startswith("mpc:") and ctrl not in ("mpc:fast", "mpc:rti") else \
            1 if ctrl.startswith("mpc") else 2
    return sorted(runs, key=lambda r: (cost(r), r.index))


def _prime_groups(runs: list[CampaignRun]) -> list[list[TrackingScenario]]:
    """One representative scenario per (airframe, controller, plant), grouped by airframe."""
    groups: dict[str, dict[tuple[str, str], TrackingScenario]] = {}
    for run in runs:
        key = (run.axes["controller"], run.axes["plant"])
        groups.setdefault(run.axes["airframe"], {}).setdefault(key, run.scenario)
    return [list(g.values()) for g in groups.values()]


def _lost_row(run: CampaignRun, exc: BaseException | None) -> dict[str, Any]:
    from distributed import KilledWorker

    died = isinstance(exc, KilledWorker)
    status = RunStatus.WORKER_DIED if died else RunStatus.ERROR
    return {"status": status.value, "error": f"{type(exc).__name__}: {exc}" if exc is not None else "lost",
            "traceback": None, "worker": None, "mrctrl_version": None, "wall_time": None}


def _execute_dask(client: Any, todo: list[CampaignRun], out: Path, rows: dict[str, dict[str, Any]],
                  bar: Any) -> None:
    from distributed import wait

    client.register_plugin(WarmUp())
    wait([client.submit(prime, group, pure=False) for group in _prime_groups(todo)])
    token = secrets.token_hex(4)  # keys unique per call: a released key of an earlier call is never reused
    by_key: dict[str, CampaignRun] = {}
    futures = []
    for run in _order(todo):
        fut = client.submit(run_one, run, key=f"{run.key}-{token}", pure=False)
        by_key[fut.key] = run
        futures.append(fut)
    try:
        _collect(futures, by_key, out, rows, bar)
    except KeyboardInterrupt:  # a long-lived (remote, or given) cluster must not go on with the runs
        with contextlib.suppress(Exception):
            client.cancel(futures)
        raise


def _collect(futures: list[Any], by_key: dict[str, CampaignRun], out: Path, rows: dict[str, dict[str, Any]],
             bar: Any) -> None:
    """Write each run's file as its future completes."""
    from distributed import as_completed

    for fut, res in as_completed(futures, with_results=True, raise_errors=False):
        run = by_key[fut.key]
        if fut.status == "finished":
            row = res
        else:  # KilledWorker after allowed-failures, cancelled, or something that escaped run_one
            exc = res[1] if isinstance(res, tuple) and len(res) == 3 else None
            if not isinstance(exc, BaseException):
                try:
                    exc = fut.exception(timeout=10)
                except Exception as err:  # CancelledError, TimeoutError: the reason is the error itself
                    exc = err
            row = _lost_row(run, exc)
        fut.release()
        store.write_run(out, run, row)
        rows[run.key] = row
        bar.update(1)


def _execute_here(todo: list[CampaignRun], out: Path, rows: dict[str, dict[str, Any]], bar: Any) -> None:
    for run in _order(todo):
        row = run_one(run)
        store.write_run(out, run, row)
        rows[run.key] = row
        bar.update(1)


def _status(rows: list[dict[str, Any]], total: int) -> tuple[CampaignStatus, str, dict[str, int], int, int]:
    outcomes = Counter(r["outcome"] for r in rows if r.get("status") == RunStatus.OK.value)
    errors = sum(r.get("status") == RunStatus.ERROR.value for r in rows)
    died = sum(r.get("status") == RunStatus.WORKER_DIED.value for r in rows)
    missing = total - len(rows)
    failed = errors + died + missing
    not_completed = {k: v for k, v in sorted(outcomes.items()) if k != Outcome.COMPLETED.value}
    if failed:
        parts = [f"{errors} raised an error"] if errors else []
        parts += [f"{died} lost their worker"] if died else []
        parts += [f"{missing} did not run"] if missing else []
        msg = (f"{failed} of {total} runs have no result ({', '.join(parts)}); rerun with --retry-failed to retry "
               "them")
        return CampaignStatus.INCOMPLETE, msg, dict(outcomes), failed, died
    if not_completed:
        n = sum(not_completed.values())
        what = ", ".join(f"{v} {k}" for k, v in not_completed.items())
        return (CampaignStatus.RUNS_NOT_COMPLETED, f"every run has a result, but {n} of {total} runs did not "
                f"complete their flight: {what}", dict(outcomes), 0, 0)
    return CampaignStatus.COMPLETED, f"all {total} runs completed", dict(outcomes), 0, 0


def run_campaign(spec: CampaignSpec | str | Path, out: str | Path, *, client: Any = None, workers: int | None = None,
                 scheduler: str | None = None, retry_failed: bool = False, force: bool = False,
                 progress: bool = True) -> CampaignResult:
    """Run (or resume) the campaign ``spec`` (a :class:`CampaignSpec` or a spec TOML file) into the folder
    ``out`` (:mod:`.store`) and return its :class:`CampaignResult`.

    Where the runs execute: ``client`` (a Dask ``Client``, not closed), else ``scheduler`` (the address of a
    running Dask scheduler), else an embedded ``LocalCluster`` of ``workers`` processes (default: the cores);
    ``workers=0`` runs them one after the other in this process (no Dask). ``retry_failed`` re-runs the runs
    that raised or lost their worker; ``force`` adopts a changed spec in an existing folder. ``progress``: a
    progress bar on stderr. Raises InputError for bad input (before any run), :class:`CampaignInterrupted` on
    Ctrl-C."""
    t0 = time.perf_counter()
    if not isinstance(spec, CampaignSpec):
        spec = load_spec(spec)
    if sum(x is not None for x in (client, workers, scheduler)) > 1:
        raise InputError("give at most one of client, workers and scheduler (--workers / --scheduler)")
    n_workers = _workers(workers)
    if scheduler is not None and (not isinstance(scheduler, str) or not scheduler.strip()):
        raise InputError(f"--scheduler must be a scheduler address such as tcp://HOST:8786, got {scheduler!r}")
    with store.folder_lock(out):
        return _run_locked(spec, out, client, n_workers, scheduler, retry_failed, force, progress, t0)


def _run_locked(spec: CampaignSpec, out: str | Path, client: Any, n_workers: int, scheduler: str | None,
                retry_failed: bool, force: bool, progress: bool, t0: float) -> CampaignResult:
    folder = store.open_folder(out, spec, force)
    runs = spec.runs()
    rows: dict[str, dict[str, Any]] = {}
    todo: list[CampaignRun] = []
    redone = 0
    for run in runs:
        state, row = store.read_run(folder, run)
        redone += state in ("corrupt", "stale")
        if row is None or (retry_failed and row.get("status") != RunStatus.OK.value):
            todo.append(run)
        else:
            rows[run.key] = row
    skipped = len(rows)
    used = 0
    if todo:
        store.remove_table(folder)
        bar = progress_bar(len(todo), "campaign", enabled=progress, unit="run")
        try:
            if n_workers == 0:
                _execute_here(todo, folder, rows, bar)
            elif client is not None:
                used = len(client.scheduler_info().get("workers", {}))
                _execute_dask(client, todo, folder, rows, bar)
            else:
                ctx = remote_client(scheduler) if scheduler is not None else local_client(n_workers)
                with ctx as c:
                    used = len(c.scheduler_info().get("workers", {}))
                    _execute_dask(c, todo, folder, rows, bar)
        except KeyboardInterrupt:
            raise CampaignInterrupted(len(rows), len(runs), folder) from None
        finally:
            bar.close()
    results = store.write_table(folder, spec, runs, rows)
    status, message, outcomes, failed, died = _status([rows[r.key] for r in runs if r.key in rows], len(runs))
    return CampaignResult(status, message, folder, results, total=len(runs), executed=len(runs) - skipped,
                          skipped=skipped, failed_runs=failed, worker_died=died, redone=redone, outcomes=outcomes,
                          wall_time=time.perf_counter() - t0, workers=used)
