"""Laser speckle: a static, spatially correlated intensity pattern fixed to the part.

Subjective (image-plane) speckle is formed by the camera lens: the coherent
light scattered by the rough surface interferes in the image, with a grain set
by the lens's aperture. For a circular pupil the amplitude correlation is the
Airy pattern, so in the image the grain (first zero radius 1.22 lambda N_img,
FWHM of the intensity autocovariance 1.03 lambda N_img) scales with
``lambda N_img``, N_img = N (1 + m) the image-side working f-number (Goodman,
*Speckle Phenomena in Optics*, ch. 5). Here: 650 nm at f/8, m = 0.042 ->
5.4 um, 1.44 px of 3.75 um.

The pattern belongs to the surface, not to the frame: a point of the part
always shows the same speckle (same stage position, any exposure), and the
pattern moves with the part. It is a field over the part's (x, y), generated
once: a complex circular Gaussian field low-pass filtered by the pupil
projected onto the surface (an ellipse: stretched across the line by the
camera's oblique view), whose squared modulus, normalised to mean 1, is
fully developed speckle (exponential statistics, contrast 1). A material
whose returned light is only partly speckled (light scattered inside the
volume, whose path spread exceeds the diode's coherence length, adds as
intensity) has the intensity ``(1 - C) + C I_fd``: mean 1, contrast C, the
same grain. The field is a periodic tile (1024 x 1024 cells of a quarter
grain, about 35 mm), sampled bilinearly.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import numpy.typing as npt
import scipy.fft

Array = npt.NDArray[np.float64]
Image32 = npt.NDArray[np.float32]


@dataclass(frozen=True)
class SpeckleField:
    """Speckle intensity multiplier on a part's surface, a periodic tile in part (x, y).

    Attributes:
        intensity: (n, n) float32, mean 1, std ``contrast``; index [iy, ix].
        cell_mm: grid spacing of the tile, mm.
        contrast: the material's speckle contrast (std / mean), 0..1.
    """

    intensity: Image32
    cell_mm: float
    contrast: float

    def sample(self, x_mm: Array, y_mm: Array) -> Image32:
        """Bilinear sample of the multiplier at part points (the tile wraps).

        Args:
            x_mm, y_mm: part coordinates of the points, any matching shape, mm.

        Returns:
            float32 array of their shape.
        """
        n = self.intensity.shape[0]
        mask = np.int32(n - 1)  # n is a power of two: wrapping is a bit mask
        u = (np.asarray(x_mm) * (1.0 / self.cell_mm)).astype(np.float32)
        v = (np.asarray(y_mm) * (1.0 / self.cell_mm)).astype(np.float32)
        u0, v0 = np.floor(u), np.floor(v)
        fu, fv = u - u0, v - v0
        i0 = u0.astype(np.int32) & mask
        j0 = v0.astype(np.int32) & mask
        i1 = (i0 + 1) & mask
        r0 = j0 * np.int32(n)
        r1 = ((j0 + 1) & mask) * np.int32(n)
        flat = self.intensity.ravel()
        a, b = np.take(flat, r0 + i0), np.take(flat, r0 + i1)
        c, d = np.take(flat, r1 + i0), np.take(flat, r1 + i1)
        top = a + fu * (b - a)
        return top + fv * (c + fu * (d - c) - top)


def image_grain_um(wavelength_nm: float, f_number: float, magnification: float) -> float:
    """Subjective speckle size lambda N (1 + m) in the image plane, um."""
    return wavelength_nm * 1e-3 * f_number * (1.0 + magnification)


def part_seed(part_name: str, rig_seed: int) -> tuple[int, int]:
    """The speckle field's seed: the rig's seed and the part's name (crc32)."""
    return (int(rig_seed), zlib.crc32(part_name.encode()))


def speckle_field(*, grain_x_mm: float, grain_y_mm: float, contrast: float,
                  seed: tuple[int, int], cells: int = 1024) -> SpeckleField | None:
    """The speckle field of a surface (cached: rigs on the same part share it).

    Args:
        grain_x_mm, grain_y_mm: grain lambda N_w projected on the surface along
            part x and y, mm (the pupil's cut-off is 1 / (2 grain) cycles/mm).
        contrast: std / mean of the intensity, 0..1 (0: no speckle, None returned).
        seed: from :func:`part_seed`.
        cells: tile size, cells per side, a power of two (a quarter of the finer
            grain each).
    """
    if cells < 2 or cells & (cells - 1):
        raise ValueError(f"speckle tile: cells must be a power of two, got {cells}")
    if contrast <= 0.0:
        return None
    return _field(float(grain_x_mm), float(grain_y_mm), float(contrast), seed, int(cells))


@lru_cache(maxsize=8)
def _field(grain_x_mm: float, grain_y_mm: float, contrast: float, seed: tuple[int, int],
           cells: int) -> SpeckleField:
    # White circular Gaussian noise is white in the frequency domain too: draw
    # only the spectrum inside the pupil, then one inverse FFT.
    cell = min(grain_x_mm, grain_y_mm) / 4.0
    rng = np.random.default_rng(list(seed))
    freq = np.fft.fftfreq(cells, d=cell)  # cycles/mm
    pupil = (freq[None, :] * grain_x_mm) ** 2 + (freq[:, None] * grain_y_mm) ** 2 <= 0.25
    spectrum = np.zeros((cells, cells), dtype=np.complex64)
    draw = rng.standard_normal((int(pupil.sum()), 2), dtype=np.float32)
    spectrum[pupil] = draw[:, 0] + 1j * draw[:, 1]
    amplitude = scipy.fft.ifft2(spectrum)
    developed = (amplitude.real**2 + amplitude.imag**2).astype(np.float32)
    developed /= developed.mean()
    # Bilinear sampling between cells smooths the pattern a little (its std
    # drops ~4 %): measured at random points, it is scaled back to 1.
    probe = SpeckleField(developed, cell, 1.0).sample(*rng.uniform(0.0, cells * cell, (2, 65536)))
    developed = np.maximum(1.0 + (developed - 1.0) / np.float32(probe.std()), 0.0)
    intensity = ((1.0 - contrast) + contrast * developed).astype(np.float32)
    intensity.setflags(write=False)
    return SpeckleField(intensity=intensity, cell_mm=cell, contrast=contrast)


def rig_speckle(contrast: float, *, wavelength_nm: float, f_number: float, focal_mm: float,
                standoff_mm: float, view_deg: float, seed: tuple[int, int]) -> SpeckleField | None:
    """The field a camera of this lens sees on a surface of this contrast.

    The image grain lambda N (1 + m), m = f / (standoff - f), is projected on the
    surface at the renderer's scale (standoff / f, as the pinhole calibration
    maps pixels), and stretched across the line by 1 / cos(view), the camera's
    angle from the normal of a flat part.

    Args:
        contrast: the material's speckle contrast.
        wavelength_nm: laser wavelength, nm.
        f_number: lens aperture N.
        focal_mm: focal length, mm.
        standoff_mm: camera centre to the aim point, mm.
        view_deg: camera's angle from the flat part's normal, deg.
        seed: from :func:`part_seed`.
    """
    m = focal_mm / (standoff_mm - focal_mm)
    grain_mm = image_grain_um(wavelength_nm, f_number, m) * 1e-3 * standoff_mm / focal_mm
    return speckle_field(grain_x_mm=grain_mm, grain_y_mm=grain_mm / np.cos(np.radians(view_deg)),
                         contrast=contrast, seed=seed)
