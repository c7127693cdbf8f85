"""Acceptance 3 of issue 27: the shared PostgreSQL server stopped in the middle of a run
and started again 10 s later. The run finishes and keeps its files, its row is written
within 10 s of the server's return, and meanwhile the workstation says the history is
unreachable (``/api/health``, which the page shows; the history list answers 503 saying
so) instead of failing. A server of its own (tests/pg.py), not the session's."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import httpx
import pytest
import sqlalchemy as sa
from tests.api.conftest import LONG, wait_for
from tests.pg import MISSING, PgServer, pg_binaries, pg_server
from tests.reliability.conftest import ServerProcess, wait_frames

from stripescan.store.tables import runs

OUTAGE_S = 10.0


@pytest.fixture
def own_pg() -> Iterator[PgServer]:
    bin_dir = pg_binaries()
    if bin_dir is None:
        pytest.skip(MISSING)
    with pg_server(bin_dir) as server:
        yield server


def _row(url: str, run_id: str) -> Any:
    engine = sa.create_engine(url)
    try:
        with engine.connect() as conn:
            return conn.execute(sa.select(runs).where(runs.c.id == run_id)).first()
    finally:
        engine.dispose()


def test_the_history_away_during_a_run_loses_nothing(own_pg: PgServer, tmp_path: Path,
                                                     server_log: IO[bytes]) -> None:
    url = own_pg.url(own_pg.create_database())
    station = ServerProcess(tmp_path / "line-1", server_log, fast=False,
                            STRIPESCAN_DATABASE_URL=url, STRIPESCAN_STATION="line-1")
    try:
        station.start()
        with httpx.Client(base_url=station.base_url, timeout=30) as http:
            sid = http.post("/api/scans", json=LONG).json()["id"]
            wait_frames(http, sid, 10)
            own_pg.stop()
            stopped = time.monotonic()
            health = http.get("/api/health").json()
            assert (health["status"], health["history"], health["scan_running"]) == (
                "ok", "unreachable", True)
            assert health["history_error"]
            listed = http.get("/api/scans")
            assert listed.status_code == 503
            assert listed.json()["detail"].startswith("the history database is unreachable: ")
            run_dir = tmp_path / "line-1" / "runs" / sid

            def ended() -> Any:  # the scan goes on and ends while the server is away
                h = http.get("/api/health").json()
                return h if not h["scan_running"] and (run_dir / "report.json").is_file() else None

            after = wait_for(ended, 60, "the end of the scan without its history")
            assert (after["history"], after["unrecorded"]) == ("unreachable", 1)
            assert _wait_until(stopped + OUTAGE_S) and time.monotonic() < stopped + OUTAGE_S + 60
            own_pg.start()
            back = time.monotonic()
            row = wait_for(lambda: (r := _row(url, sid)) is not None and r.status != "running"
                           and r, 10.0, "the run's row once the server is back")
            written_s = time.monotonic() - back
            assert row.status == "finished" and row.ended_at is not None
            frames = len((run_dir / "frames.csv").read_text().splitlines()) - 1
            assert frames > 100 and row.frames == frames  # every frame, none lost
            assert row.points > 0 and '"R_eff"' in row.metrics
            assert {"cloud.ply", "mesh.ply", "frames.csv", "report.json"} <= {
                p.name for p in run_dir.iterdir()}
            assert not (run_dir / "end.json").exists()
            scan = http.get(f"/api/scans/{sid}").json()
            assert (scan["status"], scan["frames"]) == ("finished", frames)
            health = http.get("/api/health").json()
            assert (health["history"], health["unrecorded"]) == ("ok", 0)
    finally:
        station.kill()
    print(f"history away: the run's row was written {written_s:.2f} s after the server's "
          f"return (outage {back - stopped:.1f} s)")


def _wait_until(deadline: float) -> bool:
    """The outage is the scenario's: the server stays away until ``deadline``."""
    return bool(wait_for(lambda: time.monotonic() >= deadline, OUTAGE_S + 60, "the outage"))
