"""Ends of runs the history could not take yet (a full disk, a database server away).

The scan has ended and its files are written; its end (status, times, counts, metrics)
is kept here, shown by the API as if recorded, and written to the history as soon as it
takes it: the worker tries every :data:`RETRY_S` while one waits, and before each run
and at shutdown. After :data:`MAX_TRIES` tries in a row it stops trying on its own (the
operator is told: a log line and ``/api/health``'s ``unrecorded``), still trying
before the next run. Each end is also kept in its run folder (``end.json``), so a
workstation stopped before the history came back records it at its next start
(:func:`record_kept_ends`) instead of marking the run interrupted.
"""

from __future__ import annotations

import json
import logging
import threading
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from stripescan import atomic
from stripescan.store import DB_ERRORS, RunState, Store, TransitionError, db_message

log = logging.getLogger(__name__)

RETRY_S = 1.0
"""How often the worker tries to write a waiting end, s."""
MAX_TRIES = 600
"""Tries in a row (about ten minutes at one a second) before the worker stops trying on
its own."""
END_FILE = "end.json"
FAILURES: tuple[type[Exception], ...] = (OSError, *DB_ERRORS)
"""What a history that does not take an end raises."""


@dataclass(frozen=True)
class End:
    """How a run ended, as the store records it."""

    status: RunState
    fields: dict[str, Any]


def _to_json(end: End) -> dict[str, Any]:
    fields = {k: (v.isoformat() if isinstance(v, datetime) else v) for k, v in end.fields.items()}
    return {"status": end.status.value, "fields": fields}


def _from_json(data: dict[str, Any]) -> End:
    fields = dict(data["fields"])
    for key in ("ended_at", "started_at"):
        if fields.get(key):
            fields[key] = datetime.fromisoformat(fields[key])
    return End(RunState(data["status"]), fields)


class UnrecordedEnds:
    """The ends waiting for the history, by run id (thread-safe)."""

    def __init__(self, store: Store) -> None:
        self.store = store
        self._lock = threading.RLock()
        self._ends: dict[str, End] = {}
        self._tries = 0

    def add(self, run_id: str, end: End) -> None:
        """Keep an end the history refused (in memory and in the run's folder)."""
        with self._lock:
            self._ends[run_id] = end
            self._tries = 0
        try:
            atomic.write_json(self.store.run_dir(run_id) / END_FILE, _to_json(end))
        except OSError as exc:
            log.error("scan %s: its end could not be kept in its folder either: %s", run_id, exc)

    def get(self, run_id: str) -> End | None:
        """The run's end, if it waits; one dict read without the lock (writers hold it,
        :meth:`record` across its database writes): readers never wait on them."""
        return self._ends.get(run_id)

    def __len__(self) -> int:
        with self._lock:
            return len(self._ends)

    @property
    def retrying(self) -> bool:
        """Whether the worker should try again soon (ends wait, tries are left)."""
        with self._lock:
            return bool(self._ends) and self._tries < MAX_TRIES

    def record(self) -> bool:
        """Write the waiting ends, oldest first; False when the history still refuses."""
        with self._lock:
            for run_id, end in list(self._ends.items()):
                try:
                    self.store.transition(run_id, end.status, **end.fields)
                except FAILURES as exc:
                    self._tries += 1
                    if self._tries == MAX_TRIES:
                        log.error("scan %s: its end is still not recorded after %d tries (%s); "
                                  "it is kept in its folder and written before the next run "
                                  "or at the next start", run_id, MAX_TRIES, db_message(exc))
                    return False
                except (KeyError, TransitionError):
                    pass
                log.info("scan %s: its end (%s) is recorded now", run_id, end.status.value)
                del self._ends[run_id]
                _forget(self.store, run_id)
            self._tries = 0
            return True


def _forget(store: Store, run_id: str) -> None:
    (store.run_dir(run_id) / END_FILE).unlink(missing_ok=True)


def record_kept_ends(store: Store) -> list[str]:
    """At start: write the ends a previous server kept in run folders (its history was
    away when they ended); the ids recorded."""
    recorded = []
    for run_id in store.ids_in(frozenset({RunState.RUNNING})):
        path = store.run_dir(run_id) / END_FILE
        try:
            end = _from_json(json.loads(path.read_text(encoding="utf-8")))
        except FileNotFoundError:
            continue
        except (OSError, ValueError, KeyError, TypeError) as exc:
            log.warning("scan %s: its kept end %s is unreadable: %s", run_id, path, exc)
            continue
        try:
            store.transition(run_id, end.status, **end.fields)
        except (KeyError, TransitionError):
            continue
        _forget(store, run_id)
        recorded.append(run_id)
    return recorded
