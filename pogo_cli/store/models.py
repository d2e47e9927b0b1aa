"""SQLAlchemy 2 models of pogo's tables (docs/storage.md).

The schema itself is created by Alembic migrations (migrations/versions);
these models are how pogo reads and writes it. Keep them in step with the
latest migration (a test compares the two).
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import JSON, DateTime, Float, ForeignKey, Integer, LargeBinary, String, UniqueConstraint
from sqlalchemy.dialects.postgresql import JSONB
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

from pogo_cli.physics.params import ROD_DESIGN

#: The rod's design columns of ``sweep_points``, named by its design keys (physics.params.ROD_DESIGN):
#: the spring constant (N/m), then the damping ratio.
STIFFNESS_COLUMN, DAMPING_COLUMN = ROD_DESIGN

#: JSON on SQLite, JSONB on PostgreSQL (migration 0006_postgresql).
PortableJSON = JSON().with_variant(JSONB(), "postgresql")


class Base(DeclarativeBase):
    pass


class Experiment(Base):
    __tablename__ = "experiments"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    space: Mapped[str] = mapped_column(String(100))
    reward: Mapped[str] = mapped_column(String(100))
    agent: Mapped[str] = mapped_column(String(100))
    config_hash: Mapped[str] = mapped_column(String(64), unique=True)
    config: Mapped[dict[str, Any]] = mapped_column(PortableJSON)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    pogo_version: Mapped[str] = mapped_column(String(50))
    versions: Mapped[dict[str, Any]] = mapped_column(PortableJSON)  # torch, stable-baselines3, ...


class Run(Base):
    __tablename__ = "runs"
    __table_args__ = (UniqueConstraint("experiment_id", "seed", name="uq_runs_experiment_seed"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    experiment_id: Mapped[int] = mapped_column(ForeignKey("experiments.id", ondelete="CASCADE"))
    seed: Mapped[int] = mapped_column(Integer)
    status: Mapped[str] = mapped_column(String(20))
    started_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    wall_s: Mapped[float | None] = mapped_column(Float, nullable=True)
    pogo_version: Mapped[str | None] = mapped_column(String(50), nullable=True)  # the pogo that trained it


#: Episodes per ``episode_values`` row (migration 0007_episode_values; its views read up to this many).
EPISODES_PER_CHUNK = 64


class EpisodeValues(Base):
    """Up to EPISODES_PER_CHUNK consecutive episodes' values of one quantity of a run.

    ``kind``: ``variable`` (a design variable, its unit), ``outcome`` (a
    simulation outcome, pogo_cli.physics.outcomes.UNITS) or ``objective``
    (the reward ``reward``, or a multi-objective reward's objectives);
    ``data``: big-endian float64, one per episode from ``first_episode`` on.
    """

    __tablename__ = "episode_values"
    __table_args__ = {"sqlite_with_rowid": False}

    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"), primary_key=True)
    kind: Mapped[str] = mapped_column(String(20), primary_key=True)
    name: Mapped[str] = mapped_column(String(100), primary_key=True)
    first_episode: Mapped[int] = mapped_column(Integer, primary_key=True)
    data: Mapped[bytes] = mapped_column(LargeBinary)


class RolloutValues(Base):
    """Up to EPISODES_PER_CHUNK consecutive values of one series of a controller's evaluation
    rollout (migration 0009_control_task).

    ``kind``: ``sample`` (t s, x m, xdot m/s, x_a m, xdot_a m/s at the 1 ms
    samples; ``first_index`` a sample) or ``period`` (command m/s^2 and reward
    per control period; ``first_index`` a period); ``data``: big-endian float64.
    """

    __tablename__ = "rollout_values"
    __table_args__ = {"sqlite_with_rowid": False}

    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"), primary_key=True)
    kind: Mapped[str] = mapped_column(String(20), primary_key=True)
    name: Mapped[str] = mapped_column(String(100), primary_key=True)
    first_index: Mapped[int] = mapped_column(Integer, primary_key=True)
    data: Mapped[bytes] = mapped_column(LargeBinary)


class ChunkPosition(Base):
    """0 .. EPISODES_PER_CHUNK - 1: the positions within a chunk, which the views join on (filled
    by the migration, never written by pogo)."""

    __tablename__ = "chunk_positions"

    position: Mapped[int] = mapped_column(Integer, primary_key=True)


class Sweep(Base):
    __tablename__ = "sweeps"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    space: Mapped[str] = mapped_column(String(100))
    resolution: Mapped[int] = mapped_column(Integer)
    config_hash: Mapped[str] = mapped_column(String(64), unique=True)
    config: Mapped[dict[str, Any]] = mapped_column(PortableJSON)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    pogo_version: Mapped[str] = mapped_column(String(50))
    wall_s: Mapped[float] = mapped_column(Float)


class SweepPoint(Base):
    """One grid design of a sweep and its max height (m). ``stiffness`` (the spring constant,
    N/m) and ``damping`` (the damping ratio) are the columns named by the rod's design keys
    (STIFFNESS_COLUMN, DAMPING_COLUMN)."""

    __tablename__ = "sweep_points"

    sweep_id: Mapped[int] = mapped_column(ForeignKey("sweeps.id", ondelete="CASCADE"), primary_key=True)
    point: Mapped[int] = mapped_column(Integer, primary_key=True)
    stiffness: Mapped[float] = mapped_column(STIFFNESS_COLUMN, Float)
    damping: Mapped[float] = mapped_column(DAMPING_COLUMN, Float)
    height: Mapped[float] = mapped_column(Float)


class ExperimentVariable(Base):
    """An experiment's design variables, in the order of the action's components."""

    __tablename__ = "experiment_variables"
    __table_args__ = (UniqueConstraint("experiment_id", "name", name="uq_experiment_variables_name"),)

    experiment_id: Mapped[int] = mapped_column(ForeignKey("experiments.id", ondelete="CASCADE"),
                                               primary_key=True)
    position: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(100))
    target: Mapped[str] = mapped_column(String(100))  # model.<key> or command.<key>
    low: Mapped[float] = mapped_column(Float)
    high: Mapped[float] = mapped_column(Float)
    unit: Mapped[str] = mapped_column(String(20))


class OptimumRow(Base):
    """Ground truth of one (space, model, command, reward), keyed by their normalised config."""

    __tablename__ = "optima"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    space: Mapped[str] = mapped_column(String(100))
    reward: Mapped[str] = mapped_column(String(100))
    config_hash: Mapped[str] = mapped_column(String(64), unique=True)
    config: Mapped[dict[str, Any]] = mapped_column(PortableJSON)
    design: Mapped[dict[str, Any]] = mapped_column(PortableJSON)  # variable name -> value (its unit)
    height: Mapped[float] = mapped_column(Float)
    value: Mapped[float] = mapped_column(Float)
    method: Mapped[str] = mapped_column(String(100))
    evaluations: Mapped[int] = mapped_column(Integer)
    wall_s: Mapped[float] = mapped_column(Float)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    pogo_version: Mapped[str] = mapped_column(String(50))


class RecommendationValue(Base):
    """One variable, outcome or objective of the design a run recommends at the end of its budget
    (kinds and units as in EpisodeValues)."""

    __tablename__ = "recommendation_values"

    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"), primary_key=True)
    kind: Mapped[str] = mapped_column(String(20), primary_key=True)
    name: Mapped[str] = mapped_column(String(100), primary_key=True)
    value: Mapped[float] = mapped_column(Float)


class OptimumPoint(Base):
    """One variable or objective of one point of a multi-objective problem's reference front
    (its ``optima`` row; units: the variable's, the objective's outcome's)."""

    __tablename__ = "optimum_points"

    optimum_id: Mapped[int] = mapped_column(ForeignKey("optima.id", ondelete="CASCADE"), primary_key=True)
    point: Mapped[int] = mapped_column(Integer, primary_key=True)
    kind: Mapped[str] = mapped_column(String(20), primary_key=True)
    name: Mapped[str] = mapped_column(String(100), primary_key=True)
    value: Mapped[float] = mapped_column(Float)
