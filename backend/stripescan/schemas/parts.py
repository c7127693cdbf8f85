"""Parts: the catalog as the API lists it."""

from __future__ import annotations

from typing import Any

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
    mesh: bool = Field(default=False, description="its geometry is a mesh (an STL): it can "
                       "also be scanned on the turntable (ScanCreate stage 'turntable')")
    turntable: dict[str, Any] | None = Field(
        default=None, description="how its manifest puts it on the turntable (step_deg, "
        "range_deg, axis_mm); null: it sits on the linear stage unless a scan says otherwise")
    user: bool = Field(default=False, description="the operator's own part (POST /api/parts): "
                       "deletable; false for the workstation's parts")


class PartsPublic(BaseModel):
    data: list[PartPublic]
    count: int
