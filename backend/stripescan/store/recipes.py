"""Recipes: run setups saved under a name per part, in the run database's ``recipes`` table.

A recipe is the body of a scan (the API's ScanCreate fields, as JSON) with a name; a
part has at most one recipe of a name (saving it again replaces its setup and keeps
its id). Ids are uuid4 hex, like the runs'.
"""

from __future__ import annotations

import json
import sqlite3
import threading
from dataclasses import dataclass
from datetime import datetime
from typing import Any

SCHEMA = """
CREATE TABLE IF NOT EXISTS recipes (
    id          TEXT PRIMARY KEY,
    part        TEXT NOT NULL,
    name        TEXT NOT NULL,
    setup       TEXT NOT NULL,
    created_at  TEXT NOT NULL,
    updated_at  TEXT NOT NULL,
    UNIQUE (part, name)
);
CREATE INDEX IF NOT EXISTS recipes_part ON recipes (part);
"""


@dataclass(frozen=True)
class Recipe:
    """A saved run setup.

    Attributes:
        id: uuid4 hex.
        part: the part it is for.
        name: the operator's name for it (unique per part).
        setup: the scan body (ScanCreate fields).
        created_at: when it was first saved (UTC).
        updated_at: when it was last saved (UTC).
    """

    id: str
    part: str
    name: str
    setup: dict[str, Any]
    created_at: datetime
    updated_at: datetime


def _recipe(row: sqlite3.Row) -> Recipe:
    return Recipe(id=row["id"], part=row["part"], name=row["name"],
                  setup=json.loads(row["setup"]),
                  created_at=datetime.fromisoformat(row["created_at"]),
                  updated_at=datetime.fromisoformat(row["updated_at"]))


class RecipeBook:
    """The recipes of one run database (it shares the store's connection and lock).

    Args:
        db: the store's connection (autocommit, ``sqlite3.Row`` rows).
        lock: the store's lock, held around every statement.
    """

    def __init__(self, db: sqlite3.Connection, lock: threading.RLock) -> None:
        self._db = db
        self._lock = lock
        with self._lock:
            self._db.executescript(SCHEMA)

    def save(self, recipe_id: str, part: str, name: str, setup: dict[str, Any],
             now: datetime) -> Recipe:
        """Save a setup under ``name`` for ``part`` (replacing the setup of that name,
        which keeps its id); the recipe as stored."""
        stamp = now.isoformat()
        with self._lock:
            self._db.execute(
                "INSERT INTO recipes (id, part, name, setup, created_at, updated_at) "
                "VALUES (?, ?, ?, ?, ?, ?) ON CONFLICT (part, name) DO UPDATE SET "
                "setup = excluded.setup, updated_at = excluded.updated_at",
                (recipe_id, part, name, json.dumps(setup), stamp, stamp))
            row = self._db.execute("SELECT * FROM recipes WHERE part = ? AND name = ?",
                                   (part, name)).fetchone()
        return _recipe(row)

    def get(self, recipe_id: str) -> Recipe | None:
        with self._lock:
            row = self._db.execute("SELECT * FROM recipes WHERE id = ?", (recipe_id,)).fetchone()
        return None if row is None else _recipe(row)

    def list(self, part: str | None = None) -> list[Recipe]:
        """Recipes (of one part), by part then name."""
        with self._lock:
            if part is None:
                rows = self._db.execute("SELECT * FROM recipes ORDER BY part, name").fetchall()
            else:
                rows = self._db.execute("SELECT * FROM recipes WHERE part = ? ORDER BY name",
                                        (part,)).fetchall()
        return [_recipe(r) for r in rows]

    def delete(self, recipe_id: str) -> bool:
        """Delete a recipe; False when there was none."""
        with self._lock:
            cur = self._db.execute("DELETE FROM recipes WHERE id = ?", (recipe_id,))
        return cur.rowcount > 0

    def delete_part(self, part: str) -> int:
        """Delete every recipe of a part; how many."""
        with self._lock:
            cur = self._db.execute("DELETE FROM recipes WHERE part = ?", (part,))
        return cur.rowcount
