from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import SecretStr, ValidationError

from stripescan.cli import main
from stripescan.settings import Settings, is_loopback


def test_defaults() -> None:
    s = Settings()
    assert (s.host, s.port, s.viser_port, s.data_dir) == ("127.0.0.1", 8000, 8080, Path("data"))
    assert s.token is None and s.realtime and s.viewer
    assert s.max_upload_bytes == 20 * 1024 * 1024
    assert s.cors_origins == [] and s.preview_fps == 10


def test_environment_is_read_and_arguments_win(monkeypatch: pytest.MonkeyPatch,
                                               tmp_path: Path) -> None:
    monkeypatch.setenv("STRIPESCAN_PORT", "9001")
    monkeypatch.setenv("STRIPESCAN_DATA_DIR", str(tmp_path))
    monkeypatch.setenv("STRIPESCAN_CORS_ORIGINS", '["http://localhost:5173"]')
    monkeypatch.setenv("STRIPESCAN_TOKEN", "abc")
    s = Settings()
    assert (s.port, s.data_dir, s.cors_origins) == (9001, tmp_path, ["http://localhost:5173"])
    assert s.token is not None and s.token.get_secret_value() == "abc"
    assert "abc" not in repr(s)
    assert Settings(port=9002).port == 9002


@pytest.mark.parametrize("host", ["0.0.0.0", "192.168.1.10", "::", "scanner.local"])
def test_open_host_without_token_is_refused(host: str) -> None:
    with pytest.raises(ValidationError) as err:
        Settings(host=host)
    assert (f"host {host!r} is reachable from other machines: set a token (--token or "
            "STRIPESCAN_TOKEN) or bind 127.0.0.1") in str(err.value)
    assert Settings(host=host, token=SecretStr("t" * 16)).host == host
    with pytest.raises(ValidationError):
        Settings(host=host, token=SecretStr(""))


@pytest.mark.parametrize(("host", "loopback"), [("127.0.0.1", True), ("127.1.2.3", True),
                                                ("localhost", True), ("::1", True),
                                                ("[::1]", True), ("0.0.0.0", False),
                                                ("10.0.0.1", False)])
def test_is_loopback(host: str, loopback: bool) -> None:
    assert is_loopback(host) is loopback


def test_same_ports_are_refused() -> None:
    with pytest.raises(ValidationError, match="port and viser_port are both 8000"):
        Settings(port=8000, viser_port=8000)


def test_serve_refuses_an_open_host_without_token(capsys: pytest.CaptureFixture[str],
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    assert main(["serve", "--host", "0.0.0.0"]) == 2
    err = capsys.readouterr().err
    assert err == ("stripescan serve: error: host '0.0.0.0' is reachable from other machines: "
                   "set a token (--token or STRIPESCAN_TOKEN) or bind 127.0.0.1\n")


def test_serve_refuses_a_busy_port(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    import socket

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        assert main(["serve", "--port", str(port), "--data-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"stripescan serve: error: port {port} on 127.0.0.1 is not free")
    assert err.count("\n") == 1
