"""A turn's coverage over (angle x height) cells: a full cylinder covers them all, one
with a sector the turn did not see loses that sector's share."""

from __future__ import annotations

import numpy as np
import pytest

from stripescan.geometry.turntable import turn_coverage

PER_TURN = 36


def _cylinder(frames: np.ndarray, rows: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """Points on a 20-mm cylinder, 0..40 mm high, two points per 1-mm height bin per frame."""
    z = np.linspace(0.25, rows - 0.25, 2 * rows)
    f = np.repeat(frames, z.size)
    a = np.radians(f * 360.0 / PER_TURN)
    zz = np.tile(z, frames.size)
    return np.stack([20 * np.cos(a), 20 * np.sin(a), zz], axis=1), f


def test_a_full_turn_covers_every_cell() -> None:
    points, frames = _cylinder(np.arange(PER_TURN))
    assert turn_coverage(points, frames, PER_TURN) == pytest.approx(1.0)


def test_a_missing_sector_drops_coverage_by_its_share() -> None:
    seen = np.arange(PER_TURN)
    missing = (seen >= 9) & (seen < 18)  # a 90-degree sector: a quarter of the angles
    points, frames = _cylinder(seen[~missing])
    assert turn_coverage(points, frames, PER_TURN) == pytest.approx(1.0 - 9 / PER_TURN)


def test_a_half_height_side_covers_half_its_angles_cells() -> None:
    full, f_full = _cylinder(np.arange(0, PER_TURN, 2))
    short, f_short = _cylinder(np.arange(1, PER_TURN, 2), rows=20)
    cov = turn_coverage(np.vstack([full, short]), np.concatenate([f_full, f_short]), PER_TURN)
    assert cov == pytest.approx(0.5 + 0.5 * 20 / 40, abs=0.02)


def test_no_points_has_no_coverage() -> None:
    assert turn_coverage(np.zeros((0, 3)), np.zeros(0), PER_TURN) is None
