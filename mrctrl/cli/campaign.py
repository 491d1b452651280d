"""``mrctrl campaign``: Monte Carlo campaigns of tracking runs on Dask (many seeds, gusts, airframes, plants,
delays and controllers), resumable, and their statistics.

    mrctrl campaign run SPEC.toml --out DIR [--workers N | --scheduler tcp://HOST:PORT] [--retry-failed]
                        [--force] [--json] [--quiet]
    mrctrl campaign report DIR [--out REPORT_DIR] [--overwrite] [--quiet]

``run`` expands the spec (the product of its axes, see controllers/campaign/spec.py or the README) and runs
every run on an embedded Dask LocalCluster of N worker processes (default: the cores; ``--workers 0``: one
after the other in this process) or on the running Dask cluster whose scheduler is at ADDRESS. Each run's
result is written to DIR/runs/RUN_KEY.json as soon as it ends, and DIR/results.parquet (one row per run: run
key, axis values, outcome, every metric, solve times, wall time, mrctrl version, the reproducing ``mrctrl
track`` command) is rebuilt at the end. Re-running the same command skips the runs already done; runs that
raised or lost their worker are retried only with ``--retry-failed``; a corrupt run file is redone; another
spec in the same DIR is refused (naming the difference) unless ``--force``. ``--json`` prints one object:
{"total", "executed", "skipped", "failed", "results", "status", ...}.

``report`` reads DIR/results.parquet only (nothing is re-simulated) and writes REPORT_DIR (default
DIR/report, replaced on every call): report.md, summary.json and figures (ECDFs and box plots of the position
RMSE and maximum error per group, outcome rates with Wilson 95 % intervals, solve times and deadline misses,
the worst runs with the commands that reproduce them).

Exit codes of ``run``: 0 every run has a result and every flight completed; 3 every run has a result (the
campaign is complete and its table valid) but at least one flight did not complete (degraded, tracking
lost, crashed, diverged, controller error: a one-line warning says how many); 4 some runs have no result
(they raised an error or lost their worker: rerun with --retry-failed); 2 bad input (the spec's error names
the entry, e.g. ``gusts[1]``); 130 interrupted by Ctrl-C (the runs finished so far are saved; rerun the same
command to resume). ``report``: 0, or 2 when DIR holds no readable table.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from .common import add_quiet, print_json


def add_subparser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``campaign`` (with its ``run`` and ``report`` sub-commands)."""
    p = subparsers.add_parser("campaign", help="Monte Carlo campaigns of tracking runs on Dask, and their report",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="campaign_command", required=True)
    r = sub.add_parser("run", help="run (or resume) a campaign spec", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    r.add_argument("spec", help="the campaign spec (.toml)")
    r.add_argument("--out", required=True, help="the campaign folder (created; an earlier run of the spec resumes)")
    where = r.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, metavar="N",
                       help="worker processes of the embedded Dask cluster (default: the cores; 0: run in this "
                            "process)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="address of a running Dask scheduler (tcp://HOST:PORT) whose workers run the same "
                            "mrctrl")
    r.add_argument("--retry-failed", action="store_true", help="re-run the runs that raised or lost their worker")
    r.add_argument("--force", action="store_true",
                   help="adopt a changed spec in an existing --out (runs both specs share are kept)")
    r.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    add_quiet(r)
    rep = sub.add_parser("report", help="statistics of a campaign's table: report.md, summary.json, figures",
                         description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    rep.add_argument("dir", help="the campaign folder (or its results.parquet)")
    rep.add_argument("--out", default=None, help="report folder (default: DIR/report, replaced every time)")
    rep.add_argument("--overwrite", action="store_true", help="replace an earlier report in --out")
    add_quiet(rep)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Execute ``mrctrl campaign run`` or ``mrctrl campaign report``."""
    if args.campaign_command == "report":
        return _report(args)
    return _run(args)


def _run(args: argparse.Namespace) -> int:
    from controllers.campaign import CampaignInterrupted, load_spec, run_campaign

    from ..outcome import EXIT_CODES

    try:
        spec = load_spec(args.spec, progress=not args.quiet)
        result = run_campaign(spec, args.out, workers=args.workers, scheduler=args.scheduler,
                              retry_failed=args.retry_failed, force=args.force, progress=not args.quiet)
    except CampaignInterrupted as exc:
        print(f"\nmrctrl: {exc}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("\nmrctrl: interrupted before any run started", file=sys.stderr)
        return 130
    if args.json:
        print_json(result.summary())
    else:
        outcomes = ", ".join(f"{k} {v}" for k, v in sorted(result.outcomes.items())) or "none"
        print(f"campaign {result.out}: {result.total} runs (executed {result.executed}, skipped {result.skipped}, "
              f"without result {result.failed_runs}); outcomes: {outcomes}")
        print(f"table: {result.results}")
    if not result.ok:
        print(f"mrctrl: warning: campaign {result.status.value}: {result.message}", file=sys.stderr)
    return EXIT_CODES[result.status.severity]


def _report(args: argparse.Namespace) -> int:
    from analysis.campaign_report import write_campaign_report

    report = write_campaign_report(Path(args.dir), args.out, overwrite=args.overwrite, progress=not args.quiet)
    print(f"wrote {report.path / 'report.md'}")
    return 0
