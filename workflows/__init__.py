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

from typing import TYPE_CHECKING

from metro.core import lazy_exports

from ._exceptions import PosesExistError, RunExistsError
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

#: name -> module of the workflows other than ingest and pose, loaded on first use
#: (``core.lazy_exports``): ``metro ingest`` and ``metro pose`` then import neither the
#: models (calibration, compensation) nor the recorder, export or campaign tools
_LAZY: dict[str, str] = {
    "ANNOTATION_FIELDS": "._annotate",
    "RENAMED_FIELDS": "._annotate",
    "annotate_campaign": "._annotate",
    "check_annotations": "._annotate",
    "CalibrationData": "._calibrate",
    "CampaignCalibration": "._calibrate",
    "PositionData": "._calibrate",
    "calibrate_campaign": "._calibrate",
    "calibration_data": "._calibrate",
    "position_data": "._calibrate",
    "compensate_files": "._compensate",
    "EXPORT_KINDS": "._export",
    "EXPORT_SUFFIXES": "._export",
    "campaign_info": "._export",
    "export_run": "._export",
    "ConnectionLost": "._record",
    "RecordInterrupted": "._record",
    "RecordOptions": "._record",
    "RecordResult": "._record",
    "RecordStatus": "._record",
    "commit_recording": "._record",
    "record_run": "._record",
    "recover_recordings": "._record",
    "RefineRunResult": "._refine",
    "desired_name": "._refine",
    "refine_run": "._refine",
    "RegisterRunResult": "._register",
    "register_run": "._register",
    "parse_run_list": "._runs",
    "predict_trajectory_csv": "._runs",
    "read_runs": "._runs",
    "store_predictions": "._runs",
    "SampleDataCopy": "._sample_data",
    "copy_sample_data": "._sample_data",
    "PackResult": "._store",
    "check_campaign": "._store",
    "pack_campaign": "._store",
    "upgrade_campaign": "._store",
}

__getattr__, __dir__ = lazy_exports(__name__, _LAZY)

if TYPE_CHECKING:  # the lazy names, as type checkers see them (explicit re-exports, PEP 484)
    from ._annotate import ANNOTATION_FIELDS as ANNOTATION_FIELDS
    from ._annotate import RENAMED_FIELDS as RENAMED_FIELDS
    from ._annotate import annotate_campaign as annotate_campaign
    from ._annotate import check_annotations as check_annotations
    from ._calibrate import CalibrationData as CalibrationData
    from ._calibrate import CampaignCalibration as CampaignCalibration
    from ._calibrate import PositionData as PositionData
    from ._calibrate import calibrate_campaign as calibrate_campaign
    from ._calibrate import calibration_data as calibration_data
    from ._calibrate import position_data as position_data
    from ._compensate import compensate_files as compensate_files
    from ._export import EXPORT_KINDS as EXPORT_KINDS
    from ._export import EXPORT_SUFFIXES as EXPORT_SUFFIXES
    from ._export import campaign_info as campaign_info
    from ._export import export_run as export_run
    from ._record import ConnectionLost as ConnectionLost
    from ._record import RecordInterrupted as RecordInterrupted
    from ._record import RecordOptions as RecordOptions
    from ._record import RecordResult as RecordResult
    from ._record import RecordStatus as RecordStatus
    from ._record import commit_recording as commit_recording
    from ._record import record_run as record_run
    from ._record import recover_recordings as recover_recordings
    from ._refine import RefineRunResult as RefineRunResult
    from ._refine import desired_name as desired_name
    from ._refine import refine_run as refine_run
    from ._register import RegisterRunResult as RegisterRunResult
    from ._register import register_run as register_run
    from ._runs import parse_run_list as parse_run_list
    from ._runs import predict_trajectory_csv as predict_trajectory_csv
    from ._runs import read_runs as read_runs
    from ._runs import store_predictions as store_predictions
    from ._sample_data import SampleDataCopy as SampleDataCopy
    from ._sample_data import copy_sample_data as copy_sample_data
    from ._store import PackResult as PackResult
    from ._store import check_campaign as check_campaign
    from ._store import pack_campaign as pack_campaign
    from ._store import upgrade_campaign as upgrade_campaign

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
