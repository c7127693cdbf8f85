"""``/api/health``: is the workstation up, and is the rig busy."""

from __future__ import annotations

from fastapi import APIRouter

from stripescan import __version__
from stripescan.api.deps import ManagerDep, SettingsDep, ViewerDep
from stripescan.schemas.health import HealthPublic

router = APIRouter(prefix="/api", tags=["health"])


@router.get("/health")
async def read_health(manager: ManagerDep, settings: SettingsDep,
                      viewer: ViewerDep) -> HealthPublic:
    """In the event loop, taking no lock (docs/architecture.md, "Locks"): it answers while
    every worker thread is busy and whatever lock a slow request holds."""
    active, queued, history_error = manager.health()
    return HealthPublic(
        status="ok",
        version=__version__,
        scan_running=active is not None,
        active_scan=active,
        queued=queued,
        viser_port=settings.viser_port,
        viewer=viewer is not None,
        station=manager.store.station,
        history="ok" if history_error is None else "unreachable",
        history_error=history_error,
        unrecorded=manager.queue.unrecorded,
    )
