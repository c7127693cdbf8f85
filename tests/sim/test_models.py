"""The physical sub-models, each against an independent reference."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from stripescan.parts import PRESETS
from stripescan.parts.material import Material
from stripescan.sim import LaserModel, SensorModel
from stripescan.sim.radiometry import brdf, scatter_profile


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


def _unit(v: list[float]) -> np.ndarray:
    a = np.array([v], dtype=np.float64)
    return a / np.linalg.norm(a)


def test_brdf_lambertian_limit_and_a_hand_computed_cook_torrance_value() -> None:
    """Against numbers worked out by hand from the GGX / Schlick / Smith formulas
    (Walter et al. 2007), not from the code."""
    n = _unit([0.0, 0.0, 1.0])
    # No specular lobe seen head on (F0 = 0, half vector on the normal): Lambert, albedo / pi.
    lambert = Material("lambert", albedo=0.5, specular_f0=0.0, roughness=0.5)
    assert brdf(lambert, n, n, n)[0] == pytest.approx(0.5 / np.pi, rel=1e-9)
    # Aluminium (alpha 0.15, F0 0.91) at normal incidence and view: D = 1 / (pi alpha^2),
    # F = F0, G1 = 1, spec = F0 / (4 pi alpha^2) = 3.2184, plus 0.06 / pi = 0.0191.
    al = PRESETS["aluminum"]
    assert brdf(al, n, n, n)[0] == pytest.approx(3.2375, abs=2e-4)
    # Mirror pair at 30 deg: c = 0.86603; D as above, F = 0.91 + 0.09 (1 - c)^5 = 0.910004,
    # G1 = 2c / (c + sqrt(a^2 + (1 - a^2) c^2)) = 0.99813, spec = D F G1^2 / (4 c^2) = 4.2753.
    l_dir = _unit([np.sin(np.radians(30)), 0.0, np.cos(np.radians(30))])
    v_dir = _unit([-np.sin(np.radians(30)), 0.0, np.cos(np.radians(30))])
    assert brdf(al, n, l_dir, v_dir)[0] == pytest.approx(4.2753 + 0.0191, rel=1e-3)


def test_brdf_is_reciprocal_and_conserves_energy() -> None:
    rng = np.random.default_rng(0)
    d = rng.normal(size=(2, 500, 3))
    d[..., 2] = np.abs(d[..., 2]) + 0.05
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    n = np.repeat([[0.0, 0.0, 1.0]], 500, axis=0)
    for mat in PRESETS.values():
        np.testing.assert_allclose(brdf(mat, n, d[0], d[1]), brdf(mat, n, d[1], d[0]), rtol=1e-9)
    # Directional albedo: the integral of f_r cos(theta_v) over the hemisphere is at most
    # 1, and at least the diffuse albedo (midpoint rule in theta, phi).
    theta = (np.arange(400) + 0.5) * (np.pi / 2) / 400
    phi = (np.arange(200) + 0.5) * 2 * np.pi / 200
    tt, pp = np.meshgrid(theta, phi, indexing="ij")
    v = np.stack([np.sin(tt) * np.cos(pp), np.sin(tt) * np.sin(pp), np.cos(tt)], -1).reshape(-1, 3)
    dw = (np.sin(tt) * (np.pi / 2 / 400) * (2 * np.pi / 200)).ravel()
    normals = np.repeat([[0.0, 0.0, 1.0]], v.shape[0], axis=0)
    for name in ("matt_ceramic", "aluminum", "white_plastic"):
        mat = PRESETS[name]
        for inc_deg in (0.0, 45.0):
            inc = np.radians(inc_deg)
            l_dir = np.repeat(_unit([np.sin(inc), 0.0, np.cos(inc)]), v.shape[0], axis=0)
            total = float(np.sum(brdf(mat, normals, l_dir, v) * v[:, 2] * dw))
            assert mat.albedo - 1e-3 < total <= 1.0, (name, inc_deg, total)


def test_sensor_saturates_clamps_and_quantises() -> None:
    """The DN expected from the datasheet-style numbers written here, not the model's gain:
    a 7000 e- full well maps to the top of 8 bits, 255 - 3 DN black level + the 40 DN
    clamp = 292 DN over 7000 e-, K = 0.041714 DN/e-."""
    s = SensorModel(full_well_e=7000.0, bit_depth=8, black_level_dn=3.0, black_clamp_dn=40.0,
                    read_noise_e=5.0)
    rng = np.random.default_rng(0)
    e = np.array([[0.0, 100.0, 3500.0, 7000.0, 70000.0]], dtype=np.float32)
    dn = s.digitize(np.repeat(e, 2000, axis=0), rng)
    assert dn.dtype == np.uint8
    means = dn.mean(axis=0)
    assert means[0] == pytest.approx(3.0, abs=0.05)  # clamp: dark is black
    assert means[1] == pytest.approx(3.0, abs=0.05)  # 100 e- = 4.2 DN, under the clamp: cut
    assert means[3] > 250  # at the full well, shot noise pulls half the samples below 255
    assert (dn[:, 4] == 255).all()
    # Half the full well: 3500 e- * 0.041714 = 146.0 DN - 40 + 3 = 109.0 DN; shot and read
    # noise sqrt(3500 + 25) e- = 59.37 e- = 2.477 DN.
    assert means[2] == pytest.approx(109.0, abs=0.3)
    assert dn[:, 2].std() == pytest.approx(2.477, rel=0.1)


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
    """ISO 11146 caustic from the beam's own numbers (650 nm, w0 = 0.15 mm, M^2 = 1.5,
    focus at 290 mm): z_R = pi w0^2 / (M^2 lambda) = 72.49 mm, worked out here."""
    laser = LaserModel(wavelength_nm=650.0, waist_mm=0.15, m2=1.5, focus_mm=290.0)
    z_r = np.pi * 0.15**2 / (1.5 * 650e-6)
    assert z_r == pytest.approx(72.49, abs=0.01)
    assert laser.rayleigh_mm == pytest.approx(z_r, rel=1e-9)
    d = np.array([290.0, 290.0 + z_r, 290.0 - z_r, 200.0, 400.0])
    # At the focus w0; one z_R away w0 sqrt(2) = 0.21213; 90 mm and 110 mm away
    # 0.15 sqrt(1 + (90 / 72.49)^2) = 0.23912 and 0.15 sqrt(1 + (110 / 72.49)^2) = 0.27261.
    np.testing.assert_allclose(laser.radius_mm(d), [0.15, 0.21213, 0.21213, 0.23912, 0.27261],
                               rtol=2e-4)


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
