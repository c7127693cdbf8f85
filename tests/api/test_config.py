"""``GET /api/config``: the defaults and limits the UI fills its forms with, each from
the constant the API validates with; ``GET /api/schema/messages``."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any, get_args

import pytest
from fastapi.testclient import TestClient
from tests.api.conftest import SHORT, start, wait_status

from stripescan.control import CONTROLLERS, DEFAULT_BAND_PX, DEFAULT_TARGET_PX, ControlConfig
from stripescan.devices import rig_kinds
from stripescan.imageio import read_stripe_image
from stripescan.parts import load_part
from stripescan.recording.records import AswMethod
from stripescan.scan import ScanConfig
from stripescan.settings import Settings
from stripescan.sim import SimulatedRig
from stripescan.sim.sensor import SensorModel
from stripescan.stripe import THETA_G, THETA_W_PX

DATA = Path(__file__).resolve().parents[1] / "data"


def test_config_is_the_constants_the_api_checks_with(client: TestClient) -> None:
    r = client.get("/api/config")
    assert r.status_code == 200
    body = r.json()
    assert set(body) == {"defaults", "limits", "controllers", "asw_methods", "compare_runs",
                         "materials", "rig_kinds", "theta_g", "theta_w_px", "sensor",
                         "presets"}
    defaults, limits = body["defaults"], body["limits"]
    assert defaults == {
        "band_px": list(DEFAULT_BAND_PX), "target_px": DEFAULT_TARGET_PX,
        "exposure_ms": ScanConfig.exposure_ms, "controller": ScanConfig.controller,
        "asw_method": ScanConfig.asw_method, "interval": ScanConfig.interval,
        "out_of_band": "retake", "retakes": 3,  # an operator's scan leaves no hole
    }
    assert defaults["band_px"] == [8.0, 12.0] and defaults["target_px"] == 10.0  # the paper's
    assert limits["exposure_ms"] == list(SensorModel().exposure_limits_ms)
    assert limits["band_px"] == [ControlConfig().prior_offset_px, THETA_W_PX]
    assert limits["step_mm"] == [0.02, 5.0] and limits["speed_mm_s"] == [0.5, 100.0]
    assert limits["label_chars"] == 80
    assert body["controllers"] == list(CONTROLLERS)
    assert body["asw_methods"] == list(get_args(AswMethod))
    # every label POST /api/compare takes, and it takes each (422 for another, test_compare)
    assert body["compare_runs"] == ["Ta", "Tb", "best_fixed", "fixed_oracle", "intensity",
                                    "adaptive", "adaptive_secant", "multi_exposure",
                                    "clip_share", "well_exposed"]
    assert (body["theta_g"], body["theta_w_px"]) == (THETA_G, THETA_W_PX)
    # no active calibration: the simulated sensor (live R_eff and the preview axes use it)
    sensor = SensorModel()
    assert body["sensor"] == {"width_px": sensor.width, "height_px": sensor.height,
                              "laser_channel": "gray",
                              "exposure_ms": list(sensor.exposure_limits_ms), "source": "default"}
    # the rig kinds: each one the settings take and the factory builds, no other
    assert body["rig_kinds"] and set(body["rig_kinds"]) <= set(rig_kinds())
    for kind in body["rig_kinds"]:
        assert Settings(rig=kind, calibration_path="c.json", replay_dir=".").rig == kind
    with pytest.raises(ValueError, match="rig"):
        Settings(rig="nope")
    # the presets an own part may name (POST /api/parts), as docs/parts.md lists them
    assert body["materials"] == ["aluminum", "black_plastic", "brown_resin", "matt_ceramic",
                                 "pink_resin", "stainless", "white_plastic"]


def _refused_field(r: Any) -> str:
    """The field a 422 names: the request model's (``errors``) or the service's (its
    message starts with the field)."""
    body = r.json()
    if "errors" in body:
        return str(body["errors"][0]["loc"][-1])
    return str(body["detail"].split(":", 1)[0])


def test_the_limits_are_the_ones_scan_requests_are_held_to(client: TestClient) -> None:
    """Each limit the config names is where ScanCreate starts to refuse (422)."""
    limits = client.get("/api/config").json()["limits"]
    base = {"part": "plate_matt_ceramic"}
    for field, (lo, hi) in [("exposure_ms", limits["exposure_ms"]),
                            ("step_mm", limits["step_mm"]),
                            ("speed_mm_s", limits["speed_mm_s"])]:
        for bad in (lo * 0.99, hi * 1.01):
            r = client.post("/api/scans", json={**base, field: bad})
            assert r.status_code == 422 and _refused_field(r) == field, r.text
    band_lo, band_hi = limits["band_px"]
    for band in ([band_lo, 10.5], [9.5, band_hi]):
        r = client.post("/api/scans", json={**base, "band_px": band, "target_px": 10.0})
        assert r.status_code == 422 and _refused_field(r) == "band_px", r.text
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
    assert set(mapping) == {"state", "frame", "frames", "preview", "end",  # /ws/scans/{id}
                            "runs", "run", "run_deleted"}  # /ws/runs
    for kind, ref in mapping.items():
        model = schema["$defs"][ref.rsplit("/", 1)[-1]]
        assert model["properties"]["type"]["const"] == kind


def _store_calibration(data_dir: Path, data: dict[str, Any]) -> str:
    """A calibration folder as the workstation keeps one (service/calibrations.py), with
    the laser plane a measured calibration.json has in the camera frame."""
    from stripescan.service.calibrations import CALIBRATIONS_DIR
    from stripescan.store import new_run_id

    cal_id = new_run_id()
    folder = data_dir / CALIBRATIONS_DIR / cal_id
    folder.mkdir(parents=True)
    measured = {"laser_plane_camera": {"normal": [0.0, 0.0, 1.0], "d_mm": 100.0},
                "rms_px": 0.2, "views_used": 0, "per_view": [], "created": "2026-12-24T00:00:00Z"}
    (folder / "calibration.json").write_text(json.dumps({**data, **measured}))
    (folder / "views.json").write_text(json.dumps({"source": "upload", "views": []}))
    return cal_id


def test_the_sensor_follows_the_active_calibrations_profile(client: TestClient,
                                                            data_dir: Path) -> None:
    """A real camera's calibration with the profile measured from its frames: /api/config
    gives that camera's size (the frame's, as OpenCV decodes it) and the profile's
    thresholds; without a profile, the calibration's size and the default thresholds."""
    import cv2

    from stripescan.scan.sensorprofile import profile_from_frames

    frame = DATA / "real_stripes" / "fabscan_1_1_000.jpg"
    height, width = cv2.imread(str(frame)).shape[:2]
    profile = profile_from_frames([read_stripe_image(frame, channel="red")], channel="red")
    base = replace(SimulatedRig(load_part("plate_matt_ceramic")).calibration, width=width,
                   height=height, cx=width / 2, cy=height / 2)
    with_profile = _store_calibration(
        data_dir, replace(base, sensor_profile=profile).to_dict())
    without = _store_calibration(data_dir, base.to_dict())
    assert client.post(f"/api/calibrations/{with_profile}/activate").status_code == 200
    body = client.get("/api/config").json()
    assert body["sensor"] == {"width_px": width, "height_px": height, "laser_channel": "red",
                              "exposure_ms": [0.05, 50.0],
                              "source": f"calibration {with_profile}"}
    assert (body["theta_g"], body["theta_w_px"]) == (profile.theta_g_dn, profile.theta_w_px)
    assert body["theta_w_px"] > 30  # this camera's stripes are wider than the BPNN's window
    assert client.post(f"/api/calibrations/{without}/activate").status_code == 200
    body = client.get("/api/config").json()
    assert (body["sensor"]["width_px"], body["sensor"]["height_px"]) == (width, height)
    assert (body["theta_g"], body["theta_w_px"]) == (THETA_G, THETA_W_PX)
    assert client.post("/api/calibrations/rig/activate").status_code == 200
    assert client.get("/api/config").json()["sensor"]["source"] == "default"


def test_the_band_is_held_to_the_active_profiles_theta_w(client: TestClient,
                                                         data_dir: Path) -> None:
    """A FabScanPi camera's profile (theta_w > 30 px): a band up to 28 px is taken, one
    past its theta_w refused naming it; with the default sensor, 25 px again."""
    from stripescan.scan.sensorprofile import profile_from_frames

    frame = DATA / "real_stripes" / "fabscan_1_1_000.jpg"
    profile = profile_from_frames([read_stripe_image(frame, channel="red")], channel="red")
    assert profile.theta_w_px > 30
    base = SimulatedRig(load_part("plate_matt_ceramic")).calibration
    cal_id = _store_calibration(data_dir, replace(base, sensor_profile=profile).to_dict())
    assert client.post(f"/api/calibrations/{cal_id}/activate").status_code == 200
    body = client.get("/api/config").json()
    assert body["limits"]["band_px"] == [ControlConfig().prior_offset_px, profile.theta_w_px]
    assert body["theta_w_px"] == profile.theta_w_px
    scan = {"part": "plate_matt_ceramic", "mode": "fixed", "band_px": [20.0, 28.0],
            "target_px": 24.0, "step_mm": 5.0}
    r = client.post("/api/scans", json=scan)
    assert r.status_code == 202, r.text
    assert client.post(f"/api/scans/{r.json()['id']}/abort").status_code in (200, 202, 409)
    too_wide = {**scan, "band_px": [20.0, profile.theta_w_px + 1.0]}
    r = client.post("/api/scans", json=too_wide)
    assert r.status_code == 422 and _refused_field(r) == "band_px", r.text
    assert f"theta_w = {profile.theta_w_px:g} px" in r.json()["detail"]
    assert f"calibration {cal_id}" in r.json()["detail"]
    assert client.post("/api/calibrations/rig/activate").status_code == 200
    assert client.get("/api/config").json()["limits"]["band_px"][1] == THETA_W_PX
    r = client.post("/api/scans", json=scan)
    assert r.status_code == 422 and "theta_w = 25 px" in r.json()["detail"], r.text


def test_a_scan_naming_no_band_takes_the_sensor_profiles(client: TestClient,
                                                        data_dir: Path) -> None:
    """Issue 23, the sensor's own band: with a calibration whose profile was measured on
    a FabScanPi camera's frames, /api/config's defaults and a scan that names no band
    take that profile's favourite width and band; a scan naming the paper's [8, 12] and
    10 px keeps them; a set point outside the profile's band is refused naming it."""
    from stripescan.scan.sensorprofile import profile_from_frames

    frame = DATA / "real_stripes" / "fabscan_1_1_000.jpg"
    measured = profile_from_frames([read_stripe_image(frame, channel="red")], channel="red")
    profile = replace(measured, favourite_px=14.0, band_px=(11.2, 16.8))
    base = SimulatedRig(load_part("plate_matt_ceramic")).calibration
    cal_id = _store_calibration(data_dir, replace(base, sensor_profile=profile).to_dict())
    paper = {"part": "plate_matt_ceramic", "mode": "fixed", "step_mm": 5.0}
    # the default sensor first: the paper's
    assert client.get("/api/config").json()["defaults"]["band_px"] == [8.0, 12.0]
    assert client.post(f"/api/calibrations/{cal_id}/activate").status_code == 200
    defaults = client.get("/api/config").json()["defaults"]
    assert (defaults["target_px"], defaults["band_px"]) == (14.0, [11.2, 16.8])
    ids = []
    for body in (paper, {**paper, "band_px": [8.0, 12.0], "target_px": 10.0}):
        r = client.post("/api/scans", json=body)
        assert r.status_code == 202, r.text
        ids.append(r.json()["id"])
    configs = [client.get(f"/api/scans/{i}").json()["config"] for i in ids]
    assert (configs[0]["target_px"], configs[0]["band_px"]) == (14.0, [11.2, 16.8])
    assert (configs[1]["target_px"], configs[1]["band_px"]) == (10.0, [8.0, 12.0])
    for i in ids:
        assert client.post(f"/api/scans/{i}/abort").status_code in (200, 202, 409)
    r = client.post("/api/scans", json={**paper, "target_px": 10.0})
    assert r.status_code == 422 and _refused_field(r) == "target_px", r.text
    assert "[11.2, 16.8] (the sensor profile's" in r.json()["detail"]


def test_the_exposure_is_held_to_the_queues_rig(client: TestClient) -> None:
    """Once a run has opened the rig, its description's exposure range is the limit:
    the simulated camera's after a scan; a camera with another range (its description
    replaced) moves /api/config's limits and the refusals with it."""
    manager = client.app.state.manager  # type: ignore[attr-defined]
    assert manager.queue.last_rig is None
    scan = start(client, SHORT)
    wait_status(client, scan["id"])
    described = manager.queue.last_rig
    assert described is not None and described.kind == "simulated"
    assert described.exposure_limits_ms == SensorModel().exposure_limits_ms
    manager.queue.last_rig = replace(described, exposure_limits_ms=(1.0, 5.0))
    assert client.get("/api/config").json()["limits"]["exposure_ms"] == [1.0, 5.0]
    for bad in (0.99, 5.01):
        r = client.post("/api/scans", json={"part": "plate_matt_ceramic", "exposure_ms": bad})
        assert r.status_code == 422 and _refused_field(r) == "exposure_ms", r.text
        assert "[1, 5] ms" in r.json()["detail"] and "rig simulated" in r.json()["detail"]
    r = client.post("/api/scans", json={"part": "plate_matt_ceramic", "exposure_ms": 60.0,
                                        "mode": "fixed", "step_mm": 5.0})
    assert r.status_code == 422, r.text  # past the simulated camera's 50 ms, within pydantic's
