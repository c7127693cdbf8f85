"""Repeatability: a job's values over repeated scans (seeds) of each run label, and which
label measures most repeatably (docs/measure.md, ``stripescan study --job``)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Spread:
    """One value's spread over one label's scans.

    Attributes:
        part, label: whose scans.
        value: ``tool.value`` (e.g. ``groove.depth_mm``).
        n: scans that gave it.
        mean, std, range: over those scans (std with n - 1; NaN under two).
    """

    part: str
    label: str
    value: str
    n: int
    mean: float
    std: float
    range: float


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
        std = float(a.std(ddof=1)) if len(a) > 1 else float("nan")
        out.append(Spread(part, label, key, len(a), float(a.mean()), std,
                          float(a.max() - a.min())))
    return out


TIE = "tie"
"""What :func:`most_repeatable` says where the smallest spread is shared (the same
scans, e.g. labels whose runs came out identical)."""


def most_repeatable(found: Sequence[Spread]) -> dict[str, str]:
    """Per ``part/tool.value``, the label of the smallest standard deviation, or
    :data:`TIE` where two labels share it (to 1e-12 relative)."""
    by: dict[str, list[Spread]] = {}
    for s in found:
        if np.isfinite(s.std):
            by.setdefault(f"{s.part}/{s.value}", []).append(s)
    out: dict[str, str] = {}
    for key, group in by.items():
        group = sorted(group, key=lambda s: s.std)
        tied = len(group) > 1 and group[1].std - group[0].std <= 1e-12 * max(group[1].std, 1e-30)
        out[key] = TIE if tied else group[0].label
    return out


def verdict(found: Sequence[Spread]) -> str | None:
    """The label that is most repeatable for the most values; None without any value
    one label wins, or when two labels win as many."""
    wins = [w for w in most_repeatable(found).values() if w != TIE]
    if not wins:
        return None
    counts = sorted(((wins.count(lb), lb) for lb in set(wins)), reverse=True)
    if len(counts) > 1 and counts[0][0] == counts[1][0]:
        return None
    return counts[0][1]


def markdown(found: Sequence[Spread], *, seeds: int) -> str:
    """A table per part: each value's standard deviation and range per label (um for
    mm values, deg, mm3), and the verdict."""
    lines: list[str] = []
    labels = list(dict.fromkeys(s.label for s in found))
    best = most_repeatable(found)
    for part in dict.fromkeys(s.part for s in found):
        lines += [f"### {part} ({seeds} seeds)", "",
                  "| value | " + " | ".join(f"{lb}: std, range" for lb in labels) + " | most repeatable |",
                  "| --- |" + " --- |" * (len(labels) + 1)]
        by = {(s.label, s.value): s for s in found if s.part == part}
        for value in dict.fromkeys(s.value for s in found if s.part == part):
            scale, unit = (1000.0, "um") if value.endswith("_mm") else (1.0, value.rsplit("_", 1)[-1])
            cells = []
            for lb in labels:
                s = by.get((lb, value))
                cells.append("-" if s is None else f"{s.std * scale:.2f}, {s.range * scale:.2f} {unit}")
            lines.append(f"| {value} | " + " | ".join(cells) + f" | {best.get(f'{part}/{value}', '-')} |")
        lines.append("")
    winner = verdict(found)
    lines.append("Most repeatable overall (smallest spread for the most values): "
                 + (f"**{winner}**." if winner else "no label (tied, or no spread)."))
    return "\n".join(lines) + "\n"
