"""Every run of the comparison on the paper's four parts, over seeds -> docs/results.md.

The comparison table comes from the study runner (`stripescan study`,
stripescan.experiments.study): every run label of stripescan.experiments.compare on each part,
5 seeds each, on a Dask LocalCluster (or --scheduler tcp://host:port), means with
95 % intervals and verdicts against the paper's adaptive run. The per-part plots
(results_<part>_*.png) are made by `stripescan compare --part P` (seed 0).

Run: .venv/bin/python examples/results.py [--out docs] [--runs DIR] [--seeds 5]
(the full setting is long: 4 parts x every label x 5 seeds of full scans, plus the
accuracy studies of "Reading the checks"; --quick checks the script in a minute).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from stripescan.experiments.stats import mean_interval
from stripescan.experiments.study import StudySpec, known_labels, run_study, study_client
from stripescan.experiments.summary import read_csv, summarize, summary_markdown, write_csv
from stripescan.parts import load_part
from stripescan.scan import ScanConfig, run_scan
from stripescan.scan.metrics import truth_normal_errors
from stripescan.scan.setpoint import default_stages_mm, measure_set_point
from stripescan.sim import SimulatedRig

PARTS = ["aluminum_stamped", "mickey_mouse", "brown_convex", "pink_concave"]
CALIBRATION_SECTION = "## Calibration error"
"""The section examples/calibration_error.py writes: kept when this script rewrites the file."""


def pct(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.1f}%"


def mm(v: float | None) -> str:
    return "-" if v is None else f"{1000 * v:.1f}"


WIDTH_BINS = ((3.0, 6.0), (6.0, 8.0), (8.0, 10.0), (10.0, 12.0), (12.0, 16.0), (16.0, 25.0))
GRAY_BINS = ((70, 130), (130, 190), (190, 255), (255, 256))


def _cell(err_mm: np.ndarray, mask: np.ndarray) -> str:
    n = int(mask.sum())
    if n < 500:
        return "-"
    return f"{1000 * float(np.sqrt(np.mean(err_mm[mask] ** 2))):.1f} ({n // 1000}k)"


def accuracy_by_width(part: str, exposures: tuple[float, ...] = (0.7, 1.0, 1.4, 2.0, 2.8, 4.0,
                                                                   5.6, 8.0),
                      step_mm: float = 1.0) -> str:
    """A markdown row: truth RMSE (µm) of fixed-exposure points binned by the ASW of
    the frame they come from (eight fixed runs at 1 mm steps, ~15 s)."""
    p = load_part(part)
    widths, errors = [], []
    for t in exposures:
        r = run_scan(ScanConfig(part=part, mode="fixed", exposure_ms=t, step_mm=step_mm))
        e = truth_normal_errors(r.points, p)
        ok = np.isfinite(e)
        widths.append(r.point_props["asw_px"][ok])
        errors.append(e[ok])
    w, e = np.concatenate(widths), np.concatenate(errors)
    return f"| {part} | " + " | ".join(_cell(e, (w >= lo) & (w < hi)) for lo, hi in WIDTH_BINS) + " |"


def accuracy_by_gray(part: str, run_dir: Path) -> str:
    """A markdown row: truth RMSE (µm) of one run's points by the gray value at the
    centre (cloud.ply's intensity), read back from the run's cloud.ply (``run_dir``:
    ``<label>/seed<N>``)."""
    from plyfile import PlyData

    v = PlyData.read(str(run_dir / "cloud.ply"))["vertex"]
    pts = np.column_stack([v["x"], v["y"], v["z"]])
    e = truth_normal_errors(pts, load_part(part))
    gray = np.asarray(v["intensity"], dtype=np.int64)
    ok = np.isfinite(e)
    e, gray = e[ok], gray[ok]
    return (f"| {part} | {run_dir.parent.name} | "
            + " | ".join(_cell(e, (gray >= lo) & (gray < hi)) for lo, hi in GRAY_BINS) + " |")


def measured_set_point(part: str, by_label: dict[str, dict]) -> tuple[str, dict[str, Any]]:
    """A markdown row, and which controllers beat both fixed runs: the set point `stripescan setpoint` measures for the part, and
    both controllers' runs with it, against the part's Ta and paper-band runs."""
    p = load_part(part)
    study = measure_set_point(SimulatedRig(p, seed=0), default_stages_mm(p.scan_range_mm),
                              method="paper")
    runs = {}
    for controller in ("linear", "secant"):
        r = run_scan(ScanConfig(part=part, mode="adaptive", controller=controller, exposure_ms=2.5,
                                step_mm=STEP_MM,
                                target_px=study.favourite_px, band_px=study.band_px))
        e = truth_normal_errors(r.points, p)
        runs[controller] = (float(np.sqrt(np.nanmean(e ** 2))), r.metrics["R_eff"],
                            r.metrics["coverage"], r.metrics["in_band_fraction"])
    ta, ad, ours = by_label["Ta"], by_label["adaptive"], by_label["adaptive_secant"]
    fixed_rmse = [r["truth_rmse_mm"] for r in (ta, by_label["Tb"]) if r["truth_rmse_mm"] is not None]
    wins = {name: bool(fixed_rmse) and runs[name][0] < min(fixed_rmse) for name in runs}
    # how far the better ASW run at the set point is from intensity auto-exposure, mm
    wins["gap_mm"] = min(runs["linear"][0], runs["secant"][0]) - by_label["intensity"]["truth_rmse_mm"]
    return (f"| {part} | {study.favourite_px:g} ({study.band_px[0]:g}-{study.band_px[1]:g}) | "
            f"{mm(ta['truth_rmse_mm'])} / {mm(by_label['intensity']['truth_rmse_mm'])} | "
            f"{mm(ad['truth_rmse_mm'])} / {mm(ours['truth_rmse_mm'])} | "
            f"{mm(runs['linear'][0])} / {mm(runs['secant'][0])} | "
            f"{pct(ad['R_eff'])} / {pct(ours['R_eff'])} | "
            f"{pct(runs['linear'][1])} / {pct(runs['secant'][1])} | "
            f"{pct(ours['coverage'])} | {pct(runs['secant'][2])} | "
            f"{pct(runs['linear'][3])} / {pct(runs['secant'][3])} |"), wins


REFERENCE = "adaptive"
"""The run every other is compared with, seed by seed: the paper's linear iteration."""
STEP_MM = 0.5
"""Profile spacing of the study's scans, mm: 2.5 times the parts' default (0.2 mm), so
the 200 scans fit a session on 2 cores; the ratios and errors are per frame and point,
frames and scan time scale with it."""
QUICK = {"start_mm": 30.0, "stop_mm": 31.0, "step_mm": STEP_MM}
"""--quick: a 1 mm scan range at 0.5 mm steps, to check the script end to end."""


def _mean(values: list[Any]) -> float | None:
    i = mean_interval([None if v is None else float(v) for v in values])
    return None if i is None else i.mean


def _ci(values: list[Any], scale: float = 1.0, digits: int = 1) -> str:
    """mean +- half the 95 % interval, scaled (100: %, 1000: µm)."""
    i = mean_interval([None if v is None else float(v) for v in values])
    if i is None:
        return "-"
    half = "" if i.half_width is None else f" ± {scale * i.half_width:.{digits}f}"
    return f"{scale * i.mean:.{digits}f}{half}"


def study_rows(runs: Path, *, seeds: int, workers: int, scheduler: str | None,
               quick: bool) -> list[dict[str, Any]]:
    """Every run label on every part, ``seeds`` seeds each, on a Dask cluster; the rows
    (also written to ``runs``: study.csv, summary.md; each scan's files under scans/)."""
    spec = StudySpec(parts=tuple(PARTS), labels=known_labels(), seeds=tuple(range(seeds)),
                     base=ScanConfig(part="", **(QUICK if quick else {"step_mm": STEP_MM})),
                     runs_dir=(runs / "runs").resolve())
    with study_client(workers=workers, scheduler=scheduler) as client:
        rows = run_study(spec, client, progress=sys.stderr, reference=REFERENCE)
    runs.mkdir(parents=True, exist_ok=True)
    write_csv(rows, runs / "study.csv")
    (runs / "summary.md").write_text(summary_markdown(summarize(rows, reference=REFERENCE),
                                                      reference=REFERENCE, seeds=seeds))
    return rows


def table_rows(rows: list[dict[str, Any]]) -> tuple[list[str], dict[str, dict[str, dict]]]:
    """The comparison table's lines (means ± 95 % half-intervals over seeds, the verdict
    against REFERENCE on R_eff and truth RMSE), and the means by part and label."""
    verdicts = {(s.part, s.label, s.metric): s.verdict
                for s in summarize(rows, reference=REFERENCE, metrics=("R_eff", "truth_rmse_mm"))}
    lines, means = [], {}
    for part in PARTS:
        means[part] = {}
        for label in known_labels():
            group = [r for r in rows if r["part"] == part and r["label"] == label]
            if not group:
                continue
            col = {k: [r.get(k) for r in group] for k in group[0]}
            means[part][label] = {k: _mean(col[k]) for k in (
                "R_eff", "R_in", "in_band_fraction", "truth_rmse_mm", "coverage", "points")}
            lines.append(
                f"| {part} | {label} | {len(group)} | {_mean(col['exposure_ms']):.3f} | "
                f"{_ci(col['R_eff'], 100)} | {_ci(col['R_in'], 100)} | "
                f"{_ci(col['in_band_fraction'], 100)} | {_ci(col['points'], 1, 0)} | "
                f"{_ci(col['truth_rmse_mm'], 1000)} | {_ci(col.get('coverage', []), 100)} | "
                f"{_ci(col.get('holes', []), 1, 1)} | "
                f"{verdicts.get((part, label, 'R_eff')) or '-'} / "
                f"{verdicts.get((part, label, 'truth_rmse_mm')) or '-'} |")
    return lines, means


RIVALS = ("intensity", "multi_exposure", "best_fixed", "Ta", "Tb")
"""What a user would pick instead of ASW control, and the paper's two fixed runs."""
ASW_RUNS = {"adaptive": "the paper's linear iteration", "adaptive_secant": "our secant controller"}
RIVAL_METRICS = {  # metric: (words, scale of the difference, unit, digits)
    "R_eff": ("R_eff", 100, " pp", 2), "points_per_frame": ("points per frame", 1, "", 0),
    "truth_rmse_mm": ("truth RMSE", 1000, " µm", 1), "scan_time_s": ("scan time", 1, " s", 2)}
RIVAL_NAMES = {"intensity": "intensity auto-exposure (`intensity`)",
               "multi_exposure": "3-exposure HDR (`multi_exposure`)",
               "best_fixed": "the best fixed exposure (`best_fixed`)",
               "Ta": "fixed Ta", "Tb": "fixed Tb"}
WORD = {"better": "loses", "worse": "wins", "tie": "ties"}
"""A verdict on ``rival - ASW run`` said from the ASW run's side."""


def rival_verdicts(rows: list[dict[str, Any]]) -> dict[tuple[str, str, str, str], tuple[str, float | None]]:
    """(ASW run, rival, metric, part) -> (wins/ties/loses, ASW run - rival, mean over seeds)."""
    out = {}
    for asw in ASW_RUNS:
        for s in summarize(rows, reference=asw, metrics=tuple(RIVAL_METRICS)):
            if s.label in RIVALS:
                diff = None if s.difference is None else -s.difference.mean
                out[(asw, s.label, s.metric, s.part)] = (WORD.get(s.verdict or "", "-"), diff)
    return out


def rival_table(verdicts: dict) -> list[str]:
    """A line per ASW run, rival and metric; a cell per part: the word and the mean
    paired difference (ASW run - rival)."""
    lines = []
    for asw in ASW_RUNS:
        for rival in RIVALS:
            for metric, (words, scale, unit, digits) in RIVAL_METRICS.items():
                cells = []
                for part in PARTS:
                    word, diff = verdicts.get((asw, rival, metric, part), ("-", None))
                    cells.append(word if diff is None else f"{word} ({scale * diff:+.{digits}f}{unit})")
                lines.append(f"| {asw} | {rival} | {words} | " + " | ".join(cells) + " |")
    return lines


def rival_sentences(verdicts: dict) -> list[str]:
    """One paragraph per rival a user would pick: where each ASW run wins, ties, loses."""
    out = []
    for rival in ("intensity", "multi_exposure", "best_fixed"):
        said = []
        for asw, who in ASW_RUNS.items():
            parts_of: dict[str, list[str]] = {}
            for metric, (words, *_rest) in RIVAL_METRICS.items():
                for part in PARTS:
                    word = verdicts.get((asw, rival, metric, part), ("-", None))[0]
                    parts_of.setdefault(f"{word} on {words}", []).append(part)
            pieces = [f"{k} on {', '.join(v) if len(v) < len(PARTS) else 'all four parts'}"
                      for k, v in parts_of.items() if not k.startswith("-")]
            said.append(f"{who} " + "; ".join(pieces))
        out.append(f"- **Against {RIVAL_NAMES[rival]}:** " + ". And ".join(said) + ".")
    return out


def tally_counts(verdicts: dict) -> dict[tuple[str, str], tuple[int, int, int]]:
    """(rival, metric) -> how often the two ASW runs win, tie and lose over the four
    parts (8 comparisons)."""
    out = {}
    for rival in RIVALS:
        for metric in RIVAL_METRICS:
            got = [verdicts.get((asw, rival, metric, part), ("-", None))[0]
                   for asw in ASW_RUNS for part in PARTS]
            out[(rival, metric)] = (got.count("wins"), got.count("ties"), got.count("loses"))
    return out


def rival_tally(verdicts: dict) -> list[str]:
    """A line per rival and metric of :func:`tally_counts`."""
    return [f"| {rival} | {RIVAL_METRICS[metric][0]} | {w} | {t} | {lose} |"
            for (rival, metric), (w, t, lose) in tally_counts(verdicts).items()]


def reading(verdicts: dict, *, set_point_gap_um: float | None) -> str:
    """The comparison's plain reading, its counts taken from :func:`tally_counts`."""
    c = tally_counts(verdicts)

    def n(rival: str, metric: str, k: int) -> int:
        return c[(rival, metric)][k]
    gap_text = ("" if set_point_gap_um is None else
                "With the band moved to the width this sensor favours (the set-point table: "
                "one seed, no interval), the better ASW run is at most "
                f"{set_point_gap_um:.1f} µm less accurate than intensity auto-exposure on any part.")
    return f"""Reading the comparison. Against intensity auto-exposure, ASW control wins on
R_eff in {n('intensity', 'R_eff', 0)} of 8 comparisons but on truth RMSE in
{n('intensity', 'truth_rmse_mm', 0)} (it loses in {n('intensity', 'truth_rmse_mm', 2)}), and on
points per captured frame in {n('intensity', 'points_per_frame', 0)}. Against 3-exposure HDR
it wins on cost (points per frame in {n('multi_exposure', 'points_per_frame', 0)} of 8, scan
time in {n('multi_exposure', 'scan_time_s', 0)}: HDR takes three frames per profile) and loses
on truth RMSE in {n('multi_exposure', 'truth_rmse_mm', 2)}. Against the best fixed exposure it
wins on truth RMSE in {n('best_fixed', 'truth_rmse_mm', 0)} and loses in
{n('best_fixed', 'truth_rmse_mm', 2)}. Two things explain the pattern. R_eff divides by the
frames a run uses, and ASW control drops its out-of-band frames, so R_eff cannot see the
frames it throws away; points per frame can, and there the picture is mixed. And this
sensor's most accurate centres come from stripes narrower than the paper's band (the
width table below: best at 3-8 px, worse from 10 px, where the core saturates); an
intensity loop that keeps the median peak at 220 DN keeps the stripes narrow and mostly
unsaturated, while a band of [8, 12] px pushes them wide (half the ASW runs' centres sit
on clipped pixels: the saturated share in the section "Exposure control against every
rival"). {gap_text} What ASW control does buy here is
a steady stripe width (R_in) and the most complete profiles per used frame (R_eff),
which is what the paper optimises; it does not buy accuracy over an intensity loop. Our
own controllers on the stripe's peaks, `clip_share` and `well_exposed`, are compared
with every rival in that section."""


def merged_rows(paths: list[Path]) -> list[dict[str, Any]]:
    """The rows of several study.csv files, one per (part, variant, label, seed): a scan
    in two files must have the same figures (scans are deterministic per seed).

    Raises:
        ValueError: one scan with different figures in two files.
    """
    out: dict[tuple[str, ...], dict[str, Any]] = {}
    for path in paths:
        for row in read_csv(path):
            key = (row["part"], row.get("variant", ""), row["label"], str(row["seed"]))
            seen = out.setdefault(key, row)
            for metric in ("points", "truth_rmse_mm", "frames"):
                if seen.get(metric) != row.get(metric):
                    raise ValueError(f"{key}: {metric} differs between the studies "
                                     f"({seen.get(metric)} and {row.get(metric)})")
    return list(out.values())


def load_rows(runs: Path, *, seeds: int, workers: int, scheduler: str | None, quick: bool,
              reuse: bool, rows: list[Path] | None = None) -> list[dict[str, Any]]:
    """The study's rows: from the ``rows`` files (merged), from runs/study.csv with
    ``reuse`` (as `stripescan study --out RUNS --keep-runs` writes it), else run."""
    if rows:
        return merged_rows(rows)
    path = runs / "study.csv"
    if reuse and path.exists():
        return read_csv(path)
    return study_rows(runs, seeds=seeds, workers=workers, scheduler=scheduler, quick=quick)


def check_table(runs_by_part: dict[str, dict[str, dict]]) -> tuple[list[dict], list[str]]:
    """The paper's claims checked on the means, and their markdown lines."""
    checks = []
    for part in PARTS:
        by = runs_by_part[part]
        ta, tb, ad, ours = by["Ta"], by["Tb"], by["adaptive"], by["adaptive_secant"]
        checks.append({
            "part": part,
            "R_eff adaptive > Ta and Tb": ad["R_eff"] > max(ta["R_eff"], tb["R_eff"]),
            "adaptive in band >= 90%": ad["in_band_fraction"] >= 0.9,
            "ours in band >= 90%": ours["in_band_fraction"] >= 0.9,
            "R_in ours < linear": ours["R_in"] < ad["R_in"],
            "truth RMSE adaptive < Ta and Tb": ad["truth_rmse_mm"] < min(ta["truth_rmse_mm"],
                                                                         tb["truth_rmse_mm"]),
            "R_in adaptive": ad["R_in"],
        })
    keys = [k for k in checks[0] if k not in ("part", "R_in adaptive")]
    lines = ["| part | " + " | ".join(keys) + " | R_in (linear) |",
             "| --- |" + " --- |" * (len(keys) + 1)]
    for c in checks:
        lines.append(f"| {c['part']} | " + " | ".join("yes" if c[k] else "**no**" for k in keys)
                     + f" | {pct(c['R_in adaptive'])} |")
    return checks, lines


def results_text(*, seeds: int, source: str, rows: list[str], rival_rows: list[str], tally: list[str],
                 sentences: list[str], reading_text: str, secant_fewer: int,
                 check_rows: list[str], width_rows: list[str], gray_rows: list[str],
                 set_point_rows: list[str], wins: dict[str, int]) -> str:
    """docs/results.md above its calibration section."""
    parts_head = " | ".join(PARTS)
    return f"""# Results: what ASW-based exposure control buys (paper sec. 6.3-6.5)

Written by `examples/results.py` with the study runner (`stripescan study`; rerun
it to regenerate, or `--reuse` to rewrite this page from the study.csv and scans of
`--runs`, or `--rows` from study.csv files already made). {source} For each of the paper's four parts and each of {seeds} seeds (seeds
change the sensor noise, the part's speckle field and the settling of Ta and Tb),
every run of `stripescan compare`:

- `Ta`, `Tb`: fixed at the exposures the linear iteration settles to on the most and
  least reflective of nine profiles along the scan (settled per seed), the paper's
  two fixed runs;
- `best_fixed`: the single fixed exposure with the most points per frame over a
  sweep on the part (8 exposures log-spaced from Ta/2 to 2 Tb on 9 profiles, the counts
  smoothed over neighbouring exposures so one lucky exposure does not win; the sweep's
  own frames are not counted), what a fixed-exposure operator could at best pick;
- `fixed_oracle` (simulation only): fixed at the sweep's exposure with the lowest truth
  RMSE among those with at least half the most points per frame, the ceiling of fixed
  exposure;
- `intensity`: an intensity auto-exposure loop, as cameras and LMI Gocator's *Dynamic
  exposure* do: the median of the lit columns' peaks held at 220 DN (percentile and
  target chosen by a sweep on a seed outside the study's, docs/control.md), every step
  at most x2 and halved on a reversal, so it does not cycle;
- `multi_exposure`: 3 exposures per profile log-spaced from Ta to Tb (Gocator's
  *Multiple exposure*), each column's point from the best-exposed of them (unclipped,
  width nearest the set point), three frames counted per profile;
- `adaptive`: the paper's linear iteration (eq. 13), `adaptive_secant`: our secant
  controller, both on the BPNN's ASW at interval 10 and band [8, 12] px, dropping their
  out-of-band frames as the paper does;
- `clip_share` and `well_exposed`: our controllers on the stripe's peaks (a share of the
  lit columns at the clip level; the exposure a frame predicts gives the most
  information), every frame used (docs/control.md).

Every adaptive run starts at sqrt(Ta Tb).

All at {STEP_MM:g} mm profile spacing (2.5 x the parts' default, to fit the 200 scans in a
session). Each cell is the mean over seeds ± half its
95 % interval (Student t, n - 1). R_eff (eq. 14) counts effective points per image
column and used frame (a frame whose centres became points: every frame of a fixed run,
the in-band ones of an adaptive run, one per profile of a multi-exposure run); R_in
(eq. 15) the frames whose ASW is outside the band, in every mode;
points per frame divides the cloud by every captured frame (the cost R_eff leaves
out); scan time is at the camera's frame rate. Truth RMSE is the points' normal
distance to the true surface (µm; the paper had no ground truth); bias, the 95th
percentile and every other metric with its interval are in the study's summary.md.
Coverage and holes are of the Delaunay surface over the scanned area. The last column
is the verdict against `adaptive` on the same seeds (R_eff / truth RMSE: "better" or
"worse" only where the 95 % interval of the paired difference excludes zero, else
"tie").

| part | run | seeds | exposure (ms) | R_eff (%) | R_in (%) | in band (%) | points | truth RMSE (µm) | coverage (%) | holes | vs adaptive: R_eff / RMSE |
| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |
{chr(10).join(rows)}

## Against what a user would pick instead

Each cell says how the ASW run on the left does against its rival, seed by seed:
*wins*, *ties* or *loses* by the 95 % interval of the paired difference, and the mean
difference (ASW run - rival; R_eff in percentage points, truth RMSE in µm: negative
is better there, scan time in s: negative is faster).

| ASW run | against | metric | {parts_head} |
| --- | --- | --- |{" --- |" * len(PARTS)}
{chr(10).join(rival_rows)}

In short, counted over the four parts and both ASW runs (8 comparisons per line):

| against | metric | ASW control wins | ties | loses |
| --- | --- | --- | --- | --- |
{chr(10).join(tally)}

{reading_text}

In words:

{chr(10).join(sentences)}

## The paper's claims

The paper (Fig. 16, 17) reports a higher R_eff for adaptive exposure than for
Ta and Tb on all four parts, R_in largest on the stamped part (large slope) and
on the Mickey Mouse part (steep centre), and 2.06% on its smoothest part. Checked
on the means over seeds:

{chr(10).join(check_rows)}

Where a controller falls short of 90 % in band, its invalid frames sit where a profile
mixes bright and dim columns (the stamped part's slope and bead): as the exposure rises,
newly effective dim columns (narrow) hold the mean width down, so ASW(T) is flat or
jumps. Eq. 13 also stops iterating as soon as a frame is in band, so the linear
iteration's ASW hovers at the band's edge and noise pushes it out; the secant controller
aims at the band's centre and has fewer invalid frames (R_in) on {secant_fewer} of
{len(PARTS)} parts.

## Accuracy against stripe width and gray value

The accuracy of a frame's centres against the width of its stripe (fixed runs at
0.7 to 8 ms, 1 mm steps, seed 0; truth RMSE in µm, points in thousands):

| part | ASW 3-6 px | 6-8 | 8-10 | 10-12 | 12-16 | 16-25 |
| --- | --- | --- | --- | --- | --- | --- |
{chr(10).join(width_rows)}

By the gray value at the stripe's centre on the concave part (cloud.ply's intensity
of three runs of seed 0; 255: a saturated core):

| part | run | gray 70-129 | 130-189 | 190-254 | 255 |
| --- | --- | --- | --- | --- | --- |
{chr(10).join(gray_rows)}

## The set point

The favourite width is a property of the sensor, not a constant. `stripescan
setpoint` measures it without ground truth, by the paper's criterion (sec. 6.2: the
median Gaussian-fit width of the brightest unsaturated profiles over an exposure
sweep; the smoothness sweep of docs/control.md is the named alternative), and
recommends a band of ±20 % around it. Scanning with it (both controllers, seed 0;
µm, R_eff, coverage of the scanned area, share of frames in the new band):

| part | set point (band), px | truth RMSE, Ta / intensity | at 10 px: linear / secant | at the set point: linear / secant | R_eff at 10 px | R_eff at the set point | coverage at 10 px (secant) | coverage at the set point (secant) | in band at the set point |
| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |
{chr(10).join(set_point_rows)}

With the measured set point the secant controller's cloud is more accurate than both
fixed runs' (means over seeds) on {wins['secant']} of {len(PARTS)} parts, the linear
iteration's on {wins['linear']} (one seed each at the set point: no interval). An
operator chooses per job (`--target-px`, `--band-px`, the API's `target_px` and
`band_px`, or *Measure set point* in the browser, which fills them from `POST
/api/setpoint`). How the set point and every verdict above move with the sensor's
black clamp, blooming, speckle contrast and lens blur: docs/sensitivity.md.

Plots per part (one seed, made by `stripescan compare --part P`, not by this
script): `results_<part>_asw_traces.png` (ASW along the scan with the band, Fig.
13b), `results_<part>_r_eff.png` (Fig. 16), `results_<part>_r_in.png` (Fig. 17) and
`results_<part>_surfaces.png` (the surfaces seen from above, holes in red, Fig.
14/15).
"""


def main(out: Path, runs: Path, *, seeds: int = 5, workers: int = 2,
         scheduler: str | None = None, quick: bool = False, reuse: bool = False,
         rows_from: list[Path] | None = None) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    study = load_rows(runs, seeds=seeds, workers=workers, scheduler=scheduler, quick=quick,
                      reuse=reuse, rows=rows_from)
    seeds = len({int(r["seed"]) for r in study})
    rows, runs_by_part = table_rows(study)
    checks, check_rows = check_table(runs_by_part)
    verdicts = rival_verdicts(study)
    (runs / "checks.json").write_text(json.dumps(checks, indent=2))
    if quick:  # the study's tables and checks only
        path = out / "results.md"
        path.write_text("# Results (quick check of examples/results.py)\n\n"
                        + "\n".join(rows) + "\n\n" + "\n".join(rival_table(verdicts)) + "\n\n"
                        + "\n".join(rival_sentences(verdicts)) + "\n\n"
                        + json.dumps(checks, indent=2) + "\n")
        return path
    width_rows = [accuracy_by_width(part) for part in ("pink_concave", "mickey_mouse")]
    gray_rows = [accuracy_by_gray("pink_concave", runs / "runs" / "default" / "pink_concave"
                                  / label / "seed0")
                 for label in ("Ta", "adaptive", "adaptive_secant")]
    set_point = [measured_set_point(part, runs_by_part[part]) for part in PARTS]
    wins = {name: sum(w[name] for _, w in set_point) for name in ("linear", "secant")}
    gap_um = 1000 * max(w["gap_mm"] for _, w in set_point)
    secant_fewer = sum(bool(c["R_in ours < linear"]) for c in checks)
    source = (f"This page's rows: the {len(rows_from)} study.csv files under "
              f"`{Path(os.path.commonpath([p.parent for p in rows_from])).as_posix()}` "
              "(merged).") if rows_from else ""
    text = results_text(seeds=seeds, source=source, rows=rows, rival_rows=rival_table(verdicts),
                        tally=rival_tally(verdicts), secant_fewer=secant_fewer,
                        reading_text=reading(verdicts, set_point_gap_um=gap_um),
                        sentences=rival_sentences(verdicts), check_rows=check_rows,
                        width_rows=width_rows, gray_rows=gray_rows,
                        set_point_rows=[row for row, _ in set_point], wins=wins)
    path = out / "results.md"
    kept = path.read_text().partition(CALIBRATION_SECTION) if path.exists() else ("", "", "")
    path.write_text(text + (f"\n{kept[1]}{kept[2]}" if kept[1] else ""))
    return path


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    root = Path(__file__).resolve().parents[1]
    ap.add_argument("--out", type=Path, default=root / "docs")
    ap.add_argument("--runs", type=Path, default=root / "out" / "results")
    ap.add_argument("--seeds", type=int, default=5, help="seeds per run (0 .. N-1)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes of the local cluster")
    ap.add_argument("--scheduler", default=None, help="a Dask scheduler, tcp://host:port")
    ap.add_argument("--quick", action="store_true",
                    help="a 1 mm scan range, the study's table only (checks the script)")
    ap.add_argument("--reuse", action="store_true",
                    help="read the study from --runs/study.csv (and its scans from --runs/runs) "
                         "instead of scanning again")
    ap.add_argument("--rows", type=Path, nargs="+", default=None, metavar="CSV",
                    help="read the study's rows from these study.csv files (merged; the "
                         "gray table still reads its three scans from --runs/runs)")
    a = ap.parse_args()
    print(main(a.out, a.runs, seeds=a.seeds, workers=a.workers, scheduler=a.scheduler,
               quick=a.quick, reuse=a.reuse, rows_from=a.rows))
