"""The workstation holds one rig: scans, Ta/Tb of a comparison and the set point all run
on the queue's worker, each on a rig the factory opens for it and closes after, never
two open at once; an abort reaches the stage (a GRBL jog is cancelled)."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient
from tests.api.conftest import SHORT, make_settings, start, wait_for, wait_status
from tests.devices.grbl_emulator import GrblEmulator

from stripescan.api import create_app
from stripescan.devices import (
    DeviceConfig,
    DeviceError,
    Faults,
    Frame,
    Rig,
    RigKindSpec,
    RigLifecycle,
    register_rig_kind,
    rig_factory,
    simulated_rig,
    unregister_rig_kind,
)
from stripescan.devices.grbl import GrblTimeouts
from stripescan.parts import Part

GATED_SEED = 7
"""A scan with this seed waits in its first capture until the test opens the gate."""
FAILING_SEED = 13
"""A rig opened with this seed raises in every capture."""


class Counter:
    """Rigs open now, the most open at once, and how many were opened and closed."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.open = self.most = self.opened = self.closed = 0

    def opening(self) -> None:
        with self.lock:
            self.open += 1
            self.opened += 1
            self.most = max(self.most, self.open)

    def closing(self) -> None:
        with self.lock:
            self.open -= 1
            self.closed += 1


class CountingRig(RigLifecycle):
    """The simulated rig, counted open and closed, that can wait or fail on request."""

    kind = "counting"

    def __init__(self, rig: Rig, counter: Counter, seed: int, gate: threading.Event) -> None:
        self.rig, self.counter, self.seed, self.gate = rig, counter, seed, gate
        self.closed = False
        counter.opening()

    @property
    def calibration(self) -> Any:
        return self.rig.calibration

    @property
    def camera(self) -> Any:
        return self.rig.camera

    @property
    def stage(self) -> Any:
        return self.rig.stage

    def capture(self, exposure_ms: float, stage_mm: float | None = None) -> Frame:
        if self.seed == FAILING_SEED:
            raise DeviceError("camera: the counting rig's capture failed (test)")
        if self.seed == GATED_SEED:
            assert self.gate.wait(30), "the test never opened the gate"
        return self.rig.capture(exposure_ms, stage_mm)

    def close(self) -> None:
        assert not self.closed, "a rig closed twice"
        self.closed = True
        self.rig.close()
        self.counter.closing()


@pytest.fixture
def counting() -> Iterator[tuple[Counter, threading.Event]]:
    """The ``counting`` rig kind in the registry for one test."""
    counter, gate = Counter(), threading.Event()

    def build(_: DeviceConfig) -> Any:
        def make(part: Part, seed: int, faults: Faults | None) -> Rig:
            return CountingRig(simulated_rig(part, seed, faults), counter, seed, gate)
        return make

    register_rig_kind(RigKindSpec("counting", build, simulated_camera=True))
    try:
        yield counter, gate
    finally:
        unregister_rig_kind("counting")


def test_compare_and_set_point_run_on_the_queues_rig_one_at_a_time(
        tmp_path: Any, counting: tuple[Counter, threading.Event]) -> None:
    counter, gate = counting
    settings = make_settings(tmp_path / "data")
    with TestClient(create_app(settings, rigs=rig_factory("counting"))) as client:
        try:
            _one_at_a_time(client, counter, gate)
        finally:
            gate.set()  # a failure must not leave the worker waiting
    # 1 + compare's Ta/Tb + set point + 3 runs + the failed one + the aborted one
    assert counter.most == 1 and counter.open == 0
    assert counter.opened == counter.closed == 8


def _one_at_a_time(client: TestClient, counter: Counter, gate: threading.Event) -> None:
    """A scan held in its first capture; compare and set point asked meanwhile; then a
    run whose rig fails and an aborted one."""
    queue = client.app.state.manager.queue  # type: ignore[attr-defined]
    busy = start(client, {**SHORT, "seed": GATED_SEED})
    wait_for(lambda: counter.open == 1, what="the first scan's rig open")
    answers: dict[str, Any] = {}
    asked = [threading.Thread(target=lambda: answers.update(
                 compare=client.post("/api/compare", json=SHORT))),
             threading.Thread(target=lambda: answers.update(
                 setpoint=client.post("/api/setpoint", json={
                     "part": SHORT["part"], "stages_mm": [12.0], "frames": 2})))]
    for thread in asked:
        thread.start()
    # Both wait for the rig (jobs of the queue), none opened a rig beside the scan.
    wait_for(lambda: queue.jobs_waiting() == 2 or counter.most > 1, what="two jobs")
    assert counter.most == 1 and counter.open == 1
    gate.set()
    for thread in asked:
        thread.join(60)
    assert answers["compare"].status_code == 202, answers["compare"].text
    assert answers["setpoint"].status_code == 200, answers["setpoint"].text
    runs = [s["id"] for s in answers["compare"].json()["scans"]]
    for run_id in [busy["id"], *runs]:
        assert wait_status(client, run_id)["status"] == "finished"
    # A rig that fails in capture is closed too, and so is an aborted run's.
    failed = wait_status(client, start(client, {**SHORT, "seed": FAILING_SEED})["id"])
    assert failed["status"] == "failed"
    assert "the counting rig's capture failed" in failed["error"]
    gate.clear()
    held = start(client, {**SHORT, "seed": GATED_SEED})
    wait_for(lambda: client.get(f"/api/scans/{held['id']}").json()["status"] == "running"
             and counter.open == 1, what="the held scan running")
    assert client.post(f"/api/scans/{held['id']}/abort").status_code == 202
    gate.set()
    assert wait_status(client, held["id"])["status"] == "aborted"
    wait_for(lambda: counter.open == 0, what="every rig closed")


FAST = GrblTimeouts(banner_s=0.5, reset_after_s=0.0, command_s=0.5, move_margin_s=0.5,
                    poll_s=0.002)


def test_an_abort_cancels_a_long_stage_move(tmp_path: Any) -> None:
    """A scan on a GRBL stage slow enough that its first move (to 20 mm) takes 20 s: the
    abort sends jog-cancel (0x85), the move stops, the run ends aborted within seconds."""
    with GrblEmulator() as emulator:
        rigs = rig_factory("grbl_simulated", DeviceConfig(
            serial_port=emulator.port, stage_feed_mm_min=60.0, grbl_timeouts=FAST))
        settings = make_settings(tmp_path / "data")
        with TestClient(create_app(settings, rigs=rigs)) as client:
            scan = start(client, {**SHORT, "start_mm": 20.0, "stop_mm": 22.0})
            wait_for(lambda: emulator.state == "Jog", what="the stage moving")
            asked = time.monotonic()
            assert client.post(f"/api/scans/{scan['id']}/abort").status_code == 202
            ended = wait_status(client, scan["id"], timeout_s=10.0)
            took_s = time.monotonic() - asked
        assert ended["status"] == "aborted" and ended["frames"] == 0, ended
        assert b"\x85" in emulator.realtime and emulator.state == "Idle"
        assert emulator.mpos[0] < 10.0  # stopped on the way, far from 20 mm
        assert took_s < 5.0
