"""Radiometric models of the simulated stripe: reflectance, scattering tail, band height.

Pure functions over arrays, used by :mod:`stripescan.sim.render` (steps 5
and 7 of its image formation).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.special import erfc, erfcx

from stripescan.parts.material import Material
from stripescan.sim.sensor import SensorModel

Array = npt.NDArray[np.float64]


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
