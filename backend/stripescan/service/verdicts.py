"""The compare view's verdict: which of the runs shown to pick for their part, and why
(:func:`stripescan.experiments.matched.comparison_verdict` on the runs' files)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stripescan.experiments.matched import MatchedRun, comparison_verdict, matched_run
from stripescan.geometry.ply import read_ply_points
from stripescan.parts import Part
from stripescan.scan.metrics import truth_normal_errors
from stripescan.schemas.scans import ScanPublic


@dataclass(frozen=True)
class VerdictRun:
    """One run of a compare view, as the verdict needs it.

    Attributes:
        run_id, name: the run and how the page names it.
        part: its part (None: no truth to judge by, e.g. an imported run).
        cloud: its cloud.ply (None while it is not written).
        records: its frames (frames.csv rows as dicts: ``index``, ``stage_mm``).
        truth_rmse_mm: its plain truth RMSE (None: unfinished or no truth).
    """

    run_id: str
    name: str
    part: Part | None
    cloud: Path | None
    records: Sequence[dict[str, Any]]
    truth_rmse_mm: float | None


def verdict_runs(judged: Sequence[tuple[ScanPublic, Sequence[dict[str, Any]]]], *,
                 part_of: Callable[[str], Part | None],
                 cloud_of: Callable[[str], Path | None]) -> list[VerdictRun]:
    """The runs of a view (each with its frames) as the verdict needs them, named by
    their label (else id; a repeated name gets "#2", "#3")."""
    names: dict[str, int] = {}
    out = []
    for public, records in judged:
        name = public.label or public.id
        names[name] = names.get(name, 0) + 1
        out.append(VerdictRun(
            run_id=public.id, name=name if names[name] == 1 else f"{name} #{names[name]}",
            part=part_of(public.part), cloud=cloud_of(public.id), records=records,
            truth_rmse_mm=public.metrics.get("truth_rmse_mm")))
    return out


def _matched(run: VerdictRun) -> MatchedRun | None:
    if run.part is None or run.cloud is None or run.truth_rmse_mm is None:
        return None
    points, props = read_ply_points(run.cloud)
    if "column" not in props or not len(points):
        return None  # recorded before clouds carried their columns
    stage_of = {int(r["index"]): float(r["stage_mm"]) for r in run.records}
    frames = np.asarray(props["frame"], dtype=np.int64)
    stage = np.array([stage_of.get(int(f), np.nan) for f in frames], dtype=np.float64)
    return matched_run(stage, props["column"], truth_normal_errors(points, run.part))


def view_verdict(runs: Sequence[VerdictRun]) -> dict[str, Any]:
    """The verdict of the runs of one compare view (``pick``: a run id or None;
    ``text``: what to pick and why, in the page's run names; ``against``: the
    picked, else plainly best, run's matched differences)."""
    parts = {r.part.name for r in runs if r.part is not None}
    if len(parts) > 1:
        return {"pick": None, "metric": "matched truth RMSE", "against": [],
                "text": f"no verdict: the runs are of {len(parts)} parts "
                        f"({', '.join(sorted(parts))}); compare runs of one part"}
    matched = {r.name: m for r in runs if (m := _matched(r)) is not None}
    verdict = comparison_verdict(matched, {r.name: r.truth_rmse_mm for r in runs
                                           if r.name in matched})
    by_name = {r.name: r.run_id for r in runs}
    pick = verdict["pick"]
    return {**verdict, "pick": None if pick is None else by_name[pick],
            "pick_name": pick}
