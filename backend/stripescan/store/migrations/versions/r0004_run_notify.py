"""Every change of a run row is announced (PostgreSQL only): a trigger on ``runs`` sends
``NOTIFY stripescan_runs`` with the run's id, its station, what happened and its status,
so each station's runs feed shows the other stations' runs live
(store/notify.py, service/stations.py). On SQLite this revision does nothing.

The trigger fires after each insert, update and delete of a row, in the writer's
transaction: PostgreSQL delivers the notification when that transaction commits (never
before the row is there, never when it rolls back), and in commit order. A trigger, not
the store's write paths: it announces every writer of the table, the store's paths that
exist and those added later, ``stripescan db copy`` and an operator's SQL alike.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-25
"""

from __future__ import annotations

from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None

CHANNEL = "stripescan_runs"
"""The channel (store/notify.py ``CHANNEL``; a revision keeps its own copy: it stays as
it ran)."""

FUNCTION = f"""
CREATE OR REPLACE FUNCTION stripescan_run_notify() RETURNS trigger AS $$
DECLARE
    changed record;
BEGIN
    IF TG_OP = 'DELETE' THEN
        changed := OLD;
    ELSE
        changed := NEW;
    END IF;
    PERFORM pg_notify('{CHANNEL}', json_build_object(
        'id', changed.id,
        'station', changed.station,
        'op', lower(TG_OP),
        'status', CASE WHEN TG_OP = 'DELETE' THEN NULL ELSE NEW.status END,
        'was', CASE WHEN TG_OP = 'INSERT' THEN NULL ELSE OLD.status END
    )::text);
    RETURN NULL;
END;
$$ LANGUAGE plpgsql
"""


def upgrade() -> None:
    if op.get_bind().dialect.name != "postgresql":
        return
    op.execute(FUNCTION)
    op.execute("DROP TRIGGER IF EXISTS runs_notify ON runs")
    op.execute("CREATE TRIGGER runs_notify AFTER INSERT OR UPDATE OR DELETE ON runs "
               "FOR EACH ROW EXECUTE FUNCTION stripescan_run_notify()")


def downgrade() -> None:
    if op.get_bind().dialect.name != "postgresql":
        return
    op.execute("DROP TRIGGER IF EXISTS runs_notify ON runs")
    op.execute("DROP FUNCTION IF EXISTS stripescan_run_notify()")
