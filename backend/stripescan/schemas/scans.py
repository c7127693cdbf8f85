"""Scans: the body that starts a run, a run as the API shows it, its frames.

docs/api.md is the contract written out for people; the models under ``schemas/`` are
the same contract for the machine (``/openapi.json``).
"""

from __future__ import annotations

import dataclasses
from datetime import datetime
from typing import TYPE_CHECKING, Any, get_type_hints

from pydantic import BaseModel, Field, StrictBool, create_model

from stripescan.control import ControllerName
from stripescan.recording.records import AswMethod, FrameRecord, Mode, OutOfBand, StageKind
from stripescan.schemas.common import (
    BAND_FIELD_DESCRIPTION,
    EXPOSURE_ENVELOPE_MS,
    MAX_LABEL_CHARS,
    PART_NAME_PATTERN,
    SPEED_LIMITS_MM_S,
    STEP_LIMITS_MM,
    TARGET_FIELD_DESCRIPTION,
    Float,
    Int,
    _RunRequest,
    _Strict,
    scan_default,
)
from stripescan.schemas.runs import RunPhase
from stripescan.store import RunState
from stripescan.stripe import CenterMethod


class FaultsCreate(_Strict):
    """Faults to inject into the simulated devices of one run (reliability tests; see
    :class:`stripescan.sim.Faults`). Captures are counted from 1 per run."""

    drop_frame_every: Int = Field(
        default=0, ge=0, le=100_000,
        description="every n-th capture is dropped (a camera timeout: the run fails); 0: never",
    )
    corrupt_frame_every: Int = Field(
        default=0, ge=0, le=100_000,
        description="every n-th capture is random noise (not used: the run goes on); 0: never",
    )
    stage_stall_at_mm: Float | None = Field(
        default=None, ge=0.0, le=10_000.0,
        description="the stage stalls at this position, mm (the run fails there); null: never",
    )


class ScanCreate(_RunRequest):
    """What an operator asks for when starting a scan."""

    part: str = Field(
        pattern=PART_NAME_PATTERN, description="sample part name", examples=["plate_matt_ceramic"]
    )
    mode: Mode = Field(
        default=scan_default("mode"),
        description="adaptive exposure, one fixed exposure, or multi_exposure (HDR: `exposures` "
        "frames per profile, each column's point from its best-exposed frame)",
    )
    exposure_ms: Float = Field(
        default=scan_default("exposure_ms"),
        ge=EXPOSURE_ENVELOPE_MS[0],
        le=EXPOSURE_ENVELOPE_MS[1],
        description="fixed exposure, the adaptive run's first exposure, or the geometric "
        "centre of a multi-exposure run's exposures, ms; within the camera's range "
        "(/api/config's limits.exposure_ms; 422 outside it)",
    )
    controller: ControllerName = Field(
        default=scan_default("controller"),
        description="adaptive runs: linear (paper eq. 13), secant, or intensity (auto-exposure "
        "on the median of the lit columns' peaks)",
    )
    exposures: Int = Field(default=scan_default("exposures"), ge=2, le=5,
                           description="multi_exposure: frames (exposures) per profile")
    exposure_ratio: Float = Field(
        default=scan_default("exposure_ratio"), ge=1.0, le=100.0,
        description="multi_exposure: factor between consecutive exposures, log-spaced around "
        "exposure_ms",
    )
    target_dn: Float = Field(
        default=scan_default("target_dn"), gt=70.0, lt=255.0,
        description="intensity controller: gray level of the median of the lit column "
        "peaks, DN",
    )
    step_mm: Float | None = Field(
        default=scan_default("step_mm"), ge=STEP_LIMITS_MM[0], le=STEP_LIMITS_MM[1],
        description="profile spacing, mm (null: the part's)",
    )
    speed_mm_s: Float | None = Field(
        default=scan_default("speed_mm_s"),
        ge=SPEED_LIMITS_MM_S[0],
        le=SPEED_LIMITS_MM_S[1],
        description="continuous motion at this speed, mm/s (null: step mode)",
    )
    band_px: tuple[Float, Float] | None = Field(
        default=None, description=BAND_FIELD_DESCRIPTION + "; null: the active sensor "
        "profile's band (favourite width +-20 %; the paper's [8, 12] on the default profile)")
    target_px: Float | None = Field(
        default=None, description=TARGET_FIELD_DESCRIPTION + "; null: the active sensor "
        "profile's favourite width (the paper's 10 px on the default profile)")
    asw_method: AswMethod = Field(default=scan_default("asw_method"), description="ASW by the BPNN or Gaussian fits")
    interval: Int = Field(default=scan_default("interval"), ge=1, le=64, description="control sampling interval, px")
    start_mm: Float | None = Field(
        default=scan_default("start_mm"), ge=0.0, description="first stage position, mm (null: the part's)"
    )
    stop_mm: Float | None = Field(
        default=scan_default("stop_mm"), ge=0.0, description="last stage position, mm (null: the part's)"
    )
    stage: StageKind | None = Field(
        default=scan_default("stage"),
        description="where the part sits: 'turntable' (a mesh part turned a step per "
        "profile: step_deg, start_deg, stop_deg) or 'linear' (the stage: step_mm, start_mm, "
        "stop_mm); null: where the part's manifest puts it (/api/parts' turntable)")
    step_deg: Float | None = Field(
        default=scan_default("step_deg"), gt=0.0, le=90.0,
        description="turntable: angle step per profile, deg (null: the part's, else 1.8)")
    start_deg: Float | None = Field(
        default=scan_default("start_deg"), ge=0.0, lt=360.0,
        description="turntable: the first angle, deg (null: 0)")
    stop_deg: Float | None = Field(
        default=scan_default("stop_deg"), gt=0.0, lt=720.0,
        description="turntable: the last angle, deg, less than start_deg + 360 (null: a "
        "full turn, start_deg + 360 - step_deg)")
    adapt_speed: StrictBool = Field(
        default=scan_default("adapt_speed"), description="hold the profile while the exposure settles (beyond the paper)"
    )
    out_of_band: OutOfBand = Field(
        default=scan_default("out_of_band"),
        description="adaptive runs under an ASW controller: 'retake' an out-of-band profile "
        "at the next exposure (step mode, at most 'retakes' times, then its centres are kept "
        "and flagged; continuous mode: kept and flagged), so the scan has no hole; 'drop' "
        "it (the paper's effective images only)",
    )
    retakes: Int = Field(default=scan_default("retakes"), ge=0, le=10,
                         description="the most retakes of one out-of-band profile (step mode)")
    label: str | None = Field(default=scan_default("label"), max_length=MAX_LABEL_CHARS, description="free text")
    seed: Int = Field(default=scan_default("seed"), ge=0, le=2**31 - 1, description="noise seed of the rig")
    keep_frames: StrictBool = Field(
        default=scan_default("keep_frames"),
        description="keep every raw frame (PNG) so the run can be reprocessed later",
    )
    faults: FaultsCreate | None = Field(
        default=None,
        description="fault injection into the simulated devices; refused (422) unless the "
        "workstation allows it (allow_fault_injection)",
    )
    calibration: str | None = Field(
        default=scan_default("calibration"), pattern=r"^([0-9a-f]{32}|rig)$",
        description="the calibration to triangulate with: a calibration id, 'rig' (the "
        "rig's own), or null (the active one, else the rig's own); unknown ids are 422",
    )


class ReprocessCreate(_Strict):
    """Reprocess a run that kept its frames with other processing settings."""

    asw_method: AswMethod | None = Field(
        default=None, description="ASW by the BPNN or Gaussian fits (null: the run's)")
    centres: CenterMethod | None = Field(
        default=None, description="centre extraction, gravity or steger (null: the run's)")


def frame_model(
    name: str,
    *,
    doc: str,
    only: tuple[str, ...] | None = None,
    base: type[BaseModel] = BaseModel,
    **extra: Any,
) -> type[BaseModel]:
    """A model of FrameRecord's fields (all, or ``only`` these, in the record's order),
    with its field types and descriptions, after ``base``'s fields and before ``extra``'s
    (pydantic field definitions: ``name=(type, Field(...))``).

    Raises:
        KeyError: a name in ``only`` is not a FrameRecord field.
    """
    hints = get_type_hints(FrameRecord)
    by_name = {f.name: f for f in dataclasses.fields(FrameRecord)}
    unknown = set(only or ()) - set(by_name)
    if unknown:
        raise KeyError(f"not FrameRecord fields: {sorted(unknown)}")
    names = [n for n in FrameRecord.CSV_FIELDS if only is None or n in only]
    definitions: dict[str, Any] = {
        n: (hints[n], Field(description=by_name[n].metadata["description"])
            if by_name[n].default is dataclasses.MISSING else
            Field(default=by_name[n].default, description=by_name[n].metadata["description"]))
        for n in names
    }
    return create_model(name, __base__=base, __doc__=doc, **definitions, **extra)


class ScanPublic(BaseModel):
    """A run as the API shows it."""

    id: str = Field(description="uuid4 hex")
    part: str
    mode: Mode
    controller: str
    exposure_ms: float
    label: str | None
    status: RunState
    progress: float = Field(description="0..1 along the scan range")
    frames: int
    points: int
    created_at: datetime
    started_at: datetime | None
    ended_at: datetime | None
    error: str | None
    metrics: dict[str, Any] = Field(description="the run's metrics once it ended, else {}")
    files: list[str] = Field(description="run files written so far")
    comparison_id: str | None = Field(description="the comparison the run belongs to")
    config: dict[str, Any] = Field(description="the run's full scan configuration")
    disk_bytes: int = Field(default=0, description="disk use of the run's folder, bytes "
                            "(du -s -B1)")
    files_deleted_at: datetime | None = Field(
        default=None, description="when its clouds, meshes and frames were deleted (its "
        "metrics kept: DELETE /api/scans/{id}/files), else null")
    phase: RunPhase = Field(
        "queued", description="queued, acquiring, building_surface (acquisition stopped, the "
        "surface is built), then the run's final status")
    surface_progress: float | None = Field(
        None, ge=0, le=1, description="building_surface: the fraction of the surface step done")
    abort_requested_at: datetime | None = Field(
        None, description="when the server took an abort of the run (null: none; kept while "
        "the workstation runs)")
    station: str = Field("", description="the workstation that made the run and keeps its "
                         "files (STRIPESCAN_STATION); only it changes or deletes the run")


class ScansPublic(BaseModel):
    data: list[ScanPublic]
    count: int = Field(description="runs matching the filters in all (not only this page)")


COMPACT_FRAME_FIELDS = ("index", "stage_mm", "exposure_ms", "asw_px", "valid", "used")
"""The fields of a frame that plots need (FrameRecord's, in its order)."""

if TYPE_CHECKING:  # mypy sees plain models: generated fields are known at run time only
    FramePublic = BaseModel
    CompactFrame = BaseModel
else:
    FramePublic = frame_model(
        "FramePublic", doc="One frame's record (a row of frames.csv): FrameRecord's fields."
    )
    CompactFrame = frame_model(
        "CompactFrame", doc="The numbers of a frame that plots need.", only=COMPACT_FRAME_FIELDS
    )


class TracePublic(BaseModel):
    frames: list[FramePublic]


