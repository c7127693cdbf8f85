"""How far the study's controllers are from the per-profile exposure oracle.

For each sample part and seed, fixed scans at a grid of exposures
(stripescan.experiments.frontier.probe_scans); the oracle picks per profile the grid
exposure that a truth-knowing controller would have used, traded against points by a
multiplier. Beside every label of the study's rows (docs/study23, the same seeds and
spacing), the oracle's RMSE at that label's points per captured frame (its choice with
the fewest points at least the label's), and the same choice lagged by one profile (a
controller that sets every frame perfectly for the profile before): mean over seeds ±
half the 95 % interval, and the label's RMSE minus each, paired by seed.

    .venv/bin/python examples/exposure_frontier.py --seeds 0 1 2 --workers 2 \
        --study docs/study23 --out docs/study23/frontier.md
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from stripescan.experiments.frontier import (
    ProbeGrid,
    at_points,
    frontier,
    lagged,
    probe_scans,
    score,
)
from stripescan.experiments.stats import mean_interval, paired_difference, verdict
from stripescan.experiments.summary import read_csv
from stripescan.parts import load_part

PARTS = ("mickey_mouse", "brown_convex", "pink_concave", "aluminum_stamped")
GRID_MS = tuple(float(t) for t in 0.125 * 2.0 ** (np.arange(22) / 3.0))
"""0.125 to 16 ms in steps of 2^(1/3): the range the study's runs used (the stamped part's
controllers went down to 0.07-0.2 ms in places)."""


def probe(task: tuple[str, int, float]) -> tuple[str, int, ProbeGrid]:
    name, seed, step_mm = task
    return name, seed, probe_scans(load_part(name), seed, GRID_MS, step_mm)


def label_rows(study: Path) -> dict[tuple[str, str, int], dict]:
    """The study's rows by (part, label, seed), from every study.csv under ``study``."""
    out = {}
    for path in sorted(study.glob("*/study.csv")):
        for r in read_csv(path):
            if r.get("status") == "finished":
                out[(r["part"], r["label"], int(r["seed"]))] = r
    return out


def _fmt(values: list[float]) -> str:
    i = mean_interval(values)
    return f"{i.mean:.2f}" + (f" ± {i.half_width:.2f}" if i.half_width is not None else "")


def _diff(a: list[float], b: list[float]) -> str:
    if len(a) < 2:
        return f"{np.mean(a) - np.mean(b):+.2f}"
    i = paired_difference(a, b)
    return f"{i.mean:+.2f} [{i.low:+.2f}, {i.high:+.2f}] {verdict(i, 'lower')}"


def tables(grids: dict[tuple[str, int], ProbeGrid], rows: dict, seeds: list[int]) -> list[str]:
    lines = []
    for name in PARTS:
        labels = sorted({lab for (p, lab, s) in rows if p == name and s in seeds})
        if not labels:
            continue
        fixed = []  # the best single grid exposure by truth (one exposure for the part)
        for s in seeds:
            g = grids[(name, s)]
            fixed.append(min(score(g, np.full(g.profiles, i)).rmse_um or np.inf
                             for i in range(len(g.exposures_ms))))
        lines += [f"### {name}", "",
                  f"Best single grid exposure by truth: {_fmt(fixed)} µm.", "",
                  "| run | points per captured frame | truth RMSE (µm) | oracle at its points "
                  "(µm) | run - oracle (µm) | oracle lagged one profile (µm, points) "
                  "| run - lagged (µm) |",
                  "| --- | --- | --- | --- | --- | --- | --- |"]
        for lab in labels:
            ppf, rmse, orc, lag, lag_ppf = [], [], [], [], []
            for s in seeds:
                r = rows.get((name, lab, s))
                if r is None:
                    break
                g = grids[(name, s)]
                c = at_points(frontier(g), float(r["points_per_frame"]))
                if c is None:
                    break
                late = lagged(g, c)
                ppf.append(float(r["points_per_frame"]))
                rmse.append(1000 * float(r["truth_rmse_mm"]))
                orc.append(c.rmse_um)
                lag.append(late.rmse_um)
                lag_ppf.append(late.points_per_frame)
            if len(rmse) != len(seeds):
                lines.append(f"| {lab} | {_fmt(ppf) if ppf else '-'} | - | above the oracle's "
                             "most points | - | - | - |")
                continue
            lines.append(f"| {lab} | {_fmt(ppf)} | {_fmt(rmse)} | {_fmt(orc)} | "
                         f"{_diff(rmse, orc)} | {_fmt(lag)} ({np.mean(lag_ppf):.0f}) | "
                         f"{_diff(rmse, lag)} |")
        lines.append("")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--step-mm", type=float, default=0.5)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--study", type=Path, default=Path("docs/study23"))
    ap.add_argument("--out", type=Path, default=None, help="write the tables here too")
    ap.add_argument("--grids", type=Path, default=None,
                    help="an .npz of the probe grids: read if it exists, else written")
    a = ap.parse_args()
    grids: dict[tuple[str, int], ProbeGrid] = {}
    if a.grids is not None and a.grids.exists():
        z = np.load(a.grids)
        for key in {k.rsplit("/", 1)[0] for k in z.files}:
            name, seed = key.split("@")
            grids[(name, int(seed))] = ProbeGrid(z[f"{key}/t"], z[f"{key}/n"], z[f"{key}/s"])
    tasks = [(p, s, a.step_mm) for p in PARTS for s in a.seeds if (p, s) not in grids]
    with ProcessPoolExecutor(a.workers) as pool:
        for name, seed, g in pool.map(probe, tasks):
            grids[(name, seed)] = g
            print(f"probed {name} seed {seed}", flush=True)
    if a.grids is not None:
        np.savez_compressed(a.grids, **{f"{p}@{s}/{k}": v for (p, s), g in grids.items()
                                        for k, v in (("t", g.exposures_ms), ("n", g.counts),
                                                     ("s", g.sse_um2))})
    text = "\n".join(tables(grids, label_rows(a.study), a.seeds))
    print(text)
    if a.out is not None:
        a.out.write_text(text + "\n")
        (a.out.with_suffix(".json")).write_text(json.dumps(
            {"grid_ms": GRID_MS, "seeds": a.seeds, "step_mm": a.step_mm}, indent=1))


if __name__ == "__main__":
    main()
