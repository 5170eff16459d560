"""Workflows: read files, call the maths, write once - what the CLI and the batch runner call.

The domain packages below (core, kinematics, metrology, models, reports) compute;
a workflow reads its inputs completely and checks them before it touches a
campaign, then writes in one atomic step; a failure leaves the campaign as it was.
Messages name files, runs and fields, never CLI options.

The per-run pipeline has a pure half (:func:`read_measurement`, :func:`pose_measurement`:
picklable results, nothing written) and a writing half (:func:`store_measurements`),
so the batch runner computes in workers and writes from its parent only.

>>> from metro.workflows import parse_run_list
>>> parse_run_list("sine10, sine30")
['sine10', 'sine30']
>>> from metro.workflows import ANNOTATION_FIELDS
>>> "operator" in ANNOTATION_FIELDS
True
"""

from ._annotate import ANNOTATION_FIELDS, RENAMED_FIELDS, annotate_campaign, check_annotations
from ._calibrate import (
    CalibrationData,
    CampaignCalibration,
    PositionData,
    calibrate_campaign,
    calibration_data,
    position_data,
)
from ._compensate import compensate_files
from ._exceptions import PosesExistError, RunExistsError
from ._export import EXPORT_KINDS, EXPORT_SUFFIXES, campaign_info, export_run
from ._ingest import (
    BodyOptions,
    IngestResult,
    ReadOptions,
    RunFiles,
    RunMeasurement,
    ingest_run,
    pose_measurement,
    read_measurement,
    store_measurements,
)
from ._pose import PoseRunResult, pose_run, pose_targets
from ._record import (
    ConnectionLost,
    RecordInterrupted,
    RecordOptions,
    RecordResult,
    RecordStatus,
    commit_recording,
    record_run,
    recover_recordings,
)
from ._refine import RefineRunResult, desired_name, refine_run
from ._register import RegisterRunResult, register_run
from ._runs import parse_run_list, predict_trajectory_csv, read_runs, store_predictions
from ._sample_data import SampleDataCopy, copy_sample_data
from ._store import PackResult, check_campaign, pack_campaign, upgrade_campaign

__all__ = [
    "PackResult",
    "check_campaign",
    "pack_campaign",
    "upgrade_campaign",
    "ANNOTATION_FIELDS",
    "RENAMED_FIELDS",
    "EXPORT_KINDS",
    "EXPORT_SUFFIXES",
    "BodyOptions",
    "CalibrationData",
    "CampaignCalibration",
    "PositionData",
    "IngestResult",
    "PoseRunResult",
    "PosesExistError",
    "RunExistsError",
    "ConnectionLost",
    "RecordInterrupted",
    "RecordOptions",
    "RecordResult",
    "RecordStatus",
    "commit_recording",
    "record_run",
    "recover_recordings",
    "RegisterRunResult",
    "SampleDataCopy",
    "RunMeasurement",
    "annotate_campaign",
    "RefineRunResult",
    "calibrate_campaign",
    "calibration_data",
    "position_data",
    "campaign_info",
    "check_annotations",
    "compensate_files",
    "copy_sample_data",
    "export_run",
    "ingest_run",
    "ReadOptions",
    "RunFiles",
    "read_measurement",
    "desired_name",
    "parse_run_list",
    "pose_measurement",
    "pose_run",
    "pose_targets",
    "register_run",
    "predict_trajectory_csv",
    "read_runs",
    "store_measurements",
    "refine_run",
    "store_predictions",
]
