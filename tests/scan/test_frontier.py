"""The per-profile exposure oracle (experiments/frontier.py): its choices against a brute
force over every choice of a small grid, a hand-worked lag, and its probe scans
against the scan's own truth RMSE."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from stripescan.experiments.frontier import (
    ProbeGrid,
    at_points,
    choose,
    frontier,
    lagged,
    probe_scans,
    score,
)
from stripescan.parts import load_part
from stripescan.recording.records import ScanConfig
from stripescan.scan import run_scan


def _random_grid(seed: int, exposures: int = 3, profiles: int = 5) -> ProbeGrid:
    rng = np.random.default_rng(seed)
    counts = rng.integers(0, 50, size=(exposures, profiles))
    sse = counts * rng.uniform(1.0, 100.0, size=(exposures, profiles))
    return ProbeGrid(np.geomspace(1.0, 4.0, exposures), counts, sse)


@pytest.mark.parametrize("seed", range(6))
def test_no_choice_with_as_many_points_has_a_smaller_sum_of_squares(seed: int) -> None:
    grid = _random_grid(seed)
    combos = []
    for idx in itertools.product(range(3), repeat=grid.profiles):
        cols = np.arange(grid.profiles)
        combos.append((int(grid.counts[idx, cols].sum()), float(grid.sse_um2[idx, cols].sum())))
    choices = frontier(grid)
    assert len(choices) >= 2
    for c in choices:
        n = round(c.points_per_frame * grid.profiles)
        s = c.rmse_um ** 2 * n if c.rmse_um is not None else 0.0
        best = min(ss for nn, ss in combos if nn >= n)
        assert s == pytest.approx(best, rel=1e-9, abs=1e-9)
    # the choice with the most points takes every profile's most
    assert choices[-1].points_per_frame == pytest.approx(grid.counts.max(axis=0).mean())


def test_a_hand_worked_grid_and_its_lag() -> None:
    # two exposures, three profiles: the short one suits profiles 0 and 2 (10 points at
    # 1 um^2 each), the long one profile 1 (10 points at 4 um^2 where the short one gives
    # 5 points at 9 um^2 each)
    counts = np.array([[10, 5, 10], [10, 10, 10]])
    sse = np.array([[10.0, 45.0, 10.0], [40.0, 40.0, 40.0]])
    grid = ProbeGrid(np.array([1.0, 2.0]), counts, sse)
    best = choose(grid, lam=1.0)
    assert best.index.tolist() == [0, 1, 0]
    assert best.points_per_frame == pytest.approx(10.0)
    assert best.rmse_um == pytest.approx(math.sqrt(60.0 / 30.0))
    late = lagged(grid, best)  # profile 1 gets profile 0's, profile 2 profile 1's
    assert late.index.tolist() == [0, 0, 1]
    assert late.points_per_frame == pytest.approx(25 / 3)
    assert late.rmse_um == pytest.approx(math.sqrt(95.0 / 25.0))
    assert at_points(frontier(grid), 9.0).points_per_frame >= 9.0
    assert at_points(frontier(grid), 11.0) is None
    assert score(grid, [1, 1, 1]).rmse_um == pytest.approx(2.0)


def test_probe_scans_hold_each_fixed_scans_points_and_truth_rmse() -> None:
    part = load_part("plate_matt_ceramic")
    exposures = (1.0, 3.0)
    grid = probe_scans(part, seed=0, exposures_ms=exposures, step_mm=3.0)
    for i, t in enumerate(exposures):
        run = run_scan(ScanConfig(part=part.name, step_mm=3.0, mode="fixed", exposure_ms=t,
                                  seed=0), part=part)
        assert grid.counts[i].sum() == run.metrics["points"] - run.metrics["off_part_points"]
        rmse_um = math.sqrt(grid.sse_um2[i].sum() / grid.counts[i].sum())
        assert rmse_um == pytest.approx(1000 * run.metrics["truth_rmse_mm"], rel=1e-6)
    assert grid.profiles == len(run.records)
