"""The line laser: a 650 nm diode with a Powell lens, its plane and its thickness.

The line is a fan in the laser plane; across the plane its intensity is a
Gaussian whose 1/e^2 radius follows the beam caustic of an M^2 beam,
w(d) = w0 sqrt(1 + ((d - d_focus) / z_R)^2), z_R = pi w0^2 / (M^2 lambda)
(ISO 11146). Defaults follow the paper's projector (sec. 6: 650 nm, 5 mW,
line width 0.4 mm at 300 mm, i.e. w0 = 0.2 mm there... we use the thinner
focus of a focusable module, w0 = 0.15 mm, M^2 = 1.5).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class LaserModel:
    """Line laser parameters.

    Attributes:
        wavelength_nm: 650.
        power_mw: optical power of the whole line, mW.
        fan_angle_deg: full opening angle of the fan (Powell lens), deg.
        waist_mm: 1/e^2 radius w0 of the line's thickness at the focus, mm.
        m2: beam quality factor M^2 across the line.
        focus_mm: distance from the laser to the focus, mm.
        position_s: (3,) laser origin in the sensor frame, mm (the fan's apex).
    """

    wavelength_nm: float = 650.0
    power_mw: float = 5.0
    fan_angle_deg: float = 30.0
    waist_mm: float = 0.15
    m2: float = 1.5
    focus_mm: float = 290.0
    position_s: tuple[float, float, float] = (0.0, 0.0, 300.0)

    @property
    def rayleigh_mm(self) -> float:
        return float(np.pi * self.waist_mm**2 / (self.m2 * self.wavelength_nm * 1e-6))

    def radius_mm(self, distance_mm: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """1/e^2 radius of the line's thickness at a distance from the laser, mm."""
        return self.waist_mm * np.sqrt(1.0 + ((distance_mm - self.focus_mm) / self.rayleigh_mm) ** 2)

    def line_power_density_w_mm(self, distance_mm: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Power per unit length along the line at a distance (flat-top fan), W/mm."""
        length = 2.0 * distance_mm * np.tan(np.radians(self.fan_angle_deg) / 2.0)
        return self.power_mw * 1e-3 / length
