"""CPU-bound processes beside the browser tests, one a core (``STRIPESCAN_CPU_HOGS=1``).

Each hog is a plain Python busy loop in a child process, at the tests' own priority (not
niced): the workstation, chromium and the tests then share every core with a process that
never yields. A hog tells it runs by writing one byte once it has burnt
``READY_CPU_S`` of its own CPU time, so :meth:`CpuHogs.start` waits on that, not on a
delay. A hog ends by itself when its parent is gone (it checks ``os.getppid()`` every few
milliseconds), so a killed test session leaves none running; :meth:`CpuHogs.stop` kills
and reaps every one (no zombie) and they write no file.
"""

from __future__ import annotations

import os
import selectors
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

ENV = "STRIPESCAN_CPU_HOGS"
READY_CPU_S = 0.05
READY_TIMEOUT_S = 60.0
HOG_CODE = f"""
import os, sys, time
parent = int(sys.argv[1])
while time.process_time() < {READY_CPU_S}:
    pass
os.write(1, b"r")
os.close(1)
n = 0
while os.getppid() == parent:
    for _ in range(100_000):
        n += 1
"""
"""The hog: burn CPU, say so once, and burn on until killed or orphaned."""


def enabled(environ: dict[str, str] | None = None) -> bool:
    """Whether the session runs with hogs (``STRIPESCAN_CPU_HOGS=1``)."""
    return (os.environ if environ is None else environ).get(ENV, "") == "1"


def cpu_seconds(pid: int) -> float:
    """User plus system CPU time of process ``pid`` so far, s (``/proc/PID/stat``)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    utime, stime = int(fields[11]), int(fields[12])  # fields 14 and 15 of stat(5)
    return (utime + stime) / os.sysconf("SC_CLK_TCK")


def state_of(pid: int) -> str | None:
    """The process's state letter (``R``, ``S``, ``Z``, ...), or None when it is gone."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return None


@dataclass
class CpuHogs:
    """The running hogs, children of this process."""

    processes: list[subprocess.Popen[bytes]]

    @property
    def pids(self) -> list[int]:
        return [p.pid for p in self.processes]

    def cpu_seconds(self) -> list[float]:
        """Each hog's CPU time so far, s."""
        return [cpu_seconds(pid) for pid in self.pids]

    def stop(self) -> None:
        """Kill every hog and reap it."""
        for p in self.processes:
            if p.poll() is None:
                p.send_signal(signal.SIGKILL)
        for p in self.processes:
            p.wait(timeout=30)


def _wait_ready(processes: list[subprocess.Popen[bytes]], timeout_s: float) -> None:
    """Block until every hog has written its byte (it has burnt CPU), or fail."""
    waiting = selectors.DefaultSelector()
    for p in processes:
        assert p.stdout is not None
        waiting.register(p.stdout, selectors.EVENT_READ, p)
    deadline = time.monotonic() + timeout_s
    try:
        while waiting.get_map():
            left = deadline - time.monotonic()
            events = waiting.select(timeout=max(left, 0.0))
            if not events:
                raise TimeoutError(f"{len(waiting.get_map())} CPU hogs not running after "
                                   f"{timeout_s:.0f} s")
            for key, _ in events:
                got = key.fileobj.read(1)  # type: ignore[union-attr]
                if got != b"r":
                    raise RuntimeError(f"CPU hog {key.data.pid} ended: {key.data.poll()}")
                waiting.unregister(key.fileobj)
                key.fileobj.close()  # type: ignore[union-attr]
    finally:
        waiting.close()


@contextmanager
def running(count: int, *, timeout_s: float = READY_TIMEOUT_S) -> Iterator[CpuHogs]:
    """``count`` hogs, each seen burning CPU before this yields; all killed and reaped
    when it exits, whatever ended it."""
    hogs = CpuHogs([])
    try:
        for _ in range(count):
            hogs.processes.append(subprocess.Popen(
                [sys.executable, "-c", HOG_CODE, str(os.getpid())],
                stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                cwd="/", close_fds=True))
        _wait_ready(hogs.processes, timeout_s)
        yield hogs
    finally:
        hogs.stop()
