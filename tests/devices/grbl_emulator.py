"""A GRBL 1.1 protocol emulator on a pseudo-terminal, for the GRBL driver's tests.

The driver opens the slave side by its device name (``emulator.port``) through
the real pyserial stack; a thread reads the master side byte by byte, answers
real-time bytes (``?``, 0x85, ``!``, ``~``, 0x18) at once and lines with
``ok``/``error:N``. Motion is a straight line at the feed rate over wall time,
so status reports show ``MPos`` advancing until the move ends and GRBL is Idle.

Axes are X, Y, Z (stock GRBL 1.1) or, with ``axes="XYZA"``, a 4-axis firmware's
(grblHAL, Grbl-Mega-5X: A is a rotary axis in degrees, reported as a fourth value).
"""

from __future__ import annotations

import os
import re
import threading
import time
import tty
from dataclasses import dataclass, field

BANNER = b"\r\nGrbl 1.1h ['$' for help]\r\n"
UNLOCK_MSG = b"[MSG:'$H'|'$X' to unlock]\r\n"
AXES = "XYZABC"


@dataclass
class Faults:
    """What goes wrong (all off by default).

    Attributes:
        no_banner: never print the start-up banner (not even after a reset).
        refuse_moves: answer every jog and G0/G1 with ``error:9``.
        alarm_during_move: ``ALARM:1`` (hard limit) this far into the next move, mm.
        stall_at: the next move stops this far into it, mm, and never reports Idle
            (its state stays Jog or Run).
    """

    no_banner: bool = False
    refuse_moves: bool = False
    alarm_during_move: float | None = None
    stall_at: float | None = None


@dataclass
class _Move:
    start: list[float]
    target: list[float]
    feed_mm_min: float
    t0: float
    stall_at: float | None = None

    def position(self, now: float) -> tuple[list[float], bool]:
        """(machine position, done) at wall time ``now``."""
        dist = sum((b - a) ** 2 for a, b in zip(self.start, self.target, strict=True)) ** 0.5
        travelled = (now - self.t0) * self.feed_mm_min / 60.0
        limit = dist if self.stall_at is None else min(dist, self.stall_at)
        f = 1.0 if dist == 0 else min(travelled, limit) / dist
        pos = [a + f * (b - a) for a, b in zip(self.start, self.target, strict=True)]
        return pos, self.stall_at is None and travelled >= dist


@dataclass
class GrblEmulator:
    """GRBL 1.1 on a pty: jogs, G0/G1, ``$H``, ``$X``, soft limits, faults.

    Attributes:
        travel: machine travel of every axis (min, max), machine units; outside: soft
            limit.
        axes: the axis letters it has, in report order (``XYZ``, ``XYZA``).
        axis_travel: travel of single axes, overriding ``travel`` (``{"A": (-10, 370)}``).
        soft_limits: $20: moves beyond the travel are refused (jog: ``error:15``;
            G0/G1: ``ALARM:2``); off, any axis turns without end (a turntable).
        homing: homing enabled ($22=1): boots in Alarm until ``$H`` or ``$X``.
        homing_s: how long ``$H`` takes, s.
        wco: work coordinate offset per axis (MPos - WPos), machine units (missing
            trailing axes: 0).
        faults: see :class:`Faults`.
        realtime: every real-time byte received, in order.
        lines: every line received, in order.
    """

    travel: tuple[float, float] = (0.0, 200.0)
    axes: str = "XYZ"
    axis_travel: dict[str, tuple[float, float]] = field(default_factory=dict)
    soft_limits: bool = True
    homing: bool = False
    homing_s: float = 0.05
    wco: tuple[float, float, float] = (0.0, 0.0, 0.0)
    faults: Faults = field(default_factory=Faults)
    realtime: list[bytes] = field(default_factory=list)
    lines: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line editing before pyserial opens it
        self.port = os.ttyname(self._slave)
        self.mpos = [0.0] * len(self.axes)
        self.state = "Alarm" if self.homing else "Idle"
        self.move: _Move | None = None
        self._reports = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    # -- lifecycle ------------------------------------------------------------------
    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        os.close(self._master)
        os.close(self._slave)

    def __enter__(self) -> GrblEmulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- I/O ------------------------------------------------------------------------
    def _send(self, data: bytes) -> None:
        os.write(self._master, data)

    def _serve(self) -> None:
        import select

        line = b""
        while not self._stop.is_set():
            ready, _, _ = select.select([self._master], [], [], 0.01)
            with self._lock:
                self._advance()
            if not ready:
                continue
            try:
                data = os.read(self._master, 256)
            except OSError:
                return
            for byte in (data[i:i + 1] for i in range(len(data))):
                if byte in (b"?", b"\x85", b"!", b"~", b"\x18"):
                    self._realtime(byte)
                elif byte == b"\n":
                    self._line(line.decode("ascii").strip())
                    line = b""
                elif byte != b"\r":
                    line += byte

    def _realtime(self, byte: bytes) -> None:
        with self._lock:
            self.realtime.append(byte)
            if byte == b"?":
                self._send(self._report())
            elif byte == b"\x85" and self.state == "Jog":
                self._stop_move()
            elif byte == b"!" and self.state in ("Run", "Jog"):
                self._stop_move("Hold:0")
            elif byte == b"~" and self.state.startswith("Hold"):
                self.state = "Idle"
            elif byte == b"\x18":
                self._reset()

    def _reset(self) -> None:
        if self.move is not None:  # a reset in motion loses the position
            self._stop_move()
            self.state = "Alarm"
            self._send(b"ALARM:3\r\n")
        elif self.homing:
            self.state = "Alarm"
        if not self.faults.no_banner:
            self._send(BANNER + (UNLOCK_MSG if self.state == "Alarm" else b""))

    def _report(self) -> bytes:
        mpos = ",".join(f"{v:.3f}" for v in self.mpos)
        feed = self.move.feed_mm_min if self.move else 0.0
        offsets = ",".join(f"{self._offset(i):.3f}" for i in range(len(self.axes)))
        wco = f"|WCO:{offsets}" if self._reports % 10 == 0 else ""
        self._reports += 1
        return f"<{self.state}|MPos:{mpos}|FS:{feed:.0f},0{wco}>\r\n".encode()

    def _offset(self, i: int) -> float:
        return self.wco[i] if i < len(self.wco) else 0.0

    def _inside(self, target: list[float]) -> bool:
        if not self.soft_limits:
            return True
        for letter, v in zip(self.axes, target, strict=True):
            lo, hi = self.axis_travel.get(letter, self.travel)
            if not lo <= v <= hi:
                return False
        return True

    # -- motion ---------------------------------------------------------------------
    def _advance(self) -> None:
        move = self.move
        if move is None:
            return
        self.mpos, done = move.position(time.monotonic())
        alarm_at = self.faults.alarm_during_move
        if alarm_at is not None and _dist(move.start, self.mpos) >= alarm_at:
            self.faults.alarm_during_move = None
            self.move, self.state = None, "Alarm"
            self._send(b"ALARM:1\r\n")
        elif done:
            self.move, self.state = None, "Idle"

    def _stop_move(self, state: str = "Idle") -> None:
        self._advance()
        self.move, self.state = None, state

    def _line(self, line: str) -> None:
        with self._lock:
            self.lines.append(line)
            self._send(self._answer(line))

    def _answer(self, line: str) -> bytes:
        if not line:
            return b"ok\r\n"
        if line == "$H":
            if not self.homing:
                return b"error:5\r\n"
            time.sleep(self.homing_s)
            self.mpos, self.state = [0.0] * len(self.axes), "Idle"
            return b"ok\r\n"
        if line == "$X":
            self.state = "Idle" if self.state == "Alarm" else self.state
            return b"[MSG:Caution: Unlocked]\r\nok\r\n"
        if line.startswith("$J="):
            return self._motion(line[3:], jog=True)
        if re.match(r"^(G9[01] )?(G21 )?G[01]\b", line):
            return self._motion(line, jog=False)
        if line.startswith("$") or line.startswith("G"):
            return b"ok\r\n"
        return b"error:20\r\n"

    def _motion(self, words: str, *, jog: bool) -> bytes:
        if self.faults.refuse_moves or self.state in ("Alarm", "Jog", "Run"):
            return b"error:9\r\n"
        target = list(self.mpos)
        feed = None
        for letter, value in re.findall(r"([A-Z])(-?\d+(?:\.\d*)?)", words):
            if letter in self.axes:
                i = self.axes.index(letter)
                target[i] = float(value) + self._offset(i)
            elif letter == "F":
                feed = float(value)
            elif letter in AXES:  # an axis this firmware does not have
                return b"error:20\r\n"
        if feed is None or feed <= 0:
            return b"error:22\r\n"
        if not self._inside(target):
            if jog:
                return b"error:15\r\n"
            self.state = "Alarm"
            return b"ALARM:2\r\nok\r\n"
        self.move = _Move(start=list(self.mpos), target=target, feed_mm_min=feed,
                          t0=time.monotonic(), stall_at=self.faults.stall_at)
        self.faults.stall_at = None
        self.state = "Jog" if jog else "Run"
        return b"ok\r\n"


def _dist(a: list[float], b: list[float]) -> float:
    return sum((y - x) ** 2 for x, y in zip(a, b, strict=True)) ** 0.5
