"""`stripescan import FORMAT FRAMES_DIR --config CONFIG --out RUN_DIR`: another scanner's
recorded turn into a run folder of our own format, processed (docs/real_scanners.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

from stripescan.commands import UsageError, emit
from stripescan.recording.imports import FORMATS, ImportFormatError
from stripescan.recording.replay import ReplayError
from stripescan.scan.turntable import import_turn

_CONFIG_HELP = {"fabscan": "FabScanPi's fabscan.config.json, with its calibration"}


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="format", metavar="FORMAT", required=True)
    for fmt in FORMATS:
        f = sub.add_parser(fmt, help=f"a {fmt} recording", description=f"import a {fmt} recording")
        f.add_argument("--json", action="store_true", help="print the result as JSON")
        f.add_argument("frames_dir", type=Path, metavar="FRAMES_DIR",
                       help="the folder of the scanner's laser frames")
        f.add_argument("--config", type=Path, required=True, help=_CONFIG_HELP.get(fmt, ""))
        f.add_argument("--out", type=Path, required=True,
                       help="the new run folder (must not exist, or be empty)")
        f.add_argument("--centres", choices=["gravity", "steger"], default="gravity",
                       help="centre extraction (default: gravity)")


def run(args: argparse.Namespace) -> int:
    if not args.config.is_file():
        raise UsageError(f"--config {args.config}: no such file")
    try:
        done = import_turn(args.format, args.frames_dir, args.config, args.out,
                           centres=args.centres)
    except (ImportFormatError, ReplayError) as exc:
        raise UsageError(str(exc)) from None
    r = done.report
    m = r["metrics"]
    share = m["centre_share"]
    text = (f"{args.out}: {m['frames']} frames imported ({r['import']['frames_found']} found, the "
            f"repeated last dropped), {m['points']} points, centres on "
            f"{'-' if share is None else f'{100 * share:.1f}'} % of the lit columns "
            f"(theta_w {m['theta_w_px']:.1f} px), mesh of {m['surface_faces']} faces"
            f"{', closed' if m['closed'] else ''}")
    emit(args, r, text)
    return 0
