"""The active sensor's limits of a run request: its exposure range and theta_w.

The request models (schemas/) hold a wide physical envelope only; the service holds a
request to the sensor that runs it (docs/reliability.md):

- **exposure**: the camera's range as the queue's rig described itself
  (:attr:`~stripescan.devices.protocols.RigDescription.exposure_limits_ms`, recorded
  when the queue opened it), else the sensor profile's ``exposure_limits_ms``;
- **band**: its top must stay below the profile's ``theta_w_px`` (a wider profile
  gives no centre, and the controllers take a wider ASW for over-exposed).

A request outside them is 422 naming the limits and where they come from.
"""

from __future__ import annotations

from dataclasses import dataclass

from stripescan.devices import RigDescription
from stripescan.geometry.sensorprofile import SensorProfile
from stripescan.service.errors import InvalidRequest


@dataclass(frozen=True)
class RunLimits:
    """What a run request is held to.

    Attributes:
        exposure_ms: the camera's (shortest, longest) exposure, ms.
        exposure_source: where they come from ("rig <kind>", or the profile's source).
        theta_w_px: the band's top must stay below it, px.
        theta_w_source: where it comes from (the profile's source).
        favourite_px, band_px: the profile's favourite width and band: the set point
            and band of a run that names none (the paper's 10 and [8, 12] px on the
            default profile).
    """

    exposure_ms: tuple[float, float]
    exposure_source: str
    theta_w_px: float
    theta_w_source: str
    favourite_px: float = 10.0
    band_px: tuple[float, float] = (8.0, 12.0)


def run_limits(profile: SensorProfile, source: str, rig: RigDescription | None) -> RunLimits:
    """The limits of the sensor ``profile`` (from ``source``), the exposure range of the
    queue's ``rig`` where it has described one with a range (0 < shortest < longest)."""
    exposure, exposure_source = profile.exposure_limits_ms, f"sensor profile, {source}"
    if rig is not None and 0.0 < rig.exposure_limits_ms[0] < rig.exposure_limits_ms[1]:
        exposure, exposure_source = rig.exposure_limits_ms, f"rig {rig.kind}"
    return RunLimits(exposure_ms=(float(exposure[0]), float(exposure[1])),
                     exposure_source=exposure_source, theta_w_px=float(profile.theta_w_px),
                     theta_w_source=f"sensor profile, {source}",
                     favourite_px=float(profile.favourite_px),
                     band_px=(float(profile.band_px[0]), float(profile.band_px[1])))


def set_point_of(limits: RunLimits, band_px: tuple[float, float] | None,
                 target_px: float | None) -> tuple[tuple[float, float], float]:
    """The band and set point of a run request: what it names, the sensor profile's
    band and favourite width where it names none (issue 23: the sensor's own band).

    Raises:
        InvalidRequest: the set point does not lie strictly inside the band.
    """
    band = limits.band_px if band_px is None else (float(band_px[0]), float(band_px[1]))
    target = limits.favourite_px if target_px is None else float(target_px)
    if not band[0] < target < band[1]:
        source = limits.theta_w_source.removeprefix("sensor profile, ")
        whose = "" if band_px is not None else f" (the sensor profile's band, {source})"
        raise InvalidRequest("target_px", f"must lie strictly inside band_px [{band[0]:g}, "
                             f"{band[1]:g}]{whose}, got {target:g}")
    return band, target


def check_request(limits: RunLimits, *, band_px: tuple[float, float],
                  exposure_ms: float | None = None) -> None:
    """Hold a request's exposure (None: none asked for) and band to ``limits``.

    Raises:
        InvalidRequest: outside them (422 naming the limits).
    """
    lo, hi = limits.exposure_ms
    if exposure_ms is not None and not lo <= exposure_ms <= hi:
        raise InvalidRequest("exposure_ms", f"must lie in [{lo:g}, {hi:g}] ms (the camera's, "
                             f"{limits.exposure_source}), got {exposure_ms:g}")
    if not band_px[1] < limits.theta_w_px:
        raise InvalidRequest("band_px", f"must end below theta_w = {limits.theta_w_px:g} px "
                             f"({limits.theta_w_source}), got [{band_px[0]:g}, {band_px[1]:g}]")
