"""Experiments, runs, episodes and the v_episodes / v_learned_designs views.

Revision ID: 0001_initial
Revises:
Create Date: 2026-12-13
"""
from alembic import op
import sqlalchemy as sa

revision = "0001_initial"
down_revision = None
branch_labels = None
depends_on = None

V_EPISODES = """
CREATE VIEW v_episodes AS
SELECT x.id AS experiment_id, x.name AS experiment, x.space AS space,
       x.reward AS reward_name, x.agent AS agent, r.id AS run_id, r.seed AS seed,
       e.episode AS episode, e.spring_k AS spring_k, e.zeta AS zeta,
       e.height AS height, e.reward AS reward
FROM episodes e
JOIN runs r ON r.id = e.run_id
JOIN experiments x ON x.id = r.experiment_id
"""

V_LEARNED_DESIGNS = """
CREATE VIEW v_learned_designs AS
SELECT x.id AS experiment_id, x.name AS experiment, x.space AS space,
       x.reward AS reward_name, x.agent AS agent, r.id AS run_id, r.seed AS seed,
       e.episode AS episode, e.spring_k AS spring_k, e.zeta AS zeta,
       e.height AS height, e.reward AS reward
FROM runs r
JOIN experiments x ON x.id = r.experiment_id
JOIN episodes e ON e.run_id = r.id
WHERE r.status = 'finished'
  AND e.episode = (SELECT MAX(e2.episode) FROM episodes e2 WHERE e2.run_id = r.id)
"""


def upgrade() -> None:
    op.create_table(
        "experiments",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("name", sa.String(200), nullable=False),
        sa.Column("space", sa.String(100), nullable=False),
        sa.Column("reward", sa.String(100), nullable=False),
        sa.Column("agent", sa.String(100), nullable=False),
        sa.Column("config_hash", sa.String(64), nullable=False, unique=True),
        sa.Column("config", sa.JSON, nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("pogo_version", sa.String(50), nullable=False),
        sa.Column("versions", sa.JSON, nullable=False),
    )
    op.create_table(
        "runs",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("experiment_id", sa.Integer,
                  sa.ForeignKey("experiments.id", ondelete="CASCADE"), nullable=False),
        sa.Column("seed", sa.Integer, nullable=False),
        sa.Column("status", sa.String(20), nullable=False),
        sa.Column("started_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("finished_at", sa.DateTime(timezone=True)),
        sa.Column("wall_s", sa.Float),
        sa.UniqueConstraint("experiment_id", "seed", name="uq_runs_experiment_seed"),
    )
    op.create_table(
        "episodes",
        sa.Column("run_id", sa.Integer, sa.ForeignKey("runs.id", ondelete="CASCADE"),
                  primary_key=True),
        sa.Column("episode", sa.Integer, primary_key=True),
        sa.Column("spring_k", sa.Float, nullable=False),
        sa.Column("zeta", sa.Float, nullable=False),
        sa.Column("height", sa.Float, nullable=False),
        sa.Column("reward", sa.Float, nullable=False),
        sa.Column("sum_x", sa.Float, nullable=False),
        sa.Column("sum_xdot", sa.Float, nullable=False),
        sa.Column("sum_xa", sa.Float, nullable=False),
        sa.Column("sum_xadot", sa.Float, nullable=False),
    )
    op.execute(V_EPISODES)
    op.execute(V_LEARNED_DESIGNS)


def downgrade() -> None:
    op.execute("DROP VIEW v_learned_designs")
    op.execute("DROP VIEW v_episodes")
    op.drop_table("episodes")
    op.drop_table("runs")
    op.drop_table("experiments")
