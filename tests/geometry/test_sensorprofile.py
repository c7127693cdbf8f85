"""The sensor profile as calibration.json stores it: round trips, the default, bad input."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from stripescan.control import DEFAULT_BAND_PX, DEFAULT_TARGET_PX, ControlConfig
from stripescan.geometry import DEFAULT_PROFILE, Calibration, SensorProfile
from stripescan.parts import load_part
from stripescan.sim import SimulatedRig
from stripescan.sim.sensor import SensorModel
from stripescan.stripe import THETA_G, THETA_W_PX
from stripescan.stripe.profiles import N_WINDOW

MEASURED = SensorProfile(width_px=1640, height_px=1232, laser_channel="red", dark_dn=1.0,
                         noise_dn=3.4, theta_g_dn=70.7, widths_px=(23.0, 51.6, 120.0),
                         theta_w_px=120.0, width_window_px=149, favourite_px=34.1,
                         band_px=(27.3, 40.9), exposure_limits_ms=(0.1, 20.0),
                         source="images: 6 files")


def test_the_default_is_todays_constants() -> None:
    """geometry imports nothing of stripe, control or sim: its literals must be theirs."""
    sensor = SensorModel()
    p = DEFAULT_PROFILE
    assert (p.width_px, p.height_px) == (sensor.width, sensor.height)
    assert p.exposure_limits_ms == sensor.exposure_limits_ms
    assert (p.theta_g_dn, p.theta_w_px, p.width_window_px) == (THETA_G, THETA_W_PX, N_WINDOW)
    assert (p.favourite_px, p.band_px) == (DEFAULT_TARGET_PX, DEFAULT_BAND_PX)
    # gray + (clamp - dark) grows in proportion to the exposure: the controllers' default
    assert p.offset_dn == sensor.black_clamp_dn - sensor.black_level_dn == ControlConfig().offset_dn
    assert p.dark_dn == sensor.black_level_dn == ControlConfig().dark_dn


def test_a_profile_stored_before_the_offset_reads_as_the_simulators() -> None:
    measured = replace(MEASURED, offset_dn=-1.0)  # FabScanPi-like: no clamp, dark 1 DN
    data = measured.to_dict()
    assert SensorProfile.from_dict(data) == measured
    del data["offset_dn"]
    assert SensorProfile.from_dict(data) == replace(measured, offset_dn=37.0)


def test_a_calibration_json_round_trips_its_profile(tmp_path: Path) -> None:
    cal = replace(SimulatedRig(load_part("plate_matt_ceramic")).calibration,
                  sensor_profile=MEASURED)
    path = tmp_path / "calibration.json"
    cal.save(path)
    stored = json.loads(path.read_text())["sensor_profile"]
    assert stored["format"] == "stripescan-sensor-profile/1"
    assert stored["widths_px"] == [23.0, 51.6, 120.0] and stored["theta_w_px"] == 120.0
    back = Calibration.load(path)
    assert back == cal and back.profile == MEASURED


def test_a_calibration_without_a_profile_reads_as_the_default(tmp_path: Path) -> None:
    cal = SimulatedRig(load_part("plate_matt_ceramic")).calibration
    data = cal.to_dict()
    assert "sensor_profile" not in data
    back = Calibration.from_dict(data)
    assert back.sensor_profile is None and back.profile == DEFAULT_PROFILE
    assert Calibration.from_dict({**data, "sensor_profile": None}).profile == DEFAULT_PROFILE


@pytest.mark.parametrize(("change", "message"), [
    ({"theta_w_px": -1.0}, "need theta_w_px > 0 and an odd width_window_px >= 31"),
    ({"width_window_px": 40}, "odd width_window_px >= 31, got 120, 40"),
    ({"band_px": [40.0, 50.0]}, "need 0 < band lo < favourite < band hi, got 40 < 34.1 < 50"),
    ({"laser_channel": "infrared"}, "laser_channel must be one of red, green, blue, gray"),
    ({"theta_g_dn": 0.5}, "need 0 <= dark_dn < theta_g_dn"),
    ({"exposure_limits_ms": [5.0, 1.0]}, "need 0 < shortest < longest exposure, got 5, 1 ms"),
    ({"widths_px": [1.0, 2.0]}, "expected 3 numbers, got 2"),
    ({"theta_g_dn": "high"}, "could not convert string to float"),
    ({"colour": "red"}, "unknown key 'colour'"),
])
def test_a_bad_profile_is_refused_with_its_reason(change: dict, message: str) -> None:
    data = {**MEASURED.to_dict(), **change}
    with pytest.raises(ValueError, match="^sensor profile: ") as info:
        SensorProfile.from_dict(data)
    assert message in str(info.value)


def test_a_profile_missing_a_key_is_refused() -> None:
    data = MEASURED.to_dict()
    del data["theta_w_px"]
    with pytest.raises(ValueError, match="sensor profile: missing key 'theta_w_px'"):
        SensorProfile.from_dict(data)
