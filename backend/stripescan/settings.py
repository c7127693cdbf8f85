"""The workstation's settings: one object, built once at start-up and injected.

Every value can come from the environment (prefix ``STRIPESCAN_``, e.g.
``STRIPESCAN_TOKEN``, ``STRIPESCAN_DATA_DIR``; lists as JSON:
``STRIPESCAN_CORS_ORIGINS='["http://localhost:5173"]'``) or be given as a
keyword argument, which wins. Nothing else in the package reads ``os.environ``.
"""

from __future__ import annotations

import ipaddress
from pathlib import Path

from pydantic import Field, SecretStr, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

MIB = 1024 * 1024


def is_loopback(host: str) -> bool:
    """True for a host name or address that only this machine can reach."""
    if host.strip().lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


class Settings(BaseSettings):
    """Where the workstation listens, where it keeps its runs, and who may act.

    Attributes:
        host: address the API (and the 3D viewer) bind to.
        port: TCP port of the API and the operator UI.
        viser_port: TCP port of the 3D viewer (viser); it must be free.
        data_dir: directory of the run database and the run files (relative: to the
            working directory).
        token: shared secret every mutating request and every websocket must carry;
            required when ``host`` is not a loopback address.
        realtime: the simulated camera delivers frames at its frame rate; False runs
            scans as fast as the machine allows.
        max_upload_bytes: largest image upload accepted (the /api/asw request body).
        max_json_bytes: largest body of every other request (JSON), refused (413)
            before it is read.
        cors_origins: browser origins allowed to call the API from other pages
            (none by default: the UI is served from the same origin).
        preview_fps: most stripe previews per second sent to each websocket.
        viewer: start the 3D viewer (tests may turn it off).
        allow_fault_injection: accept a scan's ``faults`` (dropped, corrupted frames, a
            stalled stage in the simulated devices) for reliability tests; off by
            default, when a scan asking for faults is refused (422).
    """

    model_config = SettingsConfigDict(env_prefix="STRIPESCAN_", extra="ignore")

    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=1, le=65535)
    viser_port: int = Field(default=8080, ge=1, le=65535)
    data_dir: Path = Path("data")
    token: SecretStr | None = None
    realtime: bool = True
    # -- request limits (issue 14) --
    max_upload_bytes: int = Field(default=20 * MIB, ge=1024)
    max_json_bytes: int = Field(default=32 * 1024, ge=1024)
    cors_origins: list[str] = Field(default_factory=list)
    preview_fps: float = Field(default=20.0, gt=0.0, le=60.0)
    viewer: bool = True
    allow_fault_injection: bool = False

    @model_validator(mode="after")
    def _refuse_open_host_without_token(self) -> Settings:
        if self.token is not None and not self.token.get_secret_value():
            self.token = None
        if not is_loopback(self.host) and self.token is None:
            raise ValueError(
                f"host {self.host!r} is reachable from other machines: set a token "
                "(--token or STRIPESCAN_TOKEN) or bind 127.0.0.1"
            )
        if self.port == self.viser_port:
            raise ValueError(f"port and viser_port are both {self.port}: give two ports")
        return self

    @property
    def runs_dir(self) -> Path:
        """Directory of the per-run file folders."""
        return self.data_dir / "runs"
