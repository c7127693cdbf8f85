"""The workstation's health."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field


class HealthPublic(BaseModel):
    status: Literal["ok"]
    version: str
    scan_running: bool
    active_scan: str | None = Field(description="id of the running scan")
    queued: int
    viser_port: int
    viewer: bool = Field(description="the 3D viewer is running")
