"""Compare two runs of one campaign spec (issue 21: outcomes must not depend on machine load):

    python bench/load_rerun.py QUIET_DIR LOADED_DIR

Prints how many runs differ in outcome, and the largest difference of every metric that does not measure time
(position and attitude errors, saturation, rotor activity, fallbacks, deadline misses), run by run.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

TIMING = ("solve_time", "wall_time", "step_wall_time")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("quiet", type=Path)
    ap.add_argument("loaded", type=Path)
    args = ap.parse_args()
    a = pd.read_parquet(args.quiet / "results.parquet").set_index("run_key").sort_index()
    b = pd.read_parquet(args.loaded / "results.parquet").set_index("run_key").sort_index()
    assert list(a.index) == list(b.index), "the two folders hold different runs"
    differ = a["outcome"] != b["outcome"]
    print(f"{len(a)} runs; outcomes that differ: {int(differ.sum())}")
    print(a["outcome"].value_counts().to_string())
    numeric = [c for c in a.columns if pd.api.types.is_numeric_dtype(a[c]) and not c.startswith(TIMING)
               and c not in ("index", "worker", "seed")]
    for c in numeric:
        x, y = a[c].to_numpy(dtype=float), b[c].to_numpy(dtype=float)
        both = np.isfinite(x) & np.isfinite(y)
        same_nan = np.array_equal(np.isnan(x), np.isnan(y))
        worst = float(np.max(np.abs(x[both] - y[both]))) if both.any() else 0.0
        print(f"{c:28s} max |quiet - loaded| = {worst:.3g}{'' if same_nan else '  (NaN pattern differs)'}")


if __name__ == "__main__":
    main()
