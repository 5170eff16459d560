"""ISO 9283-style path accuracy AT and path repeatability RT over recorded cycles.

Following METHODS.md section 3 (formulas from secondary sources, to verify
against a licensed copy of ISO 9283):

- AT_p = max over path points i of |c_i - b_i|, with c_i the commanded point and
  b_i the barycentre of the n attained points x_ij (j = 1..n cycles);
- RT_p = max over i of (l_i + 3 S_li), l_ij = |x_ij - b_i|, l_i their mean and
  S_li their n - 1 sample standard deviation;
- orientation: AT_a = max_i |a_i_mean - a_ci| (likewise b, c) and
  RT_a = max_i 3 S_ai, with S_ai the sample standard deviation of a over cycles.

Two point correspondences are computed.  By phase: path point i of cycle j is
the pose at ``t0 + j T + i T / m`` (T the trajectory period), so lag along the
path is part of AT (the trajectory error this toolkit studies).  In the normal
plane (ISO 9283): the attained point is where cycle j's path crosses the plane
through ``c_i`` normal to the commanded path, so lag along the path does not
count (``at_p_normal_mm``, ``rt_p_normal_mm``).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._errors import ReportError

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
    attrs = attrs or {}
    period = _period_from_attrs(attrs)
    if period is not None:
        source = "run attribute"
    elif commanded is not None:
        period, source = estimate_period(time_s, commanded), "estimated from the commanded poses"
    else:
        period = estimate_period(time_s[usable], measured[usable])
        source = "estimated from the measured poses"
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
    times = np.minimum(times, time_s[-1])
    ok = np.interp(times, time_s, usable.astype(float)) > 1.0 - 1e-9                 # (n, m)

    def sample(series: np.ndarray) -> np.ndarray:       # (F, 6) -> (n, m, 6)
        out = np.stack([np.interp(times, time_s, series[:, d]) for d in range(6)], axis=-1)
        out[~ok] = np.nan
        return out

    attained = sample(measured)
    count = ok.sum(axis=0)                                              # (m,)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)      # all-NaN path points stay NaN
        barycentre = np.nanmean(attained, axis=0)                        # (m, 6)
        distance = np.linalg.norm(attained[..., :3] - barycentre[None, :, :3], axis=-1)   # (n, m)
        rt_point = np.nanmean(distance, axis=0) + 3.0 * np.nanstd(distance, axis=0, ddof=1)
        rt_orient = 3.0 * np.nanstd(attained[..., 3:], axis=0, ddof=1)    # (m, 3)
    rt_point[count < 2] = np.nan
    rt_orient[count < 2] = np.nan
    if commanded is not None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            reference = np.nanmean(sample(np.asarray(commanded, dtype=float)), axis=0)   # (m, 6)
        at_point = np.linalg.norm(barycentre[:, :3] - reference[:, :3], axis=1)
        at_orient = np.abs(barycentre[:, 3:] - reference[:, 3:])
        at_p = float(np.nanmax(at_point)) if np.isfinite(at_point).any() else float("nan")
        at_o = np.nanmax(at_orient, axis=0) if np.isfinite(at_orient).any() else np.full(3, np.nan)
    else:
        at_point = np.full(points, np.nan)
        at_p, at_o = float("nan"), np.full(3, np.nan)
    rt_p = float(np.nanmax(rt_point)) if np.isfinite(rt_point).any() else float("nan")
    rt_o = np.nanmax(rt_orient, axis=0) if np.isfinite(rt_orient).any() else np.full(3, np.nan)
    at_n = rt_n = float("nan")
    n_points = 0
    if commanded is not None:
        at_n, rt_n, n_points = _normal_plane(reference[:, :3], attained[..., :3])
    return PathPerformance(
        cycles=cycles, points=points, period_s=float(period), period_source=source,
        at_p_mm=at_p, rt_p_mm=rt_p, at_orientation_deg=np.asarray(at_o, dtype=float),
        rt_orientation_deg=np.asarray(rt_o, dtype=float), phase=phase,
        at_point_mm=at_point, rt_point_mm=rt_point, at_p_normal_mm=at_n, rt_p_normal_mm=rt_n,
        normal_points=n_points,
    )


def _normal_plane(commanded_mm: np.ndarray, attained_mm: np.ndarray) -> tuple[float, float, int]:
    """AT_p and RT_p with attained points where each cycle crosses the normal plane of ``c_i``.

    Parameters
    ----------
    commanded_mm : numpy.ndarray, shape (m, 3)
        Commanded path points over one cycle (periodic).
    attained_mm : numpy.ndarray, shape (n, m, 3)
        Attained positions of each cycle at the same phases (NaN where unusable).

    Returns
    -------
    tuple
        AT_p, RT_p (NaN when no point qualifies) and the number of path points used.
    """
    m = commanded_mm.shape[0]
    tangent = np.roll(commanded_mm, -1, axis=0) - np.roll(commanded_mm, 1, axis=0)     # (m, 3)
    length = np.linalg.norm(tangent, axis=1)
    scale = max(float(np.ptp(commanded_mm, axis=0).max()), 1e-12)
    defined = length > 1e-6 * scale
    unit = np.where(defined[:, None], tangent / np.where(length > 0, length, 1.0)[:, None], np.nan)
    half = max(2, m // 8)
    offsets = np.arange(-half, half + 1)                                                 # (W,)
    index = (np.arange(m)[:, None] + offsets[None, :]) % m                               # (m, W)
    window = attained_mm[:, index, :]                                                    # -> (n, m, W, 3)
    signed = np.einsum("jiwk,ik->jiw", window - commanded_mm[None, :, None, :], unit)    # (n, m, W)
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
    point = np.where(found[..., None], p0 + s * (p1 - p0), np.nan)                       # (n, m, 3)
    usable_cycles = np.any(np.isfinite(attained_mm[..., 0]), axis=1)                    # (n,)
    complete = defined & np.all(found | ~usable_cycles[:, None], axis=0)
    if usable_cycles.sum() < 2 or not complete.any():
        return float("nan"), float("nan"), 0
    point = point[usable_cycles][:, complete]                                            # (n', m', 3)
    barycentre = point.mean(axis=0)
    at = np.linalg.norm(barycentre - commanded_mm[complete], axis=1)
    distance = np.linalg.norm(point - barycentre[None], axis=-1)
    rt = distance.mean(axis=0) + 3.0 * distance.std(axis=0, ddof=1)
    return float(at.max()), float(rt.max()), int(complete.sum())
