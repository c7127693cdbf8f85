"""The compare view's verdict: which of the runs shown to pick for their part, and why
(:func:`stripescan.experiments.matched.comparison_verdict` on the runs' files).

A run's matched errors come from its whole cloud.ply (a 300-profile run: 300 000
points); :class:`MatchedRuns` keeps the last ones computed, keyed by the run and its
cloud's size and modification time, so that the page's poll of a compare view reads
each cloud once, not at every fetch.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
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


class MatchedRuns:
    """The matched errors of the last ``size`` runs judged (module doc); thread-safe."""

    def __init__(self, size: int = 64) -> None:
        self._size = size
        self._lock = threading.Lock()
        self._kept: OrderedDict[tuple[Any, ...], MatchedRun | None] = OrderedDict()

    def get(self, run: VerdictRun) -> MatchedRun | None:
        """The run's matched errors, computed once per version of its cloud."""
        if run.cloud is None:
            return _matched(run)
        try:
            stat = run.cloud.stat()
        except OSError:
            return None
        key = (run.run_id, str(run.cloud), stat.st_size, stat.st_mtime_ns,
               run.part.name if run.part is not None else None, run.truth_rmse_mm)
        with self._lock:
            if key in self._kept:
                self._kept.move_to_end(key)
                return self._kept[key]
        value = _matched(run)  # outside the lock: reading a cloud takes a while
        with self._lock:
            self._kept[key] = value
            while len(self._kept) > self._size:
                self._kept.popitem(last=False)
        return value


def view_verdict(runs: Sequence[VerdictRun], *,
                 matched_of: Callable[[VerdictRun], MatchedRun | None] | None = None,
                 ) -> dict[str, Any]:
    """The verdict of the runs of one compare view (``pick``: a run id or None;
    ``text``: what to pick and why, in the page's run names; ``against``: the
    picked, else plainly best, run's matched differences); ``matched_of``: the
    matched errors of a run (a :meth:`MatchedRuns.get`; None: computed afresh)."""
    parts = {r.part.name for r in runs if r.part is not None}
    if len(parts) > 1:
        return {"pick": None, "metric": "matched truth RMSE", "against": [],
                "text": f"no verdict: the runs are of {len(parts)} parts "
                        f"({', '.join(sorted(parts))}); compare runs of one part"}
    of = matched_of or _matched
    matched = {r.name: m for r in runs if (m := of(r)) is not None}
    verdict = comparison_verdict(matched, {r.name: r.truth_rmse_mm for r in runs
                                           if r.name in matched})
    by_name = {r.name: r.run_id for r in runs}
    pick = verdict["pick"]
    return {**verdict, "pick": None if pick is None else by_name[pick],
            "pick_name": pick}
