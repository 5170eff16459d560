"""Copy metro's shipped sample data to a folder of the user's (``metro sample-data``)."""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from metro.core import OutputError, atomic_directory
from metro.kinematics import sample_data_dir


@dataclass(frozen=True)
class SampleDataCopy:
    """What :func:`copy_sample_data` wrote.

    Attributes
    ----------
    folder : Path
        The destination folder.
    files : int
        Number of files copied.
    size_bytes : int
        Their total size in bytes.
    entries : tuple of str
        The top-level entries copied (``robots``, ``errors``, ``layouts``, ...), sorted.
    """

    folder: Path
    files: int
    size_bytes: int
    entries: tuple[str, ...]


def copy_sample_data(dest: str | os.PathLike[str]) -> SampleDataCopy:
    """Copy the sample robots, errors, layouts, specifications, exports and demo campaign.

    The shipped folder is read through :func:`metro.kinematics.sample_data_dir` (package
    data, so this works from a wheel as from a checkout). ``dest`` must not exist or be
    an empty folder; the copy lands in one step (complete or absent).

    Parameters
    ----------
    dest : path-like
        Destination folder, e.g. ``sample_data`` in the user's working folder (the
        README's tour then runs there as written).

    Returns
    -------
    SampleDataCopy

    Raises
    ------
    OutputError
        ``dest`` is a file or a folder that is not empty.
    """
    final = Path(dest)
    if final.exists() and (not final.is_dir() or any(final.iterdir())):
        kind = "folder is not empty" if final.is_dir() else "is a file"
        raise OutputError(f"{final}: {kind}; name a new folder for the sample data")
    source = sample_data_dir()
    entries = tuple(sorted(p.name for p in source.iterdir() if not p.name.startswith((".", "__"))))
    with atomic_directory(final) as staging:
        for name in entries:
            item = source / name
            if item.is_dir():
                shutil.copytree(item, staging / name,
                                ignore=shutil.ignore_patterns("__pycache__", ".*"))
            else:
                shutil.copy2(item, staging / name)
        copied = [p for p in staging.rglob("*") if p.is_file()]
        files, size = len(copied), sum(p.stat().st_size for p in copied)
    return SampleDataCopy(folder=final, files=files, size_bytes=size, entries=entries)
