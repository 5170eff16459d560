"""Whole-campaign operations of the store: check against the recorded hashes, pack, upgrade.

``check`` reads every run file of an index campaign and compares its SHA-256 and size
with the index's file table; ``pack`` writes one self-contained single-file campaign
(schema_version 1, external links expanded) for archiving or sending; ``upgrade``
converts a single-file campaign into the index layout, keeping the original until the
new one reads back equal, object by object.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from metro.core import utc_timestamp

from ._campaign import Campaign, walk_campaign
from ._exceptions import CampaignError
from ._lock import campaign_write_lock
from ._store import INDEX_GROUP, fsync_path, leftovers, new_index_model, staging, verify_file, write_index

if TYPE_CHECKING:
    import h5py

#: progress callback: (items done, items in all, what was just done)
Progress = Callable[[int, int, str], None]


def _owner(path: str) -> str:
    """Return the object a campaign path is, for a message (``run 'r1' targets``)."""
    segments = path.strip("/").split("/")
    if segments[0] == "runs" and len(segments) >= 3:
        return f"run {segments[1]!r} {'/'.join(segments[2:])}"
    return path


@dataclass(frozen=True)
class CheckResult:
    """What :func:`check_campaign` found.

    Attributes
    ----------
    campaign : Path
    schema_version : int
    runs : int
        Runs in the campaign.
    files : int
        Run files verified (0 for a single-file campaign).
    problems : tuple of str
        One line per mismatch, naming the run (or group) and the file.
    leftovers : tuple of Path
        Files in the run folder that no index names (left by an interrupted write).
    """

    campaign: Path
    schema_version: int
    runs: int
    files: int
    problems: tuple[str, ...]
    leftovers: tuple[Path, ...] = ()

    @property
    def ok(self) -> bool:
        """True when every run file matches its record."""
        return not self.problems


def check_campaign(path: str | os.PathLike[str], progress: Progress | None = None) -> CheckResult:
    """Verify every run file of a campaign against the SHA-256 and size recorded in its index.

    A single-file campaign (no hashes recorded) has every dataset read instead.

    Parameters
    ----------
    path : path-like
        The campaign.
    progress : callable, optional
        ``progress(done, total, what)`` after each file.

    Returns
    -------
    CheckResult
    """
    store = Campaign(path)
    model = store._model()
    problems: list[str] = []
    if model.version == 1:
        with store._open() as handle:
            items = list(walk_campaign(handle))
            for done, (name, obj) in enumerate(items, 1):
                if not hasattr(obj, "keys"):
                    try:
                        obj[()]
                    except (OSError, ValueError) as exc:
                        problems.append(f"{store.path}: /{name}: unreadable ({exc})")
                if progress is not None:
                    progress(done, len(items), name)
        return CheckResult(store.path, 1, len(model.runs), 0, tuple(problems))
    links = sorted(model.links.items())
    for done, (object_path, relative) in enumerate(links, 1):
        record = model.files.get(relative)
        if record is None:
            problems.append(f"{_owner(object_path)}: {relative}: not in the index's file table")
        else:
            reason = verify_file(store._index, relative, record)
            if reason is not None:
                problems.append(f"{_owner(object_path)}: {reason}")
        if progress is not None:
            progress(done, len(links), relative)
    return CheckResult(store.path, 2, len(model.runs), len(links), tuple(problems),
                       tuple(leftovers(store._index, model)))


def pack_campaign(path: str | os.PathLike[str], out: str | os.PathLike[str],
                  progress: Progress | None = None) -> Path:
    """Write the campaign as one self-contained file (single-file layout, schema_version 1).

    The links of the index are expanded: the file holds every run's datasets and is read
    by metro and by plain h5py without the run folder. Filters, chunks and fill values
    are copied as they are.

    Parameters
    ----------
    path : path-like
        The campaign (either layout).
    out : path-like
        The packed file (written atomically).
    progress : callable, optional
        ``progress(done, total, what)`` after each run or group.

    Returns
    -------
    Path
    """
    import h5py

    from metro.core import atomic_path

    store = Campaign(path)
    store._model()
    with campaign_write_lock(store.path), h5py.File(store._index, "r") as src, atomic_path(out) as tmp, \
            h5py.File(tmp, "w") as dst:
        for key, value in src.attrs.items():
            dst.attrs[key] = value
        dst.attrs["schema_version"] = 1
        dst.attrs["packed_utc"] = utc_timestamp()
        runs = list(src["runs"]) if "runs" in src else []
        others = [k for k in src if k not in ("runs", INDEX_GROUP)]
        total, done = len(runs) + len(others), 0
        for key in others:
            src.copy(src[key], dst, name=key, expand_external=True)
            done += 1
            if progress is not None:
                progress(done, total, key)
        target = dst.create_group("runs")
        for name in runs:
            src.copy(src["runs"][name], target, name=name, expand_external=True)
            done += 1
            if progress is not None:
                progress(done, total, f"run {name}")
    return Path(out)


@dataclass(frozen=True)
class UpgradeResult:
    """What :func:`upgrade_campaign` did: runs and files written, the objects compared."""

    campaign: Path
    runs: int
    files: int
    objects_compared: int


def _units(group: h5py.Group, path: str) -> list[str]:
    """Return the highest groups below ``group`` that hold a dataset: one run file each."""
    import h5py

    if any(isinstance(group.get(k, getlink=False), h5py.Dataset) for k in group):
        return [path]
    found: list[str] = []
    for key in group:
        child = group[key]
        if isinstance(child, h5py.Group):
            found += _units(child, f"{path}/{key}")
    return found


def _fill_from(source: h5py.Group) -> Callable[[h5py.Group], None]:
    def fill(group: h5py.Group) -> None:
        for key, value in source.attrs.items():
            group.attrs[key] = value
        for key in source:
            source.copy(source[key], group, name=key)

    return fill


def _same_value(left: Any, right: Any) -> bool:
    a, b = np.asarray(left), np.asarray(right)
    if a.dtype != b.dtype or a.shape != b.shape:
        return False
    if a.dtype.kind == "f":
        return bool(np.array_equal(a, b, equal_nan=True))
    return bool(np.array_equal(a, b))


def _differences(original: h5py.File, upgraded: h5py.File) -> tuple[list[str], int]:
    """Return the objects, values and attributes that differ (the root's layout stamps aside)."""
    left = dict(walk_campaign(original))
    right = dict(walk_campaign(upgraded))
    out = [f"only in the original: /{k}" for k in left if k not in right]
    out += [f"only in the upgrade: /{k}" for k in right if k not in left]
    for name in (k for k in left if k in right):
        a, b = left[name], right[name]
        if set(a.attrs) != set(b.attrs) or any(not _same_value(a.attrs[k], b.attrs[k]) for k in a.attrs):
            out.append(f"attributes of /{name} differ")
        if not hasattr(a, "keys") and not _same_value(a[()], b[()]):
            out.append(f"values of /{name} differ")
    root = {k for k in original.attrs if k not in ("schema_version", "upgraded_utc")}
    if any(k not in upgraded.attrs or not _same_value(original.attrs[k], upgraded.attrs[k]) for k in root):
        out.append("root attributes differ")
    return out, len(left)


def upgrade_campaign(path: str | os.PathLike[str], progress: Progress | None = None) -> UpgradeResult:
    """Convert a single-file campaign (schema_version 1) into the index layout (2), in place.

    Refused while another process writes the campaign. The run files and the new index
    are written beside the original, which is replaced only after the new campaign reads
    back equal to it, object by object (values, units and every attribute).

    Parameters
    ----------
    path : path-like
        The campaign.
    progress : callable, optional
        ``progress(done, total, what)`` after each run file.

    Returns
    -------
    UpgradeResult

    Raises
    ------
    CampaignError
        Not a single-file campaign, or the new campaign differs from the original
        (nothing changed).
    CampaignBusyError
        Another process holds the campaign's write lock.
    """
    import h5py

    store = Campaign(path)
    index = store._index
    if store.path.is_file() and not h5py.is_hdf5(store.path):  # before the lock: no sidecar left
        raise CampaignError(f"{store.path}: not an HDF5 campaign file")
    with campaign_write_lock(store.path, wait=False):
        model = store._model()
        if model.version != 1:
            raise CampaignError(f"{store.path}: already in the index layout (schema_version {model.version})")
        upgraded = new_index_model({})
        upgraded.root = {**model.root, "schema_version": 2, "upgraded_utc": utc_timestamp()}
        upgraded.metadata = dict(model.metadata)
        upgraded.runs = {name: dict(attrs) for name, attrs in model.runs.items()}
        temporary = index.with_name(f".{index.name}.upgrade.{os.getpid()}.tmp")
        with staging(index, store.path) as stage, h5py.File(index, "r") as src:
            units: list[str] = []
            for name in model.runs:
                group = src["runs"][name]
                for part in group:
                    if part == "predictions":
                        units += [f"/runs/{name}/predictions/{m}" for m in group[part]]
                    else:
                        units.append(f"/runs/{name}/{part}")
            for key in model.top:
                units += _units(src[key], f"/{key}")
                below = [(f"{key}/{n}", o) for n, o in _walk_groups(src[key], key)]
                for sub, obj in [(key, src[key]), *below]:
                    if obj.attrs and f"/{sub}" not in units and not any(f"/{sub}".startswith(u + "/")
                                                                        for u in units):
                        upgraded.groups[f"/{sub}"] = dict(obj.attrs)
            for done, unit in enumerate(units, 1):
                stage.add(unit, _fill_from(src[unit]))
                if progress is not None:
                    progress(done, len(units), unit)
            stage.publish()
            for staged in stage.files:
                upgraded.links[staged.campaign_path] = staged.relative
                upgraded.files[staged.relative] = staged.record
            upgraded.refresh()
            try:
                write_index(temporary, upgraded)
                with h5py.File(temporary, "r") as new:
                    differences, compared = _differences(src, new)
                if differences:
                    raise CampaignError(f"{store.path}: the upgraded campaign differs from the original "
                                        f"({differences[0]}); nothing was changed")
            except BaseException:
                with contextlib.suppress(FileNotFoundError):
                    temporary.unlink()
                raise
        os.replace(temporary, index)
        fsync_path(index.parent, directory=True)
        store._cache = None
    return UpgradeResult(store.path, len(model.runs), len(units), compared)


def _walk_groups(group: h5py.Group, prefix: str) -> list[tuple[str, Any]]:
    import h5py

    found: list[tuple[str, Any]] = []
    for key in group:
        child = group[key]
        if isinstance(child, h5py.Group):
            found.append((key, child))
            found += [(f"{key}/{n}", o) for n, o in _walk_groups(child, f"{prefix}/{key}")]
    return found
