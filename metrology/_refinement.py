"""Iterative-learning lineage stored in a campaign: ``/refinement/<desired>/iteration_<k>``.

Written by ``workflows.refine_run`` (``metro refine``, ``metro campaign run``);
read here for ``metro info`` and the reports.  Layout (docs/hdf5-layout.md)::

    /refinement/<desired>/iteration_<k>/   k = iteration of the command computed (>= 1)
        time_s (N,) s, commanded (N, 6) pose units   the refined command
        error (N, 6) pose units                      desired - measured of the source run
        attrs: iteration, source_run, source_iteration (= k - 1), desired_file,
               desired_sha256, source_command_sha256, command_sha256, status,
               diverging, summary (json: models.RefinementResult.summary()), created_utc,
               software_version
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ._campaign import Campaign
from ._hdf5 import _attrs

if TYPE_CHECKING:
    import h5py

REFINEMENT_GROUP = "/refinement"


@dataclass(frozen=True)
class RefinementStep:
    """One measured iteration of a desired trajectory and the command computed from it.

    Attributes
    ----------
    desired : str
        Name of the desired trajectory (the group under ``/refinement``).
    measured_iteration : int
        Iteration the source run executed (0: the desired trajectory itself).
    run : str
        The measured run.
    next_iteration : int
        Iteration of the command computed from it (``measured_iteration + 1``).
    rms_position_mm, mean_position_mm, max_position_mm : float
        Measured tracking error of the run against the desired trajectory.
    noise_floor_mm : float or None
        RMS measurement noise of the position.
    status : str
        ``first``, ``converging``, ``at noise floor``, ``stalled`` or ``diverging``.
    diverging : bool
    ratio : float or None
        RMS relative to the iteration before.
    gain : float
    command_sha256 : str
        Fingerprint of the command computed.
    """

    desired: str
    measured_iteration: int
    run: str
    next_iteration: int
    rms_position_mm: float
    mean_position_mm: float
    max_position_mm: float
    noise_floor_mm: float | None
    status: str
    diverging: bool
    ratio: float | None
    gain: float
    command_sha256: str

    def as_dict(self) -> dict:
        """JSON-serialisable form."""
        return dict(self.__dict__)


def refinement_history(campaign: str | os.PathLike[str] | Campaign) -> dict[str, list[RefinementStep]]:
    """Return the iteration history of every refined desired trajectory in a campaign.

    Parameters
    ----------
    campaign : str, Path or Campaign

    Returns
    -------
    dict of str to list of RefinementStep
        Desired-trajectory name to its steps, ordered by iteration (empty when the
        campaign holds no refinement).
    """
    camp = campaign if isinstance(campaign, Campaign) else Campaign(campaign)
    with camp._open() as handle:  # same package: the store's reader, opened once
        return history_in(handle)


def history_in(handle: h5py.File) -> dict[str, list[RefinementStep]]:
    """Return the refinement history of an open campaign file (what :func:`refinement_history` reads).

    Parameters
    ----------
    handle : h5py.File
        The campaign, open for reading.

    Returns
    -------
    dict of str to list of RefinementStep
    """
    if REFINEMENT_GROUP not in handle:
        return {}
    root = handle[REFINEMENT_GROUP]
    out: dict[str, list[RefinementStep]] = {}
    for desired in sorted(root):
        if not hasattr(root[desired], "keys"):
            continue
        steps = []
        for group in sorted(k for k in root[desired] if k.startswith("iteration_")):
            attrs = _attrs(root[desired][group])
            summary = attrs.get("summary") or {}
            measured = summary.get("measured") or {}
            steps.append(RefinementStep(
                desired=desired, measured_iteration=int(attrs.get("source_iteration", 0)),
                run=str(attrs.get("source_run", "")), next_iteration=int(attrs.get("iteration", 0)),
                rms_position_mm=float(measured.get("rms_position_mm", float("nan"))),
                mean_position_mm=float(measured.get("mean_position_mm", float("nan"))),
                max_position_mm=float(measured.get("max_position_mm", float("nan"))),
                noise_floor_mm=measured.get("noise_floor_mm"), status=str(attrs.get("status", "")),
                diverging=bool(attrs.get("diverging", False)), ratio=summary.get("ratio"),
                gain=float(summary.get("gain", float("nan"))),
                command_sha256=str(attrs.get("command_sha256", ""))))
        out[desired] = sorted(steps, key=lambda s: (s.next_iteration, s.run))
    return out
