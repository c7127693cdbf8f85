"""A simulated calibration against the simulator's truth (issue 12, acceptance 1,
looser bounds than the issue's; docs/results.md "Calibration error" has the numbers)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from stripescan.calibrate.simulated import (
    SimulatedCalibration,
    calibration_errors,
    field_pixels,
    plane_camera,
    plane_gap_mm,
    simulated_calibration,
)
from stripescan.devices import simulated_rig, with_calibration
from stripescan.geometry.calibration import Calibration
from stripescan.parts import load_part
from stripescan.scan import ScanConfig, run_scan
from stripescan.sim import SimulatedRig
from stripescan.sim.target import axis_rotation

PART = "pink_concave"


@pytest.fixture(scope="module")
def sim() -> SimulatedCalibration:
    return simulated_calibration(0)


def test_the_truth_is_the_simulated_rigs_own_calibration(sim: SimulatedCalibration) -> None:
    assert sim.truth == SimulatedRig(load_part(PART), seed=0).calibration


def test_a_calibration_from_12_board_views_and_6_laser_pairs_is_near_the_truth(
        sim: SimulatedCalibration) -> None:
    e = sim.errors
    assert sim.result.views_used == 18  # 12 boards and the 6 laser views' boards
    assert abs(e.fx_pct) < 1.0 and abs(e.fy_pct) < 1.0
    assert abs(e.cx_px) < 3.0 and abs(e.cy_px) < 3.0
    assert e.normal_deg < 0.2
    assert abs(e.offset_centre_mm) < 0.1 and e.offset_points_mm < 0.1
    assert e.scan_dir_deg < 0.2
    assert e.rotation_deg < 0.2 and e.centre_mm < 0.3
    assert e.field_rms_mm < 0.05  # a pixel triangulates within 50 µm of the truth


def _as_truth(sim: SimulatedCalibration) -> SimulatedCalibration:
    """The fixture's result with every measured quantity replaced by the truth's."""
    t = sim.truth
    _, _, X_s = field_pixels(t)
    result = replace(sim.result, calibration=t, K=t.K, laser_plane_camera=plane_camera(t),
                     scan_dir_camera=t.R.T @ t.scan_dir, laser_points=(X_s - t.t) @ t.R)
    return SimulatedCalibration(result, t, calibration_errors(result, t))


def test_the_errors_of_known_perturbations(sim: SimulatedCalibration) -> None:
    """Each error reads back the perturbation put into an otherwise true result."""
    base = _as_truth(sim)
    t, r = base.truth, base.result
    zero = base.errors
    for key in ("fx_pct", "cx_px", "normal_deg", "offset_centre_mm", "offset_points_mm",
                "offset_field_max_mm", "scan_dir_deg", "centre_mm", "field_rms_mm"):
        assert abs(getattr(zero, key)) < 1e-6, key
    K = t.K.copy()
    K[0, 0] *= 1.01
    K[1, 2] += 2.5
    assert calibration_errors(replace(r, K=K), t).fx_pct == pytest.approx(1.0)
    assert calibration_errors(replace(r, K=K), t).cy_px == pytest.approx(2.5)
    n, d = plane_camera(t)
    shifted = calibration_errors(replace(r, laser_plane_camera=(n, d + 0.1)), t)
    assert shifted.offset_centre_mm == pytest.approx(0.1)
    assert shifted.offset_points_mm == pytest.approx(0.1)
    assert shifted.offset_field_max_mm == pytest.approx(0.1)
    tilt = axis_rotation(np.array([1.0, 0.0, 0.0]), 0.3)
    turned = calibration_errors(replace(r, laser_plane_camera=(tilt @ n, d),
                                        scan_dir_camera=tilt @ r.scan_dir_camera), t)
    assert turned.normal_deg == pytest.approx(0.3) and turned.scan_dir_deg == pytest.approx(0.3)
    raised = replace(t, t_sensor_camera=(t.t[0], t.t[1], t.t[2] + 0.05))
    moved = calibration_errors(replace(r, calibration=raised), t)
    assert moved.centre_mm == pytest.approx(0.05)
    assert moved.field_z_mean_mm == pytest.approx(0.05)  # the plane y_s = 0 stays
    assert moved.rotation_deg == pytest.approx(0.0, abs=1e-6)


def test_plane_gap_of_two_planes_crossing_at_a_line() -> None:
    a = (np.array([0.0, 0.0, 1.0]), 0.0)
    b = (np.array([0.0, np.sin(0.01), np.cos(0.01)]), 0.0)
    points = np.array([[5.0, 0.0, 0.3], [0.0, 10.0, -0.2], [3.0, -20.0, 0.0]])
    np.testing.assert_allclose(plane_gap_mm(points, a, b), np.abs([0, 10, -20]) * np.sin(0.01))


def _truth_rmse_mm(cal: Calibration | None) -> tuple[float, int]:
    cfg = ScanConfig(part=PART, mode="adaptive", exposure_ms=3.0, step_mm=2.0, seed=0)
    factory = simulated_rig if cal is None else with_calibration(simulated_rig, cal)
    m = run_scan(cfg, rig_factory=factory).metrics
    return float(m["truth_rmse_mm"]), int(m["points"])


def test_a_scan_with_the_measured_calibration_is_nearly_as_accurate(
        sim: SimulatedCalibration) -> None:
    true_rmse, true_points = _truth_rmse_mm(None)
    measured_rmse, measured_points = _truth_rmse_mm(sim.calibration)
    assert measured_points == true_points  # the same frames, another triangulation
    assert measured_rmse < 1.5 * true_rmse
    # the bound is tight enough to see a calibration 0.1 mm off in height
    t = sim.calibration.t
    low = replace(sim.calibration, t_sensor_camera=(t[0], t[1], t[2] - 0.1))
    assert _truth_rmse_mm(low)[0] > 1.5 * true_rmse
