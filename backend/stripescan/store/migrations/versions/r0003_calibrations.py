"""The stations' calibrations in the history (``calibrations``): what the listing shows
and each calibration.json, so every station of a shared history sees every station's
calibrations. The files (views, images, points) stay in the data folder that made them
(service/calibrations.py); a station's calibrations made before this revision are
added at its next start.

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-25
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

from stripescan.store.tables import text

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "calibrations",
        sa.Column("id", text(), primary_key=True),
        sa.Column("station", text(), nullable=False),
        sa.Column("created_at", text(), nullable=False),
        sa.Column("summary", text(), nullable=False),
        sa.Column("body", text(), nullable=False),
    )
    op.create_index("calibrations_station", "calibrations", ["station"])


def downgrade() -> None:
    op.drop_table("calibrations")
