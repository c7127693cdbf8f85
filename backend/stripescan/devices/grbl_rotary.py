"""A turntable on a rotary axis of a GRBL controller: moves in degrees with wrap-around.

The axis is a GRBL axis driving a stepper turntable: Y of a stock 3-axis GRBL 1.1
(its ``$101`` steps per unit set for the table), or A of a 4-axis firmware
(grblHAL, Grbl-Mega-5X). ``units_per_deg`` is GRBL units per degree of the plate
(1 when ``$101`` is steps per degree; see docs/hardware.md).

Angles wrap: :meth:`GrblTurntable.rotate_to` takes any angle, reads it modulo 360
and turns to it ``direction``'s way: ``shortest`` (the default; a half turn goes
the positive way), ``positive`` or ``negative`` (always one way round: a gear's
backlash taken up from the same side, or a cable that must not wind one way).
GRBL keeps the unwrapped position (a full turn forward adds 360 deg to it);
:attr:`~GrblTurntable.angle_deg` is it modulo 360, :attr:`~GrblTurntable.position_deg`
is it whole. Where ``limits_deg`` is set (a cable that allows a turn and a bit),
the unwrapped position stays inside it: the shortest way goes the other way round
when it would leave the limits, a fixed direction refuses (nothing sent).
Moves are jogs, cancelled by the jog-cancel byte 0x85 (:meth:`GrblAxis.abort`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Literal

import serial

from stripescan.devices.grbl import AXES, GrblAxis, GrblTimeouts
from stripescan.devices.protocols import DeviceError

Direction = Literal["shortest", "positive", "negative"]
"""Which way :meth:`GrblTurntable.rotate_to` turns to an angle."""

DIRECTIONS: tuple[Direction, ...] = ("shortest", "positive", "negative")

FULL_TURN_DEG = 360.0


def wrap_deg(angle_deg: float) -> float:
    """``angle_deg`` modulo 360, in [0, 360)."""
    a = math.fmod(angle_deg, FULL_TURN_DEG)
    a = a + FULL_TURN_DEG if a < 0 else a
    return 0.0 if a >= FULL_TURN_DEG - 1e-9 else a


def rotary_target(angle_deg: float, *, from_deg: float, direction: Direction = "shortest",
                  limits_deg: tuple[float, float] | None = None,
                  tolerance_deg: float = 0.01) -> float:
    """The unwrapped position to jog to so that the plate is at ``angle_deg`` (mod 360).

    Args:
        angle_deg: the angle wanted, any value (read modulo 360), deg.
        from_deg: the unwrapped position now, deg.
        direction: ``shortest`` (a half turn goes the positive way), ``positive``,
            ``negative``.
        limits_deg: (lo, hi) the unwrapped position must stay in (None: no limits).
        tolerance_deg: an angle this close to the present one is no move (not a full
            turn of a fixed direction).

    Raises:
        DeviceError: no way of ``direction`` ends inside ``limits_deg``.
    """
    ahead = wrap_deg(angle_deg - from_deg)  # [0, 360): how far the positive way
    if ahead < tolerance_deg or ahead > FULL_TURN_DEG - tolerance_deg:
        return from_deg
    forward, backward = from_deg + ahead, from_deg + ahead - FULL_TURN_DEG
    ways = {"positive": [forward], "negative": [backward],
            "shortest": [forward, backward] if ahead <= 180.0 else [backward, forward]}
    for candidate in ways[direction]:
        if limits_deg is None or limits_deg[0] - 1e-9 <= candidate <= limits_deg[1] + 1e-9:
            return candidate
    lo, hi = limits_deg or (-math.inf, math.inf)
    raise DeviceError(f"turntable: {wrap_deg(angle_deg):.3f} deg is outside the limits "
                      f"[{lo}, {hi}] deg turning {direction} from {from_deg:.3f} deg "
                      f"(nothing sent)")


class GrblTurntable(GrblAxis):
    """A stepper turntable on one axis of a GRBL controller, in degrees.

    Args:
        port: serial device or pyserial URL.
        axis: the GRBL axis of the table: ``Y`` (stock GRBL), ``A`` (4-axis firmware),
            or any of ``X Y Z A B C``.
        units_per_deg: GRBL units per degree of the plate (1 when the axis's
            ``$10x`` is steps per degree; negative turns the direction round), != 0.
        feed_deg_min: speed of every move, deg/min (GRBL's F is this x |units_per_deg|).
        direction: which way :meth:`rotate_to` turns (see :data:`Direction`).
        limits_deg: (lo, hi) of the unwrapped position, deg (None: turns without end).
        home: run the homing cycle (``$H``) after connecting (a switch on the plate).
        tolerance_deg: how close to the target a finished move must be, deg.
        baud, timeouts, open_port: as for :class:`~stripescan.devices.grbl.GrblStage`.

    Raises:
        ValueError: a bad axis, scale, feed, direction or limits (nothing opened).
        DeviceError: the port does not open, no banner, an alarm, homing failed.
    """

    def __init__(self, port: str, *, axis: str = "A", units_per_deg: float = 1.0,
                 feed_deg_min: float = 3600.0, direction: Direction = "shortest",
                 limits_deg: tuple[float, float] | None = None, home: bool = False,
                 tolerance_deg: float = 0.01, baud: int = 115200,
                 timeouts: GrblTimeouts | None = None,
                 open_port: Callable[..., Any] = serial.serial_for_url) -> None:
        if len(axis) != 1 or axis.upper() not in AXES:
            raise ValueError(f"turntable axis must be one of {', '.join(AXES)}, got {axis!r}")
        if direction not in DIRECTIONS:
            raise ValueError(f"turntable direction must be one of {', '.join(DIRECTIONS)}, "
                             f"got {direction!r}")
        if not feed_deg_min > 0 or units_per_deg == 0 or not tolerance_deg > 0:
            raise ValueError(f"need feed > 0, units_per_deg != 0 and tolerance > 0, got "
                             f"{feed_deg_min}, {units_per_deg}, {tolerance_deg}")
        if limits_deg is not None and not limits_deg[0] < limits_deg[1]:
            raise ValueError(f"turntable limits need lo < hi, got {limits_deg}")
        self.units_per_deg = float(units_per_deg)
        self.feed_deg_min = float(feed_deg_min)
        self.direction: Direction = direction
        self.tolerance_deg = float(tolerance_deg)
        self._limits = None if limits_deg is None else (float(limits_deg[0]),
                                                         float(limits_deg[1]))
        super().__init__(port, who="turntable", unit="deg", axis=axis,
                         per_unit=1.0 / units_per_deg, feed_per_min=feed_deg_min,
                         tolerance=tolerance_deg, home=home, home_hint="home=True",
                         baud=baud, timeouts=timeouts, open_port=open_port)

    @property
    def position_deg(self) -> float:
        """The unwrapped position now (a fresh status report), deg."""
        return self._position()

    @property
    def angle_deg(self) -> float:
        """The plate's angle now, in [0, 360) deg."""
        return wrap_deg(self.position_deg)

    @property
    def limits_deg(self) -> tuple[float, float] | None:
        """(lo, hi) of the unwrapped position, deg (None: no limits)."""
        return self._limits

    @property
    def max_speed_deg_s(self) -> float:
        return self.feed_deg_min / 60.0

    def rotate_to(self, angle_deg: float) -> float:
        """Turn (blocking) to ``angle_deg`` (mod 360) the configured way, until GRBL
        reports Idle there; the signed degrees turned (positive: the axis's + way).

        Raises:
            DeviceError: no way inside the limits (nothing sent), ``error:N``, an alarm,
                a stall, a stop short of the target, an abort.
        """
        start, reached = self._move(lambda here: rotary_target(
            angle_deg, from_deg=here, direction=self.direction, limits_deg=self._limits,
            tolerance_deg=self.tolerance_deg))
        return reached - start

    def rotate_by(self, delta_deg: float) -> float:
        """Turn (blocking) by ``delta_deg`` (any size: 720 is two turns); the signed
        degrees turned.

        Raises:
            DeviceError: the end is outside the limits (nothing sent), and as
                :meth:`rotate_to`.
        """
        start, reached = self._move(lambda here: self._inside(here + delta_deg))
        return reached - start

    def _inside(self, target_deg: float) -> float:
        if self._limits is not None:
            lo, hi = self._limits
            if not lo - 1e-9 <= target_deg <= hi + 1e-9:
                raise DeviceError(f"turntable: {target_deg:.3f} deg is outside the limits "
                                  f"[{lo}, {hi}] deg (nothing sent)")
        return target_deg


class TurntableStage:
    """A :class:`GrblTurntable` as the scan loop's stage (the Stage protocol): on a
    rotary rig the protocol's ``mm`` are the plate's degrees. ``move_to`` turns to an
    angle (any value, read modulo 360, the table's ``direction``) and returns the
    degrees turned; ``position_mm`` is the angle in [0, 360); the limits are one turn.
    """

    def __init__(self, table: GrblTurntable) -> None:
        self.table = table

    @property
    def position_mm(self) -> float:
        return self.table.angle_deg

    @property
    def limits_mm(self) -> tuple[float, float]:
        return (0.0, FULL_TURN_DEG)

    @property
    def max_speed_mm_s(self) -> float:
        return self.table.max_speed_deg_s

    @property
    def speed_mm_s(self) -> float:
        return self.table.max_speed_deg_s

    def move_to(self, position_mm: float) -> float:
        return abs(self.table.rotate_to(position_mm))

    def abort(self) -> None:
        self.table.abort()

    def close(self) -> None:
        self.table.close()
