"""A live turntable scan (issue 25, acceptance 1): the simulated turntable turns the
vase a full turn at 1.8 deg per frame; the cloud closes, and its error against the mesh
(each point's signed distance to the STL's triangles) stays within twice that of a
linear scan of the same part's top (its error against the height field)."""

from __future__ import annotations

import numpy as np
import pytest

from stripescan.parts import load_part
from stripescan.recording.records import ScanConfig
from stripescan.scan import run_scan
from stripescan.scan.rotary import point_profiles


@pytest.fixture(scope="module")
def linear_top_rmse() -> float:
    part = load_part("vase_thread")
    r = run_scan(ScanConfig(part=part.name, mode="fixed", exposure_ms=2.0, stage="linear",
                            step_mm=0.5), part=part)
    assert r.status == "finished" and "motion" not in r.metrics  # a linear run
    return float(r.metrics["truth_rmse_mm"])


@pytest.mark.parametrize(("mode", "controller"), [("fixed", "linear"),
                                                   ("adaptive", "secant"),
                                                   ("adaptive", "clip_share")])
def test_a_full_turn_closes_and_its_error_is_within_twice_a_linear_scans(
        mode: str, controller: str, linear_top_rmse: float) -> None:
    part = load_part("vase_thread")
    result = run_scan(ScanConfig(part=part.name, mode=mode, controller=controller,
                                 exposure_ms=2.0), part=part)
    m = result.metrics
    assert result.status == "finished", result.error
    assert m["motion"] == "rotary" and m["profiles_per_turn"] == 200
    angles = sorted({round(r.stage_mm, 6) for r in result.records})
    assert len(angles) == 200 and angles[0] == 0.0 and abs(angles[-1] - 358.2) < 1e-6
    # closed: every profile joined to the next, the last to the first
    assert m["closed"] is True and m["joined_share"] == 1.0
    surface = result.surface
    assert surface is not None and surface.n_faces > 100_000
    prof = point_profiles(result.records, result.point_props["frame"], _motion(result))
    pairs = np.sort(prof[surface.point_index][surface.faces], axis=1)
    assert np.any((pairs[:, 0] == 0) & (pairs[:, 2] == 199))
    assert m["coverage"] >= 0.99
    # the points lie all round the axis, on the part (vase: radius 8..22.2 mm)
    radius = np.hypot(result.points[:, 0], result.points[:, 1])
    assert 7.0 < radius.min() and radius.max() < 22.5
    assert m["truth_rmse_mm"] <= 2.0 * linear_top_rmse, (m["truth_rmse_mm"], linear_top_rmse)


def _motion(result):  # the run's motion again, as the engine planned it
    from stripescan.scan.motion import motion_plan

    part = load_part("vase_thread")
    return motion_plan(result.config, part, frame_rate_hz=50.0, rotary=True)


def test_part_of_a_turn_is_not_closed() -> None:
    part = load_part("vase_thread")
    result = run_scan(ScanConfig(part=part.name, mode="fixed", exposure_ms=2.0,
                                 step_deg=3.6, start_deg=0.0, stop_deg=90.0), part=part)
    m = result.metrics
    assert len(result.records) == 26 and m["full_turn"] is False
    assert m["closed"] is False
    assert m["joined_share"] == pytest.approx(25 / 100)


def test_a_turntable_range_outside_a_turn_and_continuous_motion_are_refused() -> None:
    part = load_part("vase_thread")
    with pytest.raises(ValueError, match="stop_deg < start_deg \\+ 360"):
        run_scan(ScanConfig(part=part.name, mode="fixed", start_deg=10.0, stop_deg=400.0),
                 part=part)
    with pytest.raises(ValueError, match="step mode"):
        run_scan(ScanConfig(part=part.name, mode="fixed", speed_mm_s=5.0), part=part)


@pytest.mark.parametrize("seed", [0, 1])
def test_a_turn_with_the_measured_axis_is_within_1_3_times_the_true_axis_error(seed: int) -> None:
    """Acceptance 2's second half: the axis calibrated from 12 board poses over 180 deg
    (calibrate.simulated), the same turn triangulated with it and with the true one."""
    from stripescan.calibrate.simulated import simulated_turntable_calibration
    from stripescan.devices.factory import simulated_rig, with_calibration

    measured = simulated_turntable_calibration(seed)
    assert measured.calibration.motion == "rotary"
    part = load_part("vase_thread")
    config = ScanConfig(part=part.name, mode="fixed", exposure_ms=2.0, step_deg=3.6, seed=seed)
    true = run_scan(config, part=part, rig_factory=simulated_rig).metrics
    got = run_scan(config, part=part, rig_factory=with_calibration(
        simulated_rig, measured.calibration, name="measured")).metrics
    assert got["calibration"] == "measured" and got["closed"] is True
    assert got["truth_rmse_mm"] <= 1.3 * true["truth_rmse_mm"], (got["truth_rmse_mm"],
                                                                 true["truth_rmse_mm"])


def test_a_rig_made_for_a_run_it_cannot_scan_is_closed() -> None:
    """run_scan refuses a range past a turn after the factory opened the rig: the rig is
    closed again (before, _start raised outside the try that closes it)."""
    from stripescan.devices.factory import simulated_rig

    closed: list[bool] = []

    def factory(part, seed, faults):  # the simulator, its close() counted
        rig = simulated_rig(part, seed, faults)
        close = rig.close
        rig.close = lambda: (closed.append(True), close())[1]  # type: ignore[method-assign]
        return rig

    part = load_part("vase_thread")
    with pytest.raises(ValueError, match="start_deg \\+ 360"):
        run_scan(ScanConfig(part=part.name, mode="fixed", start_deg=10.0, stop_deg=400.0),
                 part=part, rig_factory=factory)
    assert closed == [True]
