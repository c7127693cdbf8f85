"""Which conclusions of docs/results.md survive other sensor settings -> docs/sensitivity.md.

One factor at a time from the shipped sensor (black clamp 40 DN, blooming 50 %, the
presets' low speckle contrast, lens blur 0.6 px), each factor moved to its other end:
black clamp 0 DN, blooming 0, the speckle contrasts estimated from each material
(docs/physics.md "Speckle", 0.33-0.83), lens blur 1.5 px. Each setting runs every run
label of the comparison on two parts with opposite problems (the stamped aluminium:
a large slope and a glint; the concave pink resin: volume scattering), 5 seeds, on the
study runner (stripescan.experiments.study, Dask). The BPNN is the shipped one in every
setting (trained on the shipped sensor), as an operator who changed the camera but not
the network would have it. The set point is the paper's criterion on seed 0.

A conclusion is a verdict of the paper's linear iteration ("adaptive") against one
other run on one metric, with the paired 95 % interval over seeds (better / tie /
worse); it *holds* where every setting gives the default's verdict.

Run: .venv/bin/python examples/sensitivity.py [--out docs] [--runs DIR] [--seeds 5]
(about 40 min on 2 cores; --quick: 2 seeds and a 1 mm range, to check the script).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from stripescan.experiments.study import StudySpec, Variant, known_labels, run_study, study_client
from stripescan.experiments.summary import read_csv, summarize, summary_markdown, write_csv
from stripescan.parts import load_part
from stripescan.scan import ScanConfig
from stripescan.scan.setpoint import default_stages_mm, measure_set_point

PARTS = ("aluminum_stamped", "pink_concave")
VARIANTS = (
    Variant(),
    Variant("black_clamp_0", sensor=(("black_clamp_dn", 0.0),)),
    Variant("blooming_0", sensor=(("blooming", 0.0),)),
    Variant("speckle_high", physical_speckle=True),
    Variant("blur_1.5", optics=(("blur_px", 1.5),)),
)
SETTING = {
    "default": "clamp 40 DN, blooming 50 %, preset speckle (0.15 metal, 0.05 resin), blur 0.6 px",
    "black_clamp_0": "black clamp 0 DN",
    "blooming_0": "blooming 0",
    "speckle_high": "speckle from the material (aluminium 0.83, pink resin 0.33)",
    "blur_1.5": "lens blur 1.5 px",
}
REFERENCE = "adaptive"
METRICS = ("R_eff", "points_per_frame", "truth_rmse_mm")
STEP_MM = 1.0
"""Profile spacing of every scan, mm: 5 times the parts' default (about 65 profiles), to fit
the grid in a session."""
QUICK = {"start_mm": 30.0, "stop_mm": 31.0}

WORD = {"better": "loses", "worse": "wins", "tie": "ties"}
"""A verdict on ``label - adaptive`` said from the adaptive run's side."""


def run_grid(runs: Path, *, seeds: int, workers: int, scheduler: str | None,
             quick: bool) -> list[dict[str, Any]]:
    """Every label on both parts in every setting; rows also written to runs/study.csv."""
    base = ScanConfig(part="", step_mm=STEP_MM, **(QUICK if quick else {}))
    spec = StudySpec(parts=PARTS, labels=known_labels(), seeds=tuple(range(seeds)),
                     variants=VARIANTS, base=base)
    with study_client(workers=workers, scheduler=scheduler) as client:
        rows = run_study(spec, client, progress=sys.stderr)
    runs.mkdir(parents=True, exist_ok=True)
    write_csv(rows, runs / "study.csv")
    (runs / "summary.md").write_text(summary_markdown(summarize(rows, reference=REFERENCE),
                                                      reference=REFERENCE, seeds=seeds))
    return rows


def set_points() -> dict[tuple[str, str], str]:
    """The paper-criterion set point (band) per part and setting, seed 0."""
    out = {}
    for part in PARTS:
        p = load_part(part)
        for v in VARIANTS:
            s = measure_set_point(v.rig(p, seed=0), default_stages_mm(p.scan_range_mm),
                                  method="paper")
            out[(part, v.name)] = f"{s.favourite_px:g} ({s.band_px[0]:g}-{s.band_px[1]:g})"
    return out


def verdict_table(rows: list[dict[str, Any]]) -> tuple[list[str], list[str]]:
    """The table of verdicts (a line per metric and rival: each setting's word on each
    part) and one sentence per conclusion that does not hold everywhere."""
    summary = summarize(rows, reference=REFERENCE, metrics=METRICS)
    words = {(s.part, s.variant, s.label, s.metric): WORD.get(s.verdict or "", "-")
             for s in summary}
    lines, depends = [], []
    rivals = [lab for lab in known_labels() if lab != REFERENCE]
    for metric in METRICS:
        for rival in rivals:
            cells, moved = [], []
            for v in VARIANTS:
                got = [words.get((part, v.name, rival, metric), "-") for part in PARTS]
                cells.append(" / ".join(got))
                default = [words.get((part, "default", rival, metric), "-") for part in PARTS]
                if got != default:
                    moved.append(v.name)
            held = "holds" if not moved else "depends: " + ", ".join(moved)
            lines.append(f"| {metric} | {rival} | " + " | ".join(cells) + f" | {held} |")
            if moved:
                depends.append(f"{metric} against {rival}: " + ", ".join(moved))
    return lines, depends


def words_of(rows: list[dict[str, Any]]) -> dict[tuple[str, str, str, str], str]:
    """(part, setting, rival, metric) -> adaptive's wins / ties / loses against it."""
    return {(s.part, s.variant, s.label, s.metric): WORD.get(s.verdict or "", "-")
            for s in summarize(rows, reference=REFERENCE, metrics=METRICS)}


def reading(rows: list[dict[str, Any]]) -> list[str]:
    """Per setting, how many of the default's verdicts (part x rival x metric) it keeps;
    then each conclusion that holds everywhere, said in words."""
    words = words_of(rows)
    rivals = [lab for lab in known_labels() if lab != REFERENCE]
    cells = [(part, rival, metric) for part in PARTS for rival in rivals for metric in METRICS]
    out = []
    for v in VARIANTS[1:]:
        same = sum(words.get((p, v.name, r, m)) == words.get((p, "default", r, m))
                   for p, r, m in cells)
        flips = sum({words.get((p, v.name, r, m)), words.get((p, "default", r, m))}
                    == {"wins", "loses"} for p, r, m in cells)
        out.append(f"- `{v.name}` ({SETTING[v.name]}): keeps {same} of {len(cells)} verdicts "
                   f"of the default; {flips} turn from a win into a loss or back, the rest "
                   "move to or from a tie.")
    out.append("")
    out.append("Conclusions that hold in every setting:")
    out.append("")
    for metric in METRICS:
        for rival in rivals:
            got = {(p, v.name): words.get((p, v.name, rival, metric)) for p in PARTS
                   for v in VARIANTS}
            per_part = {p: {got[(p, v.name)] for v in VARIANTS} for p in PARTS}
            if all(len(w) == 1 for w in per_part.values()):
                said = "; ".join(f"{next(iter(per_part[p]))} on {p}" for p in PARTS)
                out.append(f"- on {metric}, the linear iteration against `{rival}`: {said}.")
    return out


def mean_table(rows: list[dict[str, Any]]) -> list[str]:
    """Means over seeds of the three metrics, per part, setting and label (for reading
    the verdicts; the intervals are in runs/summary.md)."""
    out = []
    for part in PARTS:
        for v in VARIANTS:
            for lab in known_labels():
                g = [r for r in rows if r["part"] == part and r["variant"] == v.name
                     and r["label"] == lab]
                if not g:
                    continue

                def m(k: str, scale: float, digits: int, group: list[dict[str, Any]] = g) -> str:
                    vals = [float(r[k]) for r in group if isinstance(r.get(k), float)]
                    return f"{scale * sum(vals) / len(vals):.{digits}f}" if vals else "-"
                out.append(f"| {part} | {v.name} | {lab} | {m('exposure_ms', 1, 2)} | "
                           f"{m('R_eff', 100, 1)} | {m('points_per_frame', 1, 0)} | "
                           f"{m('truth_rmse_mm', 1000, 1)} | {m('R_in', 100, 1)} |")
    return out


def main(out: Path, runs: Path, *, seeds: int, workers: int, scheduler: str | None,
         quick: bool, reuse: bool) -> Path:
    csv_path = runs / "study.csv"
    rows = (read_csv(csv_path) if reuse and csv_path.exists()
            else run_grid(runs, seeds=seeds, workers=workers, scheduler=scheduler, quick=quick))
    verdicts, depends = verdict_table(rows)
    sp = set_points()
    n_seeds = len({int(r["seed"]) for r in rows})
    head = " | ".join(f"{v.name}" for v in VARIANTS)
    sp_line = " | ".join(" / ".join(sp[(p, v.name)] for p in PARTS) for v in VARIANTS)
    settings = "\n".join(f"- `{k}`: {t}" for k, t in SETTING.items())
    held = sum(1 for line in verdicts if line.endswith("| holds |"))
    text = f"""# Sensitivity: which conclusions depend on the simulated sensor

Written by `examples/sensitivity.py` (rerun it to regenerate; `--reuse` rewrites
this page from `--runs`/study.csv). The conclusions of docs/results.md rest on one
simulated sensor. Here each of four settings is moved, one at a time, to its other
end, and the comparison is run again on {" and ".join(PARTS)} with every run label,
{n_seeds} seeds each, at {STEP_MM:g} mm profile spacing (5 x the parts' default, to
fit the grid; the default column is rerun at that spacing too, so every column is
comparable). The BPNN is the shipped one everywhere: it was trained on the default
sensor, so the other columns also measure what an untrained-for camera does to the
ASW, as it would for an operator who changes the camera and not the network.

Settings:

{settings}

## Verdicts

Each cell says how the paper's linear iteration (`adaptive`) does against the run
named on the left, on aluminum_stamped / pink_concave: *wins*, *ties* or *loses*,
from the 95 % interval of the paired difference over seeds (Student t; "wins" or
"loses" only where it excludes zero). The last column: *holds* where every setting
gives the default's verdicts on both parts, else the settings that change them.

| metric | against | {head} | verdict |
| --- | --- |{" --- |" * len(VARIANTS)} --- |
{chr(10).join(verdicts)}

{held} of {len(verdicts)} conclusions hold in every setting. Setting by setting:

{chr(10).join(reading(rows))}

Those that depend on the sensor, and on which settings:

{chr(10).join("- " + d for d in depends) if depends else "- none"}

## Where the set point lands

The paper's criterion (median Gaussian-fit width of the brightest unsaturated
profiles over an exposure sweep, `stripescan setpoint`), seed 0, px (band),
aluminum_stamped / pink_concave:

| {head} |
|{" --- |" * len(VARIANTS)}
| {sp_line} |

## Means

Means over seeds (exposure: the run's start or fixed exposure, ms; R_eff and R_in
in %; points per captured frame; truth RMSE in µm, the normal distance to the true
surface). The intervals of every metric are in the study's summary.md.

| part | setting | run | exposure (ms) | R_eff (%) | points / frame | truth RMSE (µm) | R_in (%) |
| --- | --- | --- | --- | --- | --- | --- | --- |
{chr(10).join(mean_table(rows))}
"""
    out.mkdir(parents=True, exist_ok=True)
    path = out / ("sensitivity_quick.md" if quick else "sensitivity.md")
    path.write_text(text)
    return path


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    root = Path(__file__).resolve().parents[1]
    ap.add_argument("--out", type=Path, default=root / "docs")
    ap.add_argument("--runs", type=Path, default=root / "out" / "sensitivity")
    ap.add_argument("--seeds", type=int, default=5, help="seeds per run (0 .. N-1)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes of the local cluster")
    ap.add_argument("--scheduler", default=None, help="a Dask scheduler, tcp://host:port")
    ap.add_argument("--quick", action="store_true", help="a 1 mm range (checks the script)")
    ap.add_argument("--reuse", action="store_true",
                    help="read the rows from --runs/study.csv instead of scanning again")
    a = ap.parse_args()
    print(main(a.out, a.runs, seeds=2 if a.quick and a.seeds == 5 else a.seeds,
               workers=a.workers, scheduler=a.scheduler, quick=a.quick, reuse=a.reuse))
