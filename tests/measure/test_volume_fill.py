"""The volume tool's hole filling (measure/volume.py ``fill_cells``) against surfaces
whose filled values are known: a plane comes back exact inside its holes, a hole at the
region's edge takes the nearest filled cell, a full map is left as it is."""

from __future__ import annotations

import numpy as np
import pytest

from stripescan.measure import Cloud
from stripescan.measure.cloud import Region
from stripescan.measure.volume import fill_cells, measure_volume


def _plane(ny: int = 40, nx: int = 30) -> np.ndarray:
    y, x = np.mgrid[0:ny, 0:nx].astype(float)
    return 0.3 * x - 0.2 * y + 5.0


def test_a_planes_holes_come_back_exact() -> None:
    z = _plane()
    holed = z.copy()
    holed[10:16, 5:25] = np.nan  # a band across
    holed[30:33, 12:14] = np.nan  # a small pocket
    filled = fill_cells(holed)
    assert np.isfinite(filled).all()
    assert np.allclose(filled, z, atol=1e-9)
    # the region's mean, which stood for them before, is not the plane there
    assert abs(np.nanmean(holed) - z[10:16, 5:25].mean()) > 0.5


def test_a_hole_at_the_edge_takes_the_nearest_filled_cell() -> None:
    z = _plane()
    holed = z.copy()
    holed[:, 27:] = np.nan  # the last three columns: past every filled cell
    filled = fill_cells(holed)
    assert np.isfinite(filled).all()
    assert np.allclose(filled[:, 27:], z[:, 26:27], atol=1e-9)


def test_a_full_or_empty_map_is_left_as_it_is() -> None:
    z = _plane()
    assert fill_cells(z) is z
    empty = np.full((4, 4), np.nan)
    assert np.isnan(fill_cells(empty)).all()


def test_a_tilted_plane_with_a_band_missing_gives_its_exact_volume() -> None:
    """z = 1 + 0.1 x + 0.05 y over x, y in [0, 20] mm, points on a 0.25 mm grid with no
    point in y 12..16: the volume above z = 0 is 20 * 20 * (1 + 1 + 0.5) = 1000 mm3 (the
    filled cells' mean stands 0.05 * 2.4 mm low for the band: 4 mm3 short)."""
    g = np.arange(0.125, 20, 0.25)
    x, y = np.meshgrid(g, g)
    keep = (y < 12) | (y > 16)
    pts = np.stack([x[keep], y[keep], 1 + 0.1 * x[keep] + 0.05 * y[keep]], 1)
    got = measure_volume(Cloud.of(pts), Region(x_mm=(0.0, 20.0), y_mm=(0.0, 20.0)),
                         cell_mm=1.0)
    assert got.values["volume_mm3"] == pytest.approx(1000.0, abs=0.01)
    assert got.values["filled_pct"] == pytest.approx(100 * 16 / 20)
