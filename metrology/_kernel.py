"""Compiled per-frame kernel of the pose pipeline (numba): circle fits, frames, chain, covariance.

The same algorithm, step for step, as the vectorised NumPy path
(:func:`metrology._circle.fit_rings`, :func:`metrology._frames.ring_frame`,
:func:`metrology._frames.compose`, :func:`metrology._frames.pose_covariance`), written
as scalar code per frame so that one pass over memory does all of it: the NumPy path
makes some hundred passes over (3, n, C) arrays per block of frames. Long series are
split between threads (the compiled loop releases the GIL). Results agree with the NumPy
path to rounding (tests/test_pose_kernel.py compares every output on clean, noisy,
occluded and degenerate frames).

numba is optional at run time: :func:`metrology._engine.available` says whether it is
installed, and :func:`metrology.derive_poses` falls back to the NumPy path without it (or with
``METRO_JIT=0`` in the environment). Compiled code is cached on disk next to this
module (``__pycache__``), so only the first use on a machine pays the compilation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _engine
from ._jit import jit, jit_inline

_COLLINEAR_RATIO = 1e-10  # as metrology._circle
_RAD2DEG = 180.0 / np.pi
#: frames per thread below which a second thread does not pay for itself
_MIN_FRAMES_PER_THREAD = 20_000


def warm_up() -> bool:
    """Compile the kernel (or load it from the on-disk cache) on a two-frame problem.

    Returns
    -------
    bool
        False when numba is not available (nothing to compile).
    """
    if not _engine.available():
        return False
    angle = np.deg2rad([0.0, 90.0, 180.0, 270.0])
    ring = np.c_[200 * np.cos(angle), 200 * np.sin(angle), np.zeros(4)]
    points = np.stack([ring, ring + [0.0, 0.0, 1.0]])
    both = np.concatenate([points, points + [0.0, 0.0, 500.0]], axis=1)
    derive_block(both, np.full_like(both, 0.01), 4, np.eye(4), np.eye(4))
    return True


@dataclass(frozen=True, eq=False)
class KernelResult:
    """Per-frame results of :func:`derive_block` (frame axis first).

    Attributes
    ----------
    poses : (F, 6) ; covariance : (F, 6, 6) or None
        ``platform2base`` (mm, deg) where both ring frames exist, NaN elsewhere.
    count, ok, degenerate, converged, first_present : (2, F)
        Per ring (base, platform): targets used, fit made, degenerate geometry,
        geometric refinement converged (False without a fit), first listed target
        present in the fit.
    worst, ratio : (2, F)
        Per ring: the target with the largest circle residual over its sigma
        (``sqrt(mean(sigma^2))``, -1 when none) and that ratio (NaN when none), as
        :func:`metrology._circle.residual_gate`.
    sigma_sources : (2,)
        Measured coordinates whose sigma came from the export, from the instrument.
    """

    poses: np.ndarray
    covariance: np.ndarray | None
    count: np.ndarray
    ok: np.ndarray
    degenerate: np.ndarray
    converged: np.ndarray
    first_present: np.ndarray
    worst: np.ndarray
    ratio: np.ndarray
    sigma_sources: np.ndarray


def derive_block(points_mm: np.ndarray, exported_sigma_mm: np.ndarray, n_base: int,
                 base_target2kinematic: np.ndarray, platform_target2kinematic: np.ndarray,
                 instrument: tuple[float, float, float] = (0.005, 0.010, 1.0), *, covariance: bool = True,
                 max_iterations: int = 20, tolerance: float = 1e-7, threads: int | None = None
                 ) -> KernelResult:
    """Run the compiled pipeline on frame-first arrays.

    Parameters
    ----------
    points_mm : numpy.ndarray, shape (F, n, 3)
        The base ring's targets (first ``n_base``) then the platform ring's, each in
        listed order, camera frame; NaN marks a missing target.
    exported_sigma_mm : numpy.ndarray, shape (F, n, 3)
        Per-coordinate standard uncertainties from the export; NaN or <= 0 where none:
        the instrument's figure is used there (:func:`metrology._uncertainty.target_sigma`).
    n_base : int
        Number of base targets.
    base_target2kinematic, platform_target2kinematic : numpy.ndarray, shape (4, 4)
    instrument : (constant_mm, per_metre_mm, divisor)
        :class:`~metrology.InstrumentModel` figures: ``(a + b L) / divisor``.
    covariance : bool
        Compute the first-order 6x6 covariance.
    max_iterations, tolerance
        Geometric refinement settings (as :func:`metrology._circle.fit_rings`).
    threads : int, optional
        Threads sharing the frames (the compiled loop releases the GIL); default: one
        per CPU this process may use (its affinity), but no more than one per 20,000
        frames.

    Returns
    -------
    KernelResult
    """
    # read-only views always: one compiled signature whether the caller passes copies or
    # views of a table's buffers (TargetTable._dense(view=True))
    points = _read_only(np.ascontiguousarray(points_mm, dtype=np.float64))
    exported = _read_only(np.ascontiguousarray(exported_sigma_mm, dtype=np.float64))
    n_frames = points.shape[0]
    poses = np.empty((n_frames, 6))
    cov = np.empty((n_frames if covariance else 0, 6, 6))
    ints = np.empty((3, 2, n_frames), dtype=np.int64)  # count, worst target, sigma sources
    bools = np.empty((4, 2, n_frames), dtype=np.bool_)
    ratio = np.empty((2, n_frames))
    constant_mm, per_metre_mm, divisor = (float(v) for v in instrument)
    args = (points, exported, int(n_base), constant_mm, per_metre_mm, divisor,
            np.ascontiguousarray(base_target2kinematic, dtype=np.float64),
            np.ascontiguousarray(platform_target2kinematic, dtype=np.float64),
            bool(covariance), int(max_iterations), float(tolerance),
            poses, cov, ints, bools, ratio)
    n_threads = threads if threads is not None else min(_engine.usable_cpus(),
                                                        max(1, n_frames // _MIN_FRAMES_PER_THREAD))
    bounds = np.linspace(0, n_frames, max(1, int(n_threads)) + 1).astype(int)
    if len(bounds) == 2:
        _run(*args, 0, n_frames)
    else:  # the compiled loop releases the GIL: plain threads run it in parallel
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(len(bounds) - 1) as pool:
            shares = zip(bounds[:-1], bounds[1:], strict=True)
            for done in [pool.submit(_run, *args, int(lo), int(hi)) for lo, hi in shares]:
                done.result()
    _engine.mark_loaded("pose")
    return KernelResult(poses=poses, covariance=cov if covariance else None, count=ints[0], ok=bools[0],
                        degenerate=bools[1], converged=bools[2], first_present=bools[3], worst=ints[1],
                        ratio=ratio, sigma_sources=ints[2].sum(axis=1))


def _read_only(values: np.ndarray) -> np.ndarray:
    view = values.view()
    view.flags.writeable = False
    return view


@jit_inline
def _nz(value):
    return 0.0 if np.isnan(value) else value


@jit_inline
def _smallest_eigenvector(a, d, f, b, c, e, out):
    """Eigenvector of the smallest eigenvalue of [[a b c] [b d e] [c e f]] (adjugate column)."""
    a00, a11, a22 = d * f - e * e, a * f - c * c, a * d - b * b
    a01, a02, a12 = c * e - b * f, b * e - c * d, b * c - a * e
    if a11 >= a00 and a11 >= a22:
        x, y, z = a01, a11, a12
    elif a22 >= a00:
        x, y, z = a02, a12, a22
    else:
        x, y, z = a00, a01, a02
    norm = np.sqrt(x * x + y * y + z * z)
    out[0], out[1], out[2] = x / norm, y / norm, z / norm


@jit_inline
def _solve_into(s, rhs, out, n):
    """out[:, i] = S^-1 rhs[:, i] for symmetric S given as s = (xx, yy, zz, xy, xz, yz)."""
    a, d, f, b, c, e = s[0], s[1], s[2], s[3], s[4], s[5]
    a00, a11, a22 = d * f - e * e, a * f - c * c, a * d - b * b
    a01, a02, a12 = c * e - b * f, b * e - c * d, b * c - a * e
    inv_det = 1.0 / (a * a00 + b * a01 + c * a02)
    for i in range(n):
        r0, r1, r2 = rhs[0, i], rhs[1, i], rhs[2, i]
        g0 = (a00 * r0 + a01 * r1 + a02 * r2) * inv_det
        g1 = (a01 * r0 + a11 * r1 + a12 * r2) * inv_det
        g2 = (a02 * r0 + a12 * r1 + a22 * r2) * inv_det
        out[0, i] = g0 if np.isfinite(g0) else 0.0
        out[1, i] = g1 if np.isfinite(g1) else 0.0
        out[2, i] = g2 if np.isfinite(g2) else 0.0


@jit_inline
def _moments(rows, n, out):
    """(xx, yy, zz, xy, xz, yz) of sum_i r_i r_i^T for rows (3, n)."""
    for k in range(6):
        out[k] = 0.0
    for i in range(n):
        x, y, z = rows[0, i], rows[1, i], rows[2, i]
        out[0] += x * x
        out[1] += y * y
        out[2] += z * z
        out[3] += x * y
        out[4] += x * z
        out[5] += y * z


@jit_inline
def _lm_evaluate(work, n, centre_u, centre_v, radius, row):
    """In-plane residuals at (centre_u, centre_v, radius) into work rows row..row+3 (du, dv, rho, res).

    Returns the sum of squared residuals (unused targets: weight 0 in work row 9).
    """
    cost = 0.0
    for i in range(n):
        du, dv = work[3, i] - centre_u, work[4, i] - centre_v
        rho = np.sqrt(du * du + dv * dv)
        res = (rho - radius) * work[9, i]
        work[row, i], work[row + 1, i], work[row + 2, i], work[row + 3, i] = du, dv, rho, res
        cost += res * res
    return cost


@jit
def _ring(points, use_in, sigma, max_iterations, tolerance, want_cov, geo, theta, residual, work, w6):
    """Fit one ring of one frame; fill geo, theta (7, 7) and residual (n,).

    geo: 0-2 centre, 3-5 normal, 6-8 axis_u, 9-11 axis_v, 12 radius, 13-15 x axis,
    16-18 y axis, 19 height, 20 reach, 21-24 spin, 25 frame ok, 26 count, 27 ok,
    28 degenerate, 29 converged, 30 first present.
    work rows: 0-2 centred, 3 u, 4 v, 5 du, 6 dv, 7 rho, 8 res, 9 weight,
    10-12 trial du/dv/rho, 13 trial res, 14-16 jn, 17-19 jr, 20-22 gn, 23-25 gr, 26-28 radial.
    """
    n = points.shape[0]
    count = 0
    for i in range(n):
        used = use_in[i]
        work[9, i] = 1.0 if used else 0.0
        if used:
            count += 1
    n_safe = float(max(count, 1))
    cx = cy = cz = 0.0
    for i in range(n):
        if use_in[i]:
            cx += points[i, 0]
            cy += points[i, 1]
            cz += points[i, 2]
    cx, cy, cz = cx / n_safe, cy / n_safe, cz / n_safe
    for i in range(n):
        if use_in[i]:
            work[0, i], work[1, i], work[2, i] = points[i, 0] - cx, points[i, 1] - cy, points[i, 2] - cz
        else:
            work[0, i] = work[1, i] = work[2, i] = 0.0
    # 1. plane: smallest eigenvector of the scatter, sign from Newell's area vector
    _moments(work[0:3], n, w6)
    sxx, syy, szz, sxy, sxz, syz = w6[0], w6[1], w6[2], w6[3], w6[4], w6[5]
    ax = ay = az = 0.0
    for i in range(n):
        j = i
        for step in range(1, n):
            candidate = (i + step) % n
            if use_in[candidate]:
                j = candidate
                break
        p0, p1, p2 = work[0, i], work[1, i], work[2, i]
        q0, q1, q2 = work[0, j], work[1, j], work[2, j]
        ax += p1 * q2 - p2 * q1
        ay += p2 * q0 - p0 * q2
        az += p0 * q1 - p1 * q0
    _smallest_eigenvector(sxx, syy, szz, sxy, sxz, syz, geo[3:6])
    nx, ny, nz_ = geo[3], geo[4], geo[5]
    side = nx * ax + ny * ay + nz_ * az
    if side < 0:
        nx, ny, nz_ = -nx, -ny, -nz_
    trace = sxx + syy + szz
    adj_sum = (syy * szz - syz * syz) + (sxx * szz - sxz * sxz) + (sxx * syy - sxy * sxy)
    flat = not (adj_sum > _COLLINEAR_RATIO * trace * trace)
    no_winding = not (abs(side) > 1e-6 * trace)
    finite_normal = np.isfinite(nx) and np.isfinite(ny) and np.isfinite(nz_)
    degenerate = count >= 3 and (flat or no_winding or not finite_normal)
    first = 0
    for i in range(n):
        if use_in[i]:
            first = i
            break
    tx, ty, tz = work[0, first], work[1, first], work[2, first]
    t_n = tx * nx + ty * ny + tz * nz_
    ux, uy, uz = tx - t_n * nx, ty - t_n * ny, tz - t_n * nz_
    norm = np.sqrt(ux * ux + uy * uy + uz * uz)
    ux, uy, uz = ux / norm, uy / norm, uz / norm
    vx, vy, vz = ny * uz - nz_ * uy, nz_ * ux - nx * uz, nx * uy - ny * ux
    z_sum = 0.0
    for i in range(n):
        u = work[0, i] * ux + work[1, i] * uy + work[2, i] * uz
        v = work[0, i] * vx + work[1, i] * vy + work[2, i] * vz
        work[3, i], work[4, i] = u, v
        z_sum += u * u + v * v
    z_mean = z_sum / n_safe
    # 2. Taubin: smallest eigenvector of the moment matrix of (z0, u, v)
    root = 2.0 * np.sqrt(z_mean)
    for i in range(n):
        u, v = work[3, i], work[4, i]
        work[14, i] = (u * u + v * v - z_mean) / root * work[9, i]
        work[15, i], work[16, i] = u, v
    _moments(work[14:17], n, w6)
    _smallest_eigenvector(w6[0], w6[1], w6[2], w6[3], w6[4], w6[5], geo[6:9])
    k0, k1, k2 = geo[6], geo[7], geo[8]
    a0 = k0 / root
    a3 = -z_mean * a0
    centre_u = -k1 / (2.0 * a0)
    centre_v = -k2 / (2.0 * a0)
    radius = np.sqrt(k1 * k1 + k2 * k2 - 4.0 * a0 * a3) / (2.0 * abs(a0))
    sane = np.isfinite(radius) and radius < 1e6 * np.sqrt(max(trace, 0.0)) + 1.0
    if count >= 3 and not sane:
        degenerate = True
    ok = count >= 3 and not degenerate
    # 3. geometric Levenberg-Marquardt on the in-plane distances
    p0, p1, p2 = (centre_u, centre_v, radius) if ok else (0.0, 0.0, 0.0)
    converged = False
    if ok:
        damping = 1e-6
        cost = _lm_evaluate(work, n, p0, p1, p2, 5)
        for _ in range(max_iterations):
            j00 = j11 = j01 = j02 = j12 = 0.0
            g0 = g1 = g2 = 0.0
            for i in range(n):
                if use_in[i]:
                    ju, jv = -work[5, i] / work[7, i], -work[6, i] / work[7, i]
                else:
                    ju = jv = 0.0
                jr = -work[9, i]
                res = work[8, i]
                j00 += ju * ju
                j11 += jv * jv
                j01 += ju * jv
                j02 += ju * jr
                j12 += jv * jr
                g0 += ju * res
                g1 += jv * res
                g2 += jr * res
            scale = 1.0 + damping
            a, d, f, b, c, e = j00 * scale, j11 * scale, float(count) * scale, j01, j02, j12
            a00, a11, a22 = d * f - e * e, a * f - c * c, a * d - b * b
            a01, a02, a12 = c * e - b * f, b * e - c * d, b * c - a * e
            inv_det = 1.0 / (a * a00 + b * a01 + c * a02)
            s0 = -((a00 * g0 + a01 * g1 + a02 * g2) * inv_det)
            s1 = -((a01 * g0 + a11 * g1 + a12 * g2) * inv_det)
            s2 = -((a02 * g0 + a12 * g1 + a22 * g2) * inv_det)
            t0, t1, t2 = p0 + s0, p1 + s1, p2 + s2
            trial_cost = _lm_evaluate(work, n, t0, t1, t2, 10)
            better = np.isfinite(trial_cost) and trial_cost <= cost
            if better:
                p0, p1, p2, cost = t0, t1, t2, trial_cost
                for i in range(n):
                    work[5, i], work[6, i], work[7, i], work[8, i] = (
                        work[10, i], work[11, i], work[12, i], work[13, i])
                damping = max(damping * 0.1, 1e-12)
            else:
                damping = damping * 10.0
            limit = tolerance * max(abs(p2), 1.0)
            if abs(s0) <= limit and abs(s1) <= limit and abs(s2) <= limit:
                converged = True
                break
            if not damping < 1e8:
                break
    ccx, ccy, ccz = cx + p0 * ux + p1 * vx, cy + p0 * uy + p1 * vy, cz + p0 * uz + p1 * vz
    for i in range(n):
        if use_in[i] and ok:
            ox, oy, oz = points[i, 0] - ccx, points[i, 1] - ccy, points[i, 2] - ccz
            height_i = ox * nx + oy * ny + oz * nz_
            ix, iy, iz = ox - height_i * nx, oy - height_i * ny, oz - height_i * nz_
            radial_res = np.sqrt(ix * ix + iy * iy + iz * iz) - p2
            residual[i] = np.sqrt(height_i * height_i + radial_res * radial_res)
        else:
            residual[i] = np.nan
    nan = 0.0 if ok else np.nan
    geo[0], geo[1], geo[2] = ccx + nan, ccy + nan, ccz + nan
    geo[3], geo[4], geo[5] = nx + nan, ny + nan, nz_ + nan
    geo[6], geo[7], geo[8] = ux, uy, uz
    geo[9], geo[10], geo[11] = vx, vy, vz
    geo[12] = p2 + nan
    # target frame: x toward the first listed target, projected into the plane
    first_present = bool(use_in[0]) and ok
    wx, wy, wz = points[0, 0] - geo[0], points[0, 1] - geo[1], points[0, 2] - geo[2]
    zx, zy, zz = geo[3], geo[4], geo[5]
    height = wx * zx + wy * zy + wz * zz
    ix, iy, iz = wx - height * zx, wy - height * zy, wz - height * zz
    reach = np.sqrt(ix * ix + iy * iy + iz * iz)
    frame_ok = ok and first_present and reach > 0
    xx, xy, xz = ix / reach, iy / reach, iz / reach
    yx, yy, yz = zy * xz - zz * xy, zz * xx - zx * xz, zx * xy - zy * xx
    fnan = 0.0 if frame_ok else np.nan
    geo[13], geo[14], geo[15] = xx + fnan, xy + fnan, xz + fnan
    geo[16], geo[17], geo[18] = yx + fnan, yy + fnan, yz + fnan
    geo[19], geo[20] = height, reach
    geo[25], geo[26], geo[27] = 1.0 if frame_ok else 0.0, float(count), 1.0 if ok else 0.0
    geo[28], geo[29], geo[30] = (1.0 if degenerate else 0.0, 1.0 if converged and ok else 0.0,
                                 1.0 if first_present else 0.0)
    if not want_cov:
        return
    # gains of the plane and in-plane blocks at the solution (ring_gains)
    n0x, n0y, n0z = _nz(geo[3]), _nz(geo[4]), _nz(geo[5])
    c0x, c0y, c0z = _nz(geo[0]), _nz(geo[1]), _nz(geo[2])
    for i in range(n):
        weight = 1.0 if (use_in[i] and ok) else 0.0
        if weight > 0:
            ox, oy, oz = points[i, 0] - c0x, points[i, 1] - c0y, points[i, 2] - c0z
        else:
            ox = oy = oz = 0.0
        h = ox * n0x + oy * n0y + oz * n0z
        if weight > 0:
            rx, ry, rz = ox - h * n0x, oy - h * n0y, oz - h * n0z
            rn = np.sqrt(rx * rx + ry * ry + rz * rz)
            rx, ry, rz = rx / rn, ry / rn, rz / rn
        else:
            rx = ry = rz = 0.0
        work[26, i], work[27, i], work[28, i] = rx, ry, rz
        work[14, i] = -weight
        work[15, i] = (ox * ux + oy * uy + oz * uz) * weight
        work[16, i] = (ox * vx + oy * vy + oz * vz) * weight
        work[17, i] = -(rx * ux + ry * uy + rz * uz)
        work[18, i] = -(rx * vx + ry * vy + rz * vz)
        work[19, i] = -weight
    _moments(work[14:17], n, w6)
    _solve_into(w6, work[14:17], work[20:23], n)
    _moments(work[17:20], n, w6)
    _solve_into(w6, work[17:20], work[23:26], n)
    # parameter covariance theta = (c_n, t_u, t_v, c_u, c_v, r, s); the radius (5) does not
    # move the frame, so its row and column stay zero; symmetric entries filled once
    for a in range(7):
        for b in range(7):
            theta[a, b] = 0.0
    for i in range(n):
        v0, v1, v2 = _nz(sigma[i, 0]) ** 2, _nz(sigma[i, 1]) ** 2, _nz(sigma[i, 2]) ** 2
        rx, ry, rz = work[26, i], work[27, i], work[28, i]
        w_nn = v0 * n0x * n0x + v1 * n0y * n0y + v2 * n0z * n0z
        w_rr = v0 * rx * rx + v1 * ry * ry + v2 * rz * rz
        w_nr = v0 * n0x * rx + v1 * n0y * ry + v2 * n0z * rz
        g0, g1, g2, h0, h1 = work[20, i], work[21, i], work[22, i], work[23, i], work[24, i]
        theta[0, 0] += g0 * g0 * w_nn
        theta[0, 1] += g0 * g1 * w_nn
        theta[0, 2] += g0 * g2 * w_nn
        theta[1, 1] += g1 * g1 * w_nn
        theta[1, 2] += g1 * g2 * w_nn
        theta[2, 2] += g2 * g2 * w_nn
        theta[3, 3] += h0 * h0 * w_rr
        theta[3, 4] += h0 * h1 * w_rr
        theta[4, 4] += h1 * h1 * w_rr
        theta[0, 3] += g0 * h0 * w_nr
        theta[0, 4] += g0 * h1 * w_nr
        theta[1, 3] += g1 * h0 * w_nr
        theta[1, 4] += g1 * h1 * w_nr
        theta[2, 3] += g2 * h0 * w_nr
        theta[2, 4] += g2 * h1 * w_nr
    inv_reach = 1.0 / reach if frame_ok else 0.0
    y0x, y0y, y0z = _nz(geo[16]), _nz(geo[17]), _nz(geo[18])
    v0, v1, v2 = _nz(sigma[0, 0]) ** 2, _nz(sigma[0, 1]) ** 2, _nz(sigma[0, 2]) ** 2
    lx, ly, lz = y0x * inv_reach * v0, y0y * inv_reach * v1, y0z * inv_reach * v2
    lead_n = lx * n0x + ly * n0y + lz * n0z
    lead_r = lx * work[26, 0] + ly * work[27, 0] + lz * work[28, 0]
    for a in range(3):
        theta[a, 6] = -work[20 + a, 0] * lead_n
    theta[3, 6] = -work[23, 0] * lead_r
    theta[4, 6] = -work[24, 0] * lead_r
    theta[6, 6] = lx * y0x * inv_reach + ly * y0y * inv_reach + lz * y0z * inv_reach
    for a in range(7):
        for b in range(a + 1, 7):
            theta[b, a] = theta[a, b]
    height0 = _nz(height)
    y_u = (y0x * ux + y0y * uy + y0z * uz) * inv_reach
    y_v = (y0x * vx + y0y * vy + y0z * vz) * inv_reach
    geo[21], geo[22], geo[23], geo[24] = -height0 * y_u, -height0 * y_v, -y_u, -y_v


@jit
def _ring_covariance(geo, theta, lever, to_base, turn, cov, mats):
    """Add one ring's share to the pose covariance, ``B (P theta P^T) B^T``.

    ``P`` maps theta to the frame's local perturbation ``(c_n, c_u, c_v, psi, -t_v, t_u)``
    (``dc = Q (c_n, c_u, c_v)``, ``phi = Q (psi, -t_v, t_u)``, ``psi = s + spin . theta``),
    ``B = [[X, Y], [0, Z]]`` with ``X = M Q``, ``Y = -M [l]x Q``, ``Z = E^-1 M Q``
    (:func:`metrology._frames.pose_covariance` forms the same product as ``A theta A^T``).
    mats: scratch (6, 7, 7).
    """
    xm, ym, zm, tm, lm, um = mats[0], mats[1], mats[2], mats[3], mats[4], mats[5]
    for q in range(3):  # columns: images of n, u, v
        if q == 0:
            qx, qy, qz = _nz(geo[3]), _nz(geo[4]), _nz(geo[5])
        else:
            qx, qy, qz = geo[3 + 3 * q], geo[4 + 3 * q], geo[5 + 3 * q]
        mx = lever[1] * qz - lever[2] * qy
        my = lever[2] * qx - lever[0] * qz
        mz = lever[0] * qy - lever[1] * qx
        for r in range(3):
            xm[r, q] = to_base[r, 0] * qx + to_base[r, 1] * qy + to_base[r, 2] * qz
            ym[r, q] = -(to_base[r, 0] * mx + to_base[r, 1] * my + to_base[r, 2] * mz)
            zm[r, q] = turn[r, 0] * qx + turn[r, 1] * qy + turn[r, 2] * qz
    spin_tu, spin_tv, spin_cu, spin_cv = geo[21], geo[22], geo[23], geo[24]
    for k in range(7):  # T = theta P^T (7 x 6)
        tm[k, 0], tm[k, 1], tm[k, 2] = theta[k, 0], theta[k, 3], theta[k, 4]
        tm[k, 3] = (theta[k, 6] + spin_tu * theta[k, 1] + spin_tv * theta[k, 2] + spin_cu * theta[k, 3]
                    + spin_cv * theta[k, 4])
        tm[k, 4], tm[k, 5] = -theta[k, 2], theta[k, 1]
    for b in range(6):  # L = P T (6 x 6)
        lm[0, b], lm[1, b], lm[2, b] = tm[0, b], tm[3, b], tm[4, b]
        lm[3, b] = (tm[6, b] + spin_tu * tm[1, b] + spin_tv * tm[2, b] + spin_cu * tm[3, b]
                    + spin_cv * tm[4, b])
        lm[4, b], lm[5, b] = -tm[2, b], tm[1, b]
    for r in range(3):  # U = B L
        for b in range(6):
            um[r, b] = (xm[r, 0] * lm[0, b] + xm[r, 1] * lm[1, b] + xm[r, 2] * lm[2, b]
                        + ym[r, 0] * lm[3, b] + ym[r, 1] * lm[4, b] + ym[r, 2] * lm[5, b])
            um[3 + r, b] = zm[r, 0] * lm[3, b] + zm[r, 1] * lm[4, b] + zm[r, 2] * lm[5, b]
    for r in range(6):  # cov += U B^T, upper triangle mirrored
        for c in range(r, 6):
            if c < 3:
                value = (um[r, 0] * xm[c, 0] + um[r, 1] * xm[c, 1] + um[r, 2] * xm[c, 2]
                         + um[r, 3] * ym[c, 0] + um[r, 4] * ym[c, 1] + um[r, 5] * ym[c, 2])
            else:
                value = um[r, 3] * zm[c - 3, 0] + um[r, 4] * zm[c - 3, 1] + um[r, 5] * zm[c - 3, 2]
            cov[r, c] += value
            if c != r:
                cov[c, r] += value


@jit
def _gate(residual, sigma, n):
    """Largest residual / sqrt(mean sigma^2) of a ring: (target or -1, ratio or NaN)."""
    worst, best = -1, -np.inf
    for i in range(n):
        gate_sigma = np.sqrt((sigma[i, 0] ** 2 + sigma[i, 1] ** 2 + sigma[i, 2] ** 2) / 3.0)
        value = residual[i] / gate_sigma
        if np.isfinite(value) and value > best:
            worst, best = i, value
    return worst, (best if worst >= 0 else np.nan)


@jit
def _run(points, exported, n_base, constant_mm, per_metre_mm, divisor, base_k, platform_k, want_cov,
         max_iterations, tolerance, poses, cov, ints, bools, ratio, start, stop):
    """Frames ``start`` to ``stop`` (a thread's share; the GIL is released)."""
    n_all = points.shape[1]
    n_plat = n_all - n_base
    kb_rot, kb_pos = base_k[:3, :3], base_k[:3, 3]
    kp_rot, kp_pos = platform_k[:3, :3], platform_k[:3, 3]
    origin_k = np.empty(3)  # platform kinematic origin in the platform target frame
    for i in range(3):
        origin_k[i] = -(kp_rot[0, i] * kp_pos[0] + kp_rot[1, i] * kp_pos[1] + kp_rot[2, i] * kp_pos[2])
    geo_b, geo_p = np.empty(32), np.empty(32)
    theta_b, theta_p = np.zeros((7, 7)), np.zeros((7, 7))
    work = np.empty((29, max(n_all, 1)))
    w6 = np.empty(6)
    to_base, turn, rot = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    lever_b, lever_p = np.empty(3), np.empty(3)
    mats = np.empty((6, 7, 7))
    use = np.empty(n_all, dtype=np.bool_)
    sigma = np.empty((n_all, 3))
    residual = np.empty(n_all)
    for f in range(start, stop):
        from_export = from_instrument = 0
        for i in range(n_all):
            x, y, z = points[f, i, 0], points[f, i, 1], points[f, i, 2]
            measured = np.isfinite(x) and np.isfinite(y) and np.isfinite(z)
            use[i] = measured
            fallback = np.nan  # the instrument's figure, computed only when a coordinate needs it
            for k in range(3):
                value = exported[f, i, k]
                if np.isfinite(value) and value > 0:
                    sigma[i, k] = value
                    from_export += 1 if measured else 0
                else:
                    if np.isnan(fallback):
                        fallback = (constant_mm + per_metre_mm * (np.sqrt(x * x + y * y + z * z) / 1000.0)
                                    ) / divisor
                    sigma[i, k] = fallback
                    from_instrument += 1 if measured else 0
        ints[2, 0, f], ints[2, 1, f] = from_export, from_instrument
        _ring(points[f, :n_base], use[:n_base], sigma[:n_base], max_iterations, tolerance, want_cov, geo_b,
              theta_b, residual[:n_base], work, w6)
        ints[1, 0, f], ratio[0, f] = _gate(residual[:n_base], sigma[:n_base], n_base)
        _ring(points[f, n_base:], use[n_base:], sigma[n_base:], max_iterations, tolerance, want_cov, geo_p,
              theta_p, residual[n_base:], work, w6)
        ints[1, 1, f], ratio[1, f] = _gate(residual[n_base:], sigma[n_base:], n_plat)
        for g, geo in ((0, geo_b), (1, geo_p)):
            ints[0, g, f] = int(geo[26])
            bools[0, g, f] = geo[27] > 0
            bools[1, g, f] = geo[28] > 0
            bools[2, g, f] = geo[29] > 0
            bools[3, g, f] = geo[30] > 0
        good = geo_b[25] > 0 and geo_p[25] > 0
        # chain: to_base = R_Kb R_b^T, lever_p = R_p o_k, position = to_base (o_cam - c_b) + t_Kb
        for r in range(3):
            for c in range(3):
                to_base[r, c] = (kb_rot[r, 0] * geo_b[13 + c] + kb_rot[r, 1] * geo_b[16 + c]
                                 + kb_rot[r, 2] * geo_b[3 + c])
        for r in range(3):  # R_p columns: x (13..15), y (16..18), z (3..5)
            lever_p[r] = (geo_p[13 + r] * origin_k[0] + geo_p[16 + r] * origin_k[1]
                          + geo_p[3 + r] * origin_k[2])
        for r in range(3):
            lever_b[r] = geo_p[r] + lever_p[r] - geo_b[r]
        for r in range(3):
            poses[f, r] = (to_base[r, 0] * lever_b[0] + to_base[r, 1] * lever_b[1]
                           + to_base[r, 2] * lever_b[2] + kb_pos[r])
        # rotation = to_base R_p kp_rot^T
        for r in range(3):
            for c in range(3):
                # (to_base R_p)[r, k] = sum_m to_base[r, m] R_p[m, k]; R_p[m, k] = column k, row m
                acc = 0.0
                for k in range(3):
                    col = 13 if k == 0 else (16 if k == 1 else 3)
                    tp = (to_base[r, 0] * geo_p[col] + to_base[r, 1] * geo_p[col + 1]
                          + to_base[r, 2] * geo_p[col + 2])
                    acc += tp * kp_rot[c, k]
                rot[r, c] = acc
        alpha = np.arctan2(rot[2, 1], rot[2, 2])
        beta = np.arctan2(-rot[2, 0], np.hypot(rot[2, 1], rot[2, 2]))
        gamma = np.arctan2(rot[1, 0], rot[0, 0])
        poses[f, 3], poses[f, 4], poses[f, 5] = alpha * _RAD2DEG, beta * _RAD2DEG, gamma * _RAD2DEG
        if not good:
            for r in range(6):
                poses[f, r] = np.nan
        if not want_cov:
            continue
        # E^-1 (angles) to_base, in degrees
        b_rad = poses[f, 4] * (np.pi / 180.0) if good else 0.0
        g_rad = poses[f, 5] * (np.pi / 180.0) if good else 0.0
        cb, sb, cg, sg = np.cos(b_rad), np.sin(b_rad), np.cos(g_rad), np.sin(g_rad)
        for r in range(3):
            for c in range(3):
                to_base[r, c] = _nz(to_base[r, c])
        for c in range(3):
            t0, t1, t2 = to_base[0, c], to_base[1, c], to_base[2, c]
            turn[0, c] = (cg / cb * t0 + sg / cb * t1) * _RAD2DEG
            turn[1, c] = (-sg * t0 + cg * t1) * _RAD2DEG
            turn[2, c] = (cg * sb / cb * t0 + sg * sb / cb * t1 + t2) * _RAD2DEG
        for r in range(3):
            lever_b[r] = _nz(lever_b[r])
            lever_p[r] = _nz(lever_p[r])
        out = cov[f]
        for r in range(6):
            for c in range(6):
                out[r, c] = 0.0
        _ring_covariance(geo_b, theta_b, lever_b, to_base, turn, out, mats)
        _ring_covariance(geo_p, theta_p, lever_p, to_base, turn, out, mats)
        if not good:
            for r in range(6):
                for c in range(6):
                    out[r, c] = np.nan
