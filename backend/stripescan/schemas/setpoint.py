"""The set-point sweep's request and answer (``POST /api/setpoint``, ``stripescan
setpoint``; the method in :mod:`stripescan.scan.setpoint`)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field

from stripescan.schemas.common import PART_NAME_PATTERN, Float, Int, _Strict


class SetPointCreate(_Strict):
    """Measure the sensor's favourite stripe width on a part (``stripescan setpoint``)."""

    part: str = Field(
        pattern=PART_NAME_PATTERN, description="sample part name", examples=["pink_concave"]
    )
    stages_mm: list[Float] | None = Field(
        default=None, min_length=1, max_length=5,
        description="profiles to sweep, stage positions, mm (null: 30, 50 and 70 % of the "
        "part's scan range)",
    )
    method: Literal["paper", "smoothness"] = Field(
        default="paper",
        description="paper: the median GF width of the brightest unsaturated profiles over an "
        "exposure sweep (the paper's sec. 6.2); smoothness: the width whose centre lines are "
        "smoothest (our extension)",
    )
    frames: Int | None = Field(
        default=None, ge=2, le=8,
        description="frames per profile and sweep step (null: 2 for paper, 4 for smoothness)",
    )
    seed: Int = Field(default=0, ge=0, le=2**31 - 1, description="noise seed of the rig")


class SetPointRowPublic(BaseModel):
    """The sweep at one target width, averaged over profiles and frames."""

    target_px: float = Field(description="the GF ASW the exposure was set for, px")
    exposure_ms: float = Field(description="mean exposure that gives it, ms")
    asw_px: float = Field(description="mean BPNN ASW there (what the controller sees), px")
    avr_px: float = Field(description="mean AVR of the centre lines about their MLS fit, px")
    avr_se_px: float = Field(description="standard error of avr_px, px")
    rmse_px: float = Field(description="mean RMSE of the same residuals, px")
    centres: float = Field(description="mean centres per frame")
    saturated_fraction: float = Field(description="share of lit sampled columns at 255, 0..1")


class SetPointExposurePublic(BaseModel):
    """The paper method's sweep at one exposure, over profiles and frames."""

    exposure_ms: float = Field(description="the exposure, ms")
    effective_columns: float = Field(description="mean effective sampled columns per frame")
    saturated_fraction: float = Field(description="share of them whose peak is at 255, 0..1")
    width_px: float | None = Field(description="median GF width of the unsaturated ones, px")
    brightest: int = Field(description="how many are among the brightest unsaturated columns")


class SetPointPublic(BaseModel):
    """The measured favourite width and the band to scan with (docs/control.md)."""

    part: str
    method: Literal["paper", "smoothness"] = Field(description="how it was measured")
    stages_mm: list[float]
    frames: int
    rows: list[SetPointRowPublic] = Field(
        description="smoothness: one row per target width of the sweep (paper: empty)")
    sweep: list[SetPointExposurePublic] = Field(
        description="paper: one row per exposure of the sweep (smoothness: empty)")
    peak_threshold_dn: float | None = Field(
        description="paper: the lowest peak gray among the brightest unsaturated columns, DN")
    favourite_px: float = Field(description="the set point to scan with (target_px), px")
    band_px: tuple[float, float] = Field(description="favourite +-20 %, px (band_px)")
