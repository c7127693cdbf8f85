"""A run's files: calibration.json first, frames.csv (and the raw frames of a run that
keeps them) as it goes, cloud.ply every second, the rest at the end."""

from __future__ import annotations

import csv
import io
import os
import queue
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from stripescan import atomic
from stripescan.devices.protocols import Frame, Rig
from stripescan.geometry import final_surface, write_ply_mesh, write_ply_points
from stripescan.geometry.ply import PlyPointAppender
from stripescan.geometry.surface import Surface
from stripescan.recording.records import FrameRecord, ScanResult
from stripescan.recording.replay import CALIBRATION_NAME, FrameWriter

CLOUD_PROPERTIES: dict[str, npt.DTypeLike] = {
    "asw_px": np.float32, "exposure_ms": np.float32, "intensity": np.uint8, "frame": np.int32,
    "column": np.int32}
"""cloud.ply's per-point properties and their types (:class:`stripescan.scan.PointCloud`)."""


class _Writer:
    """One thread that does a run's file writes in the order they were asked for.

    The frame loop only queues work; the writes (and the fsyncs, which release the
    GIL) run beside it on the other core. The queue is bounded, so a slow disk slows
    the loop instead of filling memory. The first error a write raises is raised
    again by the next :meth:`submit` or by :meth:`close`; the work queued after it
    is dropped.
    """

    _STOP = object()

    def __init__(self, name: str, depth: int = 256) -> None:
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, name=name, daemon=True)
        self._thread.start()

    def submit(self, fn: Callable[..., None], *args: Any) -> None:
        self._raise()
        self._queue.put((fn, args))

    def drain(self) -> None:
        """Wait until everything queued so far is written (the thread goes on)."""
        self._queue.join()
        self._raise()

    def close(self) -> None:
        """Wait for everything queued; raise the first error a write raised."""
        if self._thread.is_alive():
            self._queue.put(self._STOP)
            self._thread.join()
        self._raise()

    def _raise(self) -> None:
        if self._error is not None:
            error, self._error = self._error, None
            raise error

    def _work(self) -> None:
        while (item := self._queue.get()) is not self._STOP:
            if self._error is None:
                fn, args = item
                try:
                    fn(*args)
                except BaseException as exc:  # raised again in the loop's thread
                    self._error = exc
            self._queue.task_done()


class Recorder:
    """Writes a run's files as it goes: frames.csv every frame, cloud.ply grown in
    place (:class:`~stripescan.geometry.ply.PlyPointAppender`) and made durable every
    ``cloud_every_s`` seconds, so a run's cost is linear in its points and a crash
    keeps what was flushed. cloud.ply appears with the run's first points (flushed at
    once), or empty at the end of a run that had none.

    With a ``rig``, the rig's calibration.json is written first; with
    ``keep_frames`` too, every frame goes to frames/ as it comes
    (:class:`~stripescan.recording.replay.FrameWriter`, flushed per frame like
    frames.csv).

    The writes run on a writer thread (:class:`_Writer`), in order: a write error
    (a full disk) is raised by the next :meth:`frame`, :meth:`points` or :meth:`close`.
    """

    def __init__(self, out_dir: Path, cloud_every_s: float = 1.0, *, rig: Rig | None = None,
                 keep_frames: bool = False) -> None:
        self.dir = out_dir
        out_dir.mkdir(parents=True, exist_ok=True)
        if rig is not None:
            write_json_atomic(out_dir / CALIBRATION_NAME, rig.calibration.to_dict())
        self._frames = FrameWriter(out_dir, rig) if rig is not None and keep_frames else None
        self._csv = open(out_dir / "frames.csv", "w", newline="", buffering=1)  # noqa: SIM115
        self._rows = csv.writer(self._csv)
        self._rows.writerow(FrameRecord.CSV_FIELDS)
        self._csv.flush()
        self._cloud: PlyPointAppender | None = None
        self._last_cloud = time.monotonic()
        self._every = cloud_every_s
        self._thread = _Writer(f"recorder {out_dir.name}")

    @property
    def frames_kept(self) -> int | None:
        """Raw frames kept so far (None: the run keeps none)."""
        return self._frames.count if self._frames is not None else None

    def frame(self, record: FrameRecord, image: Frame | None = None) -> None:
        """Queue the frame's row of frames.csv and, when frames are kept, its image."""
        if self._frames is not None and image is not None:
            self._thread.submit(self._write_image, record, image)
        self._thread.submit(self._write_row, record.csv_row())

    def points(self, points: npt.NDArray[np.float64],
               properties: dict[str, npt.NDArray[Any]]) -> None:
        """Queue a frame's points for cloud.ply (flushed when ``cloud_every_s`` has passed)."""
        if points.shape[0]:
            self._thread.submit(self._append, points, properties)

    def close(self) -> None:
        """Write what is queued, flush and close frames.csv, the frame index and cloud.ply."""
        try:
            self._thread.close()
        finally:
            if self._frames is not None:
                self._frames.close()
            self._csv.flush()
            os.fsync(self._csv.fileno())
            self._csv.close()
            (self._cloud or self._new_cloud(None, None)).close()

    def drain(self) -> None:
        """Wait until the files hold everything asked for so far (the run goes on)."""
        self._thread.drain()

    def abandon(self) -> None:
        """Close after a failure elsewhere: keep what can be written, raise nothing."""
        try:
            self.close()
        except (OSError, ValueError):
            pass

    def _write_image(self, record: FrameRecord, image: Frame) -> None:
        assert self._frames is not None
        self._frames.write(image, index=record.index, asw_px=record.asw_px,
                           valid=record.valid, effective_columns=record.effective_columns)

    def _write_row(self, row: list[Any]) -> None:
        self._rows.writerow(row)
        self._csv.flush()

    def _append(self, points: npt.NDArray[np.float64],
                properties: dict[str, npt.NDArray[Any]]) -> None:
        if self._cloud is None:
            self._cloud = self._new_cloud(points, properties)
            return
        self._cloud.append(points, properties)
        now = time.monotonic()
        if now - self._last_cloud >= self._every:
            self._last_cloud = now
            self._cloud.flush()

    def _new_cloud(self, points: npt.NDArray[np.float64] | None,
                   properties: dict[str, npt.NDArray[Any]] | None) -> PlyPointAppender:
        """cloud.ply with its first points (or none), made whole beside it and renamed
        into place: it never appears without them."""
        tmp = atomic.temp_path(self.dir / "cloud.ply")
        cloud = PlyPointAppender(tmp, CLOUD_PROPERTIES, points_dtype=np.float64)
        if points is not None:
            cloud.append(points, properties)
        cloud.flush()
        atomic.publish(tmp, self.dir / "cloud.ply")  # the open descriptor follows the file
        self._last_cloud = time.monotonic()
        return cloud


def write_json_atomic(path: Path, payload: Any) -> None:
    """Write JSON atomically (:func:`stripescan.atomic.write_json`), numpy values and
    paths as plain JSON."""
    atomic.write_json(path, payload, default=_json_default)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(type(obj).__name__)


def report(result: ScanResult) -> dict[str, Any]:
    """report.json of a run: the compare.json run fields plus the full metrics."""
    c = result.config
    m = result.metrics
    return {
        "part": c.part,
        "label": c.label,
        "mode": c.mode,
        "controller": c.controller if c.mode == "adaptive" else None,
        "exposure_ms": c.exposure_ms,
        "status": result.status,
        "error": result.error,
        "R_eff": m.get("R_eff"),
        "R_in": m.get("R_in"),
        "in_band_fraction": m.get("in_band_fraction"),
        "truth_rmse_mm": m.get("truth_rmse_mm"),
        "truth_bias_mm": m.get("truth_bias_mm"),
        "truth_p95_mm": m.get("truth_p95_mm"),
        "points": m.get("points"),
        "frames": m.get("frames"),
        "frames_per_profile": m.get("frames_per_profile"),
        "points_per_frame": m.get("points_per_frame"),
        "scan_time_s": m.get("scan_time_s"),
        "surface": m.get("surface"),
        "calibration": m.get("calibration", "rig"),
        "frames_kept": bool(c.keep_frames),
        "frames_kept_count": int(m.get("frames_kept") or 0),
        "config": {k: getattr(c, k) for k in c.__dataclass_fields__},
        "metrics": m,
    }


def write_outputs(result: ScanResult, out_dir: Path, *, surface: Surface | None = None,
                  binary: bool = True, points: bool = True, mesh: bool = True,
                  frames: bool = True) -> dict[str, Path]:
    """Write a run's cloud.ply, mesh.ply, frames.csv and report.json (always).

    Args:
        result: the run.
        out_dir: its folder.
        surface: the mesh to write (default: the run's; the final surface of its
            points when it has none).
        binary: binary PLY (else ASCII).
        points, mesh, frames: write cloud.ply, mesh.ply, frames.csv.

    Returns:
        The paths of the four files, by name.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {name: out_dir / name for name in ("cloud.ply", "mesh.ply", "report.json",
                                               "frames.csv")}
    if points:
        write_ply_points(paths["cloud.ply"], result.points, properties=result.point_props,
                         binary=binary)
    if mesh:
        _write_mesh(paths["mesh.ply"], result, surface, binary)
    if frames:
        _write_frames(paths["frames.csv"], result.records)
    write_json_atomic(paths["report.json"], report(result))
    return paths


def _write_mesh(path: Path, result: ScanResult, surface: Surface | None, binary: bool) -> None:
    surface = surface if surface is not None else result.surface
    if surface is None and len(result.points) >= 3 and result.metrics.get("surface") is None:
        surface = final_surface(result.points, result.point_props["frame"])
    if surface is not None:
        write_ply_mesh(path, surface.vertices, surface.faces, normals=surface.vertex_normals,
                       binary=binary)
    else:
        write_ply_mesh(path, np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), binary=binary)


def _write_frames(path: Path, records: list[FrameRecord]) -> None:
    """frames.csv, atomically."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(FrameRecord.CSV_FIELDS)
    for r in records:
        w.writerow(r.csv_row())
    atomic.write_text(path, buf.getvalue(), newline="")
