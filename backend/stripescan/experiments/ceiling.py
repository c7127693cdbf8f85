"""The points-per-frame ceiling of a part: how many image columns can give a point at all.

A column gives at most one point per frame, and only where the laser line lies on the
part, lit (not in the laser's shadow), seen by the camera (not occluded by the part)
and inside the image: the simulator's truth says so per column
(:attr:`stripescan.devices.protocols.FrameTruth.visible`, which depends on the
geometry only, never on the exposure or the noise). The ceiling of a single-exposure
step-mode scan is the mean over its profiles of that count: no exposure controller can
take more points per captured frame, and one that retakes frames or takes several per
profile takes fewer.

:func:`visible_columns` renders one frame per profile at the scan's own stage positions
(``start``, ``start + step``, ... up to ``stop``, as the scan engine steps) and counts
the visible columns of each; :func:`points_ceiling` is their mean with its spread over
the profiles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from stripescan.devices.protocols import Rig, TruthSource
from stripescan.parts import Part

CEILING_EXPOSURE_MS = 1.0
"""The exposure of the frames the count is read from (any: visibility is geometry)."""


@dataclass(frozen=True)
class Ceiling:
    """The points-per-frame ceiling of one part's scan.

    Attributes:
        part: the part's name.
        step_mm: the profile spacing, mm.
        profiles: how many profiles the scan has.
        mean: mean visible columns per profile: the ceiling of points per frame.
        std: their standard deviation over the profiles.
        low, high: the fewest and the most of one profile.
    """

    part: str
    step_mm: float
    profiles: int
    mean: float
    std: float
    low: int
    high: int


def scan_positions(start_mm: float, stop_mm: float, step_mm: float) -> list[float]:
    """The stage positions of a step-mode scan: from ``start_mm`` by ``step_mm`` while
    not past ``stop_mm`` (the engine's loop, the same sums).

    Raises:
        ValueError: a step that is not positive.
    """
    if not step_mm > 0:
        raise ValueError(f"step_mm must be positive, got {step_mm}")
    out, position = [], float(start_mm)
    while position <= stop_mm + 1e-9:
        out.append(position)
        position = position + step_mm
    return out


def visible_columns(rig: Rig, positions_mm: list[float]) -> npt.NDArray[np.int64]:
    """The visible columns (truth: lit, seen, on the part, in the image) of one frame at
    each position of a simulated ``rig``.

    Raises:
        TypeError: a rig without ground truth (not simulated).
    """
    if not isinstance(rig, TruthSource):
        raise TypeError(f"the ceiling needs a simulated rig's truth, got {type(rig).__name__}")
    counts = []
    for position in positions_mm:
        frame = rig.capture(CEILING_EXPOSURE_MS, position)
        counts.append(int(np.count_nonzero(rig.truth(frame).visible)))
    return np.asarray(counts, dtype=np.int64)


def points_ceiling(part: Part, rig: Rig, step_mm: float | None = None) -> Ceiling:
    """The ceiling of points per frame of ``part``'s scan over its scan range at
    ``step_mm`` (None: the part's own), counted on ``rig`` (module doc)."""
    step = part.step_mm if step_mm is None else float(step_mm)
    lo, hi = part.scan_range_mm
    counts = visible_columns(rig, scan_positions(lo, hi, step))
    return Ceiling(part=part.name, step_mm=step, profiles=int(counts.size),
                   mean=float(counts.mean()), std=float(counts.std()),
                   low=int(counts.min()), high=int(counts.max()))
