"""Monte Carlo campaigns of closed-loop tracking runs on Dask: many seeds, gusts, airframes, plants, delays and
controllers, resumable, one Parquet table.

Modules, one job each: :mod:`.spec` (the TOML spec, :class:`CampaignSpec`, and the runs it expands to,
:class:`CampaignRun`, each a :class:`~controllers.tracking.TrackingScenario` with its run key and the
``mrctrl track`` command that reproduces it), :mod:`.run` (:func:`run_campaign` -> :class:`CampaignResult`,
the worker task :func:`run_one`, the :class:`WarmUp` worker plugin, :func:`local_client`), :mod:`.store` (the
campaign folder: ``campaign.json``, verified per-run files, ``results.parquet``). The statistics of a table are
:mod:`analysis.campaign_report`'s job (``mrctrl campaign report``).
"""

from .run import (
    CampaignInterrupted,
    CampaignResult,
    CampaignStatus,
    ClusterError,
    RunStatus,
    WarmUp,
    local_client,
    remote_client,
    run_campaign,
    run_one,
)
from .spec import AXES, CONTROLLER_NAMES, CampaignRun, CampaignSpec, load_spec, spec_differences
from .store import COLUMNS, RESULTS_FILE, SPEC_FILE, table_schema

__all__ = [
    "AXES", "COLUMNS", "CONTROLLER_NAMES", "RESULTS_FILE", "SPEC_FILE", "CampaignInterrupted", "CampaignResult",
    "CampaignRun", "CampaignSpec", "CampaignStatus", "ClusterError", "RunStatus", "WarmUp", "load_spec", "local_client",
    "remote_client", "run_campaign", "run_one", "spec_differences", "table_schema",
]
