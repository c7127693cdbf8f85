"""Plane, ray and motion fits against synthetic ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from stripescan.geometry.planefit import (
    fit_motion,
    fit_plane_lsq,
    fit_plane_ransac,
    intersect_rays_plane,
    oriented_plane,
    plane_distances,
)


def _plane_points(n: np.ndarray, d: float, count: int, noise_mm: float, seed: int) -> np.ndarray:
    """(count, 3) points on ``n . X = d`` spread over 100 mm, with normal noise."""
    rng = np.random.default_rng(seed)
    u = np.cross(n, [0.0, 0.0, 1.0] if abs(n[2]) < 0.9 else [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    a, b = rng.uniform(-50, 50, (2, count))
    return d * n + a[:, None] * u + b[:, None] * v + rng.normal(0, noise_mm, count)[:, None] * n


TRUE_N = np.array([0.6, -0.3, 0.74]) / np.linalg.norm([0.6, -0.3, 0.74])


def test_ransac_recovers_a_noisy_plane_through_outliers() -> None:
    pts = _plane_points(TRUE_N, 150.0, 2000, 0.05, seed=1)
    rng = np.random.default_rng(2)
    outliers = pts[:300] + rng.uniform(3.0, 30.0, (300, 1)) * TRUE_N  # 15 % off the plane
    fit = fit_plane_ransac(np.concatenate([outliers, pts[300:]]), threshold_mm=0.5)
    assert np.degrees(np.arccos(fit.normal @ TRUE_N)) < 0.05
    assert fit.d_mm == pytest.approx(150.0, abs=0.01)
    assert fit.sigma_mm == pytest.approx(0.05, rel=0.1)
    assert not fit.inliers[:300].any() and fit.inliers[300:].all()
    plain = fit_plane_lsq(np.concatenate([outliers, pts[300:]]))  # least squares alone is off
    assert abs(plain[1] - 150.0) > 0.5


def test_lsq_plane_is_the_svd_plane_and_orientation_makes_d_positive() -> None:
    pts = _plane_points(-TRUE_N, -80.0, 500, 0.2, seed=3)  # the same plane, written upside down
    n, d = fit_plane_lsq(pts)
    assert d > 0 and d == pytest.approx(80.0, abs=0.05)
    assert np.linalg.norm(n) == pytest.approx(1.0)
    c = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - c)
    assert abs(n @ vt[2]) == pytest.approx(1.0, abs=1e-12)
    n2, d2 = oriented_plane(np.array([0.0, 0.0, 2.0]), -10.0)  # z = -5 is -z = 5
    assert list(n2) == [0.0, 0.0, -1.0] and d2 == 5.0


def test_points_on_a_line_give_no_plane() -> None:
    line = np.outer(np.linspace(0, 10, 20), [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="one line"):
        fit_plane_lsq(line)
    with pytest.raises(ValueError, match="one line"):
        fit_plane_ransac(line)


def test_rays_meet_the_plane_where_the_points_were() -> None:
    pts = _plane_points(TRUE_N, 150.0, 50, 0.0, seed=4)
    rays = pts / pts[:, 2:3]  # (x/z, y/z, 1), as from a pinhole camera
    hit = intersect_rays_plane(rays, TRUE_N, 150.0)
    np.testing.assert_allclose(hit, pts, atol=1e-9)
    assert np.abs(plane_distances(hit, TRUE_N, 150.0)).max() < 1e-9
    behind = intersect_rays_plane(-rays[:1], TRUE_N, 150.0)
    assert np.isnan(behind).all()


def test_motion_fit_recovers_the_common_velocity_of_two_placements() -> None:
    v = np.array([0.1, 0.95, -0.3]) / np.linalg.norm([0.1, 0.95, -0.3])
    s = np.array([0.0, 5.0, 12.0])
    a = np.array([3.0, -4.0, 250.0]) + s[:, None] * v * 1.002
    b = np.array([-30.0, 10.0, 280.0]) + s[:2, None] * v * 1.002
    fit = fit_motion([(a, s), (b, s[:2])])
    assert np.degrees(np.arccos(fit.direction @ v)) < 1e-6
    assert fit.speed == pytest.approx(1.002)
    assert fit.rms_mm < 1e-9
    with pytest.raises(ValueError, match="two different stage positions"):
        fit_motion([(a[:1], s[:1])])
