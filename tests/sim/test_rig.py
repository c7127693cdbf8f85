"""Ground truth geometry, occlusion and the device contract of the simulated rig."""

from __future__ import annotations

import numpy as np
import pytest

from stripescan.devices import DeviceError, Rig
from stripescan.geometry import Calibration
from stripescan.parts import load_part
from stripescan.sim import Faults, SimulatedRig
from stripescan.sim.render import CAMERA_OCCLUDED, LASER_SHADOW, VISIBLE


@pytest.mark.parametrize(("name", "stage_mm"), [("plate_matt_ceramic", 30.0), ("sphere", 35.0),
                                                ("sphere", 22.0)])
def test_truth_rows_triangulate_back_to_the_surface(name: str, stage_mm: float) -> None:
    part = load_part(name)
    rig = SimulatedRig(part)
    frame = rig.capture(2.0, stage_mm)
    truth = rig.truth(frame)
    cols = np.nonzero(truth.visible)[0]
    assert cols.size > 800
    pts = rig.calibration.pixel_to_laser_plane(truth.row[cols], cols.astype(float))
    pts = rig.calibration.sensor_to_part(pts, frame.stage_mm)
    # Against the true surface: the point lies on it and on the laser plane.
    z_true = part.height(pts[:, 0], pts[:, 1])
    assert np.max(np.abs(pts[:, 2] - z_true)) < 0.01
    assert np.max(np.abs(pts[:, 1] - stage_mm)) < 0.01
    assert np.max(np.linalg.norm(pts - truth.point_part[cols], axis=1)) < 0.01


def test_calibration_file_round_trip(tmp_path) -> None:
    rig = SimulatedRig(load_part("plate_matt_ceramic"))
    path = tmp_path / "calibration.json"
    rig.calibration.save(path)
    assert Calibration.load(path) == rig.calibration


def test_step_shadows_and_self_block_leave_dark_columns() -> None:
    rig = SimulatedRig(load_part("step_block"))
    # On the block: the laser is shadowed just past its outer edge (x > 20 mm).
    frame = rig.capture(3.0, 30.0)
    truth = rig.truth(frame)
    shadow = np.nonzero(truth.reason == LASER_SHADOW)[0]
    assert shadow.size >= 5
    assert frame.image[:, shadow].max() < 70
    # Just behind the block, the block hides the base from the camera.
    frame = rig.capture(3.0, 44.0)
    truth = rig.truth(frame)
    hidden = np.nonzero(truth.reason == CAMERA_OCCLUDED)[0]
    assert hidden.size > 100
    assert frame.image[:, hidden].max() < 70
    assert not truth.visible[hidden].any()
    lit = np.nonzero(truth.reason == VISIBLE)[0]
    assert np.median(frame.image[:, lit].max(axis=0)) > 70


def test_capture_contract_and_determinism() -> None:
    part = load_part("plate_brown_resin")
    a, b = SimulatedRig(part, seed=5), SimulatedRig(part, seed=5)
    assert isinstance(a, Rig)
    fa, fb = a.capture(5.0, 20.0), b.capture(5.0, 20.0)
    assert fa.image.shape == (960, 1280) and fa.image.dtype == np.uint8
    assert np.array_equal(fa.image, fb.image)
    assert fa.stage_mm == 20.0 and fa.exposure_ms == 5.0
    # Exposure is clamped to the camera's limits and recorded as used.
    lo, hi = a.camera.exposure_limits_ms
    assert a.capture(1e6).exposure_ms == hi
    assert a.capture(1e-9).exposure_ms == lo
    with pytest.raises(DeviceError, match="soft limits"):
        a.capture(1.0, -5.0)


def test_fault_injection() -> None:
    rig = SimulatedRig(load_part("plate_matt_ceramic"), faults=Faults(drop_frame_every=2,
                                                                      stage_stall_at_mm=20.0))
    rig.capture(1.0, 10.0)
    with pytest.raises(DeviceError, match="dropped"):
        rig.capture(1.0, 10.0)
    with pytest.raises(DeviceError, match="stalled"):
        rig.capture(1.0, 25.0)


def test_saturation_and_sensor_noise_floor() -> None:
    rig = SimulatedRig(load_part("plate_matt_ceramic"))
    dark = rig.capture(0.05, 30.0).image
    bright = rig.capture(20.0, 30.0).image
    assert dark.max() < 70  # under-exposed: no effective column
    assert np.median(dark) == rig.sensor.black_level_dn
    assert (bright.max(axis=0) == 255).sum() > 800
