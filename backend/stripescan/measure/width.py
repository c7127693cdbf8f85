"""``width``: the distance between two edges along a section."""

from __future__ import annotations

import numpy as np

from stripescan.measure.cloud import Cloud, MeasureError, Section, profile
from stripescan.measure.fit import Array, crossings, mid_level
from stripescan.measure.result import Measurement, mark

BIN_MM = 0.05
"""The profile of a band of sections is averaged in bins of this length (mean s, mean z
per bin) before edges are looked for."""


def binned(s: Array, z: Array, bin_mm: float = BIN_MM) -> tuple[Array, Array]:
    """The (s, z) samples averaged per bin of ``bin_mm``: (mean s, mean z) of the
    non-empty bins, in order."""
    k = np.floor((s - s[0]) / bin_mm).astype(np.int64)
    count = np.bincount(k)
    full = count > 0
    ms = np.bincount(k, weights=s)[full] / count[full]
    mz = np.bincount(k, weights=z)[full] / count[full]
    return ms, mz


def measure_width(cloud: Cloud, section: Section, *, level_mm: float | None = None) -> Measurement:
    """``width_mm``: from the first to the last crossing of ``level_mm`` (default:
    halfway between the profile's 5th and 95th percentile heights) along the
    section's binned profile, each crossing linear between its two bins;
    ``centre_mm`` the middle of the two."""
    s, z = profile(cloud, section)
    level = mid_level(z, what=section.describe()) if level_mm is None else float(level_mm)
    bs, bz = binned(s, z)
    edges = crossings(bs, bz, level)
    if len(edges) < 2:
        raise MeasureError(f"width: {len(edges)} edge(s) at z = {level:.3f} mm in the "
                           f"{section.describe()}, need two")
    left, right = float(edges[0]), float(edges[-1])
    return Measurement(values={"width_mm": right - left, "centre_mm": (left + right) / 2},
                       points=int(len(s)),
                       marks=(mark("level", (left, level), (right, level)),
                              mark("edge", (left, level)), mark("edge", (right, level))))
