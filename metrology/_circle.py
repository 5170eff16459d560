"""Best-fit 3D circles through coded targets, one or many frames at a time.

Algorithm (METHODS.md section 1), vectorised over frames with a mask for missing
targets:

1. Plane: the total-least-squares plane through the centroid (the smallest
   eigenvector of the scatter matrix, taken in closed form as the dominant column
   of its adjugate); its sign follows the listed target order (Newell's area
   vector: counter-clockwise seen from +normal).
2. 2D circle: Taubin's algebraic fit of the projected points (no essential bias,
   Chernov), again through a closed-form smallest eigenvector.
3. Geometric refinement: Levenberg-Marquardt on the in-plane orthogonal
   distances. The out-of-plane distances are minimised exactly by the plane of
   step 1; the coupling between the two blocks is second order in the noise, so
   the result is the geometric 3D circle fit to first order.

The same block structure gives the first-order sensitivity of centre and normal
to every target coordinate (:func:`circle_sensitivity`), used by the pose
uncertainty.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ._exceptions import GeometryError

# Smallest in-plane spread (as a fraction of the largest) that still defines a plane.
_COLLINEAR_RATIO = 1e-10


@dataclass(frozen=True, eq=False)
class CircleFits:
    """Circle fits of many frames (batched result of :func:`fit_circles`).

    Attributes
    ----------
    centre_mm : numpy.ndarray, shape (F, 3)
        Circle centres; NaN where no fit.
    normal : numpy.ndarray, shape (F, 3)
        Unit plane normals, counter-clockwise target order seen from +normal.
    radius_mm : numpy.ndarray, shape (F,)
        Radii.
    residuals_mm : numpy.ndarray, shape (F, n)
        Distance of each target from the fitted circle; NaN for missing targets.
    normal_residuals_mm, radial_residuals_mm : numpy.ndarray, shape (F, n)
        Signed out-of-plane and in-plane radial components of the residuals.
    count : numpy.ndarray, shape (F,), int
        Targets used per frame.
    degenerate : numpy.ndarray, shape (F,), bool
        Collinear or coincident targets, or an order that does not go round the
        circle: no fit.
    converged : numpy.ndarray, shape (F,), bool
        Geometric refinement converged.
    iterations : int
        Refinement iterations run (the same for every frame).
    basis : numpy.ndarray, shape (F, 2, 3)
        Orthonormal in-plane axes used by the fit (``basis[:, 1] = normal x basis[:, 0]``).
    """

    centre_mm: np.ndarray
    normal: np.ndarray
    radius_mm: np.ndarray
    residuals_mm: np.ndarray
    normal_residuals_mm: np.ndarray
    radial_residuals_mm: np.ndarray
    count: np.ndarray
    degenerate: np.ndarray
    converged: np.ndarray
    iterations: int
    basis: np.ndarray

    @property
    def ok(self) -> np.ndarray:
        """Frames with a circle (at least 3 targets, not degenerate), shape (F,), bool."""
        return (self.count >= 3) & ~self.degenerate


@dataclass(frozen=True, eq=False)
class Circle3D:
    """A circle in space fitted to target points.

    Attributes
    ----------
    centre_mm : numpy.ndarray, shape (3,)
        Centre.
    normal : numpy.ndarray, shape (3,)
        Unit normal; the points, in the order given, run counter-clockwise seen
        from its tip.
    radius_mm : float
        Radius.
    residuals_mm : numpy.ndarray, shape (n,)
        Distance of each point from the circle.
    converged : bool
        Whether the geometric refinement converged.
    iterations : int
        Refinement iterations.
    """

    centre_mm: np.ndarray
    normal: np.ndarray
    radius_mm: float
    residuals_mm: np.ndarray
    converged: bool
    iterations: int

    @classmethod
    def best_fit(cls, points_mm: ArrayLike) -> Circle3D:
        """Fit a circle to 3 or more points (plane, Taubin, geometric refinement).

        Parameters
        ----------
        points_mm : array_like, shape (n, 3)
            Points in mm, in ring order (the order fixes the normal's sign).

        Returns
        -------
        Circle3D

        Raises
        ------
        GeometryError
            Fewer than 3 points, non-finite values, or collinear points.

        Examples
        --------
        >>> import numpy as np
        >>> angle = np.deg2rad([0, 90, 180, 270])
        >>> ring = np.c_[200 * np.cos(angle) + 5, 200 * np.sin(angle), np.full(4, 30.0)]
        >>> circle = Circle3D.best_fit(ring)
        >>> circle.centre_mm.round(6).tolist(), round(circle.radius_mm, 6), circle.normal.round(6).tolist()
        ([5.0, 0.0, 30.0], 200.0, [0.0, 0.0, 1.0])
        """
        points = check_points(points_mm, min_count=3)
        fits = fit_circles(points[None])
        if fits.degenerate[0]:
            raise GeometryError(f"cannot fit a circle: the {len(points)} points are collinear or "
                                "coincident")
        return cls(centre_mm=fits.centre_mm[0], normal=fits.normal[0], radius_mm=float(fits.radius_mm[0]),
                   residuals_mm=fits.residuals_mm[0], converged=bool(fits.converged[0]),
                   iterations=fits.iterations)


def check_points(points_mm: ArrayLike, min_count: int = 3) -> np.ndarray:
    """Validate and return points as a float64 array of shape (n, 3).

    Parameters
    ----------
    points_mm : array_like, shape (n, 3)
        Points.
    min_count : int
        Fewest points accepted.

    Returns
    -------
    numpy.ndarray, shape (n, 3)
    """
    try:
        points = np.asarray(points_mm, dtype=float)
    except (TypeError, ValueError) as exc:
        raise GeometryError(f"points: not numeric ({exc})") from None
    if points.ndim != 2 or points.shape[1] != 3:
        raise GeometryError(f"points: expected shape (n, 3), got {points.shape}")
    if points.shape[0] < min_count:
        raise GeometryError(f"cannot fit a circle: need at least {min_count} points, got {points.shape[0]}")
    if not np.all(np.isfinite(points)):
        row = int(np.flatnonzero(~np.isfinite(points).all(axis=1))[0])
        raise GeometryError(f"points: row {row} holds a non-finite value")
    return points


# --------------------------------------------------------------------------- component algebra
# Hot-path arrays keep the frame axis last and contiguous: a vector is (3, ..., C), a
# symmetric 3x3 matrix is its 6 components (xx, yy, zz, xy, xz, yz), each (..., C). Sums over
# the few targets then add whole rows, which is much faster than reducing short inner axes.
def dot0(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot product over the leading component axis, (3, ...) x (3, ...) -> (...) (broadcasting)."""
    return np.einsum("i...,i...->...", a, b)  # one pass, no temporaries


def cross0(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the leading component axis, (3, ...) x (3, ...) -> (3, ...)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    for k, (i, j) in enumerate(((1, 2), (2, 0), (0, 1))):
        np.multiply(a[i], b[j], out=out[k])
        out[k] -= a[j] * b[i]
    return out


def _normalise0(a: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return a / np.sqrt(dot0(a, a))


def _adjugate6(s: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    """Adjugate of symmetric 3x3 matrices given as (xx, yy, zz, xy, xz, yz) components."""
    a, d, f, b, c, e = s
    return (d * f - e * e, a * f - c * c, a * d - b * b, c * e - b * f, b * e - c * d, b * c - a * e)


def _smallest_eigenvector6(s: tuple[np.ndarray, ...], adjugate: tuple[np.ndarray, ...] | None = None
                           ) -> np.ndarray:
    """Eigenvector of the smallest eigenvalue of PSD 3x3 matrices (well separated), (3, C).

    ``adj(M) = sum_k (product of the other two eigenvalues) v_k v_k^T`` is dominated by
    the smallest eigenvalue's vector; its column with the largest diagonal is the
    best-conditioned multiple of it. ``adjugate``: ``adj(M)`` when the caller has it.
    """
    a00, a11, a22, a01, a02, a12 = _adjugate6(s) if adjugate is None else adjugate
    pick1 = (a11 >= a00) & (a11 >= a22)
    pick2 = ~pick1 & (a22 >= a00)
    col = np.empty((3,) + a00.shape)
    for k, (first, second, third) in enumerate(((a00, a01, a02), (a01, a11, a12), (a02, a12, a22))):
        np.copyto(col[k], first)
        np.copyto(col[k], second, where=pick1)
        np.copyto(col[k], third, where=pick2)
    return _normalise0(col)


def _solve6(s: tuple[np.ndarray, ...], rhs) -> np.ndarray:
    """Solve symmetric 3x3 systems, components (..., C) and rhs (3, ..., C) -> (3, ..., C)."""
    a00, a11, a22, a01, a02, a12 = _adjugate6(s)
    det = s[0] * a00 + s[3] * a01 + s[4] * a02
    out = np.empty((3,) + np.broadcast_shapes(rhs[0].shape, det.shape))
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):  # singular: no-fit frames
        inv_det = 1.0 / det
        for k, (c0, c1, c2) in enumerate(((a00, a01, a02), (a01, a11, a12), (a02, a12, a22))):
            np.multiply(c0 * inv_det, rhs[0], out=out[k])
            out[k] += (c1 * inv_det) * rhs[1]
            out[k] += (c2 * inv_det) * rhs[2]
    return out


def _moments6(a) -> tuple[np.ndarray, ...]:
    """Components of sum_i a_i a_i^T for a (3, n, C) (or three (n, C) arrays) -> 6 arrays (C,)."""
    def inner(x, y):
        return np.einsum("n...,n...->...", x, y)

    return (inner(a[0], a[0]), inner(a[1], a[1]), inner(a[2], a[2]), inner(a[0], a[1]), inner(a[0], a[2]),
            inner(a[1], a[2]))


def _next_present(use: np.ndarray) -> np.ndarray:
    """Index of the next present target in listed (cyclic) order, shape (n, C)."""
    n = use.shape[0]
    index = np.arange(n)
    following = np.broadcast_to(index[:, None], use.shape).copy()
    for step in range(n - 1, 0, -1):  # loop over ring offsets (n small), not frames
        candidate = (index + step) % n
        following = np.where(use[candidate], candidate[:, None], following)
    return following


@dataclass(frozen=True, eq=False)
class RingFit:
    """Circle fits in component layout (frame axis last) — the internal hot-path result.

    Attributes
    ----------
    centre : (3, C) ; normal : (3, C) ; axis_u, axis_v : (3, C) in-plane axes
    radius : (C,) ; normal_res, radial_res : (n, C), NaN where unused
    use : (n, C) bool ; count : (C,) ; ok, degenerate, converged : (C,) bool ; iterations : int
    offset_u, offset_v, distance : (n, C)
        Each target's in-plane offset from the fitted centre along ``axis_u``, ``axis_v``
        and its in-plane distance from it (what the gains of :func:`ring_gains` need).
    """

    centre: np.ndarray
    normal: np.ndarray
    axis_u: np.ndarray
    axis_v: np.ndarray
    radius: np.ndarray
    normal_res: np.ndarray
    radial_res: np.ndarray
    use: np.ndarray
    count: np.ndarray
    ok: np.ndarray
    degenerate: np.ndarray
    converged: np.ndarray
    iterations: int
    offset_u: np.ndarray
    offset_v: np.ndarray
    distance: np.ndarray


def fit_rings(points: np.ndarray, use: np.ndarray, *, max_iterations: int = 20,
              tolerance: float = 1e-7) -> RingFit:
    """Fit circles in component layout: points (3, n, C), use (n, C) bool.

    See the module docstring for the algorithm; :func:`fit_circles` is the
    (F, n, 3) front end.
    """
    full = bool(use.all())  # every target present: masks and weights are identities (fast path)
    n_targets = use.shape[0]
    if full:
        weight = None
        count = np.full(use.shape[1:], n_targets)
        pts = points
        centroid = points.sum(axis=1) / n_targets  # -> (3, C)
        centred = points - centroid[:, None, :]  # -> (3, n, C)
    else:
        weight = use.astype(float)
        count = use.sum(axis=0)
        pts = np.where(use[None], points, 0.0)
        centroid = pts.sum(axis=1) / np.maximum(count, 1)
        centred = pts - centroid[:, None, :]
        centred *= weight
    n_safe = n_targets if full else np.maximum(count, 1)

    # 1. plane: smallest eigenvector of the scatter, sign from Newell's area vector
    scatter = _moments6(centred)
    following = (np.roll(centred, -1, axis=1) if full
                 else np.take_along_axis(centred, _next_present(use)[None], axis=1))
    area = cross0(centred, following).sum(axis=1)  # -> (3, C)
    adj = _adjugate6(scatter)
    normal = _smallest_eigenvector6(scatter, adj)
    side = dot0(normal, area)
    np.negative(normal, out=normal, where=side < 0)
    trace = scatter[0] + scatter[1] + scatter[2]
    with np.errstate(invalid="ignore"):
        flat = ~(adj[0] + adj[1] + adj[2] > _COLLINEAR_RATIO * trace**2)  # lambda1*lambda2 ~ 0
        no_winding = ~(np.abs(side) > 1e-6 * trace)  # the listed order must go round the ring
    degenerate = (count >= 3) & (flat | no_winding | ~np.isfinite(normal).all(axis=0))

    # in-plane axes: toward the first present target, then normal x that
    if full:
        toward = centred[:, 0]
    else:
        first = np.argmax(use, axis=0)
        toward = np.take_along_axis(centred, first[None, None, :], axis=1)[:, 0]  # -> (3, C)
    axis_u = _normalise0(toward - dot0(toward, normal) * normal)
    axis_v = cross0(normal, axis_u)
    u = dot0(centred, axis_u[:, None, :])  # -> (n, C), 0 where unused
    v = dot0(centred, axis_v[:, None, :])

    # 2. Taubin: smallest eigenvector of the moment matrix of (z0, u, v)
    zsq = u * u + v * v
    z_mean = zsq.sum(axis=0) / n_safe
    with np.errstate(invalid="ignore", divide="ignore"):
        root = 2.0 * np.sqrt(z_mean)
        z0 = (zsq - z_mean) / root
        if weight is not None:
            z0 *= weight
        coeff = _smallest_eigenvector6(_moments6((z0, u, v)))
        a0 = coeff[0] / root
        a3 = -z_mean * a0
        centre_u = -coeff[1] / (2.0 * a0)
        centre_v = -coeff[2] / (2.0 * a0)
        radius = np.sqrt(coeff[1] ** 2 + coeff[2] ** 2 - 4.0 * a0 * a3) / (2.0 * np.abs(a0))
        sane = np.isfinite(radius) & (radius < 1e6 * np.sqrt(np.maximum(trace, 0.0)) + 1.0)
    degenerate |= (count >= 3) & ~sane
    ok = (count >= 3) & ~degenerate

    # 3. geometric Levenberg-Marquardt on the in-plane distances (centre_u, centre_v, radius)
    params = np.where(ok, np.stack([centre_u, centre_v, radius]), 0.0)  # -> (3, C)
    params, res, du, dv, rho, converged, iterations = _geometric_fit(
        u, v, use, weight, count, ok, params, max_iterations, tolerance)

    centre = centroid + params[0] * axis_u + params[1] * axis_v
    # residuals: out of plane, the height over the fitted plane (the centre lies in it); in plane, the
    # last evaluated distance from the circle
    normal_res = dot0(centred, normal[:, None, :])
    radial_res = res
    unused = ~ok if full else ~use | ~ok
    normal_res[..., unused] = np.nan
    radial_res[..., unused] = np.nan
    nan3 = np.where(ok, 0.0, np.nan)
    return RingFit(centre=centre + nan3, normal=normal + nan3, axis_u=axis_u, axis_v=axis_v,
                   radius=params[2] + nan3, normal_res=normal_res, radial_res=radial_res, use=use & ok,
                   count=count, ok=ok, degenerate=degenerate, converged=converged & ok,
                   iterations=iterations, offset_u=du, offset_v=dv, distance=rho)


@dataclass(frozen=True, eq=False)
class RingGains:
    """Least-squares gains of a ring fit, ``d params = -G (d residual / d points) d points``.

    Attributes
    ----------
    plane : numpy.ndarray, shape (3, n, C)
        ``(J_n^T J_n)^-1 J_n^T`` for the plane block (offset along the normal, tilts
        toward ``axis_u`` and ``axis_v``), from the out-of-plane residuals.
    in_plane : numpy.ndarray, shape (3, n, C)
        ``(J_r^T J_r)^-1 J_r^T`` for the in-plane block (centre along ``axis_u``,
        ``axis_v``, radius), from the radial residuals.
    radial : numpy.ndarray, shape (3, n, C)
        Unit radial direction of each target (zero for unused targets).
    """

    plane: np.ndarray
    in_plane: np.ndarray
    radial: np.ndarray


def _geometric_fit(u: np.ndarray, v: np.ndarray, use: np.ndarray, weight: np.ndarray | None,
                   count: np.ndarray, ok: np.ndarray, params: np.ndarray, max_iterations: int,
                   tolerance: float) -> tuple[np.ndarray, ...]:
    """Levenberg-Marquardt on the in-plane distances, every frame at once (step 3 of :func:`fit_rings`).

    ``params`` (3, C) starts at Taubin's (centre_u, centre_v, radius); frames not ``ok`` stay
    where they are. Returns the parameters, the last residuals, offsets and distances (n, C), the
    converged mask (C,) and the iterations run.
    """
    damping = np.full(count.shape, 1e-6)
    converged = np.zeros(count.shape, dtype=bool)
    active = ok.copy()
    count_f = count.astype(float)
    jr = -1.0 if weight is None else -weight

    def evaluate(p: np.ndarray) -> tuple[np.ndarray, ...]:
        du = u - p[0]
        dv = v - p[1]
        rho = np.sqrt(du * du + dv * dv)  # no overflow risk at mm scale; cheaper than hypot
        res = rho - p[2]
        if weight is not None:
            res *= weight
        return np.einsum("nc,nc->c", res, res), res, du, dv, rho

    cost, res, du, dv, rho = evaluate(params)
    iterations = 0
    for iterations in range(1, max_iterations + 1):  # noqa: B007 - loop over iterations, not frames
        with np.errstate(invalid="ignore", divide="ignore"):
            inv_rho = 1.0 / rho
            ju, jv = -du * inv_rho, -dv * inv_rho
        if weight is not None:
            ju, jv = np.where(use, ju, 0.0), np.where(use, jv, 0.0)
        jtj = _moments6((ju, jv, np.broadcast_to(jr, ju.shape)))
        grad = (np.einsum("nc,nc->c", ju, res), np.einsum("nc,nc->c", jv, res),
                -res.sum(axis=0) if weight is None else np.einsum("nc,nc->c", jr, res))
        scale = 1.0 + damping
        step = _solve6((jtj[0] * scale, jtj[1] * scale, count_f * scale, *jtj[3:]), grad)
        np.negative(step, out=step)
        step[:, ~active] = 0.0
        trial = params + step
        trial_cost, trial_res, trial_du, trial_dv, trial_rho = evaluate(trial)
        better = active & np.isfinite(trial_cost) & (trial_cost <= cost)
        if better.all():  # every frame accepted the step: take the trial as is
            params, cost, res, du, dv, rho = trial, trial_cost, trial_res, trial_du, trial_dv, trial_rho
        else:
            params = np.where(better, trial, params)
            cost = np.where(better, trial_cost, cost)
            res = np.where(better, trial_res, res)
            du = np.where(better, trial_du, du)
            dv = np.where(better, trial_dv, dv)
            rho = np.where(better, trial_rho, rho)
        damping = np.where(better, np.maximum(damping * 0.1, 1e-12), damping * 10.0)
        small = np.abs(step).max(axis=0) <= tolerance * np.maximum(np.abs(params[2]), 1.0)
        converged |= active & small
        active &= ~converged & (damping < 1e8)
        if not active.any():
            break
    return params, res, du, dv, rho, converged, iterations


def ring_gains(fit: RingFit, points: np.ndarray) -> RingGains:
    """Gauss-Newton gains of the two blocks at the solution (implicit-function theorem).

    Parameters
    ----------
    fit : RingFit
        Result of :func:`fit_rings` on ``points``.
    points : numpy.ndarray, shape (3, n, C)
        The fitted points (the fit carries their in-plane offsets from the centre).

    Returns
    -------
    RingGains
        Zero in frames without a ring.
    """
    del points  # the fit's offsets are those of these points
    use = fit.use
    weight = use.astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        inv_distance = np.where(use, 1.0 / fit.distance, 0.0)
    radial_u, radial_v = fit.offset_u * inv_distance, fit.offset_v * inv_distance  # -> (n, C)
    radial = radial_u * fit.axis_u[:, None, :] + radial_v * fit.axis_v[:, None, :]  # -> (3, n, C)
    # plane block: residual_i = (p_i - c) . n ; params (c_n, t_u, t_v), rows (-1, offset.u, offset.v)
    jn = (-weight, fit.offset_u * weight, fit.offset_v * weight)
    # in-plane block: residual_i = |w_i| - r ; params (c_u, c_v, r)
    jr = (-radial_u, -radial_v, jn[0])
    ok = fit.ok
    return RingGains(plane=np.where(ok, _solve6(_moments6(jn), jn), 0.0),
                     in_plane=np.where(ok, _solve6(_moments6(jr), jr), 0.0), radial=radial)


def ring_sensitivity(fit: RingFit, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First-order sensitivity of centre and normal to every target coordinate.

    Parameters
    ----------
    fit : RingFit
        Result of :func:`fit_rings` on ``points``.
    points : numpy.ndarray, shape (3, n, C)
        The fitted points.

    Returns
    -------
    d_centre, d_normal : numpy.ndarray, shape (3, 3, n, C)
        ``d[a, k, i, c] = d centre_a / d point_i,k`` (and likewise for the normal) in
        frame ``c``; zero for unused targets and frames without a fit.
    """
    gains = ring_gains(fit, points)
    gn, gr, radial = gains.plane, gains.in_plane, gains.radial
    normal = np.nan_to_num(fit.normal)
    axis_u, axis_v = fit.axis_u, fit.axis_v
    # d params / d p_i = -G[:, i] (x) (d residual_i / d p_i): n (plane), radial (in-plane)
    centre_dir = -(gr[0] * axis_u[:, None, :] + gr[1] * axis_v[:, None, :])  # -> (3, n, C)
    d_centre = (centre_dir[:, None] * radial[None]
                - gn[0] * normal[:, None, None, :] * normal[None, :, None, :])  # -> (3, 3, n, C)
    tilt_dir = -(gn[1] * axis_u[:, None, :] + gn[2] * axis_v[:, None, :])
    d_normal = tilt_dir[:, None] * normal[None, :, None, :]
    return d_centre, d_normal


# --------------------------------------------------------------------------- (F, n, 3) front end
def fit_circles(points_mm: ArrayLike, mask: ArrayLike | None = None, *, max_iterations: int = 20,
                tolerance: float = 1e-7) -> CircleFits:
    """Fit one circle per frame to (F, n, 3) points, vectorised over frames.

    Parameters
    ----------
    points_mm : array_like, shape (F, n, 3)
        Points of each frame, in ring order; NaN marks a missing target.
    mask : array_like of bool, shape (F, n), optional
        Targets to use; default: the finite ones.
    max_iterations : int
        Cap on geometric refinement iterations.
    tolerance : float
        Convergence: largest parameter step below ``tolerance * radius`` (Gauss-Newton
        converges quadratically, so the error left after such a step is ~1e-12 mm).

    Returns
    -------
    CircleFits
        Frames with fewer than 3 targets or degenerate geometry carry NaN.
    """
    points = np.asarray(points_mm, dtype=float)
    if points.ndim != 3 or points.shape[2] != 3:
        raise GeometryError(f"points: expected shape (F, n, 3), got {points.shape}")
    use = np.isfinite(points).all(axis=2)
    if mask is not None:
        use &= np.asarray(mask, dtype=bool)
    fit = fit_rings(np.ascontiguousarray(points.transpose(2, 1, 0)), np.ascontiguousarray(use.T),
                    max_iterations=max_iterations, tolerance=tolerance)
    normal_res, radial_res = fit.normal_res.T, fit.radial_res.T
    return CircleFits(centre_mm=fit.centre.T, normal=fit.normal.T, radius_mm=fit.radius,
                      residuals_mm=np.hypot(normal_res, radial_res), normal_residuals_mm=normal_res,
                      radial_residuals_mm=radial_res, count=fit.count, degenerate=fit.degenerate,
                      converged=fit.converged, iterations=fit.iterations,
                      basis=np.stack([fit.axis_u.T, fit.axis_v.T], axis=1))


def circle_sensitivity(points_mm: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """First-order sensitivity of fitted centres and normals to the target coordinates.

    Parameters
    ----------
    points_mm : array_like, shape (F, n, 3)
        Points (NaN for missing targets).

    Returns
    -------
    d_centre, d_normal : numpy.ndarray, shape (F, n, 3, 3)
        ``d_centre[f, i, a, k] = d centre_a / d point_i,k``.
    """
    points = np.ascontiguousarray(np.asarray(points_mm, dtype=float).transpose(2, 1, 0))
    use = np.isfinite(points).all(axis=0)
    fit = fit_rings(points, use)
    d_centre, d_normal = ring_sensitivity(fit, points)
    return d_centre.transpose(3, 2, 0, 1), d_normal.transpose(3, 2, 0, 1)


def residual_gate(residuals_mm: np.ndarray, sigma_mm: np.ndarray, k: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flag frames with a target farther than ``k`` sigma from its fitted circle.

    Parameters
    ----------
    residuals_mm : numpy.ndarray, shape (F, n)
        Distances from the circle (NaN for missing targets).
    sigma_mm : numpy.ndarray, shape (F, n)
        Standard uncertainty of each target (per coordinate).
    k : float
        Gate width in sigmas.

    Returns
    -------
    flagged : numpy.ndarray, shape (F,), bool
    worst : numpy.ndarray, shape (F,), int
        Index of the target with the largest normalised residual (-1 when none).
    ratio : numpy.ndarray, shape (F,)
        Largest ``residual / sigma`` per frame (NaN when no residuals).
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        normalised = residuals_mm / sigma_mm
    filled = np.where(np.isfinite(normalised), normalised, -np.inf)
    worst = np.argmax(filled, axis=1)
    ratio = np.take_along_axis(filled, worst[:, None], axis=1)[:, 0]
    has = np.isfinite(ratio)
    worst = np.where(has, worst, -1)
    ratio = np.where(has, ratio, np.nan)
    return has & (ratio > k), worst, ratio
