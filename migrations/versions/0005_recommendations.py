"""Learners' recommendations: the design each run recommends at the end of its budget.

- ``recommendations``: per run, the recommended design's height (m) and
  reward (the reward's unit), simulated once after the budget (not one of
  the run's episodes). TD3 recommends its deterministic actor's design,
  CMA-ES its distribution's mean, the other samplers the best design seen.
- ``recommendation_designs``: that design's value of every variable.
- view ``v_recommendations``: one row per recommendation with its
  experiment, agent and seed.

Runs stored before 0.4.0 have no recommendation (their learners did not
make one); everything else is unchanged.

Revision ID: 0005_recommendations
Revises: 0004_design_variables
Create Date: 2026-12-14
"""
import sqlalchemy as sa
from alembic import op

revision = "0005_recommendations"
down_revision = "0004_design_variables"
branch_labels = None
depends_on = None

V_RECOMMENDATIONS = """
CREATE VIEW v_recommendations AS
SELECT x.id AS experiment_id, x.name AS experiment, x.space AS space, x.reward AS reward_name,
       x.agent AS agent, r.id AS run_id, r.seed AS seed, c.height AS height, c.reward AS reward
FROM recommendations c
JOIN runs r ON r.id = c.run_id
JOIN experiments x ON x.id = r.experiment_id
"""


def upgrade() -> None:
    op.create_table(
        "recommendations",
        sa.Column("run_id", sa.Integer, sa.ForeignKey("runs.id", ondelete="CASCADE"), primary_key=True),
        sa.Column("height", sa.Float, nullable=False),
        sa.Column("reward", sa.Float, nullable=False),
    )
    op.create_table(
        "recommendation_designs",
        sa.Column("run_id", sa.Integer, sa.ForeignKey("recommendations.run_id", ondelete="CASCADE"),
                  primary_key=True),
        sa.Column("variable", sa.String(100), primary_key=True),
        sa.Column("value", sa.Float, nullable=False),
    )
    op.execute(V_RECOMMENDATIONS)


def downgrade() -> None:
    op.execute("DROP VIEW v_recommendations")
    op.drop_table("recommendation_designs")
    op.drop_table("recommendations")
