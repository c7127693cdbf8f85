"""The bodies of ``/api/calibrations`` (beside :mod:`stripescan.schemas.scans`)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from stripescan.calibrate.simulated import MAX_BOARD_VIEWS
from stripescan.schemas.common import Int

MAX_LASER_VIEWS = 8
"""Laser views the simulator renders at most (4 placements x 2 stage positions)."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class SimulatedCapture(_Strict):
    """Render the simulator's calibration targets and calibrate from them."""

    seed: Int = Field(default=0, ge=0, le=2**31 - 1, description="noise seed of the images")
    board_views: Int = Field(default=12, ge=3, le=MAX_BOARD_VIEWS,
                             description="board-only views (tilted chessboard poses)")
    laser_views: Int = Field(
        default=6, ge=0, le=MAX_LASER_VIEWS, multiple_of=2,
        description="laser-on/off views, 2 stage positions per placement (0: camera only)")


class CalibrationCreate(_Strict):
    """The JSON body of ``POST /api/calibrations`` (the other form is a multipart upload)."""

    simulated: SimulatedCapture = Field(description="capture on the simulated rig")


class CalibrationRef(BaseModel):
    """How a run names the calibration it triangulated with."""

    id: str
    rms_px: float = Field(description="RMS reprojection error of the used views, px")
    plane_sigma_mm: float | None = Field(description="RMS laser plane residual, mm")


class CalibrationSummary(BaseModel):
    """One calibration in the list."""

    id: str = Field(description="uuid4 hex")
    created: str | None = Field(description="ISO 8601 date and time (UTC)")
    source: Literal["simulated", "upload"] | None
    rms_px: float = Field(description="RMS reprojection error of the used views, px")
    plane_sigma_mm: float | None = Field(description="RMS laser plane residual, mm "
                                         "(null: camera only)")
    views_used: int = Field(description="views the intrinsics fit used")
    views: int = Field(description="views in the manifest")
    laser_plane: bool = Field(description="it has a laser plane, so scans can use it")
    active: bool = Field(description="new scans use it by default")
    station: str = Field("", description="the station that made it (STRIPESCAN_STATION); "
                         "another station's is listed only: its views and images stay there")


class CalibrationsPublic(BaseModel):
    data: list[CalibrationSummary] = Field(description="this station's, newest first, then "
                                           "the other stations' of a shared history")
    count: int
    station: str = Field("", description="this station's name (STRIPESCAN_STATION)")
    active: CalibrationRef | None = Field(
        description="what the next scan uses by default (null: the rig's own calibration)")


class CalibrationViewPublic(BaseModel):
    """One view of the manifest: what it gave (calibration.json's per_view, and more)."""

    index: int
    image: str = Field(description="its board image's name")
    laser: str | None = Field(description="its laser image's name (null: a board view)")
    rms_px: float | None = Field(description="RMS reprojection error, px (null: no board)")
    used: bool = Field(description="the intrinsics fit used it")
    reason: str = Field(description="why it was dropped ('' when used)")
    corners: int = Field(description="corners detected")
    stripe_points: int = Field(description="stripe centres on its board, used for the plane")
    laser_used: bool | None = Field(default=None, description="the laser plane used its line "
                                    "(null: a board view)")
    laser_reason: str = Field(default="", description="why its laser line was dropped "
                              "('' when used or a board view)")
    width_limit_px: float | None = Field(default=None, description="the stripe-width limit "
                                         "(theta_w) of its centres, px (null: a board view)")
    turntable_deg: float | None = Field(default=None, description="the plate's angle of a "
                                        "turntable view, deg (null: not one)")
    axis_rms_px: float | None = Field(default=None, description="a turntable view's RMS "
                                      "reprojection error under the axis fit, px")
    axis_rms_mm: float | None = Field(default=None, description="a turntable view's corners "
                                      "by the axis fit against its own pose, RMS mm")
    image_url: str = Field(description="the view with its corners and stripe drawn (PNG)")


class CalibrationPublic(CalibrationSummary):
    """A calibration in full: the page's numbers, views, laser points and residuals."""

    result: dict[str, Any] = Field(description="calibration.json (camera, laser plane, "
                                   "sensor frame, uncertainties, per view)")
    per_view: list[CalibrationViewPublic]
    laser_points_mm: list[list[float]] = Field(description="(N, 3) laser points the plane "
                                               "used, camera frame, mm")
    residuals_mm: list[float] = Field(description="(N,) their signed distances from the "
                                      "plane, mm")


UPLOAD_BODY: dict[str, Any] = {
    "required": True,
    "content": {
        "application/json": {"schema": {
            "type": "object", "additionalProperties": False, "required": ["simulated"],
            "properties": {"simulated": SimulatedCapture.model_json_schema()},
        }},
        "multipart/form-data": {"schema": {
            "type": "object", "required": ["manifest", "images"],
            "properties": {
                "manifest": {"type": "string", "format": "binary",
                             "description": "the calibration manifest (JSON)"},
                "images": {"type": "array", "items": {"type": "string", "format": "binary"},
                           "description": "the images, file names as the manifest names them"},
            },
        }},
    },
}
"""The request body of ``POST /api/calibrations``, for ``/openapi.json``."""
