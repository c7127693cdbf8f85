"""The service's side of the scan process (``STRIPESCAN_SCAN_PROCESS``, issue 24).

:class:`ScanHost` starts :func:`stripescan.service.scanchild.main` with the spawn
context on the first run and keeps it for the next ones (a Python with numpy, OpenCV
and the simulator takes seconds to start). The queue's worker hands it a run and then
only publishes what comes back: frame records and points from the event queue, the
pixels copied out of the shared :class:`FrameRing` (a frame overwritten before it was
read goes on without its picture: no preview of it), the rig's description, the
surface's progress, and the :class:`ScanResult`. An abort reaches the process through
a shared flag; a shutdown sets a second one first, so the run ends aborted with its
reason and its files. A process that dies ends the run failed with its exit code; the
next run starts a new one.
"""

from __future__ import annotations

import logging
import multiprocessing
import queue
import threading
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from stripescan.devices import RigDescription, device_config
from stripescan.recording.records import FrameEvent, ScanResult
from stripescan.service.calibrations import RIG, CalibrationStore
from stripescan.service.framering import DEFAULT_SLOTS, FrameRing
from stripescan.service.scanchild import NO_PIXELS, Channels, HostSetup, ScanJob, main
from stripescan.settings import Settings

log = logging.getLogger(__name__)

SENSOR_SHAPE = (960, 1280)
"""(height, width) of the ring's slots: the simulated and the default camera's frames.
A frame of another size goes without its picture (records and points all arrive)."""
POLL_S = 0.05
"""How often the worker looks for an abort or a dead process while it waits, s."""


class ScanProcessDied(RuntimeError):
    """The scan process ended during a run (a crash, a kill)."""


class ScanHost:
    """Runs scans in a process of its own, one at a time (the queue's worker calls it).

    Args:
        settings: the workstation's rig kind, devices, part folders and model folder.
        calibrations: where a run's measured calibration is found by its id.
    """

    def __init__(self, settings: Settings, calibrations: CalibrationStore) -> None:
        self._settings = settings
        self._calibrations = calibrations
        self._ctx = multiprocessing.get_context("spawn")
        self._proc: Any = None
        self._ch: Channels | None = None
        self._ring: FrameRing | None = None
        self._lock = threading.Lock()  # start and stop (the worker, and shutdown)

    def _ensure(self) -> Channels:
        """The running scan process and its channels (started when there is none)."""
        with self._lock:
            if self._proc is not None and self._proc.is_alive() and self._ch is not None:
                return self._ch
            self._drop()
            self._ring = FrameRing(SENSOR_SHAPE, DEFAULT_SLOTS)
            ch = Channels(jobs=self._ctx.Queue(), events=self._ctx.Queue(),
                          abort=self._ctx.Event(), shutdown=self._ctx.Event())
            s = self._settings
            setup = HostSetup(rig=str(s.rig), devices=device_config(s),
                              part_dirs=tuple(s.part_dirs), models_dir=s.models_dir,
                              ring=self._ring.name, shape=SENSOR_SHAPE, slots=DEFAULT_SLOTS)
            self._proc = self._ctx.Process(target=main, args=(setup, ch),
                                           name="stripescan-scan-process", daemon=True)
            self._proc.start()
            self._ch = ch
            return ch

    def job(self, run_id: str, config: dict[str, Any], *, out_dir: Any, realtime: bool,
            abort_reason: str) -> ScanJob:
        """The job of a run: its calibration by value (the rig's own: None)."""
        name = config.get("calibration")
        calibration, ref = None, None
        if isinstance(name, str) and name != RIG:
            calibration, ref = self._calibrations.calibration(name), self._calibrations.ref(name)
        return ScanJob(run_id=run_id, config=config, out_dir=out_dir, realtime=realtime,
                       calibration=calibration, calibration_name=ref,
                       abort_reason=abort_reason)

    def scan(self, job: ScanJob, *, abort: threading.Event, shutdown: Callable[[], bool],
             on_frame: Callable[[FrameEvent], None],
             on_rig: Callable[[RigDescription], None],
             on_surface: Callable[[float], None]) -> ScanResult:
        """Run ``job`` in the scan process and publish what it sends until it ends.

        Raises:
            ScanProcessDied: the process ended during the run.
            Exception: what ended the run in the process (e.g. a DeviceError, OSError).
        """
        ch = self._ensure()
        ch.abort.clear()
        ch.shutdown.clear()
        ch.jobs.put(job)
        while True:
            if abort.is_set() and not ch.abort.is_set():
                if shutdown():
                    ch.shutdown.set()
                ch.abort.set()
            try:
                kind, run_id, payload = ch.events.get(timeout=POLL_S)
            except queue.Empty:
                if not self._proc.is_alive():
                    code = self._proc.exitcode
                    with self._lock:
                        self._drop()
                    raise ScanProcessDied(f"the scan process ended during the run (exit code "
                                          f"{code}); the workstation goes on") from None
                continue
            if run_id != job.run_id:
                continue  # a run before this one that the process still reported
            if kind == "frame":
                on_frame(self._with_pixels(payload))
            elif kind == "rig":
                on_rig(payload)
            elif kind == "surface":
                on_surface(float(payload))
            elif kind == "error":
                raise payload
            else:
                result: ScanResult = payload
                return result

    def _with_pixels(self, event: FrameEvent) -> FrameEvent:
        image = self._ring.read(event.record.index) if self._ring is not None else None
        return replace(event, image=image if image is not None else NO_PIXELS)

    def stop(self, timeout_s: float = 10.0) -> None:
        """Stop the scan process (after its run: the worker has joined) and free the ring."""
        with self._lock:
            if self._proc is not None and self._proc.is_alive() and self._ch is not None:
                self._ch.jobs.put(None)
                self._proc.join(timeout_s)
            self._drop()

    def _drop(self) -> None:
        """Forget the process (killed if it still runs) and the ring (the caller locks)."""
        if self._proc is not None:
            if self._proc.is_alive():
                self._proc.kill()
            self._proc.join(5)
        if self._ch is not None:
            for q in (self._ch.jobs, self._ch.events):
                q.cancel_join_thread()
                q.close()
        if self._ring is not None:
            self._ring.close()
        self._proc, self._ch, self._ring = None, None, None
