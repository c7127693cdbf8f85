"""The pairwise-matched truth RMSE and a comparison's verdict (issue 23, acceptance 4),
on synthetic runs whose errors are known: the expected figures are worked out here
from the errors the test draws, not taken from the code."""

from __future__ import annotations

import numpy as np
import pytest

from stripescan.experiments.matched import (
    comparison_verdict,
    matched_difference,
    matched_rmse,
    matched_run,
)

PROFILES = np.round(np.arange(40) * 0.5, 6)  # stage positions, mm
COLUMNS = np.arange(200)
EASY = COLUMNS >= 100  # a dull half of the part; the other half is shiny


def _grid(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    stage, col = np.meshgrid(PROFILES, COLUMNS[mask], indexing="ij")
    return stage.ravel(), col.ravel()


def test_shared_points_reverse_a_verdict_that_plain_rmse_gets_wrong() -> None:
    rng = np.random.default_rng(7)
    # A measures every column: 10 um on the shiny half, 2 um on the dull one.
    sa, ca = _grid(np.ones(COLUMNS.size, bool))
    ea = np.where(ca >= 100, 0.002, 0.010) * rng.choice([-1.0, 1.0], size=ca.size)
    # B measures the dull half only, at 3 um.
    sb, cb = _grid(EASY)
    eb = 0.003 * rng.choice([-1.0, 1.0], size=cb.size)
    plain_a, plain_b = np.sqrt(np.mean(ea**2)), np.sqrt(np.mean(eb**2))
    assert plain_a == pytest.approx(np.sqrt((0.010**2 + 0.002**2) / 2))
    assert plain_b < plain_a  # plain RMSE says B
    a, b = matched_run(sa, ca, ea), matched_run(sb, cb, eb)
    m = matched_rmse(a, b)
    assert m["shared"] == PROFILES.size * 100
    assert m["shared_of_a"] == pytest.approx(0.5) and m["shared_of_b"] == pytest.approx(1.0)
    assert m["rmse_a_mm"] == pytest.approx(0.002) and m["rmse_b_mm"] == pytest.approx(0.003)
    d = matched_difference(a, b)
    assert d["difference_mm"] == pytest.approx(-0.001)
    assert d["low_mm"] - 1e-12 <= -0.001 <= d["high_mm"] + 1e-12 and d["high_mm"] < 0
    verdict = comparison_verdict({"A": a, "B": b}, {"A": plain_a, "B": plain_b})
    assert verdict["pick"] == "A", verdict
    assert verdict["text"].startswith("pick A: ") and "closest B, by 1.00 um" in verdict["text"]


def test_runs_of_the_same_error_have_no_clear_winner_and_the_interval_covers_the_truth() -> None:
    rng = np.random.default_rng(11)
    s, c = _grid(np.ones(COLUMNS.size, bool))
    # Errors correlated along a profile (one offset per profile) plus point noise.
    offset = np.repeat(rng.normal(0, 0.004, PROFILES.size), COLUMNS.size)
    ea = offset + rng.normal(0, 0.003, s.size)
    eb = np.repeat(rng.normal(0, 0.004, PROFILES.size), COLUMNS.size) + rng.normal(0, 0.003, s.size)
    a, b = matched_run(s, c, ea), matched_run(s, c, eb)
    d = matched_difference(a, b)
    true_diff = np.sqrt(np.mean(ea**2)) - np.sqrt(np.mean(eb**2))
    assert d["difference_mm"] == pytest.approx(true_diff)
    assert d["profiles"] == PROFILES.size
    assert d["low_mm"] < 0 < d["high_mm"]  # the same error distribution: no verdict
    # A bootstrap over points would ignore the per-profile offsets and be far narrower.
    assert d["high_mm"] - d["low_mm"] > 0.0005
    verdict = comparison_verdict({"A": a, "B": b},
                                 {"A": float(np.sqrt(np.mean(ea**2))),
                                  "B": float(np.sqrt(np.mean(eb**2)))})
    assert verdict["pick"] is None
    assert verdict["text"].startswith("no clear winner: ")


def test_keys_are_profile_and_column_and_a_repeated_key_takes_its_mean_square() -> None:
    # Two takes of column 5 at 1.0 mm (3 and 4 um): one key of mean square 12.5 um^2.
    a = matched_run([1.0, 1.0, 1.5], [5, 5, 5], [0.003, -0.004, 0.001])
    assert a.keys.size == 2
    assert a.mse[0] == pytest.approx((0.003**2 + 0.004**2) / 2)
    # Same columns at other stage positions share nothing; NaN errors are left out.
    b = matched_run([2.0, 1.5], [5, 5], [0.002, np.nan])
    assert matched_rmse(a, b)["shared"] == 0
    assert matched_difference(a, b)["difference_mm"] is None
    with pytest.raises(ValueError, match="differ in length"):
        matched_run([1.0], [1, 2], [0.0])
    with pytest.raises(ValueError, match="columns must lie in"):
        matched_run([1.0], [-1], [0.0])


def test_a_verdict_needs_two_runs_with_a_truth() -> None:
    a = matched_run([1.0], [1], [0.001])
    v = comparison_verdict({"A": a, "B": a}, {"A": 0.001, "B": None})
    assert v["pick"] is None and v["text"].startswith("no verdict")


def test_study_rows_get_the_matched_rmse_against_the_reference_of_their_seed() -> None:
    from stripescan.experiments.matched import MATCHED_KEY, match_rows
    from stripescan.experiments.summary import summarize

    # Per seed: the reference measures the dull half at 3 um, "wide" every column (10 um
    # shiny, 2 um dull): on the shared points wide reads 2 um against 3 um, every seed.
    sw, cw = _grid(np.ones(COLUMNS.size, bool))
    sr, cr = _grid(EASY)
    rows = []
    for seed in range(3):
        wide = matched_run(sw, cw, np.where(cw >= 100, 0.002, 0.010) + 0.0001 * seed)
        ref = matched_run(sr, cr, np.full(cr.size, 0.003))
        for label, run in (("ref", ref), ("wide", wide)):
            rows.append({"part": "p", "variant": "v", "label": label, "seed": seed,
                         "truth_rmse_mm": float(np.sqrt(run.mse.mean())), MATCHED_KEY: run})
    out = match_rows(rows, reference="ref")
    assert all(MATCHED_KEY not in r for r in out)
    wide_rows = [r for r in out if r["label"] == "wide"]
    assert [r["matched_rmse_mm"] for r in wide_rows] == pytest.approx(
        [0.002, 0.0021, 0.0022])
    assert all(r["matched_reference_rmse_mm"] == pytest.approx(0.003) for r in wide_rows)
    assert all(r["matched_shared"] == PROFILES.size * 100 for r in wide_rows)
    assert "matched_rmse_mm" not in next(r for r in out if r["label"] == "ref")
    summary = {(s.label, s.metric): s for s in summarize(out, reference="ref")}
    # plain RMSE says the reference is better; matched says wide is
    assert summary[("wide", "truth_rmse_mm")].verdict == "worse"
    matched = summary[("wide", "matched_rmse_mm")]
    assert matched.verdict == "better"
    assert matched.difference is not None and matched.difference.mean == pytest.approx(-0.0009)
