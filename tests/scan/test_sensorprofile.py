"""The sensor profile measured (``stripescan profile``, scan/sensorprofile.py): on the
simulator it gives back the paper's numbers the simulated sensor was tuned to, on real
FabScanPi frames a theta_w that lets nearly every lit column give a centre, and a
calibration's profile sets the thresholds of a scan."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from stripescan import cli
from stripescan.devices import rig_factory, with_calibration
from stripescan.geometry import SensorProfile
from stripescan.imageio import read_stripe_image
from stripescan.parts import load_part
from stripescan.recording.records import ScanConfig
from stripescan.scan import run_scan
from stripescan.scan.sensorprofile import linear_offset_of, profile_from_frames
from stripescan.sim import SimulatedRig
from stripescan.sim.sensor import SensorModel
from stripescan.stripe import extract_centers

DATA = Path(__file__).resolve().parents[1] / "data"
REAL_FRAMES = [*sorted((DATA / "real_turntable_profile").glob("*.jpg")),
               DATA / "real_stripes" / "fabscan_1_1_000.jpg",
               DATA / "real_stripes" / "fabscan_1_1_050.jpg"]
PAPER_THETA_G_DN = 70.0
PAPER_THETA_W_PX = 25.0
"""The paper's numbers (sec. 6.2), which the simulated sensor's processing uses today."""
PART = "plate_matt_ceramic"


@pytest.fixture(scope="module")
def simulated(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """``stripescan profile --rig simulated --part P`` stored into a calibration.json."""
    folder = tmp_path_factory.mktemp("profile")
    calibration = folder / "calibration.json"
    SimulatedRig(load_part(PART)).calibration.save(calibration)
    before = json.loads(calibration.read_text())
    rc = cli.main(["profile", "--rig", "simulated", "--part", PART, "--calibration",
                   str(calibration), "--out", str(folder / "profile.json")])
    assert rc == 0
    return {"before": before, "after": json.loads(calibration.read_text()),
            "out": json.loads((folder / "profile.json").read_text())}


def test_the_simulators_profile_reproduces_todays_thresholds(simulated: dict[str, Any]) -> None:
    p = SensorProfile.from_dict(simulated["out"])
    sensor = SensorModel()
    assert (p.width_px, p.height_px) == (sensor.width, sensor.height)
    assert p.exposure_limits_ms == sensor.exposure_limits_ms
    assert p.dark_dn == pytest.approx(sensor.black_level_dn, abs=0.5)  # the frames' dark level
    assert p.theta_g_dn == pytest.approx(PAPER_THETA_G_DN, rel=0.10)
    assert p.theta_w_px == pytest.approx(PAPER_THETA_W_PX, rel=0.10)
    assert p.width_window_px == 31  # the simulated stripes fit the paper's window
    # the working exposure's widths lie around the favourite width
    assert p.widths_px[0] < p.favourite_px < p.widths_px[2] * 1.05


def test_the_simulators_favourite_is_what_setpoint_measures(simulated: dict[str, Any], capsys,
                                                           paper_width) -> None:
    """Against ``stripescan setpoint`` (7.2 px on this part when this was written) and the
    paper's width computed without the package's stripe code (tests/conftest.py)."""
    p = SensorProfile.from_dict(simulated["out"])
    assert cli.main(["setpoint", "--part", PART, "--json"]) == 0
    setpoint = json.loads(capsys.readouterr().out)
    assert p.favourite_px == pytest.approx(setpoint["favourite_px"], rel=0.10)
    assert p.favourite_px == pytest.approx(paper_width(PART, 50.0), rel=0.10)
    lo, hi = setpoint["band_px"]
    assert p.band_px[0] == pytest.approx(lo, rel=0.10) and p.band_px[1] == pytest.approx(hi, rel=0.10)


def test_the_profile_is_stored_into_the_calibration_and_nothing_else_moves(
        simulated: dict[str, Any]) -> None:
    before, after = simulated["before"], simulated["after"]
    assert {k: v for k, v in after.items() if k != "sensor_profile"} == before
    assert after["sensor_profile"] == simulated["out"]


def _lit_columns(image: np.ndarray, theta_g: float) -> np.ndarray:
    """Columns whose maximum stands ``theta_g`` above their median (numpy only)."""
    column_max = image.max(axis=0).astype(np.float64)
    return np.flatnonzero(column_max - np.median(image, axis=0) >= theta_g)


def _coverage(image: np.ndarray, theta_g: float, theta_w: float) -> float:
    lit = _lit_columns(image, theta_g)
    centres = extract_centers(image, theta_g=theta_g, theta_w=theta_w)
    return float(np.isin(lit, centres.columns).mean())


def test_on_real_frames_nearly_every_lit_column_gives_a_centre() -> None:
    """FabScanPi frames (a red stripe with a wide glow): with the paper's 25 px, 5 to 61 %
    of their lit columns give a centre; with the profile measured from them, >= 90 %."""
    images = [read_stripe_image(f, channel="red") for f in REAL_FRAMES]
    p = profile_from_frames(images, channel="red")
    assert (p.width_px, p.height_px, p.laser_channel) == (1640, 1232, "red")
    assert p.theta_w_px > 30  # wider than the BPNN's window can say: measured by wide GF
    assert p.width_window_px > 31
    for f, image in zip(REAL_FRAMES, images, strict=True):
        before = _coverage(image, PAPER_THETA_G_DN, PAPER_THETA_W_PX)
        after = _coverage(image, p.theta_g_dn, p.theta_w_px)
        assert _lit_columns(image, p.theta_g_dn).size > 900, f.name
        assert after >= 0.90, (f.name, before, after)
        assert before < 0.65, (f.name, before)


def test_a_calibrations_profile_sets_the_scans_thresholds() -> None:
    """The default profile written out changes nothing (bit for bit); a profile whose
    theta_w is below the stripe's width drops every centre as too wide, one whose theta_g
    is above every peak makes every column dark."""
    part = load_part(PART)
    factory = rig_factory("simulated")
    truth = SimulatedRig(part).calibration
    config = ScanConfig(part=PART, mode="fixed", exposure_ms=1.4, start_mm=20.0, stop_mm=21.0,
                        step_mm=0.5)

    def points(profile: SensorProfile | None) -> np.ndarray:
        cal = replace(truth, sensor_profile=profile)
        return run_scan(config, rig_factory=with_calibration(factory, cal), part=part).points

    plain = points(None)
    assert plain.shape[0] > 1000
    np.testing.assert_array_equal(points(SensorProfile()), plain)
    assert points(SensorProfile(theta_w_px=3.0)).shape[0] == 0
    assert points(SensorProfile(theta_g_dn=256.0)).shape[0] == 0


@pytest.mark.parametrize(("args", "message"), [
    (["--images", "missing.png"], "missing.png: no such file"),
    (["--images", str(DATA / "real_stripes" / "3dss_laser.png"),
      str(DATA / "real_stripes" / "fabscan_1_1_000.jpg")], "frames of mixed sizes"),
    (["--recording", "."], "no kept frames"),
    (["--images", str(DATA)], "no image files in this folder"),
    (["--part", "no_such_part"], "unknown part 'no_such_part'"),
    (["--part", PART, "--stage-mm", "900"], "--stage-mm 900.0 is not on the part"),
    (["--images", str(DATA / "real_stripes" / "fabscan_1_1_000.jpg"),
      "--exposure-limits-ms", "5", "1"], "--exposure-limits-ms needs 0 < LO < HI"),
])
def test_bad_input_exits_2_with_one_line(tmp_path: Path, capsys, args: list[str],
                                         message: str) -> None:
    assert cli.main(["profile", *args, "--out", str(tmp_path / "p.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not (tmp_path / "p.json").exists()


def test_a_calibration_of_another_size_is_refused_and_left_as_it_was(tmp_path: Path,
                                                                    capsys) -> None:
    calibration = tmp_path / "calibration.json"
    SimulatedRig(load_part(PART)).calibration.save(calibration)
    text = calibration.read_text()
    frame = DATA / "real_stripes" / "fabscan_1_1_000.jpg"
    assert cli.main(["profile", "--images", str(frame), "--calibration", str(calibration)]) == 2
    err = capsys.readouterr().err
    assert "calibrated for 1280x960 px, the profile's frames are 1640x1232 px" in err
    assert calibration.read_text() == text
    (tmp_path / "bad.json").write_text("{")
    assert cli.main(["profile", "--images", str(frame), "--calibration",
                     str(tmp_path / "bad.json")]) == 2
    assert "not a JSON file" in capsys.readouterr().err


def test_a_folder_of_images_as_json(capsys) -> None:
    folder = DATA / "real_turntable_profile"
    assert cli.main(["profile", "--images", str(folder), "--channel", "red",
                     "--exposure-limits-ms", "0.1", "30", "--json"]) == 0
    p = SensorProfile.from_dict(json.loads(capsys.readouterr().out))
    assert p.exposure_limits_ms == (0.1, 30.0) and p.source == "images: 3 files"
    images = [read_stripe_image(f) for f in sorted(folder.glob("*.jpg"))]
    assert replace(p, source="") == replace(
        profile_from_frames(images, channel="red", exposure_limits_ms=(0.1, 30.0)), source="")


def test_a_recording_gives_the_profile_of_its_frames(tmp_path: Path, capsys) -> None:
    """A fixed-exposure run that kept its frames: ``--recording`` measures the frames as
    recorded (read back from the PNGs here) and takes the recording camera's limits."""
    import cv2

    out = tmp_path / "run"
    config = ScanConfig(part=PART, mode="fixed", exposure_ms=1.4, start_mm=20.0, stop_mm=22.0,
                        step_mm=0.5, keep_frames=True)
    run_scan(config, out_dir=out)
    assert cli.main(["profile", "--recording", str(out), "--json"]) == 0
    p = SensorProfile.from_dict(json.loads(capsys.readouterr().out))
    pngs = sorted((out / "frames").glob("*.png"))
    images = [cv2.imread(str(f), cv2.IMREAD_GRAYSCALE) for f in pngs]
    assert len(images) == 5
    expected = profile_from_frames(images, exposure_limits_ms=SensorModel().exposure_limits_ms)
    assert replace(p, source="") == replace(expected, source="")
    assert p.source == "recording: run, 5 frames"
    assert p.theta_w_px == pytest.approx(PAPER_THETA_W_PX, rel=0.10)


def test_the_simulators_offset_is_its_black_clamp_minus_its_dark_level(
        simulated: dict[str, Any]) -> None:
    """The sweep's fit of peak = a t - offset on the simulator: its gray is
    gain * e - clamp + dark, so gray + (clamp - dark) grows in proportion (37 DN)."""
    sensor = SensorModel()
    truth = sensor.black_clamp_dn - sensor.black_level_dn
    assert SensorProfile.from_dict(simulated["out"]).offset_dn == pytest.approx(truth, abs=3.0)
    for name in ("mickey_mouse", "aluminum_stamped"):
        rig = SimulatedRig(load_part(name), seed=1)
        times = [0.5, 0.7, 1.0, 1.4, 2.0, 2.8, 4.0]
        images = [rig.capture(t, 30.0).image for t in times]
        assert linear_offset_of(images, times, low_dn=70.0) == pytest.approx(truth, abs=3.0)


def _synthetic_frames(offset_dn: float, times: list[float], dark: float) -> list[np.ndarray]:
    """Columns whose peak is a_c * t - offset (clamped at the dark level, clipped at 255),
    a_c spread over 40..200 DN/ms, on a dark background."""
    slopes = np.linspace(40.0, 200.0, 200)
    frames = []
    for t in times:
        image = np.full((240, slopes.size), dark)
        image[100] = np.clip(slopes * t - offset_dn, dark, 255.0)
        frames.append(np.rint(image).astype(np.uint8))
    return frames


@pytest.mark.parametrize("offset", [37.0, 12.0, -3.0])
def test_the_offset_fit_gives_back_a_known_offset(offset: float) -> None:
    times = [0.8, 1.0, 1.3, 1.7]
    assert linear_offset_of(_synthetic_frames(offset, times, 3.0), times,
                            low_dn=70.0) == pytest.approx(offset, abs=0.3)
    with pytest.raises(ValueError, match="two or more exposures"):
        linear_offset_of(_synthetic_frames(offset, [1.0, 1.0], 3.0), [1.0, 1.0], low_dn=70.0)
    with pytest.raises(ValueError, match="columns between"):
        linear_offset_of(_synthetic_frames(offset, [0.1, 0.2], 3.0), [0.1, 0.2], low_dn=70.0)


def test_frames_without_exposures_take_no_clamp_and_with_them_fit_it() -> None:
    times = [0.8, 1.0, 1.3, 1.7]
    frames = _synthetic_frames(20.0, times, 3.0)
    assert profile_from_frames(frames).offset_dn == -3.0
    assert profile_from_frames(frames, exposures_ms=times).offset_dn == pytest.approx(20.0, abs=0.3)


def test_a_profiles_offset_reaches_the_controller() -> None:
    """A calibration's profile sets the offset well_exposed scales the peaks by: the same
    frames with offset 37 (the simulator's, measured) and -3 (no clamp) lead it to other
    exposures; without a profile it is the default's 37."""
    part = load_part(PART)
    factory = rig_factory("simulated")
    truth = SimulatedRig(part).calibration
    config = ScanConfig(part=PART, mode="adaptive", controller="well_exposed", exposure_ms=0.3,
                        start_mm=20.0, stop_mm=24.0, step_mm=1.0)

    def exposures(profile: SensorProfile | None) -> list[float]:
        cal = replace(truth, sensor_profile=profile)
        result = run_scan(config, rig_factory=with_calibration(factory, cal), part=part)
        return [r.exposure_ms for r in result.records]

    plain = exposures(None)
    assert exposures(SensorProfile(offset_dn=37.0)) == plain
    assert exposures(SensorProfile(offset_dn=-3.0)) != plain
