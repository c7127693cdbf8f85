"""``stripescan scan``, ``compare`` and ``setpoint`` on the command line: files, JSON,
and bad input (exit 2, one line naming the problem)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from plyfile import PlyData

from stripescan import cli

SHORT = ["--part", "plate_matt_ceramic", "--start-mm", "10", "--stop-mm", "12", "--step-mm", "0.5"]


def test_scan_writes_files_with_the_set_point_it_was_given(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    rc = cli.main(["scan", *SHORT, "--controller", "secant", "--target-px", "7",
                   "--band-px", "5.6", "8.4", "--out", str(out), "--json"])
    assert rc == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["status"] == "finished" and rep["controller"] == "secant"
    assert rep["config"]["target_px"] == 7.0 and rep["config"]["band_px"] == [5.6, 8.4]
    with open(out / "frames.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    # 5 stage positions; an out-of-band profile is taken again (issue 23), each retake a
    # captured frame
    assert len({row["stage_mm"] for row in rows}) == 5
    retaken = rep["metrics"]["out_of_band"]["retaken_frames"]
    assert len(rows) == rep["metrics"]["frames"] == 5 + retaken
    # in_band is counted against the band given, not the paper's 8..12 px
    for row in rows:
        asw = float(row["asw_px"])
        assert row["in_band"] == ("1" if 5.6 <= asw <= 8.4 else "0"), row
    assert PlyData.read(str(out / "cloud.ply"))["vertex"].count == rep["points"] > 0


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--band-px", "12", "8"], "need 3 < --band-px LO < --target-px < --band-px HI < theta_w"),
        (["--band-px", "2", "6", "--target-px", "4"], "got 2 < 4 < 6"),
        (["--band-px", "8", "30"], "< theta_w = 25 px, got 8 < 10 < 30"),
        (["--target-px", "12"], "got 8 < 12 < 12"),
        (["--target-px", "nan"], "--target-px and --band-px must be numbers"),
        (["--exposure-ms", "80"], "--exposure-ms must be within the camera's [0.05, 50] ms"),
        (["--step-mm", "20"], "--step-mm must be within [0.005, 10] mm, got 20.0"),
        (["--start-mm", "30", "--stop-mm", "20"], "scan range [30.0, 20.0] mm must lie within"),
    ],
)
def test_scan_bad_options_exit_2_with_one_line(tmp_path: Path, capsys, extra: list[str],
                                               message: str) -> None:
    args = ["scan", "--part", "plate_matt_ceramic", "--out", str(tmp_path / "x"), *extra]
    assert cli.main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("stripescan scan: error: ") and "\n" not in err
    assert message in err, err
    assert not (tmp_path / "x").exists()  # nothing started, nothing written


def test_compare_refuses_an_unknown_part_and_controller(tmp_path: Path, capsys) -> None:
    assert cli.main(["compare", "--part", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown part 'nope'" in capsys.readouterr().err
    assert cli.main(["compare", "--part", "sphere", "--controllers", "linear,pid",
                     "--out", str(tmp_path)]) == 2
    assert "--controllers: unknown pid" in capsys.readouterr().err


def test_setpoint_finds_this_sensors_favourite_width(capsys, paper_width) -> None:
    """The default method is the paper's criterion (sec. 6.2): the median GF width of the
    brightest unsaturated profiles over an exposure sweep. Its answer is the width the
    test computes itself from the same rendered frames (``paper_width``: its own column
    selection and a scipy curve_fit per column); the band is +-20 % around it."""
    assert cli.main(["setpoint", "--part", "pink_concave", "--stage-mm", "35", "--json"]) == 0
    study = json.loads(capsys.readouterr().out)
    assert study["part"] == "pink_concave" and study["method"] == "paper"
    assert study["stages_mm"] == [35.0] and study["frames"] == 2 and study["rows"] == []
    assert study["favourite_px"] == pytest.approx(paper_width("pink_concave", 35.0), abs=0.15)
    lo, hi = study["band_px"]
    assert lo == pytest.approx(0.8 * study["favourite_px"], abs=0.06)
    assert hi == pytest.approx(1.2 * study["favourite_px"], abs=0.06)
    # the sweep runs from dark frames to fully saturated ones; the brightest
    # unsaturated columns come from the frames in between
    sweep = study["sweep"]
    assert sweep[0]["effective_columns"] == 0 and sweep[-1]["saturated_fraction"] == 1.0
    assert all(r["brightest"] == 0 for r in sweep
               if r["effective_columns"] == 0 or r["saturated_fraction"] == 1.0)
    assert sum(r["brightest"] for r in sweep) > 20


def test_setpoint_by_smoothness_sweeps_under_to_over_exposure(capsys) -> None:
    """``--method smoothness`` (our extension): one row per target width; the smoothest
    centre lines are smoother than every line of 9.5 px or more, the favourite is one
    of the rows and the band +-20 % around it."""
    assert cli.main(["setpoint", "--part", "pink_concave", "--method", "smoothness",
                     "--frames", "3", "--json"]) == 0
    study = json.loads(capsys.readouterr().out)
    assert study["method"] == "smoothness" and len(study["stages_mm"]) == 3
    assert study["sweep"] == [] and study["peak_threshold_dn"] is None
    rows = study["rows"]
    assert len(rows) >= 8
    assert study["favourite_px"] in [round(r["asw_px"], 1) for r in rows]
    lo, hi = study["band_px"]
    assert lo == pytest.approx(0.8 * study["favourite_px"], abs=0.06)
    assert hi == pytest.approx(1.2 * study["favourite_px"], abs=0.06)
    smoothest = min(rows, key=lambda r: r["avr_px"])
    assert smoothest["avr_px"] < min(r["avr_px"] for r in rows if r["asw_px"] >= 9.5)
    # wider stripes are more saturated: the sweep really covers under to over exposure
    sat = [r["saturated_fraction"] for r in rows]
    assert sat[0] < 0.1 and sat[-1] > 0.9


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--part", "nope"], "unknown part 'nope'"),
        (["--part", "pink_concave", "--stage-mm", "500"], "--stage-mm 500.0 is not on the part"),
        (["--part", "pink_concave", "--frames", "1"], "--frames must be within [2, 50], got 1"),
    ],
)
def test_setpoint_bad_input_exits_2(capsys, extra: list[str], message: str) -> None:
    assert cli.main(["setpoint", *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("stripescan setpoint: error: ") and message in err, err


def test_scan_triangulates_with_the_calibration_file_it_is_given(tmp_path: Path,
                                                                 capsys) -> None:
    """--calibration FILE: the camera moved 1 mm along x in the file moves every point
    1 mm along x (the laser plane y = 0 holds x); a missing file is exit 2, one line."""
    from stripescan.parts import load_part
    from stripescan.sim import SimulatedRig

    truth = SimulatedRig(load_part("plate_matt_ceramic")).calibration.to_dict()
    truth["t_sensor_camera_mm"][0] += 1.0
    moved = tmp_path / "moved.json"
    moved.write_text(json.dumps(truth))

    def cloud(*extra: str) -> np.ndarray:
        out = tmp_path / f"run{len(extra)}"
        assert cli.main(["scan", *SHORT, "--out", str(out), *extra]) == 0
        v = PlyData.read(str(out / "cloud.ply"))["vertex"]
        return np.stack([v["x"], v["y"], v["z"]], axis=1)

    plain, shifted = cloud(), cloud("--calibration", str(moved))
    assert plain.shape == shifted.shape and plain.shape[0] > 0
    np.testing.assert_allclose(shifted - plain, np.broadcast_to([1.0, 0, 0], plain.shape),
                               atol=1e-9)
    capsys.readouterr()
    missing = tmp_path / "nope.json"
    assert cli.main(["scan", *SHORT, "--out", str(tmp_path / "x"), "--calibration",
                     str(missing)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"stripescan scan: error: calibration {missing}: no such file"
    assert not (tmp_path / "x").exists()
