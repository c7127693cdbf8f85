"""Image formation of the simulated sensor: part + laser + camera -> one frame.

Physics, per image column (all columns at once, vectorised):

1. The laser plane cuts the part along a profile; it is sampled densely in x.
2. Laser shadow: inside the plane, a sample is lit when no other sample lies
   between it and the fan's apex (the apex's view angle must keep growing
   outward: a running maximum).
3. Camera occlusion (self-block): the ray from the sample to the camera centre
   is marched over the height field; a sample is hidden when the ray passes
   under the surface.
4. Each image column's surface point is found on the lit, visible profile
   (interpolation, then Newton steps on col(x) = c, so the ground truth is the
   exact projection of an exact surface point).
5. Radiometry: the line's power per length (fan, 1/d), the Gaussian thickness
   (beam caustic, M^2), the incidence cosine, the BRDF (Lambert + Cook-Torrance
   GGX with Schlick Fresnel and Smith masking), the camera equation
   E_pix = L pi / (4 N^2) cos^4(alpha) and photons -> electrons (QE).
6. Geometry of the stripe in the image: the thickness across the line is
   projected on the surface (stretched by incidence) and foreshortened by the
   camera: sigma_row = sigma_u * |d row / d u| from the projection of a small
   step across the line on the surface; lens blur and pixel area add in
   quadrature.
7. The scattering tail (subsurface in resin, haze on metal) is the core
   convolved with exp(-|d|/l)/(2l), in closed form (an exponentially modified
   Gaussian on both sides); speckle multiplies the signal.
8. The sensor: dark current, shot and read noise, blooming, full well, gain,
   black level, 8-bit quantisation (:mod:`stripescan.hardware.sensor`).

Only a band of rows around the stripe is computed per column; the rest of the
frame is the sensor's dark level with its noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.special import erfc, erfcx

from stripescan.geometry.calibration import Calibration
from stripescan.hardware.devices import FrameTruth
from stripescan.hardware.laser import LaserModel
from stripescan.hardware.sensor import SensorModel
from stripescan.parts.manifest import Part
from stripescan.parts.material import Material

Array = npt.NDArray[np.float64]

VISIBLE, OFF_PART, LASER_SHADOW, CAMERA_OCCLUDED, OUTSIDE_IMAGE = range(5)


@dataclass(frozen=True)
class Optics:
    """The camera lens.

    Attributes:
        focal_mm: focal length, mm (the paper's lens: 4-12 mm).
        f_number: aperture N.
        blur_px: sigma of the lens' point spread (defocus + aberrations), px.
    """

    focal_mm: float = 12.0
    f_number: float = 8.0
    blur_px: float = 0.6


def brdf(material: Material, n: Array, l_dir: Array, v_dir: Array) -> Array:
    """Reflectance f_r (1/sr): Lambertian albedo plus a Cook-Torrance GGX lobe.

    Args:
        material: the surface.
        n, l_dir, v_dir: (N, 3) unit normal, direction to the light, direction to the camera.
    """
    nl = np.clip(np.sum(n * l_dir, axis=-1), 1e-6, 1.0)
    nv = np.clip(np.sum(n * v_dir, axis=-1), 1e-6, 1.0)
    h = l_dir + v_dir
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    nh = np.clip(np.sum(n * h, axis=-1), 0.0, 1.0)
    vh = np.clip(np.sum(v_dir * h, axis=-1), 0.0, 1.0)
    a2 = material.roughness**2
    d = a2 / (np.pi * (nh * nh * (a2 - 1.0) + 1.0) ** 2)
    f = material.specular_f0 + (1.0 - material.specular_f0) * (1.0 - vh) ** 5

    def g1(c: Array) -> Array:
        return 2.0 * c / (c + np.sqrt(a2 + (1.0 - a2) * c * c))

    spec = d * f * g1(nl) * g1(nv) / (4.0 * nl * nv)
    return material.albedo / np.pi + spec


def scatter_profile(r: Array, sigma: Array, length: Array) -> Array:
    """A unit-peak Gaussian of ``sigma`` convolved with exp(-|d|/l)/(2l), at offsets r.

    Closed form (both one-sided exponentially modified Gaussians), evaluated with
    erfcx where the plain form would overflow. Integrates to sqrt(2 pi) sigma,
    like the Gaussian itself.
    """
    r, sigma, length = np.broadcast_arrays(np.asarray(r, float), np.asarray(sigma, float),
                                           np.asarray(length, float))
    s_over_l = sigma / length
    out = np.zeros(r.shape)
    g = np.exp(-0.5 * (r / sigma) ** 2)
    for sign in (-1.0, 1.0):
        a = (s_over_l + sign * r / sigma) / np.sqrt(2.0)
        pos = a >= 0.0
        out[pos] += g[pos] * erfcx(a[pos])
        neg = ~pos
        out[neg] += np.exp(0.5 * s_over_l[neg] ** 2 + sign * r[neg] / length[neg]) * erfc(a[neg])
    return np.sqrt(2 * np.pi) * sigma / (4.0 * length) * out


def band_half_rows(peak_e: Array, sigma_px: Array, length_px: Array, scatter_fraction: float,
                   sensor: SensorModel, *, limit: int = 240) -> int:
    """Half height B of the band of rows rendered around the stripe, px.

    Wide enough that whatever lies outside reads 0 DN: the Gaussian core and the
    scattering tail must have fallen below half the black clamp, and the charge
    that blooms past the saturated run must fit. So the band grows with the
    exposure (a 10x over-exposed stripe is far wider than a well exposed one);
    at least 8 rows, at most ``limit``.

    Args:
        peak_e: (N,) expected peak electrons of the core per column.
        sigma_px: (N,) sigma of the core in the image, px.
        length_px: (N,) scattering length in the image, px.
        scatter_fraction: share of the light in the scattering tail.
        sensor: gives the black clamp (in electrons), the full well and blooming.
    """
    if peak_e.size == 0:
        return 8
    floor_e = max(0.5 * sensor.black_clamp_dn / sensor.gain_dn_per_e, 1.0)
    core = sigma_px * np.sqrt(2.0 * np.maximum(np.log(np.maximum(peak_e / floor_e, 1.0)), 8.0))
    reach = core
    if scatter_fraction > 0:
        tail_e = scatter_fraction * peak_e * np.sqrt(2.0 * np.pi) * sigma_px / (2.0 * length_px)
        reach = reach + length_px * np.maximum(np.log(np.maximum(tail_e / floor_e, 1.0)) + 1.0, 5.0)
    if sensor.blooming > 0:
        # All the charge above the full well, spilled at the full well, half each way.
        total_e = peak_e * np.sqrt(2.0 * np.pi) * sigma_px
        reach = reach + sensor.blooming * np.maximum(total_e - sensor.full_well_e, 0.0) / (
            2.0 * sensor.full_well_e)
    return int(np.clip(np.ceil(reach.max() + 1.0), 8, limit))


@dataclass(frozen=True)
class Scene:
    """Everything fixed while a part is scanned: the rig and the part."""

    part: Part
    calibration: Calibration
    laser: LaserModel
    sensor: SensorModel
    optics: Optics
    x_samples_mm: Array  # (M,) sample positions along the laser line, sensor x


def _laser_lit(x: Array, z: Array, apex: Array) -> npt.NDArray[np.bool_]:
    """Samples of the in-plane profile that the fan's apex sees (no shadow).

    ``x`` ascends. Walking outward from the apex on each side, a sample is lit
    when its angle from the apex's downward axis is not smaller than that of any
    sample before it: an earlier, larger angle means a surface in between.
    """
    lit = np.zeros(x.shape, dtype=bool)
    finite = np.isfinite(z)
    dz = np.where(finite, apex[2] - z, 1.0)
    right = np.nonzero(x >= apex[0])[0]
    left = np.nonzero(x < apex[0])[0][::-1]
    for idx in (right, left):
        if idx.size == 0:
            continue
        ang = np.where(finite[idx], np.arctan2(np.abs(x[idx] - apex[0]), dz[idx]), -np.inf)
        lit[idx] = finite[idx] & (ang >= np.maximum.accumulate(ang) - 1e-12)
    return lit


def _camera_visible(scene: Scene, P_s: Array, stage_mm: float) -> npt.NDArray[np.bool_]:
    """Samples whose ray to the camera centre stays above the part (no self-block)."""
    C = scene.calibration.t
    z_top = scene.part.z_max_mm + 0.05
    dz = C[2] - P_s[:, 2]
    t_top = np.clip((z_top - P_s[:, 2]) / dz, 0.0, 1.0)
    # Geometric spacing: dense next to the point, where grazing rays decide.
    frac = np.geomspace(0.004, 1.0, 24)
    t = frac[:, None] * t_top[None, :]
    ray = P_s[None, :, :] + t[..., None] * (C - P_s)[None, :, :]
    h = scene.part.height(ray[..., 0], ray[..., 1] + stage_mm)
    blocked = np.any(np.nan_to_num(h, nan=-np.inf) > ray[..., 2] + 1e-3, axis=0)
    return ~blocked


def render(scene: Scene, *, exposure_ms: float, stage_mm: float, rng: np.random.Generator,
           background: npt.NDArray[np.uint8]) -> tuple[npt.NDArray[np.uint8], FrameTruth]:
    """Render one frame.

    Args:
        scene: rig and part.
        exposure_ms: exposure time, ms.
        stage_mm: stage position: the laser crosses the part at part y = stage_mm.
        rng: noise source.
        background: (H, W) uint8 dark frame with the sensor's noise, copied as the base.

    Returns:
        (image (H, W) uint8, truth).
    """
    cal, part, laser, sensor, optics = (scene.calibration, scene.part, scene.laser,
                                        scene.sensor, scene.optics)
    H, W = sensor.height, sensor.width
    image = background.copy()
    apex = np.asarray(laser.position_s, dtype=np.float64)
    C = cal.t

    # 1-3: the profile in the laser plane, shadow and occlusion.
    xs = scene.x_samples_mm
    zs = part.height(xs, np.full_like(xs, stage_mm))
    on_part = np.isfinite(zs)
    lit = _laser_lit(xs, zs, apex)
    P = np.stack([xs, np.zeros_like(xs), np.nan_to_num(zs)], axis=-1)
    seen = np.zeros_like(lit)
    if lit.any():
        seen[lit] = _camera_visible(scene, P[lit], stage_mm)
    rows_s, cols_s, _ = cal.project_sensor(P)
    good = on_part & lit & seen
    status = np.where(~on_part, OFF_PART, np.where(~lit, LASER_SHADOW,
                      np.where(~seen, CAMERA_OCCLUDED, VISIBLE)))

    # 4: the surface point of every image column.
    cols = np.arange(W, dtype=np.float64)
    seg = np.searchsorted(cols_s, cols) - 1
    inside = (seg >= 0) & (seg < xs.size - 1)
    seg = np.clip(seg, 0, xs.size - 2)
    ok = inside & good[seg] & good[seg + 1] & (cols_s[seg + 1] > cols_s[seg])
    ok &= np.abs(rows_s[seg + 1] - rows_s[seg]) < 4.0
    near = np.where(np.abs(cols_s[seg] - cols) < np.abs(cols_s[seg + 1] - cols), seg, seg + 1)
    reason = np.where(ok, VISIBLE, status[near]).astype(np.uint8)
    # Between two visible samples across a jump of the stripe (a step): hidden.
    reason[~ok & (reason == VISIBLE)] = CAMERA_OCCLUDED
    w_seg = (cols - cols_s[seg]) / np.where(ok, cols_s[seg + 1] - cols_s[seg], 1.0)
    x = xs[seg] + w_seg * (xs[seg + 1] - xs[seg])
    ci = np.nonzero(ok)[0]
    x = x[ci]
    y_part = np.full_like(x, stage_mm)
    for _ in range(3):  # Newton on col(x) = c
        z = part.height(x, y_part)
        Pc = np.stack([x, np.zeros_like(x), z], axis=-1)
        _, c0, _ = cal.project_sensor(Pc)
        z1 = part.height(x + 1e-4, y_part)
        _, c1, _ = cal.project_sensor(np.stack([x + 1e-4, np.zeros_like(x), z1], axis=-1))
        slope = (c1 - c0) / 1e-4
        x = x - np.where(np.abs(slope) > 1e-9, (c0 - ci) / slope, 0.0)
    z = part.height(x, y_part)
    fin = np.isfinite(z)
    ci, x, z = ci[fin], x[fin], z[fin]
    reason[np.setdiff1d(np.nonzero(ok)[0], ci)] = OFF_PART
    Ps = np.stack([x, np.zeros_like(x), z], axis=-1)
    r0, _, depth = cal.project_sensor(Ps)
    in_img = (r0 >= 0) & (r0 <= H - 1) & (depth > 0)
    reason[ci[~in_img]] = OUTSIDE_IMAGE
    ci, Ps, r0 = ci[in_img], Ps[in_img], r0[in_img]

    # 5: radiometry.
    n = part.normal(Ps[:, 0], np.full(len(ci), stage_mm))
    to_l = apex - Ps
    d_laser = np.linalg.norm(to_l, axis=-1)
    l_dir = to_l / d_laser[:, None]
    to_c = C - Ps
    v_dir = to_c / np.linalg.norm(to_c, axis=-1, keepdims=True)
    nl = np.sum(n * l_dir, axis=-1)
    nv = np.sum(n * v_dir, axis=-1)
    facing = (nl > 1e-3) & (nv > 1e-3)
    reason[ci[~facing & (nl <= 1e-3)]] = LASER_SHADOW
    reason[ci[~facing & (nl > 1e-3)]] = CAMERA_OCCLUDED
    ci, Ps, r0, n, l_dir, v_dir, nl, d_laser = (a[facing] for a in
                                                (ci, Ps, r0, n, l_dir, v_dir, nl, d_laser))
    sigma_u = laser.radius_mm(d_laser) / 2.0
    peak_w_mm2 = laser.line_power_density_w_mm(d_laser) / (np.sqrt(2 * np.pi) * sigma_u)
    irradiance = peak_w_mm2 * nl
    radiance = irradiance * brdf(part.material, n, l_dir, v_dir) * 1e6  # W / (m^2 sr)
    optical_axis = cal.R[:, 2]
    cos_off = np.clip(-(v_dir @ optical_axis), 0.0, 1.0)
    e_pix = radiance * np.pi / (4.0 * optics.f_number**2) * cos_off**4
    pixel_m2 = (sensor.pixel_um * 1e-6) ** 2
    e0 = (e_pix * pixel_m2 * exposure_ms * 1e-3 * sensor.photons_per_joule(laser.wavelength_nm)
          * sensor.quantum_efficiency)

    # 6: stripe thickness in the image.
    line_t = np.stack([np.ones_like(nl), np.zeros_like(nl), -n[:, 0] / n[:, 2]], axis=-1)
    across = np.cross(n, line_t)
    across /= np.linalg.norm(across, axis=-1, keepdims=True)
    eps = 1e-3
    r1, _, _ = cal.project_sensor(Ps + eps * across)
    drow_ds = np.abs(r1 - r0) / eps  # px per mm along the surface, across the line
    t_u = np.maximum(np.abs(across[:, 1]), 1e-3)
    sigma_row = sigma_u / t_u * drow_ds
    sigma_tot = np.sqrt(sigma_row**2 + optics.blur_px**2 + 1.0 / 12.0)
    length_row = np.maximum(part.material.scatter_length_mm * drow_ds, 0.05)

    # 7: the band of rows around the stripe.
    fs = part.material.scatter_fraction
    B = band_half_rows(e0 * sigma_row / sigma_tot, sigma_tot, length_row, fs, sensor)
    r_int = np.rint(r0).astype(np.int64)
    offs = np.arange(-B, B + 1)
    rows = r_int[None, :] + offs[:, None]
    dr = rows - r0[None, :]
    amp = e0 * sigma_row / sigma_tot
    signal = (1.0 - fs) * amp * np.exp(-0.5 * (dr / sigma_tot) ** 2)
    if fs > 0:
        signal += fs * amp * scatter_profile(dr, sigma_tot, length_row)
    signal = signal.astype(np.float32)
    contrast = part.material.speckle_contrast
    if contrast > 0:
        speckle = rng.standard_normal(signal.shape, dtype=np.float32)
        signal *= np.maximum(1.0 + np.float32(contrast) * speckle, 0.0)
    signal += np.float32(sensor.dark_current_e_s * exposure_ms * 1e-3)
    peak_e = signal.max(axis=0) if signal.size else np.zeros(0)
    signal = sensor.bloom(signal, r0 - r_int)
    dn = sensor.digitize(signal, rng)
    inside_rows = (rows >= 0) & (rows < H)
    cc = np.broadcast_to(ci[None, :], rows.shape)
    image[rows[inside_rows], cc[inside_rows]] = dn[inside_rows]

    truth_row = np.full(W, np.nan)
    truth_row[ci] = r0
    visible = np.zeros(W, dtype=bool)
    visible[ci] = True
    reason[ci] = VISIBLE
    reason[~visible & (reason == VISIBLE)] = CAMERA_OCCLUDED
    point_s = np.full((W, 3), np.nan)
    point_s[ci] = Ps
    point_p = cal.sensor_to_part(point_s, stage_mm)
    sig = np.full(W, np.nan)
    sig[ci] = sigma_tot
    pk = np.full(W, np.nan)
    pk[ci] = peak_e
    truth = FrameTruth(row=truth_row, visible=visible, point_part=point_p, point_sensor=point_s,
                       reason=reason, sigma_px=sig, peak_e=pk)
    return image, truth
