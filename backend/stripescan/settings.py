"""The workstation's settings: one object, built once at start-up and injected.

Every value can come from the environment (prefix ``STRIPESCAN_``, e.g.
``STRIPESCAN_TOKEN``, ``STRIPESCAN_DATA_DIR``; lists as JSON:
``STRIPESCAN_CORS_ORIGINS='["http://localhost:5173"]'``) or be given as a
keyword argument, which wins. Nothing else in the package reads ``os.environ``.
"""

from __future__ import annotations

import ipaddress
import platform
import re
from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from stripescan import resources
from stripescan.rigkinds import TURNTABLE_KINDS, RigKind, check_needs

MIB = 1024 * 1024
MIN_OPEN_TOKEN_CHARS = 16
"""Shortest token accepted for a host other machines can reach."""


def is_loopback(host: str) -> bool:
    """True for a host name or address that only this machine can reach."""
    if host.strip().lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def _check_open_token(token: str) -> None:
    """Refuse a token too weak to guard a host other machines reach (ValueError)."""
    if len(token) < MIN_OPEN_TOKEN_CHARS or any(c.isspace() for c in token):
        raise ValueError(
            f"token: the token for an open host must be at least {MIN_OPEN_TOKEN_CHARS} characters "
            f"without spaces (got {len(token)}): e.g. python -c 'import secrets; "
            "print(secrets.token_urlsafe(24))'"
        )


STATION_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$"
"""A station's name: also a folder's name under ``shared_data_root``."""


def host_station(host: str) -> str:
    """The station name of a host name (what the pattern refuses made ``-``)."""
    name = re.sub(r"[^A-Za-z0-9._-]", "-", host)[:64].lstrip("._-")
    return name or "station"


class Settings(BaseSettings):
    """Where the workstation listens, where it keeps its runs, and who may act.

    Attributes:
        host: address the API (and the 3D viewer) bind to.
        port: TCP port of the API and the operator UI.
        viser_port: TCP port of the 3D viewer (viser); it must be free.
        data_dir: directory of the run database and the run files (relative: to the
            working directory).
        database_url: the history's database (``STRIPESCAN_DATABASE_URL``): None keeps
            it in ``data_dir/stripescan.db`` (SQLite); ``postgresql+psycopg://user@host/db``
            puts it on a PostgreSQL server that several stations share
            (docs/deployment.md).
        station: this workstation's name in a shared history (``STRIPESCAN_STATION``;
            the host name by default; letters, digits, ``.``, ``_``, ``-``, at most 64):
            every run it makes names it, and only it changes or deletes them.
        shared_data_root: where every station's data folder lies on a shared file
            system, each named by its station (``<root>/<station>``,
            ``STRIPESCAN_SHARED_DATA_ROOT``): another station's run files are served
            from there. None: they are on that station only.
        token: shared secret every mutating request and every websocket must carry;
            required when ``host`` is not a loopback address.
        realtime: the simulated camera delivers frames at its frame rate; False runs
            scans as fast as the machine allows.
        scan_process: run each scan's rig, pipeline and recorder in a process of its own
            (``service/scanhost.py``; frames through shared memory): the service's
            interpreter only publishes. Off by default.
        max_upload_bytes: largest image upload accepted (the /api/asw request body).
        max_calibration_bytes: largest calibration upload (a manifest and all its
            images, ``POST /api/calibrations``); each image is held to max_upload_bytes.
        max_import_bytes: largest recording upload (a zip, ``POST /api/imports``); what
            its members may declare is bounded by ``service/importzip.py``.
        max_part_triangles: most triangles of an uploaded STL part (``POST /api/parts``,
            ``stripescan parts add``); the file itself is held to max_upload_bytes.
        max_json_bytes: largest body of every other request (JSON), refused (413)
            before it is read.
        cors_origins: browser origins allowed to call the API from other pages
            (none by default: the UI is served from the same origin).
        preview_fps: most stripe previews per second sent to each websocket.
        viewer: start the 3D viewer (tests may turn it off).
        viewer_max_points: the 3D view's point budget: most points of one run sent to
            the browsers (every k-th beyond it; docs/ui.md), ``STRIPESCAN_VIEWER_MAX_POINTS``.
        viewer_max_faces: the 3D view's face budget: most faces of one run's surface
            sent (thinned by vertex clustering beyond it), ``STRIPESCAN_VIEWER_MAX_FACES``.
        models_dir: directory of the trained BPNN (``bpnn.npz``), loaded once at
            start-up; the model shipped with the package by default.
        parts_dir: directory of the part manifests the workstation offers; the sample
            parts shipped with the package by default.
        frontend_dir: the operator UI served at ``/``; the one shipped with the package
            by default.
        shutdown_grace_s: the time the workstation takes to stop after SIGTERM, s: open
            connections get a quarter of it (at most 5 s) to close, the scan worker the
            rest less 2 s to record the running scan's end. docker-compose.yml's
            ``stop_grace_period`` is the same value (``STRIPESCAN_SHUTDOWN_GRACE_S``).
        rig: the sensor and stage the workstation drives (``simulated``: the physical
            simulator; ``grbl_simulated``: a GRBL stage carrying the simulated part;
            ``v4l2_grbl``: a V4L2 camera and a GRBL stage; ``replay``: a recorded run;
            ``genicam_grbl``, ``genicam_simulated_stage``: a GenICam camera on a GRBL or
            a simulated stage;
            :class:`~stripescan.rigkinds.RigKind`, docs/hardware.md). The device
            settings below are the source of the rig factory's
            ``stripescan.devices.DeviceConfig`` (``device_config``), checked here once.
        serial_port: the GRBL controller's serial device (``STRIPESCAN_SERIAL_PORT``).
        serial_baud: its speed, baud (GRBL 1.1: 115200; ``STRIPESCAN_SERIAL_BAUD``).
        stage_axis: the GRBL axis that carries the part, X, Y or Z (``STRIPESCAN_STAGE_AXIS``).
        stage_feed_mm_min: feed rate of the stage's moves, mm/min (``STRIPESCAN_STAGE_FEED_MM_MIN``).
        stage_limits_mm: soft limits of the stage in GRBL work coordinates, mm; a move
            outside is refused before it is sent (``STRIPESCAN_STAGE_LIMITS_MM='[0, 200]'``).
        stage_home: home the stage (``$H``) before every run (``STRIPESCAN_STAGE_HOME``).
        stage_mm_per_unit: stage mm per GRBL unit; negative reverses the direction
            (``STRIPESCAN_STAGE_MM_PER_UNIT``).
        stage_kind: what the GRBL controller drives for ``v4l2_grbl`` and
            ``genicam_grbl``: the linear stage, or a turntable (``STRIPESCAN_STAGE_KIND``;
            then the calibration must be rotary: docs/calibration.md, the turntable's axis).
        turntable_axis: the turntable's GRBL axis, X, Y, Z or A (``STRIPESCAN_TURNTABLE_AXIS``).
        turntable_units_per_deg: GRBL units per degree of the plate; negative reverses
            it (``STRIPESCAN_TURNTABLE_UNITS_PER_DEG``; docs/hardware.md).
        turntable_feed_deg_min: the turntable's feed, deg/min (``STRIPESCAN_TURNTABLE_FEED_DEG_MIN``).
        turntable_direction: which way it turns to an angle: shortest, positive or
            negative (``STRIPESCAN_TURNTABLE_DIRECTION``).
        camera_device: the V4L2 camera, ``/dev/video0`` or its index (``STRIPESCAN_CAMERA_DEVICE``).
        camera_discard_frames: frames dropped after an exposure change until it shows;
            None: 2 + the one queued (``STRIPESCAN_CAMERA_DISCARD_FRAMES``).
        laser_channel: the channel of a colour camera the stripe is read from, red,
            green or gray (``STRIPESCAN_LASER_CHANNEL``).
        genicam_device: the GenICam camera's Aravis device id or IP address; None: the
            first one found (``STRIPESCAN_GENICAM_DEVICE``). Its discards after an
            exposure change are camera_discard_frames (None: 2 besides the queued ones).
        genicam_pixel_format: Mono8, or a Bayer 8-bit format read at laser_channel
            (``STRIPESCAN_GENICAM_PIXEL_FORMAT``).
        genicam_buffers: the GenICam stream's pool of buffers (``STRIPESCAN_GENICAM_BUFFERS``).
        genicam_frame_rate_hz: frame rate asked of the GenICam camera; None: its own.
        genicam_gain: gain asked of the GenICam camera (its unit); None: left as it is.
        calibration_path: the sensor's calibration.json; required by ``v4l2_grbl``; for
            ``grbl_simulated`` None uses the simulator's truth (``STRIPESCAN_CALIBRATION_PATH``).
        replay_dir: the run folder (with kept frames) that the ``replay`` rig plays
            back (``STRIPESCAN_REPLAY_DIR``); its own calibration.json unless
            calibration_path is set.
        allow_fault_injection: accept a scan's ``faults`` (dropped, corrupted frames, a
            stalled stage in the simulated devices) for reliability tests; off by
            default, when a scan asking for faults is refused (422).
        allowed_hosts: host names (``Host`` header, without port) served besides
            ``localhost``, IP addresses and the bind host: the workstation's LAN name or a
            reverse proxy's public name. Any other name is refused (400): DNS rebinding.
        allowed_origins: browser origins (``https://scanner.lab``) allowed to open
            websockets and send POST/PUT/PATCH/DELETE besides the workstation's own
            origin and ``cors_origins``; any other is refused (403).
        header_timeout_s: time a connection has to send a request's headers (from its
            first byte, or from the connection while it sends nothing), s.
        keep_alive_timeout_s: time an idle keep-alive connection is kept, s.
        max_connections: open connections (and tasks) served at once; a new connection
            over it closes the oldest idle one (else it is answered 503).
        max_client_connections: open connections of one client address; a new one over
            it closes that client's oldest idle one (else it is answered 503).
        ws_send_timeout_s: time one websocket message may wait for a client that does
            not read before the client is dropped, s.
        keep_runs: retention: keep the newest N ended runs, delete older ended ones after
            each run (None: no limit; ``STRIPESCAN_KEEP_RUNS``). Queued and running runs
            are never deleted. ``PUT /api/storage/retention`` overrides it (kept in
            ``data_dir/retention.json``).
        keep_gb: retention: delete the oldest ended runs while the runs take more than
            this many GB, never the newest ended one (None: no limit; ``STRIPESCAN_KEEP_GB``).
    """

    model_config = SettingsConfigDict(env_prefix="STRIPESCAN_", extra="ignore")

    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=1, le=65535)
    viser_port: int = Field(default=8080, ge=1, le=65535)
    data_dir: Path = Path("data")
    database_url: str | None = None
    station: str = Field(default_factory=lambda: host_station(platform.node()),
                         pattern=STATION_PATTERN)
    shared_data_root: Path | None = None
    token: SecretStr | None = None
    realtime: bool = True
    scan_process: bool = False
    # -- request limits (issue 14) --
    max_upload_bytes: int = Field(default=20 * MIB, ge=1024)
    max_json_bytes: int = Field(default=32 * 1024, ge=1024)
    max_part_triangles: int = Field(default=400_000, ge=1)
    max_calibration_bytes: int = Field(default=400 * MIB, ge=1024)
    max_import_bytes: int = Field(default=1024 * MIB, ge=1024)
    cors_origins: list[str] = Field(default_factory=list)
    preview_fps: float = Field(default=10.0, gt=0.0, le=60.0)
    viewer: bool = True
    viewer_max_points: int = Field(default=200_000, ge=1_000, le=20_000_000)
    viewer_max_faces: int = Field(default=100_000, ge=1_000, le=20_000_000)
    models_dir: Path = Field(default_factory=resources.models_dir)
    parts_dir: Path = Field(default_factory=resources.parts_dir)
    frontend_dir: Path = Field(default_factory=resources.frontend_dir)
    allow_fault_injection: bool = False
    rig: RigKind = RigKind.SIMULATED
    # -- real devices (issue 12, docs/hardware.md) --
    serial_port: str = "/dev/ttyUSB0"
    serial_baud: int = Field(default=115200, ge=300)
    stage_axis: Literal["X", "Y", "Z"] = "X"
    stage_feed_mm_min: float = Field(default=600.0, gt=0.0, le=100_000.0)
    stage_limits_mm: tuple[float, float] = (0.0, 200.0)
    stage_home: bool = False
    stage_mm_per_unit: float = 1.0
    stage_kind: Literal["linear", "turntable"] = "linear"
    turntable_axis: Literal["X", "Y", "Z", "A"] = "A"
    turntable_units_per_deg: float = 1.0
    turntable_feed_deg_min: float = Field(default=1800.0, gt=0.0, le=1_000_000.0)
    turntable_direction: Literal["shortest", "positive", "negative"] = "shortest"
    camera_device: int | str = 0
    camera_discard_frames: int | None = Field(default=None, ge=0, le=100)
    laser_channel: Literal["red", "green", "gray"] = "red"
    genicam_device: str | None = None
    genicam_pixel_format: Literal["Mono8", "BayerRG8", "BayerGR8", "BayerGB8", "BayerBG8"] = \
        "Mono8"
    genicam_buffers: int = Field(default=8, ge=2, le=256)
    genicam_frame_rate_hz: float | None = Field(default=None, gt=0.0, le=10_000.0)
    genicam_gain: float | None = None
    calibration_path: Path | None = None
    replay_dir: Path | None = None
    shutdown_grace_s: float = Field(default=30.0, ge=5.0, le=600.0)
    allowed_hosts: list[str] = Field(default_factory=list)
    allowed_origins: list[str] = Field(default_factory=list)
    header_timeout_s: float = Field(default=10.0, gt=0.0, le=300.0)
    keep_alive_timeout_s: int = Field(default=5, ge=1, le=300)
    max_connections: int = Field(default=1000, ge=10)
    max_client_connections: int = Field(default=256, ge=2)
    ws_send_timeout_s: float = Field(default=10.0, gt=0.0, le=300.0)
    keep_runs: int | None = Field(default=None, ge=1, le=1_000_000)
    keep_gb: float | None = Field(default=None, gt=0.0, le=1_000_000.0)

    @model_validator(mode="after")
    def _refuse_open_host_without_token(self) -> Settings:
        if self.token is not None and not self.token.get_secret_value():
            self.token = None
        if not is_loopback(self.host) and self.token is None:
            raise ValueError(
                f"host {self.host!r} is reachable from other machines: set a token "
                "(--token or STRIPESCAN_TOKEN) or bind 127.0.0.1"
            )
        if not self.parts_dir.is_dir():
            raise ValueError(f"parts_dir {str(self.parts_dir)!r} is not a directory")
        if not is_loopback(self.host) and self.token is not None:
            _check_open_token(self.token.get_secret_value())
        self._check_devices()
        if self.port == self.viser_port:
            raise ValueError(f"port and viser_port are both {self.port}: give two ports")
        return self

    def _check_devices(self) -> None:
        """Refuse device settings no rig could use (ValueError)."""
        if isinstance(self.camera_device, str) and self.camera_device.isdigit():
            self.camera_device = int(self.camera_device)
        lo, hi = self.stage_limits_mm
        if not lo < hi:
            raise ValueError(f"stage_limits_mm: need lo < hi, got [{lo}, {hi}]")
        if self.stage_mm_per_unit == 0:
            raise ValueError("stage_mm_per_unit must not be 0")
        if self.turntable_units_per_deg == 0:
            raise ValueError("turntable_units_per_deg must not be 0")
        if self.stage_kind == "turntable" and self.rig not in TURNTABLE_KINDS:
            raise ValueError(f"stage_kind turntable: rig {self.rig} has no GRBL turntable "
                             f"(one of {', '.join(sorted(TURNTABLE_KINDS))}; the simulator's "
                             f"is simulated_turntable)")
        check_needs(self.rig, calibration_path=self.calibration_path,
                    replay_dir=self.replay_dir)

    @property
    def connections_grace_s(self) -> float:
        """What open connections get to close at shutdown, s."""
        return min(5.0, self.shutdown_grace_s / 4)

    @property
    def worker_stop_s(self) -> float:
        """What the scan worker gets to record the running scan's end at shutdown, s."""
        return self.shutdown_grace_s - self.connections_grace_s - 2.0

    @property
    def own_parts_dir(self) -> Path:
        """Directory of the parts the operator added (``POST /api/parts``)."""
        return self.data_dir / "parts"

    @property
    def part_dirs(self) -> tuple[Path, Path]:
        """Where named parts are looked up: ``parts_dir``, then the operator's own."""
        return (self.parts_dir, self.own_parts_dir)

    @property
    def runs_dir(self) -> Path:
        """Directory of the per-run file folders."""
        return self.data_dir / "runs"
