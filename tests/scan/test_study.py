"""``stripescan study``: a grid of scans on a 2-worker Dask LocalCluster gives the numbers
of the same scans run one by one; the interval maths and the verdicts; bad input."""

from __future__ import annotations

import csv
import json
import math
import random
from dataclasses import replace
from pathlib import Path

import pytest
from scipy import stats as scipy_stats

from stripescan import cli
from stripescan.experiments.compare import comparison_runs
from stripescan.experiments.stats import Interval, mean_interval, paired_difference, verdict
from stripescan.experiments.summary import read_csv, summarize
from stripescan.scan import ScanConfig, find_ta_tb, run_scan

TINY = ["--start-mm", "10", "--stop-mm", "11.5", "--step-mm", "0.5"]
TIMING = {"loop_s", "loop_fps", "surface_s"}


def _same(cell: str, value: object) -> bool:
    """A study.csv cell read back equals the in-process metric exactly."""
    if value is None:
        return cell == ""
    if isinstance(value, str):
        return cell == value
    if isinstance(value, float) and math.isnan(value):
        return math.isnan(float(cell))
    return float(cell) == value


def test_a_study_on_two_workers_gives_the_numbers_of_the_scans_run_one_by_one(
        tmp_path: Path) -> None:
    out = tmp_path / "study"
    assert cli.main(["study", "--parts", "plate_matt_ceramic,pink_concave",
                     "--runs", "Ta,adaptive", "--seeds", "2", "--workers", "2",
                     "--out", str(out), *TINY]) == 0
    with open(out / "study.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 8
    assert {(r["part"], r["label"], r["seed"]) for r in rows} == {
        (p, lab, s) for p in ("plate_matt_ceramic", "pink_concave") for lab in ("Ta", "adaptive")
        for s in ("0", "1")}
    base = ScanConfig(part="", start_mm=10.0, stop_mm=11.5, step_mm=0.5)
    compared = 0
    for part in ("plate_matt_ceramic", "pink_concave"):
        for seed in (0, 1):
            ta, tb = find_ta_tb(part, seed=seed)
            runs = dict(comparison_runs(replace(base, part=part, seed=seed), ta, tb))
            for label in ("Ta", "adaptive"):
                row = next(r for r in rows if (r["part"], r["label"], r["seed"])
                           == (part, label, str(seed)))
                assert float(row["ta_ms"]) == ta and float(row["tb_ms"]) == tb
                metrics = run_scan(runs[label]).metrics
                scalar = {k: v for k, v in metrics.items() if k not in TIMING
                          and (v is None or isinstance(v, int | float | str))}
                assert {"R_eff", "R_in", "points", "truth_rmse_mm"} <= scalar.keys()
                assert set(scalar) <= set(row), set(scalar) - set(row)
                bad = {k: (row[k], v) for k, v in scalar.items() if not _same(row[k], v)}
                assert not bad, (part, label, seed, bad)
                compared += 1
    assert compared == 8
    spec = json.loads((out / "study.json").read_text())
    assert spec["scans"] == 8 and spec["reference"] == "Ta" and spec["workers"] == 2
    assert spec["spec"]["seeds"] == [0, 1]
    summary = (out / "summary.md").read_text()
    assert "## R_eff (higher is better)" in summary
    assert "## truth_rmse_mm (lower is better)" in summary
    assert "| pink_concave | adaptive | 2 |" in summary
    # read back for the examples' --reuse: the same cells, typed; the same verdicts
    back = read_csv(out / "study.csv")
    assert [(r["part"], r["label"], r["seed"]) for r in back] == [
        (r["part"], r["label"], int(r["seed"])) for r in rows]
    for got, raw in zip(back, rows, strict=True):
        assert all(_same(raw[k], got[k]) for k in ("R_eff", "R_in", "points", "truth_rmse_mm"))
    four = ("R_eff", "R_in", "points", "truth_rmse_mm")
    typed = [{**r, "seed": int(r["seed"]), **{k: float(r[k]) for k in four}} for r in rows]
    assert [(s.verdict, s.mean) for s in summarize(back, reference="Ta", metrics=four)] == [
        (s.verdict, s.mean) for s in summarize(typed, reference="Ta", metrics=four)]


def test_the_interval_is_students_t_with_n_minus_1_degrees_of_freedom() -> None:
    # 1..5: mean 3, s = sqrt(2.5); t(0.975, 4) = 2.776445 (tables)
    i = mean_interval([1.0, 2.0, 3.0, 4.0, 5.0])
    assert i is not None and i.n == 5 and i.mean == 3.0
    half = 2.7764451051977987 * math.sqrt(2.5) / math.sqrt(5)
    assert i.low == pytest.approx(3.0 - half, rel=1e-12)
    assert i.high == pytest.approx(3.0 + half, rel=1e-12)
    assert 2.7764451051977987 == pytest.approx(scipy_stats.t.ppf(0.975, 4), rel=1e-12)
    # two values: t(0.975, 1) = 12.7062; 90 %: t(0.95, 2) = 2.919986
    two = mean_interval([10.0, 12.0])
    assert two is not None and two.half_width == pytest.approx(12.706204736 * 1.0, rel=1e-9)
    ninety = mean_interval([1.0, 2.0, 3.0], confidence=0.90)
    assert ninety is not None
    assert ninety.half_width == pytest.approx(2.919985580 / math.sqrt(3), rel=1e-9)
    # missing values are left out; one value has no interval; none, no mean
    one = mean_interval([None, 4.0, float("nan")])
    assert one == Interval(mean=4.0, low=None, high=None, n=1)
    assert mean_interval([]) is None


def test_a_difference_whose_interval_excludes_zero_gets_a_verdict_else_tie() -> None:
    ref = [0.70, 0.72, 0.69, 0.71, 0.73]
    gain = [0.05, 0.06, 0.04, 0.05, 0.07]
    d = paired_difference([a + g for a, g in zip(ref, gain, strict=True)], ref)
    assert d is not None and d.mean == pytest.approx(0.054) and d.low > 0
    assert verdict(d, "higher") == "better" and verdict(d, "lower") == "worse"
    straddling = paired_difference([1.0, -1.0, 0.5, -0.5, 0.2], [0.0] * 5)
    assert straddling is not None and straddling.low < 0 < straddling.high
    assert verdict(straddling, "higher") == verdict(straddling, "lower") == "tie"
    assert verdict(paired_difference([1.0], [0.0]), "higher") is None  # one pair: no interval
    with pytest.raises(ValueError, match="equal lengths"):
        paired_difference([1.0, 2.0], [1.0])


def test_the_summary_pairs_by_seed_and_states_each_metrics_direction() -> None:
    """Rows in shuffled order: a run more points-efficient (R_eff up) and less accurate
    (RMSE up) on every seed is better on R_eff and worse on RMSE; a seed the reference
    lacks is left out of the pairs; a metric without a direction gets no verdict."""
    rows = []
    for seed in range(5):
        rows.append({"part": "p", "variant": "default", "label": "ref", "seed": seed,
                     "R_eff": 0.6 + 0.01 * seed, "truth_rmse_mm": 0.010 + 0.001 * seed,
                     "asw_mean_px": 9.0 + seed})
        rows.append({"part": "p", "variant": "default", "label": "new", "seed": seed,
                     "R_eff": 0.65 + 0.01 * seed + 0.001 * (seed % 2),
                     "truth_rmse_mm": 0.012 + 0.001 * seed, "asw_mean_px": 20.0 - seed})
    rows.append({"part": "p", "variant": "default", "label": "new", "seed": 9,
                 "R_eff": 0.0, "truth_rmse_mm": 1.0, "asw_mean_px": 0.0})
    random.Random(3).shuffle(rows)
    got = {(s.label, s.metric): s for s in summarize(
        rows, reference="ref", metrics=("R_eff", "truth_rmse_mm", "asw_mean_px", "holes"))}
    assert {m for _, m in got} == {"R_eff", "truth_rmse_mm", "asw_mean_px"}  # no row has holes
    r_eff = got[("new", "R_eff")]
    assert r_eff.mean is not None and r_eff.mean.n == 6  # the mean is over all its seeds
    assert r_eff.difference is not None and r_eff.difference.n == 5  # pairs: seeds 0..4
    assert r_eff.difference.mean == pytest.approx(0.05 + 0.001 * 2 / 5)
    assert r_eff.verdict == "better"
    assert got[("new", "truth_rmse_mm")].verdict == "worse"
    assert got[("new", "asw_mean_px")].verdict is None
    assert got[("ref", "R_eff")].difference is None and got[("ref", "R_eff")].verdict is None


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--parts", "nope", "--runs", "Ta"], "--parts: unknown part 'nope'"),
        (["--parts", "pink_concave", "--runs", "Ta,bogus"], "unknown run label bogus (known: Ta"),
        (["--parts", "pink_concave", "--runs", "Ta", "--seeds", "0"],
         "--seeds must be at least 1, got 0"),
        (["--parts", "pink_concave", "--runs", "Ta", "--reference", "Tb"],
         "--reference Tb is not one of --runs (Ta)"),
        (["--parts", "pink_concave", "--runs", "Ta", "--stop-mm", "500"],
         "scan range [3.0, 500.0] mm must lie within pink_concave's"),
        (["--parts", "pink_concave", "--runs", "Ta", "--scheduler", "tcp://127.0.0.1:9",
          "--connect-timeout-s", "1"],
         "no Dask scheduler answered at tcp://127.0.0.1:9 within 1 s"),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path: Path, capsys, extra: list[str],
                                         message: str) -> None:
    args = ["study", "--seeds", "2", "--out", str(tmp_path / "x"), *extra]
    if "--seeds" in extra:
        args = ["study", "--out", str(tmp_path / "x"), *extra]
    assert cli.main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("stripescan study: error: ") and "\n" not in err, err
    assert message in err, err
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize(("preset", "contrast"), [
    # docs/physics.md "Speckle": speckled share x 0.83, worked out by hand there
    ("matt_ceramic", 0.54), ("aluminum", 0.83), ("stainless", 0.83), ("black_plastic", 0.79),
    ("white_plastic", 0.46), ("brown_resin", 0.42), ("pink_resin", 0.33)])
def test_the_physical_speckle_variant_scans_the_documented_contrast(preset: str,
                                                                    contrast: float) -> None:
    from stripescan.experiments.study import Variant
    from stripescan.parts import load_part
    from stripescan.parts.material import PRESETS

    part = replace(load_part("pink_concave"), material=PRESETS[preset])
    seen = Variant(name="speckle_high", physical_speckle=True).part(part)
    assert seen.material.speckle_contrast == pytest.approx(contrast, abs=0.006)
    assert seen.material.albedo == PRESETS[preset].albedo  # only the speckle changes
    # a plain override wins after it, and the geometry is the part's
    other = Variant(name="c", physical_speckle=True, material=(("speckle_contrast", 0.2),))
    assert other.part(part).material.speckle_contrast == 0.2
    assert other.part(part).height(10.0, 20.0) == part.height(10.0, 20.0)
    assert Variant().part(part) is part
