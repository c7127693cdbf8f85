"""The workstation takes its UI, parts and model from Settings, not from the package."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient
from pydantic import ValidationError
from tests.api.conftest import free_port, make_settings
from tests.api.test_asw import post, stripe_png

from stripescan.api import create_app
from stripescan.cli import main
from stripescan.parts.manifest import SAMPLE_PARTS_DIR
from stripescan.stripe import BpnnModel, default_model, measure_asw, save_model


def test_the_ui_comes_from_settings_frontend_dir(tmp_path: Path) -> None:
    ui = tmp_path / "ui"
    ui.mkdir()
    (ui / "index.html").write_text("<!doctype html><title>another UI</title>\n")
    with TestClient(create_app(make_settings(tmp_path / "data", frontend_dir=ui))) as client:
        r = client.get("/")
    assert r.status_code == 200
    assert r.text == "<!doctype html><title>another UI</title>\n"


def test_the_parts_come_from_settings_parts_dir(tmp_path: Path) -> None:
    parts = tmp_path / "parts"
    parts.mkdir()
    text = (SAMPLE_PARTS_DIR / "plate_matt_ceramic.toml").read_text()
    (parts / "only_plate.toml").write_text(
        text.replace('name = "plate_matt_ceramic"', 'name = "only_plate"'))
    with TestClient(create_app(make_settings(tmp_path / "data", parts_dir=parts))) as client:
        listed = client.get("/api/parts").json()
        assert [p["name"] for p in listed["data"]] == ["only_plate"]
        assert listed["count"] == 1
        assert client.get("/api/parts/plate_matt_ceramic").status_code == 404
        assert client.get("/api/parts/only_plate").json()["name"] == "only_plate"
        thumb = client.get("/api/parts/only_plate/thumbnail.png")
        assert thumb.status_code == 200
        assert cv2.imdecode(np.frombuffer(thumb.content, np.uint8), cv2.IMREAD_COLOR) is not None


def test_the_model_is_read_from_settings_models_dir(tmp_path: Path) -> None:
    shipped = default_model()
    other = BpnnModel(W=shipped.W, H=(shipped.H * np.float32(0.8)).astype(np.float32))
    models = tmp_path / "models"
    models.mkdir()
    save_model(other, models / "bpnn.npz")
    png = stripe_png()
    image = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE)
    expected = measure_asw(image, model=other).asw
    assert expected is not None
    assert abs(expected - measure_asw(image, model=shipped).asw) > 0.1  # type: ignore[operator]
    with TestClient(create_app(make_settings(tmp_path / "data", models_dir=models))) as client:
        body = post(client, png).json()
    assert body["asw_px"] == pytest.approx(expected, abs=1e-4)


def test_a_models_dir_without_a_model_is_503(tmp_path: Path) -> None:
    empty = tmp_path / "models"
    empty.mkdir()
    with TestClient(create_app(make_settings(tmp_path / "data", models_dir=empty))) as client:
        r = post(client, stripe_png())
        assert client.get("/api/parts").json()["count"] > 0  # the rest still works
    assert r.status_code == 503
    assert r.json() == {
        "detail": f"no BPNN model at {empty / 'bpnn.npz'}; run `stripescan train`"}


def test_a_parts_dir_that_is_not_a_directory_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "nope"
    with pytest.raises(ValidationError, match="is not a directory"):
        make_settings(tmp_path / "data", parts_dir=missing)
    code = main(["serve", "--parts-dir", str(missing), "--data-dir", str(tmp_path / "data"),
                 "--port", str(free_port()), "--viser-port", str(free_port())])
    assert code == 2
    assert capsys.readouterr().err == (
        f"stripescan serve: error: parts_dir {str(missing)!r} is not a directory\n")


def test_the_package_default_is_the_shipped_sample_parts(tmp_path: Path) -> None:
    settings = make_settings(tmp_path / "data")
    assert settings.parts_dir == SAMPLE_PARTS_DIR
    assert sorted(p.stem for p in settings.parts_dir.glob("*.toml")) == sorted(
        p.stem for p in (Path(__file__).resolve().parents[2] / "sample_parts").glob("*.toml"))
