"""`stripescan scan`: one headless run writing cloud.ply, mesh.ply, report.json, frames.csv."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from stripescan.commands import UsageError, add_rig_option, emit, rigs_of
from stripescan.control import CONTROLLERS, DEFAULT_BAND_PX, DEFAULT_TARGET_PX, ControlConfig
from stripescan.parts import PartError, load_part
from stripescan.scan import FrameEvent, ScanConfig, report, run_scan
from stripescan.stripe import THETA_W_PX


def add_scan_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--part", required=True, help="sample part name or manifest path")
    p.add_argument("--step-mm", type=float, default=None, help="profile spacing, mm")
    p.add_argument("--speed-mm-s", type=float, default=None,
                   help="continuous motion at this speed (frames at the camera rate)")
    p.add_argument("--start-mm", type=float, default=None)
    p.add_argument("--stop-mm", type=float, default=None)
    p.add_argument("--asw-method", choices=["bpnn", "gf"], default="bpnn")
    p.add_argument("--adapt-speed", action="store_true",
                   help="hold or slow the stage on invalid frames (profile spacing kept)")
    p.add_argument("--target-px", type=float, default=DEFAULT_TARGET_PX,
                   help="C_set, the ASW the control aims at, px (the paper's 10; "
                        "`stripescan setpoint` measures this sensor's)")
    p.add_argument("--band-px", type=float, nargs=2, default=DEFAULT_BAND_PX, metavar=("LO", "HI"),
                   help="ASW band of a valid frame, px (the paper's 8 12)")
    p.add_argument("--seed", type=int, default=0)
    add_rig_option(p)
    p.add_argument("--out", type=Path, required=True, help="output directory")


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_scan_options(p)
    p.add_argument("--mode", choices=["adaptive", "fixed", "multi_exposure"], default="adaptive")
    p.add_argument("--controller", choices=sorted(CONTROLLERS), default="linear",
                   help="adaptive runs: linear (paper eq. 13), secant, or intensity (the "
                        "auto-exposure baseline)")
    p.add_argument("--exposure-ms", type=float, default=2.0,
                   help="fixed exposure, the adaptive run's first exposure, or the centre of "
                        "a multi-exposure run's exposures, ms")
    p.add_argument("--exposures", type=int, default=3,
                   help="multi_exposure: frames (exposures) per profile, 2 to 5")
    p.add_argument("--exposure-ratio", type=float, default=4.0,
                   help="multi_exposure: factor between consecutive exposures (>= 1)")
    p.add_argument("--target-dn", type=float, default=220.0,
                   help="intensity controller: gray level of the median of the lit "
                        "column peaks, DN")
    p.add_argument("--out-of-band", choices=["retake", "drop"], default="retake",
                   help="adaptive runs under an ASW controller: retake an out-of-band profile "
                        "at the next exposure and keep its last take, flagged (no holes), or "
                        "drop it as the paper does")
    p.add_argument("--retakes", type=int, default=3,
                   help="the most retakes of one out-of-band profile, 0 to 10 (step mode)")
    p.add_argument("--ascii", action="store_true", help="write ASCII PLY instead of binary")
    p.add_argument("--centres", choices=["gravity", "steger"], default="gravity",
                   help="centre extraction of effective frames")
    p.add_argument("--keep-frames", action="store_true",
                   help="keep every raw frame (frames/ in --out) for `stripescan reprocess`")


def base_config(args: argparse.Namespace, **extra: Any) -> ScanConfig:
    """Validate the shared options and build a ScanConfig (UsageError on bad input)."""
    try:
        part = load_part(args.part)
    except PartError as exc:
        raise UsageError(str(exc)) from exc
    for name in ("step_mm", "speed_mm_s", "start_mm", "stop_mm"):
        v = getattr(args, name)
        if v is not None and not math.isfinite(v):
            raise UsageError(f"--{name.replace('_', '-')} must be a number, got {v}")
    if args.step_mm is not None and not 0.005 <= args.step_mm <= 10:
        raise UsageError(f"--step-mm must be within [0.005, 10] mm, got {args.step_mm}")
    if args.speed_mm_s is not None and not 0.1 <= args.speed_mm_s <= 100:
        raise UsageError(f"--speed-mm-s must be within [0.1, 100] mm/s, got {args.speed_mm_s}")
    lo, hi = args.band_px
    target = args.target_px
    if not all(math.isfinite(v) for v in (lo, hi, target)):
        raise UsageError(f"--target-px and --band-px must be numbers, got {target} and {lo} {hi}")
    floor = ControlConfig().prior_offset_px
    if not floor < lo < target < hi < THETA_W_PX:
        raise UsageError(f"need {floor:g} < --band-px LO < --target-px < --band-px HI < theta_w = "
                         f"{THETA_W_PX:g} px, got {lo:g} < {target:g} < {hi:g}")
    start = part.scan_range_mm[0] if args.start_mm is None else args.start_mm
    stop = part.scan_range_mm[1] if args.stop_mm is None else args.stop_mm
    if not 0 <= start < stop <= part.size_mm[1]:
        raise UsageError(f"scan range [{start}, {stop}] mm must lie within the part's "
                         f"0..{part.size_mm[1]:g} mm and start before it stops")
    return ScanConfig(part=args.part, step_mm=args.step_mm, speed_mm_s=args.speed_mm_s,
                      start_mm=args.start_mm, stop_mm=args.stop_mm, asw_method=args.asw_method,
                      adapt_speed=args.adapt_speed, seed=args.seed, target_px=target,
                      band_px=(lo, hi), **extra)


def _progress(stream: Any) -> Any:
    def show(event: FrameEvent) -> None:
        done = int(event.progress * 30)
        stream.write(f"\r[{'#' * done}{'.' * (30 - done)}] {100 * event.progress:5.1f}% "
                     f"frame {event.record.index + 1}, {event.total_points} points")
        stream.flush()
    return show


def _check_baseline_options(args: argparse.Namespace) -> None:
    """--exposures, --retakes, --exposure-ratio and --target-dn within their ranges
    (UsageError)."""
    if not 2 <= args.exposures <= 5:
        raise UsageError(f"--exposures must be 2 to 5, got {args.exposures}")
    if not 0 <= args.retakes <= 10:
        raise UsageError(f"--retakes must be 0 to 10, got {args.retakes}")
    if not (math.isfinite(args.exposure_ratio) and 1 <= args.exposure_ratio <= 100):
        raise UsageError(f"--exposure-ratio must be within [1, 100], got {args.exposure_ratio}")
    cc = ControlConfig()
    if not (math.isfinite(args.target_dn)
            and cc.spot_threshold_dn < args.target_dn < cc.saturation_dn):
        raise UsageError(f"--target-dn must lie strictly between {cc.spot_threshold_dn:g} and "
                         f"{cc.saturation_dn:g} DN, got {args.target_dn}")


def run(args: argparse.Namespace) -> int:
    if not math.isfinite(args.exposure_ms) or not 0.05 <= args.exposure_ms <= 50:
        raise UsageError(f"--exposure-ms must be within the camera's [0.05, 50] ms, "
                         f"got {args.exposure_ms}")
    _check_baseline_options(args)
    config = base_config(args, mode=args.mode, controller=args.controller,
                         exposure_ms=args.exposure_ms, centres=args.centres,
                         exposures=args.exposures, exposure_ratio=args.exposure_ratio,
                         target_dn=args.target_dn, out_of_band=args.out_of_band,
                         retakes=args.retakes, keep_frames=args.keep_frames)
    if args.out.exists() and not args.out.is_dir():
        raise UsageError(f"--out {args.out}: exists and is not a directory")
    tty = sys.stderr.isatty() and not args.json
    result = run_scan(config, out_dir=args.out, rig_factory=rigs_of(args),
                      on_frame=_progress(sys.stderr) if tty else None)
    if tty:
        sys.stderr.write("\n")
    if args.ascii:
        from stripescan.scan import write_outputs

        write_outputs(result, args.out, binary=False)
    rep = report(result)
    m = result.metrics
    text = (f"{args.out}: {result.status}, {m['frames']} frames, {m['points']} points, "
            f"R_eff {100 * m['R_eff']:.1f}%, R_in {100 * m['R_in']:.1f}%, "
            f"in band {100 * m['in_band_fraction']:.1f}%, truth RMSE "
            f"{m['truth_rmse_mm'] if m['truth_rmse_mm'] is None else round(m['truth_rmse_mm'], 4)} mm")
    emit(args, rep, text)
    return 0 if result.status != "failed" else 1
