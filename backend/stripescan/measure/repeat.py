"""Repeatability: a job's values over repeated scans (seeds) of each run label, and which
label measures most repeatably (docs/measure.md, ``stripescan study --job``).

A value's spread under one label is its sample standard deviation s over the n scans
(ddof = 1), with the chi-square interval s * sqrt((n - 1) / chi2(1 - a/2, n - 1)) ..
s * sqrt((n - 1) / chi2(a/2, n - 1)) (normal errors). A label is called more repeatable
than another only where the F test of their variances says so: s_other^2 / s_best^2 above
F(1 - a/2, n_other - 1, n_best - 1); with three seeds a side that takes a ratio of
standard deviations above 6.2.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

CONFIDENCE = 0.95
"""Of the standard deviations' intervals and of the F test between labels."""


@dataclass(frozen=True)
class Spread:
    """One value's spread over one label's scans.

    Attributes:
        part, label: whose scans.
        value: ``tool.value`` (e.g. ``groove.depth_mm``).
        n: scans that gave it.
        mean, std, range: over those scans (std with n - 1; NaN under two).
        low, high: the std's chi-square interval at :data:`CONFIDENCE` (NaN under two).
    """

    part: str
    label: str
    value: str
    n: int
    mean: float
    std: float
    range: float
    low: float = float("nan")
    high: float = float("nan")


def measured_values(result: Mapping[str, Any]) -> dict[str, float]:
    """``{"tool.value": number}`` of a job's result (``run_job``'s dict)."""
    return {f"{t['name']}.{k}": float(v) for t in result["tools"] for k, v in t["values"].items()}


def spreads(rows: Sequence[Mapping[str, Any]]) -> list[Spread]:
    """The spread of every value per (part, label) over rows ``{"part", "label",
    "values": {tool.value: number}}`` (one a scan)."""
    groups: dict[tuple[str, str, str], list[float]] = {}
    for row in rows:
        for key, v in row["values"].items():
            groups.setdefault((row["part"], row["label"], key), []).append(float(v))
    out = []
    for (part, label, key), vals in groups.items():
        a = np.asarray(vals)
        std, low, high = _std_interval(a)
        out.append(Spread(part, label, key, len(a), float(a.mean()), std,
                          float(a.max() - a.min()), low, high))
    return out


def _std_interval(a: np.ndarray) -> tuple[float, float, float]:
    """The sample standard deviation of ``a`` and its chi-square interval (NaN under two)."""
    if len(a) < 2:
        return float("nan"), float("nan"), float("nan")
    std, dof = float(a.std(ddof=1)), len(a) - 1
    alpha = 1.0 - CONFIDENCE
    return (std, std * float(np.sqrt(dof / stats.chi2.ppf(1 - alpha / 2, dof))),
            std * float(np.sqrt(dof / stats.chi2.ppf(alpha / 2, dof))))


TIE = "tie"
"""What :func:`most_repeatable` says where no label's spread is smaller than every
other's by the F test (the intervals do not separate them; also labels whose runs came
out identical)."""


def smaller_spread(best: Spread, other: Spread) -> bool:
    """Whether ``best``'s variance is below ``other``'s by the two-sided F test at
    :data:`CONFIDENCE` (a zero spread is below any non-zero one)."""
    if best.n < 2 or other.n < 2 or not other.std > best.std:
        return False
    if best.std == 0.0:
        return True
    crit = float(stats.f.ppf(0.5 + CONFIDENCE / 2, other.n - 1, best.n - 1))
    return (other.std / best.std) ** 2 > crit


def contenders(found: Sequence[Spread]) -> dict[str, list[str]]:
    """Per ``part/tool.value``, the label of the smallest standard deviation first, then
    the labels whose spread the F test cannot put above it (:func:`smaller_spread`)."""
    by: dict[str, list[Spread]] = {}
    for s in found:
        if np.isfinite(s.std):
            by.setdefault(f"{s.part}/{s.value}", []).append(s)
    out: dict[str, list[str]] = {}
    for key, group in by.items():
        group = sorted(group, key=lambda s: s.std)
        out[key] = [group[0].label] + [s.label for s in group[1:]
                                       if not smaller_spread(group[0], s)]
    return out


def most_repeatable(found: Sequence[Spread]) -> dict[str, str]:
    """Per ``part/tool.value``, the label of the smallest standard deviation where the F
    test puts it below every other label's, else :data:`TIE` (a value one label alone
    has gives no verdict)."""
    out = {}
    for key, labels in contenders(found).items():
        alone = sum(1 for s in found if f"{s.part}/{s.value}" == key and np.isfinite(s.std)) < 2
        out[key] = TIE if alone or len(labels) > 1 else labels[0]
    return out


def verdict(found: Sequence[Spread]) -> str | None:
    """The label that is most repeatable (by the F test) for the most values; None
    without any value one label wins, or when two labels win as many."""
    wins = [w for w in most_repeatable(found).values() if w != TIE]
    if not wins:
        return None
    counts = sorted(((wins.count(lb), lb) for lb in set(wins)), reverse=True)
    if len(counts) > 1 and counts[0][0] == counts[1][0]:
        return None
    return counts[0][1]


def markdown(found: Sequence[Spread], *, seeds: int) -> str:
    """A table per part: each value's standard deviation, its interval and range per
    label (um for mm values, deg, mm3), the label the F test puts below all others
    (:func:`most_repeatable`), and the verdict."""
    lines: list[str] = []
    labels = list(dict.fromkeys(s.label for s in found))
    best = most_repeatable(found)
    close = contenders(found)
    for part in dict.fromkeys(s.part for s in found):
        lines += [f"### {part} ({seeds} seeds)", "",
                  "| value | " + " | ".join(f"{lb}: std [95 % CI], range" for lb in labels)
                  + " | most repeatable |",
                  "| --- |" + " --- |" * (len(labels) + 1)]
        by = {(s.label, s.value): s for s in found if s.part == part}
        for value in dict.fromkeys(s.value for s in found if s.part == part):
            scale, unit = (1000.0, "um") if value.endswith("_mm") else (1.0, value.rsplit("_", 1)[-1])
            cells = []
            for lb in labels:
                s = by.get((lb, value))
                cells.append("-" if s is None else _cell(s, scale, unit))
            key = f"{part}/{value}"
            won = best.get(key, "-")
            if won == TIE:
                won = f"{TIE} ({', '.join(close[key])})"
            lines.append(f"| {value} | " + " | ".join(cells) + f" | {won} |")
        lines.append("")
    winner = verdict(found)
    wins = [w for w in best.values() if w != TIE]
    tally = ", ".join(f"{lb} {wins.count(lb)}" for lb in labels if lb in wins) or "none"
    lines.append("Most repeatable overall (below every other label by the F test for the "
                 "most values): " + (f"**{winner}**" if winner else
                                     "no label (no value separates the labels)")
                 + f"; values won: {tally}, of {len(best)}.")
    return "\n".join(lines) + "\n"


def _cell(s: Spread, scale: float, unit: str) -> str:
    if not np.isfinite(s.std):
        return f"n = {s.n}"
    return (f"{s.std * scale:.2f} [{s.low * scale:.2f}, {s.high * scale:.2f}], "
            f"{s.range * scale:.2f} {unit}")
