"""Inspect in Debian's chromium (issue 26): a job built on the page by drawing its tools
on a run's height map (a region and a groove section, then moved and resized by
dragging), run twice, measures inspection_block's known geometry; the cursor reads the
map's heights, the section's profile carries what the groove tool found, History draws
each value over the runs with its limits, and its results CSV reads back with csv.

inspection_block (stripescan.parts.inspection): the plate at z 5 mm; a groove centred
on x -30 mm, 8 mm wide between its corners (x -34 and -26), 2 mm deep, flat bottom 4 mm
wide; a gap from x -12 to -10 to a pad 0.4 mm higher (z 5.4) up to x 12, a hole of
10 mm at (0, 35) in it."""

from __future__ import annotations

import csv
import io
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from tests.browser.conftest import Browser, Workstation
from tests.browser.test_inspect_ui import run_in_page

pytestmark = [pytest.mark.browser, pytest.mark.timeout(240)]

SCAN = {"mode": "fixed", "exposure_ms": 1.0, "start_mm": 28.0, "stop_mm": 42.0, "step_mm": 1.0}
START = {"name": "drawn", "part": "inspection_block", "scan": SCAN, "tools": []}


@dataclass
class MapPointer:
    """Mouse moves on #job-map in the part frame (mm)."""

    page: Any

    def at(self, x_mm: float, y_mm: float) -> tuple[float, float]:
        d = self.page.eval_on_selector("#job-map", "c => ({x0: +c.dataset.x0, y0: +c.dataset.y0,"
                                       " per: +c.dataset.mmPx, w: c.width})")
        box = self.page.locator("#job-map").bounding_box()
        k = box["width"] / d["w"]
        return (box["x"] + (x_mm - d["x0"]) * d["per"] * k,
                box["y"] + (y_mm - d["y0"]) * d["per"] * k)

    def drag(self, a: tuple[float, float], b: tuple[float, float]) -> None:
        self.page.mouse.move(*self.at(*a))
        self.page.mouse.down()
        mid = ((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)
        self.page.mouse.move(*self.at(*mid), steps=4)
        self.page.mouse.move(*self.at(*b), steps=4)
        self.page.mouse.up()

    def readout(self, x_mm: float, y_mm: float) -> dict[str, float]:
        self.page.mouse.move(*self.at(x_mm, y_mm))
        ds = self.page.eval_on_selector("#job-cursor", "e => ({...e.dataset})")
        return {k: float(v) for k, v in ds.items()}


def tools_of(page: Any) -> dict[str, dict[str, Any]]:
    return {t["name"]: t for t in json.loads(page.input_value("#job-json"))["tools"]}


def preview_values(page: Any, name: str, *, before: str | None = None) -> dict[str, float]:
    """The values of a tool in the preview list once measured (and changed from
    ``before``, the list item's text before an edit: its points change)."""
    page.wait_for_function(
        "([n, b]) => { const e = document.querySelector(`#job-preview li[data-tool='${n}']`);"
        " return e && e.textContent !== b; }", arg=[name, before])
    text = item_text(page, name)
    assert "error" not in text, text
    return {k: float(v) for k, v in re.findall(r"(\w+) (-?\d+\.\d+) (?:mm3|mm|deg)\b", text)}


def item_text(page: Any, name: str) -> str:
    return page.text_content(f"#job-preview li[data-tool='{name}']") or ""


def check_cursor(mp: MapPointer) -> None:
    """x, y, z under the mouse: the map's heights of the plate, the groove's bottom and
    the pad (cell means: 0.03 mm)."""
    for x, y, z in ((-20.0, 36.0, 5.0), (-30.0, 36.0, 3.0), (-7.5, 30.0, 5.4)):
        got = mp.readout(x, y)
        assert got["x"] == pytest.approx(x, abs=0.3) and got["y"] == pytest.approx(y, abs=0.3)
        assert got["z"] == pytest.approx(z, abs=0.03), (x, y, got)


def draw_the_tools(page: Any, mp: MapPointer) -> None:
    """A height region on the pad, moved onto the plate; a groove section, moved and
    resized; each measured again at once."""
    page.select_option("#draw-type", "height")
    mp.drag((-9.5, 29.0), (-5.5, 33.0))  # the pad left of the hole
    pad = preview_values(page, "drawn_1")
    assert pad["height_mm"] == pytest.approx(5.4, abs=0.01)
    before = item_text(page, "drawn_1")
    mp.drag((-7.5, 31.0), (-21.5, 31.0))  # by its middle: onto the plate
    assert preview_values(page, "drawn_1", before=before)["height_mm"] == pytest.approx(5.0, abs=0.01)
    region = tools_of(page)["drawn_1"]["region"]
    assert region["x_mm"] == pytest.approx([-23.5, -19.5], abs=0.3)
    assert region["y_mm"] == pytest.approx([29.0, 33.0], abs=0.3)
    before = item_text(page, "drawn_1")
    mp.drag((-19.5, 31.0), (-17.5, 31.0))  # its right edge
    assert preview_values(page, "drawn_1", before=before)["height_mm"] == pytest.approx(5.0, abs=0.01)
    assert tools_of(page)["drawn_1"]["region"]["x_mm"] == pytest.approx([-23.5, -17.5], abs=0.3)

    page.select_option("#draw-type", "groove")
    mp.drag((-40.0, 36.0), (-20.0, 36.2))  # mostly along x: a section across the line
    groove = preview_values(page, "drawn_2")
    assert groove["depth_mm"] == pytest.approx(2.0, abs=0.02)
    assert groove["width_mm"] == pytest.approx(8.0, abs=0.05)
    section = tools_of(page)["drawn_2"]["section"]
    assert section["y_mm"] == pytest.approx(36.0, abs=0.3)
    assert section["x_mm"] == pytest.approx([-40.0, -20.0], abs=0.3)
    check_profile(page, "drawn_2", (-40.0, -20.0), 36.0)
    before = item_text(page, "drawn_2")
    mp.drag((-30.0, 36.0), (-30.0, 39.0))  # by its middle
    check_profile(page, "drawn_2", (-40.0, -20.0), 39.0)
    section = tools_of(page)["drawn_2"]["section"]
    assert section["y_mm"] == pytest.approx(39.0, abs=0.3)
    assert section["x_mm"] == pytest.approx([-40.0, -20.0], abs=0.3)
    assert preview_values(page, "drawn_2", before=before)["depth_mm"] == pytest.approx(2.0, abs=0.02)
    before = item_text(page, "drawn_2")
    mp.drag((-40.0, 39.0), (-38.0, 39.0))  # its left end
    check_profile(page, "drawn_2", (-38.0, -20.0), 39.0)
    section = tools_of(page)["drawn_2"]["section"]
    assert section["x_mm"] == pytest.approx([-38.0, -20.0], abs=0.3)
    assert section["y_mm"] == pytest.approx(39.0, abs=0.3)
    groove = preview_values(page, "drawn_2", before=before)
    assert groove["depth_mm"] == pytest.approx(2.0, abs=0.02)
    assert groove["width_mm"] == pytest.approx(8.0, abs=0.05)


def type_a_step(page: Any, mp: MapPointer) -> None:
    """A step tool typed into the job (the plate left of the groove to the plate right of
    it): measured once the text is left, its two regions on the map; its second region
    dragged onto the pad measures the pad's 0.4 mm."""
    job = json.loads(page.input_value("#job-json"))
    job["tools"].append({"name": "step", "type": "step", "regions": [
        {"x_mm": [-46.0, -40.0], "y_mm": [29.0, 33.0]},
        {"x_mm": [-24.0, -20.0], "y_mm": [36.0, 40.0]}]})
    page.fill("#job-json", json.dumps(job, indent=2))
    page.locator("#job-json").blur()
    assert abs(preview_values(page, "step")["step_mm"]) < 0.01
    before = item_text(page, "step")
    mp.drag((-22.0, 38.0), (-7.5, 31.0))  # by its middle: x [-9.5, -5.5], y [29, 33]
    assert preview_values(page, "step", before=before)["step_mm"] == pytest.approx(0.4, abs=0.01)
    first, second = tools_of(page)["step"]["regions"]
    assert first == {"x_mm": [-46.0, -40.0], "y_mm": [29.0, 33.0]}
    assert second["x_mm"] == pytest.approx([-9.5, -5.5], abs=0.3)
    assert second["y_mm"] == pytest.approx([29.0, 33.0], abs=0.3)


def check_profile(page: Any, name: str, span: tuple[float, float], at_mm: float) -> None:
    """The profile plot shows the groove section's profile over its span at its y, with
    the marks the groove tool found."""
    page.wait_for_function(
        "([n, lo, hi, at]) => { const d = document.getElementById('job-profile').dataset;"
        " if (d.tool !== n || !d.span) return false; const [a, b] = d.span.split(',').map(Number);"
        " return Math.abs(a - lo) < 0.3 && Math.abs(b - hi) < 0.3 && Math.abs(+d.at - at) < 0.3; }",
        arg=[name, span[0], span[1], at_mm])
    marks = page.eval_on_selector("#job-profile", "c => c.dataset.marks").split(",")
    assert {"shoulder", "corner", "wall", "depth"} <= set(marks)
    assert marks.count("corner") == 2
    points = int(page.eval_on_selector("#job-profile", "c => c.dataset.points"))
    assert points >= (span[1] - span[0]) / 0.2  # bins of 0.05 mm where the line's points fell


def with_limits(page: Any) -> dict[str, Any]:
    """The drawn job with nominals and tolerances typed in (the operator edits the
    JSON): the plate 5 mm +-20 um, the groove 2 mm +-50 um deep."""
    job = json.loads(page.input_value("#job-json"))
    job["name"] = "drawn_job"
    plate, groove, _ = job["tools"]
    plate.update(nominal={"height_mm": 5.0}, tolerance={"height_mm": [-0.02, 0.02]})
    groove.update(nominal={"depth_mm": 2.0}, tolerance={"depth_mm": [-0.05, 0.05]})
    page.fill("#job-json", json.dumps(job, indent=2))
    page.locator("#job-json").blur()  # measured at once on the map's run: the job's verdict
    page.wait_for_function("() => document.getElementById('job-preview').textContent"
                           ".includes('depth_mm') && document.getElementById('job-preview')"
                           ".textContent.includes(' OK')")
    assert page.eval_on_selector("#job-preview-verdict", "e => e.dataset.ok") == "true"
    assert "OK" in (page.text_content("#job-preview li[data-tool='drawn_2']") or "")
    return job


def test_a_job_drawn_on_the_page_measures_the_part(browser: Browser, workstation: Workstation,
                                                   tmp_path: Path, artifacts: Path) -> None:
    page = browser.page
    page.goto(workstation.base_url)
    page.click("#tab-inspect")
    page.fill("#job-json", json.dumps(START, indent=2))
    page.click("#job-save")
    page.wait_for_function("() => document.getElementById('job-list').options.length === 1")
    assert run_in_page(page) == "OK"  # no tools yet: nothing NG
    page.wait_for_function("() => document.getElementById('job-map').dataset.scan")
    page.locator("#job-map").scroll_into_view_if_needed()
    mp = MapPointer(page)
    check_cursor(mp)
    draw_the_tools(page, mp)
    type_a_step(page, mp)
    page.screenshot(path=str(artifacts / "inspect-drawn.png"))

    job = with_limits(page)
    page.click("#job-save")
    page.wait_for_function("() => document.getElementById('job-list').options.length === 2")
    job_id = page.eval_on_selector("#job-list", "s => s.value")
    for _ in range(2):
        assert run_in_page(page) == "OK"

    page.click("#tab-history")
    page.select_option("#history-job", job_id)
    chart = "#history-trends canvas[data-value='{}']"
    page.wait_for_function("s => { const c = document.querySelector(s);"
                           " return c && c.dataset.points === '2'; }",
                           arg=chart.format("drawn_2.depth_mm"))
    limits = page.eval_on_selector(chart.format("drawn_2.depth_mm"), "c => c.dataset.limits")
    assert [float(v) for v in limits.split(",")] == pytest.approx([1.95, 2.0, 2.05])
    limits = page.eval_on_selector(chart.format("drawn_1.height_mm"), "c => c.dataset.limits")
    assert [float(v) for v in limits.split(",")] == pytest.approx([4.98, 5.0, 5.02])
    assert page.eval_on_selector(chart.format("drawn_2.width_mm"), "c => c.dataset.limits") == ""
    assert "2 measured runs: 2 OK, 0 NG" in (page.text_content("#history-job-note") or "")
    with page.expect_download() as dl:
        page.click("#history-job-csv")
    saved = tmp_path / "results.csv"
    dl.value.save_as(saved)
    rows = list(csv.DictReader(io.StringIO(saved.read_text())))
    assert len(rows) == 2 and all(r["ok"] == "1" for r in rows)
    for r in rows:
        assert float(r["drawn_1.height_mm"]) == pytest.approx(5.0, abs=0.01)
        assert float(r["drawn_2.depth_mm"]) == pytest.approx(2.0, abs=0.02)
        assert float(r["drawn_2.width_mm"]) == pytest.approx(8.0, abs=0.05)
        assert r["drawn_2.ok"] == "1" and r["drawn_1.ok"] == "1"
    assert [t["name"] for t in job["tools"]] == ["drawn_1", "drawn_2", "step"]
    assert all(float(r["step.step_mm"]) == pytest.approx(0.4, abs=0.01) for r in rows)
    page.screenshot(path=str(artifacts / "history-trends.png"))
    assert browser.errors == []
