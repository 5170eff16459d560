"""Export a stored run part as CSV; summarise a campaign file."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Literal

import numpy as np

from metro import metrology
from metro.core import POSE_COLUMNS, atomic_path
from metro.metrology import Campaign, CampaignError, MetrologyError

EXPORT_KINDS: tuple[str, ...] = ("poses", "targets", "errors")
#: the output names :func:`export_run` writes, per part: the suffix decides the format
EXPORT_SUFFIXES: dict[str, tuple[str, ...]] = {"poses": (".csv",), "errors": (".csv",),
                                               "targets": (".csv", ".tsv", ".c3d")}


def export_run(campaign: str | os.PathLike[str], run: str, what: Literal["poses", "targets", "errors"],
               out: str | os.PathLike[str]) -> Path:
    """Write one part of a run as CSV, or its targets in the format the output's name says (atomically).

    ``poses``: ``frame,time_s,x_mm,y_mm,z_mm,alpha_deg,beta_deg,gamma_deg`` then, when
    computed, ``U_x_mm ... U_gamma_deg`` (k = 2), then ``flags``. ``targets``: the
    canonical points CSV (``Frame,Time [s],Point ID,X [mm],...``), which the points
    reader reads back exactly; ``*.tsv`` a Qualisys TSV, ``*.c3d`` a C3D file. ``errors``:
    ``frame,time_s,valid``, then ``commanded_*``, ``measured_*``, ``error_*`` per DOF.

    Parameters
    ----------
    campaign : path-like
    run : str
    what : {"poses", "targets", "errors"}
    out : path-like
        Destination: ``*.csv``; for targets also ``*.tsv`` or ``*.c3d``
        (:data:`EXPORT_SUFFIXES`; another suffix is refused before anything is read).

    Returns
    -------
    Path
    """
    import pandas as pd

    if what not in EXPORT_KINDS:
        raise MetrologyError(f"export: --what must be one of {', '.join(EXPORT_KINDS)}, got {what!r}")
    suffix = Path(out).suffix.lower()
    if suffix not in EXPORT_SUFFIXES[what]:
        names = " or ".join(f"*{s}" for s in EXPORT_SUFFIXES[what])
        raise MetrologyError(f"{out}: the {what} are written as {names}, not "
                             f"{suffix or 'a name without a suffix'}; nothing was written")
    store = metrology.Campaign(campaign)
    data = store.read_run(run, parts=(what,))
    out = Path(out)
    where = f"{store.path}: run {run!r}"
    if what == "targets":
        if data.targets is None:
            raise CampaignError(f"{where} has no targets")
        writer = {".csv": metrology.write_points_csv, ".tsv": metrology.write_qualisys_tsv,
                  ".c3d": metrology.write_c3d}[suffix]
        return Path(writer(data.targets, out))
    if what == "poses":
        series = data.poses
        if series is None:
            raise CampaignError(f"{where} has no poses (run `metro pose` first)")
        columns: dict[str, np.ndarray] = {"frame": series.frame, "time_s": series.time_s}
        columns.update({name: series.poses[:, j] for j, name in enumerate(POSE_COLUMNS)})
        if series.expanded_uncertainty is not None:
            columns.update({f"U_{name}": series.expanded_uncertainty[:, j]
                            for j, name in enumerate(POSE_COLUMNS)})
        columns["flags"] = series.flags
    else:
        errors = data.errors
        if errors is None:
            raise CampaignError(f"{where} has no errors (ingest with --commands, then run `metro pose`)")
        frame = errors.frame if errors.frame is not None else np.arange(len(errors))
        columns = {"frame": frame, "time_s": errors.time_s, "valid": errors.valid.astype(int)}
        for prefix, values in (("commanded", errors.commanded), ("measured", errors.measured),
                               ("error", errors.error)):
            columns.update({f"{prefix}_{name}": values[:, j] for j, name in enumerate(POSE_COLUMNS)})
    table = pd.DataFrame(columns)
    with atomic_path(out) as tmp:
        table.to_csv(tmp, index=False, float_format="%.10g", na_rep="nan")
    return out


def campaign_info(campaign: str | os.PathLike[str]) -> dict[str, Any]:
    """Summary of a campaign for ``metro info`` (no bulk data read).

    Returns
    -------
    dict
        ``file``, ``root`` (schema, version, creator, created), ``metadata`` (stored
        TOML replaced by a note), ``runs`` (per run: parts, counts, key attributes).
    """
    return Campaign(campaign).describe()
