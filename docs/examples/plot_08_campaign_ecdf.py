"""
A small campaign and its ECDF
=============================

One run is an anecdote; a campaign runs the product of its axes (here 2 controllers × 6 seeds of moderate
turbulence in hover) and stores one row per run in a Parquet table. ``workers=0`` runs them one after the other
in this process; ``workers=N`` fans them out over a Dask cluster. The empirical CDF of the position RMSE
compares the controllers over the same gusts (each seed flies the same turbulence with both), and
:func:`analysis.campaign_statistics` summarises each with Wilson intervals of its outcome rates.
Frames, units and signs: :doc:`/conventions`.
"""

import tempfile

import matplotlib.pyplot as plt
import numpy as np

import analysis
from controllers.campaign import CampaignSpec, run_campaign

spec = CampaignSpec.from_dict({"seeds": 6, "duration": 2.0, "trajectories": ["hover"], "controllers": ["lqr", "se3"],
                               "gusts": ["dryden:moderate"]})
with tempfile.TemporaryDirectory() as folder:
    result = run_campaign(spec, f"{folder}/campaign", workers=0, progress=False)
    df = analysis.load_campaign(f"{folder}/campaign")  # pandas DataFrame, one row per run
print(result.status, result.executed, "runs")
stats = analysis.campaign_statistics(df)
print(stats[["controller", "runs", "rmse_median", "low_completed", "high_completed"]].to_string(index=False))

fig, ax = plt.subplots(figsize=(7, 3.8), layout="constrained")
for controller, group in df.groupby("controller"):
    rmse = np.sort(100 * group["position_rmse"].to_numpy())
    ax.step(rmse, np.arange(1, len(rmse) + 1) / len(rmse), where="post", label=controller)
ax.set(xlabel="position RMSE [cm]", ylabel="fraction of runs", title="ECDF over 6 seeds, moderate turbulence")
ax.grid(alpha=0.3)
ax.legend()
plt.show()
