"""Alembic environment. pogo builds the Alembic config in code (pogo_cli.store.migrate)."""
