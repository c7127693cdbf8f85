"""Issue 23's study as a section of docs/results.md: every rival of ``clip_share`` on the
four sample parts, plain and pairwise-matched truth RMSE, points per captured frame,
coverage and the saturated share, with paired intervals over seeds and the acceptance
checks worked out from them.

The study itself is `stripescan study` (its study.csv and study.json are read here):

    .venv/bin/stripescan study --parts mickey_mouse,brown_convex,pink_concave,aluminum_stamped \\
        --runs clip_share,Ta,Tb,best_fixed,fixed_oracle,intensity,multi_exposure,adaptive,adaptive_secant \\
        --seeds 5 --reference clip_share --out out/study23
    .venv/bin/python examples/exposure_study.py --study out/study23 --results docs/results.md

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
LABELS = ("clip_share", "fixed_oracle", "best_fixed", "Ta", "Tb", "intensity", "multi_exposure",
          "adaptive", "adaptive_secant")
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


def _table(by: dict[tuple[str, str, str], SummaryRow], part: str) -> list[str]:
    lines = [f"### {part}", "",
             "| run | truth RMSE (µm) | - clip_share (µm), 95 % CI | matched RMSE - clip_share's "
             "on the shared points (µm) | points per captured frame | coverage (%) | "
             "saturated centres (%) |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for label in LABELS:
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


def acceptance(by: dict[tuple[str, str, str], SummaryRow]) -> list[str]:
    """Issue 23's acceptance 1, line by line, from the summary (a rival's verdict is
    against clip_share: "worse" means clip_share is better)."""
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
        out.append(f"- clip_share better than {', '.join(rivals)} on {metric} on "
                   f"{len(wins)} of 4 parts ({', '.join(wins) or 'none'}), worse than one "
                   f"of them on {', '.join(losses) or 'none'} (needed: at least 3, none).")
    ppf_wins = [p for p in PARTS if all(
        by.get((p, r, "points_per_frame")) is not None
        and by[(p, r, "points_per_frame")].verdict == "worse"
        for r in ("intensity", "multi_exposure"))]
    out.append(f"- points per captured frame above intensity and multi_exposure on "
               f"{len(ppf_wins)} of 4 parts ({', '.join(ppf_wins) or 'none'}; needed: 4).")
    for part in PARTS:
        oracle = by.get((part, "fixed_oracle", "truth_rmse_mm"))
        own = by.get((part, REFERENCE, "truth_rmse_mm"))
        if oracle is None or own is None or oracle.mean is None or own.mean is None:
            continue
        gap = 1000 * (own.mean.mean - oracle.mean.mean)
        need = ("at most 16.5 µm" if part == "aluminum_stamped" else "within 0.2 µm of the oracle")
        out.append(f"- {part}: clip_share {1000 * own.mean.mean:.2f} µm, fixed_oracle "
                   f"{1000 * oracle.mean.mean:.2f} µm ({gap:+.2f} µm; needed: {need}).")
    return out


def section(rows: Sequence[dict[str, Any]], spec: dict[str, Any]) -> str:
    summary = summarize(rows, reference=REFERENCE, metrics=METRICS)
    by = {(s.part, s.label, s.metric): s for s in summary}
    seeds = len(spec.get("seeds", []))
    step = spec.get("base", {}).get("step_mm")
    spacing = "each part's own spacing" if step is None else f"{step} mm spacing"
    lines = [HEADING, "",
             f"Written by `examples/exposure_study.py` from `stripescan study` ({seeds} seeds, "
             f"{spacing}). Each cell is the "
             "mean over seeds ± half its 95 % interval; differences are paired by seed "
             "against `clip_share` (label - clip_share; negative: the rival is better), "
             "with the verdict where the interval excludes zero. The matched RMSE is taken "
             "on the (profile, column) pairs the run shares with clip_share's run of the "
             "same seed (docs/control.md, \"Fair metrics\"). Points per captured frame count "
             "every frame a run took (retakes and the extra frames of multi-exposure).", ""]
    for part in PARTS:
        lines += _table(by, part)
    lines += ["### Against issue 23's acceptance", "", *acceptance(by), ""]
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
    ap.add_argument("--study", type=Path, required=True, help="the study's --out folder")
    ap.add_argument("--results", type=Path, default=Path("docs/results.md"))
    args = ap.parse_args()
    rows = read_csv(args.study / "study.csv")
    spec = json.loads((args.study / "study.json").read_text()).get("spec", {})
    page = args.results.read_text() if args.results.exists() else ""
    args.results.write_text(replace_section(page, section(rows, spec)))
    print(f"{args.results}: {HEADING[3:]} from {len(rows)} scans")


if __name__ == "__main__":
    main()
