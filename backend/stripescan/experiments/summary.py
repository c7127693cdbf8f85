"""A study's rows as files: study.csv (one row per scan) and summary.md (per part and
run label: the mean over seeds with its 95 % interval, and the paired difference
against a reference label with its interval and verdict, :mod:`stripescan.experiments.stats`)."""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stripescan.experiments.stats import (
    DIRECTIONS,
    Interval,
    Verdict,
    mean_interval,
    paired_difference,
)
from stripescan.experiments.stats import verdict as verdict_of
from stripescan.experiments.study import IDENTITY

SUMMARY_METRICS: tuple[str, ...] = (
    "R_eff", "R_in", "points", "points_per_frame", "frames", "scan_time_s", "truth_rmse_mm",
    "truth_bias_mm", "truth_p95_mm", "coverage", "matched_rmse_mm", "saturated_share")
"""The metrics summary.md reports, in order, where the rows have them."""


@dataclass(frozen=True)
class SummaryRow:
    """One (part, variant, label) of a study, for one metric.

    Attributes:
        part, variant, label: which runs.
        metric: the metric's name.
        mean: its mean over seeds and interval (None: no finite value).
        difference: the paired difference ``label - reference`` over seeds
            (None for the reference itself, or without pairs).
        verdict: "better"/"worse" where the difference's interval excludes zero,
            "tie" where it does not; None without an interval or direction.
    """

    part: str
    variant: str
    label: str
    metric: str
    mean: Interval | None
    difference: Interval | None
    verdict: Verdict | None


def summarize(rows: Sequence[dict[str, Any]], *, reference: str,
              metrics: Sequence[str] = SUMMARY_METRICS) -> list[SummaryRow]:
    """The summary of a study's rows, per metric, part, variant and label (in row order).

    Args:
        rows: the study's rows (:func:`stripescan.experiments.study.run_study`).
        reference: the label the others are compared with, seed by seed.
        metrics: the metrics to summarise; those no row has are left out.
    """
    groups: dict[tuple[str, str, str], dict[int, dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["part"], r["variant"], r["label"]), {})[int(r["seed"])] = r
    present = [m for m in metrics if any(m in r for r in rows)]
    out = []
    for metric in present:
        for (part, variant, label), by_seed in groups.items():
            mean = mean_interval([_number(r.get(metric)) for r in by_seed.values()])
            ref = groups.get((part, variant, reference))
            diff = None
            if metric == "matched_rmse_mm" and label != reference:
                # on the points each seed's pair shares: against the reference's RMSE there
                seeds = sorted(by_seed)
                diff = paired_difference(
                    [_number(by_seed[s].get(metric)) for s in seeds],
                    [_number(by_seed[s].get("matched_reference_rmse_mm")) for s in seeds])
            elif ref is not None and label != reference:
                seeds = sorted(set(by_seed) & set(ref))
                diff = paired_difference([_number(by_seed[s].get(metric)) for s in seeds],
                                         [_number(ref[s].get(metric)) for s in seeds])
            direction = DIRECTIONS.get(metric)
            out.append(SummaryRow(part=part, variant=variant, label=label, metric=metric,
                                  mean=mean, difference=diff,
                                  verdict=None if direction is None else verdict_of(diff,
                                                                                    direction)))
    return out


def _number(value: Any) -> float | None:
    """A metric's value as a float; None when missing or not a finite number."""
    if value is None or isinstance(value, str) or isinstance(value, bool):
        return None
    v = float(value)
    return v if math.isfinite(v) else None


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.4g}"


def _interval(i: Interval | None) -> str:
    if i is None or i.low is None or i.high is None:
        return "-"
    return f"[{_fmt(i.low)}, {_fmt(i.high)}]"


def summary_markdown(summary: Sequence[SummaryRow], *, reference: str, seeds: int) -> str:
    """summary.md: one table per metric, its direction stated, a row per part and label."""
    lines = [f"# Study summary: means over {seeds} seed(s), 95 % intervals (Student t, n - 1)",
             "",
             f"Differences are paired by seed against the run `{reference}` of the same part "
             "and sensor variant (label - reference); a verdict is given only where the "
             "interval of the difference excludes zero, else \"tie\".", ""]
    variants = {s.variant for s in summary}
    show_variant = len(variants) > 1
    for metric in dict.fromkeys(s.metric for s in summary):
        direction = DIRECTIONS.get(metric)
        better = (f"{direction} is better" if direction is not None
                  else "no direction: no verdict")
        lines += [f"## {metric} ({better})", ""]
        head = ["part", *(["variant"] if show_variant else []), "run", "n", "mean", "95 % CI",
                f"- {reference}", "95 % CI of the difference", "verdict"]
        lines += ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
        for s in summary:
            if s.metric != metric:
                continue
            cells = [s.part, *([s.variant] if show_variant else []), s.label,
                     str(s.mean.n if s.mean else 0), _fmt(s.mean.mean if s.mean else None),
                     _interval(s.mean), _fmt(s.difference.mean if s.difference else None),
                     _interval(s.difference), s.verdict or "-"]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def columns(rows: Sequence[dict[str, Any]]) -> list[str]:
    """study.csv's columns: :data:`IDENTITY`, then every metric any row has (sorted)."""
    seen = {k for r in rows for k in r}
    return [c for c in IDENTITY if c in seen] + sorted(seen - set(IDENTITY))


def write_csv(rows: Sequence[dict[str, Any]], path: Path) -> Path:
    """study.csv: one line per scan; a missing value is an empty cell."""
    names = columns(rows)
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(names)
        for r in rows:
            writer.writerow(["" if r.get(c) is None else r[c] for c in names])
    return path


def read_csv(path: Path) -> list[dict[str, Any]]:
    """study.csv read back (:func:`write_csv`): numbers as floats (seed as an int), empty
    cells as None, every other cell as its text; the rows of :func:`summarize`."""
    def cell(text: str) -> Any:
        if text == "":
            return None
        try:
            return float(text)
        except ValueError:
            return text
    with path.open(newline="") as fh:
        rows = [{k: cell(v) for k, v in r.items()} for r in csv.DictReader(fh)]
    for r in rows:
        r["seed"] = int(r["seed"])
    return rows
