"""The live profile says which of a frame's points are in the run's cloud: every frame
whose centres became points (``used``), in the band or not (a fixed or intensity run's
frame out of the band, an adaptive run's last take kept out of it), shows its own points,
valid; only a frame that gave none shows what its centres would give, invalid."""

from __future__ import annotations

import numpy as np

from stripescan.recording.records import FrameEvent, FrameRecord
from stripescan.scan.profile import frame_profile

COLS = np.arange(100, 600, 50, dtype=np.int64)


def _event(*, valid: bool, used: bool, kept: bool = False) -> FrameEvent:
    points = np.column_stack([COLS * 0.05, np.full(COLS.size, 12.5), np.sin(COLS / 90.0)])
    record = FrameRecord(index=7, time_s=0.7, stage_mm=12.5, exposure_ms=9.0, asw_px=14.2,
                         valid=valid, effective_columns=COLS.size,
                         points=COLS.size if used else 0, next_exposure_ms=6.0,
                         in_band=valid, used=used, kept_out_of_band=kept)
    return FrameEvent(record=record, image=np.zeros((960, 1280), np.uint8), center_cols=COLS,
                      center_rows=np.full(COLS.size, 480.0),
                      new_points=points if used else np.zeros((0, 3)),
                      progress=0.5, total_points=1000)


def test_a_frame_out_of_the_band_whose_points_were_kept_shows_them_valid() -> None:
    for event in (_event(valid=False, used=True),  # a fixed run, over-exposed
                  _event(valid=False, used=True, kept=True)):  # a profile's last take
        p = frame_profile(event)
        assert p.valid.tolist() == [True] * COLS.size
        assert p.columns.tolist() == COLS.tolist()
        np.testing.assert_array_equal(p.x_mm, event.new_points[:, 0])
        np.testing.assert_array_equal(p.z_mm, event.new_points[:, 2])


def test_a_frame_in_the_band_shows_its_points_and_a_retaken_one_none() -> None:
    p = frame_profile(_event(valid=True, used=True))
    assert p.valid.all() and p.columns.size == COLS.size
    retaken = frame_profile(_event(valid=False, used=False))  # no calibration: no points
    assert retaken.columns.size == 0 and not retaken.valid.any()
