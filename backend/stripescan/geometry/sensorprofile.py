"""A sensor's measured profile: the thresholds of its stripe processing.

The paper's fixed numbers (theta_g = 70 DN, theta_w = 25 px, the 31-pixel window,
C_set = 10 px in [8, 12]) are its own camera's. A :class:`SensorProfile` holds what a
sensor measured of itself (``stripescan profile``, :mod:`stripescan.scan.sensorprofile`)
and travels with its calibration: calibration.json's ``sensor_profile``, read into
:attr:`stripescan.geometry.Calibration.sensor_profile`. A calibration without one
reads as :data:`DEFAULT_PROFILE`, today's constants (the simulated sensor's), so
nothing moves for it.

It lives beside :class:`~stripescan.geometry.Calibration` because it is stored and
loaded with it, and every path that triangulates with a calibration (a rig's own, a
measured file, a recorded run's) then carries its profile without a second file or
argument. Pure: no imports from the rest of the package (geometry's row of the
import table); the defaults are literals, and ``tests/geometry`` holds them equal to
the constants of ``stripe``, ``control`` and the simulator.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

LaserChannel = Literal["red", "green", "blue", "gray"]
LASER_CHANNELS: tuple[LaserChannel, ...] = ("red", "green", "blue", "gray")

PROFILE_FORMAT = "stripescan-sensor-profile/1"

SIM_OFFSET_DN = 37.0
"""The simulated sensor's offset: its black clamp (40 DN) minus its black level (3 DN)."""
OPTIONAL_KEYS = ("source", "offset_dn")
"""Keys a stored profile may lack: ``offset_dn`` came later, and a profile stored before
it reads as :data:`SIM_OFFSET_DN`, as a calibration without a profile does."""


@dataclass(frozen=True)
class SensorProfile:
    """What a sensor measured of itself (units in the names; gray levels on the 0..255
    scale the stripe code reads).

    Attributes:
        width_px, height_px: the image size, px (columns, rows).
        laser_channel: the colour channel that carries the stripe ("gray": a mono camera).
        dark_dn: the dark level: median gray of the pixels away from the stripe, DN.
        noise_dn: the noise floor: standard deviation of those pixels, DN.
        theta_g_dn: least peak gray of an effective column, DN (from dark and noise).
        offset_dn: the offset at which gray is proportional to exposure: a lit
            column's peak plus ``offset_dn`` grows in proportion to the exposure (the fit
            ``peak = a * t - offset_dn`` over frames at two or more exposures), DN. A
            camera with a black clamp has it positive (the clamp minus the dark level),
            one without has ``-dark_dn``.
        widths_px: (5th, 50th, 95th) percentile of the lit columns' widths (GF, 6 sigma,
            on a window that holds the whole stripe) at the working exposure, px.
        theta_w_px: widest profile that gives a centre, px (from the widths).
        width_window_px: the window the GF width needs to hold the stripe, px (odd, at
            least the paper's 31).
        favourite_px: the favourite width (the paper's criterion, sec. 6.2), px.
        band_px: the band around it (+-20 %, the paper's 8..12 around 10), px.
        exposure_limits_ms: the camera's (shortest, longest) exposure, ms.
        source: how it was measured ("default", "sweep: ...", "recording: ...", ...).
    """

    width_px: int = 1280
    height_px: int = 960
    laser_channel: LaserChannel = "gray"
    dark_dn: float = 3.0
    noise_dn: float = 0.0
    theta_g_dn: float = 70.0
    offset_dn: float = SIM_OFFSET_DN
    widths_px: tuple[float, float, float] = (8.0, 10.0, 12.0)
    theta_w_px: float = 25.0
    width_window_px: int = 31
    favourite_px: float = 10.0
    band_px: tuple[float, float] = (8.0, 12.0)
    exposure_limits_ms: tuple[float, float] = (0.05, 50.0)
    source: str = field(default="default")

    def __post_init__(self) -> None:
        problems = _problems(self)
        if problems:
            raise ValueError(f"sensor profile: {problems[0]}")

    def to_dict(self) -> dict[str, Any]:
        """The calibration.json ``sensor_profile`` object (lists for tuples)."""
        out: dict[str, Any] = {"format": PROFILE_FORMAT}
        for key, value in asdict(self).items():
            out[key] = list(value) if isinstance(value, tuple) else value
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SensorProfile:
        """A profile from :meth:`to_dict`'s object.

        Raises:
            ValueError: not an object, a missing or unknown key, a value out of range.
        """
        if not isinstance(data, dict):
            raise ValueError(f"sensor profile: expected an object, got {type(data).__name__}")
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(data) - known - {"format"})
        if unknown:
            raise ValueError(f"sensor profile: unknown key {unknown[0]!r}")
        missing = sorted(known - set(data) - set(OPTIONAL_KEYS))
        if missing:
            raise ValueError(f"sensor profile: missing key {missing[0]!r}")
        try:
            return cls(
                width_px=int(data["width_px"]), height_px=int(data["height_px"]),
                laser_channel=data["laser_channel"], dark_dn=float(data["dark_dn"]),
                noise_dn=float(data["noise_dn"]), theta_g_dn=float(data["theta_g_dn"]),
                offset_dn=float(data.get("offset_dn", SIM_OFFSET_DN)),
                widths_px=_floats(data["widths_px"], 3),
                theta_w_px=float(data["theta_w_px"]),
                width_window_px=int(data["width_window_px"]),
                favourite_px=float(data["favourite_px"]), band_px=_floats(data["band_px"], 2),
                exposure_limits_ms=_floats(data["exposure_limits_ms"], 2),
                source=str(data.get("source", "")))
        except (TypeError, ValueError) as exc:
            if str(exc).startswith("sensor profile"):
                raise
            raise ValueError(f"sensor profile: {exc}") from None

    @property
    def half_window_px(self) -> int:
        """Pixels on each side of the central pixel of :attr:`width_window_px`."""
        return (self.width_window_px - 1) // 2


def _floats(values: Any, n: int) -> Any:
    out = tuple(float(v) for v in values)
    if len(out) != n:
        raise ValueError(f"expected {n} numbers, got {len(out)}")
    return out


def _problems(p: SensorProfile) -> list[str]:
    """What is wrong with a profile (empty: nothing)."""
    out: list[str] = []
    numbers = (p.dark_dn, p.noise_dn, p.theta_g_dn, p.offset_dn, *p.widths_px, p.theta_w_px,
               p.favourite_px, *p.band_px, *p.exposure_limits_ms)
    if not all(math.isfinite(v) for v in numbers):
        out.append("every number must be finite")
    if p.width_px < 1 or p.height_px < 1:
        out.append(f"image size must be positive, got {p.width_px} x {p.height_px}")
    if p.laser_channel not in LASER_CHANNELS:
        out.append(f"laser_channel must be one of {', '.join(LASER_CHANNELS)}, "
                   f"got {p.laser_channel!r}")
    if not 0 <= p.dark_dn < p.theta_g_dn or p.noise_dn < 0:
        out.append(f"need 0 <= dark_dn < theta_g_dn and noise_dn >= 0, got {p.dark_dn:g}, "
                   f"{p.theta_g_dn:g}, {p.noise_dn:g}")
    if not -255 < p.offset_dn < 255:
        out.append(f"need -255 < offset_dn < 255, got {p.offset_dn:g}")
    if p.theta_w_px <= 0 or p.width_window_px < 31 or p.width_window_px % 2 == 0:
        out.append(f"need theta_w_px > 0 and an odd width_window_px >= 31, got "
                   f"{p.theta_w_px:g}, {p.width_window_px}")
    lo, hi = p.band_px
    if not 0 < lo < p.favourite_px < hi:
        out.append(f"need 0 < band lo < favourite < band hi, got {lo:g} < {p.favourite_px:g} "
                   f"< {hi:g}")
    t_lo, t_hi = p.exposure_limits_ms
    if not 0 < t_lo < t_hi:
        out.append(f"need 0 < shortest < longest exposure, got {t_lo:g}, {t_hi:g} ms")
    return out


DEFAULT_PROFILE = SensorProfile()
"""The profile of a calibration that has none: today's constants (the simulated
1280 x 960 sensor, the paper's thresholds)."""
