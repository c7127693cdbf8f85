"""The history's schema brought to the newest revision (Alembic), and a history copied
from one database into another (``stripescan db upgrade``, ``stripescan db copy``).

The revisions are in ``store/migrations/versions/``, one a schema change, the first the
schema of the store before Alembic. ``upgrade`` runs on PostgreSQL under an advisory
lock, so two stations starting at once on an empty shared database migrate it once.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import sqlalchemy as sa
from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory

from stripescan.store.tables import HISTORY

MIGRATIONS = Path(__file__).resolve().parent / "migrations"
BATCH = 1000
"""Rows a copy writes per statement."""
UPGRADE_LOCK = 27_0001
"""The PostgreSQL advisory lock key ``upgrade`` holds (issue 27, revision 1)."""


def alembic_config() -> Config:
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS))
    return config


def head() -> str:
    """The newest revision."""
    found = ScriptDirectory.from_config(alembic_config()).get_current_head()
    assert found is not None
    return found


def current(engine: sa.Engine) -> str | None:
    """The revision a database is at (None: not migrated by Alembic yet)."""
    with engine.connect() as conn:
        return MigrationContext.configure(conn).get_current_revision()


def upgrade(engine: sa.Engine, revision: str = "head", *, station: str | None = None) -> None:
    """Bring the database to ``revision`` (every row kept; a history of the store before
    Alembic is taken from its tables as they are; ``station``: the name its runs take
    when they get one, revision 0002)."""
    config = alembic_config()
    config.attributes["station"] = station
    with engine.begin() as conn:
        if conn.dialect.name == "postgresql":
            conn.exec_driver_sql(f"SELECT pg_advisory_xact_lock({UPGRADE_LOCK})")
        config.attributes["connection"] = conn
        command.upgrade(config, revision)


@dataclass(frozen=True)
class Copied:
    """What a copy did to one table."""

    table: str
    copied: int
    """Rows written."""
    present: int
    """Rows the target had already (the same key): left as they were."""


def copy_history(source: sa.Engine, target: sa.Engine, *,
                 station: str | None = None) -> list[Copied]:
    """Copy every row of the source's history into the target, both brought to the
    newest revision first (``station``: the source's, for its runs that have none yet);
    rows whose key the target has already are left (a copy made again writes nothing).
    One transaction: the target has all of it or none."""
    upgrade(source, station=station)
    upgrade(target, station=station)
    done: list[Copied] = []
    with source.connect() as src, target.begin() as dst:
        for table in HISTORY:
            rows = [dict(r._mapping) for r in src.execute(sa.select(table))]
            # RETURNING says which rows went in (a driver's rowcount may not); in
            # batches, as one statement of many rows each (SQLAlchemy's insertmanyvalues)
            insert = _insert(dst, table).returning(*table.primary_key.columns)
            copied = sum(len(dst.execute(insert, rows[i:i + BATCH]).all())
                         for i in range(0, len(rows), BATCH))
            done.append(Copied(table.name, copied, len(rows) - copied))
    return done


def count_rows(engine: sa.Engine) -> dict[str, int]:
    """Rows of each table of the history (a table not made yet: 0)."""
    present = set(sa.inspect(engine).get_table_names())
    with engine.connect() as conn:
        return {t.name: int(conn.execute(sa.select(sa.func.count()).select_from(t)).scalar_one())
                if t.name in present else 0 for t in HISTORY}


def _insert(conn: sa.Connection, table: sa.Table) -> sa.Insert:
    if conn.dialect.name == "postgresql":
        from sqlalchemy.dialects.postgresql import insert as pg_insert

        return pg_insert(table).on_conflict_do_nothing()
    from sqlalchemy.dialects.sqlite import insert as sqlite_insert

    return sqlite_insert(table).on_conflict_do_nothing()
