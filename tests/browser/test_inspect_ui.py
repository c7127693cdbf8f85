"""Inspect in Debian's chromium (issue 26, acceptance 3): a job made in the page,
scanned and measured there, exported to a file, imported into a workstation with a
fresh data folder and run there gives the same results in its CSV."""

from __future__ import annotations

import csv
import io
import json
import urllib.request
from pathlib import Path
from typing import Any

import pytest
from tests.browser.conftest import Browser, Workstation, serving

pytestmark = [pytest.mark.browser, pytest.mark.timeout(240)]

REGION = {"x_mm": [-24.0, -16.0], "y_mm": [30.0, 34.0]}
JOB: dict[str, Any] = {
    "name": "inspect_ui", "part": "inspection_block",
    "scan": {"mode": "fixed", "exposure_ms": 1.0, "start_mm": 30.0, "stop_mm": 34.0,
             "step_mm": 0.5},
    "tools": [
        {"name": "plate", "type": "height", "region": REGION,
         "nominal": {"height_mm": 5.0}, "tolerance": {"height_mm": [-0.02, 0.02]}},
        {"name": "groove", "type": "groove", "section": {"y_mm": 32.0, "x_mm": [-40.0, -20.0]},
         "nominal": {"depth_mm": 2.0}, "tolerance": {"depth_mm": [-0.05, 0.05]}},
    ],
}


def run_in_page(page: Any) -> str:
    """Press *Scan and measure* and wait for the new run's OK/NG banner; the verdict."""
    before = page.evaluate("() => document.getElementById('job-banner').dataset.run || ''")
    page.click("#job-run")
    page.wait_for_function(
        "b => { const e = document.getElementById('job-banner');"
        " return e.dataset.run && e.dataset.run !== b && /^(OK|NG)$/.test(e.textContent); }",
        arg=before, timeout=90_000)
    return str(page.text_content("#job-banner"))


def draw_a_tool(page: Any) -> None:
    """Drag a height region over the plate left of the groove (clear of the job's own
    tools: a drag on one moves it) on the run's height map: its value at once."""
    page.wait_for_function("() => document.getElementById('job-map').dataset.scan")
    page.select_option("#draw-type", "height")
    d = page.eval_on_selector("#job-map", "c => ({x0: +c.dataset.x0, y0: +c.dataset.y0,"
                              " per: +c.dataset.mmPx, w: c.width})")
    box = page.locator("#job-map").bounding_box()
    k = box["width"] / d["w"]

    def at(x_mm: float, y_mm: float) -> tuple[float, float]:
        return (box["x"] + (x_mm - d["x0"]) * d["per"] * k,
                box["y"] + (y_mm - d["y0"]) * d["per"] * k)

    page.mouse.move(*at(-46.0, 30.5))
    page.mouse.down()
    page.mouse.move(*at(-43.0, 32.0), steps=4)
    page.mouse.move(*at(-40.0, 33.5), steps=4)
    page.mouse.up()
    href = page.get_attribute("#map-tiff", "href")
    scan = page.eval_on_selector("#job-map", "c => c.dataset.scan")
    assert href == f"/api/scans/{scan}/heightmap.tiff"
    item = page.locator("#job-preview li[data-tool='drawn_1']")
    item.wait_for()
    text = item.text_content() or ""
    height = float(text.split("height_mm ")[1].split()[0])
    assert abs(height - 5.0) <= 0.01, text
    job = json.loads(page.input_value("#job-json"))
    drawn = job["tools"][-1]
    assert drawn["name"] == "drawn_1" and drawn["type"] == "height"
    assert drawn["region"]["x_mm"] == pytest.approx([-46.0, -40.0], abs=0.3)
    assert drawn["region"]["y_mm"] == pytest.approx([30.5, 33.5], abs=0.3)


def values_of(ws: Workstation, job_id: str) -> list[dict[str, str]]:
    with urllib.request.urlopen(f"{ws.base_url}/api/jobs/{job_id}/results.csv", timeout=10) as r:
        rows = list(csv.DictReader(io.StringIO(r.read().decode())))
    return [{k: v for k, v in row.items() if k not in ("run_id", "measured_at")} for row in rows]


def test_a_job_made_in_the_page_travels_by_file(browser: Browser, workstation: Workstation,
                                                tmp_path: Path, artifacts: Path) -> None:
    page = browser.page
    page.goto(workstation.base_url)
    page.click("#tab-inspect")
    page.fill("#job-json", json.dumps(JOB, indent=2))
    page.click("#job-save")
    page.wait_for_function("() => document.getElementById('job-list').options.length === 1")
    job_id = page.eval_on_selector("#job-list", "s => s.value")
    assert run_in_page(page) == "OK"
    page.wait_for_selector("#job-results tbody tr td.ok")
    cells = page.text_content("#job-results tbody")
    assert "height_mm 5.0" in cells and "depth_mm 2.0" in cells
    trend = page.eval_on_selector("#job-trend-chart", "c => [c.dataset.points, c.dataset.limits]")
    assert page.input_value("#trend-value") == "plate|height_mm"
    assert trend == ["1", "4.98,5,5.02"]
    with page.expect_download() as dl:
        page.click("#job-export")
    exported = tmp_path / "job.json"
    dl.value.save_as(exported)
    assert json.loads(exported.read_text()) == JOB
    here = values_of(workstation, job_id)
    run_id = page.eval_on_selector("#job-banner", "e => e.dataset.run")
    page.click("#tab-history")
    badge = page.locator(f"tr[data-scan-id='{run_id}'] .job-verdict")
    badge.wait_for()
    assert badge.text_content() == "OK" and badge.get_attribute("title") == "job inspect_ui"
    page.click("#tab-inspect")
    draw_a_tool(page)
    page.screenshot(path=str(artifacts / "inspect.png"))

    with serving(tmp_path / "fresh", artifacts / "server-fresh.log") as fresh:
        assert fresh.get("/api/jobs") == {"data": [], "count": 0}
        page.goto(fresh.base_url)
        page.click("#tab-inspect")
        page.set_input_files("#job-import", str(exported))
        page.wait_for_function("() => document.getElementById('job-json').value.includes('inspect_ui')")
        page.click("#job-save")
        page.wait_for_function("() => document.getElementById('job-list').options.length === 1")
        fresh_id = page.eval_on_selector("#job-list", "s => s.value")
        assert run_in_page(page) == "OK"
        there = values_of(fresh, fresh_id)
    assert here == there and len(here) == 1
    assert float(here[0]["groove.depth_mm"]) == pytest.approx(2.0, abs=0.02)
    assert here[0]["ok"] == "1"
    assert browser.errors == []
