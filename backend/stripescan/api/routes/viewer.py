"""``/api/viewer``: what the embedded 3D view shows."""

from __future__ import annotations

from fastapi import APIRouter

from stripescan.api.deps import ManagerDep, TokenDep
from stripescan.api.responses import INVALID, MALFORMED, TOO_LARGE, UNAUTHORIZED, errors
from stripescan.schemas.config import ViewerShow, ViewerShown
from stripescan.service.heavy import show_in_viewer

router = APIRouter(prefix="/api/viewer", tags=["viewer"])


@router.post("/show", responses=errors({
    400: MALFORMED, 401: UNAUTHORIZED, 404: "unknown scan", 413: TOO_LARGE, 422: INVALID,
    503: "the 3D view is off",
}))
def show_runs(body: ViewerShow, manager: ManagerDep, _: TokenDep) -> ViewerShown:
    """Show these runs only, overlaid or side by side; runs the view dropped to keep
    its memory bounded are put back from their files."""
    shown, missing = show_in_viewer(manager, list(dict.fromkeys(body.ids)), body.layout)
    return ViewerShown(shown=shown, missing=missing)
