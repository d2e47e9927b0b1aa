"""Design-space sweeps: sweeps and sweep_points.

Revision ID: 0002_sweeps
Revises: 0001_initial
Create Date: 2026-12-13
"""
from alembic import op
import sqlalchemy as sa

revision = "0002_sweeps"
down_revision = "0001_initial"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "sweeps",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("space", sa.String(100), nullable=False),
        sa.Column("resolution", sa.Integer, nullable=False),
        sa.Column("config_hash", sa.String(64), nullable=False, unique=True),
        sa.Column("config", sa.JSON, nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("pogo_version", sa.String(50), nullable=False),
        sa.Column("wall_s", sa.Float, nullable=False),
    )
    op.create_table(
        "sweep_points",
        sa.Column("sweep_id", sa.Integer, sa.ForeignKey("sweeps.id", ondelete="CASCADE"),
                  primary_key=True),
        sa.Column("point", sa.Integer, primary_key=True),
        sa.Column("spring_k", sa.Float, nullable=False),
        sa.Column("zeta", sa.Float, nullable=False),
        sa.Column("height", sa.Float, nullable=False),
    )


def downgrade() -> None:
    op.drop_table("sweep_points")
    op.drop_table("sweeps")
