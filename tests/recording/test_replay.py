"""The replay rig and the kept-frame files: nearest-frame answers, honest frames, the index."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np
import pytest

from stripescan.devices import DeviceError, Rig
from stripescan.parts import load_part
from stripescan.recording.replay import (
    INDEX_FIELDS,
    FrameWriter,
    ReplayError,
    ReplayRig,
    read_frame_image,
    read_index,
    recorded_step_mm,
)
from stripescan.sim import SimulatedRig

SHAPE = (960, 1280)

# (stage_mm, exposure_ms): two exposures at 10 mm (a held profile), one at 10.5, two at 11.
RECORDED = [(10.0, 1.0), (10.0, 2.0), (10.5, 1.5), (11.0, 0.5), (11.0, 3.0)]


def _image(i: int) -> np.ndarray:
    """A distinct (960, 1280) uint8 image per frame: a bright row at 100 + 10 i."""
    img = np.zeros(SHAPE, dtype=np.uint8)
    img[100 + 10 * i, :] = 200
    img[0, 0] = i
    return img


@pytest.fixture(scope="module")
def sim_rig() -> SimulatedRig:
    return SimulatedRig(load_part("plate_matt_ceramic"))


@pytest.fixture
def hand_made(tmp_path: Path, sim_rig: SimulatedRig) -> Path:
    """A run folder written by hand: PNGs, index.csv with its floats, calibration.json."""
    frames = tmp_path / "run" / "frames"
    frames.mkdir(parents=True)
    with open(frames / "index.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(INDEX_FIELDS)
        for i, (stage, exposure) in enumerate(RECORDED):
            cv2.imwrite(str(frames / f"f{i}.png"), _image(i))
            w.writerow([i, f"f{i}.png", exposure, stage, 0.02 * i, "", 1, 0])
    sim_rig.calibration.save(tmp_path / "run" / "calibration.json")
    return tmp_path / "run"


def test_nearest_position_then_nearest_exposure(hand_made: Path) -> None:
    rig = ReplayRig(hand_made)
    assert isinstance(rig, Rig)
    assert rig.tolerance_mm == pytest.approx(0.25)  # half the recorded 0.5 mm step
    assert rig.stage.limits_mm == (10.0, 11.0)
    # at 10 mm: 1.8 ms is nearer 2.0 than 1.0; at 11.1 mm (within 0.25): 0.7 -> 0.5
    for (exposure, stage), want in (((1.8, 10.0), 1), ((1.2, 10.0), 0), ((9.0, 10.4), 2),
                                    ((0.7, 11.1), 3), ((2.0, 10.9), 4)):
        frame = rig.capture(exposure, stage)
        rec_stage, rec_exposure = RECORDED[want]
        assert np.array_equal(frame.image, _image(want)), (exposure, stage)
        # the frame says what was recorded, not what was asked
        assert frame.exposure_ms == rec_exposure and frame.stage_mm == rec_stage
        assert frame.timestamp_s == pytest.approx(0.02 * want)
    log = rig.replay_log
    assert log["requests"] == 5 and log["answered_with_nearest"] == 5
    assert log["max_exposure_diff_ms"] == pytest.approx(7.5)  # asked 9.0, given 1.5
    assert log["max_stage_diff_mm"] == pytest.approx(0.1)


def test_an_exact_request_is_not_counted_and_ties_take_the_earliest(hand_made: Path) -> None:
    rig = ReplayRig(hand_made)
    frame = rig.capture(1.0, 10.0)
    assert np.array_equal(frame.image, _image(0))
    assert rig.replay_log["answered_with_nearest"] == 0
    # 1.5 ms is 0.5 from both 1.0 and 2.0 at 10 mm: the earlier recorded frame
    assert np.array_equal(rig.capture(1.5, 10.0).image, _image(0))


def test_positions_without_a_recorded_frame_are_device_errors(hand_made: Path) -> None:
    rig = ReplayRig(hand_made)
    with pytest.raises(DeviceError, match="outside the recorded range"):
        rig.capture(1.0, 12.0)
    narrow = ReplayRig(hand_made, tolerance_mm=0.05)
    with pytest.raises(DeviceError, match="no recorded frame within 0.05 mm of 10.2"):
        narrow.capture(1.0, 10.2)


def test_recorded_plays_every_frame_in_order(hand_made: Path) -> None:
    rig = ReplayRig(hand_made)
    frames = list(rig.recorded())
    assert [(f.stage_mm, f.exposure_ms) for f in frames] == RECORDED
    assert [f.index for f in frames] == list(range(len(RECORDED)))
    assert all(np.array_equal(f.image, _image(i)) for i, f in enumerate(frames))
    assert rig.replay_log["requests"] == 0


def test_calibration_is_the_runs_own_or_the_given_one(hand_made: Path,
                                                      sim_rig: SimulatedRig) -> None:
    assert ReplayRig(hand_made).calibration == sim_rig.calibration
    (hand_made / "calibration.json").unlink()
    with pytest.raises(ReplayError, match="no calibration.json"):
        ReplayRig(hand_made)
    assert ReplayRig(hand_made, calibration=sim_rig.calibration).calibration == sim_rig.calibration


def test_a_cut_last_row_is_left_out_and_broken_rows_refused(hand_made: Path) -> None:
    index = hand_made / "frames" / "index.csv"
    index.write_text(index.read_text() + "5,f5.png,1.0,1")  # a run killed mid-row
    assert len(read_index(hand_made)) == len(RECORDED)
    index.write_text(index.read_text().rsplit("\n", 1)[0] + "\n5,f5.png,fast,11,0,,1,0\n")
    with pytest.raises(ReplayError, match="line 7"):
        read_index(hand_made)
    index.write_text("a,b\n")
    with pytest.raises(ReplayError, match="not a frame index"):
        read_index(hand_made)
    index.unlink()
    with pytest.raises(ReplayError, match="no kept frames"):
        ReplayRig(hand_made)


def test_unreadable_image_fails_the_capture(hand_made: Path) -> None:
    (hand_made / "frames" / "f2.png").write_bytes(b"\x89PNG broken")
    rig = ReplayRig(hand_made)
    with pytest.raises(DeviceError, match="f2.png: missing or not a readable image"):
        rig.capture(1.5, 10.5)


def test_frame_writer_round_trip(tmp_path: Path, sim_rig: SimulatedRig) -> None:
    """PNGs read back equal the captured frames; the index keeps the floats exactly."""
    writer = FrameWriter(tmp_path, sim_rig)
    captured = [sim_rig.capture(e, s) for e, s in ((0.7, 10.0), (1.3, 10.1), (2.9, 10.1))]
    for i, frame in enumerate(captured):
        writer.write(frame, index=i, asw_px=9.5 if i else None, valid=bool(i),
                     effective_columns=3 * i)
        # flushed per frame: the index has every row before close (a killed run keeps it)
        assert len(read_index(tmp_path)) == i + 1
    writer.close()
    rows = read_index(tmp_path)
    for frame, row in zip(captured, rows, strict=True):
        assert np.array_equal(read_frame_image(tmp_path / "frames" / row.file), frame.image)
        assert (row.exposure_ms, row.stage_mm, row.timestamp_s) == (
            frame.exposure_ms, frame.stage_mm, frame.timestamp_s)
    assert [r.asw_px for r in rows] == [None, 9.5, 9.5]
    assert [r.valid for r in rows] == [False, True, True]
    rig = ReplayRig(tmp_path, calibration=sim_rig.calibration)
    assert rig.camera.exposure_limits_ms == sim_rig.camera.exposure_limits_ms
    assert rig.camera.frame_rate_hz == sim_rig.camera.frame_rate_hz
    assert rig.camera.resolution == sim_rig.camera.resolution


def test_colour_and_16_bit_images_are_read_as_8_bit_gray(tmp_path: Path) -> None:
    gray = np.arange(256, dtype=np.uint8).reshape(16, 16)
    cv2.imwrite(str(tmp_path / "c.png"), cv2.merge([gray, gray, gray]))
    cv2.imwrite(str(tmp_path / "w.png"), gray.astype(np.uint16) * 256 + 7)
    assert np.array_equal(read_frame_image(tmp_path / "c.png"), gray)
    assert np.array_equal(read_frame_image(tmp_path / "w.png"), gray)


def test_recorded_step() -> None:
    assert recorded_step_mm([1.0, 1.0, 1.5, 2.0, 2.0, 2.5]) == pytest.approx(0.5)
    assert recorded_step_mm([3.0, 3.0]) == 0.0
