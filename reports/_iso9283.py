"""ISO 9283:1998 pose and path characteristics over recorded cycles.

Pose characteristics (clause 7.2), for a run that visits a few commanded poses
c_j repeatedly (n cycles; one visit = the consecutive frames at that command,
averaged):

- pose accuracy AP_p = |x̄_j - c_j| (7.2.1), with x̄_j the barycentre of the n
  attained positions; AP_a = ā_j - a_cj (likewise b, c; signed);
- pose repeatability RP_l = l̄_j + 3 S_l (7.2.2), l_ij = |x_ij - x̄_j|, S_l the
  n - 1 sample standard deviation; RP_a = 3 S_a (likewise b, c).

Path characteristics (clauses 8.2 and 8.3), for a run that repeats one path n
times:

- path accuracy AT_p = max over path points i of |c_i - b_i|, with c_i the
  commanded point and b_i the barycentre of the n attained points x_ij (8.2);
- path repeatability RT_p = max over i of (l̄_i + 3 S_li), l_ij = |x_ij - b_i|
  (8.3);
- orientation: AT_a = max_i |ā_i - a_ci| (likewise b, c) and RT_a = max_i 3 S_ai, at
  the same correspondence points as the position (below).

The worst pose or path point is reported.  Every function below is checked
against a hand computation in tests/test_reports.py.

Two point correspondences are computed.  By phase: path point i of cycle j is
the pose at ``t0 + j T + i T / m`` (T the trajectory period), so lag along the
path is part of AT (the trajectory error this toolkit studies).  In the normal
plane (ISO 9283): the attained point is where cycle j's path crosses the plane
through ``c_i`` normal to the commanded path, so lag along the path does not
count (``at_p_normal_mm``, ``rt_p_normal_mm``). The orientation characteristics use
the attained orientation at those same crossings; only where no normal plane exists
(no commands, or a path whose position does not move) are they paired by time.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._exceptions import ReportError

MAX_PATH_POINTS = 360


@dataclass(frozen=True)
class PathPerformance:
    """ISO 9283-style path accuracy and repeatability of one run.

    Attributes
    ----------
    cycles : int
        Number of complete cycles used (n).
    points : int
        Path points per cycle (m).
    period_s : float
        Trajectory period T in seconds.
    period_source : str
        Where T came from (``"run attribute period_s"``, ``"estimated from commands"``...).
    at_p_mm : float
        Path accuracy AT_p (NaN without commands).
    rt_p_mm : float
        Path repeatability RT_p.
    at_orientation_deg : numpy.ndarray, shape (3,)
        AT_a, AT_b, AT_c (NaN without commands).
    rt_orientation_deg : numpy.ndarray, shape (3,)
        RT_a, RT_b, RT_c.
    phase : numpy.ndarray, shape (m,)
        Phase of each path point in the cycle, 0..1.
    at_point_mm : numpy.ndarray, shape (m,)
        |c_i - b_i| per path point (NaN where no cycle was usable).
    rt_point_mm : numpy.ndarray, shape (m,)
        l_i + 3 S_li per path point (NaN where fewer than 2 cycles were usable).
    at_p_normal_mm, rt_p_normal_mm : float
        AT_p and RT_p with ISO 9283's pairing: the attained point of a cycle is
        where its path crosses the plane through ``c_i`` normal to the commanded
        path (the crossing nearest in phase); lag along the path does not count.
        NaN without commands.
    normal_points : int
        Path points with a defined tangent and a crossing in every usable cycle
        (the maxima run over these; the turning points of a back-and-forth path
        may have none).
    at_p_normal_sampling_mm, rt_p_normal_sampling_mm : float
        Standard uncertainty of AT_p and RT_p (normal plane) from the finite number
        of cycles at the worst path point (type A): for AT the barycentre's,
        sqrt(sum l² / (3 n (n - 1))); for RT sqrt(S_l² / n + 9 S_l² / (2 (n - 1))).
    at_orientation_sampling_deg, rt_orientation_sampling_deg : numpy.ndarray, shape (3,)
        The same for AT_a,b,c (S_a / sqrt(n)) and RT_a,b,c (3 S_a / sqrt(2 (n - 1))).
    orientation_pairing : str
        ``"normal plane"``: AT_a,b,c and RT_a,b,c use the attained orientation where each
        cycle crosses the normal plane of ``c_i`` (the points of ``at_p_normal_mm``);
        ``"time"``: paired by time in the cycle (no commands, or a path whose position
        does not move, so no normal plane).
    """

    cycles: int
    points: int
    period_s: float
    period_source: str
    at_p_mm: float
    rt_p_mm: float
    at_orientation_deg: np.ndarray
    rt_orientation_deg: np.ndarray
    phase: np.ndarray
    at_point_mm: np.ndarray
    rt_point_mm: np.ndarray
    at_p_normal_mm: float = float("nan")
    rt_p_normal_mm: float = float("nan")
    normal_points: int = 0
    at_p_normal_sampling_mm: float = float("nan")
    rt_p_normal_sampling_mm: float = float("nan")
    at_orientation_sampling_deg: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    rt_orientation_sampling_deg: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    orientation_pairing: str = "time"


@dataclass(frozen=True)
class _NormalPlane:
    """What :func:`_normal_plane` found: position figures, and orientation at the same points."""

    position: tuple[float, float, int, float, float]
    orientation: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None


def _period_from_attrs(attrs: Mapping[str, Any]) -> float | None:
    for key in ("period_s", "trajectory_period_s"):
        if key in attrs and np.isfinite(float(attrs[key])) and float(attrs[key]) > 0:
            return float(attrs[key])
    for key in ("frequency_hz", "trajectory_frequency_hz"):
        if key in attrs and np.isfinite(float(attrs[key])) and float(attrs[key]) > 0:
            return 1.0 / float(attrs[key])
    return None


def estimate_period(time_s: np.ndarray, poses: np.ndarray) -> float:
    """Period of a periodic pose series: FFT peak, refined by a self-similarity search.

    Parameters
    ----------
    time_s : numpy.ndarray, shape (F,)
    poses : numpy.ndarray, shape (F, 6)

    Returns
    -------
    float
        The period in seconds.

    Raises
    ------
    ReportError
        If the series holds less than two cycles or does not move.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0, 10, 0.01)
    >>> q = np.zeros((t.size, 6)); q[:, 0] = 20 * np.sin(2 * np.pi * t / 2.5)
    >>> round(estimate_period(t, q), 3)
    2.5
    """
    time_s = np.asarray(time_s, dtype=float)
    poses = np.asarray(poses, dtype=float)
    # normalise each DOF so mm and deg weigh alike
    scale = poses.std(axis=0)
    moving = scale > 1e-9 * max(1.0, float(np.abs(poses).max()))
    if not moving.any():
        raise ReportError("cannot find a trajectory period: the poses do not move")
    signal = (poses[:, moving] - poses[:, moving].mean(axis=0)) / scale[moving]   # -> (F, D)
    dt = float(np.median(np.diff(time_s)))
    n = int(np.floor((time_s[-1] - time_s[0]) / dt)) + 1
    grid = time_s[0] + dt * np.arange(n)
    uniform = np.stack([np.interp(grid, time_s, s) for s in signal.T], axis=1)
    power = (np.abs(np.fft.rfft(uniform, axis=0)) ** 2).sum(axis=1)
    freq = np.fft.rfftfreq(n, dt)
    power[0] = 0.0
    k = int(np.argmax(power))
    if freq[k] <= 0 or 1.0 / freq[k] > 0.5 * (time_s[-1] - time_s[0]):
        raise ReportError("cannot find a trajectory period: fewer than two cycles recorded")
    coarse = 1.0 / freq[k]
    # refine: the lag that best maps the series onto itself
    lags = coarse * np.linspace(0.85, 1.15, 301)
    span = time_s[-1] - time_s[0]
    costs = np.empty(lags.size)
    for i, lag in enumerate(lags):        # 301 vectorised interpolations, not a per-sample loop
        inside = grid + lag <= time_s[0] + span
        shifted = np.stack([np.interp(grid[inside] + lag, grid, u) for u in uniform.T], axis=1)
        costs[i] = np.mean((shifted - uniform[inside]) ** 2)
    return float(lags[int(np.argmin(costs))])


def path_performance(
    time_s: np.ndarray,
    measured: np.ndarray,
    commanded: np.ndarray | None = None,
    usable: np.ndarray | None = None,
    attrs: Mapping[str, Any] | None = None,
    skip_cycles: int = 0,
) -> PathPerformance:
    """ISO 9283-style AT and RT of a run recorded over several cycles of one path.

    Parameters
    ----------
    time_s : numpy.ndarray, shape (F,)
        Pose times in seconds.
    measured : numpy.ndarray, shape (F, 6)
        Attained poses (mm, deg).
    commanded : numpy.ndarray or None, shape (F, 6)
        Commanded poses at the same times; without them only RT is defined.
    usable : numpy.ndarray or None, shape (F,) bool
        Frames to use; a path point is dropped from a cycle when either frame
        around it is unusable.
    attrs : Mapping or None
        Run attributes; ``period_s`` or ``frequency_hz`` gives the period,
        otherwise it is estimated from the commands (or the measured poses).
    skip_cycles : int
        Leading cycles to leave out (start-up transient).

    Returns
    -------
    PathPerformance

    Raises
    ------
    ReportError
        If fewer than two complete cycles are recorded.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0, 10, 0.01)
    >>> cmd = np.zeros((t.size, 6)); cmd[:, 0] = 20 * np.sin(2 * np.pi * t / 2.0)
    >>> meas = cmd.copy(); meas[:, 1] += 0.1       # constant 0.1 mm offset in y
    >>> perf = path_performance(t, meas, cmd, attrs={"period_s": 2.0})
    >>> perf.cycles, round(perf.at_p_mm, 6), round(perf.rt_p_mm, 6)
    (5, 0.1, 0.0)
    """
    time_s = np.asarray(time_s, dtype=float)
    measured = np.asarray(measured, dtype=float)
    usable = np.ones(time_s.shape[0], dtype=bool) if usable is None else np.asarray(usable, dtype=bool)
    period, source = _path_period(time_s, measured, commanded, usable, attrs or {})
    phase, times, cycles = _path_points(time_s, period, skip_cycles)
    points = phase.size
    ok = np.interp(times, time_s, usable.astype(float)) > 1.0 - 1e-9                 # (n, m)

    def sample(series: np.ndarray) -> np.ndarray:       # (F, 6) -> (n, m, 6)
        out = np.stack([np.interp(times, time_s, series[:, d]) for d in range(6)], axis=-1)
        out[~ok] = np.nan
        return out

    attained = sample(measured)
    count = ok.sum(axis=0)                                              # (m,)
    barycentre, rt_point, rt_orient = _repeatability_per_point(attained, count)
    reference = None
    if commanded is not None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            reference = np.nanmean(sample(np.asarray(commanded, dtype=float)), axis=0)   # (m, 6)
    at_point, at_p, at_o = _accuracy_per_point(barycentre, reference, points)
    rt_p = float(np.nanmax(rt_point)) if np.isfinite(rt_point).any() else float("nan")
    rt_o = np.nanmax(rt_orient, axis=0) if np.isfinite(rt_orient).any() else np.full(3, np.nan)
    n_eff = max(int(count.max()), 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        s_orient = np.nanmax(np.nanstd(attained[..., 3:], axis=0, ddof=1), axis=0)     # (3,)
    at_o_sampling = s_orient / np.sqrt(n_eff)
    rt_o_sampling = 3.0 * s_orient / np.sqrt(2.0 * (n_eff - 1))
    at_n = rt_n = at_n_u = rt_n_u = float("nan")
    n_points = 0
    pairing = "time"
    if commanded is not None:
        normal = _normal_plane(reference, attained)
        at_n, rt_n, n_points, at_n_u, rt_n_u = normal.position
        if normal.orientation is not None:  # the orientation at the same correspondence points
            at_o, rt_o, at_o_sampling, rt_o_sampling = normal.orientation
            pairing = "normal plane"
    return PathPerformance(
        cycles=cycles, points=points, period_s=float(period), period_source=source,
        at_p_mm=at_p, rt_p_mm=rt_p, at_orientation_deg=np.asarray(at_o, dtype=float),
        rt_orientation_deg=np.asarray(rt_o, dtype=float), phase=phase,
        at_point_mm=at_point, rt_point_mm=rt_point, at_p_normal_mm=at_n, rt_p_normal_mm=rt_n,
        normal_points=n_points, at_p_normal_sampling_mm=at_n_u, rt_p_normal_sampling_mm=rt_n_u,
        at_orientation_sampling_deg=at_o_sampling, rt_orientation_sampling_deg=rt_o_sampling,
        orientation_pairing=pairing,
    )


def _path_points(time_s: np.ndarray, period: float, skip_cycles: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Return the path points' phases (m,), their times in each complete cycle (n, m) and n.

    m path points per cycle (one per sample interval, at most :data:`MAX_PATH_POINTS`); a cycle
    is complete when its last path point was recorded; the first ``skip_cycles`` are left out.
    """
    t0 = float(time_s[0])
    dt = float(np.median(np.diff(time_s)))
    points = int(min(MAX_PATH_POINTS, max(8, round(period / dt))))
    # a cycle is complete when its last path point (phase (m - 1) / m) was recorded
    total = int(np.floor((time_s[-1] - t0 + period / points) / period + 1e-9))
    cycles = total - int(skip_cycles)
    if cycles < 2:
        raise ReportError(f"path accuracy needs at least 2 complete cycles, the run holds {total} "
                          f"of period {period:.3f} s")
    phase = np.arange(points) / points
    # -> (n, m): time of path point i in cycle j
    times = t0 + (np.arange(skip_cycles, total)[:, None] + phase[None, :]) * period
    return phase, np.minimum(times, time_s[-1]), cycles


def _accuracy_per_point(barycentre: np.ndarray, reference: np.ndarray | None,
                        points: int) -> tuple[np.ndarray, float, np.ndarray]:
    """Return AT_p per path point (m,) mm, its maximum, the orientation AT (3,) deg (NaN: no commands)."""
    if reference is None:
        return np.full(points, np.nan), float("nan"), np.full(3, np.nan)
    at_point = np.linalg.norm(barycentre[:, :3] - reference[:, :3], axis=1)
    at_orient = np.abs(barycentre[:, 3:] - reference[:, 3:])
    at_p = float(np.nanmax(at_point)) if np.isfinite(at_point).any() else float("nan")
    at_o = np.nanmax(at_orient, axis=0) if np.isfinite(at_orient).any() else np.full(3, np.nan)
    return at_point, at_p, at_o


def _path_period(time_s: np.ndarray, measured: np.ndarray, commanded: np.ndarray | None,
                 usable: np.ndarray, attrs: Mapping[str, Any]) -> tuple[float, str]:
    """Return the path's period (s) and where it came from: the run's attributes, else estimated."""
    period = _period_from_attrs(attrs)
    if period is not None:
        return period, "run attribute"
    if commanded is not None:
        return estimate_period(time_s, commanded), "estimated from the commanded poses"
    return estimate_period(time_s[usable], measured[usable]), "estimated from the measured poses"


def _repeatability_per_point(attained: np.ndarray,
                             count: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the barycentre (m, 6), RT_p (m,) mm and orientation RT (m, 3) deg of each path point.

    ``attained`` is (n, m, 6) (NaN where a cycle lacks the point); a point seen in fewer than
    two cycles has no repeatability (NaN).
    """
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)      # all-NaN path points stay NaN
        barycentre = np.nanmean(attained, axis=0)                        # (m, 6)
        distance = np.linalg.norm(attained[..., :3] - barycentre[None, :, :3], axis=-1)   # (n, m)
        rt_point = np.nanmean(distance, axis=0) + 3.0 * np.nanstd(distance, axis=0, ddof=1)
        rt_orient = 3.0 * np.nanstd(attained[..., 3:], axis=0, ddof=1)    # (m, 3)
    rt_point[count < 2] = np.nan
    rt_orient[count < 2] = np.nan
    return barycentre, rt_point, rt_orient


def _normal_plane(commanded: np.ndarray, attained: np.ndarray) -> _NormalPlane:
    """AT and RT with attained points where each cycle crosses the normal plane of ``c_i``.

    The attained pose of cycle j at path point i is interpolated between the two
    frames around the crossing (ISO 9283 clauses 8.2 and 8.3: the attained path
    points lie in the plane through ``c_i`` normal to the commanded path); its
    position gives AT_p and RT_p, its orientation AT_a,b,c and RT_a,b,c at the
    same correspondence points.

    Parameters
    ----------
    commanded : numpy.ndarray, shape (m, 6)
        Commanded path poses over one cycle (periodic).
    attained : numpy.ndarray, shape (n, m, 6)
        Attained poses of each cycle at the same phases (NaN where unusable).

    Returns
    -------
    _NormalPlane
        ``position``: AT_p, RT_p (NaN when no point qualifies), the number of path
        points used, and the sampling standard uncertainties of AT_p and RT_p at their
        worst points; ``orientation`` (None when no point qualifies): AT_a,b,c,
        RT_a,b,c and their sampling standard uncertainties S_a / sqrt(n) and
        3 S_a / sqrt(2 (n - 1)) with S_a the largest over the points, shape (3,) each.
    """
    commanded_mm = commanded[:, :3]
    m = commanded_mm.shape[0]
    tangent = np.roll(commanded_mm, -1, axis=0) - np.roll(commanded_mm, 1, axis=0)     # (m, 3)
    length = np.linalg.norm(tangent, axis=1)
    scale = max(float(np.ptp(commanded_mm, axis=0).max()), 1e-12)
    defined = length > 1e-6 * scale
    unit = np.where(defined[:, None], tangent / np.where(length > 0, length, 1.0)[:, None], np.nan)
    half = max(2, m // 8)
    offsets = np.arange(-half, half + 1)                                                 # (W,)
    index = (np.arange(m)[:, None] + offsets[None, :]) % m                               # (m, W)
    window = attained[:, index, :]                                                       # -> (n, m, W, 6)
    signed = np.einsum("jiwk,ik->jiw", window[..., :3] - commanded_mm[None, :, None, :], unit)   # (n, m, W)
    d0, d1 = signed[..., :-1], signed[..., 1:]
    crossing = np.isfinite(d0) & np.isfinite(d1) & (d0 * d1 <= 0) & (d0 != d1)
    with np.errstate(invalid="ignore", divide="ignore"):
        fraction = np.where(crossing, d0 / (d0 - d1), np.nan)                            # (n, m, W-1)
    where = np.where(crossing, np.abs(offsets[None, None, :-1] + fraction), np.inf)
    best = np.argmin(where, axis=-1)                                                     # (n, m)
    found = np.take_along_axis(crossing, best[..., None], axis=-1)[..., 0]
    s = np.take_along_axis(fraction, best[..., None], axis=-1)                          # (n, m, 1)
    p0 = np.take_along_axis(window, best[..., None, None], axis=2)[:, :, 0, :]
    p1 = np.take_along_axis(window, (best + 1)[..., None, None], axis=2)[:, :, 0, :]
    point = np.where(found[..., None], p0 + s * (p1 - p0), np.nan)                       # (n, m, 6)
    usable_cycles = np.any(np.isfinite(attained[..., 0]), axis=1)                       # (n,)
    complete = defined & np.all(found | ~usable_cycles[:, None], axis=0)
    if usable_cycles.sum() < 2 or not complete.any():
        nan = float("nan")
        return _NormalPlane((nan, nan, 0, nan, nan))
    point = point[usable_cycles][:, complete]                                            # (n', m', 6)
    n = point.shape[0]
    barycentre = point.mean(axis=0)                                                      # (m', 6)
    at = np.linalg.norm(barycentre[:, :3] - commanded_mm[complete], axis=1)
    distance = np.linalg.norm(point[..., :3] - barycentre[None, :, :3], axis=-1)        # (n', m')
    s_l = distance.std(axis=0, ddof=1)
    rt = distance.mean(axis=0) + 3.0 * s_l
    i_at, i_rt = int(np.argmax(at)), int(np.argmax(rt))
    at_u = float(np.sqrt(np.sum(distance[:, i_at] ** 2) / (3.0 * n * (n - 1))))
    rt_u = float(s_l[i_rt] * np.sqrt(1.0 / n + 9.0 / (2.0 * (n - 1))))
    s_orient = point[..., 3:].std(axis=0, ddof=1)                                        # (m', 3)
    orientation = (np.abs(barycentre[:, 3:] - commanded[complete, 3:]).max(axis=0),
                   3.0 * s_orient.max(axis=0), s_orient.max(axis=0) / np.sqrt(n),
                   3.0 * s_orient.max(axis=0) / np.sqrt(2.0 * (n - 1)))
    return _NormalPlane((float(at.max()), float(rt.max()), int(complete.sum()), at_u, rt_u), orientation)


@dataclass(frozen=True)
class PosePerformance:
    """ISO 9283:1998 pose accuracy and repeatability (clause 7.2) of one pose run.

    Attributes
    ----------
    poses : int
        Number of distinct commanded poses visited at least twice.
    cycles : numpy.ndarray, shape (P,)
        Visits (cycles n) of each pose.
    commanded : numpy.ndarray, shape (P, 6)
        The commanded poses c_j.
    ap_p_mm : numpy.ndarray, shape (P,)
        AP_p per pose.
    ap_orientation_deg : numpy.ndarray, shape (P, 3)
        AP_a, AP_b, AP_c per pose (signed: mean attained − commanded).
    rp_l_mm : numpy.ndarray, shape (P,)
        RP_l per pose.
    rp_orientation_deg : numpy.ndarray, shape (P, 3)
        RP_a, RP_b, RP_c per pose (3 S).
    ap_p_sampling_mm, rp_l_sampling_mm : numpy.ndarray, shape (P,)
        Type A standard uncertainty from the finite number of cycles (as for the path).
    ap_orientation_sampling_deg, rp_orientation_sampling_deg : numpy.ndarray, shape (P, 3)
    frames : list of numpy.ndarray
        Frame indices of each pose's visits (for the uncertainty of the statistic).
    """

    poses: int
    cycles: np.ndarray
    commanded: np.ndarray
    ap_p_mm: np.ndarray
    ap_orientation_deg: np.ndarray
    rp_l_mm: np.ndarray
    rp_orientation_deg: np.ndarray
    ap_p_sampling_mm: np.ndarray
    rp_l_sampling_mm: np.ndarray
    ap_orientation_sampling_deg: np.ndarray
    rp_orientation_sampling_deg: np.ndarray
    frames: tuple[np.ndarray, ...] = ()


# commanded poses closer than this (every position coordinate in mm, every angle in deg) are one
# pose: the UR10 tracker log's goal poses of repeated cycles differ by up to 0.12 mm and 0.019 deg
POSE_TOLERANCE_MM = 0.2
POSE_TOLERANCE_DEG = 0.02
# a run of discrete static poses jumps between them: the median change of the command between
# consecutive visits is at least this fraction of the command range (the tracker log: 0.17; a path
# sampled 30 times a cycle: about 0.07)
POSE_JUMP_FRACTION = 0.1


def _pose_labels(commanded: np.ndarray, usable: np.ndarray, tolerance: bool) -> tuple[np.ndarray, np.ndarray]:
    """Label each frame with its distinct commanded pose (-1 where unusable).

    Exact (``tolerance=False``): equal commands to 1e-6 mm or deg. With tolerance:
    commands within ``POSE_TOLERANCE_MM`` / ``POSE_TOLERANCE_DEG`` of each other (chains
    of them) are one pose, its command the mean over its frames.

    Returns
    -------
    label : numpy.ndarray, shape (F,)
    poses : numpy.ndarray, shape (P, 6)
    """
    key = np.round(commanded, 6)
    distinct, label = np.unique(np.where(usable[:, None], key, np.inf), axis=0, return_inverse=True)
    label = label.reshape(-1)
    finite = np.all(np.isfinite(distinct), axis=1)
    if tolerance and finite.sum() > 1:
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components
        from scipy.spatial import cKDTree

        scale = np.array([POSE_TOLERANCE_MM] * 3 + [POSE_TOLERANCE_DEG] * 3)
        rows = np.flatnonzero(finite)
        pairs = cKDTree(distinct[rows] / scale).query_pairs(1.0, p=np.inf, output_type="ndarray")
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(rows.size, rows.size))
        _, component = connected_components(graph, directed=False)
        merged = np.full(distinct.shape[0], -1)
        merged[rows] = component
        label = merged[label]
    else:
        remap = np.full(distinct.shape[0], -1)
        remap[finite] = np.arange(int(finite.sum()))
        label = remap[label]
    label = np.where(usable, label, -1)
    n = int(label.max()) + 1 if (label >= 0).any() else 0
    ok = label >= 0
    counts = np.maximum(np.bincount(label[ok], minlength=n), 1)
    poses = np.stack([np.bincount(label[ok], commanded[ok, d], minlength=n) for d in range(6)],
                     axis=1) / counts[:, None] if n else np.zeros((0, 6))
    return label, poses


def pose_visits(commanded: np.ndarray, usable: np.ndarray | None = None,
                tolerance: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Group frames into visits of repeated commanded poses.

    A visit is a maximal run of consecutive usable frames at the same commanded pose.

    Parameters
    ----------
    commanded : numpy.ndarray, shape (F, 6)
    usable : numpy.ndarray or None, shape (F,) bool
    tolerance : bool
        False: equal commands (to 1e-6 mm or deg) are one pose; True: commands within
        ``POSE_TOLERANCE_MM`` and ``POSE_TOLERANCE_DEG`` are one pose.

    Returns
    -------
    pose_of_visit : numpy.ndarray, shape (V,)
        Index of the distinct pose of each visit.
    visit_of_frame : numpy.ndarray, shape (F,)
        Visit index of each frame, -1 for unusable frames.
    poses : numpy.ndarray, shape (P, 6)
        The distinct commanded poses (with tolerance: the mean command of each).
    """
    commanded = np.asarray(commanded, dtype=float)
    n = commanded.shape[0]
    usable = np.ones(n, dtype=bool) if usable is None else np.asarray(usable, dtype=bool)
    usable = usable & np.all(np.isfinite(commanded), axis=1)
    pose_of_frame, poses = _pose_labels(commanded, usable, tolerance)
    start = np.ones(n, dtype=bool)
    start[1:] = (pose_of_frame[1:] != pose_of_frame[:-1]) | ~usable[:-1]
    start &= usable
    visit_of_frame = np.where(usable, np.cumsum(start) - 1, -1)
    return pose_of_frame[start], visit_of_frame, poses


def _repeats(pose_of_visit: np.ndarray, n_poses: int) -> np.ndarray:
    return np.bincount(pose_of_visit[pose_of_visit >= 0], minlength=n_poses)


def _jumps_between_poses(commanded: np.ndarray, usable: np.ndarray) -> bool:
    """Tell whether the command jumps between discrete poses (no sampled path)."""
    rows = commanded[usable & np.all(np.isfinite(commanded), axis=1)]
    if rows.shape[0] < 3:
        return False
    scale = np.array([POSE_TOLERANCE_MM] * 3 + [POSE_TOLERANCE_DEG] * 3)
    step = np.abs(np.diff(rows, axis=0)) / scale                                     # (F-1, 6)
    moved = step.max(axis=1) > 1.0
    if not moved.any():
        return False
    span = np.ptp(rows, axis=0) / scale
    relative = (step[moved] / np.where(span > 0, span, np.inf)).max(axis=1)
    return bool(np.median(relative) >= POSE_JUMP_FRACTION)


def is_pose_test(commanded: np.ndarray | None, usable: np.ndarray | None = None) -> bool:
    """Tell whether the commands visit a few poses repeatedly (an ISO 9283 pose test).

    Either equal commands recur (a pose visited at least twice, and at most half as
    many distinct poses as visits), or the command jumps between discrete poses
    (the median change between visits is at least ``POSE_JUMP_FRACTION`` of the
    command range, as in a static-pose log of a laser tracker) and at least one of
    them, within ``POSE_TOLERANCE_MM`` / ``POSE_TOLERANCE_DEG``, is visited twice.
    """
    if commanded is None or len(commanded) < 2:
        return False
    commanded = np.asarray(commanded, dtype=float)
    usable = np.ones(len(commanded), dtype=bool) if usable is None else np.asarray(usable, dtype=bool)
    pose_of_visit, _, poses = pose_visits(commanded, usable)
    if pose_of_visit.size == 0:
        return False
    visits = _repeats(pose_of_visit, len(poses))
    if visits.max() >= 2 and len(poses) <= 0.5 * pose_of_visit.size:
        return True
    if not _jumps_between_poses(commanded, usable):
        return False
    pose_of_visit, _, poses = pose_visits(commanded, usable, tolerance=True)
    return bool(_repeats(pose_of_visit, len(poses)).max() >= 2)


def pose_performance(measured: np.ndarray, commanded: np.ndarray,
                     usable: np.ndarray | None = None) -> PosePerformance:
    """ISO 9283:1998 AP and RP (clause 7.2) of a run of repeated commanded poses.

    Parameters
    ----------
    measured : numpy.ndarray, shape (F, 6)
        Attained poses (mm, deg).
    commanded : numpy.ndarray, shape (F, 6)
        Commanded poses; equal commands (to 1e-6 mm or deg) are one pose; where none
        recurs exactly (goal poses that differ slightly from cycle to cycle), commands
        within ``POSE_TOLERANCE_MM`` / ``POSE_TOLERANCE_DEG`` are one pose, and each
        visit's attained pose is taken relative to its own command (AP_p = |mean of
        x_i − c_i|, l_i = |(x_i − c_i) − mean|; with equal commands the ISO 9283
        formulas unchanged). The orientation deviation of a visit is the small rotation
        from the command to the attained orientation about the base x, y, z axes (equal to
        the Euler angles' differences for small deviations, and defined at β = ±90 deg).
    usable : numpy.ndarray or None, shape (F,) bool

    Returns
    -------
    PosePerformance
        Over the poses visited at least twice.

    Raises
    ------
    ReportError
        When no pose is visited twice.

    Examples
    --------
    >>> import numpy as np
    >>> cmd = np.zeros((4, 6)); cmd[2:, 0] = 10.0          # pose 0 twice, then pose 10 twice
    >>> cmd = cmd[[0, 2, 1, 3]]
    >>> meas = cmd.copy(); meas[:, 1] += [0.1, 0.2, 0.3, 0.2]
    >>> perf = pose_performance(meas, cmd)
    >>> perf.poses, [round(float(v), 6) for v in perf.ap_p_mm]
    (2, [0.2, 0.2])
    """
    measured = np.asarray(measured, dtype=float)
    usable = np.ones(measured.shape[0], dtype=bool) if usable is None else np.asarray(usable, dtype=bool)
    usable = usable & np.all(np.isfinite(measured), axis=1)
    commanded = np.asarray(commanded, dtype=float)
    pose_of_visit, visit_of_frame, poses = pose_visits(commanded, usable)
    exact = pose_of_visit.size and _repeats(pose_of_visit, len(poses)).max() >= 2 and (
        len(poses) <= 0.5 * pose_of_visit.size)
    if not exact:  # goal poses that differ slightly from cycle to cycle (is_pose_test)
        pose_of_visit, visit_of_frame, poses = pose_visits(commanded, usable, tolerance=True)
    n_visits = pose_of_visit.size
    ok = visit_of_frame >= 0
    counts = np.maximum(np.bincount(visit_of_frame[ok], minlength=n_visits).astype(float), 1.0)

    def per_visit(series: np.ndarray) -> np.ndarray:   # (F, 6) -> (V, 6): each visit's mean
        return np.stack([np.bincount(visit_of_frame[ok], series[ok, d], minlength=n_visits)
                         for d in range(6)], axis=1) / counts[:, None]

    # each visit's attained pose relative to its own command (equal commands: attained - c); the
    # orientation deviation as the small rotation R_attained R_c^T about the base x, y, z axes (deg):
    # the Euler angles' differences for small angles, and defined near beta = ±90 deg too
    from scipy.spatial.transform import Rotation

    deviation = np.zeros_like(measured)
    deviation[ok, :3] = measured[ok, :3] - commanded[ok, :3]
    if ok.any():
        turn = (Rotation.from_euler("xyz", measured[ok, 3:], degrees=True)
                * Rotation.from_euler("xyz", commanded[ok, 3:], degrees=True).inv())
        deviation[ok, 3:] = turn.as_rotvec(degrees=True)
    attained = per_visit(deviation)
    cycles = np.bincount(pose_of_visit, minlength=len(poses)) if n_visits else np.zeros(0, int)
    keep = np.flatnonzero(cycles >= 2)
    if keep.size == 0:
        raise ReportError("pose accuracy needs a commanded pose visited at least twice")
    out = {k: [] for k in ("ap", "apo", "rp", "rpo", "apu", "rpu", "apou", "rpou", "frames")}
    for j in keep:               # a handful of poses: a loop over poses, vectorised over cycles
        x = attained[pose_of_visit == j]                                   # (n, 6)
        n = x.shape[0]
        bary = x.mean(axis=0)
        dist = np.linalg.norm(x[:, :3] - bary[:3], axis=1)
        s_l = dist.std(ddof=1)
        s_o = x[:, 3:].std(axis=0, ddof=1)
        out["ap"].append(np.linalg.norm(bary[:3]))
        out["apo"].append(bary[3:])
        out["rp"].append(dist.mean() + 3.0 * s_l)
        out["rpo"].append(3.0 * s_o)
        out["apu"].append(np.sqrt(np.sum(dist**2) / (3.0 * n * (n - 1))))
        out["rpu"].append(s_l * np.sqrt(1.0 / n + 9.0 / (2.0 * (n - 1))))
        out["apou"].append(s_o / np.sqrt(n))
        out["rpou"].append(3.0 * s_o / np.sqrt(2.0 * (n - 1)))
        visits = np.flatnonzero(pose_of_visit == j)
        out["frames"].append(np.flatnonzero(np.isin(visit_of_frame, visits)))
    return PosePerformance(
        poses=int(keep.size), cycles=cycles[keep], commanded=poses[keep],
        ap_p_mm=np.asarray(out["ap"]), ap_orientation_deg=np.asarray(out["apo"]),
        rp_l_mm=np.asarray(out["rp"]), rp_orientation_deg=np.asarray(out["rpo"]),
        ap_p_sampling_mm=np.asarray(out["apu"]), rp_l_sampling_mm=np.asarray(out["rpu"]),
        ap_orientation_sampling_deg=np.asarray(out["apou"]),
        rp_orientation_sampling_deg=np.asarray(out["rpou"]), frames=tuple(out["frames"]))
