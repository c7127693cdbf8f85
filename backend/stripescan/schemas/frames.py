"""Schemas of a run's kept frames (``/api/scans/{id}/frames``): the list a slider walks."""

from __future__ import annotations

from pydantic import BaseModel, Field


class KeptFramePublic(BaseModel):
    """One kept frame (a row of frames/index.csv)."""

    index: int = Field(description="frame index in the run, from 0")
    stage: float = Field(description="the stage position of the frame: mm, or degrees on a "
                         "turntable (``stage_unit``)")
    exposure_ms: float = Field(description="its exposure, ms (0: unknown, an import)")
    effective_columns: int = Field(description="columns with a centre when the run measured it")


class KeptFramesPublic(BaseModel):
    """The frames a run kept (``keep_frames``, or an import), in recorded order."""

    data: list[KeptFramePublic]
    count: int
    stage_unit: str = Field(description="mm (a linear stage) or deg (a turntable)")
