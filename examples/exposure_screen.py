"""Screening controller variants on the tuning seeds (never the study's seeds 0-4).

For each part and seed: Ta and Tb settled as the study settles them, then every
variant's adaptive run from sqrt(Ta Tb) at the study's spacing, in this process; a
variant is a registry controller with design constants changed (its run label's
controller swapped for the run). Prints, per part and seed, each variant's truth RMSE
(um), points per captured frame and saturated share, and its difference to intensity;
``--out`` writes the rows as CSV:

    .venv/bin/python examples/exposure_screen.py --seeds 200 201 --out screen.csv
"""

from __future__ import annotations

import argparse
import csv
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any

from stripescan.control import registry
from stripescan.control.clipshare import ClipShareController
from stripescan.control.controllers import ControlConfig, Controller
from stripescan.control.wellexposed import WellExposedController
from stripescan.experiments.compare import run_config
from stripescan.parts import load_part
from stripescan.recording.records import ScanConfig
from stripescan.scan.engine import run_scan
from stripescan.scan.settle import find_ta_tb
from stripescan.stripe import default_model

PARTS = ("mickey_mouse", "brown_convex", "pink_concave", "aluminum_stamped")
Factory = Callable[[ControlConfig], Controller]


def _we(**kw: Any) -> Factory:
    return lambda cfg: WellExposedController(cfg, **kw)


# Tried on seeds 200-201 and dropped (docs/control.md), with options of the controller
# that were removed again: an "accuracy" objective (the least predicted mean squared error
# among the scales keeping 99.5 % / 98 % of the most points) and moving to the centre of
# the near-optimal scales instead of the brightest (hold 1-5 %, deadband 2-3 %).
VARIANTS: tuple[tuple[str, str, Factory | None], ...] = (
    ("intensity", "intensity", None),
    ("clip_share", "clip_share", None),
    ("clip_share_raw", "clip_share", lambda cfg: ClipShareController(replace(cfg, offset_dn=0.0))),
    ("well_exposed", "well_exposed", None),
    ("well_exposed_hold5%", "well_exposed", _we(hold_gain=0.05)),
)
"""(name, the run label it runs as, its controller; None: the registry's own)."""


@contextmanager
def swapped(label: str, factory: Factory | None) -> Iterator[None]:
    """The registry's controller of ``label`` replaced by ``factory`` for the block."""
    if factory is None:
        yield
        return
    old = registry.CONTROLLERS[label]
    registry.CONTROLLERS[label] = factory
    try:
        yield
    finally:
        registry.CONTROLLERS[label] = old


def screen(parts: tuple[str, ...], seeds: tuple[int, ...], names: tuple[str, ...],
           step_mm: float) -> Iterator[dict[str, Any]]:
    model = default_model()
    base = ScanConfig(part="", step_mm=step_mm)
    for name in parts:
        part = load_part(name)
        for seed in seeds:
            ta, tb = find_ta_tb(part, seed=seed, target_px=base.target_px, band_px=base.band_px,
                                model=model)
            for variant, label, factory in VARIANTS:
                if variant not in names:
                    continue
                config = run_config(label, replace(base, part=name, seed=seed), ta, tb)
                with swapped(label, factory):
                    m = run_scan(config, part=part, model=model).metrics
                yield {"part": name, "seed": seed, "variant": variant,
                       "truth_rmse_um": 1000 * m["truth_rmse_mm"],
                       "points_per_frame": m["points_per_frame"],
                       "saturated_share": m.get("saturated_share")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[200, 201])
    ap.add_argument("--parts", nargs="+", default=list(PARTS))
    ap.add_argument("--variants", nargs="+", default=[v[0] for v in VARIANTS])
    ap.add_argument("--step-mm", type=float, default=0.5)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    if any(s in range(5) for s in args.seeds):
        ap.error("seeds 0-4 are the study's: screen on others")
    rows, ref = [], {}
    for row in screen(tuple(args.parts), tuple(args.seeds), tuple(args.variants), args.step_mm):
        rows.append(row)
        key = (row["part"], row["seed"])
        if row["variant"] == "intensity":
            ref[key] = row
        r0 = ref.get(key)
        diff = ("" if r0 is None else f"  - intensity {row['truth_rmse_um'] - r0['truth_rmse_um']:+.3f} um"
                f" / {row['points_per_frame'] - r0['points_per_frame']:+.1f}")
        print(f"{row['part']:16s} {row['seed']:4d} {row['variant']:18s} "
              f"{row['truth_rmse_um']:7.3f} um {row['points_per_frame']:7.1f} pts/frame "
              f"sat {row['saturated_share'] or 0:.3f}{diff}", flush=True)
    if args.out is not None and rows:
        with open(args.out, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)


if __name__ == "__main__":
    main()
