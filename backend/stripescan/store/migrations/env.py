"""Alembic's entry: the history's revisions run on the connection the store hands over
(``config.attributes["connection"]``, see store/migrate.py), or on ``sqlalchemy.url``
when Alembic's own command line runs them."""

from __future__ import annotations

import sqlalchemy as sa
from alembic import context

from stripescan.store.tables import metadata

config = context.config


def _run(connection: sa.Connection) -> None:
    context.configure(connection=connection, target_metadata=metadata,
                      render_as_batch=connection.dialect.name == "sqlite")
    with context.begin_transaction():
        context.run_migrations()


connection = config.attributes.get("connection")
if connection is not None:
    _run(connection)
else:  # `alembic -x ... upgrade head` by hand, with sqlalchemy.url set
    engine = sa.create_engine(config.get_main_option("sqlalchemy.url") or "")
    with engine.begin() as conn:
        _run(conn)
