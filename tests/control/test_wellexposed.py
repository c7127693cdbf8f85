"""The well_exposed controller: its prediction against frames the simulator renders at
the predicted exposure, and its steps against hand computations (control/wellexposed.py)."""

from __future__ import annotations

import numpy as np
import pytest

from stripescan.control import (
    ControlConfig,
    Measurement,
    WellExposedController,
    make_controller,
    predicted_information,
    predicted_levels,
)
from stripescan.control.wellexposed import LEVELS, WEIGHTS
from stripescan.devices.factory import simulated_rig
from stripescan.experiments.compare import run_config
from stripescan.parts import load_part
from stripescan.recording.records import ScanConfig


def frame_peaks(values: list[float], dark: int, dark_dn: float = 3.0) -> np.ndarray:
    """Columns at ``values`` DN and ``dark`` more at the dark level (unlit)."""
    return np.array(values + [dark_dn] * dark, dtype=np.uint8)


def test_levels_are_linear_above_the_clamp_and_clipped_columns_at_their_bound() -> None:
    p = np.array([100.0, 255.0])
    lev = predicted_levels(p, 2.0, offset_dn=37.0, clip_dn=255.0, clipped_over=1.5)
    assert lev[0] == pytest.approx((137.0 * 2 - 37) / 255)
    assert lev[1] == pytest.approx((292.0 * 1.5 * 2 - 37) / 255)
    # a clipped column stays at least clipped_over x over when stepped down by it
    assert predicted_levels(p, 1 / 1.5, offset_dn=37.0, clip_dn=255.0,
                            clipped_over=1.5)[1] == pytest.approx(1.0)


def test_the_prediction_matches_a_frame_rendered_at_the_predicted_exposure() -> None:
    """Ground truth: the simulator's frame at 2 T against the prediction from its frame
    at T (same part, stage and seed): each unclipped column's peak within shot noise, and
    the count of columns giving a point (peak at theta_g) within 3 %."""
    part = load_part("mickey_mouse")
    lo, hi = part.scan_range_mm
    rig = simulated_rig(part, 7)
    at_t = rig.capture(0.5, (lo + hi) / 2).image.max(axis=0).astype(np.float64)
    at_2t = rig.capture(1.0, (lo + hi) / 2).image.max(axis=0).astype(np.float64)
    pred = 255.0 * predicted_levels(at_t, 2.0, offset_dn=37.0, clip_dn=255.0, clipped_over=1.5)
    known = at_t > 4.0
    both = known & (at_t >= 70) & (at_2t < 255)
    assert both.sum() > 100
    rel = np.abs(pred[both] - at_2t[both]) / at_2t[both]
    assert np.median(rel) < 0.03 and np.percentile(rel, 95) < 0.1
    counted = np.count_nonzero(known & (pred >= 70))
    measured = np.count_nonzero(known & (at_2t >= 70))
    assert counted == pytest.approx(measured, rel=0.03)
    # without the clamp's offset the prediction is off by far more than that
    naive = at_t[both] * 2.0
    assert np.median(np.abs(naive - at_2t[both]) / at_2t[both]) > 3 * np.median(rel)


def test_information_weights_each_column_by_its_predicted_level() -> None:
    # two columns at level 0.94 (weight 1) and one at 70 DN - 1 (under theta_g: no point)
    dn = 0.94 * 255
    info = predicted_information(np.array([dn, dn, 69.0, 3.0]), 1.0, low_dn=70.0,
                                 clip_dn=255.0, offset_dn=37.0, dark_dn=3.0)
    assert info == pytest.approx(2.0)
    assert max(WEIGHTS) == 1.0 and LEVELS[WEIGHTS.index(1.0)] == pytest.approx(0.94)


def test_a_dim_unclipped_frame_steps_up_to_the_best_level_in_one_step() -> None:
    ctl = make_controller("well_exposed", ControlConfig())
    assert isinstance(ctl, WellExposedController) and not ctl.selects_by_band
    s0 = ctl.initial_state(1.0)
    peaks = frame_peaks([100.0] * 60, 40)
    scale, _ = ctl.best_scale(peaks, 4.0)
    level = ((100 + 37) * scale - 37) / 255
    assert 0.84 <= level <= 1.10  # the best-weighted levels
    state, nxt = ctl.step(s0, Measurement(9.0, 1.0, column_peaks_dn=peaks))
    assert nxt == pytest.approx(scale) and scale > 1.9 and state.action == "iterate"


def test_a_clipped_frame_steps_down_within_the_bound_and_a_good_one_holds() -> None:
    ctl = WellExposedController(ControlConfig())
    s0 = ctl.initial_state(2.0)
    # half the lit columns clipped: down, at most x0.5 (clipped: the x2 bound)
    state, nxt = ctl.step(s0, Measurement(9.0, 2.0, column_peaks_dn=frame_peaks(
        [255.0] * 30 + [200.0] * 30, 40)))
    assert 1.0 <= nxt < 2.0 and state.action == "iterate"
    # every lit column at 0.94 of the clip: nothing to gain, hold
    state, nxt = ctl.step(s0, Measurement(9.0, 2.0, column_peaks_dn=frame_peaks(
        [240.0] * 60, 40)))
    assert nxt == 2.0 and state.action == "hold"
    # too few lit columns: up by recover_up_factor (x4: nothing clipped, exact)
    state, nxt = ctl.step(s0, Measurement(None, 2.0, column_peaks_dn=frame_peaks(
        [150.0] * 10, 90)))
    assert nxt == pytest.approx(8.0) and state.action == "recover_up"


def test_the_width_guard_and_the_checks() -> None:
    ctl = WellExposedController(ControlConfig(band_px=(8.0, 12.0)))
    s0 = ctl.initial_state(2.0)
    peaks = frame_peaks([100.0] * 60, 40)  # alone, a step up
    state, nxt = ctl.step(s0, Measurement(15.0, 2.0, column_peaks_dn=peaks))
    assert nxt == pytest.approx(2.0 * 12.0 / 15.0) and state.action == "recover_down"
    with pytest.raises(ValueError, match="clipped_over >= 1"):
        WellExposedController(clipped_over=0.5)
    with pytest.raises(ValueError, match="needs the frame's column peaks"):
        ctl.step(s0, Measurement(10.0, 1.0))


def test_the_comparison_label_runs_it() -> None:
    cfg = run_config("well_exposed", ScanConfig(part="mickey_mouse"), 1.0, 4.0)
    assert cfg.mode == "adaptive" and cfg.controller == "well_exposed"
    assert cfg.exposure_ms == pytest.approx(2.0)
