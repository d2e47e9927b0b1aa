"""Normalised experiment identity, and the pogo version of each run.

Release 0.1.0 hashed the config as typed: `episodes=3.0` and `episodes=3`, or
`space.spring_k.high=11520` and `11520.0`, made two experiments. From 0.2.0 the
hash is of the validated, normalised config. This migration recomputes every
stored experiment's and sweep's hash the way this pogo does, so rerunning the
command that made an experiment resumes it. Where two stored experiments turn
out to be the same one, the oldest takes the hash (later runs resume it) and
the others keep every row under a hash of their own.

runs.pogo_version records the pogo that trained each run; existing runs get
their experiment's version (the release that trained them).

Revision ID: 0003_identity
Revises: 0002_sweeps
Create Date: 2026-12-13
"""
import sqlalchemy as sa
from alembic import op

revision = "0003_identity"
down_revision = "0002_sweeps"
branch_labels = None
depends_on = None


def upgrade() -> None:
    from pogo_cli.spec import stored_identity_hash
    from pogo_cli.store.rehash import rehash
    from pogo_cli.sweep import stored_sweep_hash

    with op.batch_alter_table("runs") as batch:
        batch.add_column(sa.Column("pogo_version", sa.String(50), nullable=True))
    conn = op.get_bind()
    conn.execute(sa.text(
        "UPDATE runs SET pogo_version = (SELECT x.pogo_version FROM experiments x "
        "WHERE x.id = runs.experiment_id)"))
    rehash(conn, "experiments", stored_identity_hash)
    rehash(conn, "sweeps", stored_sweep_hash)


def downgrade() -> None:
    with op.batch_alter_table("runs") as batch:
        batch.drop_column("pogo_version")
