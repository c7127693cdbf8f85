"""``stripescan asw`` and ``stripescan centers``: results, JSON, and bad input (exit 2)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from stripescan import cli

REAL = Path(__file__).resolve().parents[1] / "data" / "real_stripes"


@pytest.fixture
def stripescan(monkeypatch: pytest.MonkeyPatch):
    """``stripescan.cli.main`` with only the stripe commands registered."""
    mine = {k: v for k, v in cli.COMMANDS.items() if k in ("asw", "centers")}
    monkeypatch.setattr(cli, "COMMANDS", mine)
    return cli.main


@pytest.fixture
def files(tmp_path: Path, gaussian_frame) -> dict[str, Path]:
    good = tmp_path / "good.png"
    cv2.imwrite(str(good), gaussian_frame(sigma_px=1.7).image)
    dark = tmp_path / "dark.png"
    cv2.imwrite(str(dark), np.full((50, 60), 3, np.uint8))
    text = tmp_path / "notes.png"
    text.write_text("not an image\n")
    empty = tmp_path / "empty.bmp"
    empty.write_bytes(b"")
    return {"good": good, "dark": dark, "text": text, "empty": empty}


def test_asw_text_one_line_per_file(stripescan, files, capsys) -> None:
    assert stripescan(["asw", str(files["good"]), str(files["dark"])]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 2
    assert out[0].startswith(f"{files['good']}: ASW 10.") and "240 effective columns" in out[0]
    assert out[1].startswith(f"{files['dark']}: no ASW (no effective column")


def test_asw_json(stripescan, files, capsys) -> None:
    code = stripescan(["asw", str(files["good"]), "--json", "--method", "gf", "--interval", "10"])
    assert code == 0
    (record,) = json.loads(capsys.readouterr().out)
    assert record["file"] == str(files["good"])
    assert record["asw_px"] == pytest.approx(10.2, abs=0.3)
    assert record["effective_columns"] == 24
    assert record["method"] == "gf" and record["interval"] == 10


def test_bad_files_exit_2_and_the_good_ones_still_print(stripescan, files, capsys) -> None:
    argv = ["asw", str(files["text"]), str(files["good"]), str(files["empty"])]
    assert stripescan(argv) == 2
    captured = capsys.readouterr()
    assert captured.out.count("\n") == 1 and "ASW" in captured.out
    err = captured.err.splitlines()
    assert err == [
        f"stripescan asw: error: {files['text']}: not an image (no PNG, BMP, JPEG or TIFF signature)",
        f"stripescan asw: error: {files['empty']}: empty file",
    ]
    assert stripescan(argv + ["--json"]) == 2
    records = json.loads(capsys.readouterr().out)
    assert [r.get("error") for r in records] == [
        "not an image (no PNG, BMP, JPEG or TIFF signature)", None, "empty file"]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--interval", "0"], "--interval must be >= 1 px, got 0"),
        (["--background", "/nonexistent.png"], "--background /nonexistent.png: no such file"),
        (["--theta-g", "300"], "--theta-g must be within 0..255, got 300"),
    ],
)
def test_bad_options_exit_2(stripescan, files, capsys, extra, message) -> None:
    assert stripescan(["asw", str(files["good"]), *extra]) == 2
    assert capsys.readouterr().err.strip() == f"stripescan asw: error: {message}"


def test_asw_of_a_real_vertical_stripe_with_background(stripescan, capsys) -> None:
    argv = ["asw", str(REAL / "3dss_laser.png"), "--vertical",
            "--background", str(REAL / "3dss_laser_background.png"), "--json"]
    assert stripescan(argv) == 0
    (record,) = json.loads(capsys.readouterr().out)
    assert record["effective_columns"] > 900 and 10 < record["asw_px"] < 31


def test_centers_json_and_overlay(stripescan, files, tmp_path, capsys, gaussian_frame) -> None:
    overlay = tmp_path / "overlay.png"
    argv = ["centers", str(files["good"]), "--json", "--overlay", str(overlay)]
    assert stripescan(argv) == 0
    (record,) = json.loads(capsys.readouterr().out)
    truth = gaussian_frame(sigma_px=1.7).centre_rows
    assert record["count"] == 240
    np.testing.assert_allclose(record["rows"], truth[np.asarray(record["cols"], int)], atol=0.2)
    picture = cv2.imread(str(overlay))
    assert picture.shape == (120, 240, 3)
    assert (picture[:, :, 1] > picture[:, :, 2]).sum() >= 240  # green dots


def test_centers_vertical_gives_file_coordinates(stripescan, tmp_path, capsys,
                                                 gaussian_frame) -> None:
    frame = gaussian_frame(sigma_px=1.5)
    path = tmp_path / "v.png"
    cv2.imwrite(str(path), frame.image.T.copy())
    assert stripescan(["centers", str(path), "--vertical", "--json"]) == 0
    (record,) = json.loads(capsys.readouterr().out)
    np.testing.assert_array_equal(record["rows"], np.arange(240))
    np.testing.assert_allclose(record["cols"], frame.centre_rows, atol=0.1)


def test_centers_bad_input(stripescan, files, capsys) -> None:
    assert stripescan(["centers", str(files["good"]), str(files["text"])]) == 2
    captured = capsys.readouterr()
    assert "240 centres" in captured.out
    assert captured.err.startswith(f"stripescan centers: error: {files['text']}: not an image")
    assert stripescan(["centers", str(files["good"]), str(files["dark"]), "--overlay", "o.png"]) == 2
    assert "--overlay takes one IMAGE, got 2" in capsys.readouterr().err
