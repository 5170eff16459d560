"""The campaign store: one path the user names, one group per run (docs/hdf5-layout.md).

Two layouts, told apart by the root attribute ``schema_version``:

* 2 (what metro writes): ``campaign.h5`` is a small index - metadata, run attributes and
  HDF5 external links - and ``campaign.h5.d/`` holds one HDF5 file per run part
  (:mod:`metrology._store`). A write stages only what it writes and commits it with a
  new index under the campaign's write lock: its cost does not grow with the campaign,
  workers can write their runs at the same time, and a killed writer leaves the
  campaign as it was before or after the write. Plain h5py opening ``campaign.h5``
  reaches every dataset through the links.
* 1 (single file, as metro wrote before and as ``metro campaign pack`` writes): read as
  is; ``metro campaign upgrade`` converts it before anything is added.

The HDF5 encoding of the parts is :mod:`metrology._campaign_parts` and :mod:`metrology._hdf5`.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from metro.core import POSE_UNIT_ATTR as POSE_UNIT
from metro.core import interrupts_deferred, utc_timestamp

from ._campaign_parts import (
    COVARIANCE_UNIT,
    RUN_PARTS,
    read_errors,
    read_poses,
    read_predictions,
    read_targets,
    read_trajectory,
    write_errors,
    write_poses,
    write_prediction,
    write_targets,
    write_trajectory,
)
from ._commands import PoseErrorSeries
from ._exceptions import CampaignError
from ._hdf5 import COMPRESSIONS, _attrs, _decode_attr, _decode_strings, _encode_attr, _put
from ._pose import PoseSeries
from ._store import (
    IndexModel,
    StagedFile,
    Staging,
    decoded,
    new_index_model,
    read_model,
    remove_unnamed,
    staging,
    store_folder,
    write_index,
)

if TYPE_CHECKING:
    import h5py

    from metro.kinematics import Trajectory

    from ._io import TargetTable

SCHEMA = "metro-campaign"
#: the layout metro writes: an index with one file per run part (1: the single-file layout)
SCHEMA_VERSION = 2
SCHEMA_VERSIONS: tuple[int, ...] = (1, 2)
METADATA_FIELDS: tuple[str, ...] = (
    "campaign", "operator", "lab", "instrument", "uncertainty_assumption", "robot_toml", "layout_toml",
)
_RESERVED_GROUPS = ("/metadata", "/runs", "/index")
__all__ = ["COVARIANCE_UNIT", "POSE_UNIT", "RUN_PARTS"]


def _check_run_name(name: str) -> str:
    name = str(name)
    if not name or "/" in name or name in (".", "..") or not name.isprintable():
        raise CampaignError(f"run name {name!r}: must be non-empty, printable and contain no '/'")
    return name


def _stat_key(stat: os.stat_result) -> tuple[int, ...]:
    return (stat.st_dev, stat.st_ino, stat.st_size, stat.st_mtime_ns, stat.st_ctime_ns)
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



@dataclass(frozen=True, eq=False)
class RunWrite:
    """The parts of one run to write, typed, as :meth:`Campaign.write_runs` takes them.

    Attributes
    ----------
    name : str
        Run name (no '/').
    targets, poses, commands, errors, truth
        The parts to write (``None``: kept as stored, or absent).
    provenance : mapping or callable, optional
        The run's ``provenance`` attribute; a callable is called after the datasets are
        written (a hash may still be running).
    attrs : mapping, optional
        Further run attributes.
    replace : bool
        Drop the whole stored run first.
    """

    name: str
    targets: TargetTable | None = None
    poses: PoseSeries | None = None
    commands: Trajectory | None = None
    errors: PoseErrorSeries | None = None
    truth: Trajectory | None = None
    provenance: Mapping[str, Any] | Callable[[], Mapping[str, Any]] | None = None
    attrs: Mapping[str, Any] | None = None
    replace: bool = False

    @classmethod
    def from_mapping(cls, fields: Mapping[str, Any] | RunWrite) -> RunWrite:
        """Return a RunWrite from the keyword arguments of :meth:`Campaign.write_run` (``name`` included)."""
        if isinstance(fields, RunWrite):
            return fields
        return cls(**dict(fields))

    def given(self) -> dict[str, Any]:
        """Return the parts given (name -> value)."""
        parts = {"targets": self.targets, "poses": self.poses, "commands": self.commands,
                 "errors": self.errors, "truth": self.truth}
        return {k: v for k, v in parts.items() if v is not None}


class Campaign:
    """A campaign: the path of its index (or single) file (layout: docs/hdf5-layout.md).

    Constructing one does no I/O. Reading opens the file once and keeps its listing
    (metadata, runs, parts) for as long as the file is unchanged (checked with ``stat``),
    so a command that asks several questions opens it once. Writes stage their part files
    and commit them with a new index under the campaign's write lock; a campaign in the
    single-file layout (schema_version 1) is read only (``metro campaign upgrade``).

    Parameters
    ----------
    path : str or Path
        The campaign file (``campaign.h5``; its run files lie in ``campaign.h5.d/``).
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
        # the index as the file system has it: a symlinked campaign keeps its run folder beside
        # the real index (where the index's relative links point)
        self._index = Path(os.path.realpath(self.path))
        self.compression = compression
        self._cache: tuple[tuple[int, ...], IndexModel] | None = None

    def __repr__(self) -> str:
        return f"Campaign({str(self.path)!r})"

    # ------------------------------------------------------------------ files
    @contextlib.contextmanager
    def _open(self) -> Iterator[h5py.File]:
        import h5py

        if not self.path.exists():
            raise CampaignError(f"{self.path}: no such campaign file")
        try:
            handle = h5py.File(self._index, "r")
        except OSError as exc:
            raise CampaignError(f"{self.path}: not an HDF5 campaign file ({exc})") from None
        with handle:
            version = self._check_schema(handle)
            key = _stat_key(os.fstat(handle.id.get_vfd_handle()))
            if self._cache is None or self._cache[0] != key:
                self._cache = (key, read_model(handle, version))
            if self._cache[1].files and not store_folder(self._index).is_dir():
                # the index was copied without its data (h5py would say only "can't open file")
                raise CampaignError(f"{self.path}: its run data folder {store_folder(self.path).name}/ is "
                                    "missing: a campaign is this index file and that folder beside it (copy "
                                    "both, or make one self-contained file with metro campaign pack)")
            yield handle

    def _check_schema(self, handle: h5py.File) -> int:
        schema = _decode_attr(handle.attrs.get("schema", ""))
        if schema != SCHEMA:
            raise CampaignError(f"{self.path}: not a metro campaign (root attribute schema={schema!r}, "
                                f"expected {SCHEMA!r})")
        version = _decode_attr(handle.attrs.get("schema_version"))
        if version not in SCHEMA_VERSIONS:
            raise CampaignError(f"{self.path}: unknown campaign schema_version {version!r}; this metro "
                                f"reads versions {', '.join(map(str, SCHEMA_VERSIONS))}")
        return int(version)

    def _model(self) -> IndexModel:
        """Return the listing of the file: the cached one while the file is unchanged, else read anew."""
        if self._cache is not None:
            try:
                if _stat_key(os.stat(self._index)) == self._cache[0]:
                    return self._cache[1]
            except FileNotFoundError:
                pass
        with self._open():
            pass
        assert self._cache is not None
        return self._cache[1]

    @property
    def schema_version(self) -> int:
        """Layout of the file: 1 single file, 2 index with one file per run part."""
        return self._model().version

    def _commit(self, stage: Staging | None, change: Callable[[IndexModel], None],
                check: Callable[[Campaign], None] | None = None, *,
                create: Mapping[str, Any] | None = None, new: bool = False) -> None:
        """Apply ``change`` to the index and publish the staged files, under the write lock.

        Parameters
        ----------
        stage : Staging or None
            Part files written for this change (discarded if the commit fails).
        change : callable
            Receives a copy of the current index model and edits it.
        check : callable, optional
            Receives this campaign (its listing current, under the lock) and raises to refuse.
        create : mapping, optional
            Metadata of the campaign to create when none exists yet.
        new : bool
            Start from an empty index with ``create`` as metadata, whatever exists.
        """
        from ._lock import campaign_write_lock

        try:
            if stage is not None:
                stage.finish()  # the part files on the disk and hashed before the lock is taken
            with campaign_write_lock(self.path):
                fresh = create is not None and (new or not self.path.exists())
                if fresh:
                    model = new_index_model({str(k): _encode_attr(v) for k, v in (create or {}).items()})
                else:
                    current = self._model()
                    if current.version != 2:
                        raise CampaignError(
                            f"{self.path}: a single-file campaign (schema_version {current.version}): metro "
                            f"reads it as is; convert it with 'metro campaign upgrade {self.path}' before "
                            "adding to it")
                    model = current.copy()
                if check is not None and (new or not fresh):  # a campaign created here holds nothing to check
                    check(self)
                before = set(model.files)
                change(model)
                folders = stage.folders() if stage is not None else set()
                # Ctrl-C waits for the end of the commit: once the new index is in place the
                # staged files it names are the campaign's, never removed as a failed write's
                with interrupts_deferred():
                    if stage is not None:
                        stage.publish()
                        for staged in stage.files:
                            model.links[staged.campaign_path] = staged.relative
                            model.files[staged.relative] = staged.record
                    model.refresh()
                    write_index(self.path, model)
                    if stage is not None:
                        stage.files.clear()
                self._cache = (_stat_key(os.stat(self._index)), model)
                for relative in before - set(model.files):  # replaced or deleted: no index names them
                    with contextlib.suppress(FileNotFoundError):
                        (self._index.parent / relative).unlink()
                if fresh:
                    remove_unnamed(self._index, model)  # the files of an overwritten campaign
                elif folders:
                    remove_unnamed(self._index, model, folders)
        except BaseException:
            if stage is not None:
                stage.discard()
            raise

    @classmethod
    def create(cls, path: str | Path, metadata: Mapping[str, Any] | None = None, *,
               overwrite: bool = False, runs: Sequence[Mapping[str, Any] | RunWrite] = (),
               compression: str = "auto") -> Campaign:
        """Create a new campaign (index and run folder), empty or with its first runs.

        Parameters
        ----------
        path : str or Path
            Destination; refused if it exists unless ``overwrite``.
        metadata : mapping, optional
            ``/metadata`` attributes: ``campaign``, ``operator``, ``lab``, ``instrument``,
            ``uncertainty_assumption`` (dict), ``robot_toml``, ``layout_toml``, or others.
        overwrite : bool
            Replace an existing campaign (its run files are removed).
        runs : sequence of RunWrite or mapping
            Runs written into the new campaign, as in :meth:`write_runs` (one commit).
        compression : {"auto", "gzip", "none"}
            HDF5 filter of those runs' series (and of the returned :class:`Campaign`).

        Returns
        -------
        Campaign
        """
        path = Path(path)
        if path.exists() and not overwrite:
            raise CampaignError(f"{path}: campaign already exists")
        store = cls(path, compression=compression)
        writes = [RunWrite.from_mapping(run) for run in runs]

        def refuse_existing(_store: Campaign) -> None:
            if path.exists() and not overwrite:  # created by another process meanwhile
                raise CampaignError(f"{path}: campaign already exists")

        with staging(store._index, path) as stage:
            changes = store._stage_runs(stage, writes)

            def change(model: IndexModel) -> None:
                for run_change in changes:
                    run_change(model)

            store._commit(stage, change, refuse_existing, create=dict(metadata or {}), new=True)
        return store

    # ------------------------------------------------------------------ reading
    def exists(self) -> bool:
        """Return True when the file exists (its schema is checked by the other methods)."""
        return self.path.exists()

    def root_attrs(self) -> dict[str, Any]:
        """Root attributes: ``schema``, ``schema_version``, ``creator``, ``created_utc``."""
        return decoded(self._model().root)

    def metadata(self) -> dict[str, Any]:
        """Return the ``/metadata`` attributes (JSON values decoded)."""
        return decoded(self._model().metadata)

    def run_names(self) -> list[str]:
        """Names of the stored runs, sorted."""
        return sorted(self._model().runs)

    def has_run(self, name: str) -> bool:
        """Return True when a run of that name is stored."""
        return name in self._model().runs

    def run_parts(self, name: str) -> list[str]:
        """Parts stored for a run (subset of :data:`RUN_PARTS`)."""
        model = self._model()
        if name not in model.runs:
            self._no_run(model, name)
        return [p for p in RUN_PARTS if p in model.parts.get(name, [])]

    def run_attrs(self, name: str) -> dict[str, Any]:
        """Attributes of a run (JSON values decoded), from the index alone."""
        model = self._model()
        if name not in model.runs:
            self._no_run(model, name)
        return decoded(model.runs[name])

    def group_paths(self) -> set[str]:
        """Paths (no leading '/') of the campaign's groups down to the run parts and step groups.

        Groups inside a part or step group (written by :meth:`write_group` with nested
        names) are not listed in the index layout.
        """
        model = self._model()
        paths: set[str] = {"metadata", "runs", *(f"runs/{name}" for name in model.runs)}
        for key in [*model.links, *model.groups]:
            segments = key.strip("/").split("/")
            paths.update("/".join(segments[:i]) for i in range(1, len(segments) + 1))
        if model.version == 1:
            import h5py

            with self._open() as handle:
                handle.visititems(lambda name, obj: paths.add(name) if isinstance(obj, h5py.Group) else None)
        return paths

    def _no_run(self, model: IndexModel, name: str) -> None:
        known = ", ".join(sorted(model.runs))
        raise CampaignError(f"{self.path}: no run {name!r} (runs: {known or 'none'})")

    def _run_group(self, handle: h5py.File, name: str) -> h5py.Group:
        if "runs" not in handle or name not in handle["runs"]:
            self._no_run(self._model(), name)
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
                kwargs["targets"] = read_targets(group["targets"], self.path)
            if "poses" in wanted and "poses" in group:
                try:
                    kwargs["poses"] = read_poses(group["poses"], self.path)
                except (ValueError, TypeError, IndexError) as exc:  # datasets of the wrong shape
                    raise CampaignError(f"{self.path}: run {name!r}: poses: malformed ({exc})") from None
            for part in ("commands", "truth"):
                if part in wanted and part in group:
                    kwargs[part] = read_trajectory(group[part], part, self.path)
            if "errors" in wanted and "errors" in group:
                kwargs["errors"] = read_errors(group["errors"], self.path)
            if "predictions" in wanted and "predictions" in group:
                kwargs["predictions"], kwargs["prediction_attrs"] = read_predictions(group["predictions"],
                                                                                     self.path)
        return RunData(**kwargs)

    def read_group(self, path_in_file: str) -> GroupData:
        """Read a group written by :meth:`write_group` (datasets, units, attributes)."""
        from ._hdf5 import walk

        with self._open() as handle:
            if path_in_file not in handle:
                raise CampaignError(f"{self.path}: no group {path_in_file!r}")
            group = handle[path_in_file]
            datasets: dict[str, np.ndarray] = {}
            units: dict[str, str] = {}
            for name, obj in walk(group):
                if hasattr(obj, "keys"):
                    continue
                if "unit" not in obj.attrs:
                    raise CampaignError(f"{self.path}: dataset {obj.name} has no unit attribute")
                values = obj[...]
                datasets[name] = _decode_strings(values) if values.dtype.kind == "S" else values
                units[name] = str(_decode_attr(obj.attrs["unit"]))
            return GroupData(datasets=datasets, units=units, attrs=_attrs(group))

    def describe(self) -> dict[str, Any]:
        """Summarise the campaign (shapes, counts and attributes; no bulk data read).

        Returns
        -------
        dict
            ``file``, ``size_bytes`` (index and run files), ``run_files``, ``root``,
            ``metadata`` (stored TOML texts replaced by a note), ``runs`` (name -> parts,
            counts, key attributes), ``groups`` (other top-level groups such as ``/models``) and
            ``refinement`` (desired trajectory -> its refinement steps as dicts,
            :func:`metrology.refinement_history`), all from one open of the file.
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
            model = self._model()
            size = self.path.stat().st_size + sum(r.size_bytes for r in model.files.values())
            from ._refinement import history_in  # (it imports this module)

            refinement = {name: [step.as_dict() for step in steps]
                          for name, steps in history_in(handle).items()}
            return {"file": str(self.path), "size_bytes": size, "run_files": len(model.files),
                    "root": _attrs(handle), "metadata": meta, "runs": runs, "groups": list(model.top),
                    "refinement": refinement}

    def copy_to(self, destination: str | Path) -> Campaign:
        """Copy the campaign - index and run files - to a new path (a plain file copy would lose the runs).

        The copy's links name its own run folder (``<destination>.d``). The source's
        write lock is held while copying, so the copy is one consistent state.

        Parameters
        ----------
        destination : str or Path
            The new campaign file; refused if it exists.

        Returns
        -------
        Campaign
        """
        import shutil

        from ._lock import campaign_write_lock
        from ._store import store_folder

        destination = Path(destination)
        if destination.exists():
            raise CampaignError(f"{destination}: already exists")
        with campaign_write_lock(self.path):
            model = self._model()
            if model.version == 1:
                shutil.copyfile(self.path, destination)
                return Campaign(destination, compression=self.compression)
            folder = store_folder(destination)
            renamed = {rel: f"{folder.name}/{rel.split('/', 1)[1]}" for rel in model.files}
            try:
                for old, new in renamed.items():
                    target = destination.parent / new
                    target.parent.mkdir(parents=True, exist_ok=True)
                    shutil.copyfile(self._index.parent / old, target)
                copied = model.copy()
                copied.links = {path: renamed.get(rel, rel) for path, rel in model.links.items()}
                copied.files = {renamed[rel]: record for rel, record in model.files.items()}
                write_index(destination, copied)
            except BaseException:
                shutil.rmtree(folder, ignore_errors=True)
                raise
        return Campaign(destination, compression=self.compression)

    # ------------------------------------------------------------------ writing
    def update_metadata(self, updates: Mapping[str, Any]) -> None:
        """Set ``/metadata`` attributes (others kept): a new index, no run file written."""
        def change(model: IndexModel) -> None:
            for key, value in updates.items():
                model.metadata[str(key)] = _encode_attr(value)

        self._commit(None, change)

    def update_run_attrs(self, name: str, attrs: Mapping[str, Any]) -> None:
        """Set attributes of a stored run (others kept): a new index, no run file written."""
        def check(store: Campaign) -> None:
            if not store.has_run(name):
                self._no_run(store._model(), name)

        def change(model: IndexModel) -> None:
            for key, value in attrs.items():
                model.runs[name][str(key)] = _encode_attr(value)

        self._commit(None, change, check)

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
        check: Callable[[Campaign], None] | None = None,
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
        check : callable, optional
            As in :meth:`write_runs`.
        """
        self.write_runs([RunWrite(name=name, targets=targets, poses=poses, commands=commands, errors=errors,
                                  truth=truth, provenance=provenance, attrs=attrs, replace=replace)],
                        check=check)

    def write_runs(self, runs: Sequence[RunWrite | Mapping[str, Any] | Callable[[], RunWrite]], *,
                   check: Callable[[Campaign], None] | None = None,
                   create: Mapping[str, Any] | None = None,
                   metadata_defaults: Mapping[str, Any] | None = None) -> None:
        """Write several runs in one commit: each run's parts go to their own files.

        The part files are written first, without the lock, so several processes write
        their runs at the same time; only the index update takes the campaign's write lock.
        They are written by one worker thread, in order (HDF5 and its filters release the
        GIL), so the caller goes on meanwhile.

        Parameters
        ----------
        runs : sequence of RunWrite, mapping or callable
            Each a :class:`RunWrite`, or a mapping of the keyword arguments of
            :meth:`write_run` with the run name under ``"name"``, or a callable that
            returns a RunWrite: it is called in this thread while the parts of the runs
            before it are being written (``ingest --pose`` derives the poses while the
            targets are written; a later entry of the same run, not ``replace``, adds parts
            and attributes). A callable that raises leaves the campaign unchanged.
        check : callable, optional
            Called with this campaign under the lock, before the commit (its listing is
            then current): raise to refuse the write (its files are removed).
        create : mapping, optional
            Metadata of a new campaign, created with these runs when none exists yet.
        metadata_defaults : mapping, optional
            Metadata attributes set only where the campaign has none (or an empty one).
        """
        if not runs:
            return
        if create is None:
            self._model()  # no such campaign, or not one: refused before anything is written
        with staging(self._index, self.path) as stage:
            changes = self._stage_runs(stage, runs)

            def change(model: IndexModel) -> None:
                for key, value in (metadata_defaults or {}).items():
                    if not _decode_attr(model.metadata.get(str(key))):
                        model.metadata[str(key)] = _encode_attr(value)
                for run_change in changes:
                    run_change(model)

            self._commit(stage, change, check, create=create)

    def _stage_runs(self, stage: Staging,
                    runs: Sequence[RunWrite | Mapping[str, Any] | Callable[[], RunWrite]],
                    ) -> list[Callable[[IndexModel], None]]:
        """Write the runs' part files on one worker thread, in order; return the changes of the index.

        A callable entry is called here while the writer writes the parts before it. On a
        failure or Ctrl-C the writer finishes the file it is writing (no later one; a second
        Ctrl-C waits for it too), so that the caller's staging then discards every file.
        """
        changes: list[Callable[[IndexModel], None]] = []
        staged: list[Future[StagedFile]] = []
        writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="metro-write")
        try:
            for run in runs:
                write = RunWrite.from_mapping(run() if callable(run) else run)
                changes.append(self._stage_run(stage, write, writer, staged))
            for future in staged:
                future.result()  # the first failure, as the file's own write raised it
        except BaseException:
            with interrupts_deferred():
                writer.shutdown(cancel_futures=True)
            raise
        finally:
            writer.shutdown()
        return changes

    def _stage_run(self, stage: Staging, write: RunWrite, writer: ThreadPoolExecutor,
                   staged: list[Future[StagedFile]]) -> Callable[[IndexModel], None]:
        """Submit a run's part files to ``writer`` (futures into ``staged``); return the index change."""
        name = _check_run_name(write.name)
        compression = self.compression
        run_path = f"/runs/{name}"
        given = write.given()
        writers: dict[str, Callable[[h5py.Group], None]] = {
            "targets": lambda group: write_targets(group, write.targets, compression),
            "poses": lambda group: write_poses(group, write.poses, compression),
            "commands": lambda group: write_trajectory(group, write.commands, compression),
            "errors": lambda group: write_errors(group, write.errors, compression),
            "truth": lambda group: write_trajectory(group, write.truth, compression),
        }
        with interrupts_deferred():  # (a Ctrl-C inside submit could lose the writer thread: never waited for)
            staged += [writer.submit(stage.add, f"{run_path}/{part}", writers[part]) for part in given]
        provenance = write.provenance() if callable(write.provenance) else write.provenance

        def change(model: IndexModel) -> None:
            if write.replace:
                model.drop(run_path)
            else:
                for part in given:
                    model.drop(f"{run_path}/{part}")
                if "errors" in given and "poses" not in given:
                    model.drop(f"{run_path}/predictions")  # predictions refer to the old error series
            run_attrs = model.runs.setdefault(name, {})
            for key, value in (write.attrs or {}).items():
                run_attrs[str(key)] = _encode_attr(value)
            if provenance is not None:
                run_attrs["provenance"] = _encode_attr(dict(provenance))

        return change

    def delete_run(self, name: str) -> None:
        """Remove a run (all its parts): a new index without it; its files are removed."""
        self.delete([f"/runs/{name}"])

    def delete(self, paths: Sequence[str]) -> None:
        """Remove objects: runs (``/runs/r``), run parts, predictions or step groups.

        Parameters
        ----------
        paths : sequence of str
            Campaign paths; each must be a run, or an object the index names (or a group of them).
        """
        wanted = ["/" + str(p).strip("/") for p in paths]

        def check(store: Campaign) -> None:
            model = store._model()
            for path in wanted:
                segments = path.strip("/").split("/")
                if len(segments) == 2 and segments[0] == "runs":
                    if segments[1] not in model.runs:
                        raise CampaignError(f"{self.path}: no run {segments[1]!r} to delete")
                elif model.link_above(path) is not None:
                    raise CampaignError(f"{self.path}: {path} lies inside {model.link_above(path)}: "
                                        "delete that group instead")
                elif not any(k == path or k.startswith(path + "/") for k in [*model.links, *model.groups]):
                    raise CampaignError(f"{self.path}: nothing stored at {path}")

        def change(model: IndexModel) -> None:
            for path in wanted:
                model.drop(path)

        self._commit(None, change, check)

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
        values = {"created_utc": utc_timestamp(), **dict(attrs or {})}
        path = f"/runs/{run}/predictions/{model}"

        def check(store: Campaign) -> None:
            if not store.has_run(run):
                raise CampaignError(f"{self.path}: no run {run!r} to attach predictions to")

        with staging(self._index, self.path) as stage:
            stage.add(path, lambda group: write_prediction(group, error, values, self.compression))
            self._commit(stage, lambda index: index.drop(path), check)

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
        if path_in_file == "/" or any(path_in_file == r or path_in_file.startswith(r + "/")
                                      for r in _RESERVED_GROUPS):
            raise CampaignError(f"write_group: {path_in_file!r} is reserved")
        prepared: dict[str, tuple[np.ndarray, str]] = {}
        for key, item in datasets.items():
            if not (isinstance(item, tuple) and len(item) == 2 and isinstance(item[1], str)):
                raise CampaignError(f"write_group {path_in_file}: dataset {key!r} must be (values, unit)")
            prepared[key] = (np.asarray(item[0]), item[1])

        def fill(group: h5py.Group) -> None:
            for key, value in (attrs or {}).items():
                group.attrs[str(key)] = _encode_attr(value)
            for key, (values, unit) in prepared.items():
                parent, _, leaf = key.rpartition("/")
                _put(group.require_group(parent) if parent else group, leaf, values, unit, self.compression)

        def check(store: Campaign) -> None:
            above = store._model().link_above(path_in_file)
            if above is not None:
                raise CampaignError(f"write_group: {path_in_file} lies inside the group {above} "
                                    "(write that group whole)")

        with staging(self._index, self.path) as stage:
            stage.add(path_in_file, fill)
            self._commit(stage, lambda index: index.drop(path_in_file), check)


def walk_campaign(handle: h5py.File) -> Iterator[tuple[str, Any]]:
    """Yield ``(path, object)`` for every group and dataset of an open campaign file.

    The index's external links are followed into the run files; the index's own file
    table (``/index``, bookkeeping of the store) is left out.

    Parameters
    ----------
    handle : h5py.File
        A campaign opened with h5py (either layout).
    """
    from ._hdf5 import walk
    from ._store import INDEX_GROUP

    indexed = _decode_attr(handle.attrs.get("schema_version")) == 2
    for key in handle:
        if indexed and key == INDEX_GROUP:
            continue
        obj = handle[key]
        yield key, obj
        if hasattr(obj, "keys"):
            yield from walk(obj, key + "/")
