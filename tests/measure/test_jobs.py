"""Jobs: the format, the verdicts, one error per bad tool (the others still measure), and
`stripescan measure` (issue 26, acceptance 4)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from stripescan.cli import main
from stripescan.measure import Cloud, JobError, parse_job, run_job

PLATE = {"x_mm": [-24.0, -16.0], "y_mm": [28.0, 42.0]}
GOOD = {"name": "plate", "type": "height", "region": PLATE,
        "nominal": {"height_mm": 5.0}, "tolerance": {"height_mm": [-0.02, 0.02]}}
BAD_TOOLS: list[tuple[dict[str, Any], str]] = [
    ({"name": "off", "type": "height", "region": {"x_mm": [200.0, 210.0], "y_mm": [28.0, 42.0]}},
     "region x [200, 210] y [28, 42] mm is outside the scanned area (x [{x0:.1f}, {x1:.1f}] "
     "y [{y0:.1f}, {y1:.1f}] mm)"),
    ({"name": "thin", "type": "flatness", "region": {"x_mm": [-20.0, -19.6], "y_mm": [29.99, 30.01]}},
     "region x [-20, -19.6] y [29.99, 30.01] mm holds {thin} points, too few (at least 10)"),
    ({"name": "lost", "type": "height", "anchor": "nothing", "region": PLATE},
     "anchor 'nothing' not found: no tool of that name"),
    ({"name": "odd", "type": "laser_sword", "region": PLATE},
     "unknown tool type 'laser_sword' (known: angle, circle, edge, flatness, gap_flush, "
     "groove, height, step, volume, width)"),
    ({"name": "loose", "type": "height", "region": PLATE, "nominal": {"height_mm": 5.0}},
     "nominal.height_mm has no tolerance (tolerance.height_mm: [lower, upper])"),
    ({"name": "hollow", "type": "circle", "anchor": "flat_hole",
      "region": {"x_mm": [-5.0, 5.0], "y_mm": [-5.0, 5.0]}},
     "anchor 'flat_hole' not found: no edge in region x [-20, -18] y [30, 32] mm: its "
     "heights span {span} mm (5th to 95th percentile), less than 0.05 mm"),
]


def job_of(*tools: dict[str, Any]) -> dict[str, Any]:
    return {"name": "t", "part": "inspection_block", "scan": {}, "tools": list(tools)}


def test_each_bad_tool_gets_its_own_error(inspection_scan: tuple[Cloud, Any]) -> None:
    flat_hole = {"name": "flat_hole", "type": "circle",
                 "region": {"x_mm": [-20.0, -18.0], "y_mm": [30.0, 32.0]}}
    tools = [GOOD, flat_hole, *(t for t, _ in BAD_TOOLS), {**GOOD, "name": "plate2"}]
    out = run_job(parse_job(job_of(*tools)), inspection_scan[0])
    by = {t["name"]: t for t in out["tools"]}
    x0, x1, y0, y1 = inspection_scan[0].bounds()
    p = inspection_scan[0].points
    thin = int(((p[:, 0] >= -20.0) & (p[:, 0] <= -19.6) & (p[:, 1] >= 29.99)
                & (p[:, 1] <= 30.01)).sum())
    assert 1 <= thin < 10  # a few points: one profile over 0.4 mm
    assert (x0, y0, y1) == pytest.approx((-49.7, 26.0, 46.0), abs=0.1)
    for tool, message in BAD_TOOLS:
        span = message.find("{span}") >= 0 and by["hollow"]["error"].split("span ")[1][:5]
        assert by[tool["name"]]["error"] == message.format(x0=x0, x1=x1, y0=y0, y1=y1,
                                                           span=span, thin=thin)
        assert by[tool["name"]]["ok"] is None and by[tool["name"]]["values"] == {}
    for name in ("plate", "plate2"):
        assert by[name]["error"] is None and by[name]["ok"] is True
        assert abs(by[name]["values"]["height_mm"] - 5.0) <= 0.01
        assert by[name]["units"]["height_mm"] == "mm" and by[name]["points"] > 1000
    assert out["ok"] is False


def test_the_verdict_follows_the_tolerance(inspection_scan: tuple[Cloud, Any]) -> None:
    tight = {**GOOD, "name": "tight", "nominal": {"height_mm": 5.1},
             "tolerance": {"height_mm": [-0.05, 0.05]}}
    bare = {"name": "bare", "type": "height", "region": PLATE}
    out = run_job(parse_job(job_of(GOOD, tight, bare)), inspection_scan[0])
    assert [t["ok"] for t in out["tools"]] == [True, False, None]
    assert out["ok"] is False
    assert run_job(parse_job(job_of(GOOD, bare)), inspection_scan[0])["ok"] is True


@pytest.mark.parametrize(("data", "message"), [
    ([], "a job must be a JSON object"),
    ({"part": "p", "tools": []}, "job.name: a non-empty string is required"),
    ({"name": "n", "part": "p"}, "job.tools: a list of tools is required"),
    ({"name": "n", "part": "p", "tools": [{"type": "height"}]},
     "job.tools[0]: must be an object with a non-empty string name"),
    ({"name": "n", "part": "p", "tools": [GOOD, GOOD]}, "job.tools[1]: the name 'plate' is taken"),
])
def test_a_job_it_cannot_read(data: Any, message: str) -> None:
    with pytest.raises(JobError) as err:
        parse_job(data)
    assert str(err.value) == message


def test_the_command(inspection_scan: tuple[Cloud, Any], tmp_path: Path,
                     capsys: pytest.CaptureFixture[str]) -> None:
    run_dir = inspection_scan[1]
    job = tmp_path / "job.json"
    job.write_text(json.dumps(job_of(GOOD, BAD_TOOLS[3][0])))
    assert main(["measure", str(run_dir), "--job", str(job), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ok"] is False
    assert [(t["name"], t["ok"], t["error"] is None) for t in out["tools"]] == \
        [("plate", True, True), ("odd", None, False)]
    assert set(out["tools"][0]) >= {"name", "type", "values", "points", "ok", "error"}
    job.write_text("{not json")
    assert main(["measure", str(run_dir), "--job", str(job)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"stripescan measure: error: --job {job}: not valid JSON")
    job.write_text(json.dumps({"name": "x", "part": "p", "tools": {}}))
    assert main(["measure", str(run_dir), "--job", str(job)]) == 2
    assert capsys.readouterr().err.strip() == \
        f"stripescan measure: error: --job {job}: job.tools: a list of tools is required"


def test_the_example_job_passes_on_the_part_in_place_and_moved(
        inspection_scan: tuple[Cloud, Any], placed_scan: tuple[Cloud, Any]) -> None:
    """examples/inspection_job.json (the README's): every tool OK on both placements."""
    job = parse_job(json.loads((Path(__file__).parents[2] / "examples" / "inspection_job.json")
                               .read_text()))
    for cloud, _ in (inspection_scan, placed_scan):
        out = run_job(job, cloud)
        assert [(t["name"], t["error"], t["ok"]) for t in out["tools"][1:]] == \
            [(t["name"], None, True) for t in job.tools[1:]]
        assert out["ok"] is True


def test_a_volume_tool_sets_its_cells_for_sparse_profiles() -> None:
    """Profiles 0.5 mm apart fill two 0.2 mm cells in five: the default cells are refused
    with the coverage they found, ``cell_mm`` 1.0 measures the plane's exact volume
    (z = 3 + 0.1 x over x 0..10, y 0..10: 10 * 10 * 3.5 mm3), and a cell_mm that is not
    a positive number is that tool's error alone."""
    x, y = np.meshgrid(np.arange(-2.0, 12.0, 0.1), np.arange(-2.0, 12.01, 0.5))
    cloud = Cloud.of(np.stack([x, y, 3.0 + 0.1 * x], axis=-1).reshape(-1, 3))
    box = {"x_mm": [0.0, 10.0], "y_mm": [0.0, 10.0]}
    tools = [{"name": "fine", "type": "volume", "region": box},
             {"name": "coarse", "type": "volume", "region": box, "cell_mm": 1.0,
              "nominal": {"volume_mm3": 350.0}, "tolerance": {"volume_mm3": [-0.5, 0.5]}},
             {"name": "zero", "type": "volume", "region": box, "cell_mm": 0},
             {"name": "word", "type": "volume", "region": box, "cell_mm": "1"}]
    by = {t["name"]: t for t in run_job(parse_job(job_of(*tools)), cloud)["tools"]}
    assert by["fine"]["error"] == ("region x [0, 10] y [0, 10] mm: 40% of its 0.2 mm cells "
                                   "hold points, too few (at least 50%)")
    assert by["coarse"]["error"] is None and by["coarse"]["ok"] is True
    assert by["coarse"]["values"]["volume_mm3"] == pytest.approx(350.0, abs=0.5)
    assert by["zero"]["error"] == "cell_mm: must be positive"
    assert by["word"]["error"] == "cell_mm: must be a number"
