"""The state of one campaign run shared by its steps: output names, locks, records, progress, timing."""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from metro.core import file_sha256

from ._exceptions import BatchError
from ._manifest import Manifest
from ._results import StepOutcome
from ._state import StepState

CAMPAIGN_FILE = "campaign.h5"
MODEL_FILE = "model.pt"
RESIDUAL_MODEL_FILE = "model_residual.pt"
CALIBRATED_FILE = "calibrated_robot.toml"
SUMMARY_FILE = "summary.json"
# Bump when a step's recipe changes in a way its inputs do not show.
_RECIPE = {"metadata": 1, "ingest": 2, "pose": 2, "calibrate": 1, "train": 1, "evaluate": 1,
           "compensate": 1, "refine": 1, "report": 2, "train residual": 1}


@contextlib.contextmanager
def _locked(out_dir: Path) -> Iterator[None]:
    out_dir.mkdir(parents=True, exist_ok=True)
    with (out_dir / ".lock").open("w") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise BatchError(f"{out_dir}: another `metro campaign run` is writing this folder") from None
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _remove_stale_temporaries(out_dir: Path) -> None:
    # A process killed inside atomic_path leaves its temporary sibling behind: only those
    # (named by atomic_path, their process gone) are removed, never anyone else's files.
    from metro.core import remove_stale_temporaries

    for folder in (out_dir, out_dir / "reports", out_dir / "compensated"):
        remove_stale_temporaries(folder, folder=True)


class _Progress:
    """A tqdm bar per step on stderr (silent when ``enabled`` is false)."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled

    def bar(self, desc: str, total: int, unit: str = "run") -> Any:
        from tqdm import tqdm

        # disable=None turns the bars off when stderr is no terminal (batch logs stay clean)
        return tqdm(total=total, desc=f"{desc:<12}", unit=unit, disable=None if self.enabled else True,
                    file=sys.stderr, leave=True, dynamic_ncols=True)


@dataclass
class _Context:
    manifest: Manifest
    out_dir: Path
    state: StepState
    force: bool
    progress: _Progress
    file_hashes: dict[Path, str] = field(default_factory=dict)
    run_hash: dict[tuple[str, str], str] = field(default_factory=dict)
    run_info: dict[str, dict[str, Any]] = field(default_factory=dict)
    run_failure: dict[str, str] = field(default_factory=dict)
    outcomes: list[StepOutcome] = field(default_factory=list)
    step: str = "the campaign metadata"  # the step in progress (the interrupt line names it)

    @property
    def campaign_path(self) -> Path:
        return self.out_dir / CAMPAIGN_FILE

    def file_hash(self, path: Path | None) -> str | None:
        if path is None:
            return None
        if path not in self.file_hashes:
            self.file_hashes[path] = file_sha256(path) if path.exists() else "missing"
        return self.file_hashes[path]

    def current(self, step: str, run: str | None, digest: str) -> dict[str, Any] | None:
        return None if self.force else self.state.current(step, run, digest)

    def planned(self, step: str) -> bool:
        return step in self.manifest.plan.steps

    def fail_run(self, run: str, step: str, reason: str) -> None:
        self.run_failure.setdefault(run, f"{step}: {reason}")


def _output_hashes(*paths: Path) -> dict[str, str]:
    """SHA-256 of a step's output files, recorded with the step (checked by :func:`_intact`)."""
    return {path.name: file_sha256(path) for path in paths if path.exists()}


def _intact(record: dict[str, Any] | None, *paths: Path) -> bool:
    """Tell whether a current step record's output files exist with the SHA-256 recorded at write.

    A truncated or edited output is not up to date, however current its record.
    """
    if not record or not all(path.exists() for path in paths):
        return False
    hashes = record.get("outputs")
    return hashes is not None and all(hashes.get(path.name) == file_sha256(path) for path in paths)


def _stored_groups(campaign_path: Path) -> set[str]:
    """Every group path of the campaign (to check that recorded outputs still exist)."""
    from metro import metrology

    if not campaign_path.exists():
        return set()
    return metrology.Campaign(campaign_path).group_paths()


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    message = text[0] if text else ""
    from metro.core import MetroError

    if isinstance(exc, MetroError | OSError):
        return message or type(exc).__name__
    return f"{type(exc).__name__}: {message}" if message else type(exc).__name__



#: what a step's items are called in the interrupt line
_ITEM_UNITS = {"ingest": "run", "pose": "run", "evaluate": "run", "compensate": "command",
               "refine": "iteration"}


def _count(n: int, unit: str) -> str:
    return f"{n} {unit}" + ("" if n == 1 else "s")


def _kept(ctx: _Context) -> tuple[str, ...]:
    """List what is stored and recorded when Ctrl-C ended the run: completed steps, measured runs."""
    kept: list[str] = []
    total = len(ctx.manifest.runs)
    outcomes = {o.step: o for o in ctx.outcomes}
    for outcome in ctx.outcomes:
        if outcome.status not in ("done", "up to date", "partial") or outcome.step == "prune":
            continue
        if outcome.step == "pose" and "ingest" in outcomes:
            continue  # said with ingest
        items = outcome.computed + outcome.skipped
        name = "ingest and pose" if outcome.step == "ingest" and "pose" in outcomes else outcome.step
        unit = _ITEM_UNITS.get(outcome.step)
        kept.append(f"{name} ({_count(items, unit)})" if unit else name)
    if ctx.step == "ingest and pose":
        runs = [r.name for r in ctx.manifest.runs if r.name in ctx.run_info]
        if runs:
            names = f" ({', '.join(runs)})" if len(runs) <= 5 else ""
            what = "ingest and pose" if ctx.planned("pose") else "ingest"
            kept.append(f"{what} of {len(runs)} of {_count(total, 'run')}{names}")
    return tuple(kept)


@contextlib.contextmanager
def _timed(ctx: _Context, step: str) -> Iterator[None]:
    """Name ``step`` as the one in progress; set ``wall_s`` on the first outcome it appends."""
    ctx.step = step
    first = len(ctx.outcomes)
    start = time.perf_counter()
    yield
    if len(ctx.outcomes) > first:
        ctx.outcomes[first] = dataclasses.replace(ctx.outcomes[first],
                                                  wall_s=round(time.perf_counter() - start, 3))


# --------------------------------------------------------------------- steps
def _blocked(ctx: _Context, step: str, needs: tuple[str, ...] = ()) -> str | None:
    """Return why ``step`` cannot run now (and record the outcome), or None."""
    if not ctx.planned(step):
        ctx.outcomes.append(StepOutcome(step, "not in plan"))
        return "not in plan"
    for need in needs:
        done = {o.step: o for o in ctx.outcomes}.get(need)
        if done is None or done.status in ("not in plan", "blocked", "failed"):
            why = f"needs step {need} ({done.status if done else 'not run'})"
            ctx.outcomes.append(StepOutcome(step, "blocked", why))
            return why
    return None
