"""The campaign package's domain error."""

from __future__ import annotations

from typing import Any

from metro.core import MetroError


class BatchError(MetroError):
    """A campaign manifest is invalid, or the campaign runner cannot proceed."""


class RunStepError(BatchError):
    """One run failed in one step; ``step`` names it (``ingest``, ``pose``).

    Parameters
    ----------
    step : str
        The step that failed.
    message : str
        One line naming the file, line or field at fault.
    """

    def __init__(self, step: str, message: str) -> None:
        super().__init__(message)
        self.step = step

    def __reduce__(self) -> tuple:
        # Exceptions travel back from worker processes by pickle.
        return (type(self), (self.step, str(self)))


class CampaignInterrupted(KeyboardInterrupt):
    """Ctrl-C ended :func:`run_campaign`: what the output folder keeps, for one honest line.

    Raised instead of the plain :class:`KeyboardInterrupt`, after every write in progress
    was abandoned (the outputs are atomic) and the step records match what is stored, so
    a rerun resumes where this one stopped.

    Parameters
    ----------
    out_dir : Path
        The campaign output folder.
    step : str
        The step that was running (``ingest and pose``, ``train`` ...).
    kept : tuple of str
        What is stored and up to date, in step order (``ingest and pose of 2 of 3 runs
        (a, b)``, ``train``); empty when nothing is yet.
    """

    def __init__(self, out_dir: Any, step: str, kept: tuple[str, ...]) -> None:
        super().__init__(out_dir, step, kept)
        self.out_dir = out_dir
        self.step = step
        self.kept = tuple(kept)

    def __str__(self) -> str:
        where = f"during {self.step}"
        if not self.kept:
            return f"{where}; no step or run was stored yet in {self.out_dir}"
        return f"{where}; stored in {self.out_dir}: {', '.join(self.kept)}"
