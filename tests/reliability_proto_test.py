from __future__ import annotations
import threading, time
from dataclasses import replace
from pathlib import Path
import pytest, uvicorn, schemathesis
from hypothesis import settings as hsettings, HealthCheck
from tests.api.conftest import free_port, make_settings
from stripescan.api import create_app
from stripescan.settings import Settings
import stripescan.api.manager as mgr

schema = schemathesis.openapi.from_dict(create_app(Settings(host="127.0.0.1", data_dir=Path("/nonexistent"))).openapi())

@pytest.fixture(scope="module")
def base_url(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    real = mgr.run_scan
    mp.setattr(mgr, "run_scan", lambda config, **kw: real(replace(config, max_frames=3), **kw))
    port = free_port()
    s = make_settings(tmp_path_factory.mktemp("st"), port=port)
    server = uvicorn.Server(uvicorn.Config(create_app(s), host="127.0.0.1", port=port, log_level="warning"))
    t = threading.Thread(target=server.run, daemon=True); t.start()
    while not server.started: time.sleep(0.05)
    yield f"http://127.0.0.1:{port}"
    server.should_exit = True; t.join(30); mp.undo()

@schema.parametrize()
@hsettings(max_examples=20, derandomize=True, deadline=None, suppress_health_check=list(HealthCheck))
def test_api(case, base_url):
    case.call_and_validate(base_url=base_url)
