"""The baselines as runs: intensity-controlled and multi-exposure scans, and the
comparison on the command line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from stripescan import cli
from stripescan.control import ControlConfig, peak_statistics
from stripescan.scan import ScanConfig, run_scan
from stripescan.scan.metrics import r_eff

SHORT = {"part": "pink_concave", "start_mm": 20.0, "stop_mm": 21.0, "step_mm": 0.25}


def test_multi_exposure_takes_n_frames_a_profile_and_one_point_a_column() -> None:
    cfg = ScanConfig(mode="multi_exposure", exposure_ms=2.0, exposures=3, exposure_ratio=4.0,
                     **SHORT)
    result = run_scan(cfg)
    recs, m = result.records, result.metrics
    profiles = 5  # 20.0 .. 21.0 mm in 0.25 mm steps
    assert len(recs) == m["frames"] == 3 * profiles and m["frames_per_profile"] == 3
    assert [r.exposure_ms for r in recs[:3]] == pytest.approx([0.5, 2.0, 8.0])
    assert [r.stage_mm for r in recs] == pytest.approx(np.repeat(np.arange(20, 21.01, 0.25), 3))
    assert m["points_per_frame"] == pytest.approx(m["points"] / m["frames"])
    # One point a column a profile: each profile's points come from distinct columns.
    frame = result.point_props["frame"]
    per_profile = np.bincount(frame // 3, minlength=profiles)
    assert per_profile.max() <= 1280
    assert sum(r.points for r in recs) == m["points"] == per_profile.sum()
    # R_eff per profile: N_val counts profiles, not frames.
    assert m["R_eff"] == pytest.approx(r_eff(m["points"], 1280, profiles))
    assert m["scan_time_s"] == pytest.approx(sum(max(1 / 54, r.exposure_ms / 1e3) for r in recs),
                                             rel=0.05)


def test_multi_exposure_keeps_more_columns_than_any_of_its_frames_alone() -> None:
    """On a part with shadowed and bright regions, the merged profile has at least the
    columns of its best single frame (it takes each column from some frame)."""
    cfg = ScanConfig(mode="multi_exposure", exposure_ms=2.0, exposures=3, exposure_ratio=4.0,
                     **SHORT)
    result = run_scan(cfg)
    fixed = {t: run_scan(ScanConfig(mode="fixed", exposure_ms=t, **SHORT)).metrics["points"]
             for t in (0.5, 2.0, 8.0)}
    assert result.metrics["points"] >= max(fixed.values())


def test_an_intensity_run_keeps_every_frame_with_centres() -> None:
    events = []
    result = run_scan(ScanConfig(mode="adaptive", controller="intensity", exposure_ms=0.3,
                                 **SHORT), on_frame=events.append)
    recs = result.records
    assert [r.used for r in recs] == [r.asw_px is not None for r in recs]
    assert recs[0].exposure_ms == 0.3 and recs[-1].exposure_ms > 0.3  # it steered up
    # ... until the held percentile of the lit columns' peaks sat near 220 DN.
    cc = ControlConfig()
    _, held = peak_statistics(events[-1].image.max(axis=0), cc)
    assert held is not None and abs(held - cc.target_dn) <= 2 * cc.tolerance_dn
    assert result.metrics["R_in"] == pytest.approx(sum(not r.in_band for r in recs) / len(recs))


def test_the_intensity_baseline_settles_on_aluminum_stamped_without_a_limit_cycle() -> None:
    """Issue 23, acceptance 3: on the stamped part (brighter than one exposure can hold)
    the x4 / x0.5 steps alternated 1.6, 6.5 and 3.3 ms frames and covered 67 % of it.
    After settling (its first 10 frames), consecutive exposures differ by at most x2 on
    95 % of the frames, and the run covers at least 85 % of the part."""
    result = run_scan(ScanConfig(part="aluminum_stamped", mode="adaptive",
                                 controller="intensity", exposure_ms=2.0))
    e = np.array([r.exposure_ms for r in result.records])[10:]
    ratio = np.maximum(e[1:] / e[:-1], e[:-1] / e[1:])
    assert np.mean(ratio <= 2.0 + 1e-9) >= 0.95
    assert result.metrics["coverage"] >= 0.85, result.metrics["coverage"]


def test_compare_runs_a_subset_and_reports_the_cost(tmp_path: Path, capsys) -> None:
    args = ["compare", "--part", "pink_concave", "--start-mm", "20", "--stop-mm", "20.5",
            "--step-mm", "0.25", "--runs", "multi_exposure,Ta,intensity", "--no-plots",
            "--out", str(tmp_path), "--json"]
    assert cli.main(args) == 0
    payload = json.loads(capsys.readouterr().out)
    assert [r["label"] for r in payload["runs"]] == ["Ta", "intensity", "multi_exposure"]
    stored = json.loads((tmp_path / "compare.json").read_text())
    for run in stored["runs"]:
        report = json.loads((tmp_path / run["dir"] / "report.json").read_text())
        for key in ("points_per_frame", "frames", "scan_time_s", "truth_rmse_mm",
                    "truth_bias_mm", "truth_p95_mm"):
            assert run[key] == report[key] == report["metrics"][key], key
    multi = stored["runs"][2]
    assert multi["mode"] == "multi_exposure" and multi["frames"] == 3 * 3
    assert multi["exposures_ms"] == pytest.approx([payload["Ta_ms"], np.sqrt(
        payload["Ta_ms"] * payload["Tb_ms"]), payload["Tb_ms"]])
    assert "best_fixed_sweep" not in stored


def test_compare_refuses_an_unknown_run(tmp_path: Path, capsys) -> None:
    assert cli.main(["compare", "--part", "sphere", "--runs", "Ta,hdr",
                     "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--runs: unknown run hdr" in err[0]
    assert cli.main(["scan", "--part", "sphere", "--mode", "multi_exposure", "--exposures", "6",
                     "--out", str(tmp_path / "x")]) == 2
    assert "--exposures must be 2 to 5" in capsys.readouterr().err


@pytest.mark.parametrize("exposure_ms", [1.5, 12.0])
def test_the_saturated_share_is_the_share_of_centres_on_clipped_pixels(exposure_ms: float) -> None:
    """report.json's saturated_share (issue 23): worked out here from the frames the run
    saw, as the share of its centres whose pixel (the centre's row, rounded) is 255 DN."""
    events = []
    result = run_scan(ScanConfig(mode="fixed", exposure_ms=exposure_ms, **SHORT),
                      on_frame=events.append)
    clipped = total = 0
    for ev in events:
        rows = np.clip(np.rint(ev.center_rows).astype(int), 0, ev.image.shape[0] - 1)
        gray = ev.image[rows, ev.center_cols]
        clipped += int(np.count_nonzero(gray >= 255))
        total += gray.size
    assert total > 1000
    assert result.metrics["saturated_share"] == pytest.approx(clipped / total, abs=1e-9)
    if exposure_ms > 10:
        assert result.metrics["saturated_share"] > 0.3
    else:
        assert result.metrics["saturated_share"] < 0.05
