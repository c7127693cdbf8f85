"""FabScanPi recordings: a folder of laser frames and the scanner's fabscan.config.json.

What FabScanPi does with them (FabScanPi-Server, ``FSCamera``, ``FSImageProcessor``),
and what this module takes from it:

- **Frames** are ``<prefix>_NNN.jpg``, NNN = 000, 001, ... in capture order, one per
  turntable position; the last repeats the first at 360 degrees and is dropped, so
  frame i of N kept frames lies at ``i * 360 / N`` degrees.
- **Orientation**: a frame is decoded, transposed when ``camera.rotate``, mirrored
  left-right when ``camera.hflip``, top-bottom when ``camera.vflip``; the calibration's
  pixels are those of that decoded image, whose laser line runs down the rows. Our
  pipeline wants the line across the columns: the kept frame is the decoded image
  turned 90 degrees counter-clockwise (with rotate and hflip set, that is the JPEG
  as the sensor delivers it), and the camera matrix and distortion are turned with it
  (:func:`~stripescan.geometry.turntable.reoriented_camera`).
- **Laser half**: laser 0 is looked for in the right half of the decoded image only
  (the other half can show the other laser or reflections); the kept frame is black
  outside it.
- **Channel**: the laser's (``laser.color``; "R (RGB)" is the only one read here).
- **Calibration**: ``camera_matrix``, ``distortion_vector`` (OpenCV's), the laser
  plane ``laser_planes[0]`` (``normal . X_c = distance``, camera frame, mm) and the
  turntable ``platform_rotation`` / ``platform_translation``
  (:class:`~stripescan.geometry.turntable.Turntable`). FabScanPi itself triangulates
  without undistorting; our rays are undistorted (the calibration's own distortion).

The recording's exposure is unknown (FabScanPi keeps none): frames/index.csv records
0 ms; its timestamps are the frame numbers (s).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from stripescan.devices.protocols import Frame
from stripescan.geometry.calibration import Calibration
from stripescan.geometry.turntable import Turntable, reoriented_camera, turntable_calibration
from stripescan.imageio import ImageReadError, read_stripe_image
from stripescan.recording.imports.common import ImportedRecording, ImportFormatError, RecordingRig
from stripescan.recording.outputs import write_json_atomic
from stripescan.recording.replay import CALIBRATION_NAME, FRAMES_DIR, RIG_NAME, FrameWriter

FRAME_NAME = re.compile(r"^(?P<prefix>.*?)_?(?P<index>\d{3,})\.jpe?g$", re.IGNORECASE)
"""A FabScanPi laser frame's file name: ``<prefix>_NNN.jpg``."""

# The kept image from the decoded one: turned 90 degrees counter-clockwise, so a
# decoded pixel (u, v) is the kept pixel (col, row) = (v, W - 1 - u).
_KEPT_FROM_DECODED = np.array([[0.0, -1.0], [1.0, 0.0]])


@dataclass(frozen=True)
class FabScanSetup:
    """What fabscan.config.json says about the recording.

    Attributes:
        calibration: the rotary calibration in the kept image's pixels.
        turntable: the turntable in FabScanPi's camera frame.
        raw_size: (width, height) the frames must have, px (``camera.resolution``).
        rotate, hflip, vflip: the decoding (module doc).
        laser_rows: the kept rows of laser 0's half: [0, laser_rows).
        steps_per_turn: the turntable's motor steps in a turn.
        fabscan_calibration: the file's ``calibration`` block, as read.
    """

    calibration: Calibration
    turntable: Turntable
    raw_size: tuple[int, int]
    rotate: bool
    hflip: bool
    vflip: bool
    laser_rows: int
    steps_per_turn: int | None
    fabscan_calibration: dict[str, Any]


def _flag(section: dict[str, Any], name: str) -> bool:
    return str(section.get(name, "False")).strip().lower() == "true"


def _matrix(cal: dict[str, Any], name: str, shape: tuple[int, ...]) -> npt.NDArray[np.float64]:
    try:
        value = np.asarray(cal.get(name), dtype=np.float64)
    except (TypeError, ValueError):
        value = np.zeros(0)
    if value.shape != shape or not np.all(np.isfinite(value)):
        raise ImportFormatError(
            f"no calibration: calibration.{name} is missing or not {' x '.join(map(str, shape))} "
            "numbers (calibrate the scanner in FabScanPi first)")
    return value


def read_setup(config_path: Path, raw_size: tuple[int, int]) -> FabScanSetup:
    """The recording's setup from fabscan.config.json, for frames of ``raw_size``.

    Args:
        config_path: the scanner's fabscan.config.json.
        raw_size: (width, height) of the frames as stored, px.

    Raises:
        ImportFormatError: unreadable, no calibration, a laser colour other than red, or
            frames the camera matrix does not fit.
    """
    try:
        data = json.loads(Path(config_path).read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise ImportFormatError(f"{config_path}: cannot read ({exc})") from None
    except ValueError as exc:
        raise ImportFormatError(f"{config_path}: not JSON ({exc})") from None
    cal = data.get("calibration") if isinstance(data, dict) else None
    if not isinstance(cal, dict):
        raise ImportFormatError(f"{config_path}: no calibration (calibrate the scanner in "
                                "FabScanPi first)")
    camera = data.get("camera") or {}
    color = (data.get("laser") or {}).get("color", "R (RGB)")
    if color != "R (RGB)":
        raise ImportFormatError(f"{config_path}: laser.color {color!r} is not read; only "
                                "'R (RGB)' (the red channel)")
    K = _matrix(cal, "camera_matrix", (3, 3))
    dist = np.asarray(cal.get("distortion_vector") or [0.0] * 5, dtype=np.float64).ravel()
    planes = cal.get("laser_planes") or [{}]
    plane = planes[0] if isinstance(planes[0], dict) else {}
    normal = _matrix(plane, "normal", (3,))
    distance = _matrix(plane, "distance", ())
    if not float(np.linalg.norm(normal)) > 0 or not float(distance) != 0:
        raise ImportFormatError(f"{config_path}: no calibration: laser_planes[0] has no plane")
    rot, trans = _matrix(cal, "platform_rotation", (3, 3)), _matrix(cal, "platform_translation",
                                                                     (3,))
    turntable = Turntable(R_camera_turntable=tuple(_vec3(r) for r in rot),
                          t_camera_turntable_mm=_vec3(trans))
    rotate, hflip, vflip = (_flag(camera, k) for k in ("rotate", "hflip", "vflip"))
    _check_size(config_path, camera, raw_size, rotate, K)
    w_dec, h_dec = (raw_size[1], raw_size[0]) if rotate else raw_size
    A = _KEPT_FROM_DECODED
    b = np.array([w_dec - 1.0, 0.0])
    intrinsics, kept_dist, M = reoriented_camera(K[0, 0], K[1, 1], K[0, 2], K[1, 2], dist, A, b)
    calibration = turntable_calibration(
        intrinsics, kept_dist, width=h_dec, height=w_dec, laser_normal_c=normal,
        laser_d_mm=float(distance), turntable=turntable, M=M)
    steps = (data.get("turntable") or {}).get("steps")
    return FabScanSetup(calibration=calibration, turntable=turntable, raw_size=raw_size,
                        rotate=rotate, hflip=hflip, vflip=vflip,
                        laser_rows=w_dec - w_dec // 2,
                        steps_per_turn=int(steps) if isinstance(steps, int | float) else None,
                        fabscan_calibration=cal)


def _vec3(v: npt.NDArray[np.float64]) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _check_size(config_path: Path, camera: dict[str, Any], raw_size: tuple[int, int],
                rotate: bool, K: npt.NDArray[np.float64]) -> None:
    """Frames the camera matrix fits: the configured resolution, the principal point
    inside the decoded image."""
    res = camera.get("resolution") or {}
    want = (res.get("width"), res.get("height"))
    if all(isinstance(v, int) for v in want) and tuple(want) != tuple(raw_size):
        raise ImportFormatError(
            f"the frames are {raw_size[0]} x {raw_size[1]} px but {config_path.name}'s camera "
            f"is {want[0]} x {want[1]} px (camera.resolution): its camera matrix does not fit")
    w_dec, h_dec = (raw_size[1], raw_size[0]) if rotate else raw_size
    if not (0 < K[0, 2] < w_dec and 0 < K[1, 2] < h_dec):
        raise ImportFormatError(
            f"the frames ({raw_size[0]} x {raw_size[1]} px) do not fit the camera matrix: its "
            f"principal point ({K[0, 2]:g}, {K[1, 2]:g}) lies outside the decoded "
            f"{w_dec} x {h_dec} px image")


def frame_paths(frames_dir: Path) -> list[Path]:
    """The laser frames of a FabScanPi folder, in capture order (module doc).

    Raises:
        ImportFormatError: no such folder, no frames, numbers that do not run 0, 1, ...,
            or fewer than three frames (two positions and the repeated one).
    """
    if not frames_dir.is_dir():
        raise ImportFormatError(f"{frames_dir}: no such folder")
    found = [(m, p) for p in frames_dir.iterdir()
             if p.is_file() and (m := FRAME_NAME.match(p.name))]
    if not found:
        raise ImportFormatError(f"{frames_dir}: no FabScanPi frames (<prefix>_NNN.jpg) in it")
    found.sort(key=lambda mp: int(mp[0]["index"]))
    numbers = [int(m["index"]) for m, _ in found]
    if numbers != list(range(len(numbers))):
        missing = sorted(set(range(max(numbers) + 1)) - set(numbers))
        what = f"frame {missing[0]:03d} is missing" if missing else "a frame number repeats"
        raise ImportFormatError(f"{frames_dir}: the frames must be numbered 000, 001, ...: {what}")
    if len(found) < 3:
        raise ImportFormatError(f"{frames_dir}: {len(found)} frames; a turn needs at least 3")
    return [p for _, p in found]


def read_frame(path: Path) -> npt.NDArray[np.uint8]:
    """A frame's red channel, as stored (H, W) uint8.

    Raises:
        ImportFormatError: not a readable, complete JPEG.
    """
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ImportFormatError(f"{path.name}: cannot read ({exc.strerror or exc})") from None
    if not data.rstrip(b"\x00").endswith(b"\xff\xd9") and data.startswith(b"\xff\xd8"):
        raise ImportFormatError(f"{path.name}: corrupt or truncated JPEG (no end-of-image marker)")
    try:
        return read_stripe_image(data, channel="red")
    except ImageReadError as exc:
        raise ImportFormatError(f"{path.name}: {exc}") from None


def kept_image(raw: npt.NDArray[np.uint8], setup: FabScanSetup) -> npt.NDArray[np.uint8]:
    """The frame the pipeline reads: decoded as FabScanPi does, turned 90 degrees
    counter-clockwise (laser line across the columns), black outside laser 0's half."""
    image = raw.T if setup.rotate else raw
    if setup.hflip:
        image = image[:, ::-1]
    if setup.vflip:
        image = image[::-1, :]
    kept = np.ascontiguousarray(np.rot90(image))
    kept[setup.laser_rows:, :] = 0
    return kept


def write_recording(frames_dir: Path, config_path: Path, run_dir: Path) -> ImportedRecording:
    """Check a FabScanPi recording whole and write it into ``run_dir`` (our format).

    ``run_dir`` is made (it must not exist); it is the caller's to remove when this
    raises. Frames are read one at a time: each is checked (complete JPEG, the first
    frame's size), turned, and kept as frames/NNNNNN.png with its angle as the stage
    position (degrees).

    Raises:
        ImportFormatError: any bad input (module doc; :func:`read_setup`,
            :func:`frame_paths`, :func:`read_frame`), or frames of mixed sizes.
    """
    paths = frame_paths(frames_dir)
    first = read_frame(paths[0])
    raw_size = (int(first.shape[1]), int(first.shape[0]))
    setup = read_setup(config_path, raw_size)
    kept = paths[:-1]  # the last frame repeats the first at 360 degrees
    n = len(kept)
    angles = tuple(i * 360.0 / n for i in range(n))
    run_dir.mkdir(parents=True)
    rig = RecordingRig(setup.calibration, (0.0, angles[-1]))
    cal = setup.calibration.to_dict()
    cal["turntable"] = {**setup.turntable.to_dict(), "profiles_per_turn": n,
                        "source": "fabscan", "fabscan_calibration": setup.fabscan_calibration}
    write_json_atomic(run_dir / CALIBRATION_NAME, cal)
    writer = FrameWriter(run_dir, rig)
    try:
        for i, (path, angle) in enumerate(zip(kept, angles, strict=True)):
            raw = first if i == 0 else read_frame(path)
            if raw.shape != first.shape:
                raise ImportFormatError(
                    f"{path.name} is {raw.shape[1]} x {raw.shape[0]} px, {paths[0].name} "
                    f"{first.shape[1]} x {first.shape[0]} px: the frames must share one size")
            writer.write(Frame(image=kept_image(raw, setup), exposure_ms=0.0, stage_mm=angle,
                               timestamp_s=float(i), index=i),
                         index=i, asw_px=None, valid=False, effective_columns=0)
        last = read_frame(paths[-1])
        if last.shape != first.shape:
            raise ImportFormatError(f"{paths[-1].name} is {last.shape[1]} x {last.shape[0]} px, "
                                    f"the others {first.shape[1]} x {first.shape[0]} px")
    finally:
        writer.close()
    _describe_rig(run_dir)
    details = {"format": "fabscan", "frames_dir": str(frames_dir), "config": str(config_path),
               "frame_size_px": list(raw_size), "rotate": setup.rotate, "hflip": setup.hflip,
               "vflip": setup.vflip, "laser": 0, "laser_rows": setup.laser_rows,
               "last_frame_dropped": paths[-1].name,
               "steps_per_frame": (setup.steps_per_turn / n if setup.steps_per_turn else None)}
    return ImportedRecording(run_dir=run_dir, source="fabscan", frames=n, frames_found=len(paths),
                             profiles_per_turn=n, angles_deg=angles,
                             calibration=setup.calibration, details=details)


def _describe_rig(run_dir: Path) -> None:
    """frames/rig.json says the stage is a turntable: positions are degrees."""
    path = run_dir / FRAMES_DIR / RIG_NAME
    rig = json.loads(path.read_text())
    rig.update({"motion": "rotary", "stage_unit": "deg", "source": "fabscan"})
    write_json_atomic(path, rig)
