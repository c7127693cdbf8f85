"""``/api/health``: is the workstation up, and is the rig busy."""

from __future__ import annotations

from fastapi import APIRouter

from stripescan import __version__
from stripescan.api.deps import ManagerDep, SettingsDep, ViewerDep
from stripescan.api.schemas import HealthPublic

router = APIRouter(prefix="/api", tags=["health"])


@router.get("/health")
def read_health(manager: ManagerDep, settings: SettingsDep, viewer: ViewerDep) -> HealthPublic:
    active = manager.active_id
    return HealthPublic(
        status="ok",
        version=__version__,
        scan_running=active is not None,
        active_scan=active,
        queued=manager.queued_count(),
        viser_port=settings.viser_port,
        viewer=viewer is not None,
    )
