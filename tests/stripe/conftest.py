"""Synthetic stripe frames with known truth, for the stripe tests."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pytest


@dataclass(frozen=True)
class SyntheticFrame:
    """A frame whose column profiles are exact Gaussians, and its truth.

    Attributes:
        image: (rows, cols) uint8 (or float64 when ``quantize`` is False).
        centre_rows: (cols,) true centre row per column.
        sigma_px: (cols,) true sigma per column.
        lit: (cols,) bool, the column carries the stripe.
    """

    image: npt.NDArray[np.generic]
    centre_rows: npt.NDArray[np.float64]
    sigma_px: npt.NDArray[np.float64]
    lit: npt.NDArray[np.bool_]


def make_gaussian_frame(
    *,
    rows: int = 120,
    cols: int = 240,
    sigma_px: float | npt.ArrayLike = 2.0,
    amplitude: float | npt.ArrayLike = 180.0,
    centre_rows: npt.ArrayLike | None = None,
    offset_dn: float = 3.0,
    noise_dn: float = 1.0,
    lit: npt.ArrayLike | None = None,
    seed: int = 0,
    quantize: bool = True,
) -> SyntheticFrame:
    """Column profiles ``offset + A exp(-(r - c)^2 / (2 sigma^2)) + noise``, clipped at 255."""
    rng = np.random.default_rng(seed)
    col = np.arange(cols)
    sig = np.broadcast_to(np.asarray(sigma_px, dtype=np.float64), (cols,))
    amp = np.broadcast_to(np.asarray(amplitude, dtype=np.float64), (cols,)).copy()
    if centre_rows is None:
        centre = rows / 2 + 0.2 * rows * np.sin(2 * np.pi * col / cols) + 0.37
    else:
        centre = np.broadcast_to(np.asarray(centre_rows, dtype=np.float64), (cols,))
    lit_mask = np.ones(cols, bool) if lit is None else np.asarray(lit, dtype=bool)
    amp[~lit_mask] = 0.0
    r = np.arange(rows, dtype=np.float64)[:, None]
    image = offset_dn + amp * np.exp(-0.5 * ((r - centre) / sig) ** 2)
    image = image + rng.normal(0.0, noise_dn, size=image.shape)
    image = np.clip(image, 0.0, 255.0)
    if quantize:
        image = np.round(image).astype(np.uint8)
    return SyntheticFrame(image, np.array(centre), np.array(sig), lit_mask)


@pytest.fixture
def gaussian_frame() -> Callable[..., SyntheticFrame]:
    """The :func:`make_gaussian_frame` factory."""
    return make_gaussian_frame
