"""`stripescan setpoint`: measure this sensor's favourite stripe width on a part."""

from __future__ import annotations

import argparse
import math
from dataclasses import asdict
from typing import TYPE_CHECKING

from stripescan.commands import UsageError, add_rig_option, emit, rigs_of
from stripescan.parts import PartError, load_part

if TYPE_CHECKING:
    from stripescan.scan.setpoint import SetPointStudy


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--part", required=True, help="sample part name or manifest path")
    p.add_argument("--method", choices=["paper", "smoothness"], default="paper",
                   help="paper: median GF width of the brightest unsaturated profiles over an "
                        "exposure sweep (sec. 6.2, the default); smoothness: the width whose "
                        "centre lines are smoothest (our extension)")
    p.add_argument("--stage-mm", type=float, nargs="+", default=None,
                   help="profiles to sweep, stage positions (default: 30%%, 50%% and 70%% "
                        "of the scan range)")
    p.add_argument("--frames", type=int, default=None,
                   help="frames per profile and sweep step (default: 2 paper, 4 smoothness)")
    p.add_argument("--seed", type=int, default=0, help="noise seed of the simulated rig")
    add_rig_option(p)


def run(args: argparse.Namespace) -> int:
    from stripescan.scan.setpoint import default_stages_mm, measure_set_point

    try:
        part = load_part(args.part)
    except PartError as exc:
        raise UsageError(str(exc)) from exc
    if args.frames is not None and not 2 <= args.frames <= 50:
        raise UsageError(f"--frames must be within [2, 50], got {args.frames}")
    stages = args.stage_mm or default_stages_mm(part.scan_range_mm)
    bad = [s for s in stages if not (math.isfinite(s) and 0 <= s <= part.size_mm[1])]
    if bad:
        raise UsageError(f"--stage-mm {bad[0]} is not on the part ({part.name}: "
                         f"0..{part.size_mm[1]:g} mm)")
    try:
        with rigs_of(args)(part, args.seed, None) as rig:
            study = measure_set_point(rig, stages, method=args.method, frames=args.frames)
    except ValueError as exc:
        raise UsageError(f"{part.name}: {exc}") from exc
    lines = _paper_lines(part.name, study) if study.method == "paper" else _smooth_lines(
        part.name, study)
    lo_b, hi_b = study.band_px
    lines.append(f"favourite width {study.favourite_px:g} px: scan with --target-px "
                 f"{study.favourite_px:g} --band-px {lo_b:g} {hi_b:g} (the paper's: 10, 8 12)")
    payload = {"part": part.name, **asdict(study)}
    emit(args, payload, "\n".join(lines))
    return 0


def _paper_lines(name: str, study: SetPointStudy) -> list[str]:
    """The paper method's sweep as text, one line per exposure."""
    lines = [f"{name}: GF width of the brightest unsaturated profiles (paper sec. 6.2), "
             f"{len(study.stages_mm)} profiles x {study.frames} frames; brightest: peak >= "
             f"{study.peak_threshold_dn:g} DN",
             "  exposure (ms)  columns  saturated  median width (px)  brightest"]
    for r in study.sweep:
        width = "-" if r.width_px is None else f"{r.width_px:.2f}"
        lines.append(f"  {r.exposure_ms:13.3f}  {r.effective_columns:7.1f}  "
                     f"{100 * r.saturated_fraction:8.0f}%  {width:>17s}  {r.brightest:9d}")
    return lines


def _smooth_lines(name: str, study: SetPointStudy) -> list[str]:
    """The smoothness sweep as text, one line per width, the favourite marked."""
    lines = [f"{name}: centre-line smoothness against stripe width, "
             f"{len(study.stages_mm)} profiles x {study.frames} frames",
             "  ASW (px)  exposure (ms)  AVR (px)           RMSE (px)  saturated"]
    favourite = next(i for i, r in enumerate(study.rows) if round(r.asw_px, 1) == study.favourite_px)
    for i, r in enumerate(study.rows):
        mark = "  <- favourite" if i == favourite else ""
        lines.append(f"  {r.asw_px:7.1f}  {r.exposure_ms:13.3f}  {r.avr_px:.4f} +- {r.avr_se_px:.4f}"
                     f"  {r.rmse_px:9.4f}  {100 * r.saturated_fraction:8.0f}%{mark}")
    return lines
