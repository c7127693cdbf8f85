"""Schemas of the small answers: ``/api/asw``, ``/api/config`` (the forms' defaults,
limits and choices) and the 3D view's ``/api/viewer/show`` (moved out of
:mod:`stripescan.schemas.scans` to keep it under 500 lines)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from stripescan.control import ControllerName
from stripescan.recording.records import AswMethod, OutOfBand


class ConfigDefaultsPublic(BaseModel):
    """What a ScanCreate left out takes."""

    band_px: tuple[float, float] = Field(description="ASW band of a valid frame, px: the "
                                                     "active sensor profile's")
    target_px: float = Field(description="C_set, px: the active sensor profile's favourite "
                                         "width")
    exposure_ms: float = Field(description="the (first) exposure, ms")
    controller: ControllerName
    asw_method: AswMethod
    interval: int = Field(description="control sampling interval, px")
    out_of_band: OutOfBand = Field(description="what an ASW-controlled adaptive run does with "
                                               "an out-of-band frame (ScanCreate.out_of_band)")
    retakes: int = Field(description="the most retakes of one out-of-band profile")


class ConfigLimitsPublic(BaseModel):
    """The ranges ScanCreate and CompareCreate accept."""

    exposure_ms: tuple[float, float] = Field(description="the camera's, inclusive, ms")
    step_mm: tuple[float, float] = Field(description="inclusive, mm")
    speed_mm_s: tuple[float, float] = Field(description="inclusive, mm/s")
    band_px: tuple[float, float] = Field(
        description="exclusive: lo > the secant's prior width, hi < theta_w, px"
    )
    label_chars: int = Field(description="longest label, characters")


class SensorPublic(BaseModel):
    """The sensor new scans use: its image size and thresholds, from the active
    calibration's sensor profile (docs/sensor_profile.md) or the default."""

    width_px: int = Field(description="image width, px (columns)")
    height_px: int = Field(description="image height, px (rows)")
    laser_channel: str = Field(description="the colour channel that carries the stripe")
    exposure_ms: tuple[float, float] = Field(description="the profile's exposure range, ms")
    source: str = Field(description='"default", or the calibration it comes from')


class SetPointPresetPublic(BaseModel):
    """A named band and set point the form offers beside the sensor's."""

    band_px: tuple[float, float] = Field(description="ASW band, px")
    target_px: float = Field(description="C_set, px")


class ConfigPublic(BaseModel):
    """The workstation's defaults, limits and choices, for forms (``GET /api/config``)."""

    defaults: ConfigDefaultsPublic
    limits: ConfigLimitsPublic
    controllers: list[str] = Field(description="the exposure controllers, by registry name")
    asw_methods: list[AswMethod] = Field(description="how the ASW is measured")
    compare_runs: list[str] = Field(default_factory=list,
                                    description="the runs a comparison offers, by label, in "
                                                "queue order (POST /api/compare `runs`)")
    materials: list[str] = Field(default_factory=list,
                                 description="the material presets of an own part (POST /api/parts)")
    rig_kinds: list[str] = Field(default_factory=list,
                                 description="the rig kinds a workstation can be set up with "
                                             "(STRIPESCAN_RIG, --rig; docs/hardware.md)")
    theta_g: float = Field(description="grey level a column's maximum must reach for a centre "
                                       "(the sensor profile's), DN")
    theta_w_px: float = Field(description="widest profile that gives a centre (the sensor "
                                          "profile's), px")
    sensor: SensorPublic
    presets: dict[str, SetPointPresetPublic] = Field(
        default_factory=dict, description='named bands and set points: "paper", the paper\'s '
                                          "[8, 12] px around 10 px (sec. 6.2)")


class ViewerShow(BaseModel):
    """Runs to show in the 3D view, and how."""

    model_config = ConfigDict(extra="forbid")
    ids: list[str] = Field(min_length=1, max_length=12,
                           description="scan ids (32 lowercase hex characters each)")
    layout: Literal["overlay", "side_by_side"] = "overlay"


class ViewerShown(BaseModel):
    """Which of the asked runs the 3D view shows now."""

    shown: list[str]
    missing: list[str] = Field(description="runs that have no point cloud yet")


class CentersPublic(BaseModel):
    columns: list[int]
    rows: list[float] = Field(description="sub-pixel rows of the centres, px")


class AswPublic(BaseModel):
    """ASW and centres of an uploaded stripe image (after orientation: stripe across columns)."""

    asw_px: float | None
    effective_columns: int
    widths_px: list[float]
    columns: list[int]
    centers: CentersPublic
    height: int
    width: int
    method: str
    interval: int
    reason: str | None = Field(description="why there is no ASW")
