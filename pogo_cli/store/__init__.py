"""The results database: the parent process is its only writer.

Callers get frozen dataclasses and pandas DataFrames, never ORM rows.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from datetime import datetime, timezone
from importlib import metadata

import numpy as np
import pandas as pd
from sqlalchemy import func, insert, select

from pogo_cli import __version__
from pogo_cli.results import SeedResult
from pogo_cli.store import migrate
from pogo_cli.errors import RuntimeFault, UsageError
from pogo_cli.store.db import (is_sqlite_memory, make_engine, make_readonly_engine, release_sqlite,
                               resolve_url, session_scope, sqlite_path, writing)
from pogo_cli.store.models import (Episode, EpisodeDesign, Experiment, ExperimentVariable, OptimumRow,
                                   RecommendationDesign, RecommendationRow, Run, Sweep, SweepPoint)

def _insert_or_ignore(conn, model, keys: tuple[str, ...]):
    """INSERT ... ON CONFLICT (keys) DO NOTHING in the connection's dialect (SQLite, PostgreSQL)."""
    name = conn.dialect.name
    if name == "sqlite":
        from sqlalchemy.dialects.sqlite import insert as dialect_insert
    elif name == "postgresql":
        from sqlalchemy.dialects.postgresql import insert as dialect_insert
    else:
        raise RuntimeFault(f"database dialect {name!r} is not supported (SQLite or PostgreSQL)")
    return dialect_insert(model).on_conflict_do_nothing(index_elements=list(keys))


def _require_finite(result: SeedResult) -> None:
    for name in ("spring_k", "zeta", "height", "reward", "sums"):
        values = np.asarray(getattr(result, name), dtype=float)
        if not np.isfinite(values).all():
            episode = int(np.argwhere(~np.isfinite(values))[0][0])
            raise RuntimeFault(f"seed {result.seed}: episode {episode} has a non-finite {name}; "
                               "nothing of this seed was stored")
    chosen = result.recommendation
    if chosen is not None and not np.isfinite([chosen.height, chosen.reward, *chosen.design]).all():
        raise RuntimeFault(f"seed {result.seed}: its recommended design has a non-finite value; "
                           "nothing of this seed was stored")


TRACKED_PACKAGES = ("torch", "stable-baselines3", "gymnasium", "numpy", "numba", "scipy", "optuna",
                    "cmaes")


def library_versions() -> dict[str, str]:
    """Versions of the libraries that determine results (read from metadata, no imports)."""
    versions = {}
    for name in TRACKED_PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


@dataclass(frozen=True)
class ExperimentRecord:
    id: int
    name: str
    config_hash: str
    finished_seeds: frozenset[int]
    created: bool


class Store:
    """A pogo database at ``url`` whose schema has been checked (and created if new)."""

    def __init__(self, url: str, engine, *, writer: bool = True):
        self.url = url
        self.engine = engine
        self.writer = writer
        self._rod_cache: dict[int, set[str]] = {}  # experiment id -> variables stored as columns

    @classmethod
    def open(cls, db=None, *, create: bool = True) -> "Store":
        """Open for writing: refuses old/newer/foreign databases untouched; creates a new one at head."""
        url = resolve_url(db)
        if is_sqlite_memory(url):
            raise UsageError(f"--db {url}: an in-memory database would lose every result when pogo "
                             "exits; give a file path")
        # An SQLite file is inspected before an engine (and WAL mode) can touch it.
        engine = None if sqlite_path(url) is not None else make_engine(url)
        # Several pogo processes may open the same new database at once: under
        # the schema lock one creates the schema while the others wait, then
        # find it current (never half made).
        with migrate.schema_lock(url, engine):
            state = migrate.require_current(url, engine, create=create)
            engine = engine or make_engine(url)
            if state.status == "new":
                migrate.upgrade(engine)
        return cls(url, engine)

    @classmethod
    def open_existing(cls, db=None) -> "Store | None":
        """Open for reading; None if there is no pogo database yet. Old/newer/foreign are refused."""
        url = resolve_url(db)
        if sqlite_path(url) is not None:
            state = migrate.inspect_schema(url)
            if state.status == "new":
                return None
            migrate.require_current(url, create=False)
            return cls(url, make_readonly_engine(sqlite_path(url)), writer=False)
        if is_sqlite_memory(url):
            return None
        engine = make_engine(url)
        state = migrate.inspect_schema(url, engine)
        if state.status == "new":
            engine.dispose()
            return None
        migrate.require_current(url, engine, create=False)
        return cls(url, engine)

    def close(self) -> None:
        """Release the engine; a writer hands an SQLite file back in rollback-journal mode."""
        self.engine.dispose()
        if self.writer:
            release_sqlite(sqlite_path(self.url))

    def open_experiment(self, spec) -> ExperimentRecord:
        """Get or create the experiment of ``spec`` (by config hash) and its finished seeds."""
        with writing(self.engine, f"experiment {spec.name}") as conn:
            created = False
            row = self._experiment_row(conn, spec.config_hash)
            if row is None:
                exp_id = conn.execute(
                    _insert_or_ignore(conn, Experiment, ("config_hash",)).values(
                        name=spec.name, space=spec.space.name, reward=spec.reward.name,
                        agent=spec.agent_name, config_hash=spec.config_hash, config=spec.identity,
                        created_at=datetime.now(timezone.utc), pogo_version=__version__,
                        versions=library_versions(),
                    ).returning(Experiment.id)).scalar_one_or_none()
                if exp_id is not None:
                    created = True
                    conn.execute(insert(ExperimentVariable), [
                        {"experiment_id": exp_id, "position": i, "name": v.name, "target": v.target,
                         "low": v.low, "high": v.high, "unit": v.unit}
                        for i, v in enumerate(spec.space.variables)])
                # None: created concurrently by another pogo, whose row is read here.
                row = self._experiment_row(conn, spec.config_hash)
            seeds = conn.scalars(
                select(Run.seed).where(Run.experiment_id == row.id, Run.status == "finished")).all()
        return ExperimentRecord(row.id, row.name, row.config_hash, frozenset(seeds), created)

    @staticmethod
    def _experiment_row(conn, config_hash: str):
        return conn.execute(select(Experiment.id, Experiment.name, Experiment.config_hash)
                            .where(Experiment.config_hash == config_hash)).first()

    def write_seed(self, experiment_id: int, result: SeedResult) -> bool:
        """Store one seed's run row and all its episodes in ONE transaction.

        Returns False (and stores nothing) if that seed is already stored. Any
        other failure (a non-finite value, a constraint, a full disk) raises
        RuntimeFault: it is never mistaken for a duplicate.
        """
        _require_finite(result)
        with writing(self.engine, f"seed {result.seed}", "nothing of this seed was stored") as conn:
            return self._insert_seed(conn, experiment_id, result)

    def _insert_seed(self, conn, experiment_id: int, result: SeedResult) -> bool:
        run_id = conn.execute(
            _insert_or_ignore(conn, Run, ("experiment_id", "seed")).values(
                experiment_id=experiment_id, seed=int(result.seed), status="finished",
                started_at=result.started_at, finished_at=result.finished_at,
                wall_s=float(result.wall_s), pogo_version=__version__,
            ).returning(Run.id)
        ).scalar_one_or_none()
        if run_id is None:  # the seed is stored already (another pogo, or a rerun worker)
            return False
        sums = result.sums
        rows = [
            {"run_id": run_id, "episode": i, "spring_k": float(result.spring_k[i]),
             "zeta": float(result.zeta[i]), "height": float(result.height[i]),
             "reward": float(result.reward[i]), "sum_x": float(sums[i, 0]),
             "sum_xdot": float(sums[i, 1]), "sum_xa": float(sums[i, 2]),
             "sum_xadot": float(sums[i, 3])}
            for i in range(result.episodes)
        ]
        conn.execute(insert(Episode), rows)
        extra = [(j, name) for j, name in enumerate(result.variables)
                 if name not in self._rod_variables(conn, experiment_id)]
        if extra:
            design = result.design_matrix()
            conn.execute(insert(EpisodeDesign), [
                {"run_id": run_id, "episode": i, "variable": name, "value": float(design[i, j])}
                for i in range(result.episodes) for j, name in extra])
        chosen = result.recommendation
        if chosen is not None:
            conn.execute(insert(RecommendationRow).values(
                run_id=run_id, height=float(chosen.height), reward=float(chosen.reward)))
            conn.execute(insert(RecommendationDesign), [
                {"run_id": run_id, "variable": name, "value": float(chosen.design[j])}
                for j, name in enumerate(result.variables)])
        return True

    def _rod_variables(self, conn, experiment_id: int) -> set[str]:
        """Names of the experiment's variables stored as the episodes' spring_k / zeta columns."""
        cache = self._rod_cache
        if experiment_id not in cache:
            rows = conn.execute(select(ExperimentVariable.name, ExperimentVariable.target)
                                .where(ExperimentVariable.experiment_id == experiment_id)).all()
            names = {name for name, target in rows if target in ("model.spring_k", "model.zeta")}
            # Experiments without variable rows (tests that write by hand) use the paper's two.
            cache[experiment_id] = names if rows else {"spring_k", "zeta"}
        return cache[experiment_id]

    def count_runs(self, experiment_id: int) -> int:
        with self.engine.connect() as conn:
            return conn.execute(
                select(func.count()).select_from(Run).where(Run.experiment_id == experiment_id)
            ).scalar_one()

    def seed_counts(self, spec) -> tuple[int, int]:
        """(seeds of ``spec`` stored as finished, seeds it asks for); reads only."""
        with self.engine.connect() as conn:
            seeds = conn.execute(
                select(Run.seed).join(Experiment, Experiment.id == Run.experiment_id)
                .where(Experiment.config_hash == spec.config_hash, Run.status == "finished")).scalars()
            stored = len(set(seeds) & set(spec.seeds))
        return stored, len(spec.seeds)

    def learned_designs(self, experiment_ids=None) -> pd.DataFrame:
        """v_learned_designs as a DataFrame (optionally only some experiments)."""
        query = "SELECT * FROM v_learned_designs"
        with self.engine.connect() as conn:
            frame = pd.read_sql_query(query, conn)
        if experiment_ids is not None:
            frame = frame[frame["experiment_id"].isin(list(experiment_ids))]
        return frame.reset_index(drop=True)

    def recommended_designs(self, experiment_ids) -> pd.DataFrame:
        """Per run with a recommendation: experiment_id, experiment, seed, spring_k (N/m), zeta
        and height (m) of the recommended design; spring_k and zeta are the model's nominal
        values where they are not design variables."""
        ids = [int(i) for i in experiment_ids]
        exps = self.experiments()
        exps = exps[exps.id.isin(ids)]
        in_ids = ",".join(map(str, ids)) or "NULL"
        with self.engine.connect() as conn:
            recs = pd.read_sql_query(
                "SELECT r.id AS run_id, r.experiment_id, r.seed, c.height FROM recommendations c "
                f"JOIN runs r ON r.id = c.run_id WHERE r.experiment_id IN ({in_ids}) ORDER BY r.id", conn)
            values = pd.read_sql_query(
                "SELECT d.run_id, v.target, d.value FROM recommendation_designs d JOIN runs r ON r.id = d.run_id "
                "JOIN experiment_variables v ON v.experiment_id = r.experiment_id AND v.name = d.variable "
                f"WHERE r.experiment_id IN ({in_ids}) AND v.target IN ('model.spring_k', 'model.zeta')", conn)
        rows = []
        for rec in recs.itertuples():
            exp = exps[exps.id == rec.experiment_id].iloc[0]
            mine = dict(zip(values[values.run_id == rec.run_id].target, values[values.run_id == rec.run_id].value))
            model = exp.config.get("model", {})
            rows.append({"experiment_id": rec.experiment_id, "experiment": exp["name"], "seed": rec.seed,
                         "spring_k": mine.get("model.spring_k", model.get("spring_k")),
                         "zeta": mine.get("model.zeta", model.get("zeta")), "height": rec.height})
        return pd.DataFrame(rows, columns=["experiment_id", "experiment", "seed", "spring_k", "zeta", "height"])

    # -- sweeps -------------------------------------------------------------

    def find_sweep(self, config_hash: str):
        """(sweep id, spring_k, zeta, height arrays, wall_s) of a stored sweep, or None."""
        with self.engine.connect() as conn:
            row = conn.execute(select(Sweep.id, Sweep.wall_s).where(Sweep.config_hash == config_hash)).first()
            if row is None:
                return None
            points = conn.execute(
                select(SweepPoint.spring_k, SweepPoint.zeta, SweepPoint.height)
                .where(SweepPoint.sweep_id == row.id).order_by(SweepPoint.point)).all()
        arr = np.array(points, dtype=float).reshape(-1, 3)
        return row.id, arr[:, 0], arr[:, 1], arr[:, 2], row.wall_s

    def write_sweep(self, spec, spring_k, zeta, height, wall_s: float) -> int:
        """Store a sweep and all its points in one transaction; returns its id.

        An identical sweep stored meanwhile (another pogo) is kept, and its id returned.
        """
        what = f"sweep of space {spec.space.name} at resolution {spec.resolution}"
        with writing(self.engine, what) as conn:
            sweep_id = conn.execute(
                _insert_or_ignore(conn, Sweep, ("config_hash",)).values(
                    space=spec.space.name, resolution=spec.resolution, config_hash=spec.config_hash,
                    config=spec.identity, created_at=datetime.now(timezone.utc),
                    pogo_version=__version__, wall_s=float(wall_s),
                ).returning(Sweep.id)).scalar_one_or_none()
            if sweep_id is None:
                return conn.execute(select(Sweep.id).where(Sweep.config_hash == spec.config_hash)).scalar_one()
            conn.execute(insert(SweepPoint), [
                {"sweep_id": sweep_id, "point": i, "spring_k": float(k), "zeta": float(z), "height": float(h)}
                for i, (k, z, h) in enumerate(zip(spring_k, zeta, height))])
        return sweep_id

    def latest_sweep(self, space: str, model: dict | None = None,
                     command: dict | None = None) -> pd.DataFrame | None:
        """Points (spring_k, zeta, height) of the newest, finest sweep of a space, or None.

        ``model`` and ``command`` (normalised config sections) restrict it to
        sweeps of that model and command: a ``model=paper_table`` sweep is never
        drawn under reference-model designs.
        """
        with self.engine.connect() as conn:
            rows = conn.execute(select(Sweep.id, Sweep.config).where(Sweep.space == space)
                                .order_by(Sweep.resolution.desc(), Sweep.id.desc())).all()
            chosen = None
            for row in rows:
                config = row.config if isinstance(row.config, dict) else json.loads(row.config)
                if ((model is None or config.get("model") == model)
                        and (command is None or config.get("command") == command)):
                    chosen = row.id
                    break
            if chosen is None:
                return None
            return pd.read_sql_query(
                select(SweepPoint.spring_k, SweepPoint.zeta, SweepPoint.height)
                .where(SweepPoint.sweep_id == chosen).order_by(SweepPoint.point), conn)

    # -- ground truth ---------------------------------------------------------

    def find_optimum(self, config_hash: str, names=None):
        """The stored optimum (a truth.Optimum) of this identity, or None.

        ``names`` (the space's variables in order) orders its design: a stored
        design is a mapping read by name, since PostgreSQL's JSONB keeps its
        keys in its own order, not in the order they were written.
        """
        from pogo_cli.truth import Optimum

        with self.engine.connect() as conn:
            row = conn.execute(select(OptimumRow).where(OptimumRow.config_hash == config_hash)).first()
        if row is None:
            return None
        design = row.design if isinstance(row.design, dict) else json.loads(row.design)
        found = Optimum(dict(design), row.height, row.value, row.method, row.evaluations, row.wall_s)
        return found if names is None else found.ordered(names)

    def replace_optimum(self, spec, optimum) -> None:
        """Overwrite the stored optimum of ``spec`` with a better one (``pogo optimum --refresh``)."""
        from sqlalchemy import update

        with writing(self.engine, f"better optimum of space {spec.space.name} (reward {spec.reward.name})",
                     "nothing of it was stored; the stored optimum is kept") as conn:
            conn.execute(update(OptimumRow).where(OptimumRow.config_hash == spec.config_hash).values(
                design=optimum.design, height=optimum.height, value=optimum.value, method=optimum.method,
                evaluations=optimum.evaluations, wall_s=optimum.wall_s,
                created_at=datetime.now(timezone.utc), pogo_version=__version__))

    def write_optimum(self, spec, optimum) -> None:
        """Store an optimum (one row); an identical one stored concurrently is kept."""
        with writing(self.engine, f"optimum of space {spec.space.name} (reward {spec.reward.name})") as conn:
            conn.execute(_insert_or_ignore(conn, OptimumRow, ("config_hash",)).values(
                space=spec.space.name, reward=spec.reward.name, config_hash=spec.config_hash,
                config=spec.identity, design=optimum.design, height=optimum.height,
                value=optimum.value, method=optimum.method, evaluations=optimum.evaluations,
                wall_s=optimum.wall_s, created_at=datetime.now(timezone.utc), pogo_version=__version__))

    # -- frames for reports and notebooks ----------------------------------

    def experiments(self) -> pd.DataFrame:
        """experiments rows with ``config`` parsed, plus ``seeds`` = finished runs."""
        with session_scope(self.engine) as session:
            counts = dict(session.execute(select(Run.experiment_id, func.count())
                                          .where(Run.status == "finished")
                                          .group_by(Run.experiment_id)).all())
            rows = [{"id": e.id, "name": e.name, "space": e.space, "reward": e.reward,
                     "agent": e.agent, "config_hash": e.config_hash, "config": e.config,
                     "created_at": e.created_at, "pogo_version": e.pogo_version,
                     "versions": e.versions, "seeds": counts.get(e.id, 0)}
                    for e in session.scalars(select(Experiment).order_by(Experiment.id))]
        return pd.DataFrame(rows, columns=["id", "name", "space", "reward", "agent", "config_hash",
                                           "config", "created_at", "pogo_version", "versions", "seeds"])

    def experiment_variables(self) -> pd.DataFrame:
        """experiment_variables (experiment_id, position, name, target, low, high, unit)."""
        with self.engine.connect() as conn:
            return pd.read_sql_query(select(ExperimentVariable).order_by(
                ExperimentVariable.experiment_id, ExperimentVariable.position), conn)

    def design_values(self, experiment_ids=None, last_only: bool = False) -> pd.DataFrame:
        """v_design_values (experiment_id, run_id, seed, episode, variable, target, position, value).

        ``last_only``: only each finished run's last episode (its learned design).
        """
        query = "SELECT v.* FROM v_design_values v JOIN runs r ON r.id = v.run_id WHERE r.status = 'finished'"
        if last_only:
            query += (" AND v.episode = (SELECT MAX(e2.episode) FROM episodes e2 "
                      "WHERE e2.run_id = v.run_id)")
        if experiment_ids is not None:
            ids = ",".join(str(int(i)) for i in experiment_ids) or "NULL"
            query += f" AND v.experiment_id IN ({ids})"
        with self.engine.connect() as conn:
            return pd.read_sql_query(query, conn)

    def finished_runs(self) -> pd.DataFrame:
        """Finished runs (run_id, experiment_id, seed, wall_s) with their recommendation's
        reward and height (NaN for runs stored before 0.4.0, which made none)."""
        query = ("SELECT r.id AS run_id, r.experiment_id, r.seed, r.wall_s, "
                 "c.reward AS recommended_reward, c.height AS recommended_height "
                 "FROM runs r LEFT JOIN recommendations c ON c.run_id = r.id "
                 "WHERE r.status = 'finished' ORDER BY r.experiment_id, r.id")
        with self.engine.connect() as conn:
            return pd.read_sql_query(query, conn)

    def reward_traces(self, experiment_ids) -> pd.DataFrame:
        """(run_id, episode, reward) of these experiments' finished runs, in episode order."""
        ids = ",".join(str(int(i)) for i in experiment_ids) or "NULL"
        query = ("SELECT e.run_id, e.episode, e.reward FROM episodes e JOIN runs r ON r.id = e.run_id "
                 f"WHERE r.status = 'finished' AND r.experiment_id IN ({ids}) ORDER BY e.run_id, e.episode")
        with self.engine.connect() as conn:
            return pd.read_sql_query(query, conn)

    def episodes(self, experiment_ids=None, columns: str = "*") -> pd.DataFrame:
        """v_episodes (experiment, space, reward_name, agent, seed, episode, design, height, reward)."""
        query = f"SELECT {columns} FROM v_episodes"
        if experiment_ids is not None:
            ids = ",".join(str(int(i)) for i in experiment_ids) or "NULL"
            query += f" WHERE experiment_id IN ({ids})"
        with self.engine.connect() as conn:
            return pd.read_sql_query(query, conn)
