"""``/api/viewer``: what the embedded 3D view shows."""

from __future__ import annotations

from fastapi import APIRouter

from stripescan.api.deps import ManagerDep, TokenDep
from stripescan.api.schemas import ViewerShow, ViewerShown

router = APIRouter(prefix="/api/viewer", tags=["viewer"])


@router.post("/show", responses={401: {"description": "token required"},
                                  404: {"description": "unknown scan"},
                                  503: {"description": "the 3D view is off"}})
def show_runs(body: ViewerShow, manager: ManagerDep, _: TokenDep) -> ViewerShown:
    """Show these runs only, overlaid or side by side; runs the view dropped to keep
    its memory bounded are put back from their files."""
    shown, missing = manager.show_in_viewer(list(dict.fromkeys(body.ids)), body.layout)
    return ViewerShown(shown=shown, missing=missing)
