"""A turn on a turntable, recorded (or imported) as a run folder, through the frame pipeline.

A rotary run folder holds kept frames whose stage positions are angles (degrees) and a
calibration.json with ``motion: rotary`` (:mod:`stripescan.geometry.turntable`): its
triangulated points are already in the object frame. :func:`process_turn` sends every
kept frame through :func:`stripescan.scan.pipeline.process_frame` (fixed exposure: every
frame with centres gives points), meshes the turn with
:func:`~stripescan.geometry.turntable.turn_surface` (closed from the last profile to the
first), and writes cloud.ply, mesh.ply, frames.csv and report.json (``motion:
rotary``). ``stripescan import`` (an imported recording) and ``stripescan reprocess``
(other centre settings) both come here.

Stripes wider than the BPNN's window: the paper's theta_w = 25 px is a width of the
simulated sensor; a real one can have a normal stripe of 12-14 px at half maximum, a
BPNN C_v at its window's cap (~31 px) on nearly every column. :func:`recording_theta_w`
takes theta_w from the recording's own width distribution instead.
"""

from __future__ import annotations

import csv
import importlib
import io
import json
import secrets
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from stripescan import atomic
from stripescan.control import ControlConfig, make_controller
from stripescan.devices.protocols import Frame
from stripescan.geometry.sensorprofile import DEFAULT_PROFILE
from stripescan.geometry.surface import Surface
from stripescan.geometry.turntable import turn_coverage, turn_surface
from stripescan.recording.outputs import report, write_json_atomic, write_outputs
from stripescan.recording.records import AswMethod, ScanConfig, ScanResult
from stripescan.recording.replay import (
    CALIBRATION_NAME,
    FRAMES_DIR,
    INDEX_FIELDS,
    INDEX_NAME,
    ReplayError,
    ReplayRig,
)
from stripescan.scan.pipeline import (
    PipelineConfig,
    PointCloud,
    initial_state,
    process_frame,
    profile_thresholds,
)
from stripescan.scan.sensorprofile import profile_from_frames
from stripescan.stripe import THETA_W_PX, BpnnModel, CenterMethod
from stripescan.stripe.bpnn import default_model
from stripescan.stripe.profiles import extract_profiles

THETA_W_QUANTILE = 0.995
"""theta_w of a recording: this quantile of its lit columns' widths (the widest half
per cent are taken for over-exposed), at least the paper's 25 px."""


@dataclass(frozen=True)
class TurnResult:
    """A processed turn.

    Attributes:
        result: the run (records, points in the object frame, metrics, surface).
        report: its report.json.
        center_cols: (N,) int64 the image column of each point (its place along its
            profile).
    """

    result: ScanResult
    report: dict[str, Any]
    center_cols: npt.NDArray[np.int64]


def import_turn(fmt: str, frames_dir: Path, config_path: Path, out_dir: Path, *,
                centres: CenterMethod = "gravity", model: BpnnModel | None = None,
                ) -> TurnResult:
    """Import another scanner's turn into a new run folder and process it.

    Everything is written into a hidden folder beside ``out_dir`` and renamed into
    place at the end: bad input leaves nothing behind.

    Args:
        fmt: the format (one of :data:`stripescan.recording.imports.FORMATS`).
        frames_dir, config_path: the scanner's frames and configuration.
        out_dir: the new run folder (must not exist, or be an empty folder).
        centres, model: as for :func:`process_turn`.

    Raises:
        ImportFormatError: bad input (the format module says what), ``out_dir`` not new.
        ReplayError: the written recording could not be processed.
    """
    from stripescan.recording.imports import FORMATS, ImportFormatError

    if fmt not in FORMATS:
        raise ImportFormatError(f"unknown format {fmt!r}; known: {', '.join(FORMATS)}")
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())):
        raise ImportFormatError(f"{out_dir}: exists and is not an empty folder")
    module = importlib.import_module(f"stripescan.recording.imports.{fmt}")
    made = [p for p in (out_dir.parent, *out_dir.parent.parents) if not p.exists()]
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_dir.parent / f".{out_dir.name}.import-{secrets.token_hex(4)}"
    try:
        recording = module.write_recording(frames_dir, config_path, tmp)
        extra = {"import": {**recording.details, "frames_found": recording.frames_found,
                            "frames_kept": recording.frames, "sensor_profile": _store_profile(tmp)}}
        done = process_turn(tmp, out_dir=tmp, centres=centres, model=model,
                            part_name=f"imported: {frames_dir.name}", extra=extra)
        _record_measurements(tmp, done.result.records)
        if out_dir.exists():
            out_dir.rmdir()
        tmp.rename(out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        for parent in made:  # the folders made for it, innermost first, if still empty
            try:
                parent.rmdir()
            except OSError:
                break
        raise
    return done


def _store_profile(run_dir: Path) -> str:
    """Measure the recording's sensor profile (:func:`profile_from_frames`) and keep
    it in its calibration.json as ``sensor_profile``: the turn is processed with its
    theta_g and theta_w, and a later reprocess reads them from there. Returns what
    was done: "measured", or why not (nothing lit, no unsaturated column: the turn is
    then processed with :func:`recording_theta_w`)."""
    images = [frame.image for frame in ReplayRig(run_dir).recorded()]
    try:  # the scanner keeps no exposure: the profile's limits are the defaults
        profile = profile_from_frames(images, exposure_limits_ms=DEFAULT_PROFILE.exposure_limits_ms,
                                      source=f"recording: {len(images)} imported frames "
                                      "(exposure unknown)")
    except ValueError as exc:
        return f"not measured: {exc}"
    path = run_dir / CALIBRATION_NAME
    data = json.loads(path.read_text())
    data["sensor_profile"] = profile.to_dict()
    write_json_atomic(path, data)
    return "measured"


def _record_measurements(run_dir: Path, records: list[Any]) -> None:
    """frames/index.csv with what the pipeline measured on each kept frame (ASW, valid,
    columns with a centre), written beside it and renamed into place."""
    path = run_dir / FRAMES_DIR / INDEX_NAME
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    by_index = {r.index: r for r in records}
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(INDEX_FIELDS), lineterminator="\n")
    w.writeheader()
    for row in rows:
        rec = by_index.get(int(row["index"]))
        if rec is not None:
            row.update(asw_px="" if rec.asw_px is None else repr(float(rec.asw_px)),
                       valid=int(rec.valid), effective_columns=int(rec.effective_columns))
        w.writerow(row)
    atomic.write_text(path, buf.getvalue())


def reprocess_turn(run_dir: Path, *, out_dir: Path, centres: CenterMethod | None = None,
                   asw_method: AswMethod | None = None) -> TurnResult:
    """A processed turn's kept frames again, with other settings (None: the source's),
    into ``out_dir``; the source's theta_w and name are kept.

    Raises:
        ReplayError: not a processed turn (no readable report.json), or as
            :func:`process_turn`; ``out_dir`` is the run folder itself.
    """
    if out_dir.resolve() == run_dir.resolve():
        raise ReplayError(f"{out_dir}: the output must not be the recorded run's own folder")
    try:
        source = json.loads((run_dir / "report.json").read_text())
        turn = source["turntable"]
        name = str(source["part"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ReplayError(f"{run_dir}: not a processed turn ({type(exc).__name__}: {exc})") from None
    new_centres: CenterMethod = centres or turn.get("centres", "gravity")
    new_asw: AswMethod = asw_method or turn.get("asw_method", "bpnn")
    settings = {"centres": new_centres, "asw_method": new_asw}
    extra = {"reprocess": {"source": str(run_dir), "settings": settings,
                           "source_settings": {k: turn.get(k) for k in settings},
                           "points_source": source.get("points")}}
    if "import" in source:
        extra["import"] = source["import"]
    return process_turn(run_dir, out_dir=out_dir, theta_w_px=turn.get("theta_w_px"),
                        part_name=name, extra=extra, centres=new_centres, asw_method=new_asw)


def is_rotary(run_dir: Path) -> bool:
    """Whether a run folder is a turn (its report.json or calibration.json says rotary)."""
    for name, key in (("report.json", "motion"), ("calibration.json", "motion")):
        try:
            if json.loads((run_dir / name).read_text()).get(key) == "rotary":
                return True
        except (OSError, ValueError, AttributeError):
            continue
    return False


def recording_theta_w(frames: list[Frame], *, model: BpnnModel | None = None,
                      every: int = 5) -> float:
    """theta_w for a recording: the :data:`THETA_W_QUANTILE` of the BPNN widths of the
    lit columns of every ``every``-th frame, px, at least :data:`THETA_W_PX`."""
    net = model if model is not None else default_model()
    widths = []
    for frame in frames[::max(every, 1)]:
        p = extract_profiles(frame.image)
        if p.columns.size:
            widths.append(net.widths(p.windows, peak=p.peak_gray))
    if not widths:
        return THETA_W_PX
    return max(THETA_W_PX, float(np.quantile(np.concatenate(widths), THETA_W_QUANTILE)))


def process_turn(run_dir: Path, *, out_dir: Path, centres: CenterMethod = "gravity",
                 asw_method: AswMethod = "bpnn", theta_w_px: float | None = None, part_name: str | None = None,
                 model: BpnnModel | None = None, extra: dict[str, Any] | None = None,
                 ) -> TurnResult:
    """Every kept frame of a rotary run folder through the pipeline, one closed surface.

    Args:
        run_dir: the recording (frames/, calibration.json with ``motion: rotary``).
        out_dir: where cloud.ply, mesh.ply, frames.csv and report.json go (the run
            folder itself for an import).
        centres: the centre method.
        asw_method: the frames' ASW (BPNN or GF); in a fixed-exposure turn it only
            says whether a frame shows a stripe at all.
        theta_w_px: the widest profile that gives a centre (None: the recording's
            own, :func:`recording_theta_w`).
        part_name: the run's name in report.json (None: "imported: <folder>").
        model: the BPNN (None: the shipped one).
        extra: more fields for report.json (an import's ``import``).

    Raises:
        ReplayError: no kept frames, no calibration, not a rotary calibration, or an
            unreadable frame.
    """
    rig = ReplayRig(run_dir)
    if rig.calibration.motion != "rotary":
        raise ReplayError(f"{run_dir}: not a turntable recording (calibration.json has no "
                          "'motion': 'rotary')")
    try:
        frames = list(rig.recorded())
    except Exception as exc:  # DeviceError: an unreadable kept frame
        raise ReplayError(str(exc)) from None
    thresholds = profile_thresholds(rig.calibration.sensor_profile)
    if theta_w_px is not None:
        thresholds["theta_w_px"] = theta_w_px
    elif rig.calibration.sensor_profile is None:
        thresholds["theta_w_px"] = recording_theta_w(frames, model=model)
    theta_w = float(thresholds.get("theta_w_px", THETA_W_PX))
    config = ScanConfig(part=part_name or f"imported: {run_dir.name}", mode="fixed",
                        exposure_ms=frames[0].exposure_ms, centres=centres,
                        asw_method=asw_method,
                        keep_frames=out_dir.resolve() == run_dir.resolve(),
                        label=part_name or f"imported: {run_dir.name}")
    pipeline = PipelineConfig(mode="fixed", centres=centres, asw_method=asw_method,
                              model=model, **thresholds)
    records, cloud, cols, lit = _run_frames(frames, rig, pipeline)
    per_turn = _profiles_per_turn(run_dir, len(frames))
    points, props = cloud.points(), cloud.properties()
    surface = (turn_surface(points, props["frame"].astype(np.int64), cols,
                            profiles_per_turn=per_turn) if len(points) >= 3 else Surface.empty())
    metrics = _metrics(records, points, surface, lit, theta_w, per_turn)
    metrics["closed"] = _closes(surface, props["frame"], per_turn)
    metrics["coverage"] = turn_coverage(points, props["frame"], per_turn)
    result = ScanResult(config=config, status="finished", error=None, records=records,
                        points=points, point_props=props, metrics=metrics, surface=surface)
    write_outputs(result, out_dir, surface=surface)
    payload = {**report(result), "motion": "rotary", "stage_unit": "deg",
               "turntable": {"profiles_per_turn": per_turn, "theta_w_px": theta_w,
                             "centres": centres, "asw_method": asw_method}, **(extra or {})}
    write_json_atomic(out_dir / "report.json", payload)
    return TurnResult(result=result, report=payload, center_cols=cols)


def _run_frames(frames: list[Frame], rig: ReplayRig, pipeline: PipelineConfig,
                ) -> tuple[list[Any], PointCloud, npt.NDArray[np.int64], int]:
    """(records, cloud, each point's column, lit columns) of the frames in order."""
    controller = make_controller("linear", ControlConfig())
    state = initial_state(controller, 1.0)  # fixed: the controller is not stepped
    records, cloud, cols, lit = [], PointCloud(), [], 0
    for frame in frames:
        outcome, state = process_frame(frame, state, controller=controller,
                                       calibration=rig.calibration, config=pipeline)
        records.append(outcome.record)
        cloud.add(outcome)
        cols.append(outcome.center_cols)
        lit += int(np.count_nonzero(frame.image.max(axis=0) >= pipeline.theta_g))
    return records, cloud, (np.concatenate(cols) if cols else np.zeros(0, np.int64)), lit


def _closes(surface: Surface, frame_of_point: npt.NDArray[Any], per_turn: int) -> bool:
    """Whether the surface joins the turn's last frame to its first."""
    if surface.is_empty:
        return False
    frames = np.asarray(frame_of_point, dtype=np.int64)[surface.point_index][surface.faces]
    return bool(np.any((frames.min(axis=1) == 0) & (frames.max(axis=1) == per_turn - 1)))


def _profiles_per_turn(run_dir: Path, frames: int) -> int:
    """Frames in a full turn: calibration.json's ``turntable.profiles_per_turn``, else the
    kept frames."""
    try:
        value = json.loads((run_dir / "calibration.json").read_text())["turntable"][
            "profiles_per_turn"]
        return int(value) if int(value) >= max(frames, 2) else max(frames, 2)
    except (OSError, ValueError, KeyError, TypeError):
        return max(frames, 2)


def _metrics(records: list[Any], points: npt.NDArray[np.float64], surface: Surface,
             lit_columns: int, theta_w: float, per_turn: int) -> dict[str, Any]:
    """What report.json says of a turn (no truth: a real object has none)."""
    centres = sum(r.effective_columns for r in records)
    with_points = sorted({r.index for r in records if r.points})
    return {
        "points": int(points.shape[0]),
        "frames": len(records),
        "frames_with_points": len(with_points),
        "points_per_frame": float(points.shape[0] / len(records)) if records else 0.0,
        "lit_columns": lit_columns,
        "centre_share": centres / lit_columns if lit_columns else None,
        "theta_w_px": theta_w,
        "profiles_per_turn": per_turn,
        "surface_faces": surface.n_faces,
        "surface_vertices": surface.n_vertices,
        "surface_max_edge_mm": surface.max_edge_mm,
        "surface": "built" if surface.n_faces else None,
        "corrupt_frames": 0,
    }
