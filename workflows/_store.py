"""Whole-campaign store commands: check the run files, pack into one file, upgrade the layout.

What ``metro campaign check | pack | upgrade`` do, for the CLI and scripts alike: the
store operations are :mod:`metrology` (:func:`metrology.check_campaign`,
:func:`metrology.pack_campaign`, :func:`metrology.upgrade_campaign`); this layer refuses
an output onto its input and reads the packed file back to count what it holds.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from metro import metrology
from metro.core import refuse_output_onto_input

Progress = Callable[[int, int, str], None]


@dataclass(frozen=True)
class PackResult:
    """What :func:`pack_campaign` wrote: the file, its runs and its size."""

    campaign: Path
    out: Path
    runs: int
    size_bytes: int


def check_campaign(campaign: str | os.PathLike[str],
                   progress: Progress | None = None) -> metrology.CheckResult:
    """Verify every run file of ``campaign`` against the hashes its index recorded.

    Parameters
    ----------
    campaign : path-like
    progress : callable, optional
        ``progress(done, total, what)`` after each file.

    Returns
    -------
    metrology.CheckResult
    """
    return metrology.check_campaign(campaign, progress)


def pack_campaign(campaign: str | os.PathLike[str], out: str | os.PathLike[str],
                  progress: Progress | None = None) -> PackResult:
    """Write ``campaign`` as one self-contained HDF5 file ``out`` (single-file layout).

    Parameters
    ----------
    campaign, out : path-like
    progress : callable, optional
        ``progress(done, total, what)`` after each run or group.

    Returns
    -------
    PackResult
    """
    refuse_output_onto_input(out, [campaign])
    written = metrology.pack_campaign(campaign, out, progress)
    runs = len(metrology.Campaign(written).run_names())
    return PackResult(Path(campaign), written, runs, written.stat().st_size)


def upgrade_campaign(campaign: str | os.PathLike[str],
                     progress: Progress | None = None) -> metrology.UpgradeResult:
    """Convert a single-file campaign into the index layout, in place (original kept until verified).

    Parameters
    ----------
    campaign : path-like
    progress : callable, optional
        ``progress(done, total, what)`` after each run file.

    Returns
    -------
    metrology.UpgradeResult
    """
    return metrology.upgrade_campaign(campaign, progress)
