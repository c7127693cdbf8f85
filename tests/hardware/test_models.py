"""The physical sub-models, each against an independent reference."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from stripescan.hardware import LaserModel, SensorModel
from stripescan.hardware.radiometry import brdf, scatter_profile
from stripescan.parts import PRESETS


@pytest.mark.parametrize(("sigma", "length"), [(1.0, 3.0), (0.8, 0.5), (2.0, 8.0)])
def test_scatter_tail_closed_form_matches_numerical_convolution(sigma: float, length: float) -> None:
    r = np.array([-10.0, -2.0, 0.0, 1.5, 6.0, 20.0])
    closed = scatter_profile(r, np.full(r.shape, sigma), np.full(r.shape, length))
    for ri, ci in zip(r, closed, strict=True):
        num = quad(lambda d, ri=ri: np.exp(-0.5 * ((ri - d) / sigma) ** 2)
                   * np.exp(-abs(d) / length) / (2 * length), -300, 300, points=[0.0, ri],
                   limit=400)[0]
        assert ci == pytest.approx(num, rel=1e-6, abs=1e-9)
    # Energy is conserved: it integrates like the Gaussian, sqrt(2 pi) sigma.
    rr = np.linspace(-400, 400, 200001)
    area = np.trapezoid(scatter_profile(rr, np.full(rr.shape, sigma), np.full(rr.shape, length)), rr)
    assert area == pytest.approx(np.sqrt(2 * np.pi) * sigma, rel=1e-4)


def test_lambertian_part_of_the_brdf_and_specular_peak() -> None:
    n = np.array([[0.0, 0.0, 1.0]])
    l_dir = np.array([[0.0, 0.0, 1.0]])
    v = np.array([[0.0, np.sin(0.5), np.cos(0.5)]])
    ceramic = PRESETS["matt_ceramic"]
    assert brdf(ceramic, n, l_dir, v)[0] > ceramic.albedo / np.pi
    # A metal's lobe: much brighter at the mirror direction than off it.
    al = PRESETS["aluminum"]
    mirror = brdf(al, n, l_dir, l_dir)[0]
    off = brdf(al, n, l_dir, v)[0]
    assert mirror > 8 * off


def test_sensor_saturates_clamps_and_quantises() -> None:
    s = SensorModel()
    rng = np.random.default_rng(0)
    e = np.array([[0.0, 100.0, s.full_well_e * 0.5, s.full_well_e, 10 * s.full_well_e]],
                 dtype=np.float32)
    dn = s.digitize(np.repeat(e, 2000, axis=0), rng)
    assert dn.dtype == np.uint8
    means = dn.mean(axis=0)
    assert means[0] == pytest.approx(s.black_level_dn, abs=0.05)  # clamp: dark is black
    assert means[1] == pytest.approx(s.black_level_dn, abs=0.05)  # a weak tail is cut
    assert means[3] > 250  # at the full well, shot noise pulls half the samples below 255
    assert (dn[:, 4] == 255).all()
    # Half the full well: K * e - clamp + black, with shot noise sqrt(e) * K.
    expect = s.gain_dn_per_e * e[0, 2] - s.black_clamp_dn + s.black_level_dn
    assert means[2] == pytest.approx(expect, abs=0.3)
    assert dn[:, 2].std() == pytest.approx(s.gain_dn_per_e * np.sqrt(e[0, 2]), rel=0.1)


def test_blooming_conserves_the_spilled_charge() -> None:
    s = SensorModel(blooming=0.5)
    band = np.zeros((41, 3), dtype=np.float32)
    band[20, :] = [0.5, 2.0, 6.0]
    band *= s.full_well_e
    out = s.bloom(band)
    assert out.max() <= s.full_well_e
    excess = np.maximum(band - s.full_well_e, 0).sum(axis=0)
    gained = out.sum(axis=0) - np.minimum(band, s.full_well_e).sum(axis=0)
    np.testing.assert_allclose(gained, 0.5 * excess, rtol=1e-5)
    # More excess charge, a longer saturated run.
    assert (out[:, 2] >= s.full_well_e).sum() > (out[:, 1] >= s.full_well_e).sum()


def test_beam_caustic() -> None:
    laser = LaserModel()
    assert laser.radius_mm(np.array(laser.focus_mm)) == pytest.approx(laser.waist_mm)
    zr = laser.rayleigh_mm
    assert laser.radius_mm(np.array(laser.focus_mm + zr)) == pytest.approx(
        laser.waist_mm * np.sqrt(2))


def test_blooming_keeps_the_stripe_centre() -> None:
    """Spilled charge must not pull the stripe toward a pixel centre."""
    s = SensorModel(blooming=0.5)
    rows = np.arange(61)[:, None]
    offsets = np.array([-0.4, -0.2, 0.0, 0.25, 0.45])
    centre = 30 + offsets
    band = (4 * s.full_well_e * np.exp(-0.5 * ((rows - centre) / 1.2) ** 2)).astype(np.float32)
    out = s.bloom(band, offsets)
    centroid = (out * rows).sum(axis=0) / out.sum(axis=0)
    np.testing.assert_allclose(centroid, centre, atol=0.03)
