"""Every run of the comparison on the paper's four parts, over seeds -> docs/results.md.

The comparison table comes from the study runner (`stripescan study`,
stripescan.scan.study): every run label of stripescan.scan.compare on each part,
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
import sys
from pathlib import Path
from typing import Any

import numpy as np

from stripescan.hardware import SimulatedRig
from stripescan.parts import load_part
from stripescan.scan import ScanConfig, run_scan, truth_errors
from stripescan.scan.setpoint import find_set_point
from stripescan.scan.stats import mean_interval
from stripescan.scan.study import StudySpec, known_labels, run_study, study_client
from stripescan.scan.summary import summarize, summary_markdown, write_csv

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
        e = truth_errors(r.points, p)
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
    e = truth_errors(pts, load_part(part))
    gray = np.asarray(v["intensity"], dtype=np.int64)
    ok = np.isfinite(e)
    e, gray = e[ok], gray[ok]
    return (f"| {part} | {run_dir.parent.name} | "
            + " | ".join(_cell(e, (gray >= lo) & (gray < hi)) for lo, hi in GRAY_BINS) + " |")


def measured_set_point(part: str, by_label: dict[str, dict]) -> tuple[str, dict[str, bool]]:
    """A markdown row, and which controllers beat both fixed runs: the set point `stripescan setpoint` measures for the part, and
    both controllers' runs with it, against the part's Ta and paper-band runs."""
    p = load_part(part)
    lo, hi = p.scan_range_mm
    study = find_set_point(SimulatedRig(p, seed=0), [lo + f * (hi - lo) for f in (0.3, 0.5, 0.7)])
    runs = {}
    for controller in ("linear", "secant"):
        r = run_scan(ScanConfig(part=part, mode="adaptive", controller=controller, exposure_ms=2.5,
                                target_px=study.favourite_px, band_px=study.band_px))
        e = truth_errors(r.points, p)
        runs[controller] = (float(np.sqrt(np.nanmean(e ** 2))), r.metrics["R_eff"],
                            r.metrics["coverage"], r.metrics["in_band_fraction"])
    ta, ad, ours = by_label["Ta"], by_label["adaptive"], by_label["adaptive_secant"]
    fixed_rmse = [r["truth_rmse_mm"] for r in (ta, by_label["Tb"]) if r["truth_rmse_mm"] is not None]
    wins = {name: bool(fixed_rmse) and runs[name][0] < min(fixed_rmse) for name in runs}
    return (f"| {part} | {study.favourite_px:g} ({study.band_px[0]:g}-{study.band_px[1]:g}) | "
            f"{mm(ta['truth_rmse_mm'])} | {mm(ad['truth_rmse_mm'])} / {mm(ours['truth_rmse_mm'])} | "
            f"{mm(runs['linear'][0])} / {mm(runs['secant'][0])} | "
            f"{pct(ad['R_eff'])} / {pct(ours['R_eff'])} | "
            f"{pct(runs['linear'][1])} / {pct(runs['secant'][1])} | "
            f"{pct(ours['coverage'])} | {pct(runs['secant'][2])} | "
            f"{pct(runs['linear'][3])} / {pct(runs['secant'][3])} |"), wins


REFERENCE = "adaptive"
"""The run every other is compared with, seed by seed: the paper's linear iteration."""
QUICK = {"start_mm": 30.0, "stop_mm": 31.0, "step_mm": 0.5}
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
                     base=ScanConfig(part="", **(QUICK if quick else {})),
                     runs_dir=(runs / "scans").resolve())
    with study_client(workers=workers, scheduler=scheduler) as client:
        rows = run_study(spec, client, progress=sys.stderr)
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


def main(out: Path, runs: Path, *, seeds: int = 5, workers: int = 2,
         scheduler: str | None = None, quick: bool = False) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    rows, runs_by_part = table_rows(study_rows(runs, seeds=seeds, workers=workers,
                                               scheduler=scheduler, quick=quick))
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
    (runs / "checks.json").write_text(json.dumps(checks, indent=2))
    if quick:  # the study's table and checks only
        path = out / "results.md"
        path.write_text("# Results (quick check of examples/results.py)\n\n"
                        + "\n".join(rows) + "\n\n" + json.dumps(checks, indent=2) + "\n")
        return path
    width_rows = [accuracy_by_width(part) for part in ("pink_concave", "mickey_mouse")]
    gray_rows = [accuracy_by_gray("pink_concave", runs / "scans" / "default" / "pink_concave"
                                  / label / "seed0")
                 for label in ("Ta", "adaptive", "adaptive_secant")]
    set_point = [measured_set_point(part, runs_by_part[part]) for part in PARTS]
    set_point_rows = [row for row, _ in set_point]
    wins = {name: sum(w[name] for _, w in set_point) for name in ("linear", "secant")}
    set_point_summary = (
        f"With the measured set point our secant controller's cloud is more accurate than "
        f"both fixed runs on {wins['secant']} of {len(PARTS)} parts, the linear iteration's "
        f"on {wins['linear']}")
    keys = [k for k in checks[0] if k not in ("part", "R_in adaptive")]
    check_rows = ["| part | " + " | ".join(keys) + " | R_in (linear) |",
                  "| --- |" + " --- |" * (len(keys) + 1)]
    for c in checks:
        check_rows.append(f"| {c['part']} | " + " | ".join("yes" if c[k] else "**no**" for k in keys)
                          + f" | {pct(c['R_in adaptive'])} |")
    text = f"""# Results: fixed vs adaptive exposure (paper sec. 6.3-6.5)

Written by `examples/results.py` with the study runner (`stripescan study`; rerun
it to regenerate: study.csv, summary.md and each scan's files are in `--runs`).
For each of the paper's four parts and each of {seeds} seeds, the runs of
`stripescan compare` (Ta and Tb: the exposures the linear iteration settles to on
the most and least reflective of nine profiles along the scan, settled per seed;
fixed Ta, fixed Tb, the paper's linear iteration (eq. 13, "adaptive"), our secant
controller ("adaptive_secant") and every other run label it offers), all at the
part's default step (0.2 mm) and BPNN ASW at interval 10. Each cell is the mean
over seeds ± half its 95 % interval (Student t, n - 1); the last column is the
verdict against `adaptive` on the same seeds (R_eff / truth RMSE: "better" or
"worse" only where the 95 % interval of the paired difference excludes zero). Ratios are of the whole
run: R_eff (eq. 14) counts effective points per image column and valid frame;
R_in (eq. 15) the frames whose ASW is outside [8, 12] px. Truth RMSE is the
points' height error against the true surface (µm) — the paper had no ground
truth. Coverage and holes are of the Delaunay surface over the scanned area.

| part | run | seeds | exposure (ms) | R_eff (%) | R_in (%) | in band (%) | points | truth RMSE (µm) | coverage (%) | holes | vs adaptive: R_eff / RMSE |
| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |
{chr(10).join(rows)}

The paper (Fig. 16, 17) reports a higher R_eff for adaptive exposure than for
Ta and Tb on all four parts, R_in largest on the stamped part (large slope) and
on the Mickey Mouse part (steep centre), and 2.06% on its smoothest part. Our
acceptance checks:

{chr(10).join(check_rows)}

Reading the checks. Where the paper's linear iteration falls short of 90% in
band (the stamped part), its invalid frames sit at the large slope near the
start, the top of the ramp and the bead: there a profile mixes bright and dim
columns, and as the exposure rises newly effective dim columns (narrow) hold the
mean width down, so ASW(T) is flat or even jumps; and eq. 13 stops iterating as
soon as a frame is in band, so the ASW hovers at the band's edge and noise pushes
it out. Our controller keeps the ASW centred in band and stays above 90%.

The truth RMSE of the adaptive cloud is below both fixed runs' where Ta and Tb
differ a lot (stamped, convex), but not on the concave and Mickey parts, where
Ta is within a factor 1.2 to 1.7 of the adaptive exposures. Two measurements
say why. First, the accuracy of a frame's centres against the width of its
stripe (fixed runs at 0.7 to 8 ms, 1 mm steps; truth RMSE in µm, points in
thousands):

| part | ASW 3-6 px | 6-8 | 8-10 | 10-12 | 12-16 | 16-25 |
| --- | --- | --- | --- | --- | --- | --- |
{chr(10).join(width_rows)}

In this simulated sensor the most accurate centres come from stripes narrower
than 10 px (best at 6 to 8 px): the error rises once the stripe's core
saturates (at about 8 px on the resins; gray gravity on a clipped, bloomed
top), while speckle, the largest
error term below saturation, is relative to the signal, so a narrow stripe is
hardly worse. The paper's set point, 10 px, is at the upper end of that range,
and a fixed exposure that keeps a gently varying part at 6 to 9 px can beat it.
Second, by the gray value at the stripe's centre on the concave part (cloud.ply's
intensity of the three runs above; 255: a saturated core):

| part | run | gray 70-129 | 130-189 | 190-254 | 255 |
| --- | --- | --- | --- | --- | --- |
{chr(10).join(gray_rows)}

The adaptive runs' exposures are longer than Ta's (3.4 against 2.0 ms): more of
their centres are saturated, and at the same centre gray they are less accurate
as well (their stripes are wider: the scattering tail rises above the black
clamp with the exposure).
The favourite width is a property of the sensor, not a constant. `stripescan
setpoint` measures it without ground truth, as the width whose centre lines are
smoothest on three profiles of the part (docs/control.md), and recommends a band
of +-20 % around it. Scanning with it (both controllers; µm, R_eff, coverage of
the scanned area, share of frames in the new band):

| part | set point (band), px | truth RMSE, Ta | at 10 px: linear / secant | at the set point: linear / secant | R_eff at 10 px | R_eff at the set point | coverage at 10 px (secant) | coverage at the set point (secant) | in band at the set point |
| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |
{chr(10).join(set_point_rows)}

{set_point_summary}.
The price is integrity: narrower stripes leave more dim columns below theta_g, so R_eff and the coverage fall where the part's
brightness varies most. The paper's 10 px favours complete surfaces, this
sensor's favourite the accuracy of the points that are there; an operator
chooses per job (`--target-px`, `--band-px`, the API's `target_px` and
`band_px`, or *Measure set point* in the browser, which fills them from `POST
/api/setpoint`).

Could the simulated sensor simply be given the paper's favourite width? The paper
defines the favourite profile as the brightest one that is not saturated (its
Fig. 3a) and finds it about 10 px wide (6 sigma, so sigma about 1.7 px). Ours is
about 5 px (sigma 0.85 px: the line's 0.075 mm sigma seen at 30 deg plus a
diffraction-limited f/8 lens, 0.6 px). A blurrier lens, 1.5 px (a manually focused
varifocal lens far from its diffraction limit), gives the paper's 10 px. We tried
it once (`Optics.blur_px = 1.5`, the BPNN retrained on it: validation 0.57 px, worst
held-out Table 1 deviation 0.69 %; measured by hand, this script does not rerun it)
and kept 0.6 px, because the checks that fail move rather than vanish:

| part | Ta / Tb (ms) | truth RMSE Ta / Tb / linear / secant (µm) | R_eff Ta / linear / secant | linear in band |
| --- | --- | --- | --- | --- |
| aluminum_stamped | 0.413 / 3.623 | 28.6 / 29.9 / 24.9 / 24.4 | 32.0% / 43.6% / 61.3% | 84.9% |
| mickey_mouse | 2.000 / 2.000 | 8.8 / 8.8 / 8.8 / 8.8 | 68.3% / 68.3% / 69.1% | 100% |
| brown_convex | 1.214 / 8.000 | 10.3 / 9.7 / 10.3 / 8.7 | 35.4% / 69.2% / 71.5% | 94.9% |
| pink_concave | 2.000 / 2.567 | 10.2 / 9.4 / 10.7 / 9.8 | 73.6% / 64.7% / 73.9% | 97.8% |

The most accurate stripes do move to 10-13 px (pink_concave: 11.7 µm at 7-8 px,
9.0 at 12-13 px, 12.9 at 22-23 px; binned by the ASW of the 0.6 px model), and the
linear iteration does better on the stamped part (84.9 % in band, 78.3 % now). But
on Mickey every profile is in band at the 2 ms start, so Ta = Tb and nothing is
compared; on the pink part the linear iteration drops to about 1.2 ms at the
specular highlight and stays there (its ASW averages only the columns above
theta_g, and these are in band), so its R_eff falls below Ta's; and the linear
iteration's cloud is more accurate than both fixed runs' only on the stamped part
(the secant's on all but the pink part, where Tb's slightly wider stripes win).
Halfway, at 1.2 px (retrained; `stripescan setpoint` then finds 8 to 11 px), the
stamped part's linear iteration is 80.6 % in band, and on Mickey Ta and Tb lie
within 1.3x of each other and beat the adaptive runs (8.2 and 8.2 against 8.4 µm;
R_eff 70.2 % against 69.9 %). Our Mickey's nine profiles are too alike for the
paper's observation (a large R_in there, its Fig. 17): a profile's ASW averages
some 900 columns, and the head's steep sides are a small share of them (a 10 mm
snout added to the head left the linear iteration's R_in at 0.6 %).

Plots per part (one seed, made by `stripescan compare --part P`, not by this
script): `results_<part>_asw_traces.png` (ASW along the scan with the
band, Fig. 13b), `results_<part>_r_eff.png` (Fig. 16), `results_<part>_r_in.png`
(Fig. 17) and `results_<part>_surfaces.png` (the surfaces seen from above,
holes in red, Fig. 14/15).
"""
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
    a = ap.parse_args()
    print(main(a.out, a.runs, seeds=a.seeds, workers=a.workers, scheduler=a.scheduler,
               quick=a.quick))
