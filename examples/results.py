"""Fixed (Ta, Tb) vs adaptive scans of the paper's four parts -> docs/results.md.

Run: .venv/bin/python examples/results.py [--out docs] [--runs DIR]
(about 10 minutes on a 2-core machine: 4 parts x 4 full scans, plots included).
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

from stripescan.scan.compare import compare_part

PARTS = ["aluminum_stamped", "mickey_mouse", "brown_convex", "pink_concave"]


def pct(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.1f}%"


def mm(v: float | None) -> str:
    return "-" if v is None else f"{1000 * v:.1f}"


def main(out: Path, runs: Path) -> Path:
    rows = []
    checks = []
    for part in PARTS:
        payload = compare_part(part, runs / part)
        for name in ("asw_traces.png", "r_eff.png", "r_in.png", "surfaces.png"):
            src = runs / part / name
            if src.exists():
                shutil.copy(src, out / f"results_{part}_{name}")
        by = {r["label"]: r for r in payload["runs"]}
        for r in payload["runs"]:
            rows.append(f"| {part} | {r['label']} | {r['exposure_ms']:.3f} | {pct(r['R_eff'])} | "
                        f"{pct(r['R_in'])} | {pct(r['in_band_fraction'])} | {r['points']} | "
                        f"{mm(r['truth_rmse_mm'])} | {pct(r['coverage'])} | {r['holes']} |")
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
    keys = [k for k in checks[0] if k not in ("part", "R_in adaptive")]
    check_rows = ["| part | " + " | ".join(keys) + " | R_in (linear) |",
                  "| --- |" + " --- |" * (len(keys) + 1)]
    for c in checks:
        check_rows.append(f"| {c['part']} | " + " | ".join("yes" if c[k] else "**no**" for k in keys)
                          + f" | {pct(c['R_in adaptive'])} |")
    text = f"""# Results: fixed vs adaptive exposure (paper sec. 6.3-6.5)

Written by `examples/results.py` (rerun it to regenerate; each run's files are in
`--runs`). For each of the paper's four parts, `stripescan compare` finds Ta and
Tb (the exposures the linear iteration settles to on the most and least
reflective of nine profiles along the scan), scans the part at fixed Ta, at
fixed Tb, adaptively with the paper's linear iteration (eq. 13, "adaptive") and
adaptively with our secant controller ("adaptive_secant"), all at the part's
default step (0.2 mm) and BPNN ASW at interval 10. Ratios are of the whole
run: R_eff (eq. 14) counts effective points per image column and valid frame;
R_in (eq. 15) the frames whose ASW is outside [8, 12] px. Truth RMSE is the
points' height error against the true surface (µm) — the paper had no ground
truth. Coverage and holes are of the Delaunay surface over the scanned area.

| part | run | exposure (ms) | R_eff | R_in | in band | points | truth RMSE (µm) | coverage | holes |
| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |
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
it out. Our controller keeps the ASW centred in band and reaches 90%. The truth
RMSE of the adaptive cloud is below both fixed runs' where Ta and Tb differ a
lot (stamped, convex), but not on the concave and Mickey parts, where Ta is within
a factor 1.2 to 1.7 of the adaptive exposures: in this simulated sensor the most
accurate centres come from stripes just below saturation (about 6 to 8 px), a
little under the paper's 10 px target, so the shorter fixed exposure can win by
about a micrometre.

Plots per part: `results_<part>_asw_traces.png` (ASW along the scan with the
band, Fig. 13b), `results_<part>_r_eff.png` (Fig. 16), `results_<part>_r_in.png`
(Fig. 17) and `results_<part>_surfaces.png` (the surfaces seen from above,
holes in red, Fig. 14/15).
"""
    path = out / "results.md"
    path.write_text(text)
    return path


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    root = Path(__file__).resolve().parents[1]
    ap.add_argument("--out", type=Path, default=root / "docs")
    ap.add_argument("--runs", type=Path, default=root / "out" / "results")
    a = ap.parse_args()
    print(main(a.out, a.runs))
