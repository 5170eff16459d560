"""Campaign manifests and the batch runner (ingest → pose → train → evaluate → compensate → report).

The orchestration layer above every other package: a TOML manifest
(:class:`Manifest`, docs/campaigns.md) names the robot, the target layout, the
instrument, the runs and the processing plan; :func:`run_campaign` runs every
available step into one campaign HDF5, a model, compensated trajectories and a
report folder, resumably and in parallel across runs.
"""

from ._demo import SAMPLE_MANIFEST, DemoResult, run_demo
from ._digest import TIME_ATTRS, campaign_differences, campaign_digest, campaign_items
from ._exceptions import BatchError, CampaignInterrupted
from ._executors import EXECUTORS, DaskExecutor, LocalExecutor, default_jobs, make_executor
from ._manifest import CampaignInfo, InstrumentSpec, Manifest
from ._plan import (
    STEPS,
    CalibrationPlan,
    CompensationPlan,
    ModelPlan,
    PosePlan,
    ProcessingPlan,
    RefinementPlan,
    ReportPlan,
)
from ._run_spec import ROLES, RefinementSpec, RunSpec
from ._runner import CampaignResult, RunSummary, StepOutcome, format_summary, run_campaign
from ._state import StepState, sha256_json

__all__ = [
    "EXECUTORS",
    "SAMPLE_MANIFEST",
    "ROLES",
    "STEPS",
    "TIME_ATTRS",
    "BatchError",
    "CampaignInterrupted",
    "CampaignInfo",
    "CampaignResult",
    "CalibrationPlan",
    "CompensationPlan",
    "DaskExecutor",
    "DemoResult",
    "InstrumentSpec",
    "LocalExecutor",
    "Manifest",
    "ModelPlan",
    "PosePlan",
    "ProcessingPlan",
    "RefinementPlan",
    "RefinementSpec",
    "ReportPlan",
    "RunSpec",
    "RunSummary",
    "StepOutcome",
    "StepState",
    "campaign_differences",
    "campaign_digest",
    "campaign_items",
    "default_jobs",
    "format_summary",
    "make_executor",
    "run_campaign",
    "run_demo",
    "sha256_json",
]
