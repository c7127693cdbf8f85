"""The bodies and answers of ``/api/jobs``: inspection jobs (docs/measure.md), their runs
and results."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from stripescan.schemas.common import PART_NAME_PATTERN
from stripescan.schemas.scans import ScanPublic

MAX_JOB_NAME_CHARS = 64
MAX_TOOLS = 64


class JobCreate(BaseModel):
    """A job file: the part, its scan settings and its tools (docs/measure.md)."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1, max_length=MAX_JOB_NAME_CHARS, description="the job's name")
    part: str = Field(pattern=PART_NAME_PATTERN, description="the part it inspects")
    scan: dict[str, Any] = Field(
        default_factory=dict,
        description="the scan settings: POST /api/scans fields (part aside), a recipe")
    tools: list[dict[str, Any]] = Field(
        max_length=MAX_TOOLS,
        description="the tools: {name, type, region | regions | section, anchor?, "
        "nominal, tolerance, ...}")


class JobPublic(BaseModel):
    id: str = Field(description="uuid4 hex")
    name: str
    part: str
    scan: dict[str, Any]
    tools: list[dict[str, Any]]
    created_at: datetime


class JobsPublic(BaseModel):
    data: list[JobPublic]
    count: int


class JobRunPublic(BaseModel):
    """A run started for a job: it is measured when it ends."""

    job_id: str
    scan: ScanPublic


class ToolResultPublic(BaseModel):
    name: str
    type: str
    values: dict[str, float] = Field(description="value name -> number")
    units: dict[str, str] = Field(description="value name -> mm, deg or mm3")
    points: int = Field(description="points (or edge points) the values rest on")
    ok: bool | None = Field(description="within tolerance; null: no nominal, or an error")
    error: str | None = Field(description="why the tool could not measure")


class JobResultPublic(BaseModel):
    """One run of a job: its status and, once measured, each tool's result."""

    run_id: str
    status: str = Field(description="the run's status")
    created_at: datetime
    measured_at: datetime | None
    ok: bool | None = Field(description="every tool measured and none NG; null: not measured")
    error: str | None = Field(default=None, description="why the run was not measured")
    tools: list[ToolResultPublic]


class JobResultsPublic(BaseModel):
    data: list[JobResultPublic]
    count: int


class MarkPublic(BaseModel):
    """What a section tool found, to draw on its profile: a polyline (one point: a
    marker) in (s, z) of the tool's frame, s along the section."""

    label: str = Field(description="level, edge, shoulder, wall, corner, depth, flush, line")
    s_mm: list[float]
    z_mm: list[float]


class SectionProfilePublic(BaseModel):
    """A section's profile in the tool's frame, averaged in bins (0.05 mm at least)."""

    along: bool = Field(description="true: along the scan (s is y); false: across (s is x)")
    at_mm: float = Field(description="the section's y (across) or x (along)")
    s_mm: list[float]
    z_mm: list[float]


class ToolPreviewPublic(ToolResultPublic):
    """A tool measured for the page's drawing: its result, its marks and its profile."""

    marks: list[MarkPublic] = Field(default_factory=list)
    profile: SectionProfilePublic | None = Field(
        default=None, description="a section tool's profile; null: no section, or no points")


class JobMeasurePublic(BaseModel):
    """A job measured on an ended run at once, nothing stored (the page's drawn tools)."""

    job: str
    ok: bool = Field(description="every tool measured and none NG")
    tools: list[ToolPreviewPublic]


class JobVerdictPublic(BaseModel):
    """A run started for a job, with the job's verdict on it (History's OK/NG)."""

    run_id: str
    job_id: str
    job: str = Field(description="the job's name")
    ok: bool | None = Field(description="null: not measured, or not measurable")
    measured: bool


class JobVerdictsPublic(BaseModel):
    data: list[JobVerdictPublic]
    count: int
