"""The history's tables as SQLAlchemy Core sees them (the queries' columns).

The schema itself is made by the Alembic revisions in ``store/migrations/versions/``;
these definitions mirror the head revision and are what the queries are built from.
Times are ISO 8601 text (UTC) and JSON is text, as the history has always kept them,
so a row reads the same from SQLite and from PostgreSQL and copies between them as it
is. On PostgreSQL text columns compare in byte order (``COLLATE "C"``), as SQLite's
``BINARY``: ``ORDER BY created_at`` and ``ORDER BY part, name`` give the same order on
both.
"""

from __future__ import annotations

import sqlalchemy as sa


def text() -> sa.types.TypeEngine[str]:
    """A text column: SQLite TEXT; PostgreSQL TEXT in byte order (``COLLATE "C"``)."""
    return sa.Text().with_variant(sa.Text(collation="C"), "postgresql")


metadata = sa.MetaData()

runs = sa.Table(
    "runs", metadata,
    sa.Column("id", text(), primary_key=True),
    sa.Column("created_at", text(), nullable=False),
    sa.Column("started_at", text()),
    sa.Column("ended_at", text()),
    sa.Column("part", text(), nullable=False),
    sa.Column("mode", text(), nullable=False),
    sa.Column("controller", text(), nullable=False),
    sa.Column("exposure_ms", sa.Float(), nullable=False),
    sa.Column("label", text()),
    sa.Column("config", text(), nullable=False),
    sa.Column("status", text(), nullable=False),
    sa.Column("progress", sa.Float(), nullable=False, server_default="0"),
    sa.Column("frames", sa.Integer(), nullable=False, server_default="0"),
    sa.Column("points", sa.Integer(), nullable=False, server_default="0"),
    sa.Column("metrics", text(), nullable=False, server_default="{}"),
    sa.Column("error", text()),
    sa.Column("comparison_id", text()),
    sa.Column("station", text(), nullable=False, server_default=""),
)

recipes = sa.Table(
    "recipes", metadata,
    sa.Column("id", text(), primary_key=True),
    sa.Column("part", text(), nullable=False),
    sa.Column("name", text(), nullable=False),
    sa.Column("setup", text(), nullable=False),
    sa.Column("created_at", text(), nullable=False),
    sa.Column("updated_at", text(), nullable=False),
    sa.UniqueConstraint("part", "name"),
)

jobs = sa.Table(
    "jobs", metadata,
    sa.Column("id", text(), primary_key=True),
    sa.Column("name", text(), nullable=False),
    sa.Column("part", text(), nullable=False),
    sa.Column("body", text(), nullable=False),
    sa.Column("created_at", text(), nullable=False),
)

job_runs = sa.Table(
    "job_runs", metadata,
    sa.Column("run_id", text(), primary_key=True),
    sa.Column("job_id", text(), nullable=False),
    sa.Column("created_at", text(), nullable=False),
    sa.Column("measured_at", text()),
    sa.Column("ok", sa.Integer()),
    sa.Column("result", text()),
)

calibrations = sa.Table(
    "calibrations", metadata,
    sa.Column("id", text(), primary_key=True),
    sa.Column("station", text(), nullable=False),
    sa.Column("created_at", text(), nullable=False),
    sa.Column("summary", text(), nullable=False),
    sa.Column("body", text(), nullable=False),
)

HISTORY: tuple[sa.Table, ...] = (runs, recipes, jobs, job_runs, calibrations)
"""Every table of the history, in the order a copy writes them."""
