"""The profiler tools' bodies: the live profile (in the preview message), a column's
cross-section and a run's height map (docs/api.md, "Profiler")."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field


class LiveProfile(BaseModel):
    """The profile of the previewed frame: Z against X, part frame (that of cloud.ply),
    mm, at most 320 points evenly picked along the line."""

    index: int = Field(description="frame index")
    x_mm: list[float] = Field(description="x of each point (along the laser line), mm")
    z_mm: list[float] = Field(description="height of each point, mm")
    y_mm: float | None = Field(description="mean y of the points (along the scan), mm; "
                               "null without points")
    columns: list[int] = Field(description="image column of each point")
    valid: list[bool] = Field(description="the point is in the run's cloud (its frame gave "
                              "points); false: the centres of a frame that gave none")
    image_columns: int = Field(description="the frame's width, px (the preview is smaller)")


class GaussFitPublic(BaseModel):
    """The stripe in the column: the Gaussian fit of its 31-row window (stripe/gaussfit.py)."""

    window_rows: tuple[int, int] = Field(description="first and last row of the window")
    peak_row: int = Field(description="the window's central row")
    amplitude_dn: float = Field(description="A above the background, DN")
    centre_row: float = Field(description="mu, image rows")
    sigma_px: float = Field(description="sigma, px")
    background_dn: float = Field(description="dark level subtracted first, DN")
    gf_width_px: float = Field(description="C* = 6 sigma, px")
    bpnn_width_px: float = Field(description="the BPNN width C_v of the window, px")
    converged: bool


class CrossSectionPublic(BaseModel):
    """One column of a run's latest frame: gray against row, and its fit."""

    scan_id: str
    index: int = Field(description="frame index")
    source: Literal["live", "last", "recorded"] = Field(
        description="live: the running scan's latest frame; last: the last frame of the "
                    "run that ended last, kept in memory; recorded: its last kept frame "
                    "(frames/)")
    column: int
    rows: int = Field(description="image height, px")
    columns: int = Field(description="image width, px")
    intensities: list[int] = Field(description="gray of each row, DN, row 0 first")
    saturation_dn: int = Field(description="gray of a saturated pixel")
    saturated_rows: int
    peak_dn: int
    theta_g: float = Field(description="least peak gray of a column with a stripe, DN")
    frame_asw_px: float | None = Field(description="the frame's ASW, px")
    band_px: tuple[float, float] = Field(description="the run's ASW band, px")
    fit: GaussFitPublic | None = Field(description="null: no stripe in the column")


class HeightMapPublic(BaseModel):
    """A run's cloud on a grid: the mean height of its points per cell (rows along y)."""

    scan_id: str
    part: str
    x0_mm: float = Field(description="low x edge of column 0")
    y0_mm: float = Field(description="low y edge of row 0")
    cell_mm: float
    nx: int
    ny: int
    points: int = Field(description="points of the cloud")
    z_mm: list[list[float | None]] = Field(description="(ny, nx) mean height, mm; null: no point")
    z_range_mm: tuple[float, float]
    truth: bool = Field(description="the part's nominal surface is known")
    nominal_z_mm: list[list[float | None]] | None = Field(
        description="(ny, nx) the part's nominal height at each cell centre, mm")
    deviation_mm: list[list[float | None]] | None = Field(
        description="(ny, nx) mean of z - nominal over the cell's points, mm")
    deviation_rmse_mm: float | None = Field(description="RMS of the points' z - nominal, mm")
