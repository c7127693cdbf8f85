"""A history several stations share (issue 27): each sees every station's runs, acts on
its own only; and acceptance 4, two stations finishing runs at the same moment, 20
times, lose no row and break no run. On a real PostgreSQL server, and on one SQLite file
two stores point at."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from stripescan.store import OtherStation, RunState, Store, TransitionError


@pytest.fixture
def shared_url(history_url: str | None, tmp_path: Path) -> str:
    return history_url or f"sqlite:///{tmp_path / 'shared.db'}"


@pytest.fixture
def stations(tmp_path: Path, shared_url: str) -> Iterator[tuple[Store, Store]]:
    a = Store(tmp_path / "a", shared_url, station="line-1")
    b = Store(tmp_path / "b", shared_url, station="desk")
    yield a, b
    a.close()
    b.close()


def _new(store: Store, label: str = "x") -> str:
    return store.create(part="sphere", mode="adaptive", controller="linear", exposure_ms=2.0,
                        label=label, config={"part": "sphere"}).id


def test_every_station_lists_every_run_and_acts_on_its_own(
        stations: tuple[Store, Store]) -> None:
    a, b = stations
    done, running = _new(a, "done"), _new(a, "running")
    a.transition(done, RunState.RUNNING)
    a.transition(done, RunState.FINISHED, metrics={"R_eff": 0.93}, frames=40, points=900)
    a.transition(running, RunState.RUNNING)
    mine = _new(b, "mine")
    rows, count = b.list_runs()
    assert count == 3 and {r.label: r.station for r in rows} == {
        "done": "line-1", "running": "line-1", "mine": "desk"}
    seen = b.get(done)
    assert seen is not None and (seen.metrics, seen.frames) == ({"R_eff": 0.93}, 40)
    assert [r.id for r in b.list_runs(station="desk")[0]] == [mine]
    with pytest.raises(OtherStation, match="scan .* belongs to station 'line-1': only that "
                                           "station changes or deletes it"):
        b.delete(done)
    with pytest.raises(OtherStation):
        b.transition(running, RunState.ABORTED)
    b.update(running, progress=0.9)  # not b's: nothing changes
    assert a.get(running).progress == 0.0  # type: ignore[union-attr]
    # b's start after a crash marks b's own runs only, and b's queue holds b's runs only
    assert b.ids_in(frozenset({RunState.QUEUED, RunState.RUNNING})) == [mine]
    assert b.mark_interrupted("crash") == [mine]
    assert a.get(running).status is RunState.RUNNING  # type: ignore[union-attr]
    assert a.count(RunState.RUNNING) == 1 and b.count(RunState.RUNNING) == 0
    a.delete(done)
    assert b.get(done) is None


def test_two_stations_finishing_at_the_same_moment_lose_nothing(
        stations: tuple[Store, Store]) -> None:
    """Acceptance 4: 20 rounds, each station starts, runs and finishes a run at once."""
    barrier = threading.Barrier(2)
    errors: list[BaseException] = []
    made: dict[str, list[str]] = {"line-1": [], "desk": []}

    def station(store: Store) -> None:
        try:
            for i in range(20):
                barrier.wait(timeout=30)
                rid = _new(store, f"{store.station} {i}")
                made[store.station].append(rid)
                store.transition(rid, RunState.RUNNING)
                for frame in range(5):
                    store.update(rid, frames=frame + 1, points=10 * (frame + 1), progress=frame / 5)
                barrier.wait(timeout=30)  # both end their runs at the same moment
                store.transition(rid, RunState.FINISHED, frames=5, points=50, progress=1.0,
                                 metrics={"round": i, "station": store.station})
        except BaseException as exc:  # the other thread must not wait forever
            errors.append(exc)
            barrier.abort()

    threads = [threading.Thread(target=station, args=(s,)) for s in stations]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    a, b = stations
    for reader in (a, b):
        rows, count = reader.list_runs(limit=1000)
        assert count == 40
        for row in rows:
            assert (row.status, row.frames, row.points, row.progress) == (
                RunState.FINISHED, 5, 50, 1.0)
            assert row.label == f"{row.station} {row.metrics['round']}"
            assert row.metrics["station"] == row.station
        assert {r.id for r in rows} == set(made["line-1"]) | set(made["desk"])


def test_a_finished_run_cannot_be_finished_again_by_a_racing_writer(
        stations: tuple[Store, Store]) -> None:
    """The state check and the write are one transaction: of two ends at once, one wins."""
    a, _ = stations
    rid = _new(a)
    a.transition(rid, RunState.RUNNING)
    other = Store(a.data_dir.parent / "a-again", a.url, station="line-1")
    try:
        results: list[str] = []
        barrier = threading.Barrier(2)

        def end(store: Store, state: RunState) -> None:
            barrier.wait(timeout=30)
            try:
                store.transition(rid, state)
                results.append(state.value)
            except TransitionError:
                results.append("refused")

        threads = [threading.Thread(target=end, args=(s, st)) for s, st in
                   ((a, RunState.FINISHED), (other, RunState.ABORTED))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert sorted(results)[-1] == "refused" and len(set(results)) == 2
        assert a.get(rid).status.value in results  # type: ignore[union-attr]
    finally:
        other.close()
