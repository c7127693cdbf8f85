"""What the request models share: strict bodies, numbers that refuse booleans, the
limits of a run's request (exposure, band, step, speed, names) and their validators."""

from __future__ import annotations

import dataclasses
from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, ValidationInfo, field_validator

from stripescan.control import ControlConfig
from stripescan.recording.records import ScanConfig

EXPOSURE_ENVELOPE_MS: tuple[float, float] = (0.001, 10_000.0)
"""The widest exposure a request may name, ms: a physical envelope. The camera's own
range (its rig's description, else the sensor profile's) is held by the service when
the run is queued (service/limits.py, 422 naming it)."""
BAND_ENVELOPE_MAX_PX = 200.0
"""The band must end below this, px: an envelope (the widest window a sensor profile
may have). The sensor's theta_w (the profile's; the paper's 25 px on the simulated
sensor) is held by the service when the run is queued (service/limits.py)."""
BAND_MIN_PX = ControlConfig().prior_offset_px
"""The band must start above 3 px: the width the secant controller assumes for a
stripe that has just become visible (``ControlConfig.prior_offset_px``)."""
STEP_LIMITS_MM: tuple[float, float] = (0.02, 5.0)
"""Shortest and longest profile spacing a run may ask for, mm."""
SPEED_LIMITS_MM_S: tuple[float, float] = (0.5, 100.0)
"""Slowest and fastest continuous stage motion a run may ask for, mm/s."""


def scan_default(name: str) -> Any:
    """The default of ScanConfig's field ``name``: request bodies take their defaults
    from the scan configuration, so a default is declared once.

    Raises:
        KeyError: ``name`` is not a ScanConfig field with a default.
    """
    value = {f.name: f.default for f in dataclasses.fields(ScanConfig)}[name]
    if value is dataclasses.MISSING:
        raise KeyError(f"ScanConfig.{name} has no default")
    return value


PART_NAME_PATTERN = r"^[a-z0-9_]{1,64}$"
MAX_LABEL_CHARS = 80


def _check_stop_after_start(stop: float | None, info: ValidationInfo) -> float | None:
    start = info.data.get("start_mm")
    if stop is not None and start is not None and stop <= start:
        raise ValueError(f"must be greater than start_mm ({start:g}), got {stop:g}")
    return stop


def _check_band(band: tuple[float, float] | None) -> tuple[float, float] | None:
    if band is None:
        return None
    lo, hi = band
    if not BAND_MIN_PX < lo < hi < BAND_ENVELOPE_MAX_PX:
        raise ValueError(
            f"must be ordered [lo, hi] with {BAND_MIN_PX:g} < lo < hi < {BAND_ENVELOPE_MAX_PX:g} "
            f"px, got [{lo:g}, {hi:g}]"
        )
    return band


def _target_error(target: float, band: tuple[float, float]) -> str | None:
    if band[0] < target < band[1]:
        return None
    return f"must lie strictly inside band_px [{band[0]:g}, {band[1]:g}], got {target:g}"


def _check_target_in_band(target: float | None, info: ValidationInfo) -> float | None:
    band = info.data.get("band_px")
    if target is not None and band is not None and (error := _target_error(target, band)) is not None:
        raise ValueError(error)
    return target


def _no_bool(value: Any) -> Any:
    if isinstance(value, bool):
        raise ValueError("must be an integer, not a boolean")
    return value


Int = Annotated[int, BeforeValidator(_no_bool)]
"""An integer field that takes 3 or 3.0 but not true/false (which pydantic would read
as 1/0)."""


def _number(value: Any) -> Any:
    if isinstance(value, bool) or not isinstance(value, int | float):
        kind = "a boolean" if isinstance(value, bool) else type(value).__name__
        raise ValueError(f"must be a number, not {kind}")
    return value


Float = Annotated[float, BeforeValidator(_number)]
"""A number field of a request: takes 2 or 2.0, but not true/false or "2" (which pydantic
would read as 1/0 and 2)."""


BAND_FIELD_DESCRIPTION = (
    f"ASW band of a valid frame, px, ordered, {BAND_MIN_PX:g} < lo < hi < theta_w (the active "
    "sensor profile's, /api/config's theta_w_px; 422 above it)"
)
TARGET_FIELD_DESCRIPTION = "C_set, px, strictly inside band_px"


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class _RunRequest(_Strict):
    """The rules shared by the bodies that start runs (ScanCreate, CompareCreate): an
    ordered band below theta_w, a set point strictly inside it, a range that ends after
    it starts. Field order matters: band_px before target_px, start_mm before stop_mm."""

    @field_validator("band_px", check_fields=False)
    @classmethod
    def _band_ordered(cls, band: tuple[float, float] | None) -> tuple[float, float] | None:
        return _check_band(band)

    @field_validator("target_px", check_fields=False)
    @classmethod
    def _target_in_band(cls, target: float | None, info: ValidationInfo) -> float | None:
        return _check_target_in_band(target, info)

    @field_validator("stop_mm", check_fields=False)
    @classmethod
    def _stop_after_start(cls, stop: float | None, info: ValidationInfo) -> float | None:
        return _check_stop_after_start(stop, info)


