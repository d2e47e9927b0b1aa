"""Alembic environment for pogo.

pogo builds the Alembic config in code (pogo_cli.store.migrate) and passes an
open connection in ``config.attributes["connection"]``; this file only runs
the migrations on it. SQLite needs batch mode for ALTER TABLE.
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
    context.run_migrations()
