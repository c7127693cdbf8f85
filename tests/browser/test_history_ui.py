"""History in Debian's chromium (issue 15): runs named with their part, row identity kept
across the periodic refreshes (no lost download clicks), a comparison re-opened in one
click, colours fixed per run.

The expected names and colours come from the Python side (``stripescan.runnames``,
itself checked against the JavaScript in tests/viewer/test_run_names.py and against the
FNV-1a test vectors), the runs from the API.
"""

from __future__ import annotations

import csv
import io
import re
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from plyfile import PlyData
from tests.browser.conftest import Browser, Workstation, wait_until

from stripescan.runnames import run_color_hex, run_name

pytestmark = [pytest.mark.browser, pytest.mark.timeout(180)]

PART = "plate_matt_ceramic"
RANGE = {"start_mm": 10.0, "stop_mm": 12.0, "step_mm": 0.5}


def rgb(hex_colour: str) -> str:
    r, g, b = (int(hex_colour[i:i + 2], 16) for i in (1, 3, 5))
    return f"rgb({r}, {g}, {b})"


@pytest.fixture(scope="module")
def labelled(workstation: Workstation) -> dict[str, Any]:
    scan = workstation.post("/api/scans", {"part": PART, **RANGE, "label": "mine"})
    done = workstation.ended(scan["id"])
    assert done["status"] == "finished", done
    return done


def open_history(browser: Browser, workstation: Workstation) -> Any:
    page = browser.page
    if not page.url.startswith(workstation.base_url):
        page.goto(f"{workstation.base_url}/")
    page.click("#tab-history")
    return page


def test_run_bar_and_history_name_the_part(workstation: Workstation, browser: Browser,
                                           labelled: dict[str, Any]) -> None:
    page = open_history(browser, workstation)
    want = run_name(labelled)
    assert want == f"mine · {PART} · adaptive linear · {labelled['exposure_ms']:.2f} ms · 0.50 mm"
    row = page.locator(f'#history tr[data-scan-id="{labelled["id"]}"]')
    row.wait_for()
    assert row.locator(".run-name").inner_text() == want
    swatch = row.locator(".run-swatch").evaluate("e => getComputedStyle(e).backgroundColor")
    assert swatch == rgb(run_color_hex(labelled["id"]))
    # Duration, start exposure, step, band and disk use have their columns.
    took = (labelled["ended_at"], labelled["started_at"])
    assert row.locator('[data-col="exposure"]').inner_text() == f"{labelled['exposure_ms']:.2f} ms"
    assert row.locator('[data-col="step"]').inner_text() == "0.50 mm"
    assert row.locator('[data-col="band"]').inner_text() == "8.0–12.0 px"
    assert row.locator('[data-col="duration"]').inner_text().endswith(" s"), took
    disk = row.locator('[data-col="disk"]')
    assert disk.get_attribute("title") == f"{labelled['disk_bytes']} bytes on disk"
    page.wait_for_function("() => /^Disk: .+ in \\d+ runs?/.test("
                           "document.getElementById('history-storage').textContent)")


def test_a_download_click_during_a_refresh_is_not_lost(
        workstation: Workstation, browser: Browser, labelled: dict[str, Any]) -> None:
    page = open_history(browser, workstation)
    link = page.locator(f'#history tr[data-scan-id="{labelled["id"]}"] a[data-file="report.json"]')
    link.wait_for()
    # The press, a whole refresh of the table, then the release: one click on the link.
    link.scroll_into_view_if_needed()
    box = link.bounding_box()
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    with page.expect_download(timeout=30_000) as got:
        page.mouse.down()
        page.evaluate("() => window.stripescan.history.refresh()")
        page.mouse.up()
    assert got.value.suggested_filename == f"{labelled['id'][:8]}-report.json"
    # Nine clicks while the table refreshes every 30 ms: nine downloads. (Chromium itself
    # drops the 11th download of a quick burst from one page, refreshes or not: measured,
    # 19 of 20 clicks on a still table, the 11th lost; so the burst stays under ten.)
    page.evaluate("() => { window.__refresher = setInterval("
                  "() => window.stripescan.history.refresh(), 30); }")
    try:
        for _ in range(9):
            with page.expect_download(timeout=30_000):
                link.click()
    finally:
        page.evaluate("() => clearInterval(window.__refresher)")


def test_the_stl_and_csv_exports_download_from_history(
        workstation: Workstation, browser: Browser, labelled: dict[str, Any]) -> None:
    import io
    import struct

    from plyfile import PlyData

    page = open_history(browser, workstation)
    page.reload()  # a fresh page: Chromium limits the downloads of a burst (see above)
    page.click("#tab-history")
    row = page.locator(f'#history tr[data-scan-id="{labelled["id"]}"]')
    with page.expect_download(timeout=10_000) as got:
        row.locator('a[data-file="mesh.stl"]').click()
    stl = Path(got.value.path()).read_bytes()
    with urllib.request.urlopen(f"{workstation.base_url}/api/scans/{labelled['id']}/files/"
                                "mesh.ply", timeout=30) as resp:
        faces = PlyData.read(io.BytesIO(resp.read()))["face"].count
    (n,) = struct.unpack("<I", stl[80:84])
    assert b"mm" in stl[:80] and n == faces and len(stl) == 84 + 50 * n
    with page.expect_download(timeout=10_000) as got:
        row.locator('a[data-file="cloud.csv"]').click()
    lines = Path(got.value.path()).read_text().splitlines()
    data = [line for line in lines if line and not line.startswith("#")]
    assert any("mm" in line for line in lines if line.startswith("#"))
    assert len(data) - 1 == labelled["points"]  # a header row, then one row per point


def test_a_comparison_reopens_in_one_click_and_names_the_part(
        workstation: Workstation, browser: Browser) -> None:
    res = workstation.post("/api/compare", {"part": PART, **RANGE, "runs": ["Ta", "Tb"]})
    ids = [s["id"] for s in res["scans"]]
    runs = [workstation.ended(i) for i in ids]
    page = open_history(browser, workstation)
    page.evaluate("() => window.stripescan.history.refresh()")
    group = page.locator(f'#history tr.group-row[data-comparison-id="{res["comparison_id"]}"]')
    group.wait_for()
    assert PART in group.inner_text()
    # The group's runs follow its header, in the order they were queued.
    order = page.locator("#history tbody tr").evaluate_all(
        "rows => rows.map(r => r.dataset.scanId || r.dataset.comparisonId)")
    at = order.index(res["comparison_id"])
    assert order[at + 1:at + 3] == ids
    group.locator('button[data-action="open-comparison"]').click()
    page.wait_for_function("() => document.getElementById('compare-view').dataset.runs === '2'")
    assert page.locator("#tab-compare").get_attribute("aria-selected") == "true"
    assert PART in page.locator("#compare-note").inner_text()
    legend = page.locator("#compare-legend .legend-item")
    assert legend.evaluate_all("items => items.map(i => i.dataset.scanId)") == ids
    names = [re.sub(r"\s+finished$", "", t) for t in legend.all_inner_texts()]  # less the badge
    assert names == [run_name(r) for r in runs]
    assert all(f" · {PART} · fixed · " in n for n in names)
    # Each run keeps its colour (the one the 3D view and History give it).
    swatches = legend.locator(".legend-swatch").evaluate_all(
        "s => s.map(e => getComputedStyle(e).backgroundColor)")
    assert swatches == [rgb(run_color_hex(i)) for i in ids]
    assert swatches[0] != swatches[1]  # consecutive runs differ in colour
    # The verdict, at the top of the view (issue 23): its difference is the one worked
    # out here from the two clouds on the (profile, column) pairs both measured, with
    # the plate's true height (z = its thickness) as the truth.
    verdict = page.locator("#compare-verdict")
    verdict.wait_for()
    text = verdict.inner_text()
    shared = _matched_rmse_um(workstation, ids)
    said = re.search(r"(?:by|difference is) ([+-]?\d+\.\d+) um", text)
    assert said, text
    assert abs(float(said.group(1))) == pytest.approx(abs(shared[0] - shared[1]), abs=0.006)
    pick = verdict.get_attribute("data-pick")
    if pick:
        assert text.startswith(f"Pick {run_name(runs[ids.index(pick)])}.")
        assert pick == ids[int(np.argmin(shared))]
    else:
        assert text.startswith("No clear winner.")


def _matched_rmse_um(ws: Workstation, ids: list[str]) -> tuple[float, float]:
    """Each run's truth RMSE on the (stage position, column) pairs both runs measured,
    um, from cloud.ply (plyfile) and frames.csv (csv) served by the workstation."""
    from stripescan.parts import load_part

    height = load_part(PART).height
    errors = []
    for scan_id in ids:
        with urllib.request.urlopen(f"{ws.base_url}/api/scans/{scan_id}/files/frames.csv") as r:
            stage = {int(row["index"]): round(float(row["stage_mm"]), 6)
                     for row in csv.DictReader(io.StringIO(r.read().decode()))}
        with urllib.request.urlopen(f"{ws.base_url}/api/scans/{scan_id}/files/cloud.ply") as r:
            v = PlyData.read(io.BytesIO(r.read()))["vertex"]
        err: dict[tuple[float, int], list[float]] = {}
        dz = np.asarray(v["z"], float) - height(np.asarray(v["x"], float), np.asarray(v["y"], float))
        for d, f, c in zip(dz, v["frame"], v["column"], strict=True):
            err.setdefault((stage[int(f)], int(c)), []).append(float(d) ** 2)
        errors.append({k: sum(e) / len(e) for k, e in err.items()})
    both = errors[0].keys() & errors[1].keys()
    assert len(both) > 100
    a, b = (1000 * np.sqrt(np.mean([e[k] for k in both])) for e in errors)
    return float(a), float(b)


def _apply_retention(page: Any) -> None:
    """Press Apply and wait for the page's PUT to be answered: the status line still says
    "applied" from the press before until then (under CPU hogs the check after the third
    press read the second's limits)."""
    with page.expect_response(lambda r: r.url.endswith("/api/storage/retention")
                              and r.request.method == "PUT") as put:
        page.click("#retention-apply")
    assert put.value.ok, put.value.status
    page.wait_for_function(
        "() => document.getElementById('retention-status').textContent.startsWith('applied')")


def test_the_retention_form_sets_what_the_server_applies(workstation: Workstation,
                                                        browser: Browser) -> None:
    page = open_history(browser, workstation)
    page.click("#retention summary")
    page.fill("#keep-runs", "abc")
    page.click("#retention-apply")
    page.wait_for_function(
        "() => document.getElementById('retention-status').textContent"
        ".includes('not a whole number')")
    assert workstation.get("/api/storage")["retention"] == {"keep_runs": None, "keep_gb": None}
    # generous limits, so the session's other runs stay; a decimal comma is a point
    page.fill("#keep-runs", "500")
    page.fill("#keep-gb", "2,5")
    _apply_retention(page)
    assert workstation.get("/api/storage")["retention"] == {"keep_runs": 500, "keep_gb": 2.5}
    page.fill("#keep-runs", "")
    page.fill("#keep-gb", "")
    _apply_retention(page)
    assert workstation.get("/api/storage")["retention"] == {"keep_runs": None, "keep_gb": None}


def test_the_retention_form_says_applying_while_its_put_is_under_way(
        workstation: Workstation, browser: Browser) -> None:
    """The PUT held by the test: until it is answered the status line says "applying…" and
    Apply is disabled (before, the line went on saying what the last press had applied);
    released, the line says what this press applied and Apply is enabled again."""
    page = open_history(browser, workstation)
    page.locator("#retention").evaluate("d => { d.open = true; }")  # open, whatever it was
    held: list[Any] = []
    page.route("**/api/storage/retention", lambda route: held.append(route))
    page.fill("#keep-runs", "600")
    page.click("#retention-apply")
    wait_until(lambda: bool(held), timeout_s=30, what="the page's PUT", page=page)
    page.wait_for_function(
        "() => document.getElementById('retention-status').textContent === 'applying…'"
        " && document.getElementById('retention-apply').disabled")
    with page.expect_response(lambda r: r.url.endswith("/api/storage/retention")):
        held[0].continue_()
    page.wait_for_function(
        "() => document.getElementById('retention-status').textContent.startsWith('applied')"
        " && !document.getElementById('retention-apply').disabled")
    page.unroute("**/api/storage/retention")
    assert workstation.get("/api/storage")["retention"]["keep_runs"] == 600
    page.fill("#keep-runs", "")
    _apply_retention(page)


def test_the_run_bar_names_the_part(workstation: Workstation, browser: Browser,
                                    labelled: dict[str, Any]) -> None:
    # Last: the Scan view's 3D view renders in software here and slows the page.
    page = open_history(browser, workstation)
    row = page.locator(f'#history tr[data-scan-id="{labelled["id"]}"]')
    row.locator("button", has_text="view").click()
    page.wait_for_function("n => document.getElementById('run-name').textContent === n",
                           arg=run_name(labelled))


def test_no_script_errors(browser: Browser) -> None:
    assert browser.errors == []
