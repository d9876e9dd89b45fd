"""Fault-tolerance campaigns: many faults × joints × severities × controllers × robots.

Data flows one way, one module per stage: :mod:`~pinftc.campaign.spec` (campaign file) →
:mod:`~pinftc.campaign.runs` (resolved run specs with stable keys) →
:mod:`~pinftc.campaign.executors` (serial, local processes, Dask) →
:mod:`~pinftc.campaign.store` (SQLite, one row per finished run) →
:mod:`~pinftc.campaign.table` (``runs.parquet``/``runs.csv``) →
:mod:`~pinftc.campaign.report` (``report.md`` + figures); below the first two,
:mod:`~pinftc.campaign.caches` loads each robot and computes each arm's heuristic gains
once. The format is documented in ``docs/campaign-format.md``.
"""

from pinftc.campaign.coordinator import Campaign, CampaignResult
from pinftc.campaign.executors import (
    DaskExecutor,
    Executor,
    ProcessExecutor,
    SerialExecutor,
    TaskFailure,
    make_executor,
)
from pinftc.campaign.runs import RunRecord, RunSpec, execute
from pinftc.campaign.spec import CampaignSpec, load_campaign_spec

__all__ = [
    "Campaign",
    "CampaignResult",
    "CampaignSpec",
    "DaskExecutor",
    "Executor",
    "ProcessExecutor",
    "RunRecord",
    "RunSpec",
    "SerialExecutor",
    "TaskFailure",
    "execute",
    "load_campaign_spec",
    "make_executor",
]
