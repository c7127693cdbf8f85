"""Speckle on a rendered matt plate: its grain, its contrast, and that it is static.

The reference is optics, not the renderer: the subjective speckle of a lens of
f-number N at magnification m has a grain of lambda N (1 + m) in the image
(the intensity autocovariance of a circular pupil has a FWHM of 1.03 times
that; Goodman, Speckle Phenomena in Optics). Here m = f / (d - f) for the
12 mm lens focused at the 300 mm standoff, and the grain in pixels is
lambda N (1 + m) / pixel pitch = 1.44 px.

The sensor's noise is independent between two frames while the speckle is
not, so the covariance of two captures of the same profile is the speckle's
alone: the contrast and the autocorrelation are taken from it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from stripescan.parts import load_part
from stripescan.sim import Optics, SensorModel, SimulatedRig

WAVELENGTH_UM = 0.650
F_NUMBER = 8.0
FOCAL_MM = 12.0
STANDOFF_MM = 300.0
PIXEL_UM = 3.75
VIEW_DEG = 30.0  # camera's angle from the plate's normal
MAGNIFICATION = FOCAL_MM / (STANDOFF_MM - FOCAL_MM)
GRAIN_PX = WAVELENGTH_UM * F_NUMBER * (1.0 + MAGNIFICATION) / PIXEL_UM  # 1.44 px
# One grain on the plate across the line: back through the pinhole scale, stretched
# by the oblique view.
GRAIN_Y_MM = GRAIN_PX * PIXEL_UM * 1e-3 * STANDOFF_MM / FOCAL_MM / np.cos(np.radians(VIEW_DEG))
ENVELOPE_COLS = 61
# No black clamp and no blooming: the centre row's DN is proportional to the light.
LINEAR_SENSOR = SensorModel(black_clamp_dn=0.0, blooming=0.0)


def _plate_rig(contrast: float | None = None, seed: int = 3,
               f_number: float = F_NUMBER) -> SimulatedRig:
    part = load_part("plate_matt_ceramic")
    if contrast is not None:
        part = dataclasses.replace(
            part, material=dataclasses.replace(part.material, speckle_contrast=contrast))
    return SimulatedRig(part, seed=seed, sensor=LINEAR_SENSOR, optics=Optics(f_number=f_number))


def _pattern(rig: SimulatedRig, exposure_ms: float, stage_mm: float) -> tuple[
        np.ndarray, np.ndarray]:
    """The stripe's intensity along its centre row over its own envelope, minus 1.

    Returns:
        columns (K,) and the normalised intensity (K,) (mean ~0).
    """
    frame = rig.capture(exposure_ms, stage_mm)
    truth = rig.truth(frame)
    cols = np.nonzero(truth.visible)[0]
    rows = np.rint(truth.row[cols]).astype(int)
    dn = frame.image[rows, cols].astype(np.float64) - LINEAR_SENSOR.black_level_dn
    assert (dn < 250).mean() > 0.995  # hardly any pixel clipped
    envelope = np.convolve(dn, np.ones(ENVELOPE_COLS) / ENVELOPE_COLS, mode="same")
    keep = slice(ENVELOPE_COLS, cols.size - ENVELOPE_COLS)
    return cols[keep], dn[keep] / envelope[keep] - 1.0


def _fwhm_px(a: np.ndarray, b: np.ndarray) -> float:
    """FWHM of the cross-covariance of two patterns along the stripe, px (linear interpolation)."""
    cov = [np.mean(a[: a.size - k] * b[k:]) for k in range(6)]
    acf = np.array(cov) / cov[0]
    k = int(np.argmax(acf < 0.5))
    return float(2.0 * (k - 1 + (acf[k - 1] - 0.5) / (acf[k - 1] - acf[k])))


# 0.54: the estimate for ground ceramic (docs/physics.md); 0.25: a partly developed one
@pytest.mark.parametrize(("contrast", "f_number"), [(0.54, 8.0), (0.25, 8.0), (0.54, 16.0)])
def test_grain_and_contrast_on_a_matt_plate(contrast: float | None, f_number: float) -> None:
    """At f/16 the grain, 2.9 px, is well resolved by the pixels (a grain under
    ~1.4 px cannot be told from 1 px by lags of whole pixels)."""
    rig = _plate_rig(contrast, f_number=f_number)
    expected_c = rig.part.material.speckle_contrast
    light = (f_number / F_NUMBER) ** 2  # the camera equation's 1 / N^2
    cols_a, a = _pattern(rig, 0.15 * light, 30.0)
    cols_b, b = _pattern(rig, 0.2 * light, 30.0)  # same profile, another exposure
    assert (cols_a == cols_b).all() and cols_a.size > 800
    measured_c = np.sqrt(np.mean(a * b))
    assert measured_c == pytest.approx(expected_c, abs=0.1)
    assert _fwhm_px(a, b) == pytest.approx(GRAIN_PX * f_number / F_NUMBER, rel=0.3)


def test_same_point_same_speckle_one_grain_away_another() -> None:
    rig = _plate_rig(0.54)  # a contrast the sensor noise does not hide
    _, a = _pattern(rig, 0.15, 30.0)
    _, again = _pattern(rig, 0.2, 30.0)
    _, shifted = _pattern(rig, 0.15, 30.0 + GRAIN_Y_MM)
    assert np.corrcoef(a, again)[0, 1] > 0.9
    assert abs(np.corrcoef(a, shifted)[0, 1]) < 0.3


def test_the_pattern_moves_with_the_part() -> None:
    """The field belongs to the part and the rig's seed, not to the frame: a second rig
    with the same seed sees the same surface, one with another seed another one."""
    _, a = _pattern(_plate_rig(0.54, seed=3), 0.15, 30.0)
    _, same = _pattern(_plate_rig(0.54, seed=3), 0.15, 30.0)
    _, other = _pattern(_plate_rig(0.54, seed=4), 0.15, 30.0)
    assert np.corrcoef(a, same)[0, 1] > 0.9
    assert abs(np.corrcoef(a, other)[0, 1]) < 0.2
