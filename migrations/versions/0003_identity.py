"""Normalised experiment identity, and the pogo version of each run.

Release 0.1.0 hashed the config as typed: `episodes=3.0` and `episodes=3`, or
`space.spring_k.high=11520` and `11520.0`, made two experiments. From 0.2.0 the
hash is of the validated, normalised config. This migration recomputes every
stored experiment's and sweep's hash, so rerunning the command that made an
experiment resumes it. Where two stored experiments turn out to be the same
one, the oldest takes the hash (later runs resume it) and the others keep
every row under a hash of their own.

The hashes come from migrations/frozen/identity_0004.py, frozen (no import of
pogo): what this revision has computed since 0.3.0, whose identity it used
(a config is upgraded to the 0.3.0 format before it is hashed, so 0004
recomputes the same hashes).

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


def _frozen(name: str):
    """A module of migrations/frozen/: code this revision needs, frozen when it was written.

    Loaded by path (migrations/ is no package), so a revision never runs pogo's
    current application code and never changes when the application does.
    """
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "frozen" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"pogo_migrations_frozen_{name}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def upgrade() -> None:
    identity = _frozen("identity_0004")
    with op.batch_alter_table("runs") as batch:
        batch.add_column(sa.Column("pogo_version", sa.String(50), nullable=True))
    conn = op.get_bind()
    conn.execute(sa.text(
        "UPDATE runs SET pogo_version = (SELECT x.pogo_version FROM experiments x "
        "WHERE x.id = runs.experiment_id)"))
    identity.rehash(conn, "experiments", identity.stored_identity_hash)
    identity.rehash(conn, "sweeps", identity.stored_sweep_hash)


def downgrade() -> None:
    with op.batch_alter_table("runs") as batch:
        batch.drop_column("pogo_version")
