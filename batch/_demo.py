"""``metro demo``: the whole campaign pipeline on the shipped sample campaign."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from metro.kinematics import sample_data_dir

from ._exceptions import BatchError
from ._executors import LocalExecutor, default_jobs
from ._runner import CampaignResult, run_campaign

SAMPLE_MANIFEST = sample_data_dir() / "campaign" / "campaign.toml"


@dataclass(frozen=True)
class DemoResult:
    """The demo's campaign result and its wall time.

    Attributes
    ----------
    campaign : CampaignResult
    wall_s : float
        Seconds the demo took.
    """

    campaign: CampaignResult
    wall_s: float


def run_demo(out_dir: str | os.PathLike[str] = "out/demo", jobs: int | None = None,
             force: bool = False, progress: bool | Any = False,
             manifest: str | os.PathLike[str] | None = None) -> DemoResult:
    """Run the sample campaign (``sample_data/campaign/campaign.toml``) into ``out_dir``.

    Parameters
    ----------
    out_dir : path-like
        Output folder (default ``out/demo``).
    jobs : int, optional
        Worker processes for the per-run steps; default the number of cores.
    force : bool
        Redo every step.
    progress : bool or object with ``bar(desc, total, unit)``
        Progress on stderr (see :func:`run_campaign`).
    manifest : path-like, optional
        Another manifest to run instead of the sample campaign.

    Returns
    -------
    DemoResult
    """
    path = Path(manifest) if manifest is not None else SAMPLE_MANIFEST
    if not path.exists():
        raise BatchError(f"{path}: campaign manifest not found")
    start = time.perf_counter()
    executor = LocalExecutor(jobs=default_jobs() if jobs is None else jobs)
    result = run_campaign(path, out_dir, executor=executor, force=force, progress=progress)
    return DemoResult(campaign=result, wall_s=time.perf_counter() - start)
