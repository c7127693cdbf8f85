"""The GenICam camera (devices/genicam.py) against Aravis's own fake GigE Vision camera.

``arv-fake-gv-camera-0.8 -i 127.0.0.1`` speaks the real control and stream protocols
(GVCP, GVSP) over the loopback; the fixture starts one per test under a serial of its
own and stops it. It has no port option (GVCP is UDP 3956), so the serial tells it
apart. Its frames are a known pattern: pixel (row, col) of frame ``id`` is
``((col + row + id) % 255) * (1 + gain + log10(exposure_us / 10000))`` clipped to
0..255, so every frame that reaches the pipeline is checked pixel for pixel.

The tests skip, saying so, only where Aravis or PyGObject is not installed
(``make test`` installs them).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest

from stripescan.devices import DeviceConfig, DeviceError, rig_factory
from stripescan.devices.genicam import (
    GenicamCamera,
    GenicamUnavailable,
    bayer_channel,
    list_devices,
    load_aravis,
    unwrap_id,
)
from stripescan.parts import load_part
from stripescan.sim import Optics, RigGeometry, SensorModel, make_calibration

REPO = Path(__file__).resolve().parents[2]
FAKE = "arv-fake-gv-camera-0.8"


def _aravis_or_skip() -> object:
    if shutil.which(FAKE) is None:
        pytest.skip(f"{FAKE} is not installed (Debian's aravis-tools; make test installs it)")
    try:
        return load_aravis()
    except GenicamUnavailable as exc:
        pytest.skip(str(exc))


def fake_pattern(block_id: int, rows: int, cols: int, exposure_us: float,
                 gain: float = 0.0) -> np.ndarray:
    """The fake camera's Mono8 frame ``block_id`` (its diagonal ramp)."""
    row, col = np.mgrid[0:rows, 0:cols]
    scale = 1.0 + gain + np.log10(int(exposure_us) / 10000.0)
    return np.clip(((col + row + block_id) % 255) * scale, 0, 255).astype(np.uint8)


class FakeCamera:
    """One running fake camera: its device id, stopped by :meth:`stop`."""

    def __init__(self, serial: str, lost_per_thousand: int = 0) -> None:
        self.aravis = _aravis_or_skip()
        self.device_id = f"Aravis-Fake-{serial}"
        self.proc = subprocess.Popen([FAKE, "-i", "127.0.0.1", "-s", serial,
                                      "-r", str(lost_per_thousand)],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        deadline = time.monotonic() + 60.0
        while self.device_id not in list_devices(self.aravis):
            if self.proc.poll() is not None:
                raise RuntimeError(f"{FAKE} ended: {self.proc.stderr.read()!r}")  # type: ignore[union-attr]
            if time.monotonic() > deadline:
                self.stop()
                raise RuntimeError(f"{FAKE} -s {serial} never answered discovery")

    def stop(self) -> None:
        self.proc.terminate()
        self.proc.wait(timeout=30)


def _serial(tag: str) -> str:
    return f"{tag}{os.getpid() % 100000}"


@pytest.fixture
def fake() -> Iterator[FakeCamera]:
    camera = FakeCamera(_serial("SS"))
    yield camera
    camera.stop()


@pytest.fixture
def lossy_fake() -> Iterator[FakeCamera]:
    camera = FakeCamera(_serial("SL"), lost_per_thousand=50)  # 5 % of the packets lost
    yield camera
    camera.stop()


def _calibration_file(tmp_path: Path, rows: int, cols: int) -> Path:
    path = tmp_path / f"calibration_{rows}x{cols}.json"
    make_calibration(SensorModel(width=cols, height=rows), Optics(), RigGeometry()).save(path)
    return path


def _rig(fake: FakeCamera, tmp_path: Path, size: tuple[int, int], **cfg: object) -> object:
    config = DeviceConfig(genicam_device=fake.device_id,
                          calibration_path=_calibration_file(tmp_path, *size), **cfg)  # type: ignore[arg-type]
    factory = rig_factory("genicam_simulated_stage", config)
    return factory(load_part("plate_matt_ceramic"), 0, None)


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("STRIPESCAN_")}
    env["PYTHONPATH"] = str(REPO / "backend")
    return env


def test_grab_writes_a_frame_of_the_fake_cameras_size(fake: FakeCamera, tmp_path: Path) -> None:
    out = tmp_path / "frame.png"
    done = subprocess.run([sys.executable, "-m", "stripescan", "grab", "--rig", "genicam",
                           "--device", fake.device_id, "--exposure-ms", "2.0004",
                           "--out", str(out), "--json"],
                          env=_env(), capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    # The fake camera's own size and exposure, asked through a second connection.
    cam = fake.aravis.Camera.new(fake.device_id)  # type: ignore[attr-defined]
    region = cam.get_region()
    assert report["frame_px"] == [region.width, region.height] == [512, 512]
    assert report["sensor_px"] == [cam.get_sensor_size().width, cam.get_sensor_size().height]
    assert report["device_id"] == fake.device_id
    assert report["exposure_ms"] == cam.get_exposure_time() / 1000.0
    assert abs(report["exposure_ms"] - 2.0004) <= report["exposure_increment_ms"]
    assert report["timestamp_s"] > 0 and report["stream"]["broken_total"] == 0
    image = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)
    assert image.shape == (512, 512)
    expected = fake_pattern(report["frame_id"], 512, 512, report["exposure_ms"] * 1000.0)
    assert np.array_equal(image, expected)


def test_200_frames_through_the_rig_arrive_in_order(fake: FakeCamera, tmp_path: Path) -> None:
    with _rig(fake, tmp_path, (512, 512), genicam_frame_rate_hz=50.0,  # type: ignore[attr-defined]
              genicam_buffers=16) as rig:
        frames, ids = [], []
        for _ in range(200):
            frames.append(rig.capture(5.0))
            ids.append(rig.camera.last_frame.block_id)
        report = rig.stream_report
    numbers = [f.index for f in frames]
    assert numbers == list(range(numbers[0], numbers[0] + 200))  # in order, none lost
    assert all(np.diff([f.timestamp_s for f in frames]) > 0)
    assert report["delivered"] == 200 and report["skipped"] == report["out_of_order"] == 0
    assert report["broken_total"] == 0 and report["stream"]["n_missing_packets"] == 0
    for frame, block_id in zip(frames, ids, strict=True):
        assert frame.exposure_ms == 5.0
        assert np.array_equal(frame.image, fake_pattern(block_id, 512, 512, 5000.0))


def test_lost_packets_are_counted_and_no_broken_frame_passes(lossy_fake: FakeCamera,
                                                             tmp_path: Path) -> None:
    # A 64 x 64 region is a few packets a frame: at 5 % lost most frames still arrive whole.
    with _rig(lossy_fake, tmp_path, (64, 64), genicam_frame_rate_hz=100.0) as rig:  # type: ignore[attr-defined]
        frames, ids = [], []
        for _ in range(100):
            frames.append(rig.capture(5.0))
            ids.append(rig.camera.last_frame.block_id)
        report = rig.stream_report
    assert report["delivered"] == 100
    assert report["broken_total"] > 0 and report["broken"].get("missing_packets", 0) > 0
    assert report["stream"]["n_missing_packets"] > 0
    # Each broken buffer is a frame id never delivered (those after the last complete
    # buffer show once another follows: broken_pending); ids only go forward.
    assert report["skipped"] >= report["broken_total"] - report["broken_pending"]
    assert report["out_of_order"] == 0
    assert report["skipped"] < 100
    for frame, block_id in zip(frames, ids, strict=True):
        assert np.array_equal(frame.image, fake_pattern(block_id, 64, 64, 5000.0))
    assert all(np.diff([f.index for f in frames]) > 0)


@pytest.mark.parametrize("discard", [0, 3])
def test_an_exposure_change_discards_exactly_the_configured_frames(
        fake: FakeCamera, tmp_path: Path, discard: int) -> None:
    with _rig(fake, tmp_path, (128, 128), camera_discard_frames=discard) as rig:  # type: ignore[attr-defined]
        for _ in range(3):
            before = rig.capture(5.0)
        counts = dict(rig.stream_report)
        after = rig.capture(8.0)
        block_id = rig.camera.last_frame.block_id
        now = rig.stream_report
    assert now["discarded"] - counts["discarded"] == discard
    dropped = (now["stale"] - counts["stale"]) + (now["skipped"] - counts["skipped"])
    assert after.index - before.index == dropped + discard + 1
    assert after.exposure_ms == 8.0
    assert np.array_equal(after.image, fake_pattern(block_id, 128, 128, 8000.0))


def test_a_camera_that_does_not_answer_is_a_clear_error(fake: FakeCamera) -> None:
    with pytest.raises(DeviceError, match=r"camera Aravis-Fake-NOPE does not answer .*found: "):
        GenicamCamera("Aravis-Fake-NOPE")


def test_genicam_grbl_needs_a_calibration() -> None:
    with pytest.raises(ValueError, match="^rig genicam_grbl needs a calibration file"):
        rig_factory("genicam_grbl", DeviceConfig())


BLOCKER = '''import sys


class _Blocker:
    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] == "gi":
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None


sys.meta_path.insert(0, _Blocker())
'''


def test_grab_without_pygobject_exits_2_with_one_line(tmp_path: Path) -> None:
    (tmp_path / "sitecustomize.py").write_text(BLOCKER)
    env = _env()
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), env["PYTHONPATH"]])
    done = subprocess.run([sys.executable, "-m", "stripescan", "grab", "--rig", "genicam",
                           "--exposure-ms", "2", "--out", str(tmp_path / "f.png")],
                          env=env, capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("stripescan grab: error: GenICam cameras "
                                                   "need PyGObject and Aravis 0.8")
    assert "pip install 'stripescan[genicam]'" in lines[0]


def test_block_ids_unwrap_past_65535() -> None:
    assert unwrap_id(None, 65401) == 1
    assert unwrap_id(65534, 65535) == 1
    assert unwrap_id(65535, 1) == 1 and unwrap_id(65534, 2) == 3
    assert unwrap_id(10, 10) == 0 and unwrap_id(10, 9) == -1


@pytest.mark.parametrize("pattern", ["RG", "GR", "GB", "BG"])
def test_the_laser_channel_of_a_bayer_frame(pattern: str) -> None:
    rows, cols = 32, 48
    red = np.zeros((rows, cols), np.uint8)
    red[:, cols // 2:] = 200  # a red laser lights the right half
    green = np.full((rows, cols), 30, np.uint8)
    mosaic = np.zeros((rows, cols), np.uint8)
    layout = {"RG": ("RG", "GB"), "GR": ("GR", "BG"), "GB": ("GB", "RG"), "BG": ("BG", "GR")}
    sites = {(r, c): layout[pattern][r][c] for r in (0, 1) for c in (0, 1)}
    for (dr, dc), colour in sites.items():
        plane = {"R": red, "G": green, "B": np.zeros_like(red)}[colour]
        mosaic[dr::2, dc::2] = plane[dr::2, dc::2]
    got = bayer_channel(mosaic, pattern, "red")
    inner = (slice(2, -2), slice(2, cols // 2 - 2)), (slice(2, -2), slice(cols // 2 + 2, -2))
    assert np.all(got[inner[0]] == 0) and np.all(got[inner[1]] == 200)
    assert np.all(bayer_channel(mosaic, pattern, "green")[inner[1]] == 30)


def _rotary_calibration_file(tmp_path: Path, rows: int, cols: int) -> Path:
    from stripescan.sim.turntable import TurntableGeometry, make_turntable_calibration

    path = tmp_path / f"rotary_{rows}x{cols}.json"
    make_turntable_calibration(SensorModel(width=cols, height=rows), Optics(),
                               TurntableGeometry()).save(path)
    return path


def test_a_turn_on_a_genicam_camera_and_a_grbl_turntable(fake: FakeCamera,
                                                        tmp_path: Path) -> None:
    """genicam_grbl with stage_kind turntable: the GRBL emulator's A axis turns to each
    profile's angle, a frame of the fake camera is taken there, and the run's frames
    carry the angles the controller confirmed (the fake camera shows no stripe: the
    run has frames, not points)."""
    from tests.devices.grbl_emulator import GrblEmulator
    from tests.devices.test_grbl import FAST

    from stripescan.recording.records import ScanConfig
    from stripescan.scan import run_scan

    with GrblEmulator(axes="XYZA", soft_limits=False) as emu:
        config = DeviceConfig(genicam_device=fake.device_id, serial_port=emu.port,
                              stage_kind="turntable", turntable_axis="A",
                              turntable_feed_deg_min=36_000.0, grbl_timeouts=FAST,
                              calibration_path=_rotary_calibration_file(tmp_path, 512, 512))
        factory = rig_factory("genicam_grbl", config)
        result = run_scan(ScanConfig(part="vase_thread", mode="fixed", exposure_ms=2.0,
                                     stage="turntable", step_deg=36.0),
                          rig_factory=factory)
        assert result.status == "finished", result.error
        assert [round(r.stage_mm, 3) for r in result.records] == [36.0 * k for k in range(10)]
        assert result.metrics["motion"] == "rotary"
        stream = result.metrics["camera_stream"]  # the camera's buffer counts, in the report
        assert stream["device_id"] == fake.device_id and stream["delivered"] == 10
        assert stream["broken_total"] == 0 and stream["out_of_order"] == 0
        assert emu.mpos[3] == pytest.approx(324.0, abs=1e-3)
        jogs = [line for line in emu.lines if line.startswith("$J=")]
        assert [j.split()[2] for j in jogs] == [f"A{36.0 * k:.4f}" for k in range(10)]
    # a linear calibration on a turntable is refused with one line
    with pytest.raises(ValueError, match="linear, but the GRBL controller drives a turntable"):
        rig_factory("genicam_grbl", DeviceConfig(
            stage_kind="turntable", calibration_path=_calibration_file(tmp_path, 512, 512)))


def test_a_runs_report_counts_the_broken_buffers_of_a_lossy_camera(
        lossy_fake: FakeCamera, tmp_path: Path) -> None:
    """5 % of the packets lost: the run's report.json (read back by json) counts the
    broken buffers, and every frame the run recorded was a complete one."""
    from stripescan.recording.records import ScanConfig
    from stripescan.scan import run_scan

    config = DeviceConfig(genicam_device=lossy_fake.device_id, genicam_frame_rate_hz=100.0,
                          calibration_path=_calibration_file(tmp_path, 64, 64))
    result = run_scan(ScanConfig(part="plate_matt_ceramic", mode="fixed", exposure_ms=5.0,
                                 step_mm=0.5, start_mm=0.0, stop_mm=40.0),
                      rig_factory=rig_factory("genicam_simulated_stage", config),
                      out_dir=tmp_path / "run")
    assert result.status == "finished", result.error
    report = json.loads((tmp_path / "run" / "report.json").read_text())
    stream = report["metrics"]["camera_stream"]
    assert stream["delivered"] >= len(result.records) == 81
    assert stream["broken_total"] > 0 and stream["stream"]["n_missing_packets"] > 0
