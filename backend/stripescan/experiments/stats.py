"""Statistics of a study over seeds: means with a 95 % confidence interval, paired
differences against a reference run, and the verdict a reviewer accepts.

A run's metric over n seeds is reported as its mean and the Student t interval
``mean +- t(1 - alpha / 2, n - 1) * s / sqrt(n)`` (``s``: the sample standard
deviation, ddof = 1). Two runs of the same part are compared seed by seed (the
same seed renders the same noise): the interval of the paired differences
``label - reference``. "better" or "worse" is said only where that interval
excludes zero, in the metric's direction (:data:`DIRECTIONS`); otherwise "tie".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import stats

Direction = Literal["higher", "lower"]
Verdict = Literal["better", "worse", "tie"]

DIRECTIONS: dict[str, Direction] = {
    "R_eff": "higher",
    "points": "higher",
    "points_per_frame": "higher",
    "in_band_fraction": "higher",
    "coverage": "higher",
    "R_in": "lower",
    "truth_rmse_mm": "lower",
    "matched_rmse_mm": "lower",
    "saturated_share": "lower",
    "truth_p95_mm": "lower",
    "truth_max_mm": "lower",
    "frames": "lower",
    "frames_per_profile": "lower",
    "scan_time_s": "lower",
    "holes": "lower",
}
"""Which way is better for each metric a verdict is given on (higher R_eff, lower
truth RMSE, ...). Metrics not named here (e.g. a signed bias) get intervals but
no verdict."""


@dataclass(frozen=True)
class Interval:
    """A mean and its confidence interval.

    Attributes:
        mean: the sample mean.
        low, high: the interval's ends (None with fewer than two values).
        n: the number of values.
    """

    mean: float
    low: float | None
    high: float | None
    n: int

    @property
    def half_width(self) -> float | None:
        """Half the interval's width (None with fewer than two values)."""
        return None if self.high is None else self.high - self.mean


def mean_interval(values: Sequence[float | None], *, confidence: float = 0.95) -> Interval | None:
    """The mean of ``values`` and its Student t interval (n - 1 degrees of freedom).

    Returns:
        None for no (finite) value; an interval without ends for one value.
    """
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=np.float64)
    if x.size == 0:
        return None
    mean = float(x.mean())
    if x.size < 2:
        return Interval(mean=mean, low=None, high=None, n=1)
    t = float(stats.t.ppf(0.5 + confidence / 2, df=x.size - 1))
    half = t * float(x.std(ddof=1)) / math.sqrt(x.size)
    return Interval(mean=mean, low=mean - half, high=mean + half, n=int(x.size))


def paired_difference(values: Sequence[float | None], reference: Sequence[float | None], *,
                      confidence: float = 0.95) -> Interval | None:
    """The interval of ``values[i] - reference[i]``, pairs with a missing value left out.

    Raises:
        ValueError: the two sequences differ in length.
    """
    if len(values) != len(reference):
        raise ValueError(f"paired values need equal lengths, got {len(values)} and "
                         f"{len(reference)}")
    diffs = [a - b for a, b in zip(values, reference, strict=True)
             if a is not None and b is not None and math.isfinite(a) and math.isfinite(b)]
    return mean_interval(diffs, confidence=confidence)


def verdict(difference: Interval | None, direction: Direction) -> Verdict | None:
    """"better"/"worse" where the interval of the difference excludes zero, "tie"
    where it contains zero; None without an interval (fewer than two pairs)."""
    if difference is None or difference.low is None or difference.high is None:
        return None
    if difference.low <= 0.0 <= difference.high:
        return "tie"
    higher = difference.low > 0.0
    return "better" if higher == (direction == "higher") else "worse"
