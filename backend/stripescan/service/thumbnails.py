"""A part's picture for the chooser: its height field seen from above, shaded in its
material's look.

Six of the sample parts are flat plates: a colour map of height alone draws them as
one flat colour each, all the same. Here the part is lit by a lamp above its upper
left corner, as a person sees it on the stage: a hillshade of the height field
(``n . l``) gives the relief, the material's diffuse albedo and its specular lobe
(GGX with the material's roughness, scaled by its Fresnel F0) give a matt plate an
even tone and a metal a highlight, and the material's colour in white light tints
it. Height also sets the brightness a little (higher is lighter), so a curved part's
form reads even where the lamp lights it evenly.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

import cv2
import numpy as np
import numpy.typing as npt

from stripescan.parts import Part

THUMBNAIL_PX = 192
"""Length of the thumbnail's long side, px."""

TINTS_RGB: Mapping[str, tuple[float, float, float]] = MappingProxyType({
    "matt ceramic": (0.93, 0.92, 0.88),
    "stamped aluminium": (0.82, 0.85, 0.90),
    "stainless steel": (0.70, 0.72, 0.76),
    "pink resin": (0.96, 0.58, 0.68),
    "brown resin": (0.62, 0.38, 0.22),
    "black plastic": (0.16, 0.16, 0.17),
    "glossy white plastic": (0.96, 0.96, 0.96),
})
"""How the presets' materials look in white light (0..1 RGB), by Material.name; a
material not named here is grey at its albedo."""

_LAMP_MM = np.array([-0.6, -0.6, 1.2])
"""The lamp's position as multiples of the part's long side, from the part's centre
(upper left, above): the view is from straight above, at the same distance."""


def _tint(part: Part) -> npt.NDArray[np.float64]:
    m = part.material
    grey = float(np.clip(0.15 + 0.85 * m.albedo, 0.0, 1.0))
    return np.array(TINTS_RGB.get(m.name, (grey, grey, grey)), dtype=np.float64)


def _height_grid(part: Part, size_px: int) -> tuple[npt.NDArray[np.float64],
                                                     npt.NDArray[np.bool_], float]:
    """(rows, cols) heights (off the part: its lowest height), where the part is, and
    the grid's cell, mm. Rows run along the scan direction (y), columns along x."""
    sx, sy = part.size_mm
    cell = max(sx, sy) / size_px
    x = np.linspace(-sx / 2, sx / 2, max(2, round(sx / cell)))
    y = np.linspace(0.0, sy, max(2, round(sy / cell)))
    z = part.height(x[None, :], y[:, None])
    on = np.isfinite(z)
    return np.where(on, z, np.nanmin(z) if on.any() else 0.0), on, cell


def shade(part: Part, *, size_px: int = THUMBNAIL_PX) -> npt.NDArray[np.float64]:
    """(rows, cols, 3) RGB 0..1 of the part seen from above (module doc)."""
    z, on, cell = _height_grid(part, size_px)
    rows, cols = z.shape
    dz_dy, dz_dx = np.gradient(z, cell)
    normal = np.stack([-dz_dx, -dz_dy, np.ones_like(z)], axis=-1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    side = max(part.size_mm)
    xs = (np.arange(cols) - (cols - 1) / 2) * cell
    ys = (np.arange(rows) - (rows - 1) / 2) * cell
    surface = np.stack(np.broadcast_arrays(xs[None, :], ys[:, None], z), axis=-1)
    to_lamp = _LAMP_MM * side - surface
    to_lamp /= np.linalg.norm(to_lamp, axis=-1, keepdims=True)
    to_eye = np.array([0.0, 0.0, 1.0])
    half = to_lamp + to_eye
    half /= np.linalg.norm(half, axis=-1, keepdims=True)
    n_l = np.clip(np.sum(normal * to_lamp, axis=-1), 0.0, 1.0)
    n_h = np.clip(np.sum(normal * half, axis=-1), 0.0, 1.0)
    m = part.material
    a2 = max(m.roughness, 0.05) ** 2
    ggx = a2 / (np.pi * (n_h**2 * (a2 - 1.0) + 1.0) ** 2)  # GGX normal distribution
    specular = np.clip(m.specular_f0 * ggx * n_l * 0.25, 0.0, 1.0)
    lo, hi = float(z.min()), float(z.max())
    height = (z - lo) / (hi - lo) if hi > lo else np.full_like(z, 0.5)
    diffuse = (0.25 + 0.75 * n_l) * (0.75 + 0.25 * height)
    body = 0.2 + 0.8 * min(1.0, m.albedo + 0.35)  # dark materials stay dark, never black
    picture = _tint(part)[None, None, :] * (body * diffuse)[..., None] + specular[..., None]
    picture[~on] = 0.09
    return np.clip(picture, 0.0, 1.0)


def render_thumbnail(part: Part, *, size_px: int = THUMBNAIL_PX) -> bytes:
    """PNG of :func:`shade` (8-bit RGB, long side ``size_px``).

    Raises:
        RuntimeError: the PNG could not be encoded.
    """
    rgb = np.rint(shade(part, size_px=size_px) * 255.0).astype(np.uint8)
    ok, buf = cv2.imencode(".png", rgb[..., ::-1])
    if not ok:
        raise RuntimeError(f"PNG encoding of the thumbnail of {part.name} failed")
    return buf.tobytes()
