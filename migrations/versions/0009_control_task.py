"""Experiments get a task: ``task: design`` (the paper's) or ``task: control`` (a learned controller).

Release 0.7 adds the step-level control task (``pogo_cli/control``) and with
it two config keys: ``task`` and the ``control`` section. Every experiment
stored before was a design experiment, which never reads the control
section, so its config gets ``task: design`` and the control section 0.7
ships as ``conf/control/pogo.yaml`` (frozen below). Hashes do not change: a
design experiment's identity leaves out ``task`` and ``control``
(pogo_cli/spec.py). Sweeps store no task and are not touched. Frozen:
stdlib only, no pogo imports.

Revision ID: 0009_control_task
Revises: 0008_td3_backend
Create Date: 2026-12-16
"""
import json

import sqlalchemy as sa
from alembic import op

revision = "0009_control_task"
down_revision = "0008_td3_backend"
branch_labels = None
depends_on = None

#: The task of every experiment before this revision.
STORED_TASK = "design"
#: conf/control/pogo.yaml of release 0.7.
STORED_CONTROL = {"name": "pogo", "dt": 0.01, "horizon": 1.0, "travel": 0.008, "actuator_start": 0.0,
                  "actuator_start_training": "fixed", "rod_start": "rest", "landings": None,
                  "reward": "max_height", "height_scale": 0.1, "observe_design": False}


def _load(value):
    return json.loads(value) if isinstance(value, str) else value


def upgrade() -> None:
    conn = op.get_bind()
    set_config = "config = CAST(:c AS jsonb)" if conn.dialect.name == "postgresql" else "config = :c"
    for row_id, stored in conn.execute(sa.text("SELECT id, config FROM experiments ORDER BY id")).all():
        config = _load(stored)
        if not isinstance(config, dict) or "agent" not in config or "task" in config:
            continue
        config["task"] = STORED_TASK
        config.setdefault("control", dict(STORED_CONTROL))
        conn.execute(sa.text(f"UPDATE experiments SET {set_config} WHERE id = :i"),
                     {"c": json.dumps(config), "i": row_id})


def downgrade() -> None:
    raise NotImplementedError("0009_control_task has no downgrade: restore a copy of the database "
                              "made before the upgrade")
