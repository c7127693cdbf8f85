"""The scan loop of one run: stage, capture, the frame pipeline, files, metrics.

Per frame (paper sec. 5 and 6.5): capture at the exposure the pipeline asks for,
run :func:`stripescan.scan.pipeline.process_frame` on it (ASW, control step,
validity, centres, points, the frame's record), record, publish, move the stage.
Fixed runs use every frame that has centres, as a traditional scan.
Multi-exposure runs capture N frames per profile at the exposures of
:func:`stripescan.scan.multiexposure.multi_exposures_ms` (all at the profile's stage
position in step mode, at consecutive positions in continuous motion), run each
through the pipeline, keep each column's best-exposed centre
(:func:`stripescan.scan.multiexposure.merge_profile`), then record all N frames.

A run ends in a recorded state before any long post-processing: when
acquisition stops, frames.csv, cloud.ply and a report.json with the run's status
are on disk; the Delaunay surface and the metrics that need it come after and
replace the report. The surface step is abortable between strips, and skipped
on shutdown, with the report saying so.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field, replace
from itertools import islice
from pathlib import Path
from typing import Any

import numpy as np

from stripescan.control import ControlConfig, Controller, make_controller
from stripescan.devices.factory import RigFactory, simulated_rig
from stripescan.devices.protocols import DeviceError, Frame, Rig, scan_speed_mm_s, stream_report_of
from stripescan.geometry import final_surface
from stripescan.geometry.surface import Surface
from stripescan.parts import Part, load_part
from stripescan.recording.outputs import Recorder, report, write_json_atomic, write_outputs
from stripescan.recording.records import FrameEvent, FrameRecord, ScanConfig, ScanResult
from stripescan.scan.metrics import run_metrics, scan_time_s
from stripescan.scan.motion import Motion, motion_plan, next_position
from stripescan.scan.multiexposure import merge_profile, multi_exposures_ms
from stripescan.scan.pipeline import (
    FrameOutcome,
    PipelineConfig,
    PipelineState,
    PointCloud,
    initial_state,
    is_corrupt,
    measure_frame,
    process_frame,
    profile_thresholds,
)
from stripescan.scan.rotary import placed, rotary_metrics, rotary_surface, turn_truth
from stripescan.stripe import BpnnModel

__all__ = ["is_corrupt", "measure_frame", "replay_scan", "report", "run_scan",
           "write_json_atomic", "write_outputs"]

FrameCallback = Callable[[FrameEvent], None]

SURFACE_STEPS = (0.45, 0.9)
"""The surface step's progress (``on_surface``) at the end of the triangulation (reached
in chunks of candidate triangles) and of the final metrics; writing mesh.ply ends it at
1. Measured on a 300-profile sphere scan (315 000 points): triangulation 0.8 s, metrics
0.9 s, mesh.ply 0.2 s."""

SURFACE_SKIPPED_SHUTDOWN = "skipped: the workstation shut down after acquisition"
SURFACE_ABORTED = "aborted while the surface was built: cloud.ply and frames.csv are complete"


@dataclass
class _Run:
    """A run in progress: its rig, pipeline, and what it has recorded so far."""

    config: ScanConfig
    part: Part
    rig: Rig
    controller: Controller
    pipeline: PipelineConfig
    state: PipelineState
    motion: Motion
    recorder: Recorder | None
    records: list[FrameRecord] = field(default_factory=list)
    cloud: PointCloud = field(default_factory=PointCloud)
    smooth_avr: list[float] = field(default_factory=list)
    smooth_rmse: list[float] = field(default_factory=list)
    corrupt: int = 0
    loop_s: float = 0.0
    exposures_ms: tuple[float, ...] = ()
    stage_speed: float | None = None  # the stage's scan speed as the run started
    camera_stream: dict[str, Any] | None = None  # a streaming camera's buffer counts

    @property
    def frames_per_profile(self) -> int:
        """N of a multi-exposure run, else 1."""
        return len(self.exposures_ms) or 1


def run_scan(config: ScanConfig, *, rig: Rig | None = None,
             rig_factory: RigFactory | None = None, part: Part | None = None,
             model: BpnnModel | None = None, on_frame: FrameCallback | None = None,
             should_abort: Callable[[], bool] | None = None, out_dir: Path | None = None,
             realtime: bool = False, abort_reason: Callable[[], str | None] | None = None,
             on_surface: Callable[[float], None] | None = None) -> ScanResult:
    """Run one scan.

    Args:
        config: the run's settings.
        rig: the sensor and stage; None: ``rig_factory(part, config.seed, None)``.
        rig_factory: makes the rig when none is given (the simulator by default).
        part: the part, already loaded (None: ``load_part(config.part)``).
        model: the BPNN, loaded once by the caller (None: the shipped weights).
        on_frame: called after every frame with its :class:`FrameEvent`.
        should_abort: polled before every frame and between surface strips; True
            ends the run as "aborted".
        abort_reason: asked once when the run is aborted; its answer is the run's
            ``error`` (report.json), e.g. why the workstation stopped it. None: no
            error. A shutdown (an answer given) also skips the surface.
        out_dir: where the run's files are written as it goes (None: nowhere).
        realtime: pace frames at the camera's frame rate (wall clock).
        on_surface: the run's "building surface" phase: called with 0 once acquisition
            has stopped and the files are written, then with the fraction of the surface
            step done (:data:`SURFACE_STEPS`), 1 when mesh.ply is written.

    Returns:
        The :class:`ScanResult` (also for aborted and failed runs: partial data).

    Raises:
        stripescan.parts.PartError: unknown or broken part (before anything runs).
        ValueError: a scan range outside the part.
    """
    part = placed(part if part is not None else load_part(config.part), config.stage)
    make_rig = rig_factory or simulated_rig
    try:
        device = rig if rig is not None else make_rig(part, config.seed, None)
    except DeviceError as exc:  # the rig could not even be set up: a run of no frame
        return _failed_at_start(config, part, str(exc), out_dir)
    try:
        run = _start(config, part, device, out_dir, model)
    except BaseException:  # e.g. a range the rig cannot scan: its devices released
        if rig is None:
            device.close()
        raise
    abort = should_abort or (lambda: False)
    try:
        status, error = _acquire(run, on_frame, abort, realtime)
    except BaseException:  # e.g. a full disk: the caller records the failure
        if run.recorder is not None:
            run.recorder.abandon()  # what was queued before it is on disk
        raise
    finally:
        run.camera_stream = stream_report_of(device)  # read before its camera is closed
        if rig is None:  # the rig this run made: release its devices (a serial port)
            device.close()
    reason = abort_reason or (lambda: None)
    if status == "aborted":
        error = reason()
    return _finish(run, status, error, abort=abort, reason=reason, on_surface=on_surface)


def _failed_at_start(config: ScanConfig, part: Part, error: str,
                     out_dir: Path | None) -> ScanResult:
    """The result (and files) of a run whose rig failed before its first frame."""
    lo, hi = part.scan_range_mm
    scan_range = (config.start_mm if config.start_mm is not None else lo,
                  config.stop_mm if config.stop_mm is not None else hi)
    metrics = run_metrics([], np.zeros((0, 3)), part, columns=0, surface=None,
                          scan_range_mm=scan_range, band_px=config.band_px, scan_time=0.0)
    result = ScanResult(config=config, status="failed", error=error, records=[],
                        points=np.zeros((0, 3)), point_props=PointCloud().properties(),
                        metrics={**metrics, "corrupt_frames": 0, "surface": None})
    if out_dir is not None:
        write_outputs(result, out_dir, mesh=False)
    return result


def _start(config: ScanConfig, part: Part, rig: Rig, out_dir: Path | None,
           model: BpnnModel | None) -> _Run:
    """Everything a run needs before its first frame."""
    profile = rig.calibration.sensor_profile
    # the sensor's linearity (offset, dark level) from its profile; none: the defaults,
    # which are the simulated sensor's (DEFAULT_PROFILE)
    cc = ControlConfig(target_px=config.target_px, band_px=config.band_px,
                       exposure_limits_ms=rig.camera.exposure_limits_ms,
                       target_dn=config.target_dn)
    if profile is not None:
        cc = replace(cc, offset_dn=profile.offset_dn, dark_dn=profile.dark_dn)
    controller = make_controller(config.controller, cc)
    motion = motion_plan(config, part, frame_rate_hz=rig.camera.frame_rate_hz,
                         max_holds=cc.max_iterations, by_band=controller.selects_by_band,
                         rotary=rig.calibration.motion == "rotary")
    # theta_g, theta_w and the wide ASW's window: the calibration's sensor profile when
    # it has one, else today's constants (PipelineConfig's defaults)
    pipeline = PipelineConfig(mode=config.mode, control=cc, asw_method=config.asw_method,
                              interval=config.interval, centres=config.centres, model=model,
                              **profile_thresholds(profile))
    exposures = (multi_exposures_ms(config.exposure_ms, config.exposures, config.exposure_ratio,
                                    cc.exposure_limits_ms)
                 if config.mode == "multi_exposure" else ())
    recorder = (Recorder(out_dir, rig=rig, keep_frames=config.keep_frames)
                if out_dir is not None else None)
    return _Run(config=config, part=part, rig=rig, controller=controller, pipeline=pipeline,
                state=initial_state(controller, config.exposure_ms), motion=motion,
                recorder=recorder, exposures_ms=exposures,
                stage_speed=scan_speed_mm_s(rig.stage))


def _acquire(run: _Run, on_frame: FrameCallback | None, should_abort: Callable[[], bool],
             realtime: bool) -> tuple[str, str | None]:
    """The frame loop; returns the run's (status, error) when acquisition stops."""
    t0_wall = time.monotonic()
    if run.exposures_ms:
        return _acquire_profiles(run, on_frame, should_abort, t0_wall, realtime)
    position, holds = run.motion.start_mm, 0
    try:
        for _ in range(run.config.max_frames):
            if position > run.motion.stop_mm + 1e-9:
                break
            if should_abort():
                return "aborted", None
            frame = run.rig.capture(run.state.exposure_ms, position)
            outcome = _step(run, frame, position, on_frame, t0_wall if realtime else None,
                            keep_out_of_band=run.motion.keeps(holds))
            position, holds = next_position(position, holds, used=outcome.record.used,
                                            motion=run.motion)
    except DeviceError as exc:  # an abort that stopped a stage move ends the run aborted
        return ("aborted", None) if should_abort() else ("failed", str(exc))
    finally:
        run.loop_s = time.monotonic() - t0_wall
    return "finished", None


def _acquire_profiles(run: _Run, on_frame: FrameCallback | None,
                      should_abort: Callable[[], bool], t0_wall: float, realtime: bool,
                      ) -> tuple[str, str | None]:
    """The frame loop of a multi-exposure run: N captures per profile (module doc)."""
    m, n = run.motion, run.frames_per_profile
    pace = t0_wall if realtime else None
    dy = m.speed_mm_s / m.frame_rate_hz if m.speed_mm_s else 0.0
    position = m.start_mm
    try:
        for _ in range(run.config.max_frames // n):
            if position > m.stop_mm + 1e-9:
                break
            if should_abort():
                return "aborted", None
            frames = [run.rig.capture(t, position + k * dy)
                      for k, t in enumerate(run.exposures_ms)]
            _step_profile(run, frames, position, on_frame, pace)
            position = position + n * dy if m.speed_mm_s else position + m.step_mm
    except DeviceError as exc:  # an abort that stopped a stage move ends the run aborted
        return ("aborted", None) if should_abort() else ("failed", str(exc))
    finally:
        run.loop_s = time.monotonic() - t0_wall
    return "finished", None


def _step_profile(run: _Run, frames: list[Frame], position_mm: float,
                  on_frame: FrameCallback | None, t0_wall: float | None) -> None:
    """One profile's N frames through the pipeline, merged, recorded and published."""
    outcomes = []
    for frame, exposure_ms in zip(frames, run.exposures_ms, strict=False):
        run.state = replace(run.state, exposure_ms=exposure_ms)
        outcome, run.state = process_frame(frame, run.state, controller=run.controller,
                                           calibration=run.rig.calibration, config=run.pipeline)
        outcomes.append(outcome)
    merged = merge_profile(outcomes, target_px=run.config.target_px,
                           exposures_ms=run.exposures_ms)
    for outcome, frame in zip(merged, frames, strict=True):
        _publish(run, outcome, frame, position_mm, on_frame, t0_wall)


def _step(run: _Run, frame: Frame, position_mm: float, on_frame: FrameCallback | None,
          t0_wall: float | None, *, keep_out_of_band: bool = False) -> FrameOutcome:
    """One captured frame through the pipeline, recorded and published (its progress at
    ``position_mm``); paced at the camera's rate from ``t0_wall`` (None: not paced);
    ``keep_out_of_band``: the profile's last take (:meth:`Motion.keeps`)."""
    outcome, run.state = process_frame(frame, run.state, controller=run.controller,
                                       calibration=run.rig.calibration, config=run.pipeline,
                                       keep_out_of_band=keep_out_of_band)
    _publish(run, outcome, frame, position_mm, on_frame, t0_wall)
    return outcome


def _publish(run: _Run, outcome: FrameOutcome, frame: Frame, position_mm: float,
             on_frame: FrameCallback | None, t0_wall: float | None) -> None:
    """Pace, record and publish one processed frame (see :func:`_step`)."""
    if t0_wall is not None:
        lag = outcome.record.time_s - (time.monotonic() - t0_wall)
        if lag > 0:
            time.sleep(lag)
    _keep(run, outcome, frame)
    if on_frame is not None:
        on_frame(FrameEvent(record=outcome.record, image=frame.image,
                            center_cols=outcome.center_cols,
                            center_rows=outcome.center_rows, new_points=outcome.points,
                            progress=run.motion.progress(position_mm),
                            total_points=run.cloud.count, calibration=run.rig.calibration))


def replay_scan(config: ScanConfig, frames: Iterable[Frame], *, rig: Rig, part: Part | None = None,
                model: BpnnModel | None = None, on_frame: FrameCallback | None = None,
                should_abort: Callable[[], bool] | None = None,
                out_dir: Path | None = None) -> ScanResult:
    """A run over given frames, in their order, instead of captures: every frame goes
    through the same pipeline, records, files, surface and metrics as in
    :func:`run_scan`; the controller runs but the frames do not follow it (a recorded
    run reprocessed, :mod:`stripescan.scan.reprocess`).

    Args:
        config: the run's settings (``keep_frames`` is honoured).
        frames: the frames (e.g. :meth:`stripescan.recording.replay.ReplayRig.recorded`);
            at most ``config.max_frames`` are taken.
        rig: the rig they belong to (calibration, camera limits, stage).
        part, model, on_frame, should_abort, out_dir: as for :func:`run_scan`.

    Returns:
        The :class:`ScanResult`; a frame that cannot be read ends it "failed".
    """
    part = part if part is not None else load_part(config.part)
    run = _start(config, part, rig, out_dir, model)
    abort = should_abort or (lambda: False)
    status, error = "finished", None
    t0_wall = time.monotonic()
    profile: list[Frame] = []  # a multi-exposure run's frames come N to a profile
    try:
        for frame, last_take in _last_takes(islice(frames, config.max_frames)):
            if abort():
                status = "aborted"
                break
            if not run.exposures_ms:
                keep = run.motion.keep_out_of_band and (last_take or not run.motion.adapt_speed)
                _step(run, frame, frame.stage_mm, on_frame, None, keep_out_of_band=keep)
                continue
            profile.append(frame)
            if len(profile) == run.frames_per_profile:
                _step_profile(run, profile, profile[0].stage_mm, on_frame, None)
                profile = []
    except DeviceError as exc:
        status, error = "failed", str(exc)
    finally:
        run.loop_s = time.monotonic() - t0_wall
    return _finish(run, status, error, abort=abort, reason=lambda: None)


def _last_takes(frames: Iterable[Frame]) -> Iterator[tuple[Frame, bool]]:
    """Each frame, and whether it is the last take at its stage position (the next
    frame's position differs, or none follows): a replayed run keeps its profiles'
    last takes as the run did (ScanConfig.out_of_band "retake")."""
    it = iter(frames)
    prev = next(it, None)
    for frame in it:
        assert prev is not None
        yield prev, abs(frame.stage_mm - prev.stage_mm) > 1e-9
        prev = frame
    if prev is not None:
        yield prev, True


def _keep(run: _Run, outcome: FrameOutcome, frame: Frame) -> None:
    """Record one frame's outcome: its record, its points, its smoothness."""
    run.records.append(outcome.record)
    run.cloud.add(outcome)
    run.corrupt += int(outcome.corrupt)
    if outcome.smoothness is not None:
        run.smooth_avr.append(float(outcome.smoothness.avr_px))
        run.smooth_rmse.append(float(outcome.smoothness.rmse_px))
    if run.recorder is not None:
        run.recorder.frame(outcome.record, frame)
        run.recorder.points(outcome.points, run.cloud.last_properties())


def _finish(run: _Run, status: str, error: str | None, *, abort: Callable[[], bool],
            reason: Callable[[], str | None],
            on_surface: Callable[[float], None] | None = None) -> ScanResult:
    """Record the run's end, then build its surface and final metrics.

    Files and report.json are written before the surface: a run stopped during it
    (or a process killed then) keeps a recorded end. An abort during the surface
    step ends the run "aborted" without a mesh; a shutdown skips the surface.
    """
    if run.recorder is not None:
        run.recorder.close()  # frames.csv, frames/ and cloud.ply complete
    points, props = run.cloud.points(), run.cloud.properties()
    result = ScanResult(config=run.config, status=status, error=error,  # type: ignore[arg-type]
                        records=run.records, points=points, point_props=props,
                        metrics=_metrics(run, points, None, props))
    if run.recorder is not None:
        write_outputs(result, run.recorder.dir, points=False, mesh=False, frames=False)
    progress = on_surface or (lambda _f: None)
    progress(0.0)
    t_surface = time.monotonic()
    mesh_end, metrics_end = SURFACE_STEPS
    note = _build_surface(result, run, abort, reason, lambda f: progress(mesh_end * f))
    result.metrics = _metrics(run, points, result.surface, props)
    progress(metrics_end)
    result.metrics["surface_s"] = time.monotonic() - t_surface
    result.metrics["surface"] = note
    if run.recorder is not None:
        write_outputs(result, run.recorder.dir, points=False, frames=False,
                      mesh=note not in (SURFACE_SKIPPED_SHUTDOWN, SURFACE_ABORTED))
    progress(1.0)
    return result


def _build_surface(result: ScanResult, run: _Run, abort: Callable[[], bool],
                   reason: Callable[[], str | None],
                   on_progress: Callable[[float], None] | None = None) -> str | None:
    """Mesh the run's points into ``result.surface``; what became of it (report.json's
    ``surface``: "built", why not, or None for fewer than three points)."""
    if abort():
        shutdown = reason()
        if shutdown is not None:  # the workstation is stopping: no time for the surface
            if result.status == "finished":
                result.status, result.error = "aborted", shutdown
            return SURFACE_SKIPPED_SHUTDOWN
    if len(result.points) < 3:
        return None
    try:
        n = run.frames_per_profile  # a multi-exposure profile's points share one id
        continuous = run.motion.speed_mm_s is not None
        result.surface = (
            rotary_surface(result.points, result.point_props, run.records, run.motion)
            if run.motion.rotary else
            final_surface(result.points, result.point_props["frame"] // n,
                          step_y_mm=run.motion.spacing_mm * (n if continuous else 1),
                          on_progress=on_progress))
    except (ValueError, MemoryError) as exc:  # a degenerate cloud gives no surface
        result.error = result.error or f"surface: {exc}"
        return f"failed: {exc}"
    if abort() and result.status == "finished":
        result.status, result.surface = "aborted", None
        result.error = reason() or SURFACE_ABORTED
        return SURFACE_ABORTED
    return "built" if result.surface is not None else None


def _metrics(run: _Run, points: Any, surface: Surface | None,
             props: dict[str, Any]) -> dict[str, Any]:
    """All metrics of the run so far (surface metrics only with a surface);
    ``saturated_share``: the share of its centres on a clipped (255 DN) pixel, where
    over-exposure costs accuracy (issue 23)."""
    m = run.motion
    last = max((r.stage_mm for r in run.records), default=m.start_mm)
    scanned = (m.start_mm, min(m.stop_mm, last))
    smooth = ((float(np.mean(run.smooth_avr)), float(np.mean(run.smooth_rmse)))
              if run.smooth_avr else None)
    metrics = run_metrics(run.records, points, run.part, columns=run.rig.calibration.width,
                          surface=surface,
                          scan_range_mm=scanned if scanned[1] > scanned[0] else (m.start_mm,
                                                                                 m.stop_mm),
                          band_px=run.config.band_px, smooth=smooth,
                          frames_per_profile=run.frames_per_profile,
                          scan_time=_scan_time(run),
                          truth=turn_truth(run.part) if m.rotary else None)
    if m.rotary:
        metrics.update(rotary_metrics(points, props, run.records, m, surface))
    if run.exposures_ms:
        metrics["exposures_ms"] = list(run.exposures_ms)
    metrics["corrupt_frames"] = run.corrupt
    gray = np.asarray(props.get("intensity", ()))
    metrics["saturated_share"] = float(np.mean(gray >= 255)) if gray.size else None
    if run.controller.selects_by_band and run.config.mode == "adaptive":
        metrics["out_of_band"] = _out_of_band(run)
    if run.recorder is not None and run.recorder.frames_kept is not None:
        metrics["frames_kept"] = run.recorder.frames_kept
    used = run.rig.calibration_used  # a rig given another calibration
    metrics["calibration"] = used if used is not None else "rig"
    if run.camera_stream is not None:  # a GenICam camera: delivered, broken, skipped...
        metrics["camera_stream"] = run.camera_stream
    replay_log = run.rig.replay_log  # a rig that plays recorded frames
    if replay_log is not None:
        metrics["replay"] = dict(replay_log)
    metrics["loop_s"] = run.loop_s
    metrics["loop_fps"] = len(run.records) / run.loop_s if run.loop_s > 0 else None
    return metrics


def _out_of_band(run: _Run) -> dict[str, Any]:
    """How an ASW-controlled run treated its out-of-band frames (report.json's
    ``out_of_band``): the policy ("retake": a stepped stage retook them and kept a
    profile's last take; "keep": continuous motion kept them; "drop": the paper's), the
    frames kept out of band (flagged) and the frames retaken at the same position."""
    m = run.motion
    policy = ("drop" if not m.keep_out_of_band
              else "retake" if m.speed_mm_s is None else "keep")
    retaken = sum(1 for a, b in zip(run.records, run.records[1:], strict=False)
                  if not a.used and abs(a.stage_mm - b.stage_mm) < 1e-9)
    return {"policy": policy, "kept_frames": sum(r.kept_out_of_band for r in run.records),
            "retaken_frames": retaken}


def _scan_time(run: _Run) -> float:
    """The run's frames on the rig's clock, s (:func:`stripescan.scan.metrics.scan_time_s`),
    from the camera's rate and the stage's speed as the run started: the rig a run made is
    closed before its metrics (a closed GenICam camera has no rate to read)."""
    return scan_time_s([r.exposure_ms for r in run.records], [r.stage_mm for r in run.records],
                       frame_rate_hz=run.motion.frame_rate_hz, stage_speed_mm_s=run.stage_speed)
