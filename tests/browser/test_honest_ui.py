"""Issue 15, points 2, 3 and 9 in Debian's chromium (``serve --fast``): a fixed run tells
one story live and at the end, a decimal comma means what it says, the parts look like
themselves, the stripe image zooms on the stripe, viser's software-rendering notice is
gone.

Expected values come from the run's frames.csv and the request the page sent, not from
the page's own numbers. Polled predicates are arrow functions (the UI's CSP forbids eval).
"""

from __future__ import annotations

import csv
import io
import itertools
import urllib.request
from typing import Any

import numpy as np
import pytest
from PIL import Image
from tests.browser.conftest import Browser, Workstation, resume_view, start_from_page, wait_until

pytestmark = [pytest.mark.browser, pytest.mark.timeout(180)]

FIXED_PART = "brown_convex"
FIXED_MM = (12.0, 24.0)  # 13 profiles at 1 mm over the convex top: ASW from ~6 to ~12 px
PLATES = ["plate_aluminum", "plate_black_plastic", "plate_brown_resin", "plate_matt_ceramic",
          "plate_pink_resin", "plate_stainless"]


def _open(browser: Browser, workstation: Workstation) -> Any:
    page = browser.page
    if not page.url.startswith(workstation.base_url):
        page.goto(f"{workstation.base_url}/")
    page.wait_for_selector(f'#part-list [data-part="{FIXED_PART}"]')
    return page


def _advanced(page: Any) -> None:
    if not page.locator("details.advanced").evaluate("d => d.open"):
        page.click("details.advanced summary")


def _frames_csv(workstation: Workstation, scan_id: str) -> list[dict[str, str]]:
    url = f"{workstation.base_url}/api/scans/{scan_id}/files/frames.csv"
    with urllib.request.urlopen(url, timeout=10) as resp:
        return list(csv.DictReader(io.StringIO(resp.read().decode())))


def _wait_finished(page: Any) -> None:
    page.wait_for_function(
        "() => document.getElementById('run-status').dataset.status === 'finished'",
        timeout=90_000)


def test_a_fixed_run_tells_the_same_story_live_and_at_the_end(
        workstation: Workstation, browser: Browser) -> None:
    page = _open(browser, workstation)
    page.click(f'[data-part="{FIXED_PART}"]')
    page.click('label:has(input[name="mode"][value="fixed"])')
    page.fill("#exposure-ms", "2")
    page.fill("#step-mm", "1")
    _advanced(page)
    page.fill("#start-mm", f"{FIXED_MM[0]:g}")
    page.fill("#stop-mm", f"{FIXED_MM[1]:g}")
    start_from_page(page)
    scan_id = page.evaluate("window.stripescan.live.scanId")
    _wait_finished(page)
    scan = workstation.get(f"/api/scans/{scan_id}")
    rows = _frames_csv(workstation, scan_id)
    lo, hi = scan["config"]["band_px"]
    # independent: the band test on frames.csv's ASW column
    in_band = [r["asw_px"] != "" and lo <= float(r["asw_px"]) <= hi for r in rows]
    n_in, n_out = in_band.count(True), in_band.count(False)
    assert n_in and n_out, "the run should have frames in and out of the band"
    live = page.evaluate("""() => { const l = window.stripescan.live;
        return {valid: l.nValid, invalid: l.nInvalid, n: l.d.index.length, marks: l.d.valid}; }""")
    # the live counts (what the page drew green and red) are frames.csv's
    assert (live["valid"], live["invalid"], live["n"]) == (n_in, n_out, len(rows))
    assert live["marks"] == in_band
    # the live R_in, the final tile and the server's metric: one number, eq. 15
    r_in = f"{n_out / len(rows):.3f}"
    assert f"{live['invalid'] / live['n']:.3f}" == r_in
    assert page.locator("#m-rin").inner_text() == r_in
    assert f"{scan['metrics']['R_in']:.3f}" == r_in
    assert page.locator("#m-valid").inner_text() == f"{n_in} / {n_out}"
    # the tooltips define the metrics by their formulas
    assert "N_inval / N_total" in page.locator("#m-rin").locator("..").get_attribute("title")
    assert "N_eff / (V_c × N_val)" in page.locator("#m-reff").locator("..").get_attribute("title")
    # the run bar echoes what the server got
    assert page.locator("#run-setup").inner_text() == "exposure 2 ms · step 1 mm · band 8–12 px"


def test_a_decimal_comma_sends_what_it_says(workstation: Workstation, browser: Browser) -> None:
    page = _open(browser, workstation)
    page.click('[data-part="plate_matt_ceramic"]')
    page.click('label:has(input[name="mode"][value="fixed"])')
    _advanced(page)
    page.fill("#start-mm", "10")
    page.fill("#stop-mm", "12")
    posts: list[str] = []
    page.on("request", lambda r: posts.append(r.url) if r.method == "POST" else None)
    # a number with both separators is refused, nothing sent
    page.fill("#exposure-ms", "1,234.5")
    page.click("#start")
    assert page.locator("#setup-error").inner_text() == (
        "Exposure: “1,234.5” has both a comma and a point: write one decimal separator, "
        "no thousands separator")
    assert posts == []
    page.fill("#exposure-ms", "0,5")
    page.fill("#step-mm", "0,5")
    page.fill("#band-lo", "8,5")
    before = page.evaluate("window.stripescan.live.scanId")
    with page.expect_request(lambda r: r.url.endswith("/api/scans") and r.method == "POST") as asked:
        page.click("#start")
    sent = asked.value.post_data_json
    assert (sent["exposure_ms"], sent["step_mm"], sent["band_px"]) == (0.5, 0.5, [8.5, 12])
    page.wait_for_function("(id) => window.stripescan.live.scanId !== id", arg=before)
    _wait_finished(page)
    assert page.locator("#run-setup").inner_text() == "exposure 0.5 ms · step 0.5 mm · band 8.5–12 px"
    page.fill("#band-lo", "8")


def _pixels(png: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.float64)


def test_the_parts_look_like_themselves(workstation: Workstation, browser: Browser) -> None:
    page = _open(browser, workstation)
    shots = {}
    for name in PLATES:
        img = page.locator(f'#part-list [data-part="{name}"] img')
        img.scroll_into_view_if_needed()
        page.wait_for_function("(el) => el.complete && el.naturalWidth > 0", arg=img.element_handle())
        shots[name] = _pixels(img.screenshot())
    rows = min(s.shape[0] for s in shots.values())
    cols = min(s.shape[1] for s in shots.values())  # the buttons differ by a sub-pixel
    for a, b in itertools.combinations(PLATES, 2):
        assert np.abs(shots[a][:rows, :cols] - shots[b][:rows, :cols]).mean() > 8.0, (a, b)
    # names are not cut: each label shows all its text (wrapped on up to three lines)
    cut = page.evaluate("""() => [...document.querySelectorAll('#part-list .part span')]
        .filter((s) => s.scrollHeight > s.clientHeight + 1 || s.scrollWidth > s.clientWidth + 1)
        .map((s) => s.textContent)""")
    assert cut == []
    # Start is not the danger button
    start, abort = (page.locator(s).evaluate("b => getComputedStyle(b).backgroundColor")
                    for s in ("#start", "#abort"))
    red, green = (int(v) for v in start.strip("rgba()").split(",")[:2])
    assert green > red, start


def test_the_stripe_preview_zooms_on_the_stripe(workstation: Workstation, browser: Browser) -> None:
    page = _open(browser, workstation)
    assert page.locator("#zoom-stripe").is_checked()
    # the page's own layout module, on a 640 x 480 preview with a stripe at rows 200-204
    rows = page.evaluate("""async () => {
        const { previewLayout } = await import('/preview_zoom.js');
        const meta = { width: 640, height: 480, centers: [[10, 200], [300, 204], [600, 202]] };
        const rows = (l) => [l.src.y, l.src.y + l.src.h, l.sy / l.sx];
        return { zoom: rows(previewLayout(meta, 600, 320, true)),
                 whole: rows(previewLayout(meta, 600, 320, false)) };
    }""")
    assert rows["whole"] == [0, 480, 1]
    lo, hi, stretch = rows["zoom"]
    assert lo <= 200 and hi >= 205 and hi - lo < 60 and 1 < stretch <= 12.001, rows


def test_the_software_webgl_notice_is_dismissed(workstation: Workstation, browser: Browser) -> None:
    page = _open(browser, workstation)
    frame = page.frame_locator("#viewer-frame")
    software = frame.locator("body").evaluate("""() => {
        const gl = document.createElement('canvas').getContext('webgl2')
            || document.createElement('canvas').getContext('webgl');
        const info = gl && gl.getExtension('WEBGL_debug_renderer_info');
        const r = info ? String(gl.getParameter(info.UNMASKED_RENDERER_WEBGL)).toLowerCase() : '';
        return ['swiftshader', 'llvmpipe', 'softpipe', 'software'].some((s) => r.includes(s));
    }""")
    if not software:
        pytest.skip("this browser renders WebGL on a GPU: viser shows no notice")
    hidden = frame.locator('[data-stripescan-hidden="software-webgl"]')
    # the watchdog may pause a view that stalls the page while it loads (software
    # WebGL on a loaded box): resumed, as the operator would, until the notice came
    wait_until(hidden.count, timeout_s=90, what="viser's software-WebGL notice", page=page,
               each=lambda: resume_view(page))
    assert not frame.get_by_text("Software WebGL rendering detected").is_visible()
