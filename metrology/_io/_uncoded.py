"""Uncoded targets: assign layout IDs to anonymous points by registration, tracked across epochs.

An export of uncoded targets numbers its points arbitrarily in each epoch. The
IDs are recovered from the nominal :class:`kinematics.TargetLayout` (base and
platform positions, each in its own target frame):

1. Initialisation, on the first epoch that shows every layout target: for each
   group, every ordered choice of measured points is rigidly fitted (Kabsch,
   proper rotations only, batched) to the nominal positions. Exactly one joint
   (base, platform) assignment must fit within ``tolerance_mm`` RMS: none is an
   error, several (a symmetric layout, a loose tolerance) is an ambiguity error.
2. Tracking, epoch by epoch: each group's pose is predicted from the two
   previous epochs (constant velocity) and every predicted target takes its
   nearest measured point (one distance matrix per group) within ``tolerance_mm``. When the
   prediction does not explain every target, an open3d point-to-point ICP of the
   nominal group onto the epoch's points, seeded with the prediction, runs first.
   A target whose nearest point is beyond the gate is absent in that epoch; two
   points within the gate of one target, or one point claimed by two targets, is
   an ambiguity error naming the epoch.

The epoch loop is sequential by nature (each epoch starts from the previous pose).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import pandas as pd

from metro.core import kabsch

from .._exceptions import IngestError
from ._table import TargetTable
from ._validate import build_table

#: at most this many ordered point choices are tried per group during initialisation
MAX_CANDIDATES = 200_000


def _group_candidates(nominal: np.ndarray, points: np.ndarray,
                      tolerance_mm: float) -> list[tuple[tuple, float]]:
    """Every ordered choice of measured points that fits a nominal group within tolerance."""
    m, n = nominal.shape[0], points.shape[0]
    count = int(np.prod(np.arange(n - m + 1, n + 1))) if n >= m else 0
    if count == 0:
        return []
    if count > MAX_CANDIDATES:
        raise IngestError(f"uncoded targets: {n} points give {count} candidate assignments for a group of "
                          f"{m}; "
                          f"too many to search (limit {MAX_CANDIDATES})")
    choices = np.asarray(list(itertools.permutations(range(n), m)), dtype=np.int64)  # -> (K, m)
    rms = kabsch(nominal, points[choices]).rms_mm
    good = np.flatnonzero(rms < tolerance_mm)
    return [(tuple(int(i) for i in choices[k]), float(rms[k])) for k in good[np.argsort(rms[good])]]


def assign_target_ids(table: TargetTable, layout, *, tolerance_mm: float = 2.0,
                      max_step_mm: float | None = None) -> TargetTable:
    """Replace arbitrary per-epoch point numbers by the layout's target IDs.

    Parameters
    ----------
    table : TargetTable
        Points with unstable IDs (any per-epoch numbering).
    layout : kinematics.TargetLayout
        Nominal base and platform positions, each in its own target frame.
    tolerance_mm : float
        Largest RMS of the initial rigid fit, and largest distance between a
        registered nominal target and its measured point.
    max_step_mm : float or None
        Largest motion of a target between consecutive epochs (ICP correspondence
        distance); default: a third of the smallest distance between two targets
        of a group.

    Returns
    -------
    TargetTable
        Same rows minus the unmatched points, IDs from the layout, with a warning
        counting unmatched points and the usual missing-target warnings.
    """
    groups = {"base": (list(layout.base_ids), np.asarray(layout.base_positions_mm, dtype=float)),
              "platform": (list(layout.platform_ids), np.asarray(layout.platform_positions_mm, dtype=float))}
    spacing = min(float(np.min(_pairwise(nominal)[np.triu_indices(len(nominal), 1)])) for _, nominal in
                  groups.values())
    step = spacing / 3.0 if max_step_mm is None else float(max_step_mm)
    if tolerance_mm >= spacing / 2:
        raise IngestError(f"uncoded targets: tolerance {tolerance_mm} mm is not below half the smallest "
                          "target "
                          f"spacing ({spacing:.3g} mm); matches would be ambiguous")
    data = table.data
    codes, _, frame_index, frames, first_row = table._row_index()
    del codes
    ends = np.r_[first_row[1:], len(data)]
    xyz = np.ascontiguousarray(data[["x_mm", "y_mm", "z_mm"]].to_numpy(dtype=float))
    where = table.source[0] if table.source else "targets"
    n_layout = sum(len(ids) for ids, _ in groups.values())

    counts = ends - first_row
    complete = np.flatnonzero(counts >= n_layout)
    if complete.size == 0:
        raise IngestError(f"{where}: uncoded targets: no epoch shows all {n_layout} layout targets; cannot "
                          "initialise the identification")
    start = int(complete[0])
    poses = _initialise(xyz[first_row[start]:ends[start]], groups, tolerance_mm, where, int(frames[start]))

    names = list(groups)
    order = np.r_[np.arange(start, len(frames)), np.arange(start - 1, -1, -1)].astype(np.int64)
    context = _EpochContext(xyz, first_row, ends, frames, groups, names, tolerance_mm, step, where,
                            _PointIndex(xyz, first_row, ends))
    tracks = [_track_group(g, poses[name], order, len(frames) - start, context)
              for g, name in enumerate(names)]
    assigned = _combine(tracks, order, context)

    keep = assigned >= 0
    unmatched = int((~keep).sum())
    warnings = [w for w in table.warnings if "miss at least one target" not in w]
    if unmatched:
        warnings.append(f"{where}: uncoded targets: {unmatched} point(s) matched no layout target and were "
                        "dropped")
    all_ids = [i for ids, _ in groups.values() for i in ids]
    kept = data.loc[keep]
    new_ids = pd.Series(pd.Categorical.from_codes(assigned[keep], categories=all_ids)).astype("str")
    frame_of_row = kept["frame"].to_numpy()
    layout_groups = {name: ids for name, (ids, _) in groups.items()}

    def locate(row: int, key: str) -> str:
        return f"frame {int(frame_of_row[row])}, target {new_ids.iloc[row]}, {key}"

    sigma = kept[["sigma_x_mm", "sigma_y_mm", "sigma_z_mm"]].to_numpy(dtype=float)
    return build_table(frame_of_row, kept["time_s"].to_numpy(dtype=float), new_ids,
                       kept[["x_mm", "y_mm", "z_mm"]].to_numpy(dtype=float), sigma, path=where,
                       source=table.source, format=table.format, locate=locate,
                       unit_note="as read", warnings=warnings, layout_groups=layout_groups)


class _PointIndex:
    """Nearest points within one epoch, for many epochs at once (one distance array per block).

    An epoch holds a few points (the layout's targets and any strays): every predicted
    target is compared with every point of its epoch, the epochs side by side in slots
    padded to the block's largest point count, as :func:`_nearest` does for one epoch.
    """

    def __init__(self, xyz: np.ndarray, first_row: np.ndarray, ends: np.ndarray) -> None:
        self.padded = np.vstack([xyz, np.full((1, 3), np.inf)])  # the last row fills empty slots
        self.first_row = first_row
        self.counts = ends - first_row

    def nearest(self, epochs: np.ndarray, predicted: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Find the two nearest points of each epoch to its predicted targets.

        Parameters
        ----------
        epochs : (W,) int ; predicted : (W, m, 3)

        Returns
        -------
        row : (W, m) int
            Nearest point (meaningful where its distance is finite).
        first_mm2, second_mm2 : (W, m)
            Squared distances of the nearest and the second nearest point (inf where none).
        """
        counts = self.counts[epochs]
        slots = np.arange(max(1, int(counts.max(initial=0))))
        first_row = self.first_row[epochs][:, None]
        points = self.padded[np.where(slots < counts[:, None], first_row + slots, len(self.padded) - 1)]
        dist2 = (predicted[:, :, None, 0] - points[:, None, :, 0]) ** 2  # -> (W, m, P)
        dist2 += (predicted[:, :, None, 1] - points[:, None, :, 1]) ** 2
        dist2 += (predicted[:, :, None, 2] - points[:, None, :, 2]) ** 2
        nearest = np.argmin(dist2, axis=2)[..., None]  # -> (W, m, 1)
        first = np.take_along_axis(dist2, nearest, axis=2)[..., 0]
        np.put_along_axis(dist2, nearest, np.inf, axis=2)
        return first_row + nearest[..., 0], first, dist2.min(axis=2)


def _gated(row: np.ndarray, first_mm2: np.ndarray, second_mm2: np.ndarray, gate_mm: float
           ) -> tuple[np.ndarray, np.ndarray]:
    """Apply a gate: (row or -1, a second point within the gate too)."""
    limit = gate_mm ** 2
    within = first_mm2 <= limit
    return np.where(within, row, -1), within & (second_mm2 <= limit)


@dataclass(frozen=True, eq=False)
class _EpochContext:
    """What the tracking of one group needs besides its state."""

    xyz: np.ndarray
    first_row: np.ndarray
    ends: np.ndarray
    frames: np.ndarray
    groups: dict
    names: list
    tolerance_mm: float
    step_mm: float
    where: str
    index: _PointIndex


@dataclass
class _GroupTrack:
    """One group's outcome: matched row per (epoch, target), and the first error in tracking order."""

    rows: np.ndarray  # (E, m) int: row matched to each target, -1 none
    error: tuple[int, IngestError] | None = None  # (position in the tracking order, error)


# speculative blocks of epochs: first size, largest size, passes per block at most; poses this close
# (mm, and unitless rotation entries) are the same pose
_BLOCK_FIRST, _BLOCK_MAX, _PASSES, _SAME_POSE = 64, 1024, 4, 1e-9


def _track_group(g: int, start_pose: np.ndarray, order: np.ndarray, n_forward: int,
                 ctx: _EpochContext) -> _GroupTrack:
    """Track one group over the epochs in ``order`` (forward from the initial epoch, then backward).

    Sequential by definition (each epoch's prior is the constant-velocity prediction from
    the poses fitted to the two epochs before it), computed in blocks (:func:`_speculate`).
    """
    ids, nominal = ctx.groups[ctx.names[g]]
    track = _GroupTrack(np.full((len(ctx.frames), len(ids)), -1, dtype=np.int64))
    for offset in (0, n_forward):  # forward, then backward: each starts from the initial epoch's pose
        segment = order[:n_forward] if offset == 0 else order[n_forward:]
        pose, previous = start_pose.copy(), None
        position, block = 0, _BLOCK_FIRST
        while position < len(segment):
            epochs = segment[position:position + block]
            rows, poses, kept, error = _speculate(epochs, pose, previous, nominal, ids, ctx)
            if error is not None:
                track.error = (offset + position + kept, error)
                return track
            track.rows[epochs[:kept]] = rows[:kept]
            previous = pose if kept == 1 else poses[kept - 2]
            pose = poses[kept - 1]
            position += kept
            block = min(2 * block, _BLOCK_MAX) if kept == len(epochs) else max(_BLOCK_FIRST, kept)
    return track


def _fit(nominal: np.ndarray, xyz: np.ndarray, rows: np.ndarray, prior: np.ndarray) -> np.ndarray:
    """Pose of one epoch's group: Kabsch of its matched targets (>= 3), else the prior."""
    matched = np.flatnonzero(rows >= 0)
    if matched.size < 3:
        return prior
    return kabsch(nominal[matched], xyz[rows[matched]]).transform


def _speculate(epochs: np.ndarray, pose: np.ndarray, previous: np.ndarray | None, nominal: np.ndarray,
               ids: list[str], ctx: _EpochContext
               ) -> tuple[np.ndarray, np.ndarray, int, IngestError | None]:
    """Track a block of epochs: their matches, poses, how many are final, and an error met.

    The first guess of the block's poses extrapolates the state at constant velocity.
    Each pass builds every epoch's prior from the guessed poses of the two epochs before
    it, applies the bulk rule (:func:`_match_block`) and refits the poses; an epoch the
    rule cannot settle runs the full step (:func:`_register_epoch`) once every pose
    before it is final, else it is fitted to its matches within the motion bound when
    those are rigid (RMS within the tolerance); from the first epoch with no fit on, the
    guess is extrapolated again. An epoch is final when the guessed poses behind its
    prior were the final ones.

    Returns
    -------
    rows : (W, m) int ; poses : (W, 4, 4)
    kept : int
        Leading epochs whose matches and poses are final (at least 1 unless ``error``).
    error : IngestError or None
        Raised by the full step of epoch ``kept`` (its prior final).
    """
    width = len(epochs)
    guess = np.empty((width, 4, 4))
    _extrapolate(guess, 0, pose, previous)
    all_rows = np.full((width, len(nominal)), -1, dtype=np.int64)
    memo = _BlockMemo.empty(width, len(nominal))
    done = 0  # leading epochs already final: each pass redoes only the rest
    for _ in range(_PASSES):
        behind = [previous, pose] if done == 0 else [guess[done - 2] if done > 1 else pose, guess[done - 1]]
        if behind[0] is None:  # the first epoch of a segment: no previous pose, the prior is the pose
            chain = np.concatenate([[pose], guess[:-1]])
            priors = np.concatenate([[pose], _constant_velocity(chain)])
        else:
            chain = np.concatenate([behind, guess[done:-1]])
            priors = _constant_velocity(chain)
        tail = epochs[done:]
        rows, regular, guide = memo.match(done, tail, priors, nominal, ctx)
        # where the rule gives nothing to fit, the matches within the motion bound guide the next pass
        # if they are rigid (fit RMS within the tolerance); else the epoch keeps its guess (no compounding)
        previous_guess = guess[done:]
        poses = previous_guess.copy()
        members = np.flatnonzero(regular)
        poses[members] = memo.fit(done + members, rows[members], nominal, ctx.xyz)[0]
        fitted = regular.copy()
        guided = np.flatnonzero(~regular & ((guide >= 0).sum(axis=1) >= 3))
        if guided.size:
            fits = memo.fit(done + guided, guide[guided], nominal, ctx.xyz)
            rigid = fits[1] < ctx.tolerance_mm
            poses[guided[rigid]] = fits[0][rigid]
            fitted[guided[rigid]] = True
        # an epoch with no fit between two fitted ones (a brief occlusion) is its prior, as in the full
        # step with fewer than 3 matches
        before = np.r_[True, True, fitted[:-1]] if done else np.r_[False, True, fitted[:-1]]
        lone = ~fitted & before[1:] & before[:-1]
        poses[lone] = priors[lone]
        fitted |= lone
        changed = np.abs(poses - previous_guess).max(axis=(1, 2)) > _SAME_POSE
        final = regular.copy()
        error = None
        for w in np.flatnonzero(~regular):  # the full step, in order, while the poses before are final
            if changed[:w].any():
                break
            k = int(tail[w])
            try:
                matches = _register_epoch(ctx, k, priors[w], nominal, ids,
                                          f"{ctx.where}: uncoded targets: frame {int(ctx.frames[k])}")
            except IngestError as exc:
                error = (w, exc)
                break
            rows[w] = -1
            for j, point in matches:
                rows[w, j] = ctx.first_row[k] + point
            poses[w] = _fit(nominal, ctx.xyz, rows[w], priors[w])
            changed[w] = np.abs(poses[w] - previous_guess[w]).max() > _SAME_POSE
            final[w] = fitted[w] = True
        all_rows[done:] = rows
        guess[done:] = poses
        if error is not None:
            return all_rows, guess, done + error[0], error[1]
        moved = np.flatnonzero(changed)
        unsettled = np.flatnonzero(~final)
        kept = done + min(int(moved[0]) + 1 if moved.size else len(tail),
                          int(unsettled[0]) if unsettled.size else len(tail))
        if kept == width:
            break
        unfitted = np.flatnonzero(~fitted)
        if unfitted.size:
            u = done + int(unfitted[0])
            start = (guess[u - 1], guess[u - 2] if u > 1 else pose) if u else (pose, previous)
            _extrapolate(guess, u, *start)
        done = kept
    return all_rows, guess, kept, None


@dataclass
class _FitMemo:
    """Rigid fits of a block's epochs by the rows they were fitted to (-2: none yet)."""

    rows: np.ndarray  # (W, m) int
    poses: np.ndarray  # (W, 4, 4)
    rms_mm: np.ndarray  # (W,)


@dataclass
class _BlockMemo:
    """What the passes over one block have computed, by the inputs it depends on.

    The bulk rule is a function of an epoch's prior, a fit one of its matched rows: a pass
    recomputes them only where those changed, so an epoch whose prior is the one of the
    last pass costs a comparison (most epochs after the first pass).
    """

    priors: np.ndarray  # (W, 4, 4), NaN: never matched
    rows: np.ndarray  # (W, m) bulk-rule matches, regular, guide (:func:`_match_block`)
    regular: np.ndarray
    guide: np.ndarray
    fits: _FitMemo  # the last fit of each epoch: of its matches, its guide, or the bulk rule's registration

    @classmethod
    def empty(cls, width: int, m: int) -> _BlockMemo:
        fits = _FitMemo(np.full((width, m), -2, dtype=np.int64), np.empty((width, 4, 4)), np.empty(width))
        return cls(np.full((width, 4, 4), np.nan), np.empty((width, m), dtype=np.int64),
                   np.empty(width, dtype=bool), np.empty((width, m), dtype=np.int64), fits)

    def match(self, start: int, epochs: np.ndarray, priors: np.ndarray, nominal: np.ndarray,
              ctx: _EpochContext) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:func:`_match_block` of block positions ``start:``; copies (the caller edits rows)."""
        at = slice(start, start + len(epochs))
        fresh = np.flatnonzero((self.priors[at] != priors).any(axis=(1, 2)))
        if fresh.size:
            where = start + fresh
            self.rows[where], self.regular[where], self.guide[where] = _match_block(
                epochs[fresh], priors[fresh], nominal, ctx,
                lambda partial, rows: self.fit(where[partial], rows, nominal, ctx.xyz)[0])
            self.priors[where] = priors[fresh]
        return self.rows[at].copy(), self.regular[at].copy(), self.guide[at].copy()

    def fit(self, where: np.ndarray, rows: np.ndarray, nominal: np.ndarray, xyz: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
        """Kabsch poses (k, 4, 4) and RMS (k,) of block positions ``where`` matched to ``rows``."""
        memo = self.fits
        fresh = np.flatnonzero((memo.rows[where] != rows).any(axis=1))
        if fresh.size:
            at = where[fresh]
            memo.poses[at], memo.rms_mm[at] = _fit_block(nominal, xyz, rows[fresh],
                                                         np.ones(fresh.size, dtype=bool),
                                                         memo.poses[at], rms=True)
            memo.rows[at] = rows[fresh]
        return memo.poses[where], memo.rms_mm[where]


def _constant_velocity(chain: np.ndarray) -> np.ndarray:
    """Priors ``T_k T_(k-1)^-1 T_k`` (W-1, 4, 4) from the poses (W, 4, 4) of the epochs before."""
    return chain[1:] @ _rigid_inverse(chain[:-1]) @ chain[1:]


def _rigid_inverse(transforms: np.ndarray) -> np.ndarray:
    """Inverses of rigid transforms (..., 4, 4) in closed form: ``(R^T, -R^T t)``."""
    out = np.zeros_like(transforms)
    rotation_t = np.swapaxes(transforms[..., :3, :3], -1, -2)
    out[..., :3, :3] = rotation_t
    out[..., :3, 3] = -(rotation_t @ transforms[..., :3, 3, None])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def _moved(poses: np.ndarray, nominal: np.ndarray) -> np.ndarray:
    """Nominal positions (m, 3) moved by each pose (W, 4, 4), (W, m, 3)."""
    return nominal @ np.swapaxes(poses[:, :3, :3], 1, 2) + poses[:, None, :3, 3]


def _extrapolate(guess: np.ndarray, start: int, pose: np.ndarray, previous: np.ndarray | None) -> None:
    """Fill ``guess[start:]`` with the constant-velocity continuation of ``previous -> pose``."""
    count = len(guess) - start
    if count <= 0:
        return
    velocity = np.eye(4) if previous is None else pose @ _rigid_inverse(previous)
    powers = np.empty((count, 4, 4))  # velocity^1 .. velocity^count, by doubling
    powers[0] = velocity
    done = 1
    while done < count:
        take = min(done, count - done)
        powers[done:done + take] = powers[:take] @ powers[done - 1]
        done += take
    guess[start:] = powers @ pose


def _match_block(epochs: np.ndarray, priors: np.ndarray, nominal: np.ndarray, ctx: _EpochContext,
                 register) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bulk epoch rule: each target's nearest point within the gate of its predicted position.

    Every target matched: done. Three or more matched: the group is registered by the
    Kabsch fit of those and every target matched again from it (what ICP does when the
    prior misses a target). Otherwise, or with a second point within a gate, the epoch
    is irregular (the full step decides).

    ``register(partial, rows)``: Kabsch poses (k, 4, 4) of the epochs at positions ``partial``
    matched to ``rows`` (k, m) (:meth:`_BlockMemo.fit`).

    Returns
    -------
    rows : (W, m) int ; regular : (W,) bool
    guide : (W, m) int
        Each target's nearest point within the motion bound (``step_mm``) where unique.
    """
    m = len(nominal)
    index, tolerance = ctx.index, ctx.tolerance_mm
    wide = max(ctx.step_mm, tolerance)
    found = index.nearest(epochs, _moved(priors, nominal))
    rows, ambiguous = _gated(*found, tolerance)
    guide, guide_ambiguous = _gated(*found, wide)
    guide[guide_ambiguous] = -1
    ambiguous = ambiguous.any(axis=1)
    count = (rows >= 0).sum(axis=1)
    regular = ~ambiguous & (count == m)
    partial = np.flatnonzero(~ambiguous & (count >= 3) & (count < m))
    if partial.size:
        registered = register(partial, rows[partial])
        again = _moved(registered, nominal)
        rows_again, ambiguous_again = _gated(*index.nearest(epochs[partial], again), tolerance)
        rows[partial] = rows_again
        regular[partial] = ~ambiguous_again.any(axis=1) & ((rows_again >= 0).sum(axis=1) >= 3)
    return rows, regular, guide


def _fit_block(nominal: np.ndarray, xyz: np.ndarray, rows: np.ndarray, regular: np.ndarray,
               priors: np.ndarray, rms: bool = False):
    """Fit a block's poses, (W, 4, 4): Kabsch of the matched targets where regular, else the prior.

    One batched fit: an unmatched target's nominal and measured points are both put at
    the centroid of the matched ones, which leaves the centroids and the cross-covariance
    (hence the fit) those of the matched targets alone. ``rms``: also return the RMS
    residual of the matched targets, (W',) for the regular epochs.
    """
    poses = priors.copy()
    members = np.flatnonzero(regular)
    if members.size == 0:
        return (poses, np.zeros(0)) if rms else poses
    block_rows = rows[members]
    matched = block_rows >= 0  # -> (W', m)
    weight = matched / matched.sum(axis=1, keepdims=True)
    measured = xyz[np.where(matched, block_rows, 0)]  # -> (W', m, 3)
    source = np.broadcast_to(nominal, measured.shape)
    if not matched.all():
        source_centre = np.einsum("wm,mi->wi", weight, nominal)
        measured_centre = np.einsum("wm,wmi->wi", weight, measured)
        source = np.where(matched[..., None], source, source_centre[:, None])
        measured = np.where(matched[..., None], measured, measured_centre[:, None])
    fit = kabsch(source, measured)
    poses[members] = fit.transform
    if rms:  # of the matched targets (the centroid stand-ins have no residual)
        return poses, fit.rms_mm * np.sqrt(matched.shape[1] / matched.sum(axis=1))
    return poses


def _register_epoch(ctx: _EpochContext, k: int, prior: np.ndarray, nominal: np.ndarray, ids: list[str],
                    label: str) -> list[tuple[int, int]]:
    """Run the full step of one group in epoch ``k``: nearest points to the prior; ICP when it misses."""
    rows = slice(int(ctx.first_row[k]), int(ctx.ends[k]))
    points = ctx.xyz[rows]
    matches = _nearest(points, _apply(prior, nominal), ctx.tolerance_mm, ids, label)
    if len(matches) < len(ids):  # the prior does not explain every target: register first (ICP)
        import open3d as o3d  # only this step needs open3d

        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
        source = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(nominal))
        registration = o3d.pipelines.registration
        result = registration.registration_icp(source, cloud, ctx.step_mm, prior,
                                               registration.TransformationEstimationPointToPoint())
        registered = result.fitness >= 3 / len(ids) - 1e-9
        # a registered group matches within the tolerance; a prior alone within the motion bound
        guess, gate = (result.transformation, ctx.tolerance_mm) if registered else (prior, ctx.step_mm)
        matches = _nearest(points, _apply(guess, nominal), gate, ids, label)
    return matches


def _combine(tracks: list[_GroupTrack], order: np.ndarray, ctx: _EpochContext) -> np.ndarray:
    """Map rows to indices into all layout IDs, (rows,) int, -1 unmatched.

    The first error in tracking order (a group's, or one point matched by two targets)
    is raised, as the epoch loop would have met it.
    """
    n_rows = len(ctx.xyz)
    position_of = np.empty(len(order), dtype=np.int64)
    position_of[order] = np.arange(len(order))
    errors = []  # (position, group, stage, error)
    for g, track in enumerate(tracks):
        if track.error is not None:
            errors.append((track.error[0], g, 0, track.error[1]))
    assigned = np.full(n_rows, -1, dtype=np.int64)
    offset = 0
    ids_all = []
    for g, track in enumerate(tracks):
        ids, _ = ctx.groups[ctx.names[g]]
        epoch, target = np.nonzero(track.rows >= 0)
        row = track.rows[epoch, target]
        limit = track.error[0] if track.error is not None else len(order)
        keep = position_of[epoch] < limit
        epoch, target, row = epoch[keep], target[keep], row[keep]
        taken = assigned[row] >= 0
        # a point already claimed (by an earlier target of this group or by the base): first in order
        twice = np.flatnonzero(taken | _repeated(row))
        for i in twice:
            first = np.flatnonzero(row[:i] == row[i])
            if first.size:  # within this group: the lower target index claimed it first
                other = ids[target[first[0]]]
            elif assigned[row[i]] >= 0:
                other = ids_all[assigned[row[i]]]
            else:
                continue
            label = f"{ctx.where}: uncoded targets: frame {int(ctx.frames[epoch[i]])}"
            errors.append((int(position_of[epoch[i]]), g, 1,
                           IngestError(f"{label}: one point matches both {other} and {ids[target[i]]}; the "
                                       "match is ambiguous")))
        assigned[row] = offset + target
        ids_all.extend(ids)
        offset += len(ids)
    if errors:
        raise min(errors, key=lambda e: e[:3])[3]
    return assigned


def _repeated(values: np.ndarray) -> np.ndarray:
    """Entries whose value occurs at an earlier position too, (n,) bool."""
    _, first = np.unique(values, return_index=True)
    repeated = np.ones(values.shape, dtype=bool)
    repeated[first] = False
    return repeated


def _apply(group2cam: np.ndarray, nominal: np.ndarray) -> np.ndarray:
    """Nominal group positions (m, 3) mapped by a (4, 4) transform."""
    return nominal @ group2cam[:3, :3].T + group2cam[:3, 3]


def _nearest(points: np.ndarray, predicted: np.ndarray, gate_mm: float, ids: list[str],
             label: str) -> list[tuple[int, int]]:
    """(target, point) pairs: each predicted target's nearest point within the gate; ambiguity is an error.

    One (m, p) matrix of squared distances per group (a few targets, a few points: no tree).
    """
    if points.shape[0] == 0:
        return []
    dist2 = ((predicted[:, None, :] - points[None, :, :]) ** 2).sum(axis=2)  # -> (m, p)
    nearest = np.argmin(dist2, axis=1)
    best = dist2[np.arange(len(predicted)), nearest]
    within = best <= gate_mm ** 2
    if points.shape[0] > 1:
        dist2[np.arange(len(predicted)), nearest] = np.inf
        ambiguous = np.flatnonzero(within & (dist2.min(axis=1) <= gate_mm ** 2))
        if ambiguous.size:
            raise IngestError(f"{label}: two points within {gate_mm:.3g} mm of target {ids[ambiguous[0]]}; "
                              "the match is ambiguous")
    return [(int(j), int(nearest[j])) for j in np.flatnonzero(within)]


def _pairwise(points: np.ndarray) -> np.ndarray:
    return np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2)


def _initialise(points: np.ndarray, groups: dict, tolerance_mm: float, where: str,
                frame: int) -> dict[str, np.ndarray]:
    """Find the unique joint assignment of the first complete epoch; return each group's pose (4, 4)."""
    candidates = {name: _group_candidates(nominal, points, tolerance_mm)
                  for name, (_, nominal) in groups.items()}
    for name, found in candidates.items():
        if not found:
            best = kabsch(groups[name][1], points[np.asarray(list(itertools.islice(
                itertools.permutations(range(len(points)), len(groups[name][1])), MAX_CANDIDATES)))]).rms_mm
            raise IngestError(f"{where}: uncoded targets: frame {frame}: no choice of points fits the {name} "
                              "layout "
                              f"within {tolerance_mm} mm RMS (best {best.min():.3g} mm)")
    joint = [(b, p) for b in candidates["base"] for p in candidates["platform"] if not set(b[0]) & set(p[0])]
    if not joint:
        raise IngestError(f"{where}: uncoded targets: frame {frame}: the base and platform fits share points")
    if len(joint) > 1:
        listed = ", ".join(f"{b[1]:.3g}/{p[1]:.3g}" for b, p in joint[:4])
        raise IngestError(f"{where}: uncoded targets: frame {frame}: {len(joint)} assignments fit the layout "
                          f"within {tolerance_mm} mm (base/platform RMS {listed} mm); the layout is "
                          "symmetric or the tolerance too loose: use coded targets or an asymmetric layout")
    poses = {}
    for name, (choice, _) in zip(("base", "platform"), joint[0], strict=True):
        nominal = groups[name][1]
        matched = points[list(choice)]
        poses[name] = kabsch(nominal, matched).transform
    return poses
