"""The per-profile exposure oracle: how accurate any single-exposure controller could be.

A step-mode scan takes one exposure per profile. Given fixed scans of a part at a grid
of exposures (the same profiles, the same seed), every profile's points at every grid
exposure are known with their truth errors, so an oracle that knows the truth can pick,
profile by profile, the exposure a controller should have used. Picking for the least
error alone would keep only the easy columns; the oracle's choice is therefore a
trade between points and error, traced by a Lagrange multiplier ``lam`` (µm² per
point): each profile takes the exposure that minimises ``sse - lam * count`` of its
own points. For every ``lam`` that choice has the least sum of squared errors of all
choices with at least as many points (:func:`frontier`; the lower convex hull of the
(points, sum of squares) pairs), so the RMSE it reaches at a points-per-frame level is
what no controller restricted to the grid beats at that level.

A controller sees a profile only after it has taken it: :func:`lagged` applies each
profile's choice to the next one, the bound of a controller that would set every frame
perfectly for the profile before. The oracle's own figures are optimistic by its
selection on the same noise it is scored on; the lagged choice is scored on noise it
did not choose on.

:func:`probe_scans` makes the grid: fixed scans of a simulated part at each exposure,
each profile's points and their squared truth errors summed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from stripescan.parts import Part
from stripescan.recording.records import ScanConfig
from stripescan.scan.engine import run_scan
from stripescan.scan.metrics import truth_normal_errors
from stripescan.stripe import BpnnModel


@dataclass(frozen=True)
class ProbeGrid:
    """Fixed scans of one part at a grid of exposures.

    Attributes:
        exposures_ms: (E,) the grid, ascending.
        counts: (E, P) points of each profile at each exposure.
        sse_um2: (E, P) their sum of squared truth errors, µm².
    """

    exposures_ms: npt.NDArray[np.float64]
    counts: npt.NDArray[np.int64]
    sse_um2: npt.NDArray[np.float64]

    @property
    def profiles(self) -> int:
        return int(self.counts.shape[1])


@dataclass(frozen=True)
class Choice:
    """One exposure per profile (indices into the grid) and what it gives.

    Attributes:
        index: (P,) grid index per profile.
        points_per_frame: mean points per profile.
        rmse_um: the RMSE of all chosen points, µm (None without points).
        lam: the multiplier it was chosen with (None: not chosen by :func:`frontier`).
    """

    index: npt.NDArray[np.int64]
    points_per_frame: float
    rmse_um: float | None
    lam: float | None = None


def score(grid: ProbeGrid, index: npt.ArrayLike, lam: float | None = None) -> Choice:
    """What the per-profile choice ``index`` gives on ``grid``."""
    idx = np.asarray(index, dtype=np.int64)
    cols = np.arange(grid.profiles)
    n = int(grid.counts[idx, cols].sum())
    s = float(grid.sse_um2[idx, cols].sum())
    return Choice(idx, n / grid.profiles, float(np.sqrt(s / n)) if n else None, lam)


def choose(grid: ProbeGrid, lam: float) -> Choice:
    """Each profile's exposure minimising ``sse - lam * count`` (ties: the lower
    exposure)."""
    return score(grid, np.argmin(grid.sse_um2 - lam * grid.counts, axis=0), lam)


def frontier(grid: ProbeGrid, lams: Sequence[float] | None = None) -> list[Choice]:
    """The oracle's choices over ``lams`` (default: 1000 log-spaced from 0.01 to 10^5
    µm² per point), in order of points per frame, one per distinct choice."""
    grid_lams = np.geomspace(1e-2, 1e5, 1000) if lams is None else np.asarray(lams, float)
    seen: dict[bytes, Choice] = {}
    for lam in grid_lams:
        c = choose(grid, float(lam))
        seen.setdefault(c.index.tobytes(), c)
    return sorted(seen.values(), key=lambda c: c.points_per_frame)


def at_points(choices: Sequence[Choice], points_per_frame: float) -> Choice | None:
    """The oracle's choice with the fewest points per frame at least ``points_per_frame``
    (None: no choice reaches it)."""
    for c in sorted(choices, key=lambda c: c.points_per_frame):
        if c.points_per_frame >= points_per_frame:
            return c
    return None


def lagged(grid: ProbeGrid, choice: Choice) -> Choice:
    """``choice`` shifted by one profile: each profile gets the previous profile's
    exposure (the first keeps its own)."""
    idx = np.concatenate([choice.index[:1], choice.index[:-1]])
    return score(grid, idx, choice.lam)


def probe_scans(part: Part, seed: int, exposures_ms: Sequence[float], step_mm: float, *,
                model: BpnnModel | None = None) -> ProbeGrid:
    """Fixed scans of ``part`` at every exposure of the grid (seed ``seed``, profiles at
    ``step_mm`` over the part's range): each profile's points on the part and the sum of
    their squared truth errors.

    Raises:
        ValueError: scans with different numbers of profiles (cannot be compared).
    """
    counts, sse = [], []
    for t in exposures_ms:
        config = ScanConfig(part=part.name, step_mm=step_mm, mode="fixed",
                            exposure_ms=float(t), seed=seed)
        result = run_scan(config, part=part, model=model)
        frames = np.asarray(result.point_props["frame"], dtype=np.int64)
        err_um = 1000.0 * truth_normal_errors(result.points, part)
        on = np.isfinite(err_um)
        n = len(result.records)
        counts.append(np.bincount(frames[on], minlength=n))
        sse.append(np.bincount(frames[on], weights=err_um[on] ** 2, minlength=n))
    if len({c.size for c in counts}) != 1:
        raise ValueError(f"{part.name}: the fixed scans took different numbers of profiles")
    return ProbeGrid(np.asarray(exposures_ms, dtype=np.float64), np.stack(counts),
                     np.stack(sse))
