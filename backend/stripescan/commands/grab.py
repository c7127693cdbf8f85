"""`stripescan grab`: one frame from a real camera to a PNG, with what the camera reports
(device id, sensor size, the exposure it read back, the frame's timestamp)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from stripescan.commands import UsageError, emit

CAMERAS = ("genicam",)
"""The cameras ``--rig`` may name (their settings: ``STRIPESCAN_GENICAM_*``)."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rig", choices=CAMERAS, default="genicam",
                   help="the camera: genicam (Aravis; STRIPESCAN_GENICAM_DEVICE, ...)")
    p.add_argument("--device", default=None,
                   help="the camera's device id (Aravis: Aravis-Fake-GV01, a serial or an IP "
                        "address); default: the settings', else the first found")
    p.add_argument("--exposure-ms", type=float, required=True, help="exposure time, ms")
    p.add_argument("--gain", type=float, default=None, help="gain (the camera's unit)")
    p.add_argument("--out", type=Path, required=True, help="output PNG")


def run(args: argparse.Namespace) -> int:
    import cv2
    from pydantic import ValidationError

    from stripescan.devices import DeviceError, device_config
    from stripescan.devices.factory import genicam_camera
    from stripescan.settings import Settings

    if not args.exposure_ms > 0:
        raise UsageError(f"--exposure-ms must be > 0, got {args.exposure_ms}")
    try:
        cfg = device_config(Settings())
    except ValidationError as exc:
        raise UsageError(f"settings: {exc.errors()[0]['msg']}") from exc
    if args.device:
        cfg = _with(cfg, genicam_device=args.device)
    if args.gain is not None:
        cfg = _with(cfg, genicam_gain=args.gain)
    try:
        camera = genicam_camera(cfg, None)
    except DeviceError as exc:
        raise UsageError(str(exc)) from None
    try:
        used_ms = camera.set_exposure_ms(args.exposure_ms)
        frame = camera.read_frame()
        report = camera.report()
        gain, increment_ms = camera.gain, camera.exposure_increment_ms
    except DeviceError as exc:
        raise UsageError(str(exc)) from None
    finally:
        camera.close()
    if not cv2.imwrite(str(args.out), frame.image):
        raise UsageError(f"--out {args.out}: cannot write a PNG there")
    rows, cols = frame.image.shape
    payload = {"device_id": camera.device_id, "model": camera.model,
               "sensor_px": list(camera.sensor_px), "frame_px": [cols, rows],
               "pixel_format": camera.pixel_format, "exposure_ms_set": args.exposure_ms,
               "exposure_ms": used_ms, "exposure_increment_ms": increment_ms,
               "gain": gain, "timestamp_s": frame.timestamp_s, "frame_id": frame.block_id,
               "out": str(args.out), "stream": report}
    emit(args, payload, f"{args.out}: {cols} x {rows} px from {camera.device_id} "
                        f"(sensor {camera.sensor_px[0]} x {camera.sensor_px[1]}), exposure "
                        f"{used_ms:.4g} ms, timestamp {frame.timestamp_s:.6f} s")
    return 0


def _with(cfg: Any, **changes: Any) -> Any:
    from dataclasses import replace

    return replace(cfg, **changes)
