"""PostgreSQL: JSON columns become JSONB (indexable, compared by value). SQLite: nothing changes.

The earlier migrations create portable JSON columns; on PostgreSQL this
converts them in place, inside the same transaction as everything else
(PostgreSQL's DDL is transactional).

Revision ID: 0006_postgresql
Revises: 0005_recommendations
Create Date: 2026-12-14
"""
import sqlalchemy as sa
from alembic import op
from sqlalchemy.dialects import postgresql

revision = "0006_postgresql"
down_revision = "0005_recommendations"
branch_labels = None
depends_on = None

#: (table, column) of every JSON column.
JSON_COLUMNS = (("experiments", "config"), ("experiments", "versions"), ("sweeps", "config"),
                ("optima", "config"), ("optima", "design"))


def upgrade() -> None:
    if op.get_bind().dialect.name != "postgresql":
        return
    for table, column in JSON_COLUMNS:
        op.alter_column(table, column, type_=postgresql.JSONB(), existing_type=sa.JSON(),
                        postgresql_using=f"{column}::jsonb")


def downgrade() -> None:
    if op.get_bind().dialect.name != "postgresql":
        return
    for table, column in JSON_COLUMNS:
        op.alter_column(table, column, type_=sa.JSON(), existing_type=postgresql.JSONB(),
                        postgresql_using=f"{column}::json")
