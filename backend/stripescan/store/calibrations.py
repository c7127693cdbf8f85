"""The stations' calibrations as the history keeps them (table ``calibrations``): the
listing's fields and calibration.json of each, by the station that made it. The
calibration's folder (views, images, points) is that station's
(service/calibrations.py); this book is what the other stations of a shared history
see of it.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import sqlalchemy as sa

from stripescan.store.engine import Database
from stripescan.store.tables import calibrations


@dataclass(frozen=True)
class CalibrationRow:
    """One calibration in the history."""

    id: str
    station: str
    created_at: str
    summary: dict[str, Any]
    """The listing's fields (service/calibrating.py ``summary``, without ``active``)."""
    body: dict[str, Any]
    """Its calibration.json."""


def _calibration(row: Mapping[Any, Any]) -> CalibrationRow:
    return CalibrationRow(id=row["id"], station=row["station"], created_at=row["created_at"],
                          summary=json.loads(row["summary"]), body=json.loads(row["body"]))


class CalibrationBook:
    """The calibrations of one history (it shares the store's engine and lock)."""

    def __init__(self, db: Database, station: str) -> None:
        self._db = db
        self.station = station

    def save(self, cal_id: str, created_at: str, summary: dict[str, Any],
             body: dict[str, Any]) -> None:
        """Record one of this station's calibrations (again: left as it was)."""
        insert = self._db.insert(calibrations).values(
            id=cal_id, station=self.station, created_at=created_at,
            summary=json.dumps(summary), body=json.dumps(body)).on_conflict_do_nothing()
        with self._db.begin() as conn:
            conn.execute(insert)

    def get(self, cal_id: str) -> CalibrationRow | None:
        with self._db.read() as conn:
            row = conn.execute(sa.select(calibrations).where(calibrations.c.id == cal_id)).first()
        return None if row is None else _calibration(row._mapping)

    def list(self, *, others: bool = False) -> list[CalibrationRow]:
        """Calibrations, newest first (``others``: the other stations' only)."""
        query = sa.select(calibrations).order_by(calibrations.c.created_at.desc(),
                                                 calibrations.c.id)
        if others:
            query = query.where(calibrations.c.station != self.station)
        with self._db.read() as conn:
            return [_calibration(r._mapping) for r in conn.execute(query)]

    def ids(self) -> set[str]:
        """Ids of this station's calibrations in the history."""
        query = sa.select(calibrations.c.id).where(calibrations.c.station == self.station)
        with self._db.read() as conn:
            return {str(i) for i in conn.execute(query).scalars()}

    def delete(self, cal_id: str) -> None:
        """Forget one of this station's calibrations."""
        with self._db.begin() as conn:
            conn.execute(sa.delete(calibrations).where(calibrations.c.id == cal_id,
                                                       calibrations.c.station == self.station))
