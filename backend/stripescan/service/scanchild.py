"""The scan process (``STRIPESCAN_SCAN_PROCESS``): the rig, the pipeline and the
recorder of each run, in a process of its own, started by
:class:`stripescan.service.scanhost.ScanHost` with the spawn context.

The rig is built here from the rig kind and the device settings (``rig_factory``),
never sent across: only a run's config, its calibration and its folder come in. Each
frame's pixels go into the shared :class:`~stripescan.service.framering.FrameRing`,
its record and points (the :class:`FrameEvent` without pixels) onto the event queue;
then the run's :class:`ScanResult`, or the error that ended it.
"""

from __future__ import annotations

import multiprocessing
import queue
import signal
import threading
from dataclasses import dataclass, replace
from multiprocessing import resource_tracker
from pathlib import Path
from typing import Any

import numpy as np

from stripescan.devices import DeviceConfig, Faults, Rig, rig_factory, with_calibration
from stripescan.geometry.calibration import Calibration
from stripescan.parts import Part
from stripescan.recording.records import FrameEvent, scan_config_from_dict
from stripescan.scan import run_scan
from stripescan.service.catalog import PartCatalog
from stripescan.service.framering import FrameRing
from stripescan.stripe import BpnnModel, read_model
from stripescan.stripe.bpnn import MODEL_FILE

PARENT_POLL_S = 1.0
"""How often an idle scan process checks that the service still runs, s."""
NO_PIXELS = np.zeros((0, 0), np.uint8)
"""The image of a frame event on the queue (its pixels are in the ring)."""


@dataclass(frozen=True)
class HostSetup:
    """What the scan process is built from (picklable: kinds, settings, paths)."""

    rig: str
    devices: DeviceConfig
    part_dirs: tuple[Path, ...]
    models_dir: Path
    ring: str
    shape: tuple[int, int]
    slots: int


@dataclass(frozen=True)
class ScanJob:
    """One run for the scan process.

    Attributes:
        run_id: the run.
        config: its stored config (``ScanConfig`` fields, ``faults``).
        out_dir: its folder.
        realtime: frames at the camera's rate.
        calibration: the measured calibration it triangulates with (None: the rig's own).
        calibration_name: how its report names that calibration.
        abort_reason: the run's error when the service stops it (a shutdown).
    """

    run_id: str
    config: dict[str, Any]
    out_dir: Path
    realtime: bool
    calibration: Calibration | None
    calibration_name: Any
    abort_reason: str


@dataclass(frozen=True)
class Channels:
    """The queues and flags between the service and the scan process."""

    jobs: Any
    events: Any
    abort: Any
    shutdown: Any


def _model(models_dir: Path) -> BpnnModel | None:
    try:
        return read_model(models_dir / MODEL_FILE)
    except (OSError, ValueError, KeyError):
        return None  # run_scan falls back on the shipped weights


def main(setup: HostSetup, ch: Channels) -> None:
    """The scan process: runs the jobs it is sent until it gets None."""
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # the service stops it (a shutdown
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # ends the run recorded), not a signal
    ring = FrameRing(setup.shape, setup.slots, name=setup.ring)
    resource_tracker.unregister(ring.shm._name, "shared_memory")  # type: ignore[attr-defined]
    rigs = rig_factory(setup.rig, setup.devices)
    parts = PartCatalog(setup.part_dirs)
    model = _model(setup.models_dir)
    parent = multiprocessing.parent_process()
    try:
        while parent is None or parent.is_alive():  # a killed service leaves no orphan
            try:
                job: ScanJob | None = ch.jobs.get(timeout=PARENT_POLL_S)
            except queue.Empty:
                continue
            if job is None:
                return
            try:
                result = _run(job, rigs, parts, model, ring, ch, parent)
                ch.events.put(("result", job.run_id, result))
            except Exception as exc:  # the service ends the run failed with it
                ch.events.put(("error", job.run_id, _portable(exc)))
    finally:
        ring.close()


def _portable(exc: Exception) -> Exception:
    """``exc`` if it survives pickling, else a RuntimeError that says what it was."""
    import pickle

    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:
        return RuntimeError(f"{type(exc).__name__}: {exc}")


def _run(job: ScanJob, rigs: Any, parts: PartCatalog, model: BpnnModel | None,
         ring: FrameRing, ch: Channels, parent: Any) -> Any:
    config = scan_config_from_dict(job.config)
    part = parts.load(config.part)
    factory = rigs if job.calibration is None else with_calibration(
        rigs, job.calibration, name=job.calibration_name)
    faults = Faults(**job.config["faults"]) if job.config.get("faults") else None
    opened: list[Rig] = []

    def open_rig(p: Part, seed: int, _: Faults | None) -> Rig:
        rig = factory(p, seed, faults)  # run_scan closes it
        opened.append(rig)
        ch.events.put(("rig", job.run_id, rig.describe()))
        return rig

    def should_abort() -> bool:
        return bool(ch.abort.is_set()) or (parent is not None and not parent.is_alive())

    def on_frame(event: FrameEvent) -> None:
        if ring.fits(event.image):
            ring.write(event.record.index, event.image)
        ch.events.put(("frame", job.run_id, replace(event, image=NO_PIXELS)))

    done = threading.Event()
    watcher = threading.Thread(target=_stop_stage, args=(ch.abort, done, opened), daemon=True)
    watcher.start()
    try:
        return run_scan(
            config, part=part, model=model, rig_factory=open_rig, on_frame=on_frame,
            should_abort=should_abort, out_dir=job.out_dir, realtime=job.realtime,
            abort_reason=lambda: job.abort_reason if ch.shutdown.is_set() else None,
            on_surface=lambda f: ch.events.put(("surface", job.run_id, f)))
    finally:
        done.set()


def _stop_stage(abort: Any, done: threading.Event, opened: list[Rig]) -> None:
    """An abort stops the run's stage move at once (a long GRBL jog), as in the service."""
    while not done.is_set():
        if abort.wait(0.1):
            for rig in opened:
                try:
                    rig.abort()
                except Exception:  # the rig closed meanwhile: the frame loop stops
                    pass
            return
