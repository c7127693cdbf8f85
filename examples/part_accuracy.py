"""Each label's deviation from the geometry's nominals over a study's scans, from the
repeatability.csv of `stripescan study --job examples/jobs` (docs/results.md).

Per part, tool value and run label: the mean deviation from the job's nominal over the
seeds with its 95 % Student t interval (stripescan.experiments.stats.mean_interval), and
how many scans the value lay within its tolerance ("k/n"; a tool that gave no value
counts as out). Lengths in um, angles in deg, volumes in mm3.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path
from typing import Any

from stripescan.experiments.stats import mean_interval

HERE = Path(__file__).resolve().parent


def nominals(jobs: Path) -> dict[str, dict[str, tuple[float, float, float]]]:
    """Per part, ``{"tool.value": (nominal, lower, upper)}`` of its job file."""
    out: dict[str, dict[str, tuple[float, float, float]]] = {}
    for path in sorted(jobs.glob("*.json")):
        job = json.loads(path.read_text())
        values = out.setdefault(job["part"], {})
        for tool in job["tools"]:
            for key, want in tool.get("nominal", {}).items():
                lo, hi = tool["tolerance"][key]
                values[f"{tool['name']}.{key}"] = (float(want), float(lo), float(hi))
    return out


def _cell(values: list[float | None], want: float, lo: float, hi: float) -> str:
    found = [v - want for v in values if v is not None]
    inside = sum(1 for d in found if lo <= d <= hi)
    iv = mean_interval(found)
    if iv is None:
        return f"no value, 0/{len(values)}"
    half = "" if iv.half_width is None else f" ± {iv.half_width:.{_digits(iv.half_width)}f}"
    return f"{iv.mean:+.{_digits(abs(iv.mean))}f}{half}, {inside}/{len(values)}"


def _digits(x: float) -> int:
    return 1 if x >= 1 else 2 if x >= 0.1 else 3


def table(rows: list[dict[str, Any]], noms: dict[str, dict[str, tuple[float, float, float]]],
          ) -> str:
    """The markdown tables, a part each."""
    labels = list(dict.fromkeys(r["label"] for r in rows))
    lines: list[str] = []
    for part in dict.fromkeys(r["part"] for r in rows):
        mine = [r for r in rows if r["part"] == part]
        lines += [f"### {part}: deviation from the geometry, mean ± 95 % CI, in tolerance", "",
                  "| value | nominal | " + " | ".join(labels) + " |",
                  "| --- | --- |" + " --- |" * len(labels)]
        for key, (want, lo, hi) in noms.get(part, {}).items():
            scale = 1000.0 if key.endswith("_mm") else 1.0
            cells = []
            for lb in labels:
                got = [None if r.get(key, "") == "" else float(r[key]) * scale
                       for r in mine if r["label"] == lb]
                cells.append(_cell(got, want * scale, lo * scale, hi * scale))
            lines.append(f"| {key} | {want:g} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def main(study: Path, jobs: Path) -> str:
    with open(study / "repeatability.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    return table(rows, nominals(jobs))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study", type=Path, help="a study's --out folder (its repeatability.csv)")
    ap.add_argument("--jobs", type=Path, default=HERE / "jobs", help="the jobs' folder")
    args = ap.parse_args()
    print(main(args.study, args.jobs))
