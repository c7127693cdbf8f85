"""The camera's sensor, in EMVA 1288 terms: photons -> electrons -> 8-bit DN.

Default values are those of a global-shutter 1280 x 960 CMOS of the AR0134
class (onsemi AR0134CS datasheet: 3.75 um pixels, about 54 fps at full
resolution; EMVA 1288 reports of cameras built on it give a saturation capacity
near 7 ke-, temporal dark noise near 5 e-, quantum efficiency near 0.5 at 650 nm,
dark current of tens of e-/s at room temperature). The black level offset of
machine-vision cameras is typically set to a few DN so that the noise floor is
not clipped away entirely.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

PLANCK_J_S = 6.62607015e-34
LIGHT_M_S = 299_792_458.0


@dataclass(frozen=True)
class SensorModel:
    """EMVA 1288 sensor parameters.

    Attributes:
        width, height: pixels (columns, rows).
        pixel_um: pixel pitch, um.
        quantum_efficiency: eta at the laser wavelength, electrons per photon.
        full_well_e: saturation capacity, e-.
        read_noise_e: temporal dark noise sigma_d, e-.
        dark_current_e_s: dark current, e-/s.
        black_level_dn: offset added before quantisation, DN (the dark level of the image).
        black_clamp_dn: the camera's black level clamp (noise floor suppression, as
            laser-line cameras have): signal below this many DN above the black level
            is clamped to the black level, and the rest is shifted down by it.
        bit_depth: output bits (8).
        blooming: fraction of the charge above full well that spills into the
            vertical neighbours instead of being drained by the anti-blooming gate.
        exposure_limits_ms: shortest and longest exposure, ms.
        frame_rate_hz: frame rate at full resolution.
    """

    width: int = 1280
    height: int = 960
    pixel_um: float = 3.75
    quantum_efficiency: float = 0.50
    full_well_e: float = 7000.0
    read_noise_e: float = 5.0
    dark_current_e_s: float = 25.0
    black_level_dn: float = 3.0
    black_clamp_dn: float = 40.0
    bit_depth: int = 8
    blooming: float = 0.5
    exposure_limits_ms: tuple[float, float] = (0.05, 50.0)
    frame_rate_hz: float = 54.0

    @property
    def gain_dn_per_e(self) -> float:
        """Overall system gain K: the full well maps to the top of the output range."""
        top = 2**self.bit_depth - 1 - self.black_level_dn + self.black_clamp_dn
        return top / self.full_well_e

    def photons_per_joule(self, wavelength_nm: float) -> float:
        return wavelength_nm * 1e-9 / (PLANCK_J_S * LIGHT_M_S)

    def digitize(self, electrons: npt.NDArray[np.float32],
                 rng: np.random.Generator) -> npt.NDArray[np.uint8]:
        """Mean signal electrons (dark current included) -> noisy, clipped 8-bit DN.

        Shot noise (Poisson, in its Gaussian limit) and read noise are added, the
        charge is clipped at the full well, converted with the gain K, offset by
        the black level clamp, offset by the black level, quantised and clipped
        to [0, 2^bits - 1].
        """
        e = np.maximum(electrons, 0.0)
        noise = rng.standard_normal(e.shape, dtype=np.float32)
        e = e + noise * np.sqrt(e + np.float32(self.read_noise_e**2))
        np.minimum(e, np.float32(self.full_well_e), out=e)
        dn = e * np.float32(self.gain_dn_per_e) - np.float32(self.black_clamp_dn)
        np.maximum(dn, 0.0, out=dn)
        dn += np.float32(self.black_level_dn + 0.5)
        return np.clip(dn, 0, 2**self.bit_depth - 1).astype(np.uint8)

    def bloom(self, electrons: npt.NDArray[np.float32],
              centre_offset: npt.NDArray[np.float64] | None = None) -> npt.NDArray[np.float32]:
        """Spill charge above the full well into the pixels above and below.

        Args:
            electrons: (rows, cols) mean electrons of a band around the stripe,
                the stripe centred near the middle row.
            centre_offset: (cols,) where the stripe's centre lies relative to the
                middle row, px (-0.5 .. 0.5); 0 when not given.

        Returns:
            the band after blooming: a share ``blooming`` of the charge above the
            full well leaves its pixel toward the nearer end of the stripe (pixels
            below the centre spill downward, those above upward, the centre pixel
            both ways in proportion), filling the unsaturated pixels beyond the
            saturated run up to the full well. Charge is conserved and the centroid
            of the spilled charge stays on the stripe's centre.
        """
        fw = np.float32(self.full_well_e)
        over = np.maximum(electrons - fw, 0.0) * np.float32(self.blooming)
        out = np.minimum(electrons, fw)
        cols = np.nonzero(over.sum(axis=0) > 0)[0]
        if cols.size == 0 or self.blooming <= 0:
            return out
        mid = electrons.shape[0] // 2
        off = np.zeros(cols.size) if centre_offset is None else np.asarray(centre_offset)[cols]
        d = np.arange(electrons.shape[0])[:, None] - mid - off[None, :]
        down_share = np.clip(0.5 + d, 0.0, 1.0).astype(np.float32)
        sub_over = over[:, cols]
        spills = {1: (sub_over * down_share).sum(axis=0), -1: (sub_over * (1 - down_share)).sum(axis=0)}
        sub = out[:, cols]
        for direction, rows in ((1, np.arange(mid + 1, sub.shape[0])),
                                (-1, np.arange(mid - 1, -1, -1))):
            side = sub[rows]
            room = fw - side
            filled_before = np.cumsum(room, axis=0) - room
            sub[rows] = side + np.clip(spills[direction][None, :] - filled_before, 0.0, room)
        out[:, cols] = sub
        return out
