"""`stripescan reprocess RUN_DIR`: a recorded run's kept frames through the pipeline again,
with other processing settings, into a new run folder."""

from __future__ import annotations

import argparse
from pathlib import Path

from stripescan.commands import UsageError, emit
from stripescan.parts import PartError
from stripescan.recording.replay import ReplayError, has_frames
from stripescan.scan import report
from stripescan.scan.reprocess import default_out_dir, reprocess_run, source_config
from stripescan.scan.turntable import is_rotary, reprocess_turn


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR",
                   help="a run folder that kept its frames (scan with keep_frames)")
    p.add_argument("--asw-method", choices=["bpnn", "gf"], default=None,
                   help="ASW by the BPNN or Gaussian fits (default: the run's)")
    p.add_argument("--centres", choices=["gravity", "steger"], default=None,
                   help="centre extraction (default: the run's)")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: RUN_DIR/reprocessed-<asw>-<centres>/)")


def run(args: argparse.Namespace) -> int:
    run_dir: Path = args.run_dir
    if not run_dir.is_dir():
        raise UsageError(f"{run_dir}: not a run folder (no such directory)")
    if is_rotary(run_dir):  # a turntable run (an import): scan.turntable
        return _reprocess_turn(args, run_dir)
    try:
        source = source_config(run_dir)
    except ReplayError as exc:
        raise UsageError(str(exc)) from None
    if not has_frames(run_dir):
        raise UsageError(f"{run_dir}: the run kept no frames (scan it with keep_frames)")
    asw = args.asw_method or source.asw_method
    centres = args.centres or source.centres
    out = args.out if args.out is not None else default_out_dir(run_dir, asw, centres)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")
    try:
        result = reprocess_run(run_dir, asw_method=asw, centres=centres, out_dir=out)
    except (ReplayError, PartError) as exc:
        raise UsageError(str(exc)) from None
    diff = result.metrics["reprocess"]["differences"]
    dz = diff["mean_abs_dz_mm"]
    text = (f"{out}: {result.status}, {len(result.records)} frames replayed ({asw}, {centres}), "
            f"{diff['points']} points (source {diff['points_source']}), "
            f"{'identical cloud' if diff['identical'] else 'cloud differs'}, "
            f"{diff['valid_changed']} frames changed validity, mean |dz| "
            f"{'-' if dz is None else f'{dz:.4f}'} mm over {diff['matched_points']} matched points")
    emit(args, report(result), text)
    return 0 if result.status != "failed" else 1


def _reprocess_turn(args: argparse.Namespace, run_dir: Path) -> int:
    """A turntable run's kept frames again (:func:`stripescan.scan.turntable.reprocess_turn`)."""
    if not has_frames(run_dir):
        raise UsageError(f"{run_dir}: the run kept no frames")
    try:
        turn = source_config(run_dir)
    except ReplayError as exc:
        raise UsageError(str(exc)) from None
    asw = args.asw_method or turn.asw_method
    centres = args.centres or turn.centres
    out = args.out if args.out is not None else default_out_dir(run_dir, asw, centres)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")
    try:
        done = reprocess_turn(run_dir, out_dir=out, centres=centres, asw_method=asw)
    except ReplayError as exc:
        raise UsageError(str(exc)) from None
    m = done.report["metrics"]
    emit(args, done.report, f"{out}: turn of {m['frames']} frames reprocessed ({asw}, {centres}), "
                            f"{m['points']} points (source "
                            f"{done.report['reprocess']['points_source']}), mesh of "
                            f"{m['surface_faces']} faces")
    return 0
