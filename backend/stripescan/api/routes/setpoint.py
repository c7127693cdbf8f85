"""``/api/setpoint``: the sensor's favourite stripe width, measured on a part."""

from __future__ import annotations

from fastapi import APIRouter

from stripescan.api.deps import ManagerDep, TokenDep
from stripescan.api.responses import INVALID, MALFORMED, TOO_LARGE, UNAUTHORIZED, errors
from stripescan.schemas.setpoint import SetPointCreate, SetPointPublic

router = APIRouter(prefix="/api/setpoint", tags=["setpoint"])


@router.post(
    "",
    responses=errors({
        400: MALFORMED, 401: UNAUTHORIZED, 404: "unknown part", 413: TOO_LARGE, 422: INVALID,
        503: "another set-point measurement is running",
    }),
)
def measure_set_point(body: SetPointCreate, manager: ManagerDep, _: TokenDep) -> SetPointPublic:
    """Measure the set point ``favourite_px`` (the ``target_px`` to scan with) and its band
    ``band_px`` on a few profiles of the part: what ``stripescan setpoint`` prints.
    ``method`` "paper" (the default, the paper's sec. 6.2): the median GF width of the
    brightest unsaturated profiles over a 13-step exposure sweep (3 profiles x 2 frames,
    about 7 s); "smoothness" (our extension): the width whose centre lines are smoothest
    (3 profiles x 4 frames, about 4 s). At most 5 profiles x 8 frames; one at a time;
    nothing is stored."""
    return manager.set_point(body)
