"""Compiled epoch-by-epoch tracking of uncoded targets (numba), for :func:`assign_target_ids`.

The same decisions as the Python loop of :mod:`metrology._io._uncoded` on the epochs it
can decide alone: each group's constant-velocity prior, every predicted target's
nearest measured point (brute force over the epoch's few points, instead of an open3d
KD-tree), and the Kabsch pose update. An epoch where a target finds no point within the
gate (registration needed), two points fall within it, or one point is claimed twice
is handed back to the Python loop, which registers (open3d ICP) or raises the error
exactly as before, and the compiled loop resumes after it.
"""

from __future__ import annotations

import numpy as np

from .. import _engine
from .._jit import jit


def track(xyz: np.ndarray, first_row: np.ndarray, ends: np.ndarray, order: np.ndarray, start: int, stop: int,
          nominal: np.ndarray, group_start: np.ndarray, group_size: np.ndarray, poses: np.ndarray,
          previous: np.ndarray, has_previous: np.ndarray, tolerance_mm: float, assigned: np.ndarray,
          claimed: np.ndarray) -> int:
    """Track the epochs ``order[start:stop]`` in place; return where it stopped.

    Parameters
    ----------
    xyz : numpy.ndarray, shape (rows, 3)
        Points of every epoch, epoch by epoch.
    first_row, ends : numpy.ndarray, shape (F,)
        Row range of each epoch.
    order : numpy.ndarray, shape (K,)
        Epochs in tracking order.
    start, stop : int
        Positions in ``order`` to track.
    nominal : numpy.ndarray, shape (G, m, 3)
        Nominal positions per group (padded to the largest group).
    group_start, group_size : numpy.ndarray, shape (G,)
        Index of each group's first target among all layout ids, and its size.
    poses, previous : numpy.ndarray, shape (G, 4, 4)
        Current and previous group2cam transforms (updated in place).
    has_previous : numpy.ndarray of bool, shape (G,)
    tolerance_mm : float
        Matching gate.
    assigned : numpy.ndarray, shape (rows,)
        Layout index of each row (written for the tracked epochs).
    claimed : numpy.ndarray, shape (largest epoch,)
        Scratch.

    Returns
    -------
    int
        ``stop``, or the position of the first epoch the Python loop must handle.
    """
    position = _track(xyz, first_row, ends, order, start, stop, nominal, group_start, group_size, poses,
                      previous, has_previous, float(tolerance_mm), assigned, claimed)
    _engine.mark_loaded("track")
    return int(position)


def warm_up() -> bool:
    """Compile the tracker (or load it from the on-disk cache) on a two-epoch problem."""
    if not _engine.available():
        return False
    angle = np.deg2rad([0.0, 100.0, 230.0])
    ring = np.c_[100 * np.cos(angle), 100 * np.sin(angle), np.zeros(3)]
    xyz = np.concatenate([ring, ring + [0.1, 0.0, 0.0]])
    eye = np.eye(4)[None]
    track(xyz, np.array([0, 3]), np.array([3, 6]), np.array([0, 1]), 0, 2, ring[None], np.array([0]),
          np.array([3]), eye.copy(), eye.copy(), np.zeros(1, dtype=bool), 1.0, np.full(6, -1),
          np.full(3, -1))
    return True


@jit
def _kabsch_pose(source, target, m, out):
    """Rigid transform (4, 4) mapping ``source[:m]`` onto ``target[:m]`` (proper rotation)."""
    sc = np.zeros(3)
    tc = np.zeros(3)
    for i in range(m):
        for a in range(3):
            sc[a] += source[i, a]
            tc[a] += target[i, a]
    sc /= m
    tc /= m
    h = np.zeros((3, 3))
    for i in range(m):
        for a in range(3):
            for b in range(3):
                h[a, b] += (source[i, a] - sc[a]) * (target[i, b] - tc[b])
    u, _, vt = np.linalg.svd(h)
    u[:, 2] *= np.sign(np.linalg.det(u @ vt))
    rotation = (u @ vt).T
    for a in range(3):
        for b in range(3):
            out[a, b] = rotation[a, b]
        out[a, 3] = tc[a] - (rotation[a, 0] * sc[0] + rotation[a, 1] * sc[1] + rotation[a, 2] * sc[2])
        out[3, a] = 0.0
    out[3, 3] = 1.0


@jit
def _track(xyz, first_row, ends, order, start, stop, nominal, group_start, group_size, poses, previous,
           has_previous, tolerance_mm, assigned, claimed):
    n_groups = group_size.shape[0]
    m_max = nominal.shape[1]
    gate2 = tolerance_mm * tolerance_mm
    priors = np.empty((n_groups, 4, 4))
    match = np.empty((n_groups, m_max), dtype=np.int64)
    matched = np.empty((m_max, 3))
    for position in range(start, stop):
        epoch = order[position]
        lo, hi = first_row[epoch], ends[epoch]
        for p in range(hi - lo):
            claimed[p] = -1
        for g in range(n_groups):  # constant-velocity prior from the two previous epochs
            if has_previous[g]:
                priors[g] = poses[g] @ np.linalg.inv(previous[g]) @ poses[g]
            else:
                priors[g] = poses[g]
            for j in range(group_size[g]):
                px = priors[g, 0, 0] * nominal[g, j, 0] + priors[g, 0, 1] * nominal[g, j, 1] \
                    + priors[g, 0, 2] * nominal[g, j, 2] + priors[g, 0, 3]
                py = priors[g, 1, 0] * nominal[g, j, 0] + priors[g, 1, 1] * nominal[g, j, 1] \
                    + priors[g, 1, 2] * nominal[g, j, 2] + priors[g, 1, 3]
                pz = priors[g, 2, 0] * nominal[g, j, 0] + priors[g, 2, 1] * nominal[g, j, 1] \
                    + priors[g, 2, 2] * nominal[g, j, 2] + priors[g, 2, 3]
                best, second, best_point = np.inf, np.inf, -1
                for p in range(hi - lo):
                    dx, dy, dz = xyz[lo + p, 0] - px, xyz[lo + p, 1] - py, xyz[lo + p, 2] - pz
                    d2 = dx * dx + dy * dy + dz * dz
                    if d2 < best:
                        second, best, best_point = best, d2, p
                    elif d2 < second:
                        second = d2
                # absent (needs registration), ambiguous, or claimed twice: the Python loop decides
                if not best <= gate2 or second <= gate2 or claimed[best_point] >= 0:
                    return position
                claimed[best_point] = group_start[g] + j
                match[g, j] = best_point
        for g in range(n_groups):
            for j in range(group_size[g]):
                assigned[lo + match[g, j]] = group_start[g] + j
                matched[j] = xyz[lo + match[g, j]]
            previous[g] = poses[g]
            has_previous[g] = True
            _kabsch_pose(nominal[g], matched, group_size[g], poses[g])
    return stop
