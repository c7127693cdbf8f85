"""The Scan view's height map in Debian's chromium (issue 24, acceptance 5): mm axes,
the reading under the cursor, sections to the map's edges, and the live profile of the
last frame after a reload.

inspection_block (stripescan.parts.inspection): the plate at z 5 mm; a groove centred
on x -30 mm, 2 mm deep with a flat bottom 4 mm wide (z 3); a pad 0.4 mm higher (z 5.4)
from x -10 to 12 (a hole of 10 mm at (0, 35) in it)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from tests.browser.conftest import Browser, Workstation

pytestmark = [pytest.mark.browser, pytest.mark.timeout(240)]

SCAN = {"part": "inspection_block", "mode": "fixed", "exposure_ms": 1.0,
        "start_mm": 28.0, "stop_mm": 42.0, "step_mm": 1.0}


@pytest.fixture(scope="module")
def run(workstation: Workstation) -> dict[str, Any]:
    scan = workstation.ended(workstation.post("/api/scans", SCAN)["id"], timeout_s=120)
    assert scan["status"] == "finished", scan
    return scan


class Map:
    """Mouse on #heightmap-canvas in the part frame (mm), from where the page says the
    map lies (data-ox, data-oy: its corner in CSS px; data-s: CSS px per mm)."""

    def __init__(self, page: Any, hm: dict[str, Any]) -> None:
        self.page, self.hm = page, hm
        self.d = {k: float(v) for k, v in page.eval_on_selector(
            "#heightmap-canvas", "c => ({ox: c.dataset.ox, oy: c.dataset.oy, s: c.dataset.s})").items()}
        self.box = page.locator("#heightmap-canvas").bounding_box()

    def at(self, x_mm: float, y_mm: float) -> tuple[float, float]:
        return (self.box["x"] + self.d["ox"] + (x_mm - self.hm["x0_mm"]) * self.d["s"],
                self.box["y"] + self.d["oy"] + (y_mm - self.hm["y0_mm"]) * self.d["s"])

    def drag(self, a: tuple[float, float], b: tuple[float, float]) -> None:
        self.page.mouse.move(*a)
        self.page.mouse.down()
        self.page.mouse.move(*b, steps=5)
        self.page.mouse.up()

    def readout(self, x_mm: float, y_mm: float) -> dict[str, str]:
        self.page.mouse.move(*self.at(x_mm, y_mm))
        self.page.wait_for_function(
            "x => Math.abs(+document.getElementById('heightmap-cursor').dataset.x - x) < 0.5",
            arg=x_mm)
        got: dict[str, str] = self.page.eval_on_selector("#heightmap-cursor", "e => ({...e.dataset})")
        return got


def samples(page: Any) -> int:
    return int(page.eval_on_selector("#section-canvas", "c => c.dataset.samples"))


def open_run(page: Any, ws: Workstation, scan_id: str) -> dict[str, Any]:
    page.goto(f"{ws.base_url}/")
    page.click("#tab-history")
    page.locator(f'#history tr[data-scan-id="{scan_id}"] button', has_text="view").click()
    page.click("#tab-scan")
    page.wait_for_function("id => window.stripescan.live.scanId === id", arg=scan_id)
    page.wait_for_function(
        "() => Number(document.getElementById('heightmap-canvas').dataset.cells) > 0")
    page.locator("#heightmap-card").scroll_into_view_if_needed()
    hm: dict[str, Any] = ws.get(f"/api/scans/{scan_id}/heightmap")
    return hm


def test_sections_reach_the_right_and_bottom_edges(workstation: Workstation, browser: Browser,
                                                   run: dict[str, Any]) -> None:
    page = browser.page
    hm = open_run(page, workstation, run["id"])
    m = Map(page, hm)
    x1 = hm["x0_mm"] + hm["nx"] * hm["cell_mm"]
    y1 = hm["y0_mm"] + hm["ny"] * hm["cell_mm"]
    right = [row[-1] for row in hm["z_mm"]]  # the last column's cells
    bottom = hm["z_mm"][-1]
    # Down the right edge, from above the map to below it, the mouse 20 px right of the
    # map: every measured cell of the last column.
    top_right, bottom_right = m.at(x1, hm["y0_mm"]), m.at(x1, y1)
    m.drag((top_right[0] + 20, top_right[1] - 2), (bottom_right[0] + 20, bottom_right[1] + 2))
    info = page.text_content("#section-info") or ""
    assert samples(page) > 0, info
    assert samples(page) >= sum(v is not None for v in right), info
    # Along the bottom edge.
    a, b = m.at(hm["x0_mm"], y1), m.at(x1, y1)
    m.drag((a[0] - 2, a[1] + 20), (b[0] + 2, b[1] + 20))
    assert samples(page) >= sum(v is not None for v in bottom) > 0


def test_the_map_has_mm_axes_and_reads_under_the_cursor(
        workstation: Workstation, browser: Browser, run: dict[str, Any], artifacts: Path) -> None:
    page = browser.page
    hm = open_run(page, workstation, run["id"])
    m = Map(page, hm)
    x1 = hm["x0_mm"] + hm["nx"] * hm["cell_mm"]
    y1 = hm["y0_mm"] + hm["ny"] * hm["cell_mm"]
    ticks = json.loads(page.eval_on_selector("#heightmap-canvas", "c => c.dataset.ticks"))
    # Ticks in mm over the map's extent on both axes, several each, labelled with their value.
    for axis, lo, hi in (("x", hm["x0_mm"], x1), ("y", hm["y0_mm"], y1)):
        values = [t["mm"] for t in ticks[axis]]
        assert len(values) >= 3, ticks
        assert all(lo - 1e-6 <= v <= hi + 1e-6 for v in values), (axis, values, lo, hi)
        assert values == sorted(values) and len(set(values)) == len(values)
        assert hi - lo - (values[-1] - values[0]) < 2.5 * (values[1] - values[0])  # they span it
    # A tick's place is where the cursor reads its value (the drawing and the readout agree).
    for t in ticks["x"][1:3]:
        page.mouse.move(m.box["x"] + t["px"], m.at(0, 35.0)[1])
        page.wait_for_function("v => Math.abs(+document.getElementById('heightmap-cursor')"
                               ".dataset.x - v) < 0.11", arg=t["mm"])
    for t in ticks["y"][1:3]:
        page.mouse.move(m.at(-20.0, 0)[0], m.box["y"] + t["px"])
        page.wait_for_function("v => Math.abs(+document.getElementById('heightmap-cursor')"
                               ".dataset.y - v) < 0.11", arg=t["mm"])
    # Under the cursor: x, y and the map's height there: the plate, the groove's bottom, the pad.
    for x, y, z in ((-20.0, 36.0, 5.0), (-30.0, 36.0, 3.0), (-7.5, 30.0, 5.4)):
        got = m.readout(x, y)
        assert float(got["x"]) == pytest.approx(x, abs=0.3) and float(got["y"]) == pytest.approx(y, abs=0.3)
        assert float(got["z"]) == pytest.approx(z, abs=0.03), (x, y, got)
        text = page.text_content("#heightmap-cursor") or ""
        assert f"z {float(got['z']):.3f} mm" in text, text
    page.screenshot(path=str(artifacts / "heightmap-axes.png"))


def test_the_live_profile_shows_the_last_frame_after_a_reload(
        workstation: Workstation, browser: Browser, run: dict[str, Any]) -> None:
    page = browser.page
    open_run(page, workstation, run["id"])
    page.reload()
    page.wait_for_function("id => window.stripescan.live.scanId === id", arg=run["id"])
    page.wait_for_function("() => document.getElementById('preview-canvas').dataset.index")
    page.wait_for_function("() => Number(document.getElementById('profile-canvas').dataset.points) > 50")
    index = page.eval_on_selector("#preview-canvas", "c => c.dataset.index")
    assert page.eval_on_selector("#profile-canvas", "c => c.dataset.index") == index
    assert int(index) == run["frames"] - 1
    assert f"#{index} · " in (page.text_content("#profile-info") or "")
    assert browser.errors == []
