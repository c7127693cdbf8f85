"""The points-per-frame ceiling of the four sample parts against each study run.

A column gives at most one point per frame, and only where the simulator's truth has
a lit point the camera sees (:mod:`stripescan.experiments.ceiling`). The mean of that
count over a scan's profiles is the most points per captured frame any single-exposure
step-mode run can take; this prints it per part (seeds 0 and 1: the count is geometry,
the same on every seed) beside the points per captured frame of every label of the
given studies (mean over seeds ± half its 95 % interval) and the headroom left:

    .venv/bin/python examples/ppf_ceiling.py --step-mm 0.5 --study out/study_mickey ...
"""

from __future__ import annotations

import argparse
from pathlib import Path

from stripescan.devices.factory import simulated_rig
from stripescan.experiments.ceiling import Ceiling, points_ceiling
from stripescan.experiments.summary import read_csv, summarize
from stripescan.parts import load_part

PARTS = ("mickey_mouse", "brown_convex", "pink_concave", "aluminum_stamped")


def ceilings(step_mm: float, seeds: tuple[int, ...] = (0, 1)) -> dict[str, Ceiling]:
    """Each part's ceiling at ``step_mm`` (the same on every seed, else ValueError)."""
    out = {}
    for name in PARTS:
        part = load_part(name)
        found = {points_ceiling(part, simulated_rig(part, seed), step_mm) for seed in seeds}
        if len(found) != 1:
            raise ValueError(f"{name}: the ceiling differs between seeds: {found}")
        out[name] = found.pop()
    return out


def table(limits: dict[str, Ceiling], studies: list[Path]) -> list[str]:
    rows = [r for s in studies for r in read_csv(s / "study.csv")]
    labels = list(dict.fromkeys(r["label"] for r in rows))
    ppf = {(s.part, s.label): s.mean for s in summarize(rows, reference=labels[0] if labels
                                                        else "", metrics=("points_per_frame",))}
    lines = ["| part | profiles | ceiling: visible columns per profile (mean, sd, min-max) |"
             + "".join(f" {lab}: pts/frame, ceiling - it |" for lab in labels),
             "| --- | --- | --- |" + " --- |" * len(labels)]
    for name, c in limits.items():
        cells = []
        for lab in labels:
            m = ppf.get((name, lab))
            hw = m.half_width if m is not None else None
            cells.append("-" if m is None else
                         f"{m.mean:.2f} ± {hw or 0.0:.2f}, {c.mean - m.mean:+.2f}")
        lines.append(f"| {name} | {c.profiles} | {c.mean:.2f}, {c.std:.1f}, {c.low}-{c.high} |"
                     + "".join(f" {cell} |" for cell in cells))
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--step-mm", type=float, default=0.5)
    ap.add_argument("--study", type=Path, action="append", default=[],
                    help="a study's --out folder (study.csv); may repeat")
    args = ap.parse_args()
    print("\n".join(table(ceilings(args.step_mm), args.study)))


if __name__ == "__main__":
    main()
