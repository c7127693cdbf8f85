"""A turntable scan from the page (issue 25, acceptance 5): the vase's manifest puts it
on the turntable, the form asks for degrees, the run goes all the way round, and its
closed surface reaches the page's 3D view (the mesh's float32 vertices and uint32
faces over viser's websocket; the workstation's report says the surface closes)."""

from __future__ import annotations

from tests.browser.conftest import Browser, Workstation, start_from_page, viewer_received


def test_a_turn_started_from_the_page_grows_a_closed_surface_in_the_3d_view(
        browser: Browser, workstation: Workstation) -> None:
    page = browser.page
    page.goto(f"{workstation.base_url}/")
    page.click("#tab-scan")
    page.click('#part-list [data-part="vase_thread"]')
    # a mesh part: it can sit on either stage; its manifest puts it on the turntable
    assert page.locator("#stage-field").is_visible()
    assert page.locator('input[name="stage"][value="turntable"]').is_checked()
    assert page.locator("#turntable-fields").is_visible()
    assert not page.locator("#linear-step-row").is_visible()
    assert page.locator("#step-deg").input_value() == "1.8"
    # a wrong angle is said beside the form, nothing is started
    page.fill("#step-deg", "0")
    page.click("#start")
    assert "Step" in page.locator("#setup-error").inner_text()
    page.fill("#step-deg", "7.2")
    page.click('label:has(input[name="mode"][value="fixed"])')
    page.fill("#exposure-ms", "2")
    before = browser.viser_bytes[0]
    scan_id = start_from_page(page)
    page.wait_for_function(
        "() => document.getElementById('run-status').dataset.status === 'finished'",
        timeout=180_000)
    scan = workstation.get(f"/api/scans/{scan_id}")
    m = scan["metrics"]
    assert scan["config"]["stage"] == "turntable" and scan["config"]["step_deg"] == 7.2
    assert m["motion"] == "rotary" and scan["frames"] == 50
    assert m["closed"] is True and m["joined_share"] == 1.0
    # the cloud and then the surface (vertices and faces) reach the 3D client
    want = 12 * scan["points"] + 12 * m["mesh_faces"]
    viewer_received(browser, before + want, timeout_s=90)
    assert [e for e in browser.errors if "Failed to load resource" not in e] == []
