"""The inspection jobs of the paper's four parts (examples/jobs, written by
examples/part_jobs.py from each part's geometry): their nominals against closed forms
of the geometry, and a scan of each part with its job's settings measured with it
against those nominals: within the tolerances, or out for the reason stated."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from stripescan.measure import Cloud, parse_job, read_cloud, run_job
from stripescan.measure.cloud import Region
from stripescan.measure.volume import measure_volume
from stripescan.parts import load_part
from stripescan.recording.records import ScanConfig
from stripescan.scan.engine import run_scan

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
PARTS = ("mickey_mouse", "aluminum_stamped", "brown_convex", "pink_concave")


def part_jobs() -> ModuleType:
    spec = importlib.util.spec_from_file_location("part_jobs", EXAMPLES / "part_jobs.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def job_file(part: str) -> dict[str, Any]:
    return dict(json.loads((EXAMPLES / "jobs" / f"{part}.json").read_text()))


def nominal(part: str, tool: str, value: str) -> float:
    return float(next(t for t in job_file(part)["tools"] if t["name"] == tool)["nominal"][value])


@pytest.mark.parametrize("part", PARTS)
def test_the_job_files_are_the_scripts_output(part: str) -> None:
    """The committed jobs are what part_jobs.py computes from the geometry now."""
    assert job_file(part) == json.loads(json.dumps(part_jobs().job(part)))


def test_the_nominals_match_closed_forms_of_the_geometry() -> None:
    """Values worked out by hand from the recipes' parameters (sample_parts/*.toml)."""
    u = math.sqrt(1 - (13 / 18) ** 2)  # barrel: 2 + 18 sqrt(1 - ((y - 36)/34)^2) = 15
    assert nominal("brown_convex", "width_at_15", "width_mm") == pytest.approx(68 * u, abs=1e-3)
    q = 1 - math.sqrt(0.5)  # bowl: 20 - 14 (1 - q)^2 = 13, q = ((y - 35)/30)^2
    assert nominal("pink_concave", "width_at_13", "width_mm") == pytest.approx(
        60 * math.sqrt(q), abs=1e-3)
    assert nominal("pink_concave", "rim", "height_mm") == 20.0
    # the wall's slope at y = 20: dz/dy = 28 (1 - q) * 2 (y - 35) / 30^2, q = 0.25
    assert nominal("pink_concave", "near_wall", "angle_deg") == pytest.approx(
        math.degrees(math.atan(-0.7)), abs=0.05)
    assert nominal("aluminum_stamped", "pan_step", "step_mm") == pytest.approx(10.0, abs=1e-3)
    # the pan's side: z = 2 + 10 smoothstep((40 - |x|)/5) crosses 7 at |x| = 37.5
    assert nominal("aluminum_stamped", "pan_width", "width_mm") == pytest.approx(75.0, abs=1e-3)
    # Mickey's head, a sphere R 30 about z = -10: its circle at z = 10 is 2 sqrt(500) mm
    # across; the mesh (icosphere, rasterised at 0.1 mm) the nominal is taken from is
    # 15 um smaller
    assert nominal("mickey_mouse", "head_outline", "diameter_mm") == pytest.approx(
        2 * math.sqrt(500), abs=0.02)
    assert nominal("mickey_mouse", "head_step", "step_mm") == pytest.approx(18.0, abs=0.05)


@pytest.fixture(scope="module")
def scans(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Cloud, dict[str, Any]]]:
    """Each part scanned with its job's settings (seed 0) and the job's result."""
    out = {}
    for part in PARTS:
        job = parse_job(job_file(part))
        folder = tmp_path_factory.mktemp(part)
        result = run_scan(ScanConfig(part=part, **job.scan), out_dir=folder)
        assert result.status == "finished"
        cloud = read_cloud(folder)
        out[part] = (cloud, run_job(job, cloud))
    return out


OUT: dict[str, set[str]] = {
    "mickey_mouse": set(),
    "aluminum_stamped": {"bead_top", "pan_width", "ramp"},
    "brown_convex": set(),
    "pink_concave": set(),
}
"""The tools a 2.0 ms scan does not measure within tolerance, each explained below."""


@pytest.mark.parametrize("part", PARTS)
def test_a_scan_measured_with_its_job_lands_within_the_geometrys_tolerances(
        part: str, scans: dict[str, tuple[Cloud, dict[str, Any]]]) -> None:
    """Every tool but those of :data:`OUT` is OK: its values lie within the job's
    tolerances (issue 26's bounds) of the nominals from the geometry."""
    tools = {t["name"]: t for t in job_file(part)["tools"]}
    got = {t["name"]: t for t in scans[part][1]["tools"]}
    assert set(got) == set(tools)
    for name, t in got.items():
        if name in OUT[part]:
            continue
        assert t["error"] is None and t["ok"] is True, (name, t)
        for value, want in tools[name]["nominal"].items():
            lo, hi = tools[name]["tolerance"][value]
            assert lo <= t["values"][value] - want <= hi, (name, value)
    assert scans[part][1]["ok"] is (not OUT[part])


def test_where_aluminium_is_out_and_why(scans: dict[str, tuple[Cloud, dict[str, Any]]]) -> None:
    """At 2.0 ms the specular aluminium gives no stripe on its steep faces: the ramp
    (43 deg) holds no point, the pan's side walls (up to 72 deg) none at the width's
    section, so the width runs between the top's last points (4.6 mm short); the bead's
    top (a 1 mm band on its crest) reads 10 to 20 um low, on a part whose scans are
    about 20 um RMSE from the truth (docs/results.md)."""
    cloud, result = scans["aluminum_stamped"]
    got = {t["name"]: t for t in result["tools"]}
    assert got["ramp"]["error"] == "region x [-10, 10] y [61, 63] mm holds 0 points, too few (at least 10)"
    p = cloud.points
    wall = (np.abs(p[:, 1] - 16.5) <= 0.5) & (np.abs(p[:, 0]) > 35.5) & (np.abs(p[:, 0]) < 39.5)
    assert not wall.any()
    miss = got["pan_width"]["values"]["width_mm"] - nominal("aluminum_stamped", "pan_width", "width_mm")
    assert got["pan_width"]["ok"] is False and -5.0 < miss < -4.0
    low = got["bead_top"]["values"]["height_mm"] - nominal("aluminum_stamped", "bead_top", "height_mm")
    assert got["bead_top"]["ok"] is False and -0.020 < low < -0.010


def test_the_pink_bowls_hole_is_filled_from_its_edges(
        scans: dict[str, tuple[Cloud, dict[str, Any]]]) -> None:
    """The scan has a hole across the bowl (no point in y 39..40, by the deepest part).
    The volume tool fills empty cells between the filled ones around them, so the points
    put on the true surface, hole and all, give the true volume within the job's
    tolerance (before: the region's mean depth stood for the hole's cells, shallower
    than theirs, and the volume missed by about 60 mm3 of 8290, 0.8 %)."""
    cloud, result = scans["pink_concave"]
    want = nominal("pink_concave", "bowl_volume", "volume_mm3")
    lo, hi = next(t for t in job_file("pink_concave")["tools"]
                  if t["name"] == "bowl_volume")["tolerance"]["volume_mm3"]
    p = cloud.points
    in_x = np.abs(p[:, 0]) <= 10
    assert not (in_x & (p[:, 1] >= 39.0) & (p[:, 1] < 40.0)).any()
    truth = p.copy()
    truth[:, 2] = load_part("pink_concave").height(p[:, 0], p[:, 1])
    region = Region(x_mm=(-10.0, 10.0), y_mm=(15.0, 55.0))
    on_truth = measure_volume(Cloud.of(truth), region, plane_z_mm=20.0, cell_mm=1.0)
    assert lo <= on_truth.values["volume_mm3"] - want <= hi, on_truth.values
