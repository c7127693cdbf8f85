"""The scan loop of one run: stage, capture, ASW, control, centres, points.

Per frame (paper sec. 5 and 6.5): capture at the current exposure; the ASW at
the control's sampling interval decides whether the frame is an effective
image (ASW in the band: its centres become points) or an invalid one (used only
to set the next exposure). Fixed runs use every frame, as a traditional scan.

A frame that is no stripe image at all (a corrupted transfer: most of its pixels
lit) is recorded as invalid and counted (metric ``corrupt_frames``); it gives no
points and the controller does not see it, so the run goes on unharmed.
"""

from __future__ import annotations

import csv
import io
import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from stripescan.control import ControlConfig, Measurement, classify, make_controller
from stripescan.geometry import final_surface, triangulate, write_ply_mesh, write_ply_points
from stripescan.geometry.surface import Surface
from stripescan.hardware.devices import DeviceError, Rig
from stripescan.hardware.rig import SimulatedRig
from stripescan.parts import Part, load_part
from stripescan.scan.metrics import run_metrics
from stripescan.scan.records import FrameEvent, FrameRecord, ScanConfig, ScanResult
from stripescan.stripe import (
    THETA_G,
    WidthMethod,
    extract_centers,
    measure_asw,
    measure_wide_asw,
    smoothness,
)

FrameCallback = Callable[[FrameEvent], None]

MAX_LIT_FRACTION = 0.5
"""A stripe image has a dark background: a laser line lights a few % of its pixels
(under 4 % in every sample part at the longest exposure). A frame with more than
this fraction of its pixels at or above THETA_G is corrupt (random noise: ~73 %)."""


def measure_frame(image: npt.NDArray[np.uint8], exposure_ms: float, *, config: ControlConfig,
                  method: WidthMethod = "bpnn", interval: int = 10,
                  wide: bool = True) -> Measurement:
    """What the controller learns from one frame.

    The ASW at the sampling interval (BPNN by default), the share of the lit
    sampled columns whose peak is saturated, and, when ``wide`` and the
    controller would call the frame "bright" (its ASW above theta_w), the ASW on
    a window wide enough for the whole stripe
    (:func:`stripescan.stripe.measure_wide_asw`, a few ms). Pass
    ``wide=controller.uses_wide_asw``.
    """
    asw = measure_asw(image, method=method, interval=interval).asw
    peaks = image.max(axis=0)[::interval]
    lit = peaks >= THETA_G
    sat = float(np.mean(peaks[lit] >= 255)) if lit.any() else 0.0
    m = Measurement(asw_px=asw, exposure_ms=exposure_ms, saturated_fraction=sat)
    if wide and classify(m, config) == "bright":
        m = Measurement(asw_px=asw, exposure_ms=exposure_ms, saturated_fraction=sat,
                        wide_asw_px=measure_wide_asw(image, interval=interval).asw)
    return m


def is_corrupt(image: npt.NDArray[np.uint8]) -> bool:
    """True when an (H, W) frame cannot be a stripe image (most pixels lit; sampled
    every 4th row and column)."""
    sample = image[::4, ::4]
    return bool(np.count_nonzero(sample >= THETA_G) > MAX_LIT_FRACTION * sample.size)


class _Recorder:
    """Writes a run's files as it goes: frames.csv every frame, cloud.ply every
    ``cloud_every_s`` seconds (atomically), the rest at the end."""

    def __init__(self, out_dir: Path, cloud_every_s: float = 1.0) -> None:
        self.dir = out_dir
        out_dir.mkdir(parents=True, exist_ok=True)
        self._csv = open(out_dir / "frames.csv", "w", newline="", buffering=1)  # noqa: SIM115
        self._writer = csv.writer(self._csv)
        self._writer.writerow(FrameRecord.CSV_FIELDS)
        self._csv.flush()
        self._last_cloud = time.monotonic()
        self._every = cloud_every_s

    def frame(self, record: FrameRecord) -> None:
        self._writer.writerow(record.csv_row())
        self._csv.flush()

    def maybe_cloud(
        self, cloud: Callable[[], tuple[npt.NDArray[np.float64], dict[str, Any]]]
    ) -> None:
        """Rewrite cloud.ply when ``cloud_every_s`` has passed; ``cloud`` builds the
        points only then (stacking every frame's points on every frame is quadratic)."""
        now = time.monotonic()
        if now - self._last_cloud >= self._every:
            self._last_cloud = now
            points, props = cloud()
            write_ply_points(self.dir / "cloud.ply", points, properties=props)

    def close(self) -> None:
        self._csv.flush()
        os.fsync(self._csv.fileno())
        self._csv.close()


def write_json_atomic(path: Path, payload: Any) -> None:
    """Write JSON to a temporary file beside ``path``, fsync, rename."""
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w") as f:
        json.dump(payload, f, indent=2, default=_json_default)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(type(obj).__name__)


def _positions(config: ScanConfig, part: Part) -> tuple[float, float, float]:
    start = part.scan_range_mm[0] if config.start_mm is None else config.start_mm
    stop = part.scan_range_mm[1] if config.stop_mm is None else config.stop_mm
    step = part.step_mm if config.step_mm is None else config.step_mm
    if not 0 <= start < stop <= part.size_mm[1]:
        raise ValueError(f"scan range [{start}, {stop}] mm is outside the part (0..{part.size_mm[1]})")
    if step <= 0:
        raise ValueError(f"step_mm must be positive, got {step}")
    return start, stop, step


def run_scan(config: ScanConfig, *, rig: Rig | None = None, on_frame: FrameCallback | None = None,
             should_abort: Callable[[], bool] | None = None, out_dir: Path | None = None,
             realtime: bool = False,
             abort_reason: Callable[[], str | None] | None = None) -> ScanResult:
    """Run one scan.

    Args:
        config: the run's settings.
        rig: the sensor and stage (a :class:`SimulatedRig` of the part by default).
        on_frame: called after every frame with its :class:`FrameEvent`.
        should_abort: polled before every frame; True ends the run as "aborted".
        abort_reason: asked once when the run is aborted; its answer is the run's
            ``error`` (report.json), e.g. why the workstation stopped it. None: no error.
        out_dir: where the run's files are written as it goes (None: nowhere).
        realtime: pace frames at the camera's frame rate (wall clock).

    Returns:
        The :class:`ScanResult` (also for aborted and failed runs: partial data).

    Raises:
        stripescan.parts.PartError: unknown or broken part (before anything runs).
        ValueError: a scan range outside the part.
    """
    part = load_part(config.part)
    start, stop, step = _positions(config, part)
    device: Rig = rig if rig is not None else SimulatedRig(part, seed=config.seed)
    rig = device
    cal = rig.calibration
    limits = rig.camera.exposure_limits_ms
    cc = ControlConfig(target_px=config.target_px, band_px=config.band_px,
                       exposure_limits_ms=limits)
    controller = make_controller(config.controller, cc)
    state = controller.initial_state(config.exposure_ms)
    exposure = float(min(max(config.exposure_ms, limits[0]), limits[1]))
    band_lo, band_hi = config.band_px
    recorder = _Recorder(out_dir) if out_dir is not None else None

    records: list[FrameRecord] = []
    chunks: list[npt.NDArray[np.float64]] = []
    props: dict[str, list[npt.NDArray[Any]]] = {"asw_px": [], "exposure_ms": [],
                                                "intensity": [], "frame": []}
    smooth_avr: list[float] = []
    smooth_rmse: list[float] = []
    status: str = "finished"
    error: str | None = None
    total_points = 0
    corrupt = 0
    position = start
    holds = 0
    t0_clock: float | None = None
    t0_wall = time.monotonic()
    continuous = config.speed_mm_s is not None
    fps = rig.camera.frame_rate_hz

    def stacked() -> tuple[npt.NDArray[np.float64], dict[str, npt.NDArray[Any]]]:
        pts = np.concatenate(chunks) if chunks else np.zeros((0, 3))
        pp = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in props.items()}
        return pts, pp

    try:
        for index in range(config.max_frames):
            if position > stop + 1e-9:
                break
            if should_abort is not None and should_abort():
                status = "aborted"
                error = abort_reason() if abort_reason is not None else None
                break
            frame = device.capture(exposure, position)
            if t0_clock is None:
                t0_clock = frame.timestamp_s
            t_run = frame.timestamp_s - t0_clock
            if realtime:
                lag = t_run - (time.monotonic() - t0_wall)
                if lag > 0:
                    time.sleep(lag)
            asw_px: float | None = None
            in_band = use = False
            next_exposure = exposure
            if is_corrupt(frame.image):
                corrupt += 1  # not measured, not used, not shown to the controller
            else:
                if config.mode == "adaptive":
                    m = measure_frame(frame.image, frame.exposure_ms, config=cc,
                                      method=config.asw_method, interval=config.interval,
                                      wide=controller.uses_wide_asw)
                    asw_px = m.asw_px
                    state, next_exposure = controller.step(state, m)
                else:
                    asw_px = measure_asw(frame.image, method=config.asw_method,
                                         interval=config.interval).asw
                in_band = asw_px is not None and band_lo <= asw_px <= band_hi
                use = in_band if config.mode == "adaptive" else asw_px is not None
            cols = np.zeros(0, dtype=np.int64)
            rows = np.zeros(0)
            new_pts = np.zeros((0, 3))
            if use:
                centers = extract_centers(frame.image)
                cols, rows = centers.columns, centers.rows
                if cols.size:
                    new_pts = triangulate(cols, rows, cal, frame.stage_mm)
                    keep = np.all(np.isfinite(new_pts), axis=1)
                    new_pts, cols, rows = new_pts[keep], cols[keep], rows[keep]
                if cols.size >= 10 and len(records) % 4 == 0:  # every 4th frame: 5 ms each
                    sm = smoothness(cols, rows)
                    if np.isfinite(sm.avr_px):
                        smooth_avr.append(float(sm.avr_px))
                        smooth_rmse.append(float(sm.rmse_px))
            n_new = int(new_pts.shape[0])
            if n_new:
                chunks.append(new_pts)
                props["asw_px"].append(np.full(n_new, asw_px, dtype=np.float32))
                props["exposure_ms"].append(np.full(n_new, frame.exposure_ms, dtype=np.float32))
                props["intensity"].append(frame.image[np.clip(np.rint(rows).astype(np.int64), 0,
                                                              frame.image.shape[0] - 1), cols])
                props["frame"].append(np.full(n_new, index, dtype=np.int32))
                total_points += n_new
            record = FrameRecord(
                index=index, time_s=round(t_run, 6), stage_mm=round(frame.stage_mm, 6),
                exposure_ms=round(frame.exposure_ms, 6),
                asw_px=None if asw_px is None else round(float(asw_px), 4),
                valid=bool(use), effective_columns=int(cols.size), points=n_new,
                next_exposure_ms=round(float(next_exposure), 6), in_band=bool(in_band))
            records.append(record)
            if recorder is not None:
                recorder.frame(record)
                if n_new:
                    recorder.maybe_cloud(stacked)
            if on_frame is not None:
                on_frame(FrameEvent(record=record, image=frame.image, center_cols=cols,
                                    center_rows=rows, new_points=new_pts,
                                    progress=min(1.0, (position - start) / max(stop - start, 1e-9)),
                                    total_points=total_points))
            exposure = float(next_exposure)
            # Stage motion for the next frame.
            if continuous:
                assert config.speed_mm_s is not None
                speed = config.speed_mm_s
                if config.adapt_speed and not use and holds < cc.max_iterations:
                    speed *= 0.1  # crawl while the exposure settles
                    holds += 1
                else:
                    holds = 0
                position += speed / fps
            elif config.adapt_speed and not use and holds < cc.max_iterations:
                holds += 1  # stay on this profile until its frame is valid
            else:
                holds = 0
                position += step
    except DeviceError as exc:
        status = "failed"
        error = str(exc)
    loop_s = time.monotonic() - t0_wall
    points, pprops = stacked()
    t_surface = time.monotonic()
    surface: Surface | None = None
    try:
        spacing = config.speed_mm_s / fps if continuous and config.speed_mm_s else step
        surface = (final_surface(points, pprops["frame"], step_y_mm=spacing)
                   if len(points) >= 3 else None)
    except (ValueError, MemoryError) as exc:  # a degenerate cloud gives no surface
        error = error or f"surface: {exc}"
    scanned = (start, min(stop, max((r.stage_mm for r in records), default=start)))
    smooth = (float(np.mean(smooth_avr)), float(np.mean(smooth_rmse))) if smooth_avr else None
    surface_s = time.monotonic() - t_surface
    metrics = run_metrics(records, points, part, columns=cal.width, surface=surface,
                          scan_range_mm=scanned if scanned[1] > scanned[0] else (start, stop),
                          band_px=config.band_px, smooth=smooth)
    metrics["corrupt_frames"] = corrupt
    metrics["loop_s"] = loop_s
    metrics["loop_fps"] = len(records) / loop_s if loop_s > 0 else None
    metrics["surface_s"] = surface_s
    result = ScanResult(config=config, status=status, error=error,  # type: ignore[arg-type]
                        records=records, points=points, point_props=pprops, metrics=metrics,
                        surface=surface)
    if recorder is not None:
        recorder.close()
        write_outputs(result, recorder.dir)
    return result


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
        "points": m.get("points"),
        "config": {k: getattr(c, k) for k in c.__dataclass_fields__},
        "metrics": m,
    }


def write_outputs(result: ScanResult, out_dir: Path, *, surface: Surface | None = None,
                  binary: bool = True) -> dict[str, Path]:
    """Write cloud.ply, mesh.ply, report.json and frames.csv of a run."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {name: out_dir / name for name in ("cloud.ply", "mesh.ply", "report.json",
                                               "frames.csv")}
    write_ply_points(paths["cloud.ply"], result.points, properties=result.point_props,
                     binary=binary)
    surface = surface if surface is not None else result.surface
    if surface is None and len(result.points) >= 3:
        surface = final_surface(result.points, result.point_props["frame"])
    if surface is not None:
        write_ply_mesh(paths["mesh.ply"], surface.vertices, surface.faces,
                       normals=surface.vertex_normals, binary=binary)
    else:
        write_ply_mesh(paths["mesh.ply"], np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64),
                       binary=binary)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(FrameRecord.CSV_FIELDS)
    for r in result.records:
        w.writerow(r.csv_row())
    tmp = paths["frames.csv"].with_name(".frames.csv.tmp")
    with open(tmp, "w", newline="") as f:
        f.write(buf.getvalue())
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, paths["frames.csv"])
    write_json_atomic(paths["report.json"], report(result))
    return paths
