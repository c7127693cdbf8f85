"""Image formation of a printed chessboard: ambient light and the laser on matte paper.

The board is a sheet of matte paper (white albedo 0.8, black toner 0.05) on a
rigid flat backing. It goes through the same physics as the parts
(:mod:`stripescan.sim.render`) and the same sensor:

1. Ambient light: a lamp gives a uniform irradiance ``E`` on the board
   (diffuse lighting, the same for every tilt). The paper is Lambertian, so
   its radiance is ``L = E * albedo / pi``; the camera equation
   ``E_pix = L pi / (4 N^2) cos^4(alpha)`` and photons -> electrons (QE) are
   those of the stripe (render step 5). The stage top around the board is the
   parts' black absorber (no return).
2. The albedo seen by each pixel is the mean over ``s x s`` sub-pixel samples
   (pixel area); the lens blur is a Gaussian of the optics' ``blur_px``.
   Pixel -> board coordinates is the pinhole homography of the calibration
   (the simulated rig has no distortion; a unit test holds it equal to
   ``Calibration.rays_sensor`` met with the board plane).
3. The laser: the board is a planar part (a tilted plane is a height field),
   rendered by :func:`stripescan.sim.render.lit_stripe` with the white
   paper as its material; each pixel of the stripe's band is scaled by the
   local albedo over the white one (black squares dim the stripe), then the
   sheet's static speckle field.
4. The sensor: dark current, blooming of the band, shot and read noise, black
   clamp, gain and 8-bit quantisation (:meth:`SensorModel.digitize`), once for
   the sum of ambient and laser light.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import numpy.typing as npt
from scipy.ndimage import gaussian_filter

from stripescan.geometry.calibration import Calibration
from stripescan.parts.manifest import Part
from stripescan.parts.material import Material
from stripescan.sim.render import Scene, band_electrons, band_speckle, lit_cut, scene_cut
from stripescan.sim.sensor import SensorModel

Array = npt.NDArray[np.float64]
Image32 = npt.NDArray[np.float32]

PAPER = Material("matte paper", albedo=0.80, specular_f0=0.04, roughness=0.9,
                 scatter_fraction=0.3, scatter_length_mm=0.1, speckle_contrast=0.05)
"""The white paper (laser's BRDF); the toner's albedo scales it (see module doc)."""


@dataclass(frozen=True)
class Chessboard:
    """A printed chessboard target.

    Board frame b: inner corner (i, j) at (i * square_mm, j * square_mm, 0), i along
    the columns, the printed face at z_b = 0 and z_b pointing into the board (away
    from a camera that sees the face), as OpenCV's board frame.

    Attributes:
        columns, rows: inner corners (OpenCV's pattern size (columns, rows)).
        square_mm: side of a square, mm.
        margin_mm: white paper around the outer squares, mm.
        thickness_mm: paper + backing, mm (the face lies this far above what it rests on).
        white_albedo, black_albedo: diffuse albedo of the paper and of the toner.
    """

    columns: int = 9
    rows: int = 6
    square_mm: float = 6.0
    margin_mm: float = 8.0
    thickness_mm: float = 3.0
    white_albedo: float = 0.80
    black_albedo: float = 0.05

    def object_points(self) -> Array:
        """(columns * rows, 3) inner corners in the board frame, OpenCV's order, mm."""
        j, i = np.mgrid[0:self.rows, 0:self.columns]
        return np.stack([i.ravel(), j.ravel(), np.zeros(i.size)], axis=-1) * self.square_mm

    def paper_mm(self) -> tuple[float, float, float, float]:
        """The sheet's outline in the board frame: (x0, x1, y0, y1), mm."""
        s, m = self.square_mm, self.margin_mm
        return (-s - m, self.columns * s + m, -s - m, self.rows * s + m)

    def outline(self, *, pattern: bool = False) -> Array:
        """(4, 3) corners of the sheet (or of the squares' field), board frame, mm."""
        x0, x1, y0, y1 = self.paper_mm()
        if pattern:
            s = self.square_mm
            x0, x1, y0, y1 = -s, self.columns * s, -s, self.rows * s
        return np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])

    def albedo(self, u_mm: Array, v_mm: Array) -> Array:
        """Albedo at board coordinates (any shape); 0 off the sheet (black absorber).

        The square left of and above corner (0, 0) is black.
        """
        s = self.square_mm
        a, b = np.floor(u_mm / s), np.floor(v_mm / s)  # square (a + 1, b + 1)
        x0, x1, y0, y1 = self.paper_mm()
        in_field = (a >= -1) & (a < self.columns) & (b >= -1) & (b < self.rows)
        black = in_field & (np.mod(a + b, 2.0) == 0.0)
        on = (u_mm >= x0) & (u_mm <= x1) & (v_mm >= y0) & (v_mm <= y1)
        return np.where(black, self.black_albedo, self.white_albedo) * on

    def near_edge(self, u_mm: Array, v_mm: Array, *, reach_mm: float) -> npt.NDArray[np.bool_]:
        """Points within ``reach_mm`` of a square's edge or of the sheet's outline."""
        s = self.square_mm
        x0, x1, y0, y1 = self.paper_mm()
        fu, fv = u_mm / s, v_mm / s
        near = (np.abs(fu - np.rint(fu)) < reach_mm / s) | (np.abs(fv - np.rint(fv)) < reach_mm / s)
        near |= (np.abs(u_mm - (x0 + x1) / 2) > (x1 - x0) / 2 - reach_mm) & (
            np.abs(u_mm - (x0 + x1) / 2) < (x1 - x0) / 2 + reach_mm)
        near |= (np.abs(v_mm - (y0 + y1) / 2) > (y1 - y0) / 2 - reach_mm) & (
            np.abs(v_mm - (y0 + y1) / 2) < (y1 - y0) / 2 + reach_mm)
        return near


def board_homography(cal: Calibration, R_sb: Array, t_sb: Array) -> Array:
    """(3, 3) H mapping homogeneous pixels (col, row, 1) to board (u, v, 1), up to scale.

    Args:
        R_sb: (3, 3) rotation board -> sensor frame.
        t_sb: (3,) board origin in the sensor frame, mm.
    """
    if any(c != 0.0 for c in cal.dist_coeffs):
        raise ValueError("the target renderer models a pinhole camera: dist_coeffs must be zero")
    R_cb = cal.R.T @ R_sb
    t_cb = cal.R.T @ (t_sb - cal.t)
    H_board_to_pixel = cal.K @ np.column_stack([R_cb[:, 0], R_cb[:, 1], t_cb])
    return np.asarray(np.linalg.inv(H_board_to_pixel), dtype=np.float64)


def _sheet_box(cal: Calibration, board: Chessboard, R_sb: Array, t_sb: Array) -> tuple[
        int, int, int, int, float]:
    """The sheet's bounding box in the image (r0, r1, c0, c1) and its largest mm per px."""
    corners_s = board.outline() @ R_sb.T + t_sb
    row, col, depth = cal.project_sensor(corners_s)
    if (depth <= 0).any():
        raise ValueError("board pose: the sheet reaches behind the camera")
    r0, r1 = (int(np.clip(v, 0, cal.height)) for v in (np.floor(row.min()), np.ceil(row.max()) + 1))
    c0, c1 = (int(np.clip(v, 0, cal.width)) for v in (np.floor(col.min()), np.ceil(col.max()) + 1))
    # The board's scale is extreme at the sheet's corners (a homography's Jacobian).
    H = board_homography(cal, R_sb, t_sb)
    mm_per_px = 0.0
    for r, c in zip(row, col, strict=True):
        p = H @ np.array([[c, c + 1.0, c], [r, r, r + 1.0], [1.0, 1.0, 1.0]])
        uv = p[:2] / p[2]
        mm_per_px = max(mm_per_px, float(np.abs(uv[:, 1:] - uv[:, :1]).sum(axis=0).max()))
    return r0, r1, c0, c1, mm_per_px


def _board_coords(H: Array, rows: Array, cols: Array) -> tuple[Array, Array]:
    """Board (u, v), mm, of pixel positions (any shape) through the homography H."""
    w = H[2, 0] * cols + H[2, 1] * rows + H[2, 2]
    return (H[0, 0] * cols + H[0, 1] * rows + H[0, 2]) / w, (
        H[1, 0] * cols + H[1, 1] * rows + H[1, 2]) / w


def albedo_image(cal: Calibration, board: Chessboard, R_sb: Array, t_sb: Array, *,
                 supersample: int = 3) -> Image32:
    """(H, W) float32 mean albedo over each pixel's area (s x s samples), 0 off the board.

    A pixel whose area lies inside one square (or off the sheet) takes its centre's
    albedo; the others, near an edge, are supersampled.
    """
    H = board_homography(cal, R_sb, t_sb)
    r0, r1, c0, c1, mm_per_px = _sheet_box(cal, board, R_sb, t_sb)
    out = np.zeros((cal.height, cal.width), dtype=np.float32)
    if r0 >= r1 or c0 >= c1:
        return out
    rows, cols = np.mgrid[r0:r1, c0:c1].astype(np.float32)  # float32: 1e-5 mm at 100 mm
    u, v = _board_coords(H.astype(np.float32), rows, cols)
    albedo = board.albedo(u, v).astype(np.float32)
    near = np.nonzero(board.near_edge(u, v, reach_mm=mm_per_px))
    rows, cols = rows[near].astype(np.float64), cols[near].astype(np.float64)
    total = np.zeros(rows.shape)
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    for dr in offsets:
        for dc in offsets:
            total += board.albedo(*_board_coords(H, rows + dr, cols + dc))
    albedo[near] = total / supersample**2
    out[r0:r1, c0:c1] = albedo
    return out


@lru_cache(maxsize=4)
def _cos4(cal: Calibration) -> Array:
    """(H, W) cos^4 of each pixel's angle off the optical axis (read-only)."""
    rows, cols = np.mgrid[0:cal.height, 0:cal.width].astype(np.float64)
    tan2 = ((cols - cal.cx) / cal.fx) ** 2 + ((rows - cal.cy) / cal.fy) ** 2
    cos4 = 1.0 / (1.0 + tan2) ** 2
    cos4.setflags(write=False)
    return cos4


def electrons_per_radiance(scene: Scene, exposure_ms: float) -> Array:
    """(H, W) electrons per pixel for a radiance of 1 W/(m^2 sr) in each pixel's view.

    The camera equation of the stripe (render step 5): E_pix = L pi / (4 N^2) cos^4(alpha),
    times the pixel area, the exposure, photons per joule at the laser's wavelength, QE.
    """
    sensor = scene.sensor
    pixel_m2 = (sensor.pixel_um * 1e-6) ** 2
    per_j = sensor.photons_per_joule(scene.laser.wavelength_nm) * sensor.quantum_efficiency
    scale = np.pi / (4.0 * scene.optics.f_number**2) * pixel_m2 * exposure_ms * 1e-3 * per_j
    return scale * _cos4(scene.calibration)


def ambient_electrons(scene: Scene, albedo: Image32, *, irradiance_w_m2: float,
                      exposure_ms: float) -> Image32:
    """(H, W) float32 expected electrons of the lamp's light on the board (no dark current).

    Args:
        albedo: (H, W) pixel-area albedo (:func:`albedo_image`).
        irradiance_w_m2: the lamp's uniform irradiance on the board, W/m^2 (in the
            sensor's band, counted with its QE at the laser's wavelength).
        exposure_ms: exposure time, ms.
    """
    out = np.zeros(albedo.shape, dtype=np.float32)
    rows, cols = np.nonzero(albedo.any(axis=1))[0], np.nonzero(albedo.any(axis=0))[0]
    if rows.size == 0:
        return out
    pad = int(np.ceil(5.0 * scene.optics.blur_px)) + 1  # the blur's reach past the sheet
    r0, r1 = max(rows[0] - pad, 0), min(rows[-1] + pad + 1, albedo.shape[0])
    c0, c1 = max(cols[0] - pad, 0), min(cols[-1] + pad + 1, albedo.shape[1])
    blurred = gaussian_filter(albedo[r0:r1, c0:c1], scene.optics.blur_px, mode="constant")
    radiance = np.float32(irradiance_w_m2 / np.pi) * blurred
    out[r0:r1, c0:c1] = radiance * electrons_per_radiance(scene, exposure_ms)[r0:r1, c0:c1]
    return out


def exposure_for_white_ms(scene: Scene, board: Chessboard, *, irradiance_w_m2: float,
                          white_dn: float) -> float:
    """Exposure that puts the white paper at ``white_dn`` on the optical axis, ms."""
    sensor = scene.sensor
    target_e = (white_dn - 0.5 - sensor.black_level_dn + sensor.black_clamp_dn) / sensor.gain_dn_per_e
    per_ms = (irradiance_w_m2 * board.white_albedo / np.pi * np.pi / (4.0 * scene.optics.f_number**2)
              * (sensor.pixel_um * 1e-6) ** 2 * 1e-3
              * sensor.photons_per_joule(scene.laser.wavelength_nm) * sensor.quantum_efficiency)
    return float(target_e / (per_ms + sensor.dark_current_e_s * 1e-3))


def board_part(board: Chessboard, R_pb: Array, t_pb: Array) -> Part:
    """The board's printed face as a part: a tilted plane height field, NaN off the sheet.

    Args:
        R_pb: (3, 3) rotation board -> part frame (the stage carries the part frame).
        t_pb: (3,) board origin in the part frame, mm.
    """
    n = R_pb[:, 2]
    if abs(n[2]) < 0.2:
        raise ValueError(f"board tilted {np.degrees(np.arccos(abs(n[2]))):.0f} deg from the stage: "
                         "too steep for a height field (at most 78 deg)")
    x0, x1, y0, y1 = board.paper_mm()

    def surface(x: Array, y: Array) -> Array:
        z = t_pb[2] - (n[0] * (x - t_pb[0]) + n[1] * (y - t_pb[1])) / n[2]
        d = np.stack([x - t_pb[0], y - t_pb[1], z - t_pb[2]], axis=-1)
        u, v = d @ R_pb[:, 0], d @ R_pb[:, 1]
        return np.where((u >= x0) & (u <= x1) & (v >= y0) & (v <= y1), z, np.nan)

    corners_p = board.outline() @ R_pb.T + t_pb
    if corners_p[:, 2].min() < 0.0:
        raise ValueError(f"board pose: the sheet dips {-corners_p[:, 2].min():.1f} mm "
                         "below the stage top")
    return Part(name="chessboard", description="printed chessboard on a flat backing",
                size_mm=(1000.0, 2000.0), kind="analytic", material=PAPER,
                scan_range_mm=(0.0, 2000.0), step_mm=1.0, _surface=surface,
                z_max_mm=float(corners_p[:, 2].max()))


@dataclass(frozen=True)
class StripeBand:
    """The laser's expected electrons around the stripe (no noise).

    Attributes:
        columns: (K,) int64 lit image columns.
        rows: (2B+1, K) int64 image rows of the band of each column.
        electrons: (2B+1, K) float32 expected electrons, albedo-scaled and speckled.
        row_px: (K,) true stripe centre row per column, px.
    """

    columns: npt.NDArray[np.int64]
    rows: npt.NDArray[np.int64]
    electrons: Image32
    row_px: Array


def stripe_on_board(scene: Scene, albedo: Image32, *, exposure_ms: float,
                    stage_mm: float) -> StripeBand:
    """The laser stripe on the board (scene.part from :func:`board_part`), render steps 1-7a.

    Each band pixel is scaled by its albedo over the paper's (``albedo`` (H, W)), then
    the sheet's static speckle field multiplies it (:func:`render.band_speckle`).
    """
    cut = scene_cut(scene, stage_mm)
    lit, shape, e0, _ = lit_cut(scene, cut, exposure_ms=exposure_ms)
    amp = e0 * shape.sigma_row_px / shape.sigma_px
    rows, signal = band_electrons(scene, lit.row_px, amp, shape)
    inside = (rows >= 0) & (rows < scene.sensor.height)
    cols = np.broadcast_to(lit.columns[None, :], rows.shape)
    local = albedo[np.clip(rows, 0, scene.sensor.height - 1), cols]
    signal = np.where(inside, signal * local / np.float32(scene.part.material.albedo), 0.0)
    speckle = band_speckle(scene, lit, shape, rows, cut.field_uv)
    if speckle is not None:
        signal = signal * speckle
    return StripeBand(columns=lit.columns, rows=rows, electrons=signal.astype(np.float32),
                      row_px=lit.row_px)


def expose(sensor: SensorModel, ambient_e: Image32, stripe: StripeBand | None, *,
           exposure_ms: float, rng: np.random.Generator) -> npt.NDArray[np.uint8]:
    """One frame: ambient + laser electrons + dark current, blooming, then the sensor.

    Args:
        ambient_e: (H, W) expected ambient electrons.
        stripe: the laser's band, or None for a laser-off frame.
        exposure_ms: exposure time, ms.
        rng: noise source.

    Returns:
        (H, W) uint8 image.
    """
    e = ambient_e + np.float32(sensor.dark_current_e_s * exposure_ms * 1e-3)
    if stripe is not None and stripe.columns.size:
        rows = np.clip(stripe.rows, 0, sensor.height - 1)
        cols = np.broadcast_to(stripe.columns[None, :], rows.shape)
        inside = (stripe.rows >= 0) & (stripe.rows < sensor.height)
        band = e[rows, cols] + stripe.electrons
        offset = stripe.row_px - np.rint(stripe.row_px)
        band = sensor.bloom(band.astype(np.float32), offset)
        e[rows[inside], cols[inside]] = band[inside]
    return sensor.digitize(e.astype(np.float32), rng)
