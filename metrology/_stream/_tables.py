"""A recording's spool as the parts of an ordinary run: a target table (mm) and body poses.

Names follow what a Motive CSV export of the same data calls them, so a recorded run and an
ingested export of the same take have the same target ids: labelled markers of a rigid body
``B`` are ``B:<marker name>`` (``B:Marker1``), unlabelled ones ``Unlabeled:<id>``.
"""

from __future__ import annotations

import dataclasses
import fnmatch
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .._exceptions import MetrologyError
from .._instrument_poses import InstrumentPoses
from .._io._table import TargetTable
from .._io._validate import build_table
from ._spool import SpoolContents

#: labelled-marker params bit: occluded (position not measured in this frame)
OCCLUDED = 0x01
#: length unit NatNet streams
METRES_TO_MM = 1000.0


def marker_namer(models: Mapping) -> Callable[[int], str]:
    """Return ``name(label)`` for NatNet labelled-marker ids (``model << 16 | marker``).

    Parameters
    ----------
    models : mapping
        ``{"bodies": {id: name}, "marker_sets": {name: [marker names]}}`` as the session stores it
        (NatNet), or with ``"marker_labels"``: the label is the index into that list (QTM).
    """
    bodies = {int(k): v for k, v in models.get("bodies", {}).items()}
    sets = models.get("marker_sets", {})
    labels = models.get("marker_labels")
    if labels is not None:  # QTM: the label is the index into its 3D labels
        return lambda label: labels[int(label)] if labels[int(label)] else f"Marker {int(label) + 1}"

    def name(label: int) -> str:
        model, marker = int(label) >> 16, int(label) & 0xFFFF
        if model == 0:
            return f"Unlabeled:{marker}"
        body = bodies.get(model, f"Model {model}")
        names = sets.get(body, ())
        return f"{body}:{names[marker - 1]}" if 1 <= marker <= len(names) else f"{body}:Marker{marker}"

    return name


def _format(contents: SpoolContents) -> str:
    return "qtm-rt" if str(contents.session.get("source", "")).startswith("qtm://") else "natnet"


def _instrument(contents: SpoolContents) -> str:
    server = contents.session.get("server", {})
    return f"{server.get('application', 'unknown')} ({contents.session.get('protocol', 'stream')})"


@dataclass(frozen=True)
class FrameIndex:
    """The recorded frames in order, duplicates dropped, with the gaps (dropped frames).

    Attributes
    ----------
    keep : numpy.ndarray (F,) int
        Rows of the spool kept, in frame order.
    frame : numpy.ndarray (F,) int
    time_s : numpy.ndarray (F,)
        Motive timestamps relative to the first kept frame.
    time_origin_s : float
        Motive timestamp of the first frame.
    gaps : list of [int, int]
        ``[first missing frame, number missing]`` per gap.
    n_dropped, n_duplicates : int
    """

    keep: np.ndarray
    frame: np.ndarray
    time_s: np.ndarray
    time_origin_s: float
    gaps: list[list[int]] = field(default_factory=list)
    n_dropped: int = 0
    n_duplicates: int = 0


def index_frames(contents: SpoolContents) -> FrameIndex:
    """Order the spool's frames, drop repeats (a frame received twice) and list the gaps."""
    if contents.frame.shape[0] == 0:
        raise MetrologyError(f"{contents.session.get('source', 'recording')}: no frame was received")
    frames, keep = np.unique(contents.frame, return_index=True)
    step = np.diff(frames)
    where = np.nonzero(step > 1)[0]
    gaps = [[int(frames[i] + 1), int(step[i] - 1)] for i in where]
    origin = float(contents.timestamp_s[keep[0]])
    return FrameIndex(
        keep=keep,
        frame=frames,
        time_s=contents.timestamp_s[keep] - origin,
        time_origin_s=origin,
        gaps=gaps,
        n_dropped=int((step[where] - 1).sum()),
        n_duplicates=int(contents.frame.shape[0] - frames.shape[0]),
    )


def _selected(names: np.ndarray, markers: Sequence[str] | None, bodies: Sequence[str] | None) -> np.ndarray:
    if not markers and not bodies:
        # as the Motive CSV reader: an unlabelled marker is no target unless asked for by name
        return np.array([not str(n).startswith("Unlabeled:") for n in names], dtype=bool)
    patterns = list(markers or ()) + [f"{b}:*" for b in bodies or ()]
    return np.array([any(fnmatch.fnmatchcase(n, p) for p in patterns) for n in names], dtype=bool)


def recorded_targets(
    contents: SpoolContents,
    index: FrameIndex,
    *,
    markers: Sequence[str] | None = None,
    bodies: Sequence[str] | None = None,
) -> TargetTable | None:
    """Return the recorded markers as a target table in mm (occluded ones missing).

    Parameters
    ----------
    contents : SpoolContents
    index : FrameIndex
    markers : sequence of str, optional
        Marker names or shell patterns (``Platform:*``) to keep; without ``markers`` and
        ``bodies``, every labelled marker (unlabelled ones, ``Unlabeled:<id>``, only by name
        or pattern, as a Motive CSV ingest leaves them out).
    bodies : sequence of str, optional
        Rigid bodies whose markers to keep.

    Returns
    -------
    TargetTable or None
        None when no marker of the selection was seen.
    """
    source = str(contents.session.get("source", "natnet"))
    position = np.full(contents.frame.shape[0], -1, dtype=np.int64)
    position[index.keep] = np.arange(index.keep.shape[0])
    pos = position[contents.marker_row]
    labels, inverse = np.unique(contents.marker_label, return_inverse=True)
    order = np.lexsort((labels, (labels >> 16) == 0))  # the bodies' markers first, unlabelled last
    rank = np.empty_like(order)
    rank[order] = np.arange(order.shape[0])
    labels, inverse = labels[order], rank[inverse]
    namer = marker_namer(contents.session.get("models", {}))
    names = np.array([namer(v) for v in labels], dtype=object)
    chosen = _selected(names, markers, bodies)
    rows = (pos >= 0) & ((contents.marker_params & OCCLUDED) == 0) & chosen[inverse]
    if not rows.any():
        return None
    rows = np.nonzero(rows)[0]
    order = np.lexsort((inverse[rows], pos[rows]))
    rows = rows[order]
    frame_pos = pos[rows]

    def locate(row: int, key: str) -> str:  # noqa: ARG001 - the Locator signature
        return f"frame {int(index.frame[frame_pos[row]])}, marker {names[inverse[rows[row]]]!r}"

    table = build_table(
        index.frame[frame_pos],
        index.time_s[frame_pos],
        names[inverse[rows]],
        contents.marker_m[rows] * METRES_TO_MM,
        None,
        path=source,
        source=[source],
        format=_format(contents),
        locate=locate,
        unit_note="unit m in the spool",
    )
    return dataclasses.replace(table, metadata={**table.metadata, "instrument": _instrument(contents)})


def recorded_bodies(
    contents: SpoolContents, index: FrameIndex, names: Sequence[str]
) -> dict[str, InstrumentPoses]:
    """Poses of the named rigid bodies over every recorded frame (NaN where not tracked or not sent).

    A frame whose tracking-valid flag is 0 is not tracked; the mean marker error is kept as
    ``quality["mean_marker_error_mm"]``.
    """
    source = str(contents.session.get("source", "natnet"))
    ids = {v: int(k) for k, v in contents.session.get("models", {}).get("bodies", {}).items()}
    position = np.full(contents.frame.shape[0], -1, dtype=np.int64)
    position[index.keep] = np.arange(index.keep.shape[0])
    out = {}
    n = index.frame.shape[0]
    for name in names:
        if name not in ids:
            known = ", ".join(repr(k) for k in ids) or "none"
            raise MetrologyError(
                f"{source}: no rigid body {name!r} in Motive's model definitions (bodies: {known})"
            )
        rows = np.nonzero((contents.body_id == ids[name]) & (position[contents.body_row] >= 0))[0]
        at = position[contents.body_row[rows]]
        xyz, quat, error = np.full((n, 3), np.nan), np.full((n, 4), np.nan), np.full(n, np.nan)
        valid = contents.body_valid[rows]
        xyz[at[valid]] = contents.body_position_m[rows[valid]] * METRES_TO_MM
        quat[at[valid]] = contents.body_quaternion_xyzw[rows[valid]]
        error[at[valid]] = contents.body_error_m[rows[valid]] * METRES_TO_MM
        poses = InstrumentPoses.from_quaternions(
            name, index.frame, index.time_s, xyz, quat, scalar_first=False
        )
        n_untracked = int((~poses.tracked).sum())
        warnings = (
            [f"{source}: rigid body {name!r} not tracked in {n_untracked} of {n} frame(s)"]
            if n_untracked
            else []
        )
        out[name] = InstrumentPoses(
            body=name,
            frame=poses.frame,
            time_s=poses.time_s,
            poses=poses.poses,
            source=[source],
            format=_format(contents),
            instrument_frame="QTM global" if _format(contents) == "qtm-rt" else "Motive global",
            quality={"mean_marker_error_mm": error},
            warnings=warnings,
            uncertainty_note="the stream gives no pose uncertainty; the mean marker error or residual (mm) "
            "is kept as quality",
            metadata={
                "instrument": _instrument(contents),
                "rotation": "unit quaternion X, Y, Z, W (scalar last)",
                "natnet_id": ids[name],
            },
        )
    return out
