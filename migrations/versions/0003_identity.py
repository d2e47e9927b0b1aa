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
import hashlib
import json

import sqlalchemy as sa
from alembic import op

revision = "0003_identity"
down_revision = "0002_sweeps"
branch_labels = None
depends_on = None


def _load(value):
    return json.loads(value) if isinstance(value, str) else value


def _rehash(conn, table: str, new_hash) -> None:
    rows = conn.execute(sa.text(f"SELECT id, config, config_hash FROM {table} ORDER BY id")).all()
    wanted: dict[int, str] = {}
    owners: dict[str, int] = {}
    for row_id, config, old in rows:
        fresh = new_hash(_load(config)) or old
        if fresh in owners:
            # Same identity as an older row: keep this one's rows, under a hash of its own.
            fresh = hashlib.sha256(f"{fresh}:duplicate:{row_id}".encode()).hexdigest()
        owners[fresh] = row_id
        wanted[row_id] = fresh
    # Two passes, so that no intermediate state collides on the unique hash.
    for row_id in wanted:
        conn.execute(sa.text(f"UPDATE {table} SET config_hash = :h WHERE id = :i"),
                     {"h": f"migrating-{row_id}", "i": row_id})
    for row_id, fresh in wanted.items():
        conn.execute(sa.text(f"UPDATE {table} SET config_hash = :h WHERE id = :i"),
                     {"h": fresh, "i": row_id})


def upgrade() -> None:
    from pogo_cli.spec import stored_identity_hash
    from pogo_cli.sweep import stored_sweep_hash

    with op.batch_alter_table("runs") as batch:
        batch.add_column(sa.Column("pogo_version", sa.String(50), nullable=True))
    conn = op.get_bind()
    conn.execute(sa.text(
        "UPDATE runs SET pogo_version = (SELECT x.pogo_version FROM experiments x "
        "WHERE x.id = runs.experiment_id)"))
    _rehash(conn, "experiments", stored_identity_hash)
    _rehash(conn, "sweeps", stored_sweep_hash)


def downgrade() -> None:
    with op.batch_alter_table("runs") as batch:
        batch.drop_column("pogo_version")
