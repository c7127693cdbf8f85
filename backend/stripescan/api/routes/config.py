"""``/api/config``: the defaults, limits and choices a form needs, from the same
constants the API validates with; ``/api/schema/messages``: the JSON schema of the
websocket messages (which ``/openapi.json`` cannot describe)."""

from __future__ import annotations

from typing import Any, get_args

from fastapi import APIRouter

from stripescan.api.deps import ManagerDep
from stripescan.control import CONTROLLERS, DEFAULT_BAND_PX, DEFAULT_TARGET_PX
from stripescan.devices import RigKind
from stripescan.experiments.compare import RUN_LABELS
from stripescan.geometry.sensorprofile import DEFAULT_PROFILE
from stripescan.parts import PRESETS
from stripescan.recording.records import AswMethod
from stripescan.schemas.common import (
    BAND_MIN_PX,
    MAX_LABEL_CHARS,
    SPEED_LIMITS_MM_S,
    STEP_LIMITS_MM,
)
from stripescan.schemas.config import (
    ConfigDefaultsPublic,
    ConfigLimitsPublic,
    ConfigPublic,
    SensorPublic,
    SetPointPresetPublic,
)
from stripescan.schemas.scans import ScanCreate
from stripescan.service.messages import messages_json_schema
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
        out_of_band=_default("out_of_band"),
        retakes=_default("retakes"),
    ),
    limits=ConfigLimitsPublic(
        exposure_ms=DEFAULT_PROFILE.exposure_limits_ms,
        step_mm=STEP_LIMITS_MM,
        speed_mm_s=SPEED_LIMITS_MM_S,
        band_px=(BAND_MIN_PX, THETA_W_PX),
        label_chars=MAX_LABEL_CHARS,
    ),
    controllers=list(CONTROLLERS),
    asw_methods=list(get_args(AswMethod)),
    compare_runs=list(RUN_LABELS),
    materials=sorted(PRESETS),
    rig_kinds=[kind.value for kind in RigKind],
    presets={"paper": SetPointPresetPublic(band_px=DEFAULT_BAND_PX, target_px=DEFAULT_TARGET_PX)},
    theta_g=THETA_G,
    theta_w_px=THETA_W_PX,
    sensor=SensorPublic(width_px=DEFAULT_PROFILE.width_px, height_px=DEFAULT_PROFILE.height_px,
                        laser_channel=DEFAULT_PROFILE.laser_channel,
                        exposure_ms=DEFAULT_PROFILE.exposure_limits_ms, source="default"),
)
"""The workstation's configuration with the default sensor: constants only, built once
(:func:`read_config` puts the active sensor's limits in)."""


@router.get("/config")
def read_config(manager: ManagerDep) -> ConfigPublic:
    """The constants, the sensor of the active calibration's profile (its size and
    thresholds; the default's without one), and the limits a scan request is held to:
    the camera's exposure range (the queue's last rig's, else the profile's) and a band
    below the profile's theta_w (service/limits.py)."""
    profile, source = manager.calibrations.active_profile()
    sensor = SensorPublic(width_px=profile.width_px, height_px=profile.height_px,
                          laser_channel=profile.laser_channel,
                          exposure_ms=profile.exposure_limits_ms, source=source)
    held = manager.run_limits()
    limits = CONFIG.limits.model_copy(update={"exposure_ms": held.exposure_ms,
                                              "band_px": (BAND_MIN_PX, held.theta_w_px)})
    # a scan that names no band takes the sensor profile's (issue 23)
    defaults = CONFIG.defaults.model_copy(update={"band_px": held.band_px,
                                                  "target_px": held.favourite_px})
    return CONFIG.model_copy(update={"sensor": sensor, "theta_g": profile.theta_g_dn,
                                     "theta_w_px": held.theta_w_px, "limits": limits,
                                     "defaults": defaults})


@router.get("/schema/messages")
def read_messages_schema() -> dict[str, Any]:
    """JSON schema of a ``/ws/scans/{id}`` text message: ``oneOf`` state, frame, frames,
    preview, end (by ``type``)."""
    return messages_json_schema()
