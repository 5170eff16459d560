"""The campaign HDF5 store: one file per campaign, one group per run (docs/hdf5-layout.md).

Every write is atomic: the current file is copied object by object into a
temporary sibling (leaving out what is being replaced, so the file does not grow
with rewrites), the change is applied there, and the temporary file is renamed
onto the campaign. An interrupted or failed command leaves the campaign as it was.
The HDF5 encoding underneath (attributes, series, filters) is :mod:`metrology._hdf5`.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from metro.core import POSE_UNIT_ATTR as POSE_UNIT
from metro.core import utc_timestamp

from ._commands import PoseErrorSeries
from ._exceptions import CampaignError
from ._hdf5 import (
    COMPRESSIONS,
    _attrs,
    _copy_tree,
    _decode_attr,
    _decode_codes,
    _decode_strings,
    _encode_attr,
    _encode_strings,
    _put,
    _released_in_background,
)
from ._pose import PoseSeries

if TYPE_CHECKING:
    import h5py

    from metro.kinematics import Trajectory

    from ._io import TargetTable

SCHEMA = "metro-campaign"
SCHEMA_VERSION = 1
COVARIANCE_UNIT = "mm,mm,mm,deg,deg,deg (outer product: unit_i*unit_j)"
RUN_PARTS: tuple[str, ...] = ("targets", "poses", "commands", "errors", "truth", "predictions")
METADATA_FIELDS: tuple[str, ...] = (
    "campaign", "operator", "lab", "instrument", "uncertainty_assumption", "robot_toml", "layout_toml",
)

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


def _check_run_name(name: str) -> str:
    name = str(name)
    if not name or "/" in name or name in (".", "..") or not name.isprintable():
        raise CampaignError(f"run name {name!r}: must be non-empty, printable and contain no '/'")
    return name


# --------------------------------------------------------------------------- value objects
@dataclass(frozen=True, eq=False)
class RunData:
    """Everything stored for one run (parts that were never written are ``None``).

    Attributes
    ----------
    name : str
        Run name.
    attrs : dict
        Run attributes (``provenance`` decoded from JSON, ``trajectory_kind``, ...).
    targets : TargetTable or None
        Raw target coordinates as ingested.
    poses : PoseSeries or None
        Derived platform poses with covariance and flags.
    commands : kinematics.Trajectory or None
        Commanded trajectory.
    errors : PoseErrorSeries or None
        ``measured - commanded`` matched by time.
    truth : kinematics.Trajectory or None
        Ground-truth poses (simulated runs only).
    predictions : dict of str to numpy.ndarray
        Predicted pose errors (F, 6) per model name.
    prediction_attrs : dict of str to dict
        Attributes of each prediction (``model_sha256``, ``model_kind``, ...).
    """

    name: str
    attrs: dict = field(default_factory=dict)
    targets: TargetTable | None = None
    poses: PoseSeries | None = None
    commands: Trajectory | None = None
    errors: PoseErrorSeries | None = None
    truth: Trajectory | None = None
    predictions: dict[str, np.ndarray] = field(default_factory=dict)
    prediction_attrs: dict[str, dict] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class GroupData:
    """Datasets and attributes of a group written with :meth:`Campaign.write_group`.

    Attributes
    ----------
    datasets : dict of str to numpy.ndarray
        Datasets by path relative to the group (``"sub/name"`` for nested groups);
        string datasets come back as object arrays of str.
    units : dict of str to str
        The ``unit`` attribute of each dataset.
    attrs : dict
        The group's attributes (JSON values decoded).
    """

    datasets: dict[str, np.ndarray]
    units: dict[str, str]
    attrs: dict


class Campaign:
    """A campaign HDF5 file (layout: docs/hdf5-layout.md).

    Constructing one does no I/O; every method opens the file, checks the schema,
    and closes it again. Writes are atomic (copy, modify, rename).

    Parameters
    ----------
    path : str or Path
        The campaign file.
    compression : {"auto", "gzip", "none"}
        HDF5 filter of the series this object writes (existing datasets keep theirs),
        HDF5's own gzip level 1 + shuffle, readable by any HDF5 tool: ``auto``
        (default) on integer, boolean and text series, times and sigmas, which it
        shrinks 100-fold, not on the noisy floating-point series (coordinates, poses,
        covariances, uncertainties, errors: 15-35 % smaller for 10-50 times the write
        time); ``gzip`` on every series (smallest file); ``none`` (chunked only).
        A series whose elements are all equal is stored as its fill value (no chunks).

    Examples
    --------
    >>> import tempfile, pathlib, numpy as np
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "campaign.h5"
    >>> camp = Campaign.create(path, {"campaign": "demo", "operator": "me"})
    >>> camp.write_group("/calibration/example", {"offset_mm": (np.zeros(6), "mm")})
    >>> camp.metadata()["campaign"], camp.run_names()
    ('demo', [])
    """

    def __init__(self, path: str | Path, compression: str = "auto") -> None:
        if compression not in COMPRESSIONS:
            raise CampaignError(f"compression: expected one of {', '.join(COMPRESSIONS)}, "
                                f"got {compression!r}")
        self.path = Path(path)
        self.compression = compression

    def __repr__(self) -> str:
        return f"Campaign({str(self.path)!r})"

    # ------------------------------------------------------------------ files
    @contextlib.contextmanager
    def _open(self) -> Iterator[h5py.File]:
        import h5py

        if not self.path.exists():
            raise CampaignError(f"{self.path}: no such campaign file")
        try:
            handle = h5py.File(self.path, "r")
        except OSError as exc:
            raise CampaignError(f"{self.path}: not an HDF5 campaign file ({exc})") from None
        with handle:
            self._check_schema(handle)
            yield handle

    def _check_schema(self, handle: h5py.File) -> None:
        schema = _decode_attr(handle.attrs.get("schema", ""))
        if schema != SCHEMA:
            raise CampaignError(f"{self.path}: not a metro campaign (root attribute schema={schema!r}, "
                                f"expected {SCHEMA!r})")
        version = _decode_attr(handle.attrs.get("schema_version"))
        if version != SCHEMA_VERSION:
            raise CampaignError(f"{self.path}: unknown campaign schema_version {version!r}; this metro "
                                f"reads version {SCHEMA_VERSION} only")

    def write(self, update: Callable[[h5py.File], None], drop: Sequence[str] = ()) -> None:
        """Apply ``update`` to a copy of the file, then rename it onto the campaign.

        Parameters
        ----------
        update : callable
            Receives the open (writable) temporary ``h5py.File``.
        drop : sequence of str
            Absolute paths not copied into the new file (being replaced).
        """
        import h5py

        from metro.core import atomic_path

        from ._lock import campaign_write_lock

        with campaign_write_lock(self.path):  # read-modify-rename by one writer at a time
            with self._open():
                pass  # schema checked before any write
            with _released_in_background(self.path), atomic_path(self.path) as tmp, \
                    h5py.File(self.path, "r") as src, h5py.File(tmp, "w") as dst:
                _copy_tree(src, dst, set(drop))
                update(dst)

    @classmethod
    def create(cls, path: str | Path, metadata: Mapping[str, Any] | None = None, *,
               overwrite: bool = False, runs: Sequence[Mapping[str, Any]] = (),
               compression: str = "auto") -> Campaign:
        """Create a new campaign file (atomically), empty or with its first runs.

        Parameters
        ----------
        path : str or Path
            Destination; refused if it exists unless ``overwrite``.
        metadata : mapping, optional
            ``/metadata`` attributes: ``campaign``, ``operator``, ``lab``, ``instrument``,
            ``uncertainty_assumption`` (dict), ``robot_toml``, ``layout_toml``, or others.
        overwrite : bool
            Replace an existing file.
        runs : sequence of mapping
            Runs written into the new file, as in :meth:`write_runs` (one write: no
            copy of an empty campaign, no rename over an existing file).
        compression : {"auto", "gzip", "none"}
            HDF5 filter of those runs' series (and of the returned :class:`Campaign`).

        Returns
        -------
        Campaign
        """
        import h5py

        from metro.core import atomic_path, software_version

        from ._lock import campaign_write_lock

        path = Path(path)
        if path.exists() and not overwrite:
            raise CampaignError(f"{path}: campaign already exists")
        store = cls(path, compression=compression)
        updates = [store._run_update(**dict(run)) for run in runs]
        with campaign_write_lock(path), atomic_path(path) as tmp, h5py.File(tmp, "w") as handle:
            if path.exists() and not overwrite:  # created by another process meanwhile
                raise CampaignError(f"{path}: campaign already exists")
            handle.attrs["schema"] = SCHEMA
            handle.attrs["schema_version"] = SCHEMA_VERSION
            handle.attrs["creator"] = f"metro {software_version()}"
            handle.attrs["created_utc"] = utc_timestamp()
            meta = handle.create_group("metadata")
            for key, value in (metadata or {}).items():
                meta.attrs[str(key)] = _encode_attr(value)
            handle.create_group("runs")
            for update, _ in updates:
                update(handle)
        return store

    # ------------------------------------------------------------------ reading
    def exists(self) -> bool:
        """Return True when the file exists (its schema is checked by the other methods)."""
        return self.path.exists()

    def root_attrs(self) -> dict[str, Any]:
        """Root attributes: ``schema``, ``schema_version``, ``creator``, ``created_utc``."""
        with self._open() as handle:
            return _attrs(handle)

    def metadata(self) -> dict[str, Any]:
        """Return the ``/metadata`` attributes (JSON values decoded)."""
        with self._open() as handle:
            return _attrs(handle["metadata"]) if "metadata" in handle else {}

    def run_names(self) -> list[str]:
        """Names of the stored runs, sorted."""
        with self._open() as handle:
            return sorted(handle["runs"]) if "runs" in handle else []

    def has_run(self, name: str) -> bool:
        """Return True when a run of that name is stored."""
        return name in self.run_names()

    def run_parts(self, name: str) -> list[str]:
        """Parts stored for a run (subset of :data:`RUN_PARTS`)."""
        with self._open() as handle:
            group = self._run_group(handle, name)
            return [p for p in RUN_PARTS if p in group]

    def _run_group(self, handle: h5py.File, name: str) -> h5py.Group:
        if "runs" not in handle or name not in handle["runs"]:
            known = ", ".join(sorted(handle["runs"])) if "runs" in handle else ""
            raise CampaignError(f"{self.path}: no run {name!r} (runs: {known or 'none'})")
        return handle["runs"][name]

    def read_run(self, name: str, parts: Sequence[str] | None = None) -> RunData:
        """Read one run.

        Parameters
        ----------
        name : str
            Run name.
        parts : sequence of str, optional
            Only these parts (of :data:`RUN_PARTS`); all by default.

        Returns
        -------
        RunData
        """
        wanted = set(RUN_PARTS if parts is None else parts)
        unknown = wanted - set(RUN_PARTS)
        if unknown:
            raise CampaignError(f"read_run: unknown part(s) {', '.join(sorted(unknown))}")
        with self._open() as handle:
            group = self._run_group(handle, name)
            kwargs: dict[str, Any] = {"name": name, "attrs": _attrs(group)}
            if "targets" in wanted and "targets" in group:
                kwargs["targets"] = self._read_targets(group["targets"])
            if "poses" in wanted and "poses" in group:
                try:
                    kwargs["poses"] = self._read_poses(group["poses"])
                except (ValueError, TypeError, IndexError) as exc:  # datasets of the wrong shape
                    raise CampaignError(f"{self.path}: run {name!r}: poses: malformed ({exc})") from None
            for part in ("commands", "truth"):
                if part in wanted and part in group:
                    kwargs[part] = self._read_trajectory(group[part], part)
            if "errors" in wanted and "errors" in group:
                kwargs["errors"] = self._read_errors(group["errors"])
            if "predictions" in wanted and "predictions" in group:
                predictions, prediction_attrs = {}, {}
                for model, sub in group["predictions"].items():
                    unit = _decode_attr(sub["error"].attrs.get("unit"))
                    if unit != POSE_UNIT:
                        raise CampaignError(f"{self.path}: dataset {sub.name}/error: unit {unit!r}, "
                                            f"expected {POSE_UNIT!r}")
                    predictions[model] = sub["error"][...]
                    prediction_attrs[model] = _attrs(sub)
                kwargs["predictions"] = predictions
                kwargs["prediction_attrs"] = prediction_attrs
        return RunData(**kwargs)

    def _read_targets(self, group: h5py.Group) -> TargetTable:
        import pandas as pd

        from ._io import TargetTable
        from ._io._table import frame_runs, index_key

        def get(name: str) -> np.ndarray:
            return _get(group, "targets", name, self.path)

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

    def _read_poses(self, group: h5py.Group) -> PoseSeries:
        def get(name: str) -> np.ndarray | None:
            return _get(group, "poses", name, self.path) if name in group else None

        attrs = _attrs(group)
        reasons = {int(k): str(v) for k, v in (attrs.get("flag_reasons") or {}).items()}
        return PoseSeries(
            frame=_get(group, "poses", "frame", self.path), time_s=_get(group, "poses", "time_s", self.path),
            poses=_get(group, "poses", "pose", self.path), covariance=get("covariance"),
            expanded_uncertainty=get("expanded_uncertainty"), flags=_get(group, "poses", "flags", self.path),
            flag_reasons=reasons, coverage_factor=float(attrs.get("coverage_factor", 2.0)),
            uncertainty_method=str(attrs.get("uncertainty_method", "none")),
            warnings=list(attrs.get("warnings") or []), parameters=dict(attrs.get("parameters") or {}))

    def _read_trajectory(self, group: h5py.Group, part: str) -> Trajectory:
        from metro.kinematics import Trajectory

        return Trajectory(time_s=_get(group, part, "time_s", self.path),
                          poses=_get(group, part, "pose", self.path))

    def _read_errors(self, group: h5py.Group) -> PoseErrorSeries:
        def get(name: str) -> np.ndarray:
            return _get(group, "errors", name, self.path)

        attrs = _attrs(group)
        return PoseErrorSeries(
            time_s=get("time_s"), commanded=get("commanded"), measured=get("measured"),
            error=get("error"), valid=get("valid").astype(bool),
            frame=get("frame") if "frame" in group else None,
            alignment=str(attrs.get("alignment", "shared-clock")),
            offset_s=float(attrs.get("offset_s", 0.0)), notes=list(attrs.get("notes") or []))

    def read_group(self, path_in_file: str) -> GroupData:
        """Read a group written by :meth:`write_group` (datasets, units, attributes)."""
        with self._open() as handle:
            if path_in_file not in handle:
                raise CampaignError(f"{self.path}: no group {path_in_file!r}")
            group = handle[path_in_file]
            datasets: dict[str, np.ndarray] = {}
            units: dict[str, str] = {}

            def visit(name: str, obj: Any) -> None:
                if hasattr(obj, "keys"):
                    return
                if "unit" not in obj.attrs:
                    raise CampaignError(f"{self.path}: dataset {obj.name} has no unit attribute")
                values = obj[...]
                datasets[name] = _decode_strings(values) if values.dtype.kind == "S" else values
                units[name] = str(_decode_attr(obj.attrs["unit"]))

            group.visititems(visit)
            return GroupData(datasets=datasets, units=units, attrs=_attrs(group))

    def describe(self) -> dict[str, Any]:
        """Summarise the file (shapes, counts and attributes; no bulk data read).

        Returns
        -------
        dict
            ``file``, ``size_bytes``, ``root``, ``metadata`` (stored TOML texts replaced
            by a note), ``runs`` (name -> parts, counts, key attributes) and ``groups``
            (other top-level groups such as ``/models``).
        """
        with self._open() as handle:
            meta = _attrs(handle["metadata"]) if "metadata" in handle else {}
            for key in ("robot_toml", "layout_toml"):
                if meta.get(key):
                    meta[key] = f"<stored, {len(str(meta[key]))} characters>"
            runs: dict[str, Any] = {}
            for name, group in (handle["runs"].items() if "runs" in handle else []):
                attrs = _attrs(group)
                entry: dict[str, Any] = {"parts": [p for p in RUN_PARTS if p in group]}
                for key in ("trajectory_kind", "amplitude_mm", "frequency_hz"):
                    if key in attrs:
                        entry[key] = attrs[key]
                provenance = attrs.get("provenance") or {}
                if isinstance(provenance, dict):
                    entry["format"] = provenance.get("format")
                    entry["sources"] = [s.get("path") for s in provenance.get("sources", [])]
                    if provenance.get("truncated"):
                        entry["truncated"] = provenance["truncated"]
                dropped = attrs.get("dropped_frames")  # a recording (metro record): frames never received
                if isinstance(dropped, dict):
                    entry["dropped_frames"] = {"count": int(dropped.get("count", 0)),
                                               "gaps": len(dropped.get("gaps") or [])}
                if "targets" in group:
                    targets = group["targets"]
                    entry["target_rows"] = int(targets["frame"].shape[0])
                    if entry["target_rows"]:
                        time_s = targets["time_s"]
                        entry["time_span_s"] = [float(time_s[0]), float(time_s[-1])]
                if "poses" in group:
                    poses = group["poses"]
                    flags = poses["flags"][...]
                    entry["frames"] = int(flags.shape[0])
                    entry["clean_frames"] = int((flags == 0).sum())
                    entry["uncertainty"] = _decode_attr(poses.attrs.get("uncertainty_method", "none"))
                    entry["pose_warnings"] = _decode_attr(poses.attrs.get("warnings", "[]"))
                if "errors" in group:
                    errors = group["errors"]
                    entry["error_frames_valid"] = int(errors["valid"][...].astype(bool).sum())
                    entry["alignment"] = _decode_attr(errors.attrs.get("alignment"))
                    entry["offset_s"] = _decode_attr(errors.attrs.get("offset_s"))
                if "commands" in group:
                    entry["command_samples"] = int(group["commands"]["time_s"].shape[0])
                if "predictions" in group:
                    entry["predictions"] = sorted(group["predictions"])
                runs[name] = entry
            groups = sorted(k for k in handle if k not in ("metadata", "runs"))
            return {"file": str(self.path), "size_bytes": self.path.stat().st_size, "root": _attrs(handle),
                    "metadata": meta, "runs": runs, "groups": groups}

    # ------------------------------------------------------------------ writing
    def update_metadata(self, updates: Mapping[str, Any]) -> None:
        """Set ``/metadata`` attributes (others kept)."""
        def apply(handle: h5py.File) -> None:
            meta = handle.require_group("metadata")
            for key, value in updates.items():
                meta.attrs[str(key)] = _encode_attr(value)

        self.write(apply)

    def write_run(
        self,
        name: str,
        *,
        targets: TargetTable | None = None,
        poses: PoseSeries | None = None,
        commands: Trajectory | None = None,
        errors: PoseErrorSeries | None = None,
        truth: Trajectory | None = None,
        provenance: Mapping[str, Any] | Callable[[], Mapping[str, Any]] | None = None,
        attrs: Mapping[str, Any] | None = None,
        replace: bool = False,
    ) -> None:
        """Write parts of a run in one atomic step.

        Each given part replaces that part if it exists; parts not given are kept.
        ``replace=True`` drops the whole existing run first.

        Parameters
        ----------
        name : str
            Run name (no '/').
        targets, poses, commands, errors, truth
            The parts to write.
        provenance : mapping or callable, optional
            Stored as the run's ``provenance`` attribute (JSON): sources with
            SHA-256, format, parameters, software version, time. A callable returning
            the mapping is called after the datasets are written.
        attrs : mapping, optional
            Further run attributes (``trajectory_kind``, ``amplitude_mm``, ...).
        replace : bool
            Drop the existing run (all parts) before writing.
        """
        self.write_runs([{"name": name, "targets": targets, "poses": poses, "commands": commands,
                          "errors": errors, "truth": truth, "provenance": provenance, "attrs": attrs,
                          "replace": replace}])

    def write_runs(self, runs: Sequence[Mapping[str, Any]]) -> None:
        """Write several runs in one atomic step (one copy of the file instead of one per run).

        Parameters
        ----------
        runs : sequence of mapping
            Each mapping holds the keyword arguments of :meth:`write_run`, with the run
            name under ``"name"``.
        """
        updates = [self._run_update(**dict(run)) for run in runs]
        if not updates:
            return

        def apply(handle: h5py.File) -> None:
            for update, _ in updates:
                update(handle)

        self.write(apply, drop=[path for _, drops in updates for path in drops])

    def _run_update(
        self,
        name: str,
        targets: TargetTable | None = None,
        poses: PoseSeries | None = None,
        commands: Trajectory | None = None,
        errors: PoseErrorSeries | None = None,
        truth: Trajectory | None = None,
        provenance: Mapping[str, Any] | Callable[[], Mapping[str, Any]] | None = None,
        attrs: Mapping[str, Any] | None = None,
        replace: bool = False,
    ) -> tuple[Callable[[h5py.File], None], list[str]]:
        name = _check_run_name(name)
        given = {"targets": targets, "poses": poses, "commands": commands, "errors": errors,
                 "truth": truth}
        run_path = f"/runs/{name}"
        drop = [run_path] if replace else [f"{run_path}/{p}" for p, v in given.items() if v is not None]
        if errors is not None and poses is None and not replace:
            drop.append(f"{run_path}/predictions")  # predictions refer to the old error series

        def apply(handle: h5py.File) -> None:
            group = handle.require_group("runs").require_group(name)
            for key, value in (attrs or {}).items():
                group.attrs[str(key)] = _encode_attr(value)
            if targets is not None:
                _write_targets(group.create_group("targets"), targets, self.compression)
            if poses is not None:
                _write_poses(group.create_group("poses"), poses, self.compression)
            for part, trajectory in (("commands", commands), ("truth", truth)):
                if trajectory is not None:
                    sub = group.create_group(part)
                    _put(sub, "time_s", trajectory.time_s, "s", self.compression)
                    _put(sub, "pose", trajectory.poses, POSE_UNIT, self.compression)
            if errors is not None:
                _write_errors(group.create_group("errors"), errors, self.compression)
            if provenance is not None:  # last: a callable may wait for a hash still running
                values = provenance() if callable(provenance) else provenance
                group.attrs["provenance"] = _encode_attr(dict(values))

        return apply, drop

    def delete_run(self, name: str) -> None:
        """Remove a run (all its parts), atomically; the file is rewritten without it."""
        if not self.has_run(name):
            raise CampaignError(f"{self.path}: no run {name!r} to delete")
        self.write(lambda _handle: None, drop=[f"/runs/{name}"])

    def write_predictions(self, run: str, model: str, error: np.ndarray,
                          attrs: Mapping[str, Any] | None = None) -> None:
        """Store a model's predicted pose errors for a run (replacing an older one).

        Parameters
        ----------
        run : str
            Existing run.
        model : str
            Model name (group name under ``predictions/``).
        error : numpy.ndarray, shape (F, 6)
            Predicted ``measured - commanded`` (mm, deg).
        attrs : mapping, optional
            ``model_sha256``, ``model_kind``, ...; ``created_utc`` is added.
        """
        error = np.asarray(error, dtype=float)
        if error.ndim != 2 or error.shape[1] != 6:
            raise CampaignError(f"predictions {model!r}: expected shape (F, 6), got {error.shape}")
        model = _check_run_name(model)
        if not self.has_run(run):
            raise CampaignError(f"{self.path}: no run {run!r} to attach predictions to")

        def apply(handle: h5py.File) -> None:
            sub = handle["runs"][run].require_group("predictions").create_group(model)
            _put(sub, "error", error, POSE_UNIT, self.compression)
            sub.attrs["created_utc"] = utc_timestamp()
            for key, value in (attrs or {}).items():
                sub.attrs[str(key)] = _encode_attr(value)

        self.write(apply, drop=[f"/runs/{run}/predictions/{model}"])

    def write_group(self, path_in_file: str, datasets: Mapping[str, tuple[Any, str]],
                    attrs: Mapping[str, Any] | None = None) -> None:
        """Write (replace) a group of datasets, each with its unit, for later steps.

        Parameters
        ----------
        path_in_file : str
            Absolute group path, e.g. ``/calibration/run1`` or ``/models/cnn-gru``.
        datasets : mapping of str to (array_like, str)
            Dataset name (may contain '/' for subgroups) to ``(values, unit)``.
        attrs : mapping, optional
            Group attributes (dicts and lists stored as JSON).
        """
        path_in_file = "/" + str(path_in_file).strip("/")
        if path_in_file == "/" or path_in_file in ("/metadata", "/runs"):
            raise CampaignError(f"write_group: {path_in_file!r} is reserved")
        prepared: dict[str, tuple[np.ndarray, str]] = {}
        for key, item in datasets.items():
            if not (isinstance(item, tuple) and len(item) == 2 and isinstance(item[1], str)):
                raise CampaignError(f"write_group {path_in_file}: dataset {key!r} must be (values, unit)")
            prepared[key] = (np.asarray(item[0]), item[1])

        def apply(handle: h5py.File) -> None:
            group = handle.require_group(path_in_file)
            for key, value in (attrs or {}).items():
                group.attrs[str(key)] = _encode_attr(value)
            for key, (values, unit) in prepared.items():
                parent, _, leaf = key.rpartition("/")
                _put(group.require_group(parent) if parent else group, leaf, values, unit, self.compression)

        self.write(apply, drop=[path_in_file])


def _write_targets(group: h5py.Group, table: TargetTable, compression: str) -> None:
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


def _write_poses(group: h5py.Group, series: PoseSeries, compression: str) -> None:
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


def _write_errors(group: h5py.Group, errors: PoseErrorSeries, compression: str) -> None:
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
