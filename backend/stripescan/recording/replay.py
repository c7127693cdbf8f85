"""Record and replay: a run's raw frames on disk, and a rig that plays them back.

A run that keeps its frames (``ScanConfig.keep_frames``) has, in its folder::

    calibration.json        the rig's calibration (every run writes it)
    frames/rig.json         the recording camera and stage: resolution, exposure
                            limits, frame rate, stage limits and speed
    frames/index.csv        one row per frame, in capture order (INDEX_FIELDS)
    frames/000000.png ...   each frame as captured: 8-bit gray, lossless PNG

index.csv holds the floats at full precision (``repr``), unlike the run's
frames.csv (rounded for people): a replayed frame carries exactly the exposure,
stage position and timestamp it was taken with, so reprocessing it with the same
settings reproduces the run's points bit for bit. A row is appended (and flushed)
only after its PNG is written whole: a killed run leaves an index whose every row
names a complete image.

:class:`ReplayRig` implements :class:`~stripescan.devices.protocols.Rig` over such
a folder.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from stripescan.devices.protocols import DeviceError, Frame, Rig, RigLifecycle
from stripescan.geometry.calibration import Calibration
from stripescan.imageheader import HeaderError, check_image

FRAMES_DIR = "frames"
INDEX_NAME = "index.csv"
RIG_NAME = "rig.json"
CALIBRATION_NAME = "calibration.json"
INDEX_FIELDS = ("index", "file", "exposure_ms", "stage_mm", "timestamp_s", "asw_px", "valid",
                "effective_columns")
"""The columns of frames/index.csv: the frame's number in the run, its PNG (relative to
frames/), the exposure (ms), stage position (mm) and rig-clock time (s) it was taken at,
and what the run's pipeline measured on it (ASW px, empty when none; whether it
was valid, its ASW in the band, 0/1 (before issue 15: whether its centres became
points); columns with a centre)."""

PNG_PARAMS = (cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_STRATEGY,
              cv2.IMWRITE_PNG_STRATEGY_RLE, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE)
"""How kept PNGs are written (lossless whatever the settings): zlib level 1, run-length
strategy, no row filter. libpng's adaptive row filters, not zlib, are what cost: with
them a 1280x960 frame takes ~100 ms, without ~10-20 ms, and a dark stripe image
still shrinks ~150x (docs/benchmarks.md, "Keeping raw frames")."""

_EPS = 1e-9


class ReplayError(ValueError):
    """A run folder cannot be replayed (no frames kept, a broken index or image)."""


@dataclass(frozen=True)
class RecordedFrame:
    """One row of frames/index.csv.

    Attributes:
        index: frame number in the recorded run, from 0.
        file: the PNG's name inside frames/.
        exposure_ms: the exposure it was taken with, ms.
        stage_mm: the stage position at the middle of its exposure, mm.
        timestamp_s: its capture time on the recording rig's clock, s.
        asw_px: the ASW the run measured on it, px (None: none).
        valid: its ASW was in the recorded run's band (a valid frame).
        effective_columns: columns with a centre in the recorded run.
    """

    index: int
    file: str
    exposure_ms: float
    stage_mm: float
    timestamp_s: float
    asw_px: float | None
    valid: bool
    effective_columns: int


class FrameWriter:
    """Keeps a run's raw frames as they come (module doc).

    Args:
        run_dir: the run's folder (frames/ is made in it).
        rig: the recording rig (its camera and stage go to frames/rig.json).
    """

    def __init__(self, run_dir: Path, rig: Rig) -> None:
        self.dir = run_dir / FRAMES_DIR
        self.dir.mkdir(parents=True, exist_ok=True)
        (self.dir / RIG_NAME).write_text(json.dumps(rig_description(rig), indent=2) + "\n")
        self._csv = open(self.dir / INDEX_NAME, "w", newline="", buffering=1)  # noqa: SIM115
        self._writer = csv.writer(self._csv)
        self._writer.writerow(INDEX_FIELDS)
        self._csv.flush()
        self.count = 0

    def write(self, frame: Frame, *, index: int, asw_px: float | None, valid: bool,
              effective_columns: int) -> None:
        """Write the frame's PNG, then its index row (flushed).

        Raises:
            OSError: the image could not be written.
        """
        name = f"{index:06d}.png"
        if not cv2.imwrite(str(self.dir / name), frame.image, list(PNG_PARAMS)):
            raise OSError(f"could not write {self.dir / name}")
        self._writer.writerow([index, name, repr(float(frame.exposure_ms)),
                               repr(float(frame.stage_mm)), repr(float(frame.timestamp_s)),
                               "" if asw_px is None else repr(float(asw_px)), int(valid),
                               int(effective_columns)])
        self._csv.flush()
        self.count += 1

    def close(self) -> None:
        """Flush and close the index."""
        if not self._csv.closed:
            self._csv.close()


def rig_description(rig: Rig) -> dict[str, Any]:
    """What frames/rig.json keeps of the recording rig's camera and stage."""
    cam, stage = rig.camera, rig.stage
    return {
        "resolution": list(cam.resolution),
        "exposure_limits_ms": list(cam.exposure_limits_ms),
        "frame_rate_hz": float(cam.frame_rate_hz),
        "stage_limits_mm": list(stage.limits_mm),
        "stage_max_speed_mm_s": float(stage.max_speed_mm_s),
    }


def has_frames(run_dir: Path) -> bool:
    """Whether a run folder kept its raw frames (frames/index.csv exists)."""
    return (run_dir / FRAMES_DIR / INDEX_NAME).is_file()


def read_index(run_dir: Path) -> list[RecordedFrame]:
    """The kept frames of a run folder, in recorded order.

    A last row without its newline (a run killed while writing it) is left out.

    Raises:
        ReplayError: no frames/index.csv, a wrong header or a row that does not parse.
    """
    path = run_dir / FRAMES_DIR / INDEX_NAME
    try:
        text = path.read_text()
    except OSError:
        raise ReplayError(f"{run_dir}: no kept frames ({FRAMES_DIR}/{INDEX_NAME} is missing; "
                          "scan with keep_frames)") from None
    lines = text.splitlines(keepends=True)
    if lines and not lines[-1].endswith("\n"):
        lines = lines[:-1]
    rows = list(csv.reader(lines))
    if not rows or tuple(rows[0]) != INDEX_FIELDS:
        raise ReplayError(f"{path}: not a frame index (header must be {','.join(INDEX_FIELDS)})")
    return [_parse_row(path, n, row) for n, row in enumerate(rows[1:], start=2)]


def _parse_row(path: Path, line: int, row: list[str]) -> RecordedFrame:
    try:
        cells = dict(zip(INDEX_FIELDS, row, strict=True))
        frame = RecordedFrame(
            index=int(cells["index"]), file=cells["file"],
            exposure_ms=float(cells["exposure_ms"]), stage_mm=float(cells["stage_mm"]),
            timestamp_s=float(cells["timestamp_s"]),
            asw_px=float(cells["asw_px"]) if cells["asw_px"] else None,
            valid=cells["valid"] == "1", effective_columns=int(cells["effective_columns"]))
    except ValueError as exc:
        raise ReplayError(f"{path}, line {line}: {exc}") from None
    if Path(frame.file).name != frame.file or not all(
            math.isfinite(v) for v in (frame.exposure_ms, frame.stage_mm, frame.timestamp_s)):
        raise ReplayError(f"{path}, line {line}: bad file name or a non-finite number")
    return frame


def read_frame_image(path: Path) -> npt.NDArray[np.uint8]:
    """A kept frame as the pipeline takes it: (H, W) uint8 gray (colour is converted,
    16-bit scaled down by 256).

    Raises:
        ReplayError: missing or undecodable image.
    """
    try:
        data = path.read_bytes()
    except OSError:
        raise ReplayError(f"{path}: missing or not a readable image") from None
    try:  # a recording may come from anywhere: its header checked before decoding
        check_image(data)
    except HeaderError as exc:
        raise ReplayError(f"{path}: missing or not a readable image ({exc})") from None
    try:
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error:
        image = None
    if image is None:
        raise ReplayError(f"{path}: missing or not a readable image")
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2GRAY if image.shape[2] == 4
                             else cv2.COLOR_BGR2GRAY)
    if image.dtype == np.uint16:
        image = (np.asarray(image, dtype=np.uint16) // 256).astype(np.uint8)
    return np.ascontiguousarray(image, dtype=np.uint8)


class ReplayCamera:
    """The recording camera, as frames/rig.json (or the frames) describe it."""

    def __init__(self, resolution: tuple[int, int], exposure_limits_ms: tuple[float, float],
                 frame_rate_hz: float) -> None:
        self._resolution = resolution
        self._limits = exposure_limits_ms
        self._rate = frame_rate_hz

    @property
    def resolution(self) -> tuple[int, int]:
        return self._resolution

    @property
    def exposure_limits_ms(self) -> tuple[float, float]:
        return self._limits

    @property
    def frame_rate_hz(self) -> float:
        return self._rate


class ReplayStage:
    """A stage that goes wherever a frame was recorded: limits are the recorded range."""

    def __init__(self, limits_mm: tuple[float, float], max_speed_mm_s: float,
                 tolerance_mm: float) -> None:
        self._limits = limits_mm
        self._max_speed = max_speed_mm_s
        self._tolerance = tolerance_mm
        self._position = limits_mm[0]

    @property
    def position_mm(self) -> float:
        return self._position

    @property
    def limits_mm(self) -> tuple[float, float]:
        return self._limits

    @property
    def max_speed_mm_s(self) -> float:
        return self._max_speed

    def move_to(self, position_mm: float) -> float:
        lo, hi = self._limits
        tol = self._tolerance + _EPS
        if not lo - tol <= position_mm <= hi + tol:
            raise DeviceError(f"replay: {position_mm:.3f} mm is outside the recorded range "
                              f"[{lo:g}, {hi:g}] mm")
        travelled = abs(position_mm - self._position)
        self._position = float(position_mm)
        return travelled


def recorded_step_mm(positions_mm: npt.ArrayLike) -> float:
    """The typical spacing of recorded stage positions: the median gap between distinct
    positions (rounded to 1 nm), mm; 0 for fewer than two positions."""
    unique = np.unique(np.round(np.asarray(positions_mm, dtype=np.float64), 6))
    gaps = np.diff(unique)
    return float(np.median(gaps)) if gaps.size else 0.0


class ReplayRig(RigLifecycle):
    """A recorded run folder played back as a rig (the Rig protocol).

    :meth:`capture` answers with the recorded frame nearest to the asked stage
    position (within ``tolerance_mm``, by default half the recorded step) and, among
    those, nearest to the asked exposure (then the earliest). The frame carries its
    RECORDED exposure, stage position and timestamp, so the pipeline sees what was
    taken; requests that could not be answered exactly are counted in
    :attr:`replay_log`. :meth:`recorded` plays every frame in recorded order.

    Args:
        run_dir: a run folder with kept frames (module doc).
        calibration: the calibration to triangulate with (None: the run's own
            calibration.json).
        tolerance_mm: how far from an asked position a recorded frame may be, mm.

    Raises:
        ReplayError: no kept frames, a broken index, no calibration.
    """

    kind = "replay"

    def __init__(self, run_dir: Path, calibration: Calibration | None = None, *,
                 tolerance_mm: float | None = None) -> None:
        self.dir = Path(run_dir)
        self.frames = read_index(self.dir)
        if not self.frames:
            raise ReplayError(f"{self.dir}: the run kept no frames (its frame index is empty)")
        self._calibration = calibration if calibration is not None else run_calibration(self.dir)
        # what the recording triangulated with, when it was not its rig's own (a report
        # names it); a calibration given here is the caller's to name
        self.calibration_used = recorded_calibration(self.dir) if calibration is None else None
        rig = _rig_json(self.dir)
        self._stage_mm = np.array([f.stage_mm for f in self.frames])
        self._exposure_ms = np.array([f.exposure_ms for f in self.frames])
        self.tolerance_mm = (recorded_step_mm(self._stage_mm) / 2 if tolerance_mm is None
                             else float(tolerance_mm))
        cal = self._calibration
        times = np.diff([f.timestamp_s for f in self.frames])
        rate = 1.0 / float(np.median(times)) if times.size and np.median(times) > 0 else 50.0
        self._camera = ReplayCamera(
            tuple(rig.get("resolution", (cal.height, cal.width))),  # type: ignore[arg-type]
            tuple(rig.get("exposure_limits_ms", (self._exposure_ms.min(),  # type: ignore[arg-type]
                                                 self._exposure_ms.max()))),
            float(rig.get("frame_rate_hz", rate)))
        self._stage = ReplayStage((float(self._stage_mm.min()), float(self._stage_mm.max())),
                                  float(rig.get("stage_max_speed_mm_s", 100.0)),
                                  self.tolerance_mm)
        self._count = 0
        self._requests = 0
        self._inexact = 0
        self._max_exposure_diff_ms = 0.0
        self._max_stage_diff_mm = 0.0

    @property
    def calibration(self) -> Calibration:
        return self._calibration

    @property
    def camera(self) -> ReplayCamera:
        return self._camera

    @property
    def stage(self) -> ReplayStage:
        return self._stage

    def nearest(self, exposure_ms: float, stage_mm: float) -> RecordedFrame:
        """The recorded frame that answers a request (class doc).

        Raises:
            DeviceError: no recorded frame within ``tolerance_mm`` of ``stage_mm``.
        """
        d_stage = np.abs(self._stage_mm - stage_mm)
        near = np.flatnonzero(d_stage <= self.tolerance_mm + _EPS)
        if not near.size:
            raise DeviceError(f"replay: no recorded frame within {self.tolerance_mm:g} mm of "
                              f"{stage_mm:.6g} mm")
        d_exposure = np.abs(self._exposure_ms[near] - exposure_ms)
        best = near[np.lexsort((near, d_stage[near], d_exposure))[0]]
        return self.frames[int(best)]

    def capture(self, exposure_ms: float, stage_mm: float | None = None) -> Frame:
        """The recorded frame nearest to the request (class doc), with its recorded
        exposure, position and time.

        Raises:
            DeviceError: no frame near the position, outside the recorded range, or an
                unreadable image.
        """
        if stage_mm is not None:
            self._stage.move_to(stage_mm)
        position = self._stage.position_mm
        rec = self.nearest(exposure_ms, position)
        d_exposure = abs(rec.exposure_ms - exposure_ms)
        d_stage = abs(rec.stage_mm - position)
        self._requests += 1
        self._inexact += int(d_exposure > _EPS or d_stage > _EPS)
        self._max_exposure_diff_ms = max(self._max_exposure_diff_ms, d_exposure)
        self._max_stage_diff_mm = max(self._max_stage_diff_mm, d_stage)
        return self._frame(rec)

    def recorded(self) -> Iterator[Frame]:
        """Every recorded frame, in recorded order, as it was taken (not counted as
        requests).

        Raises:
            DeviceError: an image that cannot be read (when its turn comes).
        """
        for rec in self.frames:
            yield self._frame(rec)

    @property
    def replay_log(self) -> dict[str, Any]:
        """What :meth:`capture` could not answer exactly: requests, how many got a frame
        of another exposure or position, and the largest differences."""
        return {
            "source": str(self.dir),
            "requests": self._requests,
            "answered_with_nearest": self._inexact,
            "max_exposure_diff_ms": self._max_exposure_diff_ms,
            "max_stage_diff_mm": self._max_stage_diff_mm,
            "tolerance_mm": self.tolerance_mm,
        }

    def _frame(self, rec: RecordedFrame) -> Frame:
        try:
            image = read_frame_image(self.dir / FRAMES_DIR / rec.file)
        except ReplayError as exc:
            raise DeviceError(f"replay: {exc}") from None
        if image.shape != tuple(self._camera.resolution):
            raise DeviceError(f"replay: {rec.file} is {image.shape[1]}x{image.shape[0]} px, the "
                              f"recording camera {self._camera.resolution[1]}x"
                              f"{self._camera.resolution[0]}")
        frame = Frame(image=image, exposure_ms=rec.exposure_ms, stage_mm=rec.stage_mm,
                      timestamp_s=rec.timestamp_s, index=self._count)
        self._count += 1
        return frame


def run_calibration(run_dir: Path) -> Calibration:
    """The calibration a run folder recorded (its calibration.json).

    Raises:
        ReplayError: missing or unreadable.
    """
    path = run_dir / CALIBRATION_NAME
    try:
        return Calibration.load(path)
    except FileNotFoundError:
        raise ReplayError(f"{run_dir}: no {CALIBRATION_NAME} (pass the calibration to "
                          "replay with)") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ReplayError(f"{path}: not a calibration ({exc})") from None


def _rig_json(run_dir: Path) -> dict[str, Any]:
    """frames/rig.json, or {} when missing or unreadable (then the frames describe it)."""
    try:
        data = json.loads((run_dir / FRAMES_DIR / RIG_NAME).read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def recorded_part(run_dir: Path) -> str | None:
    """The part a run folder recorded (its report.json's config), None when unknown."""
    try:
        data = json.loads((run_dir / "report.json").read_text())
        part = data["config"]["part"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return part if isinstance(part, str) else None


def recorded_calibration(run_dir: Path) -> Any:
    """How a run folder's report.json names the calibration it used (None: the rig's
    own, or unknown)."""
    try:
        used = json.loads((run_dir / "report.json").read_text()).get("calibration")
    except (OSError, ValueError, AttributeError):
        return None
    return None if used in (None, "rig") else used
