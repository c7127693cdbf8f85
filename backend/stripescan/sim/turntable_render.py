"""Image formation on the simulated turntable: a mesh part's cut by the laser plane.

The part is its radial map ``r(theta, z)`` (:mod:`stripescan.parts.radial`, object
frame, about the turntable's axis): at plate angle ``a`` the laser plane ``y_t = 0``
cuts it, in the half-plane that faces the laser's apex (``x_t > 0``, object angle
``a``), along the profile ``x_t = r(a, z_t)``, sampled along ``z_t`` (image columns run
up the axis). The rest is :mod:`stripescan.sim.render`'s physics through a
:class:`~stripescan.sim.cut.Cut`:

- normals from the map's gradient, ``n ~ e_rho - (dr/dtheta / rho) e_theta -
  (dr/dz) e_z``;
- the laser's shadow inside the plane: the profile is a height field ``x_t(z_t)`` seen
  from the apex (:func:`~stripescan.sim.occlusion.laser_lit` with the axes swapped);
- the camera's occlusion: the ray from the surface point to the camera centre is
  marched through the part's bounding cylinder, hidden where ``rho < r(theta, z)``;
- the part's static speckle on its unrolled surface ``(u, v) = (rho theta, z)``
  (object frame; one seam at theta = +-180 deg).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from stripescan.geometry.calibration import Calibration
from stripescan.parts.radial import RadialMap
from stripescan.sim.cut import Cut
from stripescan.sim.occlusion import laser_lit

Array = npt.NDArray[np.float64]


def along_samples(cal: Calibration, *, samples: int) -> Array:
    """(samples,) heights z_t of the profile's samples, mm: the laser plane's points seen
    by the image's side columns, with a 10 % margin."""
    rows = np.array([0.0, cal.height / 2, cal.height - 1.0] * 2)
    cols = np.array([-2.0] * 3 + [cal.width + 1.0] * 3)
    pts = cal.pixel_to_laser_plane(rows, cols)
    z0, z1 = float(np.nanmin(pts[:, 2])), float(np.nanmax(pts[:, 2]))
    pad = 0.1 * (z1 - z0)
    return np.linspace(z0 - pad, z1 + pad, samples)


def _slope(f: Array, f_minus: Array, f_plus: Array, step: float) -> Array:
    """Central difference, one-sided where a neighbour is off the part, 0 where both are."""
    d = (f_plus - f_minus) / (2 * step)
    d = np.where(np.isnan(d), (f_plus - f) / step, d)
    d = np.where(np.isnan(d), (f - f_minus) / step, d)
    return np.nan_to_num(d)


def radial_normals(radial: RadialMap, points_t: Array, angle_deg: float) -> Array:
    """(K, 3) unit outward normals of the part at turntable-frame points on its surface.

    Args:
        radial: the part's radial map.
        points_t: (K, 3) surface points, turntable frame, mm.
        angle_deg: the plate's angle, deg.
    """
    th_t = np.arctan2(points_t[:, 1], points_t[:, 0])
    th, z = th_t + np.radians(angle_deg), points_t[:, 2]
    rho = np.maximum(np.hypot(points_t[:, 0], points_t[:, 1]), 1e-6)
    et, ez = radial.dtheta_rad, radial.dz_mm
    r0 = radial.radius(th, z)
    r_th = _slope(r0, radial.radius(th - et, z), radial.radius(th + et, z), et)
    r_z = _slope(r0, radial.radius(th, z - ez), radial.radius(th, z + ez), ez)
    c, s = np.cos(th_t), np.sin(th_t)
    n_rho, n_th = np.ones_like(rho), -r_th / rho
    n = np.stack([n_rho * c - n_th * s, n_rho * s + n_th * c, -r_z], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def camera_clear(radial: RadialMap, cal: Calibration, points_t: Array, angle_deg: float, *,
                 steps: int = 40) -> npt.NDArray[np.bool_]:
    """(N,) the ray from each point to the camera centre stays outside the part.

    The ray is sampled from the point (geometrically: dense next to it, where grazing
    rays decide) to where it leaves the part's bounding cylinder.

    Args:
        radial: the part's radial map.
        cal: gives the camera centre ``t``, turntable frame, mm.
        points_t: (N, 3) points, turntable frame, mm.
        angle_deg: the plate's angle, deg.
        steps: samples per ray.
    """
    P = points_t
    D = cal.t - P
    R, z_top = radial.r_max_mm + 0.05, radial.z_max_mm + 0.05
    a = np.maximum(D[:, 0] ** 2 + D[:, 1] ** 2, 1e-12)
    b = 2 * (P[:, 0] * D[:, 0] + P[:, 1] * D[:, 1])
    c = P[:, 0] ** 2 + P[:, 1] ** 2 - R**2
    t_cyl = (-b + np.sqrt(np.maximum(b * b - 4 * a * c, 0.0))) / (2 * a)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_slab = np.where(D[:, 2] > 0, (z_top - P[:, 2]) / D[:, 2],
                          np.where(D[:, 2] < 0, -P[:, 2] / D[:, 2], np.inf))
    t_end = np.clip(np.minimum(t_cyl, t_slab), 0.0, 1.0)
    t = np.geomspace(0.002, 1.0, steps)[:, None] * t_end[None, :]
    X = P[None, :, :] + t[..., None] * D[None, :, :]
    rho = np.hypot(X[..., 0], X[..., 1])
    r = radial.radius(np.arctan2(X[..., 1], X[..., 0]) + np.radians(angle_deg), X[..., 2])
    return ~np.any(np.nan_to_num(r, nan=-np.inf) > rho + 1e-3, axis=0)


def radial_cut(radial: RadialMap, cal: Calibration, along_mm: Array, angle_deg: float,
               apex: Array) -> Cut:
    """The laser plane's cut through the part at plate angle ``angle_deg``.

    Args:
        radial: the part's radial map.
        cal: the turntable's (rotary) calibration, sensor frame = turntable frame.
        along_mm: (M,) ascending heights z_t of the profile's samples, mm.
        angle_deg: the plate's angle, deg.
        apex: (3,) the laser fan's apex, turntable frame, mm (in the plane y_t = 0).
    """
    a = float(np.radians(angle_deg))
    apex_swapped = np.array([apex[2], 0.0, apex[0]])  # the profile as a height field x_t(z_t)

    def point_at(z: Array) -> Array:
        return np.stack([radial.radius(np.full_like(z, a), z), np.zeros_like(z), z], axis=-1)

    def field_uv(points_t: Array) -> tuple[Array, Array]:
        p = cal.sensor_to_part(points_t, angle_deg)
        return np.hypot(p[..., 0], p[..., 1]) * np.arctan2(p[..., 1], p[..., 0]), p[..., 2]

    return Cut(
        along_mm=along_mm, point_at=point_at,
        normal_at=lambda P: radial_normals(radial, P, angle_deg),
        lit=lambda P: laser_lit(P[:, 2], P[:, 0], apex_swapped),
        seen=lambda P: camera_clear(radial, cal, P, angle_deg), field_uv=field_uv)
