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
    """

    exposure_ms: tuple[float, float]
    exposure_source: str
    theta_w_px: float
    theta_w_source: str


def run_limits(profile: SensorProfile, source: str, rig: RigDescription | None) -> RunLimits:
    """The limits of the sensor ``profile`` (from ``source``), the exposure range of the
    queue's ``rig`` where it has described one with a range (0 < shortest < longest)."""
    exposure, exposure_source = profile.exposure_limits_ms, f"sensor profile, {source}"
    if rig is not None and 0.0 < rig.exposure_limits_ms[0] < rig.exposure_limits_ms[1]:
        exposure, exposure_source = rig.exposure_limits_ms, f"rig {rig.kind}"
    return RunLimits(exposure_ms=(float(exposure[0]), float(exposure[1])),
                     exposure_source=exposure_source, theta_w_px=float(profile.theta_w_px),
                     theta_w_source=f"sensor profile, {source}")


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
