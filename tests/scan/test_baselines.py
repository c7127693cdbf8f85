"""The baselines' pure parts: multi-exposure column choice, normal-distance truth
errors, scan time, the best-fixed choice and the comparison's labels."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from stripescan.experiments.baselines import (
    find_best_fixed,
    log_exposures_ms,
    most_points_exposure,
    oracle_exposure,
    sweep_profiles_mm,
)
from stripescan.experiments.compare import RUN_LABELS, check_labels, comparison_runs
from stripescan.parts import load_part
from stripescan.scan import ScanConfig
from stripescan.scan.metrics import error_summary, scan_time_s, truth_errors, truth_normal_errors
from stripescan.scan.multiexposure import choose_columns, multi_exposures_ms
from stripescan.sim import SimulatedRig


def test_each_column_comes_from_the_unclipped_frame_nearest_the_set_point() -> None:
    # Three frames (short, mid, long) over columns 0..4, set point 10 px.
    cols = [np.array([0, 1, 2, 3]), np.array([0, 1, 2, 3, 4]), np.array([1, 2, 3, 4])]
    widths = [np.array([6.0, 7.0, 9.0, 4.0]), np.array([9.0, 10.5, 13.0, 8.0, 7.0]),
              np.array([12.0, 10.2, 11.0, 9.5])]
    peaks = [np.array([200, 210, 230, 120], np.uint8), np.array([240, 255, 255, 220, 200], np.uint8),
             np.array([255, 255, 255, 250], np.uint8)]
    keep = choose_columns(cols, widths, peaks, target_px=10.0)
    # column 0: 9.0 (mid) beats 6.0; 1: mid is clipped, long clipped -> short 7.0;
    # 2: only short unclipped -> 9.0; 3: long 11.0 is clipped, mid 8.0 beats short 4.0;
    # 4: long 9.5 (unclipped) beats mid 7.0.
    chosen = {int(c): k for k, (cc, m) in enumerate(zip(cols, keep, strict=True)) for c in cc[m]}
    assert chosen == {0: 1, 1: 0, 2: 0, 3: 1, 4: 2}
    assert sum(int(m.sum()) for m in keep) == 5
    # Every frame clipped in a column: the clipped one nearest the set point.
    keep = choose_columns([np.array([7]), np.array([7])], [np.array([14.0]), np.array([11.0])],
                          [np.array([255], np.uint8), np.array([255], np.uint8)], target_px=10.0)
    assert [m.tolist() for m in keep] == [[False], [True]]


def test_multi_exposures_are_log_spaced_around_the_base() -> None:
    assert multi_exposures_ms(2.0, 3, 4.0) == pytest.approx((0.5, 2.0, 8.0))
    assert multi_exposures_ms(1.0, 2, 4.0) == pytest.approx((0.5, 2.0))
    assert multi_exposures_ms(10.0, 3, 10.0, (0.05, 50.0)) == pytest.approx((1.0, 10.0, 50.0))
    with pytest.raises(ValueError, match="exposures must be 2 to 5"):
        multi_exposures_ms(1.0, 6, 2.0)


def _with_surface(surface, name: str = "tilted"):  # type: ignore[no-untyped-def]
    base = load_part("plate_matt_ceramic")
    return dataclasses.replace(base, name=name, _surface=surface)


def test_normal_distance_on_a_tilted_plane_is_the_vertical_times_cos_theta() -> None:
    theta = np.deg2rad(30.0)
    part = _with_surface(lambda x, y: 4.0 + np.tan(theta) * np.asarray(x) + 0.0 * np.asarray(y))
    rng = np.random.default_rng(1)
    xy = np.column_stack([rng.uniform(-10, 10, 200), rng.uniform(5, 30, 200)])
    # Points at a known normal offset d from the plane: p = surface point + d n.
    d = rng.uniform(-0.05, 0.05, 200)
    n = np.array([-np.sin(theta), 0.0, np.cos(theta)])
    surf = np.column_stack([xy, 4.0 + np.tan(theta) * xy[:, 0]])
    pts = surf + d[:, None] * n
    assert truth_normal_errors(pts, part) == pytest.approx(d, abs=1e-9)
    assert truth_errors(pts, part) == pytest.approx(np.abs(d) / np.cos(theta), abs=1e-9)
    s = error_summary(truth_normal_errors(pts, part))
    assert s["truth_bias_mm"] == pytest.approx(d.mean(), abs=1e-9)
    assert s["truth_rmse_mm"] == pytest.approx(np.sqrt(np.mean(d**2)), abs=1e-9)
    assert s["truth_p95_mm"] == pytest.approx(np.percentile(np.abs(d), 95), abs=1e-9)


def test_normal_distance_on_a_sphere_is_the_radial_distance() -> None:
    r, c = 20.0, np.array([0.0, 20.0, -10.0])
    part = _with_surface(lambda x, y: c[2] + np.sqrt(np.maximum(
        r**2 - np.asarray(x) ** 2 - (np.asarray(y) - c[1]) ** 2, 0.0)), name="ball")
    rng = np.random.default_rng(2)
    u = rng.normal(size=(300, 3))
    u[:, 2] = np.abs(u[:, 2]) + 1.0  # the upper cap, slopes up to about 60 degrees
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    d = rng.uniform(-0.05, 0.05, 300)
    pts = c + (r + d)[:, None] * u
    got = truth_normal_errors(pts, part)
    # First order: off by about d^2 tan^2(theta) / (2 R) (a 0.4 % bound at 60 degrees).
    tan2 = (u[:, 0] ** 2 + u[:, 1] ** 2) / u[:, 2] ** 2
    assert np.all(np.abs(got - d) <= d**2 * (1 + tan2) / r + 1e-9)
    assert np.abs(got - d).max() < 0.01 * np.abs(d).max()
    vertical = truth_errors(pts, part)  # the old figure is off by 1 / cos(theta), up to 2x
    assert np.abs(vertical - np.abs(d)).max() > 0.02


def test_scan_time_follows_the_rigs_clock() -> None:
    part = load_part("plate_matt_ceramic")
    rig = SimulatedRig(part, seed=0)
    plan = [(0.3, 10.0), (30.0, 10.0), (2.0, 10.2), (2.0, 18.0)]  # frame-, exposure-, travel-bound
    frames = [rig.capture(t, y) for t, y in plan]
    start = frames[0].timestamp_s - max(1 / rig.camera.frame_rate_hz, plan[0][0] * 1e-3)
    got = scan_time_s([f.exposure_ms for f in frames], [f.stage_mm for f in frames],
                      frame_rate_hz=rig.camera.frame_rate_hz, stage_speed_mm_s=rig.stage.speed_mm_s)
    assert got == pytest.approx(frames[-1].timestamp_s - start)
    assert got == pytest.approx(1 / 54 + 0.030 + 1 / 54 + 7.8 / rig.stage.speed_mm_s)


def test_best_fixed_is_the_smoothed_argmax_of_an_independent_sweep() -> None:
    from stripescan.geometry import triangulate
    from stripescan.stripe import extract_centers

    part = load_part("pink_concave")
    exposures = log_exposures_ms(0.2, 20.0, 4)
    sweep = find_best_fixed(part, exposures_ms=exposures, profiles=2)
    assert sweep.frames == 8 and len(sweep.points_per_frame) == 4
    # The same frames counted by hand: centres that triangulate to finite points.
    rig = SimulatedRig(part, seed=0)
    counts = np.zeros(4)
    for y in sweep_profiles_mm(part, 2):
        for i, t in enumerate(exposures):
            f = rig.capture(t, y)
            c = extract_centers(f.image)
            pts = triangulate(c.columns, c.rows, rig.calibration, f.stage_mm)
            counts[i] += np.all(np.isfinite(pts), axis=1).sum()
    assert sweep.points_per_frame == pytest.approx(tuple(counts / 2))
    # picked on the counts smoothed over neighbouring exposures (1/4, 1/2, 1/4)
    padded = np.concatenate([counts[:1], counts, counts[-1:]])
    smooth = padded[:-2] / 4 + padded[1:-1] / 2 + padded[2:] / 4
    assert sweep.best_points_ms == exposures[int(np.argmax(smooth))]
    rmse = [v for v in sweep.truth_rmse_mm if v is not None]
    assert sweep.best_rmse_ms == exposures[sweep.truth_rmse_mm.index(min(rmse))]


def test_comparison_labels_and_configs() -> None:
    base = ScanConfig(part="sphere")
    runs = dict(comparison_runs(base, 1.0, 4.0, labels=RUN_LABELS, best_fixed_ms=2.5,
                                oracle_ms=1.7))
    assert list(runs) == ["Ta", "Tb", "best_fixed", "fixed_oracle", "intensity", "adaptive",
                          "adaptive_secant", "multi_exposure", "clip_share", "well_exposed"]
    assert (runs["clip_share"].mode, runs["clip_share"].controller) == ("adaptive", "clip_share")
    assert [(runs[k].mode, runs[k].exposure_ms) for k in ("Ta", "Tb", "best_fixed",
                                                          "fixed_oracle")] == [
        ("fixed", 1.0), ("fixed", 4.0), ("fixed", 2.5), ("fixed", 1.7)]
    with pytest.raises(ValueError, match="fixed_oracle needs the sweep's oracle exposure"):
        comparison_runs(base, 1.0, 4.0, labels=["fixed_oracle"])
    assert {k: (runs[k].mode, runs[k].controller) for k in ("intensity", "adaptive",
                                                             "adaptive_secant")} == {
        "intensity": ("adaptive", "intensity"), "adaptive": ("adaptive", "linear"),
        "adaptive_secant": ("adaptive", "secant")}
    # The paper's runs keep the paper's rule (out-of-band frames dropped, sec. 6.5) where
    # an operator's scan, and so the base, retakes them (issue 23).
    assert base.out_of_band == "retake"
    assert {k: runs[k].out_of_band for k in ("adaptive", "adaptive_secant")} == {
        "adaptive": "drop", "adaptive_secant": "drop"}
    multi = runs["multi_exposure"]
    assert multi.mode == "multi_exposure" and multi.exposures == 3
    assert multi_exposures_ms(multi.exposure_ms, 3, multi.exposure_ratio) == pytest.approx(
        (1.0, 2.0, 4.0))
    # The paper's comparison without labels; a subset in the canonical order.
    assert [k for k, _ in comparison_runs(base, 1.0, 4.0, ("linear", "secant"))] == [
        "Ta", "Tb", "adaptive", "adaptive_secant"]
    assert check_labels(["multi_exposure", "Ta", "Ta"]) == ("Ta", "multi_exposure")
    with pytest.raises(ValueError, match="unknown run nope"):
        check_labels(["Ta", "nope"])


def test_the_oracle_is_the_lowest_rmse_among_exposures_that_scan() -> None:
    # 0.5 ms measures few columns very well; among those with at least half the most
    # points per frame (400 of 800) the lowest RMSE is 2 ms's 7 um, not 4 ms's 9 um.
    exposures = (0.5, 1.0, 2.0, 4.0, 8.0)
    points = (120.0, 450.0, 700.0, 800.0, 390.0)
    rmse = (0.004, 0.008, 0.007, 0.009, None)
    assert oracle_exposure(exposures, points, rmse) == 2.0
    assert oracle_exposure(exposures, points, (None,) * 5) is None  # no truth: no oracle


def test_best_fixed_picks_a_plateau_over_a_lone_peak() -> None:
    # 900 points at 2 ms between 500 and 600 is a peak three profiles' noise can make;
    # 880 and 860 at 8 and 16 ms a plateau: smoothed (1/4, 1/2, 1/4) 2 ms reads 725
    # and 8 ms 805.
    exposures = (0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0)
    points = (100.0, 500.0, 900.0, 600.0, 880.0, 860.0, 300.0, 100.0)
    assert most_points_exposure(exposures, points) == 8.0
    assert most_points_exposure((1.0, 2.0), (5.0, 5.0)) == 1.0  # a tie: the shorter
