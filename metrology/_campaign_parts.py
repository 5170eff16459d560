"""The run parts of a campaign (targets, poses, commands, errors, truth, predictions) in HDF5.

One writer and one reader per part, on an HDF5 group: the same code whether the group
lies in a single-file campaign (schema_version 1) or in a run file of the index layout
(schema_version 2, :mod:`metrology._store`). The layout of each part is docs/hdf5-layout.md.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from metro.core import POSE_UNIT_ATTR as POSE_UNIT

from ._commands import PoseErrorSeries
from ._exceptions import CampaignError
from ._hdf5 import _attrs, _decode_attr, _decode_codes, _encode_attr, _encode_strings, _put
from ._pose import PoseSeries

if TYPE_CHECKING:
    import h5py

    from metro.kinematics import Trajectory

    from ._io import TargetTable

COVARIANCE_UNIT = "mm,mm,mm,deg,deg,deg (outer product: unit_i*unit_j)"
RUN_PARTS: tuple[str, ...] = ("targets", "poses", "commands", "errors", "truth", "predictions")

# dataset -> unit, per run part; a reader refuses a dataset whose unit differs.
_UNITS: dict[str, dict[str, str]] = {
    "targets": {"frame": "1", "time_s": "s", "target_id": "1", "xyz_mm": "mm", "sigma_mm": "mm",
                "sample_type": "1"},
    "poses": {"frame": "1", "time_s": "s", "pose": POSE_UNIT, "covariance": COVARIANCE_UNIT,
              "expanded_uncertainty": POSE_UNIT, "flags": "1"},
    "commands": {"time_s": "s", "pose": POSE_UNIT},
    "errors": {"time_s": "s", "commanded": POSE_UNIT, "measured": POSE_UNIT, "error": POSE_UNIT,
               "valid": "1", "frame": "1"},
    "truth": {"time_s": "s", "pose": POSE_UNIT},
}


def _get(group: h5py.Group, part: str, name: str, file: Path) -> np.ndarray:
    if name not in group:
        raise CampaignError(f"{file}: dataset {group.name}/{name} is missing")
    dset = group[name]
    unit = _decode_attr(dset.attrs.get("unit")) if "unit" in dset.attrs else None
    expected = _UNITS[part][name] if part in _UNITS else None
    if unit is None:
        raise CampaignError(f"{file}: dataset {dset.name} has no unit attribute")
    if expected is not None and unit != expected:
        raise CampaignError(f"{file}: dataset {dset.name}: unit {unit!r}, expected {expected!r}")
    return dset[...]



# --------------------------------------------------------------------------- readers
def read_targets(group: h5py.Group, file: Path) -> TargetTable:
    import pandas as pd

    from ._io import TargetTable
    from ._io._table import frame_runs, index_key

    def get(name: str) -> np.ndarray:
        return _get(group, "targets", name, file)

    xyz, sigma = get("xyz_mm"), get("sigma_mm")
    codes, uniques = _decode_codes(get("target_id"))
    # Categorical -> str is far cheaper than one validated Python string per row
    ids = pd.Series(pd.Categorical.from_codes(codes, categories=pd.Index(uniques, dtype=object)))
    # copy=False: columns stay views of the datasets read (no consolidating copy of 160 MB)
    data = pd.DataFrame({
        "frame": get("frame").astype(np.int64, copy=False),
        "time_s": get("time_s").astype(float, copy=False),
        "target_id": ids.astype("str"),
        "x_mm": xyz[:, 0], "y_mm": xyz[:, 1], "z_mm": xyz[:, 2],
        "sigma_x_mm": sigma[:, 0], "sigma_y_mm": sigma[:, 1], "sigma_z_mm": sigma[:, 2],
    }, copy=False)
    if "sample_type" in group:  # the export stated how each sample was obtained (QTM Type columns)
        data["sample_type"] = get("sample_type").astype(np.uint8, copy=False)
    frames, first_row, frame_index = frame_runs(data["frame"].to_numpy())
    attrs = _attrs(group)
    return TargetTable(data=data, source=list(attrs.get("source") or []),
                       format=str(attrs.get("format", "")), warnings=list(attrs.get("warnings") or []),
                       _index=(index_key(data), codes, uniques, frame_index, frames, first_row))

def read_poses(group: h5py.Group, file: Path) -> PoseSeries:
    def get(name: str) -> np.ndarray | None:
        return _get(group, "poses", name, file) if name in group else None

    attrs = _attrs(group)
    reasons = {int(k): str(v) for k, v in (attrs.get("flag_reasons") or {}).items()}
    return PoseSeries(
        frame=_get(group, "poses", "frame", file), time_s=_get(group, "poses", "time_s", file),
        poses=_get(group, "poses", "pose", file), covariance=get("covariance"),
        expanded_uncertainty=get("expanded_uncertainty"), flags=_get(group, "poses", "flags", file),
        flag_reasons=reasons, coverage_factor=float(attrs.get("coverage_factor", 2.0)),
        uncertainty_method=str(attrs.get("uncertainty_method", "none")),
        warnings=list(attrs.get("warnings") or []), parameters=dict(attrs.get("parameters") or {}))

def read_trajectory(group: h5py.Group, part: str, file: Path) -> Trajectory:
    from metro.kinematics import Trajectory

    return Trajectory(time_s=_get(group, part, "time_s", file),
                      poses=_get(group, part, "pose", file))

def read_errors(group: h5py.Group, file: Path) -> PoseErrorSeries:
    def get(name: str) -> np.ndarray:
        return _get(group, "errors", name, file)

    attrs = _attrs(group)
    return PoseErrorSeries(
        time_s=get("time_s"), commanded=get("commanded"), measured=get("measured"),
        error=get("error"), valid=get("valid").astype(bool),
        frame=get("frame") if "frame" in group else None,
        alignment=str(attrs.get("alignment", "shared-clock")),
        offset_s=float(attrs.get("offset_s", 0.0)), notes=list(attrs.get("notes") or []))


def read_predictions(group: h5py.Group, file: Path) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
    """Predicted errors (F, 6) and attributes per model, from a run's ``predictions`` group."""
    predictions, prediction_attrs = {}, {}
    for model, sub in group.items():
        unit = _decode_attr(sub["error"].attrs.get("unit"))
        if unit != POSE_UNIT:
            raise CampaignError(f"{file}: dataset {sub.name}/error: unit {unit!r}, expected {POSE_UNIT!r}")
        predictions[model] = sub["error"][...]
        prediction_attrs[model] = _attrs(sub)
    return predictions, prediction_attrs


# --------------------------------------------------------------------------- writers
def write_targets(group: h5py.Group, table: TargetTable, compression: str) -> None:
    data = table.data
    _put(group, "frame", data["frame"].to_numpy(dtype=np.int64), "1", compression)
    _put(group, "time_s", data["time_s"].to_numpy(dtype=float), "s", compression)
    _put(group, "target_id", _target_id_bytes(table), "1", compression)
    from ._io._table import interleave

    # the readers keep x/y/z and the sigmas interleaved in (rows, 3) buffers: written as they are
    xyz = interleave([data[c].to_numpy(dtype=float) for c in ("x_mm", "y_mm", "z_mm")])
    _put(group, "xyz_mm", xyz, "mm", compression)
    sigma = interleave([data[c].to_numpy(dtype=float) for c in ("sigma_x_mm", "sigma_y_mm", "sigma_z_mm")])
    _put(group, "sigma_mm", sigma, "mm", compression)
    if "sample_type" in data.columns:
        from ._io._table import SAMPLE_TYPES

        _put(group, "sample_type", data["sample_type"].to_numpy(dtype=np.uint8), "1", compression)
        group["sample_type"].attrs["codes"] = _encode_attr({str(k): v for k, v in SAMPLE_TYPES.items()})
    group.attrs["source"] = _encode_attr([str(s) for s in table.source])
    group.attrs["format"] = str(table.format)
    group.attrs["warnings"] = _encode_attr(list(table.warnings))


def _target_id_bytes(table: TargetTable) -> np.ndarray:
    """Fixed-length UTF-8 ids per row, from the table's cached codes when it has them."""
    if not table._index_valid():
        return _encode_strings(table.data["target_id"].to_numpy())
    codes, uniques = table._index[1], table._index[2]
    encoded = [str(u).encode("utf-8") for u in uniques]
    used = np.bincount(codes, minlength=len(encoded)) > 0  # width from the ids that occur
    width = max((len(e) for e, u in zip(encoded, used, strict=True) if u), default=1) or 1
    return np.array(encoded or [b""], dtype=f"S{width}")[codes]


def write_poses(group: h5py.Group, series: PoseSeries, compression: str) -> None:
    _put(group, "frame", series.frame, "1", compression)
    _put(group, "time_s", series.time_s, "s", compression)
    _put(group, "pose", series.poses, POSE_UNIT, compression)
    if series.covariance is not None:
        _put(group, "covariance", series.covariance, COVARIANCE_UNIT, compression)
    if series.expanded_uncertainty is not None:
        _put(group, "expanded_uncertainty", series.expanded_uncertainty, POSE_UNIT, compression)
    _put(group, "flags", series.flags.astype(np.uint32), "1", compression)
    group.attrs["flag_reasons"] = _encode_attr({str(k): v for k, v in series.flag_reasons.items()})
    group.attrs["coverage_factor"] = float(series.coverage_factor)
    group.attrs["uncertainty_method"] = series.uncertainty_method
    group.attrs["warnings"] = _encode_attr(list(series.warnings))
    group.attrs["parameters"] = _encode_attr(dict(series.parameters))


def write_errors(group: h5py.Group, errors: PoseErrorSeries, compression: str) -> None:
    _put(group, "time_s", errors.time_s, "s", compression)
    _put(group, "commanded", errors.commanded, POSE_UNIT, compression)
    _put(group, "measured", errors.measured, POSE_UNIT, compression)
    _put(group, "error", errors.error, POSE_UNIT, compression)
    _put(group, "valid", errors.valid.astype(np.uint8), "1", compression)
    if errors.frame is not None:
        _put(group, "frame", errors.frame, "1", compression)
    group.attrs["alignment"] = errors.alignment
    group.attrs["offset_s"] = float(errors.offset_s)
    group.attrs["notes"] = _encode_attr(list(errors.notes))



def write_trajectory(group: h5py.Group, trajectory: Trajectory, compression: str) -> None:
    _put(group, "time_s", trajectory.time_s, "s", compression)
    _put(group, "pose", trajectory.poses, POSE_UNIT, compression)


def write_prediction(group: h5py.Group, error: np.ndarray, attrs: dict[str, Any], compression: str) -> None:
    _put(group, "error", error, POSE_UNIT, compression)
    for key, value in attrs.items():
        group.attrs[str(key)] = _encode_attr(value)
