"""The campaign package's domain error."""

from __future__ import annotations

from kinematics import MetroError


class CampaignError(MetroError):
    """A campaign manifest is invalid, or the campaign runner cannot proceed."""
