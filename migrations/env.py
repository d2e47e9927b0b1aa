"""Alembic environment for pogo.

pogo builds the Alembic config in code (pogo_cli.store.migrate) and passes an
open connection in ``config.attributes["connection"]``; this file only runs
the migrations on it. SQLite needs batch mode for ALTER TABLE; PostgreSQL
runs them in one transaction (transactional DDL) under an advisory lock.
"""

from alembic import context

from pogo_cli.store.migrate import VERSION_TABLE

connection = context.config.attributes["connection"]
context.configure(
    connection=connection,
    target_metadata=None,
    version_table=VERSION_TABLE,
    render_as_batch=connection.dialect.name == "sqlite",
)
with context.begin_transaction():
    if connection.dialect.name == "postgresql":
        # Two `pogo db upgrade` at once: the second waits here, inside its
        # transaction, and Alembic then reads the version the first committed.
        from sqlalchemy import text

        from pogo_cli.store.migrate import ADVISORY_LOCK_KEY

        connection.execute(text("SELECT pg_advisory_xact_lock(:k)"), {"k": ADVISORY_LOCK_KEY + 1})
    context.run_migrations()
