"""`stripescan setpoint`: measure this sensor's favourite stripe width on a part."""

from __future__ import annotations

import argparse
import math
from dataclasses import asdict

from stripescan.commands import UsageError, add_rig_option, emit, rigs_of
from stripescan.parts import PartError, load_part


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--part", required=True, help="sample part name or manifest path")
    p.add_argument("--stage-mm", type=float, nargs="+", default=None,
                   help="profiles to sweep, stage positions (default: 30%%, 50%% and 70%% "
                        "of the scan range)")
    p.add_argument("--frames", type=int, default=4, help="frames per profile and width")
    p.add_argument("--seed", type=int, default=0, help="noise seed of the simulated rig")
    add_rig_option(p)


def run(args: argparse.Namespace) -> int:
    from stripescan.scan.setpoint import default_stages_mm, find_set_point

    try:
        part = load_part(args.part)
    except PartError as exc:
        raise UsageError(str(exc)) from exc
    if not 2 <= args.frames <= 50:
        raise UsageError(f"--frames must be within [2, 50], got {args.frames}")
    stages = args.stage_mm or default_stages_mm(part.scan_range_mm)
    bad = [s for s in stages if not (math.isfinite(s) and 0 <= s <= part.size_mm[1])]
    if bad:
        raise UsageError(f"--stage-mm {bad[0]} is not on the part ({part.name}: "
                         f"0..{part.size_mm[1]:g} mm)")
    try:
        study = find_set_point(rigs_of(args)(part, args.seed, None), stages,
                               frames=args.frames)
    except ValueError as exc:
        raise UsageError(f"{part.name}: {exc}") from exc
    lines = [f"{part.name}: centre-line smoothness against stripe width, "
             f"{len(study.stages_mm)} profiles x {study.frames} frames",
             "  ASW (px)  exposure (ms)  AVR (px)           RMSE (px)  saturated"]
    favourite = next(i for i, r in enumerate(study.rows) if round(r.asw_px, 1) == study.favourite_px)
    for i, r in enumerate(study.rows):
        mark = "  <- favourite" if i == favourite else ""
        lines.append(f"  {r.asw_px:7.1f}  {r.exposure_ms:13.3f}  {r.avr_px:.4f} +- {r.avr_se_px:.4f}"
                     f"  {r.rmse_px:9.4f}  {100 * r.saturated_fraction:8.0f}%{mark}")
    lo_b, hi_b = study.band_px
    lines.append(f"favourite width {study.favourite_px:g} px: scan with --target-px "
                 f"{study.favourite_px:g} --band-px {lo_b:g} {hi_b:g} (the paper's: 10, 8 12)")
    payload = {"part": part.name, **asdict(study)}
    emit(args, payload, "\n".join(lines))
    return 0
