"""Each run names its workstation (``runs.station``), for a history several stations share.

The runs a history holds already were made by the station that upgrades it (its own
data folder's history): they take its name (``config.attributes["station"]``, see
store/migrate.py; the host name when Alembic's own command line runs this).

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-25
"""

from __future__ import annotations

import platform

import sqlalchemy as sa
from alembic import context, op

from stripescan.store.tables import text

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    station = context.config.attributes.get("station") or platform.node() or "station"
    op.add_column("runs", sa.Column("station", text(), nullable=False, server_default=""))
    op.execute(sa.text("UPDATE runs SET station = :station").bindparams(station=station))
    op.create_index("runs_station", "runs", ["station", "status"])


def downgrade() -> None:
    op.drop_index("runs_station", "runs")
    with op.batch_alter_table("runs") as batch:
        batch.drop_column("station")
