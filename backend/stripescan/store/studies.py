"""A study's scans recorded in the history (``stripescan study --history``).

A study runs its scans on Dask workers, which write no history of their own; the
command that gathered their rows records each scan as one ended run of the history
(a shared PostgreSQL, docs/deployment.md, or a station's SQLite): the study's
station, the scan's part, mode, controller, exposure, status and metrics; its config
names the study (``config["study"]``: id, variant, label, seed, Ta and Tb). Such a run
has no files on any station (``--keep-runs`` leaves them under the study's folder).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from datetime import datetime
from typing import Any

import sqlalchemy as sa

from stripescan.store.migrate import upgrade
from stripescan.store.rows import new_run_id, to_jsonable
from stripescan.store.states import RunState
from stripescan.store.tables import runs

STUDY_FIELDS = ("part", "variant", "label", "seed", "ta_ms", "tb_ms", "mode", "controller",
                "exposure_ms", "status", "error")
"""The identity of a study's row (experiments/study.py ``IDENTITY``); the rest are metrics."""


def _count(metrics: Mapping[str, Any], key: str) -> int:
    value = metrics.get(key)
    return int(value) if isinstance(value, int | float) and math.isfinite(value) else 0


def record_study(engine: sa.Engine, rows: Iterable[Mapping[str, Any]], *, study_id: str,
                 station: str, when: datetime) -> list[str]:
    """Record each row of a study as an ended run (one transaction); their ids, in order."""
    upgrade(engine, station=station)
    stamp = when.isoformat()
    values = []
    for row in rows:
        metrics = to_jsonable({k: v for k, v in row.items() if k not in STUDY_FIELDS})
        study = {k: row.get(k) for k in ("variant", "label", "seed", "ta_ms", "tb_ms")}
        values.append({
            "id": new_run_id(), "created_at": stamp, "started_at": stamp, "ended_at": stamp,
            "part": row["part"], "mode": row["mode"],
            "controller": row.get("controller") or "none",
            "exposure_ms": float(row["exposure_ms"]),
            "label": f"study {row['label']} seed {row['seed']}",
            "config": json.dumps(to_jsonable({"part": row["part"], "mode": row["mode"],
                                              "study": {"id": study_id, **study}})),
            "status": RunState(row["status"]).value, "progress": 1.0,
            "frames": _count(metrics, "frames"), "points": _count(metrics, "points"),
            "metrics": json.dumps(metrics, allow_nan=False), "error": row.get("error"),
            "comparison_id": None, "station": station,
        })
    if values:
        with engine.begin() as conn:
            conn.execute(sa.insert(runs), values)
    return [v["id"] for v in values]
