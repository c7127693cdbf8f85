"""Layouts that fit (issue 24, acceptance 4) in Debian's chromium: at 1024 x 768,
1280 x 800 and 1920 x 1080, no tab of the page is wider than the window, with 50 runs
in History and 7 runs compared (chosen by their History check boxes); History's
actions stay inside its card, the compare charts' labels and legend fit 7 runs.

The 50 runs are short fixed scans (2 profiles each) queued through the API; 7 of them
differ in exposure and mode so the compare bars differ."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from playwright.sync_api import ViewportSize
from tests.browser.conftest import FINAL, Browser, Workstation

pytestmark = [pytest.mark.browser, pytest.mark.timeout(420)]

PART = "plate_matt_ceramic"
RANGE = {"start_mm": 10.0, "stop_mm": 10.5, "step_mm": 0.5}
SIZES: list[ViewportSize] = [{"width": 1024, "height": 768}, {"width": 1280, "height": 800},
                             {"width": 1920, "height": 1080}]
TABS = ["scan", "history", "compare", "calibration", "inspect"]
RUNS = 50
COMPARED = [{"mode": "fixed", "exposure_ms": t} for t in (0.6, 0.9, 1.2, 1.5, 2.0, 3.0)] + [
    {"mode": "adaptive", "exposure_ms": 1.0}]

OVERFLOW = """() => ({scroll: document.documentElement.scrollWidth, inner: window.innerWidth,
    main: document.querySelector('main.main, .main').scrollWidth,
    mainBox: document.querySelector('main.main, .main').clientWidth,
    tables: [...document.querySelectorAll('.table-wrap')].filter(e => e.offsetParent !== null)
        .map(e => [e.firstElementChild.id, e.scrollWidth, e.clientWidth]),
    wide: [...document.querySelectorAll('body *')].filter(e => e.offsetParent !== null
        && e.getBoundingClientRect().right > window.innerWidth + 0.5).slice(0, 5)
        .map(e => e.tagName + (e.id ? '#' + e.id : '') + '.' + e.className
             + ' ' + Math.round(e.getBoundingClientRect().right))})"""


def all_ended(ws: Workstation, ids: list[str], timeout_s: float) -> None:
    runs = ws.until(f"/api/scans?limit={len(ids) + 10}",
                    lambda b: all(r["status"] in FINAL for r in b["data"] if r["id"] in ids)
                    and {r["id"] for r in b["data"]} >= set(ids), timeout_s=timeout_s)["data"]
    status = {r["id"]: r["status"] for r in runs}
    assert all(status[i] == "finished" for i in ids), status


@pytest.fixture(scope="module")
def runs(workstation: Workstation) -> list[str]:
    """50 runs, the first 7 of them (oldest) to compare; their ids, oldest first."""
    bodies = [{"part": PART, **RANGE, **c, "label": f"c{k}"} for k, c in enumerate(COMPARED)]
    bodies += [{"part": PART, **RANGE, "mode": "fixed", "exposure_ms": 1.0}] * (RUNS - len(bodies))
    ids = [workstation.post("/api/scans", b)["id"] for b in bodies]
    all_ended(workstation, ids, timeout_s=300)
    return ids


def overflow(page: Any) -> dict[str, Any]:
    got: dict[str, Any] = page.evaluate(OVERFLOW)
    return got


def compare_seven(page: Any, ids: list[str]) -> None:
    """Tick the 7 runs in History and press Compare selected: the compare view shows 7."""
    page.click("#tab-history")
    page.wait_for_function("n => document.querySelectorAll('#history tbody tr[data-scan-id]')"
                           ".length >= n", arg=RUNS)
    for scan_id in ids:
        page.locator(f'#history tr[data-scan-id="{scan_id}"] td.sel input').check()
    page.click("#compare-selected")
    page.wait_for_function("() => document.getElementById('compare-view').dataset.runs === '7'")


def test_no_tab_overflows_at_three_sizes(workstation: Workstation, browser: Browser,
                                         runs: list[str], artifacts: Path) -> None:
    page = browser.page
    page.set_viewport_size(SIZES[1])
    page.goto(f"{workstation.base_url}/")
    compare_seven(page, runs[:7])
    seen: dict[str, dict[str, Any]] = {}
    for size in SIZES:
        page.set_viewport_size(size)
        for tab in TABS:
            page.click(f"#tab-{tab}")
            page.wait_for_function("t => !document.getElementById('view-' + t).hidden", arg=tab)
            seen[f"{size['width']}x{size['height']} {tab}"] = overflow(page)
            page.screenshot(path=str(artifacts / f"layout-{size['width']}-{tab}.png"))
            if tab == "history":
                check_history_actions(page, runs[-1])
            if tab == "compare":
                check_compare_charts(page)
            if tab == "scan":
                assert page.eval_on_selector("#preview-info", "e => e.scrollWidth <= e.clientWidth")
    print(json.dumps({k: (v["scroll"], v["inner"], v["main"], v["mainBox"], v["tables"])
                      for k, v in seen.items()}))
    wide = {k: v for k, v in seen.items()
            if v["scroll"] > v["inner"] or v["main"] > v["mainBox"]}
    assert not wide, json.dumps(wide, indent=1)
    page.set_viewport_size(SIZES[1])


def check_history_actions(page: Any, scan_id: str) -> None:
    """The newest run's download links and Delete button lie inside the table's card and
    the window, unscrolled."""
    page.eval_on_selector("#history", "t => { t.parentElement.scrollLeft = 0; }")
    card = page.locator("#view-history .table-wrap").bounding_box()
    width = page.evaluate("() => window.innerWidth")
    row = page.locator(f'#history tr[data-scan-id="{scan_id}"]')
    for what in ('a[data-file="cloud.ply"]', 'a[data-file="mesh.stl"]', 'button[data-action="delete"]'):
        box = row.locator(what).bounding_box()
        assert box is not None, what
        assert card["x"] <= box["x"] and box["x"] + box["width"] <= card["x"] + card["width"] + 0.5, (
            what, box, card)
        assert box["x"] + box["width"] <= width, (what, box, width)


DRAWN = "c.dataset.drawnWidth === String(Math.max(c.clientWidth, 10))"
"""A chart canvas ``c`` drawn at its present width (frontend/charts.js's _prepare)."""


def overlaps(a: dict[str, float], b: dict[str, float]) -> bool:
    return a["x0"] < b["x1"] and b["x0"] < a["x1"] and a["y0"] < b["y1"] and b["y0"] < a["y1"]


def check_compare_charts(page: Any) -> None:
    """7 runs: the ASW legend names all 7; each bar chart's names and values are whole
    (no "…") and none overlaps another."""
    # Each chart redraws on its next animation frame after a resize: read once it has
    # been drawn at the window's size (data-drawn-width, frontend/charts.js).
    page.wait_for_function(f"() => {{ const c = document.getElementById('compare-asw-chart');"
                           f" return c.dataset.legend === '7' && {DRAWN}; }}")
    for bar in ("reff", "rin", "points", "holes", "rmse"):
        page.wait_for_function(f"id => {{ const c = document.getElementById(id);"
                               f" return (JSON.parse(c.dataset.labels || '[]')).length === 14"
                               f" && {DRAWN}; }}", arg=f"bar-{bar}")
        labels = json.loads(page.eval_on_selector(f"#bar-{bar}", "c => c.dataset.labels"))
        width = page.eval_on_selector(f"#bar-{bar}", "c => c.clientWidth")
        for k, a in enumerate(labels):
            assert not a["text"].endswith("…"), (bar, a)
            assert 0 <= a["x0"] and a["x1"] <= width, (bar, a, width)
            for b in labels[k + 1:]:
                assert not overlaps(a, b), (bar, a, b)
