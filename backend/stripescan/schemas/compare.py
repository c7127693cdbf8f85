"""Comparisons: the runs of one part by label (paper sec. 6.3), their sweep and traces."""

from __future__ import annotations

from pydantic import BaseModel, Field

from stripescan.control import ControllerName
from stripescan.experiments.compare import RunLabel
from stripescan.recording.records import AswMethod, StageKind
from stripescan.schemas.common import (
    BAND_FIELD_DESCRIPTION,
    PART_NAME_PATTERN,
    STEP_LIMITS_MM,
    TARGET_FIELD_DESCRIPTION,
    Float,
    Int,
    _RunRequest,
    scan_default,
)
from stripescan.schemas.scans import CompactFrame, ScanPublic


class CompareCreate(_RunRequest):
    """A Ta-fixed, Tb-fixed and adaptive run of one part (paper sec. 6.3)."""

    part: str = Field(
        pattern=PART_NAME_PATTERN, description="sample part name", examples=["plate_matt_ceramic"]
    )
    controller: ControllerName = Field(
        default=scan_default("controller"), description="of the adaptive run when `runs` is left out"
    )
    runs: list[RunLabel] | None = Field(
        default=None, min_length=1, max_length=9,
        description="the runs to queue, by label: Ta, Tb, best_fixed (fixed at the exposure "
        "with the most points per frame over a sweep), fixed_oracle (fixed at the sweep's "
        "exposure of lowest truth RMSE among those with at least half the most points; a "
        "simulated part's only), intensity (auto-exposure), adaptive "
        "(linear), adaptive_secant, multi_exposure (3 exposures Ta..Tb), clip_share, well_exposed (ours); null: Ta, Tb and an "
        "adaptive run under `controller`",
    )
    step_mm: Float | None = Field(default=scan_default("step_mm"), ge=STEP_LIMITS_MM[0], le=STEP_LIMITS_MM[1])
    start_mm: Float | None = Field(default=scan_default("start_mm"), ge=0.0)
    stop_mm: Float | None = Field(default=scan_default("stop_mm"), ge=0.0)
    stage: StageKind | None = Field(
        default=scan_default("stage"), description="where the part sits, as for a scan "
        "(ScanCreate): on the turntable Ta and Tb (and the best-fixed sweep) settle on nine "
        "plate angles and every run is a turn")
    step_deg: Float | None = Field(default=scan_default("step_deg"), gt=0.0, le=90.0,
                                   description="turntable: angle step, deg (null: the part's)")
    band_px: tuple[Float, Float] = Field(
        default=scan_default("band_px"),
        description=f"{BAND_FIELD_DESCRIPTION}; Ta and Tb are settled into it, every run is "
        "judged by it",
    )
    target_px: Float = Field(
        # validated when left out too: a band given alone must still hold the default
        default=scan_default("target_px"), validate_default=True, description=TARGET_FIELD_DESCRIPTION,
    )
    asw_method: AswMethod = scan_default("asw_method")
    seed: Int = Field(default=scan_default("seed"), ge=0, le=2**31 - 1)


class FixedSweepPublic(BaseModel):
    """The fixed-exposure sweep of best_fixed (an oracle: its frames are not a run's)."""

    exposures_ms: list[float] = Field(description="the exposures swept, ms")
    stages_mm: list[float] = Field(description="the profiles, stage positions, mm")
    points_per_frame: list[float] = Field(description="mean points per frame at each exposure")
    truth_rmse_mm: list[float | None] = Field(
        description="RMSE of the normal distance to the true surface at each exposure, mm")
    best_points_ms: float = Field(description="the exposure with the most points per frame, ms")
    best_rmse_ms: float | None = Field(description="the exposure with the lowest truth RMSE, ms")
    oracle_ms: float | None = Field(
        default=None, description="fixed_oracle's exposure: the lowest truth RMSE among the "
                                  "exposures with at least half the most points per frame, ms")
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


class MatchedDifferencePublic(BaseModel):
    """The verdict's run against one other run, on the (profile, column) pairs both
    measured (docs/control.md, "Fair metrics")."""

    label: str = Field(description="the other run, as the page names it")
    difference_mm: float | None = Field(description="the run's matched truth RMSE minus the "
                                                    "other's, mm (negative: better)")
    low_mm: float | None = Field(description="95 % interval (bootstrap over profiles), low end")
    high_mm: float | None = Field(description="95 % interval, high end")
    rmse_a_mm: float | None = Field(description="the run's truth RMSE on the shared points, mm")
    rmse_b_mm: float | None = Field(description="the other's truth RMSE on them, mm")
    shared: int = Field(description="(profile, column) pairs both measured")
    shared_of_a: float | None = Field(description="their share of the run's pairs")
    shared_of_b: float | None = Field(description="their share of the other's pairs")
    profiles: int = Field(description="profiles they lie on")


class VerdictPublic(BaseModel):
    """Which run of the view to pick for its part, and why."""

    pick: str | None = Field(description="the run to pick (its id), or null: no clear winner")
    pick_name: str | None = Field(description="its name in `text`")
    metric: str = Field(description="what the verdict is on")
    text: str = Field(description="the verdict in words: the metric, the difference and its "
                                  "interval, or why there is none")
    against: list[MatchedDifferencePublic]


class ComparePublic(BaseModel):
    runs: list[CompareRun]
    verdict: VerdictPublic | None = Field(
        default=None, description="the pick once every run has ended (null before)")
