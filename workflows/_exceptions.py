"""Domain errors of the workflow layer (each derives from the error of the package it stands for)."""

from __future__ import annotations

from metro.metrology import CampaignError


class _RunConflict(CampaignError):
    """A run already holds what the call would write, and replacing it was not asked for.

    The message says so in the lab's words; a command line adds how to ask for it.

    Parameters
    ----------
    campaign : str
        The campaign file, as shown in the message.
    run : str
        The run.
    """

    #: what the run already has, in the message (``{campaign}: run {run!r} <holds>``)
    holds = ""

    def __init__(self, campaign: str, run: str) -> None:
        super().__init__(f"{campaign}: run {run!r} {self.holds}")
        self.campaign = campaign
        self.run = run

    def __reduce__(self) -> tuple:
        return (type(self), (self.campaign, self.run))


class PosesExistError(_RunConflict):
    """A run already holds poses, and deriving them again (replacing them) was not asked for."""

    holds = "already has poses"


class RunExistsError(_RunConflict):
    """A run of that name is already in the campaign, and replacing it was not asked for."""

    holds = "already exists"
