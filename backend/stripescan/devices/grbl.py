"""A linear stage on a GRBL 1.1 controller over a serial port.

:class:`GrblAxis` is what any one GRBL axis shares (the line protocol, status
reports, a jog confirmed Idle at its target, abort, close), in the axis's own unit;
:class:`GrblStage` is the linear stage on it, ``grbl_rotary.GrblTurntable`` the
rotary axis.

The driver speaks GRBL's line protocol one line at a time: it sends a line and
waits for its ``ok`` or ``error:N`` before the next; position comes from ``?``
status reports (``<Idle|MPos:...|...>``), polled until the controller is Idle
at the target.

Moves are jogs (``$J=G90 G21 X12.000 F600``), not ``G1`` motions, because a jog
can be cancelled at any time with the real-time byte 0x85: GRBL decelerates,
flushes the jog and keeps its position (a ``G1`` can only be stopped with a feed
hold and a reset). A jog past GRBL's own soft limits is refused with
``error:15`` instead of raising ``ALARM:2`` and losing the machine position.

Positions are work coordinates (what ``G90`` moves to): a report's ``WPos``, or
``MPos - WCO`` with the last work offset reported. ``stage_mm = units * mm_per_unit``.
"""

from __future__ import annotations

import re
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Self

import serial

from stripescan.devices.protocols import DeviceError

JOG_CANCEL = b"\x85"
FEED_HOLD = b"!"
SOFT_RESET = b"\x18"
STATUS_QUERY = b"?"

BANNER = re.compile(r"^Grbl (\d+)\.(\d+)(\w*) \['\$' for help\]")
STATUS = re.compile(r"^<([A-Za-z]+)(?::(\d+))?\|(.*)>$")

GRBL_ERRORS = {
    1: "expected a command letter", 2: "bad number format", 3: "invalid '$' statement",
    4: "negative value", 5: "homing is not enabled ($22)", 6: "step pulse under 3 us",
    7: "EEPROM read failed", 8: "'$' command only valid when Idle",
    9: "G-code locked out during alarm or jog state", 10: "soft limits need homing enabled",
    11: "line too long", 12: "step rate over 30 kHz", 13: "safety door open",
    14: "line exceeds EEPROM", 15: "jog target exceeds machine travel ($130)",
    16: "invalid jog command", 17: "laser mode requires PWM output", 20: "unsupported command",
    22: "feed rate not set", 23: "command needs an integer", 24: "two commands need the same axis",
    33: "invalid motion target",
}
"""GRBL 1.1 ``error:N`` meanings (the common ones)."""

GRBL_ALARMS = {
    1: "hard limit triggered (position lost: re-home)",
    2: "soft limit: target beyond machine travel",
    3: "reset while in motion (position lost: re-home)",
    4: "probe not in the expected state", 5: "probe did not contact",
    6: "homing reset", 7: "homing: safety door opened",
    8: "homing: pull-off did not clear the switch", 9: "homing: limit switch not found",
}
"""GRBL 1.1 ``ALARM:N`` meanings."""


def error_text(code: int) -> str:
    """``error:N (meaning)`` for a GRBL error code."""
    return f"error:{code} ({GRBL_ERRORS.get(code, 'see the GRBL error table')})"


def alarm_text(code: int | None) -> str:
    """``ALARM:N (meaning)`` for a GRBL alarm code (None: the code is not known)."""
    if code is None:
        return "alarm state (send $H to home or $X to unlock)"
    return f"ALARM:{code} ({GRBL_ALARMS.get(code, 'see the GRBL alarm table')})"


@dataclass(frozen=True)
class GrblStatus:
    """One parsed ``?`` status report.

    Attributes:
        state: ``Idle``, ``Run``, ``Jog``, ``Hold``, ``Alarm``, ``Door``, ``Home``, ...
        position: work position along the stage axis, machine units.
    """

    state: str
    position: float


@dataclass(frozen=True)
class GrblTimeouts:
    """How long the driver waits, s (tests shorten them).

    Attributes:
        banner_s: for the start-up banner after opening the port.
        reset_after_s: before sending a soft reset (0x18) when no banner came by
            itself (a controller that does not reset when the port opens).
        command_s: for ``ok``/``error`` after a line, and for a status report.
        homing_s: for ``$H`` to finish.
        move_margin_s: added to a move's travel time (distance / feed, x 1.5)
            before the move counts as stalled.
        poll_s: between two ``?`` while a move runs.
    """

    banner_s: float = 5.0
    reset_after_s: float = 2.0
    command_s: float = 2.0
    homing_s: float = 60.0
    move_margin_s: float = 2.0
    poll_s: float = 0.05


AXES = "XYZABC"
"""GRBL's axis letters in status-report order (stock GRBL 1.1 has X, Y, Z; 4- to
6-axis firmwares such as grblHAL add A, B, C)."""


class GrblAxis:
    """One axis of a GRBL 1.1 controller over a serial port: the line protocol,
    status reports, a jog confirmed Idle at its target, abort, close.

    Positions are in the axis's own unit (``unit``: ``mm`` for a stage, ``deg`` for a
    turntable), ``per_unit`` of them per GRBL unit; the subclass says what a move is.

    Args:
        port: serial device or pyserial URL.
        who: how errors name the device (``stage``, ``turntable``).
        unit: the unit of positions (``mm``, ``deg``).
        axis: the GRBL axis letter (one of :data:`AXES`).
        per_unit: device units per GRBL unit (negative: reversed), != 0.
        feed_per_min: feed rate of every move, device units/min, > 0.
        tolerance: how close to the target a finished move must be, device units.
        home: run the homing cycle (``$H``) after connecting.
        home_hint: what the alarm-after-connect error tells the operator to set.
        baud, timeouts, open_port: as for :class:`GrblStage`.

    Raises:
        DeviceError: the port does not open, no banner, an alarm, homing failed.
    """

    def __init__(self, port: str, *, who: str, unit: str, axis: str, per_unit: float,
                 feed_per_min: float, tolerance: float, home: bool, home_hint: str,
                 baud: int = 115200, timeouts: GrblTimeouts | None = None,
                 open_port: Callable[..., Any] = serial.serial_for_url) -> None:
        self.port_name = port
        self.axis = axis.upper()
        self.timeouts = timeouts or GrblTimeouts()
        self._who, self._unit, self._home_hint = who, unit, home_hint
        self._per_unit = float(per_unit)
        self._feed_per_min = float(feed_per_min)
        self._tolerance = float(tolerance)
        self._write_lock = threading.Lock()
        self._io_lock = threading.Lock()
        self._abort = threading.Event()
        self._moving = False
        self._buffer = b""
        self._wco = 0.0
        self._alarm: int | None = None
        self.version = ""
        try:
            self._port = open_port(port, baudrate=baud, timeout=0.02, write_timeout=1.0)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise DeviceError(f"{who}: cannot open serial port {port}: {exc}") from exc
        try:
            self._connect(home)
        except BaseException:
            self._port.close()
            raise

    def _fmt(self, value: float) -> str:
        return f"{value:.3f} {self._unit}"

    def _position(self) -> float:
        """Where the axis is now (a fresh status report), device units."""
        with self._io_lock:
            return self._status().position * self._per_unit

    def _move(self, plan: Callable[[float], float]) -> tuple[float, float]:
        """Jog to ``plan(start)`` (device units) and wait until Idle there; (start, reached).

        ``plan`` sees the position before the move and may raise DeviceError (nothing
        is sent then).

        Raises:
            DeviceError: ``plan``'s, an alarm before or during the move, ``error:N``,
                a stall (not Idle in time), a stop short of the target, an abort.
        """
        with self._io_lock:
            before = self._status()
            start = before.position * self._per_unit
            target = plan(start)
            if before.state == "Alarm":
                raise DeviceError(f"{self._who}: GRBL is in {alarm_text(self._alarm)}; no move "
                                  f"to {self._fmt(target)} until it is homed or unlocked")
            self._abort.clear()
            self._moving = True
            try:
                self._command(f"$J=G90 G21 {self.axis}{target / self._per_unit:.4f} "
                              f"F{self._feed_per_min * abs(1 / self._per_unit):.3f}",
                              self.timeouts.command_s)
                reached = self._wait_idle(target, abs(target - start))
            finally:
                self._moving = False
        return start, reached

    # -- abort and close ----------------------------------------------------------
    def abort(self) -> None:
        """Cancel the running move (jog-cancel 0x85); its move raises DeviceError.

        Safe from any thread; a no-op once closed. The flag and the byte go together
        under the write lock, so a move that sees the flag and closes the port (its
        run ends) cannot close it before the byte is out."""
        with self._write_lock:
            self._abort.set()
            if self._port.is_open:
                self._write_locked(JOG_CANCEL)

    def close(self) -> None:
        """Stop any move (jog-cancel and feed hold) and close the port."""
        if not self._port.is_open:
            return
        if self._moving:
            self.abort()
            self._write(FEED_HOLD)
        # Let a move running on another thread see the abort before the port goes.
        locked = self._io_lock.acquire(timeout=2 * self.timeouts.command_s)
        try:
            with self._write_lock:
                self._port.close()
        finally:
            if locked:
                self._io_lock.release()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def send(self, line: str) -> list[str]:
        """Send one line (``$$``, ``$I``, ``G1 ...``) and return the lines before its ``ok``.

        Raises:
            DeviceError: ``error:N``, an alarm, no answer in time.
        """
        with self._io_lock:
            return self._command(line, self.timeouts.command_s)

    # -- connection ---------------------------------------------------------------
    def _connect(self, home: bool) -> None:
        t = self.timeouts
        t0 = time.monotonic()
        line = self._read_until(lambda s: BANNER.match(s) is not None,
                                min(t.reset_after_s, t.banner_s), raise_alarms=False)
        if line is None:
            self._write(SOFT_RESET)
            line = self._read_until(lambda s: BANNER.match(s) is not None,
                                    t.banner_s - (time.monotonic() - t0), raise_alarms=False)
        if line is None:
            raise DeviceError(f"{self._who}: no GRBL banner on {self.port_name} within "
                              f"{t.banner_s:g} s (wrong port or baud, or not a GRBL controller)")
        m = BANNER.match(line)
        assert m is not None
        self.version = line.split()[1]
        if (int(m.group(1)), int(m.group(2))) < (1, 1):
            raise DeviceError(f"{self._who}: GRBL {self.version} on {self.port_name}; 1.1 is "
                              "needed (jogging, real-time jog cancel)")
        self._alarm = None
        if home:
            self._command("$H", t.homing_s)
        state = self._status()
        if state.state == "Alarm":
            raise DeviceError(f"{self._who}: GRBL is in {alarm_text(self._alarm)} after "
                              f"connecting; home it ({self._home_hint}) or unlock it ($X) "
                              "after checking the axis")

    def _wait_idle(self, target: float, distance: float) -> float:
        """Poll status reports until Idle at ``target``; the position reached, device units."""
        t = self.timeouts
        budget_s = 1.5 * distance / (self._feed_per_min / 60.0) + t.move_margin_s
        deadline = time.monotonic() + budget_s
        while True:
            status = self._status()
            here = status.position * self._per_unit
            if self._abort.is_set():
                raise DeviceError(f"{self._who}: move to {self._fmt(target)} aborted at "
                                  f"{self._fmt(here)}")
            if status.state == "Idle":
                if abs(here - target) > self._tolerance:
                    raise DeviceError(f"{self._who}: stopped at {self._fmt(here)}, "
                                      f"{target - here:+.3f} {self._unit} from the target "
                                      f"{self._fmt(target)}")
                return here
            if time.monotonic() > deadline:
                self._write(JOG_CANCEL)
                raise DeviceError(f"{self._who}: stalled at {self._fmt(here)} on the way to "
                                  f"{self._fmt(target)} (state {status.state}, not Idle after "
                                  f"{budget_s:.2f} s)")
            time.sleep(t.poll_s)


    # -- lines ----------------------------------------------------------------------
    def _command(self, line: str, timeout_s: float) -> list[str]:
        """Send a line, wait for ``ok``; the other lines received before it."""
        self._write(line.encode("ascii") + b"\n")
        got: list[str] = []
        deadline = time.monotonic() + timeout_s
        while True:
            reply = self._read_line(deadline)
            if reply is None:
                raise DeviceError(f"{self._who}: no answer from GRBL to {line!r} within "
                              f"{timeout_s:g} s")
            if reply == "ok":
                return got
            if reply.startswith("error:"):
                raise DeviceError(f"{self._who}: GRBL refused {line!r}: "
                                  f"{error_text(_code(reply))}")
            got.append(reply)

    def _status(self) -> GrblStatus:
        """Ask for a status report (``?``) and parse it.

        Raises:
            DeviceError: an alarm state, no report in time.
        """
        self._write(STATUS_QUERY)
        line = self._read_until(lambda s: STATUS.match(s) is not None, self.timeouts.command_s)
        if line is None:
            raise DeviceError(f"{self._who}: no status report from GRBL within "
                              f"{self.timeouts.command_s:g} s")
        status = self._parse_status(line)
        if status.state == "Alarm" and self._moving:
            raise DeviceError(f"{self._who}: GRBL {alarm_text(self._alarm)} during a move "
                              f"(at {self._fmt(status.position * self._per_unit)})")
        return status

    def _parse_status(self, line: str) -> GrblStatus:
        m = STATUS.match(line)
        assert m is not None
        fields = dict(f.split(":", 1) for f in m.group(3).split("|") if ":" in f)
        i = AXES.index(self.axis)
        if "WCO" in fields:
            self._wco = _axis_value(fields["WCO"], i, self._who, line)
        if "WPos" in fields:
            pos = _axis_value(fields["WPos"], i, self._who, line)
        elif "MPos" in fields:
            pos = _axis_value(fields["MPos"], i, self._who, line) - self._wco
        else:
            raise DeviceError(f"{self._who}: status report without a position: {line!r}")
        return GrblStatus(state=m.group(1), position=pos)

    def _read_until(self, match: Callable[[str], bool], timeout_s: float, *,
                    raise_alarms: bool = True) -> str | None:
        """Read lines until one matches (returned) or the time is up (None)."""
        deadline = time.monotonic() + max(timeout_s, 0.0)
        while (line := self._read_line(deadline, raise_alarms=raise_alarms)) is not None:
            if match(line):
                return line
        return None

    def _read_line(self, deadline: float, *, raise_alarms: bool = True) -> str | None:
        """The next non-empty line (``\\r\\n`` stripped), None at the deadline.

        Raises:
            DeviceError: an ``ALARM:N`` line (when ``raise_alarms``).
        """
        while True:
            head, sep, rest = self._buffer.partition(b"\n")
            if sep:
                self._buffer = rest
                line = head.decode("ascii", "replace").strip()
                if line.startswith("ALARM:"):
                    self._alarm = _code(line)
                    if raise_alarms:
                        raise DeviceError(f"{self._who}: GRBL {alarm_text(self._alarm)}")
                if line:
                    return line
                continue
            if time.monotonic() > deadline:
                return None
            try:
                chunk = self._port.read(max(1, self._port.in_waiting))
            except (serial.SerialException, OSError) as exc:
                raise DeviceError(f"{self._who}: serial port {self.port_name} failed: "
                                  f"{exc}") from exc
            self._buffer += chunk

    def _write(self, data: bytes) -> None:
        with self._write_lock:
            self._write_locked(data)

    def _write_locked(self, data: bytes) -> None:
        try:
            self._port.write(data)
            self._port.flush()
        except (serial.SerialException, OSError) as exc:
            raise DeviceError(f"{self._who}: serial port {self.port_name} failed: "
                              f"{exc}") from exc


class GrblStage(GrblAxis):
    """A linear stage on one axis of a GRBL 1.1 controller (the Stage protocol).

    Args:
        port: serial device (``/dev/ttyUSB0``, ``/dev/ttyACM0``) or a pyserial URL.
        baud: serial speed (GRBL 1.1: 115200).
        axis: the GRBL axis that carries the part (``X``, ``Y`` or ``Z``).
        feed_mm_min: feed rate of every move, mm/min.
        limits_mm: soft limits of the stage, mm; a move outside is refused before
            it is sent.
        home: run the homing cycle (``$H``) after connecting.
        mm_per_unit: stage mm per GRBL unit (1 when GRBL's $100 is set for mm;
            negative turns the direction round).
        tolerance_mm: how close to the target a finished move must be, mm.
        timeouts: waiting times (see :class:`GrblTimeouts`).
        open_port: makes the serial port (injectable; ``serial.serial_for_url``).

    Raises:
        DeviceError: the port does not open, no banner, an alarm, homing failed.
    """

    def __init__(self, port: str, *, baud: int = 115200, axis: str = "X",
                 feed_mm_min: float = 600.0, limits_mm: tuple[float, float] = (0.0, 100.0),
                 home: bool = False, mm_per_unit: float = 1.0, tolerance_mm: float = 0.01,
                 timeouts: GrblTimeouts | None = None,
                 open_port: Callable[..., Any] = serial.serial_for_url) -> None:
        if axis.upper() not in ("X", "Y", "Z"):
            raise ValueError(f"stage axis must be X, Y or Z, got {axis!r}")
        if not feed_mm_min > 0 or mm_per_unit == 0 or not limits_mm[0] < limits_mm[1]:
            raise ValueError(f"need feed > 0, mm_per_unit != 0 and limits lo < hi, got "
                             f"{feed_mm_min}, {mm_per_unit}, {limits_mm}")
        self.feed_mm_min = float(feed_mm_min)
        self.mm_per_unit = float(mm_per_unit)
        self.tolerance_mm = float(tolerance_mm)
        self._limits = (float(limits_mm[0]), float(limits_mm[1]))
        super().__init__(port, who="stage", unit="mm", axis=axis, per_unit=mm_per_unit,
                         feed_per_min=feed_mm_min, tolerance=tolerance_mm, home=home,
                         home_hint="stage_home", baud=baud, timeouts=timeouts,
                         open_port=open_port)

    @property
    def position_mm(self) -> float:
        """Where the stage is now (a fresh status report), mm."""
        return self._position()

    @property
    def limits_mm(self) -> tuple[float, float]:
        return self._limits

    @property
    def max_speed_mm_s(self) -> float:
        return self.feed_mm_min / 60.0

    def move_to(self, position_mm: float) -> float:
        """Move (blocking) until GRBL reports Idle at the target; the distance travelled, mm.

        Raises:
            DeviceError: outside the soft limits (nothing sent), ``error:N``, an alarm,
                a stall (not Idle in time), a stop short of the target, an abort.
        """
        lo, hi = self._limits
        if not lo - 1e-9 <= position_mm <= hi + 1e-9:
            raise DeviceError(f"stage: {position_mm:.3f} mm is outside the soft limits "
                              f"[{lo}, {hi}] mm (nothing sent)")
        start, reached = self._move(lambda _: position_mm)
        return abs(reached - start)


def _axis_value(values: str, i: int, who: str, line: str) -> float:
    """The ``i``-th of a report's comma-separated axis values.

    Raises:
        DeviceError: the report has fewer axes (a 3-axis GRBL asked for its A axis).
    """
    parts = values.split(",")
    if i >= len(parts):
        raise DeviceError(f"{who}: GRBL reports {len(parts)} axes, no {AXES[i]} axis: {line!r} "
                          f"(stock GRBL 1.1 has X, Y, Z; A needs a 4-axis firmware such as "
                          f"grblHAL)")
    return float(parts[i])


def _code(line: str) -> int:
    try:
        return int(line.split(":", 1)[1])
    except ValueError:
        return -1
