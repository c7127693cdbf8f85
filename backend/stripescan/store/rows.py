"""One run as the store keeps it (:class:`RunRow`), its id, its values as the database
keeps them (ISO times and JSON as text), and the CSV rows of a run's frames."""

from __future__ import annotations

import csv
import io
import json
import math
import re
import uuid
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from stripescan.store.states import RunState

RUN_ID_RE = re.compile(r"^[0-9a-f]{32}$")


def is_run_id(value: str) -> bool:
    """True when ``value`` has the form of a run id (32 lowercase hex characters)."""
    return bool(RUN_ID_RE.match(value))


def new_run_id() -> str:
    """A fresh run id (uuid4 hex)."""
    return uuid.uuid4().hex


def utc_now() -> datetime:
    return datetime.now(UTC)


def to_jsonable(value: Any) -> Any:
    """``value`` with numpy scalars and arrays made plain and NaN or infinity made None."""
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.generic):
        return to_jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


@dataclass(frozen=True)
class RunRow:
    """One run as stored.

    Attributes:
        id: uuid4 hex.
        created_at, started_at, ended_at: UTC times (None: not yet).
        part, mode, controller, exposure_ms, label: what was asked (also in ``config``).
        config: the run's full scan configuration (the fields of ``ScanConfig``).
        status: its state.
        progress: 0..1 along the scan range.
        frames, points: frames taken and points measured so far.
        metrics: the run's metrics once it ended ({} before).
        error: why it failed or was interrupted, if it was.
        comparison_id: the comparison (Ta, Tb, adaptive) it belongs to, if any.
        station: the workstation that made it and holds its files (the only one that
            changes or deletes it).
    """

    id: str
    created_at: datetime
    started_at: datetime | None
    ended_at: datetime | None
    part: str
    mode: str
    controller: str
    exposure_ms: float
    label: str | None
    config: dict[str, Any]
    status: RunState
    progress: float = 0.0
    frames: int = 0
    points: int = 0
    metrics: dict[str, Any] = field(default_factory=dict)
    error: str | None = None
    comparison_id: str | None = None
    station: str = ""


def _iso(value: datetime | None) -> str | None:
    return value.isoformat() if value is not None else None


def _parse_time(value: str | None) -> datetime | None:
    return datetime.fromisoformat(value) if value else None


def _row(record: Mapping[Any, Any]) -> RunRow:
    return RunRow(
        id=record["id"],
        created_at=datetime.fromisoformat(record["created_at"]),
        started_at=_parse_time(record["started_at"]),
        ended_at=_parse_time(record["ended_at"]),
        part=record["part"],
        mode=record["mode"],
        controller=record["controller"],
        exposure_ms=float(record["exposure_ms"]),
        label=record["label"],
        config=json.loads(record["config"]),
        status=RunState(record["status"]),
        progress=float(record["progress"]),
        frames=int(record["frames"]),
        points=int(record["points"]),
        metrics=json.loads(record["metrics"]),
        error=record["error"],
        comparison_id=record["comparison_id"],
        station=record["station"],
    )


def _db_value(key: str, value: Any) -> Any:
    if isinstance(value, datetime):
        return value.isoformat()
    if key in ("metrics", "config"):
        return json.dumps(to_jsonable(value), allow_nan=False)
    if isinstance(value, RunState):
        return value.value
    return value


def read_csv_rows(data: bytes) -> list[dict[str, str]]:
    """The complete rows of a (possibly still growing) CSV file with a header, as text.

    A last line without its newline is being written and is left out. Typed records
    are the caller's: ``stripescan.scan.read_frames_csv`` reads frames.csv by the
    fields of its ``FrameRecord``.
    """
    text = data.decode("utf-8", errors="replace")
    if not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    return list(csv.DictReader(io.StringIO(text)))
