"""Analytic height fields of the sample parts.

Each recipe is ``f(x_mm, y_mm, **params) -> z_mm``: the part's top surface over
its footprint, part frame (x along the laser line, y the scan direction, z up
from the stage top). Arrays broadcast; no NaN handling here (the footprint is
applied by :class:`stripescan.parts.manifest.Part`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from stripescan.parts.inspection import inspection_block

Array = npt.NDArray[np.float64]
Recipe = Callable[..., Array]


def _smoothstep(t: Array) -> Array:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def plate(x: Array, y: Array, *, thickness_mm: float = 3.0, tilt_x_deg: float = 0.0,
          tilt_y_deg: float = 0.0) -> Array:
    """A flat plate, optionally tilted about the y and x axes."""
    return (thickness_mm + np.tan(np.radians(tilt_x_deg)) * x
            + np.tan(np.radians(tilt_y_deg)) * y + 0.0 * x * y)


def sphere_cap(x: Array, y: Array, *, radius_mm: float = 30.0, center_x_mm: float = 0.0,
               center_y_mm: float = 30.0, center_z_mm: float = -10.0,
               base_mm: float = 3.0) -> Array:
    """A sphere (centre and radius) standing out of a flat base plate."""
    r2 = (x - center_x_mm) ** 2 + (y - center_y_mm) ** 2
    cap = center_z_mm + np.sqrt(np.maximum(radius_mm**2 - r2, 0.0))
    return np.where(r2 < radius_mm**2, np.maximum(cap, base_mm), base_mm)


def step_block(x: Array, y: Array, *, base_mm: float = 3.0, height_mm: float = 15.0,
               x0_mm: float = 0.0, x1_mm: float = 20.0, y0_mm: float = 20.0,
               y1_mm: float = 40.0) -> Array:
    """A base plate with a rectangular block on it: steps that shadow and self-block."""
    inside = (x >= x0_mm) & (x <= x1_mm) & (y >= y0_mm) & (y <= y1_mm)
    return np.where(inside, base_mm + height_mm, base_mm) + 0.0 * x


def stamped(x: Array, y: Array, *, flange_mm: float = 2.0, pan_height_mm: float = 10.0,
            pan_half_width_mm: float = 30.0, side_run_mm: float = 8.0, y0_mm: float = 8.0,
            rise_run_mm: float = 10.0, ramp_y_mm: float = 62.0, ramp_run_mm: float = 8.0,
            bead_y_mm: float = 30.0, bead_height_mm: float = 4.0,
            bead_width_mm: float = 3.0) -> Array:
    """A stamped sheet-metal pan: a gentle rise, a sharp bead (large curvature) on
    the top, and a steep ramp (large slope) at the far end, on a flat flange."""
    sx = _smoothstep((pan_half_width_mm - np.abs(x)) / side_run_mm)
    rise = _smoothstep((y - y0_mm) / rise_run_mm)
    ramp = _smoothstep((ramp_y_mm - y) / ramp_run_mm)
    sy = np.minimum(rise, ramp)
    bead = bead_height_mm * np.exp(-0.5 * ((y - bead_y_mm) / bead_width_mm) ** 2)
    top = pan_height_mm + bead * sx
    return flange_mm + top * sx * sy


def dome(x: Array, y: Array, *, base_mm: float = 2.0, height_mm: float = 18.0,
         semi_x_mm: float = 38.0, semi_y_mm: float = 34.0, center_y_mm: float = 35.0) -> Array:
    """An ellipsoidal convex dome on a base."""
    q = 1.0 - (x / semi_x_mm) ** 2 - ((y - center_y_mm) / semi_y_mm) ** 2
    return base_mm + height_mm * np.sqrt(np.maximum(q, 0.0))


def dish(x: Array, y: Array, *, top_mm: float = 20.0, depth_mm: float = 14.0,
         radius_x_mm: float = 36.0, radius_y_mm: float = 32.0, center_y_mm: float = 35.0,
         rim_mm: float = 4.0) -> Array:
    """A block with a concave (paraboloid-like, smoothed) bowl in its top."""
    q = (x / radius_x_mm) ** 2 + ((y - center_y_mm) / radius_y_mm) ** 2
    bowl = depth_mm * (1.0 - q) ** 2
    rim = _smoothstep((1.0 - np.sqrt(q)) * max(radius_x_mm, radius_y_mm) / rim_mm)
    return top_mm - np.where(q < 1.0, bowl, 0.0) * rim + 0.0 * x


def wave(x: Array, y: Array, *, base_mm: float = 6.0, amplitude_mm: float = 3.0,
         wavelength_mm: float = 30.0, phase_rad: float = 0.0,
         drift_mm_per_mm: float = 0.0) -> Array:
    """A sinusoidal surface across the laser line (a wave-shaped stripe)."""
    return base_mm + amplitude_mm * np.sin(2 * np.pi * x / wavelength_mm + phase_rad
                                           + drift_mm_per_mm * y)


def cylinder_arc(x: Array, y: Array, *, radius_mm: float = 60.0, height_mm: float = 15.0,
                 base_mm: float = 2.0) -> Array:
    """A convex cylinder, axis along y: the stripe is an arc."""
    arc = np.sqrt(np.maximum(radius_mm**2 - x**2, 0.0)) - (radius_mm - height_mm)
    return base_mm + np.maximum(arc, 0.0) + 0.0 * y


def saddle(x: Array, y: Array, *, base_mm: float = 8.0, curvature_per_mm: float = 0.002,
           center_y_mm: float = 35.0) -> Array:
    """A gently curved saddle: a smooth, slowly changing stripe."""
    return base_mm + curvature_per_mm * (x**2 - (y - center_y_mm) ** 2) * 0.5


RECIPES: dict[str, Recipe] = {
    "plate": plate,
    "sphere_cap": sphere_cap,
    "step_block": step_block,
    "stamped": stamped,
    "dome": dome,
    "dish": dish,
    "wave": wave,
    "cylinder_arc": cylinder_arc,
    "saddle": saddle,
    "inspection_block": inspection_block,
}
