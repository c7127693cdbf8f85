"""``stripescan calibrate MANIFEST.json --out calibration.json``: calibrate from images.

The manifest lists chessboard views (and laser-on / laser-off pairs, stage
positions); see docs/calibration.md. On bad input (a missing or corrupt image,
no board found, too few or parallel views, a laser plane above the sigma
limit) it exits 2 with one line and writes nothing.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from stripescan.commands import UsageError, emit


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("manifest", metavar="MANIFEST.json", help="the calibration manifest")
    parser.add_argument("--out", metavar="calibration.json", required=True,
                        help="where to write the calibration (written only on success)")
    parser.add_argument("--max-plane-sigma-mm", type=float, default=None,
                        help="largest accepted laser-plane residual sigma, mm (default 0.5)")


def summary(result: object) -> str:
    """A few lines for a person: errors, intrinsics, plane, views used and dropped."""
    from stripescan.calibrate import CalibrationResult

    assert isinstance(result, CalibrationResult)
    K, std = result.K, result.std_intrinsics
    lines = [
        f"reprojection rms {result.rms_px:.3f} px over {result.views_used} of "
        f"{len(result.views)} views",
        f"fx {K[0, 0]:.2f} +- {std[0]:.2f}  fy {K[1, 1]:.2f} +- {std[1]:.2f}  "
        f"cx {K[0, 2]:.2f} +- {std[2]:.2f}  cy {K[1, 2]:.2f} +- {std[3]:.2f} px",
    ]
    if result.laser_plane_camera is None:
        lines.append("camera only (no laser views): no laser plane")
    else:
        n, d = result.laser_plane_camera
        lines.append(f"laser plane: normal ({n[0]:.5f}, {n[1]:.5f}, {n[2]:.5f}), "
                     f"d {d:.3f} mm, sigma {result.plane_sigma_mm:.4f} mm over "
                     f"{result.laser_points.shape[0]} points; stage top from the "
                     f"{result.stage_top}")
        lines.append("scan direction: " + ("not measured (no placement with two stage "
                                           "positions)" if result.scan_dir_camera is None
                                           else "measured"))
    lines += [f"dropped {v.image}: {v.reason}" for v in result.views if not v.used]
    lines += [f"laser line of {v.image} dropped: {v.laser_reason}" for v in result.views
              if v.laser_used is False]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from stripescan.calibrate import (
        CalibrationError,
        CalibrationLimits,
        run_calibration,
        write_calibration,
    )

    out = Path(args.out)
    if not out.parent.is_dir():
        raise UsageError(f"--out {args.out}: no such folder {out.parent}")
    limits = CalibrationLimits()
    if args.max_plane_sigma_mm is not None:
        if not args.max_plane_sigma_mm > 0:
            raise UsageError(f"--max-plane-sigma-mm must be > 0, got {args.max_plane_sigma_mm:g}")
        limits = CalibrationLimits(max_plane_sigma_mm=args.max_plane_sigma_mm)
    try:
        result = run_calibration(Path(args.manifest), limits=limits)
    except CalibrationError as exc:
        raise UsageError(str(exc)) from None
    try:
        write_calibration(result, out)
    except OSError as exc:
        raise UsageError(f"--out {args.out}: cannot write: {exc.strerror or exc}") from None
    emit(args, result.to_dict(), summary(result) + f"\nwrote {out}")
    return 0
