"""TD3's backend becomes part of an experiment's config: ``agent.backend``.

Release 0.6 computes TD3's gradient step either with stable-baselines3's own
``TD3.train`` (``sb3``, the reference) or with the same update fused
(``fused``). Every TD3 experiment stored before ran SB3's, so its config gets
``agent.backend: sb3``. Hashes do not change: an identity leaves out
``agent.backend`` when it is ``sb3`` (pogo_cli/spec.py), so ``pogo run ...
agent.backend=sb3`` resumes every experiment stored before, and a fused
experiment is another experiment. Other learners' rows are not touched.
Frozen: stdlib only, no pogo imports.

Revision ID: 0008_td3_backend
Revises: 0007_episode_values
Create Date: 2026-12-16
"""
import json

import sqlalchemy as sa
from alembic import op

revision = "0008_td3_backend"
down_revision = "0007_episode_values"
branch_labels = None
depends_on = None

#: What every TD3 experiment before this revision ran.
STORED_BACKEND = "sb3"


def _load(value):
    return json.loads(value) if isinstance(value, str) else value


def upgrade() -> None:
    conn = op.get_bind()
    set_config = "config = CAST(:c AS jsonb)" if conn.dialect.name == "postgresql" else "config = :c"
    for row_id, stored in conn.execute(sa.text("SELECT id, config FROM experiments ORDER BY id")).all():
        config = _load(stored)
        agent = config.get("agent") if isinstance(config, dict) else None
        if not isinstance(agent, dict) or agent.get("name") != "td3" or "backend" in agent:
            continue
        agent["backend"] = STORED_BACKEND
        conn.execute(sa.text(f"UPDATE experiments SET {set_config} WHERE id = :i"),
                     {"c": json.dumps(config), "i": row_id})


def downgrade() -> None:
    raise NotImplementedError("0008_td3_backend has no downgrade: restore a copy of the database "
                              "made before the upgrade")
