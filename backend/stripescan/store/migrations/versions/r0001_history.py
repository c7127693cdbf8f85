"""The history as the store kept it before Alembic (runs, recipes, jobs, job_runs).

The tables the hand-written store made with ``CREATE TABLE IF NOT EXISTS`` at start-up
(up to fac32bf). A history made by that store has no ``alembic_version`` yet: this
revision runs on it too and makes only the tables that are missing, as that store did,
so every row it holds stays as it is.

Revision ID: 0001
Revises:
Create Date: 2026-12-25
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

from stripescan.store.tables import text

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None


def _runs() -> None:
    op.create_table(
        "runs",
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
    )
    for name, column in (("runs_status", "status"), ("runs_part", "part"),
                         ("runs_created", "created_at"), ("runs_comparison", "comparison_id")):
        op.create_index(name, "runs", [column])


def _recipes() -> None:
    op.create_table(
        "recipes",
        sa.Column("id", text(), primary_key=True),
        sa.Column("part", text(), nullable=False),
        sa.Column("name", text(), nullable=False),
        sa.Column("setup", text(), nullable=False),
        sa.Column("created_at", text(), nullable=False),
        sa.Column("updated_at", text(), nullable=False),
        sa.UniqueConstraint("part", "name"),
    )
    op.create_index("recipes_part", "recipes", ["part"])


def _jobs() -> None:
    op.create_table(
        "jobs",
        sa.Column("id", text(), primary_key=True),
        sa.Column("name", text(), nullable=False),
        sa.Column("part", text(), nullable=False),
        sa.Column("body", text(), nullable=False),
        sa.Column("created_at", text(), nullable=False),
    )


def _job_runs() -> None:
    op.create_table(
        "job_runs",
        sa.Column("run_id", text(), primary_key=True),
        sa.Column("job_id", text(), nullable=False),
        sa.Column("created_at", text(), nullable=False),
        sa.Column("measured_at", text()),
        sa.Column("ok", sa.Integer()),
        sa.Column("result", text()),
    )
    op.create_index("job_runs_job", "job_runs", ["job_id", "created_at"])


def upgrade() -> None:
    present = set(sa.inspect(op.get_bind()).get_table_names())
    for name, make in (("runs", _runs), ("recipes", _recipes), ("jobs", _jobs),
                       ("job_runs", _job_runs)):
        if name not in present:
            make()


def downgrade() -> None:
    for name in ("job_runs", "jobs", "recipes", "runs"):
        op.drop_table(name)
