"""Parts: the catalog as the API lists it."""

from __future__ import annotations

from pydantic import BaseModel, Field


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
