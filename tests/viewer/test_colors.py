"""Colour maps of the 3D view."""

from __future__ import annotations

import numpy as np

from stripescan.viewer import height_colors, run_color, width_colors
from stripescan.viewer._colors import NO_VALUE_RGB


def test_height_colors_span_viridis_and_clip() -> None:
    rgb = height_colors([0.0, 10.0, -5.0, 20.0], z_range_mm=(0.0, 10.0))
    assert rgb.dtype == np.uint8 and rgb.shape == (4, 3)
    assert tuple(rgb[0]) == (68, 1, 84)
    assert tuple(rgb[1]) == (253, 231, 37)
    assert tuple(rgb[2]) == tuple(rgb[0]) and tuple(rgb[3]) == tuple(rgb[1])


def test_width_colors_are_green_in_band_and_grey_when_unknown() -> None:
    inside = width_colors(np.linspace(8.2, 11.8, 9))
    assert (inside[:, 1] >= inside[:, 0]).sum() >= 6
    narrow, wide, unknown = width_colors([2.0, 30.0, np.nan])
    assert narrow[2] > narrow[0]  # blue
    assert wide[0] > wide[2]  # red
    assert tuple(unknown) == tuple(NO_VALUE_RGB)


def test_run_colors_are_distinct_and_cycle() -> None:
    assert len({run_color(i) for i in range(10)}) == 10
    assert run_color(10) == run_color(0)
