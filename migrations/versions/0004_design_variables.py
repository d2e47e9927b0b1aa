"""Design spaces as data: any number of design variables per episode.

- ``experiment_variables``: each experiment's design variables, in action
  order (name, target key, bounds, unit).
- ``episode_designs``: per episode, the value of every variable that is not
  the spring constant or the damping ratio (those stay in ``episodes.spring_k``
  and ``episodes.zeta``, which always hold the values simulated, so every
  existing query keeps working).
- ``optima``: ground truth of a (space, model, command, reward): the best
  design found by a global optimiser, its height and reward value, the method,
  the evaluations it spent and its time.
- view ``v_design_values``: the long form (experiment_id, run_id, seed,
  episode, variable, target, position, value) of every variable of every episode.

Stored configs move to 0.3.0's format (spaces as named variables with a
target and unit; the model's nominal spring_k and zeta), and every hash is
recomputed, so experiments made before stay resumable. The format upgrade
and the hashes are migrations/frozen/identity_0004.py (frozen: never edited).

Revision ID: 0004_design_variables
Revises: 0003_identity
Create Date: 2026-12-13
"""
import json

import sqlalchemy as sa
from alembic import op

revision = "0004_design_variables"
down_revision = "0003_identity"
branch_labels = None
depends_on = None

V_DESIGN_VALUES = """
CREATE VIEW v_design_values AS
SELECT r.experiment_id AS experiment_id, e.run_id AS run_id, r.seed AS seed, e.episode AS episode,
       v.name AS variable, v.target AS target, v.position AS position,
       CASE v.target WHEN 'model.spring_k' THEN e.spring_k
                     WHEN 'model.zeta' THEN e.zeta
                     ELSE d.value END AS value
FROM episodes e
JOIN runs r ON r.id = e.run_id
JOIN experiment_variables v ON v.experiment_id = r.experiment_id
LEFT JOIN episode_designs d ON d.run_id = e.run_id AND d.episode = e.episode AND d.variable = v.name
"""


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
    op.create_table(
        "experiment_variables",
        sa.Column("experiment_id", sa.Integer, sa.ForeignKey("experiments.id", ondelete="CASCADE"),
                  primary_key=True),
        sa.Column("position", sa.Integer, primary_key=True),
        sa.Column("name", sa.String(100), nullable=False),
        sa.Column("target", sa.String(100), nullable=False),
        sa.Column("low", sa.Float, nullable=False),
        sa.Column("high", sa.Float, nullable=False),
        sa.Column("unit", sa.String(20), nullable=False),
        sa.UniqueConstraint("experiment_id", "name", name="uq_experiment_variables_name"),
    )
    op.create_table(
        "episode_designs",
        sa.Column("run_id", sa.Integer, primary_key=True),
        sa.Column("episode", sa.Integer, primary_key=True),
        sa.Column("variable", sa.String(100), primary_key=True),
        sa.Column("value", sa.Float, nullable=False),
        sa.ForeignKeyConstraint(["run_id", "episode"], ["episodes.run_id", "episodes.episode"],
                                ondelete="CASCADE"),
    )
    op.create_table(
        "optima",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("space", sa.String(100), nullable=False),
        sa.Column("reward", sa.String(100), nullable=False),
        sa.Column("config_hash", sa.String(64), nullable=False, unique=True),
        sa.Column("config", sa.JSON, nullable=False),
        sa.Column("design", sa.JSON, nullable=False),
        sa.Column("height", sa.Float, nullable=False),
        sa.Column("value", sa.Float, nullable=False),
        sa.Column("method", sa.String(100), nullable=False),
        sa.Column("evaluations", sa.Integer, nullable=False),
        sa.Column("wall_s", sa.Float, nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("pogo_version", sa.String(50), nullable=False),
    )
    conn = op.get_bind()
    for table in ("experiments", "sweeps"):
        for row_id, config in conn.execute(sa.text(f"SELECT id, config FROM {table}")).all():
            upgraded = identity.upgrade_stored_config(identity.load_json(config))
            conn.execute(sa.text(f"UPDATE {table} SET config = :c WHERE id = :i"),
                         {"c": json.dumps(upgraded), "i": row_id})
            if table != "experiments":
                continue
            space = upgraded.get("space") or {}
            variables = [(k, v) for k, v in space.items() if k != "name" and isinstance(v, dict)]
            for position, (name, variable) in enumerate(variables):
                conn.execute(sa.text(
                    "INSERT INTO experiment_variables (experiment_id, position, name, target, low, high, unit) "
                    "VALUES (:e, :p, :n, :t, :lo, :hi, :u)"),
                    {"e": row_id, "p": position, "n": name, "t": variable["target"],
                     "lo": variable["low"], "hi": variable["high"], "u": variable["unit"]})
    identity.rehash(conn, "experiments", identity.stored_identity_hash)
    identity.rehash(conn, "sweeps", identity.stored_sweep_hash)
    op.execute(V_DESIGN_VALUES)


def downgrade() -> None:
    op.execute("DROP VIEW v_design_values")
    op.drop_table("optima")
    op.drop_table("episode_designs")
    op.drop_table("experiment_variables")
