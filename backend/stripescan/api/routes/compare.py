"""``/api/compare``: Ta-fixed, Tb-fixed and adaptive runs of one part, side by side."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, status

from stripescan.api.deps import ManagerDep, TokenDep
from stripescan.api.responses import (
    INVALID,
    MALFORMED,
    TOO_LARGE,
    UNAUTHORIZED,
    UNAVAILABLE,
    errors,
)
from stripescan.schemas.compare import CompareCreate, ComparePublic, ComparisonPublic
from stripescan.service.errors import InvalidRequest

router = APIRouter(prefix="/api/compare", tags=["compare"])

MAX_COMPARED = 12


@router.post(
    "",
    status_code=status.HTTP_202_ACCEPTED,
    responses=errors({
        400: MALFORMED, 401: UNAUTHORIZED, 404: "unknown part", 413: TOO_LARGE, 422: INVALID,
        503: UNAVAILABLE,
    }),
)
def create_comparison(body: CompareCreate, manager: ManagerDep, _: TokenDep) -> ComparisonPublic:
    """Find Ta and Tb of the part (adaptive control settled on its profiles), then queue
    a Ta-fixed, a Tb-fixed and an adaptive run."""
    return manager.compare(body)


@router.get("", responses=errors({404: "unknown scan", 422: INVALID}))
def read_comparison(
    manager: ManagerDep,
    ids: Annotated[str, Query(description="comma-separated scan ids", max_length=33 * 12)],
) -> ComparePublic:
    """Any runs with their compact traces, in the order asked."""
    wanted = list(dict.fromkeys(i.strip() for i in ids.split(",") if i.strip()))
    if not 1 <= len(wanted) <= MAX_COMPARED:
        raise InvalidRequest("ids", f"give 1 to {MAX_COMPARED} scan ids, got {len(wanted)}")
    return manager.compare_runs(wanted)
