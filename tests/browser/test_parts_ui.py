"""Own parts and recipes in the operator UI (issue 15, point 8), Debian's chromium against
the real workstation (``serve --fast``): an STL uploaded from the page is scanned from
the page; a recipe saved from the form is loaded after a reload; the form itself
survives a reload. The STL is a frustum written with ``struct`` (tests/api/test_own_parts).
"""

from __future__ import annotations

import urllib.request
from pathlib import Path
from typing import Any

import pytest
from tests.api.test_own_parts import H_MM, binary_stl, frustum
from tests.browser.conftest import Browser, Workstation, start_from_page

pytestmark = [pytest.mark.browser, pytest.mark.timeout(180)]

PART = "frustum_ui"


def _stub_viewer(route: Any) -> None:
    route.fulfill(status=200, content_type="text/html",
                  body="<!doctype html><title>3D view left out</title>")


def _open(browser: Browser, workstation: Workstation) -> Any:
    page = browser.page
    if not page.url.startswith(workstation.base_url):
        # The 3D view is left out: rendered in software on a loaded test machine it held
        # clicks for 20-25 s (issue 15 point 1, not this piece), and these tests are about
        # the part and setup panels.
        page.route("**/viewer/**", _stub_viewer)
        page.goto(f"{workstation.base_url}/")
    page.wait_for_selector('#part-list [data-part="sphere"]')
    return page


def _mode(page: Any, mode: str) -> None:
    """Choose an exposure mode: its label is what the operator clicks (a segmented control)."""
    page.click(f'.segmented label:has(input[name="mode"][value="{mode}"])')
    assert page.is_checked(f'input[name="mode"][value="{mode}"]')


def _advanced(page: Any) -> None:
    if not page.locator("details.advanced").evaluate("d => d.open"):
        page.click("details.advanced summary")


def test_an_uploaded_stl_is_scanned_from_the_page(workstation: Workstation, browser: Browser,
                                                  artifacts: Path) -> None:
    page = _open(browser, workstation)
    page.click("#part-upload summary")
    page.set_input_files("#part-file", {"name": "frustum.stl", "mimeType": "model/stl",
                                        "buffer": binary_stl(frustum())})
    page.fill("#part-new-name", PART)
    page.select_option("#part-material-preset", "pink_resin")
    page.fill("#part-pitch", "0,5")  # a decimal comma is a decimal point here
    page.click("#part-upload-btn")
    page.wait_for_selector(f'#part-list [data-part="{PART}"][aria-selected="true"]')
    page.wait_for_function(
        f"() => document.getElementById('part-upload-status').textContent === 'added {PART}'")
    assert page.locator("#part-material").inner_text() == "pink resin"
    assert page.locator("#part-size").inner_text() == f"60 × 40 mm, {H_MM:.1f} mm high"
    assert page.locator("#part-delete").is_visible()  # an own part: deletable
    listed = {p["name"]: p for p in workstation.get("/api/parts")["data"]}
    assert listed[PART]["user"] is True and listed["sphere"]["user"] is False
    page.click('[data-part="sphere"]')
    assert not page.locator("#part-delete").is_visible()
    page.click(f'[data-part="{PART}"]')

    # Issue 23, acceptance 2: scanned adaptive with the defaults at 0.5 mm over the
    # issue's 61 profiles, the part has no hole (71-92 % when out-of-band frames were
    # dropped): out-of-band profiles are taken again.
    _mode(page, "adaptive")
    page.fill("#step-mm", "0.5")
    _advanced(page)
    page.fill("#start-mm", "5")
    page.fill("#stop-mm", "35")
    assert page.input_value("#out-of-band") == "retake"  # the default
    start_from_page(page)
    scan_id = page.evaluate("window.stripescan.live.scanId")
    page.wait_for_function(
        "() => document.getElementById('run-status').dataset.status === 'finished'",
        timeout=120_000)
    scan = workstation.get(f"/api/scans/{scan_id}")
    m = scan["metrics"]
    assert scan["part"] == PART and scan["points"] > 10000
    assert m["coverage"] >= 0.98 and m["holes"] == 0, m
    assert scan["config"]["out_of_band"] == "retake"
    retaken, kept = m["out_of_band"]["retaken_frames"], m["out_of_band"]["kept_frames"]
    assert scan["frames"] == 61 + retaken
    page.wait_for_function(
        "t => document.getElementById('m-retaken').textContent === t",
        arg=f"{retaken} / {kept}")
    assert m["truth_rmse_mm"] < 0.05  # judged against its own heights
    page.screenshot(path=str(artifacts / "parts-own-part-scanned.png"))


def test_a_recipe_round_trips_and_the_form_survives_a_reload(
        workstation: Workstation, browser: Browser, artifacts: Path) -> None:
    page = _open(browser, workstation)
    page.click('[data-part="sphere"]')
    page.wait_for_function("() => document.getElementById('recipe-select').options.length >= 1")
    _mode(page, "fixed")
    page.fill("#exposure-ms", "3.5")
    page.select_option("#asw-method", "gf")
    page.fill("#label", "recipe run")
    _advanced(page)
    page.fill("#start-mm", "21")
    page.fill("#stop-mm", "29")
    page.fill("#band-lo", "7.5")
    page.check("#keep-frames")
    page.fill("#recipe-name", "fine fixed")
    page.click("#recipe-save")
    page.wait_for_function(
        "() => document.getElementById('recipe-status').textContent === 'saved “fine fixed”'")
    saved = workstation.get("/api/recipes?part=sphere")["data"]
    assert [r["name"] for r in saved] == ["fine fixed"]
    setup = saved[0]["setup"]
    assert (setup["mode"], setup["exposure_ms"], setup["asw_method"]) == ("fixed", 3.5, "gf")
    assert (setup["start_mm"], setup["stop_mm"], setup["band_px"][0]) == (21.0, 29.0, 7.5)
    assert setup["keep_frames"] is True and setup["label"] == "recipe run"

    # The form as it stood survives a reload of the page.
    page.fill("#exposure-ms", "4.25")
    page.reload()
    page.wait_for_selector('#part-list [data-part="sphere"][aria-selected="true"]')
    page.wait_for_function("() => document.getElementById('exposure-ms').value === '4.25'")
    assert page.is_checked('input[name="mode"][value="fixed"]')
    assert page.input_value("#start-mm") == "21" and page.input_value("#label") == "recipe run"

    # Change it, then load the recipe: the form holds the recipe's values again.
    _mode(page, "adaptive")
    page.fill("#exposure-ms", "1")
    page.fill("#label", "")
    page.wait_for_function(
        "() => [...document.getElementById('recipe-select').options].some(o => o.text === 'fine fixed')")
    page.select_option("#recipe-select", label="fine fixed")
    assert page.is_checked('input[name="mode"][value="fixed"]')
    assert page.input_value("#exposure-ms") == "3.5"
    assert page.input_value("#asw-method") == "gf"
    assert page.input_value("#label") == "recipe run"
    assert page.input_value("#start-mm") == "21" and page.input_value("#stop-mm") == "29"
    assert page.input_value("#band-lo") == "7.5" and page.is_checked("#keep-frames")
    # What the form would send is the recipe's setup.
    body = page.evaluate("() => window.stripescan.setup.read()")
    for key in ("part", "mode", "exposure_ms", "asw_method", "start_mm", "stop_mm", "band_px",
                "target_px", "keep_frames", "label"):
        assert body[key] == setup[key], key
    page.screenshot(path=str(artifacts / "parts-recipe-loaded.png"))
    page.click("#recipe-delete")
    page.wait_for_function(
        "() => document.getElementById('recipe-status').textContent === 'deleted “fine fixed”'")
    assert workstation.get("/api/recipes?part=sphere")["count"] == 0


def _save_recipe(page: Any, name: str) -> None:
    page.fill("#recipe-name", name)
    page.click("#recipe-save")
    page.wait_for_function(
        "n => document.getElementById('recipe-status').textContent === `saved “${n}”`", arg=name)


def _load_recipe(page: Any, name: str) -> None:
    page.wait_for_function(
        "n => [...document.getElementById('recipe-select').options].some(o => o.text === n)",
        arg=name)
    page.select_option("#recipe-select", label=name)


def test_a_turntable_recipe_puts_the_part_back_on_the_turntable(
        workstation: Workstation, browser: Browser) -> None:
    """A recipe saved with the vase on the turntable loads the stage and the degrees back,
    and the kept form survives a reload with them; a linear recipe of the same part puts it
    back on the linear stage (before: the stage and the degrees were neither saved in the
    form nor restored, so a loaded turn recipe scanned the part on whatever stage the form
    showed)."""
    page = _open(browser, workstation)
    page.click('[data-part="vase_thread"]')
    page.wait_for_function("() => document.getElementById('recipe-select').options.length >= 1")
    assert page.is_checked('input[name="stage"][value="turntable"]')  # its manifest's stage
    _mode(page, "fixed")
    page.fill("#exposure-ms", "2.5")
    page.fill("#step-deg", "3.6")
    page.fill("#start-deg", "10")
    page.fill("#stop-deg", "190")
    _save_recipe(page, "half turn")
    turn = workstation.get("/api/recipes?part=vase_thread")["data"][0]["setup"]
    assert (turn["stage"], turn["step_deg"], turn["start_deg"], turn["stop_deg"]) == (
        "turntable", 3.6, 10.0, 190.0)

    # the part moved to the linear stage and saved as a second recipe
    page.click('label:has(input[name="stage"][value="linear"])')
    page.fill("#step-mm", "0.75")
    _save_recipe(page, "linear top")

    # the form, changed (other degrees, back on the linear stage), then the turn recipe
    # loaded: stage and degrees are the recipe's
    page.click('label:has(input[name="stage"][value="turntable"])')
    page.fill("#step-deg", "9")
    page.fill("#start-deg", "")
    page.click('label:has(input[name="stage"][value="linear"])')
    _load_recipe(page, "half turn")
    assert page.is_checked('input[name="stage"][value="turntable"]')
    assert page.locator("#turntable-fields").is_visible()
    body = page.evaluate("() => window.stripescan.setup.read()")
    for key in ("stage", "step_deg", "start_deg", "stop_deg", "mode", "exposure_ms"):
        assert body[key] == turn[key], key
    # the profile step of the linear stage kept its own value (a turn has none)
    assert page.input_value("#step-mm") == "0.75"

    # the kept form survives a reload on the turntable
    page.reload()
    page.wait_for_selector('#part-list [data-part="vase_thread"][aria-selected="true"]')
    page.wait_for_function("() => document.getElementById('step-deg').value === '3.6'")
    assert page.is_checked('input[name="stage"][value="turntable"]')
    assert page.input_value("#start-deg") == "10" and page.input_value("#stop-deg") == "190"

    # the linear recipe puts it back on the linear stage
    _load_recipe(page, "linear top")
    assert page.is_checked('input[name="stage"][value="linear"]')
    body = page.evaluate("() => window.stripescan.setup.read()")
    assert body["stage"] == "linear" and body["step_mm"] == 0.75
    for r in workstation.get("/api/recipes?part=vase_thread")["data"]:
        req = urllib.request.Request(f"{workstation.base_url}/api/recipes/{r['id']}",
                                     method="DELETE")
        with urllib.request.urlopen(req, timeout=10) as resp:
            assert resp.status == 204
    assert workstation.get("/api/recipes?part=vase_thread")["count"] == 0


def test_no_script_errors(browser: Browser) -> None:
    assert browser.errors == []
