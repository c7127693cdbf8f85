"""docs/ui.md's screenshots: every page of the operator UI in Debian's chromium
(``serve --fast``), written to ``test-artifacts/screenshots/ui_<page>.png``; with
``STRIPESCAN_DOCS_SCREENSHOTS=1`` (``make docs``) to ``docs/ui_<page>.png`` instead, so
``make test`` leaves the checkout as it was.

Scan idle and running, History, Compare, Calibration, and any other tab the page has
(found from its tab bar, so a new page gets its screenshot). Each file is checked to be
a real PNG of the viewport's size that is not blank, and docs/ui.md must show it.
"""

from __future__ import annotations

import io
import os
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image
from tests.browser.conftest import ROOT, VIEWPORT, Browser, Workstation, wait_until

pytestmark = [pytest.mark.browser, pytest.mark.timeout(180)]

DOCS = ROOT / "docs"
SHOTS = DOCS if os.environ.get("STRIPESCAN_DOCS_SCREENSHOTS") == "1" else (
    ROOT / "test-artifacts" / "screenshots")
"""Where the pictures go: docs/ only when asked for (``make docs``)."""
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SHORT = {"part": "sphere", "start_mm": 28.0, "stop_mm": 32.0, "step_mm": 1.0}
"""5 profiles over the sphere's top: a second or two."""
RUNNING_MM = (10.0, 40.0)
"""150 profiles of the plate at its 0.2 mm step: photographed at 15, then aborted."""


class InFlight:
    """The page's HTTP requests not yet answered (a view that opens fetches its data)."""

    def __init__(self, page: Any) -> None:
        self.pending: set[Any] = set()
        page.on("request", self.pending.add)
        page.on("requestfinished", self.pending.discard)
        page.on("requestfailed", self.pending.discard)

    def none(self) -> bool:
        return not self.pending


def _shoot(page: Any, name: str) -> Path:
    SHOTS.mkdir(parents=True, exist_ok=True)
    path = SHOTS / f"ui_{name}.png"
    page.mouse.move(0, 0)  # no hover state in the picture
    page.screenshot(path=str(path))
    return path


def _check_png(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, path
    image = np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))
    assert image.shape == (VIEWPORT["height"], VIEWPORT["width"], 3), (path, image.shape)
    grey = image.mean(axis=2)
    assert grey.std() > 8.0, f"{path.name} is blank"
    colours = np.unique(image.reshape(-1, 3)[:: 7], axis=0)
    assert len(colours) > 50, f"{path.name} has {len(colours)} colours: blank or broken"


def test_every_page_is_photographed_for_docs_ui(
        workstation: Workstation, browser: Browser) -> None:
    page = browser.page
    in_flight = InFlight(page)
    page.goto(f"{workstation.base_url}/")
    page.wait_for_selector('#part-list [data-part="sphere"] img')
    page.wait_for_function("() => [...document.querySelectorAll('#part-list img')]"
                           ".every((i) => i.complete)")
    shots = [_shoot(page, "scan_idle")]

    # two short runs for History and Compare
    ids = [workstation.post("/api/scans", {**SHORT, "mode": mode, "exposure_ms": 2.0})["id"]
           for mode in ("fixed", "adaptive")]
    for scan_id in ids:
        workstation.ended(scan_id)

    # a long run, photographed while it runs, then aborted
    page.click('[data-part="plate_matt_ceramic"]')
    if not page.locator("details.advanced").evaluate("d => d.open"):
        page.click("details.advanced summary")
    page.fill("#start-mm", f"{RUNNING_MM[0]:g}")
    page.fill("#stop-mm", f"{RUNNING_MM[1]:g}")
    page.click("details.advanced summary")  # closed again for the picture
    page.click("#start")
    page.wait_for_function(
        "() => Number(document.getElementById('asw-chart').dataset.frames) >= 15 && "
        "Number(document.getElementById('preview-canvas').dataset.frames) >= 1", timeout=60_000)
    running = page.evaluate("window.stripescan.live.scanId")
    shots.append(_shoot(page, "scan_running"))
    try:
        workstation.post(f"/api/scans/{running}/abort")
    except urllib.error.HTTPError as exc:
        assert exc.code == 409, exc  # it finished first (a fast machine)
    workstation.ended(running)

    page.click("#tab-history")
    page.wait_for_selector(f'#history tr[data-scan-id="{ids[1]}"]')
    shots.append(_shoot(page, "history"))

    page.evaluate("(ids) => window.stripescan.compare.show(ids)", ids)
    page.click("#tab-compare")
    page.wait_for_function("() => document.getElementById('compare-view').dataset.runs === '2'")
    shots.append(_shoot(page, "compare"))

    page.click("#tab-calibration")
    page.wait_for_function(
        "() => !document.getElementById('calibration-line').textContent.includes('…')")
    shots.append(_shoot(page, "calibration"))

    done = {"scan", "history", "compare", "calibration"}
    for tab in page.locator('[role="tab"]').evaluate_all("ts => ts.map((t) => t.dataset.tab)"):
        if tab not in done:  # a page added since: photographed as it opens
            page.click(f'[role="tab"][data-tab="{tab}"]')
            page.wait_for_function("t => !document.getElementById(`view-${t}`).hidden", arg=tab)
            wait_until(in_flight.none, timeout_s=30, what=f"the {tab} tab's requests answered",
                       page=page)
            shots.append(_shoot(page, tab))

    text = (DOCS / "ui.md").read_text()
    for path in shots:
        _check_png(path)
        assert f"]({path.name})" in text, f"docs/ui.md does not show {path.name}"
