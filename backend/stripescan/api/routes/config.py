"""``/api/config``: the defaults, limits and choices a form needs, from the same
constants the API validates with; ``/api/schema/messages``: the JSON schema of the
websocket messages (which ``/openapi.json`` cannot describe)."""

from __future__ import annotations

from typing import Any, get_args

from fastapi import APIRouter

from stripescan.api.config_schemas import ConfigDefaultsPublic, ConfigLimitsPublic, ConfigPublic
from stripescan.api.messages import messages_json_schema
from stripescan.api.schemas import (
    BAND_MAX_PX,
    BAND_MIN_PX,
    EXPOSURE_LIMITS_MS,
    MAX_LABEL_CHARS,
    SPEED_LIMITS_MM_S,
    STEP_LIMITS_MM,
    ScanCreate,
)
from stripescan.control import CONTROLLERS, DEFAULT_BAND_PX, DEFAULT_TARGET_PX
from stripescan.parts import PRESETS
from stripescan.scan.compare import RUN_LABELS
from stripescan.scan.records import AswMethod
from stripescan.stripe import THETA_G, THETA_W_PX

router = APIRouter(prefix="/api", tags=["config"])


def _default(name: str) -> Any:
    """What ScanCreate gives a field left out."""
    return ScanCreate.model_fields[name].default


CONFIG = ConfigPublic(
    defaults=ConfigDefaultsPublic(
        band_px=DEFAULT_BAND_PX,
        target_px=DEFAULT_TARGET_PX,
        exposure_ms=_default("exposure_ms"),
        controller=_default("controller"),
        asw_method=_default("asw_method"),
        interval=_default("interval"),
    ),
    limits=ConfigLimitsPublic(
        exposure_ms=EXPOSURE_LIMITS_MS,
        step_mm=STEP_LIMITS_MM,
        speed_mm_s=SPEED_LIMITS_MM_S,
        band_px=(BAND_MIN_PX, BAND_MAX_PX),
        label_chars=MAX_LABEL_CHARS,
    ),
    controllers=list(CONTROLLERS),
    asw_methods=list(get_args(AswMethod)),
    compare_runs=list(RUN_LABELS),
    materials=sorted(PRESETS),
    theta_g=THETA_G,
    theta_w_px=THETA_W_PX,
)
"""The workstation's configuration: constants only, built once."""


@router.get("/config")
def read_config() -> ConfigPublic:
    return CONFIG


@router.get("/schema/messages")
def read_messages_schema() -> dict[str, Any]:
    """JSON schema of a ``/ws/scans/{id}`` text message: ``oneOf`` state, frame, frames,
    preview, end (by ``type``)."""
    return messages_json_schema()
