"""Experiments get a task (``design`` or ``control``); controllers' evaluation rollouts get a table.

Release 0.7 adds the step-level control task (``pogo_cli/control``) and with
it two config keys: ``task`` and the ``control`` section. Every experiment
stored before was a design experiment, which never reads the control
section, so its config gets ``task: design`` and the control section 0.7
ships as ``conf/control/pogo.yaml`` (frozen below). Hashes do not change: a
design experiment's identity leaves out ``task`` and ``control``
(pogo_cli/spec.py). Sweeps store no task and are not touched.

A controller (``task: control``) stores, per seed, its final policy's
deterministic rollout from the evaluation start: ``rollout_values`` (run_id,
kind, name, first_index, data), one row per series and chunk of 64 values,
big-endian float64 as in ``episode_values``. ``kind`` ``sample``: t (s), x
(m), xdot (m/s), x_a (m), xdot_a (m/s) at the 1 ms samples; ``period``:
command (m/s^2) and reward per control period. The view
``v_rollout_values`` (experiment_id, run_id, seed, kind, name, idx, value)
is its long form, decoded in plain SQL as 0007's views are. Frozen: stdlib
only, no pogo imports.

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


#: Values per rollout_values row (as episode_values'; chunk_positions holds 0..63).
CHUNK = 64
#: Every byte value once, in order: a byte's value is its position in this blob, less one.
OCTETS = "X'" + "".join(f"{i:02X}" for i in range(256)) + "'"


def _decode(dialect: str, data: str, index: str) -> str:
    """SQL for the float64 at ``index`` of the big-endian blob ``data`` (0007's rule, frozen here)."""
    if dialect == "postgresql":
        return f"pogo_f64({data}, {index})"  # created by 0007_episode_values

    def byte(j: int) -> str:
        return f"(instr(octets.b, substr({data}, 8 * ({index}) + {j + 1}, 1)) - 1)"

    b0, b1 = byte(0), byte(1)
    exponent = f"((({b0} & 127) << 4) | ({b1} >> 4))"
    mantissa = "((" + f"({b1} & 15) << 48)" + "".join(f" | ({byte(j)} << {8 * (7 - j)})" for j in range(2, 8)) + ")"
    return (f"(CASE WHEN {exponent} = 2047 THEN NULL ELSE "
            f"(CASE WHEN {b0} >= 128 THEN -1.0 ELSE 1.0 END) * "
            f"((CASE WHEN {exponent} > 0 THEN 4503599627370496 ELSE 0 END) + {mantissa}) * "
            f"pow(2.0, max({exponent}, 1) - 1075) END)")


def _rollout_view(dialect: str) -> str:
    octets = "" if dialect == "postgresql" else f"CROSS JOIN (SELECT {OCTETS} AS b) AS octets"
    return f"""
CREATE VIEW v_rollout_values AS
SELECT r.experiment_id AS experiment_id, v.run_id AS run_id, r.seed AS seed, v.kind AS kind,
       v.name AS name, v.first_index + p.position AS idx, {_decode(dialect, "v.data", "p.position")} AS value
FROM rollout_values v
JOIN chunk_positions p ON 8 * p.position < length(v.data)
JOIN runs r ON r.id = v.run_id
{octets}
WHERE r.status = 'finished'
"""


def _load(value):
    return json.loads(value) if isinstance(value, str) else value


def upgrade() -> None:
    conn = op.get_bind()
    op.create_table(
        "rollout_values",
        sa.Column("run_id", sa.Integer, sa.ForeignKey("runs.id", ondelete="CASCADE"), primary_key=True),
        sa.Column("kind", sa.String(20), primary_key=True),
        sa.Column("name", sa.String(100), primary_key=True),
        sa.Column("first_index", sa.Integer, primary_key=True),
        sa.Column("data", sa.LargeBinary, nullable=False),
        sqlite_with_rowid=False,
    )
    op.execute(_rollout_view(conn.dialect.name))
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
