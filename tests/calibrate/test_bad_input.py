"""Bad calibration input: one clear line, exit code 2 from the CLI, and nothing written."""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from stripescan.calibrate import CalibrationError, run_calibration
from stripescan.cli import main

REAL = Path(__file__).resolve().parents[1] / "data" / "real_calibration"
FRAMES = [str(REAL / f"frame{i}.jpg") for i in range(16)]
LASER = str(REAL / "pattern_laser-0-255-255-8.png")
LASER_OFF = str(REAL / "pattern_laser-background-0-255-255-8.png")
SYNTH = {"columns": 9, "rows": 6, "square_mm": 10.0}


def _refused(manifest: Path, capsys: pytest.CaptureFixture[str], match: str) -> str:
    """Run the CLI on a bad manifest: exit 2, one line on stderr, no output file."""
    out = manifest.parent / "calibration.json"
    assert main(["calibrate", str(manifest), "--out", str(out)]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("stripescan calibrate: error: "), captured.err
    assert match in lines[0], lines[0]
    assert captured.out == ""
    assert not out.exists()
    assert not [p for p in manifest.parent.iterdir() if p.name.startswith(".calibration")]
    with pytest.raises(CalibrationError, match=re.escape(match)):  # the API says the same
        run_calibration(manifest)
    return lines[0]


def _blank(tmp_path: Path, name: str) -> str:
    import cv2

    assert cv2.imwrite(str(tmp_path / name), np.full((480, 640), 128, np.uint8))
    return name


def test_no_board_in_any_view(tmp_path: Path, write_manifest: Callable[..., Path],
                              capsys: pytest.CaptureFixture[str]) -> None:
    views = [{"board": _blank(tmp_path, f"blank{i}.png")} for i in range(3)]
    _refused(write_manifest(views), capsys,
             "no chessboard of 11 x 6 inner corners found in any of the 3 views")


def test_two_views_only(write_manifest: Callable[..., Path],
                        capsys: pytest.CaptureFixture[str]) -> None:
    _refused(write_manifest([{"board": f} for f in FRAMES[:2]]), capsys,
             "only 2 board views with a chessboard found; the intrinsics need at least 3")


def test_a_laser_view_whose_board_is_not_found(
        tmp_path: Path, write_manifest: Callable[..., Path],
        capsys: pytest.CaptureFixture[str]) -> None:
    import cv2

    # the board image of a laser view, blanked (same size as the laser images)
    assert cv2.imwrite(str(tmp_path / "gone.png"), np.full((1280, 960), 128, np.uint8))
    views: list[dict[str, Any]] = [{"board": f} for f in FRAMES[:4]]
    views.append({"board": "gone.png", "laser": LASER, "laser_off": LASER_OFF})
    _refused(write_manifest(views), capsys, "laser view gone.png: no chessboard of 11 x 6")


def test_all_board_views_parallel(render_board: Callable[..., str],
                                  write_manifest: Callable[..., Path],
                                  capsys: pytest.CaptureFixture[str]) -> None:
    views = [{"board": render_board(f"p{k}.png", (10.0, 5.0, 0.0), (x, y, z))}
             for k, (x, y, z) in enumerate([(-20, -10, 200), (20, 10, 215), (0, 15, 230),
                                            (15, -15, 205)])]
    _refused(write_manifest(views, pattern=SYNTH), capsys, "board views are parallel")


def test_all_laser_views_parallel(render_board: Callable[..., str],
                                  write_manifest: Callable[..., Path],
                                  capsys: pytest.CaptureFixture[str]) -> None:
    """Tilted board views, but every laser view's board flat on the stage: no plane."""
    views: list[dict[str, Any]] = [
        {"board": render_board(f"b{k}.png", tilt, (0, 0, 200))}
        for k, tilt in enumerate([(0, 25, 0), (25, 0, 0), (-20, 20, 0), (18, -22, 0)])]
    for s in (0.0, 10.0, 20.0):
        board = render_board(f"s{s:g}.png", (8.0, 5.0, 10.0), (0, -4 + s, 210))
        laser = render_board(f"s{s:g}_on.png", (8.0, 5.0, 10.0), (0, -4 + s, 210), laser=True)
        views.append({"board": board, "laser": laser, "laser_off": board, "stage_mm": s})
    _refused(write_manifest(views, pattern=SYNTH, channel="gray"), capsys,
             "the 3 laser views' boards are parallel")


def test_a_corrupt_jpeg(tmp_path: Path, write_manifest: Callable[..., Path],
                        capsys: pytest.CaptureFixture[str]) -> None:
    data = Path(FRAMES[0]).read_bytes()
    (tmp_path / "cut.jpg").write_bytes(data[: len(data) // 2])
    views = [{"board": f} for f in FRAMES[1:4]] + [{"board": "cut.jpg"}]
    _refused(write_manifest(views), capsys, "board image cut.jpg: corrupt or truncated JPEG")


def test_a_missing_file(write_manifest: Callable[..., Path],
                        capsys: pytest.CaptureFixture[str]) -> None:
    views = [{"board": f} for f in FRAMES[:3]] + [{"board": FRAMES[3], "laser": "nope.png"}]
    _refused(write_manifest(views), capsys, "views[3].laser: nope.png: no such file")


@pytest.mark.parametrize(("text", "match"), [
    ("{not json", "manifest.json: not JSON (Expecting property name enclosed in double quotes"),
    ("[]", "manifest.json: the manifest must be a JSON object"),
    ('{"views": []}', "manifest.json: the manifest: missing field 'pattern'"),
    ('{"pattern": {"columns": 11, "rows": 6, "square_mm": 0}, "views": [{"board": "a"}]}',
     "pattern.square_mm must be > 0, got 0"),
    ('{"pattern": {"columns": 1.5, "rows": 6, "square_mm": 13}, "views": []}',
     "pattern.columns must be an integer 2..100, got 1.5"),
    ('{"pattern": {"columns": 11, "rows": 6, "square_mm": 13}, "views": []}',
     "views must be a non-empty list"),
    ('{"pattern": {"columns": 11, "rows": 6, "square_mm": 13}, "laser_channel": "blue", '
     '"views": [{"board": "a"}]}', "laser_channel must be 'red' or 'gray', got 'blue'"),
    ('{"pattern": {"columns": 11, "rows": 6, "square_mm": 13}, "views": [{"bord": "a"}]}',
     "views[0]: unknown field 'bord'"),
])
def test_bad_json_and_schema(tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str,
                             match: str) -> None:
    manifest = tmp_path / "manifest.json"
    manifest.write_text(text)
    _refused(manifest, capsys, match)


def test_a_missing_manifest_and_a_missing_out_folder(
        tmp_path: Path, write_manifest: Callable[..., Path],
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", str(tmp_path / "none.json"), "--out",
                 str(tmp_path / "c.json")]) == 2
    assert "none.json: no such manifest file" in capsys.readouterr().err
    manifest = write_manifest([{"board": f} for f in FRAMES[:3]])
    assert main(["calibrate", str(manifest), "--out", str(tmp_path / "no" / "c.json")]) == 2
    assert "no such folder" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["manifest.json"]


def test_a_plane_above_the_sigma_limit_is_refused(
        synthetic: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "c.json"
    assert main(["calibrate", str(synthetic.manifest), "--out", str(out),
                 "--max-plane-sigma-mm", "0.001"]) == 2
    err = capsys.readouterr().err
    assert "the laser plane's residual sigma is" in err and "above the 0.001 mm accepted" in err
    assert not out.exists()
    data = json.loads(synthetic.manifest.read_text())
    assert len(data["views"]) == 12
