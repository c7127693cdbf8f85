"""Image formation of the simulated sensor: part + laser + camera -> one frame.

Physics, per image column (all columns at once, vectorised):

1. The laser plane cuts the part along a profile, sampled densely along the line
   (the part's geometry is behind :class:`~stripescan.sim.cut.Cut`: a height
   field's, or a turntable part's, :mod:`stripescan.sim.turntable_render`).
2. Laser shadow: inside the plane, a sample is lit when no other sample lies
   between it and the fan's apex (a running maximum of the apex's view angle).
3. Camera occlusion: the ray from the sample to the camera centre is marched
   through the part; a sample is hidden when the ray passes inside it.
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
   Gaussian on both sides); the part's static speckle field
   (:mod:`stripescan.sim.speckle`) multiplies the signal, sampled at the
   surface point each pixel of the band sees.
8. The sensor: dark current, shot and read noise, blooming, full well, gain,
   black level, 8-bit quantisation (:mod:`stripescan.sim.sensor`).

Only a band of rows around the stripe is computed per column; the rest of the
frame is the sensor's dark level with its noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from stripescan.devices.protocols import FrameTruth
from stripescan.geometry.calibration import Calibration
from stripescan.parts.manifest import Part
from stripescan.sim.cut import Cut, FieldUV, height_cut
from stripescan.sim.laser import LaserModel
from stripescan.sim.radiometry import band_half_rows, brdf, scatter_profile
from stripescan.sim.sensor import SensorModel
from stripescan.sim.speckle import SpeckleField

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


@dataclass(frozen=True)
class Scene:
    """Everything fixed while a part is scanned: the rig and the part."""

    part: Part
    calibration: Calibration
    laser: LaserModel
    sensor: SensorModel
    optics: Optics
    x_samples_mm: Array  # (M,) sample positions along the laser line, sensor x
    speckle: SpeckleField | None = None  # the part's speckle; None: none


@dataclass(frozen=True)
class _Profile:
    """The part's profile in the laser plane, M samples along the line (steps 1-3).

    Attributes:
        x_mm: (M,) ascending sample positions, sensor x, mm.
        rows_px: (M,) float64 image row of each sample's projection, px.
        cols_px: (M,) float64 image column of each sample's projection, px.
        good: (M,) bool, on the part, lit by the laser and seen by the camera.
        status: (M,) int64 reason code of each sample (VISIBLE, OFF_PART, ...).
    """

    x_mm: Array
    rows_px: Array
    cols_px: Array
    good: npt.NDArray[np.bool_]
    status: npt.NDArray[np.int64]


@dataclass(frozen=True)
class _SurfaceColumns:
    """The K image columns that show a surface point inside the image (step 4).

    Attributes:
        columns: (K,) int64 image column indices, ascending.
        point_s: (K, 3) float64 exact surface point of each column, sensor frame, mm.
        row_px: (K,) float64 image row of its projection, px.
    """

    columns: npt.NDArray[np.int64]
    point_s: Array
    row_px: Array


@dataclass(frozen=True)
class LitColumns:
    """The columns whose surface faces both the laser and the camera (step 5).

    Attributes:
        columns: (K,) int64 image column indices.
        point_s: (K, 3) surface point, sensor frame, mm.
        row_px: (K,) image row of its projection, px.
        normal: (K, 3) unit surface normal, sensor frame.
        l_dir: (K, 3) unit direction from the point to the laser's apex.
        v_dir: (K, 3) unit direction from the point to the camera centre.
        cos_in: (K,) cosine of the laser's incidence angle (> 1e-3).
        d_laser_mm: (K,) distance from the laser's apex, mm.
    """

    columns: npt.NDArray[np.int64]
    point_s: Array
    row_px: Array
    normal: Array
    l_dir: Array
    v_dir: Array
    cos_in: Array
    d_laser_mm: Array


@dataclass(frozen=True)
class StripeShape:
    """Cross-section of the stripe in the image, per lit column (step 6).

    Attributes:
        sigma_row_px: (K,) sigma of the projected laser line alone, px.
        sigma_px: (K,) total sigma of the core (with lens blur and pixel area), px.
        length_px: (K,) scattering length in the image, px (>= 0.05).
        across_mm_per_px: (K, 3) step on the surface, sensor frame, that moves the
            image one row down across the line, mm.
    """

    sigma_row_px: Array
    sigma_px: Array
    length_px: Array
    across_mm_per_px: Array


def _laser_profile(scene: Scene, cut: Cut) -> _Profile:
    """Steps 1-3: sample the profile in the laser plane, its shadow and occlusion."""
    xs = cut.along_mm
    P = cut.point_at(xs)
    on_part = np.isfinite(P).all(axis=-1)
    lit = cut.lit(P) & on_part
    P = np.nan_to_num(P)  # off the part: the line's point in the plane (on the stage top)
    seen = np.zeros_like(lit)
    if lit.any():
        seen[lit] = cut.seen(P[lit])
    rows_s, cols_s, _ = scene.calibration.project_sensor(P)
    good = on_part & lit & seen
    status = np.where(~on_part, OFF_PART, np.where(~lit, LASER_SHADOW,
                      np.where(~seen, CAMERA_OCCLUDED, VISIBLE)))
    return _Profile(x_mm=xs, rows_px=rows_s, cols_px=cols_s, good=good, status=status)


def _column_guess(profile: _Profile, width: int) -> tuple[
        npt.NDArray[np.uint8], npt.NDArray[np.int64], Array]:
    """Step 4a: interpolate each image column's point on the lit, visible profile.

    A column is usable when it falls between two adjacent good samples that
    project in ascending column order less than 4 rows apart (a larger jump of
    the stripe is a step: hidden).

    Args:
        profile: the sampled profile.
        width: W, the image width, px.

    Returns:
        reason (W,) uint8 code per column (VISIBLE for the usable ones),
        columns (K,) int64 usable columns, x_mm (K,) their interpolated sensor x, mm.
    """
    xs, rows_s, cols_s, good = profile.x_mm, profile.rows_px, profile.cols_px, profile.good
    cols = np.arange(width, dtype=np.float64)
    seg = np.searchsorted(cols_s, cols) - 1
    inside = (seg >= 0) & (seg < xs.size - 1)
    seg = np.clip(seg, 0, xs.size - 2)
    ok = inside & good[seg] & good[seg + 1] & (cols_s[seg + 1] > cols_s[seg])
    ok &= np.abs(rows_s[seg + 1] - rows_s[seg]) < 4.0
    near = np.where(np.abs(cols_s[seg] - cols) < np.abs(cols_s[seg + 1] - cols), seg, seg + 1)
    reason = np.where(ok, VISIBLE, profile.status[near]).astype(np.uint8)
    # Between two visible samples across a jump of the stripe (a step): hidden.
    reason[~ok & (reason == VISIBLE)] = CAMERA_OCCLUDED
    w_seg = (cols - cols_s[seg]) / np.where(ok, cols_s[seg + 1] - cols_s[seg], 1.0)
    x = xs[seg] + w_seg * (xs[seg + 1] - xs[seg])
    ci = np.nonzero(ok)[0]
    return reason, ci, x[ci]


def _newton_columns(cal: Calibration, cut: Cut, columns: npt.NDArray[np.int64],
                    x_mm: Array) -> Array:
    """Step 4b: three Newton steps on col(x) = c, so each point projects onto its column.

    Args:
        cut: the laser plane's cut.
        columns: (K,) target image columns.
        x_mm: (K,) starting line parameters of the points, mm.

    Returns:
        (K,) refined line parameters, mm.
    """
    x = x_mm
    for _ in range(3):
        _, c0, _ = cal.project_sensor(cut.point_at(x))
        _, c1, _ = cal.project_sensor(cut.point_at(x + 1e-4))
        slope = (c1 - c0) / 1e-4
        x = x - np.where(np.abs(slope) > 1e-9, (c0 - columns) / slope, 0.0)
    return x


def _surface_columns(scene: Scene, profile: _Profile, cut: Cut) -> tuple[
        _SurfaceColumns, npt.NDArray[np.uint8]]:
    """Step 4: the exact surface point of every image column that shows one.

    Args:
        profile: the sampled profile (steps 1-3).
        cut: the laser plane's cut.

    Returns:
        The columns inside the image, and reason (W,) uint8: OFF_PART where the
        refined point left the part, OUTSIDE_IMAGE where it projects off the image.
    """
    reason, ci_guess, x = _column_guess(profile, scene.sensor.width)
    P = cut.point_at(_newton_columns(scene.calibration, cut, ci_guess, x))
    fin = np.isfinite(P).all(axis=-1)
    ci, Ps = ci_guess[fin], P[fin]
    reason[np.setdiff1d(ci_guess, ci)] = OFF_PART
    r0, _, depth = scene.calibration.project_sensor(Ps)
    in_img = (r0 >= 0) & (r0 <= scene.sensor.height - 1) & (depth > 0)
    reason[ci[~in_img]] = OUTSIDE_IMAGE
    return _SurfaceColumns(columns=ci[in_img], point_s=Ps[in_img], row_px=r0[in_img]), reason


def _facing_columns(scene: Scene, surface: _SurfaceColumns, cut: Cut, apex: Array,
                    reason: npt.NDArray[np.uint8]) -> tuple[LitColumns, npt.NDArray[np.uint8]]:
    """Step 5a: keep the points whose surface faces both the laser and the camera.

    Args:
        surface: the columns' surface points (step 4).
        cut: the laser plane's cut (its normals).
        apex: (3,) the fan's apex, sensor frame, mm.
        reason: (W,) uint8 codes so far (not changed).

    Returns:
        The facing columns, and a new reason (W,) uint8: LASER_SHADOW where the
        surface turns away from the laser, else CAMERA_OCCLUDED where it turns
        away from the camera.
    """
    ci, Ps, r0 = surface.columns, surface.point_s, surface.row_px
    n = cut.normal_at(Ps) if len(ci) else np.zeros((0, 3))
    to_l = apex - Ps
    d_laser = np.linalg.norm(to_l, axis=-1)
    l_dir = to_l / d_laser[:, None]
    to_c = scene.calibration.t - Ps
    v_dir = to_c / np.linalg.norm(to_c, axis=-1, keepdims=True)
    nl = np.sum(n * l_dir, axis=-1)
    nv = np.sum(n * v_dir, axis=-1)
    facing = (nl > 1e-3) & (nv > 1e-3)
    reason = reason.copy()
    reason[ci[~facing & (nl <= 1e-3)]] = LASER_SHADOW
    reason[ci[~facing & (nl > 1e-3)]] = CAMERA_OCCLUDED
    lit = LitColumns(columns=ci[facing], point_s=Ps[facing], row_px=r0[facing],
                      normal=n[facing], l_dir=l_dir[facing], v_dir=v_dir[facing],
                      cos_in=nl[facing], d_laser_mm=d_laser[facing])
    return lit, reason


def _expected_electrons(scene: Scene, lit: LitColumns, exposure_ms: float) -> tuple[
        Array, Array]:
    """Step 5b: radiometry, from the laser's line power to electrons at the stripe peak.

    Args:
        lit: the facing columns.
        exposure_ms: exposure time, ms.

    Returns:
        sigma_u_mm (K,) sigma of the beam across the line at the surface, mm, and
        e0 (K,) electrons per pixel at the peak of a pixel-sized line, e-.
    """
    laser, sensor = scene.laser, scene.sensor
    sigma_u = laser.radius_mm(lit.d_laser_mm) / 2.0
    peak_w_mm2 = laser.line_power_density_w_mm(lit.d_laser_mm) / (np.sqrt(2 * np.pi) * sigma_u)
    irradiance = peak_w_mm2 * lit.cos_in
    radiance = irradiance * brdf(scene.part.material, lit.normal, lit.l_dir, lit.v_dir) * 1e6
    optical_axis = scene.calibration.R[:, 2]
    cos_off = np.clip(-(lit.v_dir @ optical_axis), 0.0, 1.0)
    e_pix = radiance * np.pi / (4.0 * scene.optics.f_number**2) * cos_off**4
    pixel_m2 = (sensor.pixel_um * 1e-6) ** 2
    e0 = (e_pix * pixel_m2 * exposure_ms * 1e-3 * sensor.photons_per_joule(laser.wavelength_nm)
          * sensor.quantum_efficiency)
    return sigma_u, e0


def _stripe_shape(scene: Scene, lit: LitColumns, sigma_u_mm: Array) -> StripeShape:
    """Step 6: the stripe's thickness in the image, from a small step across the line.

    Args:
        lit: the facing columns.
        sigma_u_mm: (K,) sigma of the beam across the line, mm.
    """
    n = lit.normal
    # The line's tangent: in the laser plane and on the surface.
    line_t = np.cross(n, np.asarray(scene.calibration.laser_normal_s, dtype=np.float64))
    across = np.cross(n, line_t)
    across /= np.linalg.norm(across, axis=-1, keepdims=True)
    eps = 1e-3
    r1, _, _ = scene.calibration.project_sensor(lit.point_s + eps * across)
    drow_ds_signed = (r1 - lit.row_px) / eps  # rows per mm along the surface, across the line
    drow_ds = np.abs(drow_ds_signed)
    t_u = np.maximum(np.abs(across[:, 1]), 1e-3)
    sigma_row = sigma_u_mm / t_u * drow_ds
    sigma_tot = np.sqrt(sigma_row**2 + scene.optics.blur_px**2 + 1.0 / 12.0)
    length_row = np.maximum(scene.part.material.scatter_length_mm * drow_ds, 0.05)
    step = across / np.where(np.abs(drow_ds_signed) > 1e-9, drow_ds_signed, 1e-9)[:, None]
    return StripeShape(sigma_row_px=sigma_row, sigma_px=sigma_tot, length_px=length_row,
                       across_mm_per_px=step)


def band_electrons(scene: Scene, row_px: Array, amp_e: Array, shape: StripeShape) -> tuple[
        npt.NDArray[np.int64], npt.NDArray[np.float32]]:
    """Step 7a: expected electrons in the band of rows around the stripe (no noise).

    Args:
        row_px: (K,) stripe centre row per column, px.
        amp_e: (K,) peak electrons of the core, e-.
        shape: the stripe's cross-section.

    Returns:
        rows (2B+1, K) int64 image rows of the band and electrons (2B+1, K) float32.
    """
    fs = scene.part.material.scatter_fraction
    B = band_half_rows(amp_e, shape.sigma_px, shape.length_px, fs, scene.sensor)
    r_int = np.rint(row_px).astype(np.int64)
    offs = np.arange(-B, B + 1)
    rows = r_int[None, :] + offs[:, None]
    dr = rows - row_px[None, :]
    signal = (1.0 - fs) * amp_e * np.exp(-0.5 * (dr / shape.sigma_px) ** 2)
    if fs > 0:
        signal += fs * amp_e * scatter_profile(dr, shape.sigma_px, shape.length_px)
    return rows, signal.astype(np.float32)


def band_speckle(scene: Scene, lit: LitColumns, shape: StripeShape, rows: npt.NDArray[np.int64],
                 field_uv: FieldUV) -> npt.NDArray[np.float32] | None:
    """The part's speckle at the surface point each band pixel sees, (2B+1, K) float32.

    A band pixel ``dr`` rows from the stripe's centre sees the surface point
    ``dr`` steps of ``across_mm_per_px`` away; the field is sampled where
    ``field_uv`` puts that point (a height field's part (x, y): :func:`height_cut`).
    None when the scene has no speckle.

    Args:
        lit: the facing columns.
        shape: the stripe's cross-section.
        rows: (2B+1, K) image rows of the band.
        field_uv: the field's coordinates of sensor-frame points.
    """
    if scene.speckle is None:
        return None
    dr = (rows - lit.row_px[None, :])[..., None]
    u, v = field_uv(lit.point_s[None, :, :] + dr * shape.across_mm_per_px[None, :, :])
    return scene.speckle.sample(u, v)


def _expose_band(scene: Scene, background: npt.NDArray[np.uint8], lit: LitColumns,
                 e0: Array, shape: StripeShape, exposure_ms: float, field_uv: FieldUV,
                 rng: np.random.Generator) -> tuple[npt.NDArray[np.uint8], Array]:
    """Step 7: the band of rows around the stripe, through speckle and the sensor.

    The speckle is the part's static field (no draw); ``rng`` gives the sensor's noise.

    Args:
        background: (H, W) uint8 dark frame, copied as the base.
        lit: the facing columns.
        e0: (K,) electrons at the peak of a pixel-sized line, e-.
        shape: the stripe's cross-section.
        exposure_ms: exposure time, ms.
        field_uv: where the speckle field is sampled (:func:`band_speckle`).
        rng: noise source.

    Returns:
        image (H, W) uint8 and peak_e (K,) expected peak electrons per column
        (before blooming and saturation), e-.
    """
    sensor, ci, r0 = scene.sensor, lit.columns, lit.row_px
    image = background.copy()
    amp = e0 * shape.sigma_row_px / shape.sigma_px
    rows, signal = band_electrons(scene, r0, amp, shape)
    speckle = band_speckle(scene, lit, shape, rows, field_uv)
    if speckle is not None:
        signal *= speckle
    signal += np.float32(sensor.dark_current_e_s * exposure_ms * 1e-3)
    peak_e = signal.max(axis=0) if signal.size else np.zeros(0)
    signal = sensor.bloom(signal, r0 - np.rint(r0).astype(np.int64))
    dn = sensor.digitize(signal, rng)
    inside_rows = (rows >= 0) & (rows < sensor.height)
    cc = np.broadcast_to(ci[None, :], rows.shape)
    image[rows[inside_rows], cc[inside_rows]] = dn[inside_rows]
    return image, peak_e


def _frame_truth(scene: Scene, lit: LitColumns, sigma_px: Array, peak_e: Array,
                 reason: npt.NDArray[np.uint8], stage_mm: float) -> FrameTruth:
    """The ground truth of the frame: the lit columns spread over all W columns
    (``sigma_px`` (K,) the core's sigma, px; ``peak_e`` (K,) expected peak electrons;
    ``reason`` (W,) the steps' codes, not changed; ``stage_mm``: the part frame's)."""
    W, ci = scene.sensor.width, lit.columns
    truth_row = np.full(W, np.nan)
    truth_row[ci] = lit.row_px
    visible = np.zeros(W, dtype=bool)
    visible[ci] = True
    reason = reason.copy()
    reason[ci] = VISIBLE
    reason[~visible & (reason == VISIBLE)] = CAMERA_OCCLUDED
    point_s = np.full((W, 3), np.nan)
    point_s[ci] = lit.point_s
    point_p = scene.calibration.sensor_to_part(point_s, stage_mm)
    sig = np.full(W, np.nan)
    sig[ci] = sigma_px
    pk = np.full(W, np.nan)
    pk[ci] = peak_e
    return FrameTruth(row=truth_row, visible=visible, point_part=point_p, point_sensor=point_s,
                      reason=reason, sigma_px=sig, peak_e=pk)


def render(scene: Scene, *, exposure_ms: float, stage_mm: float, rng: np.random.Generator,
           background: npt.NDArray[np.uint8]) -> tuple[npt.NDArray[np.uint8], FrameTruth]:
    """Render one frame of a height field part.

    Args:
        scene: rig and part.
        exposure_ms: exposure time, ms.
        stage_mm: stage position: the laser crosses the part at part y = stage_mm.
        rng: noise source.
        background: (H, W) uint8 dark frame with the sensor's noise, copied as the base.

    Returns:
        (image (H, W) uint8, truth).
    """
    return render_cut(scene, scene_cut(scene, stage_mm), exposure_ms=exposure_ms,
                      stage_mm=stage_mm, rng=rng, background=background)


def render_cut(scene: Scene, cut: Cut, *, exposure_ms: float, stage_mm: float,
               rng: np.random.Generator, background: npt.NDArray[np.uint8]) -> tuple[
                   npt.NDArray[np.uint8], FrameTruth]:
    """:func:`render` from the laser plane's cut through the part (any geometry; the
    cut's ``along_mm``, not ``scene.x_samples_mm``); ``stage_mm`` (a rotary stage's
    angle, deg) gives the truth's part frame."""
    lit, shape, e0, reason = lit_cut(scene, cut, exposure_ms=exposure_ms)
    image, peak_e = _expose_band(scene, background, lit, e0, shape, exposure_ms, cut.field_uv,
                                 rng)
    truth = _frame_truth(scene, lit, shape.sigma_px, peak_e, reason, stage_mm)
    return image, truth


def lit_cut(scene: Scene, cut: Cut, *, exposure_ms: float) -> tuple[
        LitColumns, StripeShape, Array, npt.NDArray[np.uint8]]:
    """Steps 1-6 (no noise) on a cut: the lit columns, the stripe's shape, e0 (K,)
    electrons at the peak of a pixel-sized line (e-) and reason (W,) uint8 codes."""
    apex = np.asarray(scene.laser.position_s, dtype=np.float64)
    surface, reason = _surface_columns(scene, _laser_profile(scene, cut), cut)
    lit, reason = _facing_columns(scene, surface, cut, apex, reason)
    sigma_u_mm, e0 = _expected_electrons(scene, lit, exposure_ms)
    return lit, _stripe_shape(scene, lit, sigma_u_mm), e0, reason


def lit_stripe(scene: Scene, *, exposure_ms: float, stage_mm: float) -> tuple[
        LitColumns, StripeShape, Array, npt.NDArray[np.uint8]]:
    """:func:`lit_cut` on a height field part at ``stage_mm`` (for callers that expose
    the frame themselves: the calibration targets)."""
    return lit_cut(scene, scene_cut(scene, stage_mm), exposure_ms=exposure_ms)


def scene_cut(scene: Scene, stage_mm: float) -> Cut:
    """The cut of the scene's height field part at ``stage_mm`` (:func:`height_cut`)."""
    return height_cut(scene.part, scene.calibration, scene.x_samples_mm, stage_mm,
                      np.asarray(scene.laser.position_s, dtype=np.float64))
