"""Issue 23's study as a section of docs/results.md: every rival of our controller
(``--reference``: ``clip_share`` by default, or ``well_exposed``) on the four sample parts, plain and pairwise-matched truth RMSE, points per captured frame,
coverage and the saturated share, with paired intervals over seeds and the acceptance
checks worked out from them.

The study itself is `stripescan study` (its study.csv and study.json are read here):

    .venv/bin/stripescan study --parts mickey_mouse,brown_convex,pink_concave,aluminum_stamped \\
        --runs clip_share,Ta,Tb,best_fixed,fixed_oracle,intensity,multi_exposure,adaptive,adaptive_secant \\
        --seeds 5 --reference clip_share --out out/study23
    .venv/bin/python examples/exposure_study.py --study out/study23 --results docs/results.md

or one study per part (partial results survive), each ``--study`` given, and
``--ceiling-step-mm 0.5`` to add each part's points-per-frame ceiling
(:mod:`stripescan.experiments.ceiling`).

The section (from its heading to the next level-2 heading) is replaced where it is,
else appended; the rest of the page is left as it is.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from stripescan.experiments.stats import Interval
from stripescan.experiments.summary import SummaryRow, read_csv, summarize

HEADING = "## Exposure control against every rival (issue 23)"
REFERENCE = "clip_share"
PARTS = ("mickey_mouse", "brown_convex", "pink_concave", "aluminum_stamped")
LABELS = ("well_exposed", "clip_share", "fixed_oracle", "best_fixed", "Ta", "Tb", "intensity",
          "multi_exposure", "adaptive", "adaptive_secant")
METRICS = ("truth_rmse_mm", "matched_rmse_mm", "points_per_frame", "coverage", "saturated_share")


def _um(i: Interval | None, scale: float = 1000.0, digits: int = 2) -> str:
    if i is None:
        return "-"
    hw = i.half_width
    return f"{scale * i.mean:.{digits}f}" + ("" if hw is None else f" ± {scale * hw:.{digits}f}")


def _diff(i: Interval | None, scale: float = 1000.0) -> str:
    if i is None or i.low is None or i.high is None:
        return "-"
    return f"{scale * i.mean:+.2f} [{scale * i.low:+.2f}, {scale * i.high:+.2f}]"


def _table(by: dict[tuple[str, str, str], SummaryRow], part: str, reference: str,
           ceiling: float | None = None) -> list[str]:
    lines = [f"### {part}", "",
             f"| run | truth RMSE (µm) | - {reference} (µm), 95 % CI | matched RMSE - "
             f"{reference}'s on the shared points (µm) | points per captured frame | "
             "coverage (%) | saturated centres (%) |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    if ceiling is not None:
        lines.append(f"| ceiling (visible columns) | - | - | - | {ceiling:.1f} | - | - |")
    for label in (reference, *(lab for lab in LABELS if lab != reference)):
        rmse = by.get((part, label, "truth_rmse_mm"))
        if rmse is None:
            continue
        matched = by.get((part, label, "matched_rmse_mm"))
        ppf = by.get((part, label, "points_per_frame"))
        cov = by.get((part, label, "coverage"))
        sat = by.get((part, label, "saturated_share"))
        lines.append(
            f"| {label} | {_um(rmse.mean)} | {_diff(rmse.difference)} {rmse.verdict or ''} | "
            f"{_diff(matched.difference) if matched else '-'} "
            f"{(matched.verdict or '') if matched else ''} | "
            f"{_um(ppf.mean if ppf else None, 1.0, 0)} | "
            f"{_um(cov.mean if cov else None, 100.0, 1)} | "
            f"{_um(sat.mean if sat else None, 100.0, 1)} |")
    return lines + [""]


def acceptance(by: dict[tuple[str, str, str], SummaryRow], reference: str = REFERENCE,
               ceilings: dict[str, float] | None = None) -> list[str]:
    """Issue 23's acceptance 1, line by line, from the summary (a rival's verdict is
    against ``reference``: "worse" means the reference is better)."""
    out = []
    rivals = ("intensity", "best_fixed", "multi_exposure")
    for metric in ("truth_rmse_mm", "matched_rmse_mm"):
        wins, losses = [], []
        for part in PARTS:
            v = [by[(part, r, metric)].verdict for r in rivals if (part, r, metric) in by]
            if v and all(x == "worse" for x in v):
                wins.append(part)
            if "better" in v:
                losses.append(part)
        out.append(f"- {reference} better than {', '.join(rivals)} on {metric} on "
                   f"{len(wins)} of 4 parts ({', '.join(wins) or 'none'}), worse than one "
                   f"of them on {', '.join(losses) or 'none'} (needed: at least 3, none).")
    ppf_wins = [p for p in PARTS if all(
        by.get((p, r, "points_per_frame")) is not None
        and by[(p, r, "points_per_frame")].verdict == "worse"
        for r in ("intensity", "multi_exposure"))]
    out.append(f"- points per captured frame above intensity and multi_exposure on "
               f"{len(ppf_wins)} of 4 parts ({', '.join(ppf_wins) or 'none'}; needed: 4)."
               + _at_ceiling(by, ceilings or {}))
    for part in PARTS:
        oracle = by.get((part, "fixed_oracle", "truth_rmse_mm"))
        own = by.get((part, reference, "truth_rmse_mm"))
        if oracle is None or own is None or oracle.mean is None or own.mean is None:
            continue
        gap = 1000 * (own.mean.mean - oracle.mean.mean)
        need = ("at most 16.5 µm" if part == "aluminum_stamped" else "within 0.2 µm of the oracle")
        out.append(f"- {part}: {reference} {1000 * own.mean.mean:.2f} µm, fixed_oracle "
                   f"{1000 * oracle.mean.mean:.2f} µm ({gap:+.2f} µm; needed: {need}).")
    return out


def _at_ceiling(by: dict[tuple[str, str, str], SummaryRow], ceilings: dict[str, float]) -> str:
    """Where intensity's points per frame are within 0.5 of the part's ceiling (no run
    can take more): said after the points line."""
    full = []
    for part, ceiling in ceilings.items():
        ppf = by.get((part, "intensity", "points_per_frame"))
        if ppf is not None and ppf.mean is not None and ceiling - ppf.mean.mean < 0.5:
            full.append(f"{part} {ppf.mean.mean:.1f} of {ceiling:.1f}")
    return ("" if not full else " Intensity takes every visible column's point on "
            f"{', '.join(full)} (the ceiling, experiments/ceiling.py): no run can be above it.")


def section(rows: Sequence[dict[str, Any]], spec: dict[str, Any], reference: str = REFERENCE,
            ceilings: dict[str, float] | None = None) -> str:
    summary = summarize(rows, reference=reference, metrics=METRICS)
    by = {(s.part, s.label, s.metric): s for s in summary}
    seeds = len(spec.get("seeds", []))
    step = spec.get("base", {}).get("step_mm")
    spacing = "each part's own spacing" if step is None else f"{step} mm spacing"
    lines = [HEADING, "",
             f"Written by `examples/exposure_study.py` from `stripescan study` ({seeds} seeds, "
             f"{spacing}). Each cell is the "
             "mean over seeds ± half its 95 % interval; differences are paired by seed "
             f"against `{reference}` (label - {reference}; negative: the rival is better), "
             "with the verdict where the interval excludes zero. The matched RMSE is taken "
             f"on the (profile, column) pairs the run shares with {reference}'s run of the "
             "same seed (docs/control.md, \"Fair metrics\"). Points per captured frame count "
             "every frame a run took (retakes and the extra frames of multi-exposure).", ""]
    for part in PARTS:
        lines += _table(by, part, reference, (ceilings or {}).get(part))
    lines += ["### Against issue 23's acceptance", "", *acceptance(by, reference, ceilings), ""]
    return "\n".join(lines)


def replace_section(page: str, text: str) -> str:
    """``page`` with the section under :data:`HEADING` replaced by ``text`` (appended
    when the page has none)."""
    start = page.find(HEADING)
    if start < 0:
        return page.rstrip("\n") + "\n\n" + text
    end = page.find("\n## ", start + len(HEADING))
    return page[:start] + text + ("" if end < 0 else page[end:])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--study", type=Path, action="append", required=True,
                    help="a study's --out folder; may repeat (one study per part)")
    ap.add_argument("--results", type=Path, default=Path("docs/results.md"))
    ap.add_argument("--reference", default=REFERENCE,
                    help="the label the others are compared with (the study's --reference)")
    ap.add_argument("--ceiling-step-mm", type=float, default=None,
                    help="add each part's points-per-frame ceiling at this spacing "
                         "(experiments/ceiling.py)")
    args = ap.parse_args()
    rows = [r for folder in args.study for r in read_csv(folder / "study.csv")]
    spec = json.loads((args.study[0] / "study.json").read_text()).get("spec", {})
    ceilings = None if args.ceiling_step_mm is None else _ceilings(args.ceiling_step_mm)
    page = args.results.read_text() if args.results.exists() else ""
    args.results.write_text(replace_section(page, section(rows, spec, args.reference, ceilings)))
    print(f"{args.results}: {HEADING[3:]} from {len(rows)} scans")


def _ceilings(step_mm: float) -> dict[str, float]:
    from stripescan.devices.factory import simulated_rig
    from stripescan.experiments.ceiling import points_ceiling
    from stripescan.parts import load_part

    out = {}
    for name in PARTS:
        part = load_part(name)
        out[name] = points_ceiling(part, simulated_rig(part, 0), step_mm).mean
    return out


if __name__ == "__main__":
    main()
