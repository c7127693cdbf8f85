"""``GET /api/config``: the defaults and limits the UI fills its forms with, each from
the constant the API validates with; ``GET /api/schema/messages``."""

from __future__ import annotations

from typing import get_args

from fastapi.testclient import TestClient

from stripescan.control import CONTROLLERS, DEFAULT_BAND_PX, DEFAULT_TARGET_PX, ControlConfig
from stripescan.hardware.sensor import SensorModel
from stripescan.scan import ScanConfig
from stripescan.scan.records import AswMethod
from stripescan.stripe import THETA_G, THETA_W_PX


def test_config_is_the_constants_the_api_checks_with(client: TestClient) -> None:
    r = client.get("/api/config")
    assert r.status_code == 200
    body = r.json()
    assert set(body) == {"defaults", "limits", "controllers", "asw_methods", "compare_runs",
                         "materials", "theta_g", "theta_w_px"}
    defaults, limits = body["defaults"], body["limits"]
    assert defaults == {
        "band_px": list(DEFAULT_BAND_PX), "target_px": DEFAULT_TARGET_PX,
        "exposure_ms": ScanConfig.exposure_ms, "controller": ScanConfig.controller,
        "asw_method": ScanConfig.asw_method, "interval": ScanConfig.interval,
    }
    assert defaults["band_px"] == [8.0, 12.0] and defaults["target_px"] == 10.0  # the paper's
    assert limits["exposure_ms"] == list(SensorModel().exposure_limits_ms)
    assert limits["band_px"] == [ControlConfig().prior_offset_px, THETA_W_PX]
    assert limits["step_mm"] == [0.02, 5.0] and limits["speed_mm_s"] == [0.5, 100.0]
    assert limits["label_chars"] == 80
    assert body["controllers"] == list(CONTROLLERS)
    assert body["asw_methods"] == list(get_args(AswMethod))
    # every label POST /api/compare takes, and it takes each (422 for another, test_compare)
    assert body["compare_runs"] == ["Ta", "Tb", "best_fixed", "intensity", "adaptive",
                                    "adaptive_secant", "multi_exposure"]
    assert (body["theta_g"], body["theta_w_px"]) == (THETA_G, THETA_W_PX)
    # the presets an own part may name (POST /api/parts), as docs/parts.md lists them
    assert body["materials"] == ["aluminum", "black_plastic", "brown_resin", "matt_ceramic",
                                 "pink_resin", "stainless", "white_plastic"]


def test_the_limits_are_the_ones_scan_requests_are_held_to(client: TestClient) -> None:
    """Each limit the config names is where ScanCreate starts to refuse (422)."""
    limits = client.get("/api/config").json()["limits"]
    base = {"part": "plate_matt_ceramic"}
    for field, (lo, hi) in [("exposure_ms", limits["exposure_ms"]),
                            ("step_mm", limits["step_mm"]),
                            ("speed_mm_s", limits["speed_mm_s"])]:
        for bad in (lo * 0.99, hi * 1.01):
            r = client.post("/api/scans", json={**base, field: bad})
            assert r.status_code == 422 and r.json()["errors"][0]["loc"][-1] == field, r.text
    band_lo, band_hi = limits["band_px"]
    for band in ([band_lo, 10.5], [9.5, band_hi]):
        r = client.post("/api/scans", json={**base, "band_px": band, "target_px": 10.0})
        assert r.status_code == 422 and r.json()["errors"][0]["loc"][-1] == "band_px", r.text
    r = client.post("/api/scans", json={**base, "label": "x" * (limits["label_chars"] + 1)})
    assert r.status_code == 422 and r.json()["errors"][0]["loc"][-1] == "label", r.text


def test_config_is_in_the_openapi_schema(client: TestClient) -> None:
    spec = client.get("/openapi.json").json()
    ref = spec["paths"]["/api/config"]["get"]["responses"]["200"]["content"][
        "application/json"]["schema"]["$ref"]
    assert ref == "#/components/schemas/ConfigPublic"
    assert set(spec["components"]["schemas"]["ConfigPublic"]["properties"]) == set(
        client.get("/api/config").json())


def test_messages_schema_names_every_websocket_message(client: TestClient) -> None:
    r = client.get("/api/schema/messages")
    assert r.status_code == 200
    schema = r.json()
    mapping = schema["discriminator"]["mapping"]
    assert set(mapping) == {"state", "frame", "frames", "preview", "end"}
    for kind, ref in mapping.items():
        model = schema["$defs"][ref.rsplit("/", 1)[-1]]
        assert model["properties"]["type"]["const"] == kind
