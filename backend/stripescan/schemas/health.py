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
    station: str = Field("", description="this workstation's name in the history "
                         "(STRIPESCAN_STATION)")
    history: Literal["ok", "unreachable"] = Field(
        "ok", description="whether the history database answers (a shared PostgreSQL may "
        "be away: scans go on and their ends are recorded when it is back)")
    history_error: str | None = Field(None, description="why the history is unreachable")
    unrecorded: int = Field(0, description="ended runs whose end the history has not "
                            "taken yet (shown as ended; written when it takes them)")
