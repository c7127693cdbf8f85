"""Every body the API reads or writes: one model each (websocket messages: messages.py).

docs/api.md is the contract written out for people; these models are the same
contract for the machine (``/openapi.json``).
"""

from __future__ import annotations

import dataclasses
from datetime import datetime
from typing import TYPE_CHECKING, Annotated, Any, Literal, get_type_hints

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictBool,
    ValidationInfo,
    create_model,
    field_validator,
)

from stripescan.api.run_schemas import RunPhase
from stripescan.control import (
    DEFAULT_BAND_PX,
    DEFAULT_TARGET_PX,
    ControlConfig,
    ControllerName,
)
from stripescan.hardware.sensor import SensorModel
from stripescan.scan.compare import RunLabel
from stripescan.scan.records import AswMethod, FrameRecord, Mode
from stripescan.store import RunState
from stripescan.stripe import THETA_W_PX, CenterMethod

EXPOSURE_LIMITS_MS: tuple[float, float] = SensorModel().exposure_limits_ms
"""The simulated camera's (shortest, longest) exposure, ms."""
BAND_MAX_PX = THETA_W_PX
"""The band must end below theta_w = 25 px: wider profiles give no centre, and the
controllers treat a wider ASW as over-exposed."""
BAND_MIN_PX = ControlConfig().prior_offset_px
"""The band must start above 3 px: the width the secant controller assumes for a
stripe that has just become visible (``ControlConfig.prior_offset_px``)."""
STEP_LIMITS_MM: tuple[float, float] = (0.02, 5.0)
"""Shortest and longest profile spacing a run may ask for, mm."""
SPEED_LIMITS_MM_S: tuple[float, float] = (0.5, 100.0)
"""Slowest and fastest continuous stage motion a run may ask for, mm/s."""
PART_NAME_PATTERN = r"^[a-z0-9_]{1,64}$"
MAX_LABEL_CHARS = 80


def _check_stop_after_start(stop: float | None, info: ValidationInfo) -> float | None:
    start = info.data.get("start_mm")
    if stop is not None and start is not None and stop <= start:
        raise ValueError(f"must be greater than start_mm ({start:g}), got {stop:g}")
    return stop


def _check_band(band: tuple[float, float]) -> tuple[float, float]:
    lo, hi = band
    if not BAND_MIN_PX < lo < hi < BAND_MAX_PX:
        raise ValueError(
            f"must be ordered [lo, hi] with {BAND_MIN_PX:g} < lo < hi < {BAND_MAX_PX:g} px "
            f"(theta_w), got [{lo:g}, {hi:g}]"
        )
    return band


def _target_error(target: float, band: tuple[float, float]) -> str | None:
    if band[0] < target < band[1]:
        return None
    return f"must lie strictly inside band_px [{band[0]:g}, {band[1]:g}], got {target:g}"


def _check_target_in_band(target: float, info: ValidationInfo) -> float:
    band = info.data.get("band_px")
    if band is not None and (error := _target_error(target, band)) is not None:
        raise ValueError(error)
    return target


def _no_bool(value: Any) -> Any:
    if isinstance(value, bool):
        raise ValueError("must be an integer, not a boolean")
    return value


Int = Annotated[int, BeforeValidator(_no_bool)]
"""An integer field that takes 3 or 3.0 but not true/false (which pydantic would read
as 1/0)."""


def _number(value: Any) -> Any:
    if isinstance(value, bool) or not isinstance(value, int | float):
        kind = "a boolean" if isinstance(value, bool) else type(value).__name__
        raise ValueError(f"must be a number, not {kind}")
    return value


Float = Annotated[float, BeforeValidator(_number)]
"""A number field of a request: takes 2 or 2.0, but not true/false or "2" (which pydantic
would read as 1/0 and 2)."""


BAND_FIELD_DESCRIPTION = (
    f"ASW band of a valid frame, px, ordered, {BAND_MIN_PX:g} < lo < hi < {BAND_MAX_PX:g} (theta_w)"
)
TARGET_FIELD_DESCRIPTION = "C_set, px, strictly inside band_px"


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class _RunRequest(_Strict):
    """The rules shared by the bodies that start runs (ScanCreate, CompareCreate): an
    ordered band below theta_w, a set point strictly inside it, a range that ends after
    it starts. Field order matters: band_px before target_px, start_mm before stop_mm."""

    @field_validator("band_px", check_fields=False)
    @classmethod
    def _band_ordered(cls, band: tuple[float, float]) -> tuple[float, float]:
        return _check_band(band)

    @field_validator("target_px", check_fields=False)
    @classmethod
    def _target_in_band(cls, target: float, info: ValidationInfo) -> float:
        return _check_target_in_band(target, info)

    @field_validator("stop_mm", check_fields=False)
    @classmethod
    def _stop_after_start(cls, stop: float | None, info: ValidationInfo) -> float | None:
        return _check_stop_after_start(stop, info)


class FaultsCreate(_Strict):
    """Faults to inject into the simulated devices of one run (reliability tests; see
    :class:`stripescan.hardware.Faults`). Captures are counted from 1 per run."""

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
        default="adaptive",
        description="adaptive exposure, one fixed exposure, or multi_exposure (HDR: `exposures` "
        "frames per profile, each column's point from its best-exposed frame)",
    )
    exposure_ms: Float = Field(
        default=2.0,
        ge=EXPOSURE_LIMITS_MS[0],
        le=EXPOSURE_LIMITS_MS[1],
        description="fixed exposure, the adaptive run's first exposure, or the geometric "
        "centre of a multi-exposure run's exposures, ms",
    )
    controller: ControllerName = Field(
        default="linear",
        description="adaptive runs: linear (paper eq. 13), secant, or intensity (auto-exposure "
        "on the 90th percentile of the column peaks)",
    )
    exposures: Int = Field(default=3, ge=2, le=5,
                           description="multi_exposure: frames (exposures) per profile")
    exposure_ratio: Float = Field(
        default=4.0, ge=1.0, le=100.0,
        description="multi_exposure: factor between consecutive exposures, log-spaced around "
        "exposure_ms",
    )
    target_dn: Float = Field(
        default=220.0, gt=70.0, lt=255.0,
        description="intensity controller: gray level of the 90th percentile of the column "
        "peaks, DN",
    )
    step_mm: Float | None = Field(
        default=None, ge=STEP_LIMITS_MM[0], le=STEP_LIMITS_MM[1],
        description="profile spacing, mm (null: the part's)",
    )
    speed_mm_s: Float | None = Field(
        default=None,
        ge=SPEED_LIMITS_MM_S[0],
        le=SPEED_LIMITS_MM_S[1],
        description="continuous motion at this speed, mm/s (null: step mode)",
    )
    band_px: tuple[Float, Float] = Field(default=DEFAULT_BAND_PX, description=BAND_FIELD_DESCRIPTION)
    target_px: Float = Field(
        # validated when left out too: a band given alone must still hold the default
        default=DEFAULT_TARGET_PX, validate_default=True, description=TARGET_FIELD_DESCRIPTION,
    )
    asw_method: AswMethod = Field(default="bpnn", description="ASW by the BPNN or Gaussian fits")
    interval: Int = Field(default=10, ge=1, le=64, description="control sampling interval, px")
    start_mm: Float | None = Field(
        default=None, ge=0.0, description="first stage position, mm (null: the part's)"
    )
    stop_mm: Float | None = Field(
        default=None, ge=0.0, description="last stage position, mm (null: the part's)"
    )
    adapt_speed: StrictBool = Field(
        default=False, description="hold the profile while the exposure settles (beyond the paper)"
    )
    label: str | None = Field(default=None, max_length=MAX_LABEL_CHARS, description="free text")
    seed: Int = Field(default=0, ge=0, le=2**31 - 1, description="noise seed of the rig")
    keep_frames: StrictBool = Field(
        default=False,
        description="keep every raw frame (PNG) so the run can be reprocessed later",
    )
    faults: FaultsCreate | None = Field(
        default=None,
        description="fault injection into the simulated devices; refused (422) unless the "
        "workstation allows it (allow_fault_injection)",
    )
    calibration: str | None = Field(
        default=None, pattern=r"^([0-9a-f]{32}|rig)$",
        description="the calibration to triangulate with: a calibration id, 'rig' (the "
        "rig's own), or null (the active one, else the rig's own); unknown ids are 422",
    )


class ReprocessCreate(_Strict):
    """Reprocess a run that kept its frames with other processing settings."""

    asw_method: AswMethod | None = Field(
        default=None, description="ASW by the BPNN or Gaussian fits (null: the run's)")
    centres: CenterMethod | None = Field(
        default=None, description="centre extraction, gravity or steger (null: the run's)")


class ErrorPublic(BaseModel):
    """Every error the API answers (4xx, 5xx)."""

    detail: str = Field(description="what is wrong, one line")


class FieldErrorPublic(BaseModel):
    loc: list[str | int] = Field(description="where: body, query or path, then the field")
    msg: str
    type: str


class ValidationErrorPublic(ErrorPublic):
    """A request whose fields are invalid (422): ``detail`` names each field first."""

    errors: list[FieldErrorPublic] = Field(
        default_factory=list, description="each invalid field (validation errors only)"
    )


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
        n: (hints[n], Field(description=by_name[n].metadata["description"])) for n in names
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


class PartPublic(BaseModel):
    name: str
    description: str
    kind: str = Field(description="analytic, heightmap or mesh")
    size_mm: tuple[float, float] = Field(description="(x, y) footprint, mm; y is the scan axis")
    height_mm: float = Field(description="highest point of the surface, mm")
    material: str
    scan_range_mm: tuple[float, float]
    step_mm: float
    thumbnail_url: str
    user: bool = Field(default=False, description="the operator's own part (POST /api/parts): "
                       "deletable; false for the workstation's parts")


class PartsPublic(BaseModel):
    data: list[PartPublic]
    count: int


class HealthPublic(BaseModel):
    status: Literal["ok"]
    version: str
    scan_running: bool
    active_scan: str | None = Field(description="id of the running scan")
    queued: int
    viser_port: int
    viewer: bool = Field(description="the 3D viewer is running")


class CompareCreate(_RunRequest):
    """A Ta-fixed, Tb-fixed and adaptive run of one part (paper sec. 6.3)."""

    part: str = Field(
        pattern=PART_NAME_PATTERN, description="sample part name", examples=["plate_matt_ceramic"]
    )
    controller: ControllerName = Field(
        default="linear", description="of the adaptive run when `runs` is left out"
    )
    runs: list[RunLabel] | None = Field(
        default=None, min_length=1, max_length=7,
        description="the runs to queue, by label: Ta, Tb, best_fixed (fixed at the exposure "
        "with the most points per frame over a sweep), intensity (auto-exposure), adaptive "
        "(linear), adaptive_secant, multi_exposure (3 exposures Ta..Tb); null: Ta, Tb and an "
        "adaptive run under `controller`",
    )
    step_mm: Float | None = Field(default=None, ge=STEP_LIMITS_MM[0], le=STEP_LIMITS_MM[1])
    start_mm: Float | None = Field(default=None, ge=0.0)
    stop_mm: Float | None = Field(default=None, ge=0.0)
    band_px: tuple[Float, Float] = Field(
        default=DEFAULT_BAND_PX,
        description=f"{BAND_FIELD_DESCRIPTION}; Ta and Tb are settled into it, every run is "
        "judged by it",
    )
    target_px: Float = Field(
        # validated when left out too: a band given alone must still hold the default
        default=DEFAULT_TARGET_PX, validate_default=True, description=TARGET_FIELD_DESCRIPTION,
    )
    asw_method: AswMethod = "bpnn"
    seed: Int = Field(default=0, ge=0, le=2**31 - 1)


class FixedSweepPublic(BaseModel):
    """The fixed-exposure sweep of best_fixed (an oracle: its frames are not a run's)."""

    exposures_ms: list[float] = Field(description="the exposures swept, ms")
    stages_mm: list[float] = Field(description="the profiles, stage positions, mm")
    points_per_frame: list[float] = Field(description="mean points per frame at each exposure")
    truth_rmse_mm: list[float | None] = Field(
        description="RMSE of the normal distance to the true surface at each exposure, mm")
    best_points_ms: float = Field(description="the exposure with the most points per frame, ms")
    best_rmse_ms: float | None = Field(description="the exposure with the lowest truth RMSE, ms")
    frames: int = Field(description="frames the sweep took")
    time_s: float = Field(description="their time on the rig's clock, s")


class ComparisonPublic(BaseModel):
    comparison_id: str
    ta_ms: float = Field(description="Ta: settled exposure of the most reflective profile, ms")
    tb_ms: float = Field(description="Tb: settled exposure of the least reflective profile, ms")
    scans: list[ScanPublic] = Field(description="the runs queued, in the order of `labels`")
    labels: list[str] = Field(default_factory=list, description="each queued run's label")
    best_fixed_sweep: FixedSweepPublic | None = Field(
        default=None, description="the sweep that chose best_fixed's exposure (when it ran)"
    )


class CompareRun(ScanPublic):
    trace: list[CompactFrame]


class ComparePublic(BaseModel):
    runs: list[CompareRun]
