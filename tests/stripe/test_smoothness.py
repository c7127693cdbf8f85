"""Centre-line smoothness (Table 2): MLS residuals, and the exposure ordering."""

from __future__ import annotations

import numpy as np
import pytest

from stripescan.stripe import extract_centers, smoothness
from stripescan.stripe.smoothness import mls_fit, segment_ids


def test_a_smooth_line_has_no_residual() -> None:
    cols = np.arange(0, 400, dtype=np.float64)
    rows = 100.0 + 0.3 * cols + 2e-4 * cols**2 + 5.0 * np.sin(cols / 80.0)
    s = smoothness(cols, rows)
    assert s.count == 400
    assert s.avr_px < 2e-3 and s.rmse_px < 3e-3


def test_rmse_measures_the_noise() -> None:
    rng = np.random.default_rng(0)
    cols = np.arange(2000, dtype=np.float64)
    noise = 0.3
    rows = 200.0 + 20.0 * np.sin(cols / 150.0) + rng.normal(0.0, noise, cols.size)
    s = smoothness(cols, rows, radius_px=15.0)
    # the local quadratic absorbs a little of the noise (leverage of the point itself)
    assert 0.8 * noise < s.rmse_px < noise
    assert s.avr_px == pytest.approx(s.rmse_px * np.sqrt(2 / np.pi), rel=0.08)


def test_steps_and_gaps_cut_the_line_into_segments() -> None:
    cols = np.r_[np.arange(0, 100), np.arange(120, 200)].astype(np.float64)
    rows = np.where(cols < 60, 50.0, 80.0)  # a 30 px step at column 60, a gap at 100-120
    np.testing.assert_array_equal(np.unique(segment_ids(cols, rows)), [0, 1, 2])
    s = smoothness(cols, rows)
    assert s.rmse_px < 1e-9  # the step is geometry, not noise
    fitted = mls_fit(cols, rows)  # without segments the fit smears the step
    assert np.nanmax(np.abs(fitted - rows)) > 1.0


def test_too_few_neighbours_give_nan() -> None:
    s = smoothness([0.0, 50.0, 100.0], [1.0, 2.0, 3.0])
    assert s.count == 0 and np.isnan(s.avr_px)


@pytest.mark.parametrize("part_name", ["pink_concave", "brown_convex"])
def test_over_exposed_stripes_are_roughest(part_name: str) -> None:
    """Paper Table 2, as far as this sensor model reproduces it: over-exposed centre
    lines (ASW 22 px) are the least smooth, averaged over three profiles. (Well-exposed
    lines beat under-exposed ones on the concave part only, and 7 px lines beat
    both: docs/table2.md.)"""
    from stripescan.parts import load_part
    from stripescan.scan.exposure import find_exposure_ms
    from stripescan.sim import SimulatedRig

    part = load_part(part_name)
    lo, hi = part.scan_range_mm
    scores: dict[str, list[tuple[float, float]]] = {"under": [], "well": [], "over": []}
    for frac in (0.3, 0.5, 0.7):
        stage_mm = lo + frac * (hi - lo)
        for label, target in (("under", 5.0), ("well", 10.0), ("over", 22.0)):
            rig = SimulatedRig(part, seed=1)
            exposure_ms = find_exposure_ms(rig, stage_mm, target)
            image = rig.capture(exposure_ms=exposure_ms, stage_mm=stage_mm).image
            centers = extract_centers(image)
            s = smoothness(centers.columns, centers.rows)
            scores[label].append((s.avr_px, s.rmse_px))
    mean = {k: np.mean(v, axis=0) for k, v in scores.items()}
    for i in range(2):  # AVR, RMSE
        assert mean["over"][i] > 1.2 * mean["well"][i]
        assert mean["over"][i] > 1.2 * mean["under"][i]


@pytest.mark.parametrize("part_name", ["pink_concave", "brown_convex"])
def test_well_exposed_at_the_sensors_set_point_is_smoothest(part_name: str, paper_width) -> None:
    """Smoothness stands in for accuracy where there is no ground truth: it must rank
    centre lines as the simulator's truth does. Three exposures around this sensor's
    set point, the paper's criterion computed independently (``paper_width``: curve_fit
    on the rendered frames): under (0.7 x), at it, and over (22 px); six frames each.
    Their order in AVR and in RMSE is the order of the true centre scatter (the
    centres' RMS distance from the true stripe row, about their mean offset), and the
    over-exposed line is the roughest by far (paper Table 2). Which of under and "well"
    is smoother depends on the part (docs/table2.md); the ranking must follow the truth."""
    from stripescan.parts import load_part
    from stripescan.scan.exposure import find_exposure_ms
    from stripescan.sim import SimulatedRig

    part = load_part(part_name)
    stage_mm = 0.5 * sum(part.scan_range_mm)
    set_point_px = paper_width(part_name, stage_mm)
    assert 4.0 < set_point_px < 14.0  # a stripe, not a failed fit
    scores = {}
    for label, target in (("under", 0.7 * set_point_px), ("well", set_point_px),
                          ("over", 22.0)):
        rig = SimulatedRig(part, seed=1)
        exposure_ms = find_exposure_ms(rig, stage_mm, target)
        values = []
        for _ in range(6):
            frame = rig.capture(exposure_ms=exposure_ms, stage_mm=stage_mm)
            centers = extract_centers(frame.image)
            s = smoothness(centers.columns, centers.rows)
            error = centers.rows - rig.truth(frame).row[centers.columns]
            error = error[np.isfinite(error)]
            values.append((s.avr_px, s.rmse_px, float(np.std(error))))
        scores[label] = np.mean(values, axis=0)
    labels = list(scores)
    truth_order = sorted(labels, key=lambda k: scores[k][2])
    for i in range(2):  # AVR, RMSE
        assert sorted(labels, key=lambda k: scores[k][i]) == truth_order, scores
        assert scores["over"][i] > 1.5 * max(scores["well"][i], scores["under"][i]), scores
