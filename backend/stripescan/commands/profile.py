"""``stripescan profile``: measure a sensor profile (docs/sensor_profile.md).

One source: ``--part P`` (a short exposure sweep through ``--rig``), ``--recording
RUN_DIR`` (a run folder's kept frames) or ``--images FILE...`` (widths as they are,
the laser in ``--channel``). ``--calibration F`` stores the profile into that
calibration.json's ``sensor_profile`` (the rest of the file as it was), ``--out F``
writes it alone; ``--json`` prints it as JSON.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from stripescan import atomic
from stripescan.commands import UsageError, add_rig_option, emit, rigs_of
from stripescan.imageio import CHANNELS, ImageReadError, read_stripe_image

if TYPE_CHECKING:
    from stripescan.geometry import SensorProfile


def add_arguments(p: argparse.ArgumentParser) -> None:
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--part", help="sweep the exposure on this part through --rig")
    source.add_argument("--recording", type=Path, metavar="RUN_DIR",
                        help="a run folder with kept frames (fixed exposure: widths as they are)")
    source.add_argument("--images", nargs="+", type=Path, metavar="FILE",
                        help="stripe image files of one camera (or folders of them), the "
                             "stripe across the columns")
    p.add_argument("--channel", choices=CHANNELS, default="red",
                   help="--images: the laser's colour channel (default red)")
    p.add_argument("--vertical", action="store_true", help="--images: the stripe runs down the rows")
    p.add_argument("--exposure-limits-ms", type=float, nargs=2, metavar=("LO", "HI"),
                   default=None, help="--images: the camera's exposure range, ms (default "
                                      "the simulated camera's)")
    p.add_argument("--exposures-ms", type=float, nargs="+", default=None, metavar="MS",
                   help="--images: each file's exposure, ms, where the files are one view at "
                        "two or more exposures (the offset at which gray is proportional to "
                        "exposure is fitted on them; without: -dark)")
    p.add_argument("--stage-mm", type=float, nargs="+", default=None,
                   help="--part: profiles to sweep (default 30%%, 50%% and 70%% of the scan range)")
    p.add_argument("--seed", type=int, default=0, help="noise seed of the simulated rig")
    p.add_argument("--calibration", type=Path, default=None, metavar="CALIBRATION_JSON",
                   help="store the profile into this calibration.json as sensor_profile")
    p.add_argument("--out", type=Path, default=None, help="write the profile alone to this JSON file")
    add_rig_option(p, calibration=False)


def run(args: argparse.Namespace) -> int:
    calibration = _read_calibration(args.calibration) if args.calibration else None
    if args.out is not None and not args.out.parent.is_dir():
        raise UsageError(f"--out {args.out}: no such folder {args.out.parent}")
    try:
        profile = _measure(args)
    except ValueError as exc:
        raise UsageError(f"profile: {exc}") from exc
    if calibration is not None:
        _check_size(calibration, profile, args.calibration)
        calibration["sensor_profile"] = profile.to_dict()
        _write_json(args.calibration, calibration)
    if args.out is not None:
        _write_json(args.out, profile.to_dict())
    emit(args, profile.to_dict(), _text(profile, args))
    return 0


def _measure(args: argparse.Namespace) -> SensorProfile:
    from stripescan.scan.sensorprofile import (
        profile_from_frames,
        profile_from_recording,
        profile_from_sweep,
    )

    if args.recording is not None:
        from stripescan.recording.replay import ReplayError

        try:
            return profile_from_recording(args.recording)
        except ReplayError as exc:
            raise UsageError(f"--recording {args.recording}: {exc}") from exc
    if args.images is not None:
        limits = args.exposure_limits_ms
        if limits is not None and not (all(map(math.isfinite, limits)) and 0 < limits[0] < limits[1]):
            raise UsageError(f"--exposure-limits-ms needs 0 < LO < HI, got {limits[0]:g} {limits[1]:g}")
        files = _image_files(args.images)
        images = [_read_image(f, args) for f in files]
        extra: dict[str, Any] = ({} if limits is None
                                 else {"exposure_limits_ms": (limits[0], limits[1])})
        if args.exposures_ms is not None:
            if len(args.exposures_ms) != len(files):
                raise UsageError(f"--exposures-ms: {len(args.exposures_ms)} exposures for "
                                 f"{len(files)} images")
            extra["exposures_ms"] = tuple(args.exposures_ms)
        return profile_from_frames(images, channel=args.channel,
                                   source=f"images: {len(images)} files", **extra)
    return profile_from_sweep(*_sweep_rig(args), source=f"sweep: {args.part}, rig {args.rig}")


def _sweep_rig(args: argparse.Namespace) -> tuple[Any, list[float]]:
    from stripescan.parts import PartError, load_part
    from stripescan.scan.setpoint import default_stages_mm

    try:
        part = load_part(args.part)
    except PartError as exc:
        raise UsageError(str(exc)) from exc
    stages = args.stage_mm or default_stages_mm(part.scan_range_mm)
    bad = [s for s in stages if not (math.isfinite(s) and 0 <= s <= part.size_mm[1])]
    if bad:
        raise UsageError(f"--stage-mm {bad[0]} is not on the part ({part.name}: "
                         f"0..{part.size_mm[1]:g} mm)")
    return rigs_of(args)(part, args.seed, None), stages


IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def _image_files(paths: list[Path]) -> list[Path]:
    """The files named, a folder's image files (by name) in its place."""
    files: list[Path] = []
    for path in paths:
        if path.is_dir():
            found = sorted(f for f in path.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES)
            if not found:
                raise UsageError(f"--images {path}: no image files in this folder")
            files.extend(found)
        else:
            files.append(path)
    return files


def _read_image(path: Path, args: argparse.Namespace) -> Any:
    try:
        return read_stripe_image(path, channel=args.channel, vertical=args.vertical)
    except ImageReadError as exc:
        raise UsageError(f"{path}: {exc}") from exc


def _read_calibration(path: Path) -> dict[str, Any]:
    """The calibration.json to store into, or UsageError with what is wrong with it."""
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise UsageError(f"--calibration {path}: no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UsageError(f"--calibration {path}: not a JSON file ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("camera"), dict):
        raise UsageError(f"--calibration {path}: not a calibration.json (no camera object)")
    return data


def _check_size(calibration: dict[str, Any], profile: SensorProfile, path: Path) -> None:
    camera = calibration["camera"]
    size = (camera.get("width"), camera.get("height"))
    if size != (profile.width_px, profile.height_px):
        raise UsageError(f"--calibration {path}: calibrated for {size[0]}x{size[1]} px, the "
                         f"profile's frames are {profile.width_px}x{profile.height_px} px")


def _write_json(path: Path, data: dict[str, Any]) -> None:
    """Write ``data`` as JSON atomically (:mod:`stripescan.atomic`)."""
    atomic.write_json(path, data, indent=2)


def _text(p: SensorProfile, args: argparse.Namespace) -> str:
    w5, w50, w95 = p.widths_px
    lines = [
        f"sensor profile ({p.source})",
        f"  sensor            {p.width_px} x {p.height_px} px, laser channel {p.laser_channel}",
        f"  dark, noise       {p.dark_dn:g} DN, {p.noise_dn:g} DN",
        f"  theta_g           {p.theta_g_dn:g} DN",
        f"  offset            {p.offset_dn:g} DN (gray + offset proportional to exposure)",
        f"  widths (GF)       {w5:g} / {w50:g} / {w95:g} px (5th / 50th / 95th percentile)",
        f"  theta_w, window   {p.theta_w_px:g} px, {p.width_window_px} px",
        f"  favourite, band   {p.favourite_px:g} px, {p.band_px[0]:g}..{p.band_px[1]:g} px",
        f"  exposure range    {p.exposure_limits_ms[0]:g}..{p.exposure_limits_ms[1]:g} ms",
    ]
    if args.calibration is not None:
        lines.append(f"stored in {args.calibration} (sensor_profile)")
    if args.out is not None:
        lines.append(f"written to {args.out}")
    return "\n".join(lines)
