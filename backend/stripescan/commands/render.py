"""`stripescan render`: one frame of a part to a PNG (and its simulated truth), or a
simulated calibration set (``--calibration-set OUT_DIR``)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np

from stripescan.commands import UsageError, add_rig_option, emit, rigs_of
from stripescan.devices import DeviceError, TruthSource
from stripescan.parts import PartError, load_part
from stripescan.sim.target import render_calibration_set


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--part", help="sample part name or manifest path")
    p.add_argument("--exposure-ms", type=float, help="exposure time, ms")
    p.add_argument("--stage-mm", type=float, default=None,
                   help="stage position (part y under the laser), mm; default: mid-scan")
    p.add_argument("--seed", type=int, default=0)
    add_rig_option(p, calibration=False)  # --calibration writes the rig's own here
    p.add_argument("--out", type=Path, help="output PNG")
    p.add_argument("--truth", type=Path, default=None, help="write the frame's ground truth JSON")
    p.add_argument("--calibration", type=Path, default=None,
                   help="write the sensor's calibration JSON")
    p.add_argument("--calibration-set", type=Path, default=None, metavar="OUT_DIR",
                   help="instead of one frame: chessboard views, laser on/off pairs, "
                        "manifest.json and truth.json of the simulated rig")
    p.add_argument("--board-views", type=int, default=12, help="with --calibration-set")
    p.add_argument("--laser-views", type=int, default=6, help="with --calibration-set (even)")


def _calibration_set(args: argparse.Namespace) -> int:
    """Render a calibration set of the simulated rig into ``--calibration-set``."""
    extra = [flag for flag, value in (("--part", args.part), ("--exposure-ms", args.exposure_ms),
                                      ("--out", args.out), ("--stage-mm", args.stage_mm))
             if value is not None]
    if extra:
        raise UsageError(f"--calibration-set renders its own views: drop {', '.join(extra)}")
    if args.rig != "simulated":
        raise UsageError(f"--calibration-set: renders the simulated rig only, not --rig {args.rig}")
    try:
        manifest = render_calibration_set(args.calibration_set, seed=args.seed,
                                          board_views=args.board_views,
                                          laser_views=args.laser_views)
    except (ValueError, OSError) as exc:
        raise UsageError(str(exc)) from exc
    views = len(json.loads(manifest.read_text())["views"])
    emit(args, {"manifest": str(manifest), "views": views},
         f"{manifest}: {views} views ({args.board_views} board, {args.laser_views} laser)")
    return 0


def run(args: argparse.Namespace) -> int:
    if args.calibration_set is not None:
        return _calibration_set(args)
    missing = [flag for flag, value in (("--part", args.part), ("--exposure-ms", args.exposure_ms),
                                        ("--out", args.out)) if value is None]
    if missing:
        raise UsageError(f"the following arguments are required: {', '.join(missing)}")
    try:
        part = load_part(args.part)
    except PartError as exc:
        raise UsageError(str(exc)) from exc
    if not np.isfinite(args.exposure_ms) or args.exposure_ms <= 0:
        raise UsageError(f"--exposure-ms must be a positive number, got {args.exposure_ms}")
    if args.out.suffix.lower() != ".png":
        raise UsageError(f"--out {args.out}: must end in .png")
    with rigs_of(args)(part, args.seed, None) as rig:
        truths = rig if isinstance(rig, TruthSource) else None
        if truths is None:
            raise UsageError(f"--rig {args.rig}: keeps no ground truth; render needs a "
                             "simulated rig")
        lo, hi = rig.camera.exposure_limits_ms
        if not lo <= args.exposure_ms <= hi:
            raise UsageError(f"--exposure-ms {args.exposure_ms} is outside the camera's limits "
                             f"[{lo}, {hi}] ms")
        stage = args.stage_mm if args.stage_mm is not None else sum(part.scan_range_mm) / 2
        try:
            frame = rig.capture(args.exposure_ms, stage)
        except DeviceError as exc:
            raise UsageError(str(exc)) from exc
        truth = truths.truth(frame)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(args.out), frame.image):
        raise UsageError(f"--out {args.out}: cannot write")
    summary = {"part": part.name, "exposure_ms": frame.exposure_ms, "stage_mm": frame.stage_mm,
               "out": str(args.out), "visible_columns": int(truth.visible.sum())}
    if args.truth is not None:
        payload = {
            **summary,
            "row": [None if not np.isfinite(v) else round(float(v), 6) for v in truth.row],
            "visible": truth.visible.tolist(),
            "reason": [truth.REASONS[r] for r in truth.reason],
            "point_part_mm": [None if not v else [round(float(c), 6) for c in p]
                              for v, p in zip(truth.visible, truth.point_part, strict=True)],
            "calibration": rig.calibration.to_dict(),
        }
        args.truth.write_text(json.dumps(payload) + "\n")
    if args.calibration is not None:
        rig.calibration.save(args.calibration)
    emit(args, summary, f"{args.out}: {part.name} at {frame.stage_mm:g} mm, "
         f"{frame.exposure_ms:g} ms, {summary['visible_columns']} lit columns")
    return 0
