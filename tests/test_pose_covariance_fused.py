"""The fused first-order pose covariance equals J diag(sigma^2) J^T of the explicit Jacobians."""

from __future__ import annotations

import numpy as np

from metro.core import matrices_from_poses

# private on purpose: the fused covariance is compared with the per-step Jacobians of the batched kernels,
# which derive_poses does not expose
from metro.metrology._circle import fit_rings
from metro.metrology._frames import compose, pose_covariance, pose_jacobians, ring_frame, ring_frame_jacobian
from metro.metrology._uncertainty import covariance_from_jacobian


def _ring_points(rng, poses, angles_deg, radius_mm=300.0, noise_mm=0.05):
    """(3, n, C) targets of a ring carried by the given target2cam poses, with noise."""
    angle = np.deg2rad(angles_deg)
    ring = np.stack([radius_mm * np.cos(angle), radius_mm * np.sin(angle), np.zeros(angle.size)])
    matrices = matrices_from_poses(poses)
    points = np.einsum("cij,jn->inc", matrices[:, :3, :3], ring) + matrices[:, :3, 3].T[:, None]
    return np.ascontiguousarray(points + rng.normal(size=points.shape) * noise_mm)


def test_fused_covariance_equals_the_jacobian_product(rng):
    frames = 300
    base = _ring_points(rng, np.tile([100, -2000, 900, -70, 5, 10.0], (frames, 1))
                        + rng.normal(size=(frames, 6)), [0, 80, 170, 275])
    platform = _ring_points(rng, np.tile([100, -2000, 1400, -70, 5, 10.0], (frames, 1))
                            + rng.normal(size=(frames, 6)) * 5, [10, 95, 190, 280, 330])
    base[:, 2, 3] = np.nan  # a missing base target
    platform[:, 1, 7] = np.nan  # a missing platform target
    platform[:, 0, 9] = np.nan  # the x-axis target missing: no frame
    base_sigma = rng.uniform(0.001, 0.02, base.shape)  # anisotropic, per target
    platform_sigma = rng.uniform(0.001, 0.02, platform.shape)
    platform_sigma[:, :, 11] = np.nan  # no sigma: contributes nothing
    base_k = matrices_from_poses([1, 2, 3, 4, 5, 6.0])[0]
    platform_k = matrices_from_poses([-3, 1, 7, -2, 1, 30.0])[0]
    fit_b = fit_rings(base, np.isfinite(base).all(axis=0))
    fit_p = fit_rings(platform, np.isfinite(platform).all(axis=0))
    frame_b, frame_p = ring_frame(fit_b, base), ring_frame(fit_p, platform)
    chain = compose(frame_b, frame_p, base_k, platform_k)
    jacobians = pose_jacobians(chain, ring_frame_jacobian(fit_b, frame_b, base),
                               ring_frame_jacobian(fit_p, frame_p, platform))
    expected = covariance_from_jacobian(list(jacobians), [base_sigma, platform_sigma])
    fused = pose_covariance(chain, [(fit_b, frame_b, base, base_sigma), (fit_p, frame_p, platform,
                                                                           platform_sigma)])
    ok = frame_b.ok & frame_p.ok
    assert ok.sum() == frames - 1
    assert np.isfinite(fused[ok]).all()
    scale = np.sqrt(np.einsum("cii->ci", expected[ok]))
    np.testing.assert_allclose(fused[ok] / (scale[:, :, None] * scale[:, None, :]),
                               expected[ok] / (scale[:, :, None] * scale[:, None, :]), rtol=0, atol=1e-12)
