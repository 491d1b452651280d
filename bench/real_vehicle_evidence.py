"""Summarise issue 19's realistic-plant campaigns into the evidence file the paper shows
(:mod:`controllers.mpc.evidence`), and print the table:

    mrctrl campaign run bench/campaigns/real_vehicle.toml --out runs/real-vehicle --workers 2
    mrctrl campaign run bench/campaigns/indi.toml --out runs/indi --workers 2
    python bench/real_vehicle_evidence.py runs/real-vehicle runs/indi [--write]

``--write`` replaces ``controllers/mpc/real_vehicle_evidence.json`` (commit it with the code it measured;
``--commit`` names that code's commit when the campaigns ran before it was committed).
"""

from __future__ import annotations

import argparse
import datetime
import subprocess
from pathlib import Path

import pandas as pd

from controllers.mpc.evidence import STORED, evidence_lines, summarise, write_evidence

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", nargs="+", type=Path, help="campaign folders (their results.parquet)")
    ap.add_argument("--write", action="store_true", help=f"write controllers/mpc/{STORED}")
    ap.add_argument("--commit", default=None, help="the commit whose code ran the campaigns (default: HEAD)")
    args = ap.parse_args()
    table = pd.concat([pd.read_parquet(d / "results.parquet") for d in args.dirs], ignore_index=True)
    specs = [f"bench/campaigns/{name}.toml" for name in ("real_vehicle", "indi")]
    commit = args.commit or subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                                           text=True, check=False).stdout.strip() or "unknown"
    command = " && ".join(f"mrctrl campaign run {s} --out runs/{Path(s).stem} --workers 2" for s in specs)
    cells = summarise(table)
    evidence = {"cells": cells, "command": command, "commit": commit,
                "date": datetime.date.today().isoformat(), "specs": specs}
    print("\n".join(evidence_lines(evidence)))
    if args.write:
        path = write_evidence(ROOT / "controllers" / "mpc" / STORED, cells, commit=commit, date=evidence["date"],
                              specs=specs, command=command)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
