"""Recipes: run setups saved under a name per part, in the run database's ``recipes`` table.

A recipe is the body of a scan (the API's ScanCreate fields, as JSON) with a name; a
part has at most one recipe of a name (saving it again replaces its setup and keeps
its id). Ids are uuid4 hex, like the runs'.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime
from typing import Any

import sqlalchemy as sa

from stripescan.store.engine import Database
from stripescan.store.tables import recipes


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


def _recipe(row: Mapping[Any, Any]) -> Recipe:
    return Recipe(id=row["id"], part=row["part"], name=row["name"],
                  setup=json.loads(row["setup"]),
                  created_at=datetime.fromisoformat(row["created_at"]),
                  updated_at=datetime.fromisoformat(row["updated_at"]))


class RecipeBook:
    """The recipes of one run database (it shares the store's engine and lock)."""

    def __init__(self, db: Database) -> None:
        self._db = db

    def save(self, recipe_id: str, part: str, name: str, setup: dict[str, Any],
             now: datetime) -> Recipe:
        """Save a setup under ``name`` for ``part`` (replacing the setup of that name,
        which keeps its id); the recipe as stored."""
        stamp = now.isoformat()
        insert = self._db.insert(recipes).values(
            id=recipe_id, part=part, name=name, setup=json.dumps(setup), created_at=stamp,
            updated_at=stamp)
        insert = insert.on_conflict_do_update(
            index_elements=["part", "name"],
            set_={"setup": insert.excluded.setup, "updated_at": insert.excluded.updated_at})
        with self._db.begin() as conn:
            conn.execute(insert)
            row = conn.execute(sa.select(recipes).where(
                recipes.c.part == part, recipes.c.name == name)).one()
        return _recipe(row._mapping)

    def get(self, recipe_id: str) -> Recipe | None:
        with self._db.read() as conn:
            row = conn.execute(sa.select(recipes).where(recipes.c.id == recipe_id)).first()
        return None if row is None else _recipe(row._mapping)

    def list(self, part: str | None = None) -> list[Recipe]:
        """Recipes (of one part), by part then name."""
        query = sa.select(recipes)
        if part is None:
            query = query.order_by(recipes.c.part, recipes.c.name)
        else:
            query = query.where(recipes.c.part == part).order_by(recipes.c.name)
        with self._db.read() as conn:
            rows = conn.execute(query).all()
        return [_recipe(r._mapping) for r in rows]

    def delete(self, recipe_id: str) -> bool:
        """Delete a recipe; False when there was none."""
        with self._db.begin() as conn:
            cur = conn.execute(sa.delete(recipes).where(recipes.c.id == recipe_id))
        return cur.rowcount > 0

    def delete_part(self, part: str) -> int:
        """Delete every recipe of a part; how many."""
        with self._db.begin() as conn:
            cur = conn.execute(sa.delete(recipes).where(recipes.c.part == part))
        return int(cur.rowcount)
