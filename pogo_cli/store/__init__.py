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
from sqlalchemy import delete, func, insert, select, text, update
from sqlalchemy.dialects.postgresql import insert as postgresql_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert

from pogo_cli import __version__
from pogo_cli.config import stored_configs
from pogo_cli.core.results import SeedResult
from pogo_cli.core.truth import Front, GroundTruth
from pogo_cli.errors import RuntimeFault, UsageError
from pogo_cli.physics.outcomes import NAMES as OUTCOME_NAMES
from pogo_cli.physics.outcomes import SUM_NAMES
from pogo_cli.physics.params import ROD_DESIGN, ROD_TARGETS
from pogo_cli.store import migrate
from pogo_cli.store.db import (
    is_sqlite_memory,
    make_engine,
    make_readonly_engine,
    release_sqlite,
    require_writable,
    resolve_url,
    session_scope,
    sqlite_path,
    sqlite_unwritable,
    writing,
)
from pogo_cli.store.models import (
    DAMPING_COLUMN,
    EPISODES_PER_CHUNK,
    STIFFNESS_COLUMN,
    EpisodeValues,
    Experiment,
    ExperimentVariable,
    OptimumPoint,
    OptimumRow,
    RecommendationValue,
    RolloutValues,
    Run,
    Sweep,
    SweepPoint,
)
from pogo_cli.tasks import is_codesign, task_kind


def _insert_or_ignore(conn, model, keys: tuple[str, ...]):
    """INSERT ... ON CONFLICT (keys) DO NOTHING in the connection's dialect (SQLite, PostgreSQL)."""
    name = conn.dialect.name
    if name == "sqlite":
        dialect_insert = sqlite_insert
    elif name == "postgresql":
        dialect_insert = postgresql_insert
    else:
        raise RuntimeFault(f"database dialect {name!r} is not supported (SQLite or PostgreSQL)")
    return dialect_insert(model).on_conflict_do_nothing(index_elements=list(keys))


def _require_finite(result: SeedResult) -> None:
    for _kind, name, values in result.stored_values():
        values = np.asarray(values, dtype=float)
        if not np.isfinite(values).all():
            episode = int(np.argwhere(~np.isfinite(values))[0][0])
            raise RuntimeFault(f"seed {result.seed}: episode {episode} has a non-finite {name}; "
                               "nothing of this seed was stored")
    chosen = result.recommendation
    if chosen is not None and not np.isfinite([value for _, _, value in chosen.stored_values(result)]).all():
        raise RuntimeFault(f"seed {result.seed}: its recommended design has a non-finite value; "
                           "nothing of this seed was stored")


def _chunk_rows(run_id: int, kind: str, name: str, values: np.ndarray) -> list[dict]:
    """episode_values rows of one quantity of a run: EPISODES_PER_CHUNK episodes per row."""
    packed = np.asarray(values, dtype=">f8")
    return [{"run_id": run_id, "kind": kind, "name": name, "first_episode": first,
             "data": packed[first:first + EPISODES_PER_CHUNK].tobytes()}
            for first in range(0, len(packed), EPISODES_PER_CHUNK)]


def _check_chunks(chunks: pd.DataFrame, data: list[bytes], index: str) -> None:
    """Refuse (RuntimeFault, one line naming the run) a chunk that is not whole float64 values, at
    most EPISODES_PER_CHUNK of them: decoded, its bytes would shift every value after it. The SQL
    views read such a chunk as NULL (migration 0010)."""
    for row, blob in zip(chunks.itertuples(index=False), data):
        if len(blob) % 8 or len(blob) > 8 * EPISODES_PER_CHUNK:
            raise RuntimeFault(
                f"run {int(row.run_id)}: the stored {row.kind} {row.name!r} from {index} {int(row.first_episode)} "
                f"is {len(blob)} bytes, not whole float64 values (8 bytes each, at most {EPISODES_PER_CHUNK}): "
                "the database is damaged; restore a copy")


def _unpack(chunks: pd.DataFrame, index: str = "episode") -> pd.DataFrame:
    """episode_values rows (run_id, kind, name, first_episode, data) -> long form
    (run_id, kind, name, episode, value), decoded with numpy; a damaged chunk is refused
    (``index`` names what ``first_episode`` counts in that message)."""
    if chunks.empty:
        return pd.DataFrame({"run_id": pd.Series(dtype=np.int64), "kind": pd.Series(dtype=object),
                             "name": pd.Series(dtype=object), "episode": pd.Series(dtype=np.int64),
                             "value": pd.Series(dtype=float)})
    data = [bytes(d) for d in chunks["data"]]
    _check_chunks(chunks, data, index)
    lengths = np.fromiter((len(d) // 8 for d in data), dtype=np.int64, count=len(data))
    values = np.frombuffer(b"".join(data), dtype=">f8").astype(np.float64)
    starts = np.repeat(chunks["first_episode"].to_numpy(np.int64), lengths)
    within = np.arange(lengths.sum()) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    return pd.DataFrame({"run_id": np.repeat(chunks["run_id"].to_numpy(np.int64), lengths),
                         "kind": np.repeat(chunks["kind"].to_numpy(object), lengths),
                         "name": np.repeat(chunks["name"].to_numpy(object), lengths),
                         "episode": starts + within, "value": values})


#: Outcome columns of Store.episodes (beyond height, max_height's), from the outcome registry
#: (physics.outcomes), never from the views: eq. 4's sums first, then every other outcome in the
#: registry's order. For the outcomes of release 0.5 that is the order of the ``episodes`` and
#: ``v_episodes`` views, frozen in migration 0007; an outcome added since is a column here (and
#: in pogo_cli.data), a name in ``v_episode_values``, and no column of those views.
EPISODE_OUTCOME_COLUMNS = (*SUM_NAMES, *(name for name in OUTCOME_NAMES
                                         if name != "max_height" and name not in SUM_NAMES))
#: Store.episodes' columns, in order: v_episodes' for the outcomes it has, then any newer outcome
#: (the rod's design columns are named by physics.params.ROD_DESIGN, as in the frozen views).
V_EPISODES_COLUMNS = ("experiment_id", "experiment", "space", "reward_name", "agent", "run_id", "seed",
                      "episode", *ROD_DESIGN, "height", "reward", *EPISODE_OUTCOME_COLUMNS)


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


#: optimum_points names of a search's restarts (kind ``restart``, point = restart): each one's best
#: return (``value``, the reward's unit) and max height (``height``, m); for a joint optimum also its
#: winning design's trajectory restarts (``trajectory_value``, ``trajectory_height``).
_RESTART_FIELDS = (("value", "restart_values"), ("height", "restart_heights"),
                   ("trajectory_value", "trajectory_values"), ("trajectory_height", "trajectory_heights"))


def _restart_rows(optimum_id: int, optimum) -> list[dict]:
    """optimum_points rows of a search's independent restarts (see _RESTART_FIELDS)."""
    return [{"optimum_id": optimum_id, "point": r, "kind": "restart", "name": name, "value": float(v)}
            for name, attribute in _RESTART_FIELDS for r, v in enumerate(getattr(optimum, attribute, ()))]


def _restart_points(conn, optimum_id: int, fields: int = 2) -> tuple[tuple[float, ...], ...]:
    """The restarts' values of a stored optimum, in _RESTART_FIELDS' order, its first ``fields``
    (empty: stored before 0.9, or no search)."""
    rows = conn.execute(select(OptimumPoint.point, OptimumPoint.name, OptimumPoint.value).where(
        OptimumPoint.optimum_id == optimum_id, OptimumPoint.kind == "restart")
        .order_by(OptimumPoint.point)).all()
    return tuple(tuple(float(v) for _, name, v in rows if name == wanted)
                 for wanted, _ in _RESTART_FIELDS[:fields])

#: How a write's messages name each kind of ground truth (``control``: the control's name).
_TRUTH_WHAT = {"optimum": "optimum of space {space} (reward {reward})",
               "front": "reference front of space {space} (reward {reward})",
               "trajectory": "trajectory optimum of control {control} (reward {reward})",
               "joint": "joint optimum of space {space} (reward {reward})"}


class Store:
    """A pogo database at ``url`` whose schema has been checked (and created if new)."""

    def __init__(self, url: str, engine, *, writer: bool = True):
        self.url = url
        self.engine = engine
        self.writer = writer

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
            if state.status == "new":
                require_writable(url)  # a read-only folder: named before anything is attempted
            engine = engine or make_engine(url)
            if state.status == "new":
                migrate.upgrade(engine)
        store = cls(url, engine)
        path = sqlite_path(url)
        # An immutable file or a read-only mount can still be read: a stored result is
        # reused; a command that must write says so before it starts (read_only_fault).
        store.read_only = None if path is None else sqlite_unwritable(path)
        return store

    #: Why this writer cannot write its SQLite file (e.g. "the file is read-only (...)"), or None.
    read_only: str | None = None

    def read_only_fault(self, doing: str) -> RuntimeFault:
        """The one line a write refused by a read-only database becomes: ``doing`` is what would write."""
        return RuntimeFault(f"{sqlite_path(self.url)}: cannot write the database: {self.read_only}; {doing}")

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

    def find_experiment(self, config_hash: str) -> ExperimentRecord | None:
        """The stored experiment of ``config_hash`` and its finished seeds, or None (reads only)."""
        with self.engine.connect() as conn:
            row = self._experiment_row(conn, config_hash)
            if row is None:
                return None
            seeds = conn.scalars(
                select(Run.seed).where(Run.experiment_id == row.id, Run.status == "finished")).all()
        return ExperimentRecord(row.id, row.name, row.config_hash, frozenset(seeds), False)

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
        # In key order: rows inserted out of order leave SQLite's pages half full (22 % of
        # the file, measured on 400,000 episodes).
        rows = [row for kind, name, values in sorted(result.stored_values(), key=lambda q: q[:2])
                for row in _chunk_rows(run_id, kind, name, values)]
        conn.execute(insert(EpisodeValues), rows)
        if result.rollout:
            conn.execute(insert(RolloutValues), [
                {"run_id": run_id, "kind": kind, "name": name, "first_index": row["first_episode"],
                 "data": row["data"]}
                for kind, name, values in sorted(result.rollout, key=lambda q: q[:2])
                for row in _chunk_rows(run_id, kind, name, values)])
        chosen = result.recommendation
        if chosen is not None:
            conn.execute(insert(RecommendationValue), [
                {"run_id": run_id, "kind": kind, "name": name, "value": float(value)}
                for kind, name, value in chosen.stored_values(result)])
        return True

    def rollout_values(self, experiment_ids=None) -> pd.DataFrame:
        """Controllers' evaluation rollouts in long form (experiment_id, run_id, seed, kind, name,
        index, value) of finished runs, decoded with numpy (v_rollout_values in SQL)."""
        where, params = ["r.status = 'finished'"], {}
        if experiment_ids is not None:
            ids = [int(i) for i in experiment_ids]
            if not ids:
                where.append("1 = 0")
            else:
                where.append(f"r.experiment_id IN ({', '.join(f':e{i}' for i in range(len(ids)))})")
                params.update({f"e{i}": v for i, v in enumerate(ids)})
        query = ("SELECT v.run_id, v.kind, v.name, v.first_index AS first_episode, v.data, r.experiment_id, "
                 f"r.seed FROM rollout_values v JOIN runs r ON r.id = v.run_id WHERE {' AND '.join(where)}")
        with self.engine.connect() as conn:
            chunks = pd.read_sql_query(text(query), conn, params=params)
        long = _unpack(chunks[["run_id", "kind", "name", "first_episode", "data"]], index="index")
        meta = chunks[["run_id", "experiment_id", "seed"]].drop_duplicates()
        long = long.merge(meta, on="run_id").rename(columns={"episode": "index"})
        return long[["experiment_id", "run_id", "seed", "kind", "name", "index", "value"]].sort_values(
            ["experiment_id", "run_id", "kind", "name", "index"]).reset_index(drop=True)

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
        """v_learned_designs as a DataFrame: each finished design-task run's last episode
        (optionally only some experiments); only each run's last chunk is read and decoded.
        A controller's or co-design run's last episode is a training episode, not a design it
        learned: left out, as the view leaves it out (migration 0010)."""
        exps = self.experiments()
        design = exps[exps.config.map(lambda c: not task_kind(c or {}).controls).astype(bool)]
        ids = design.id.astype(int).tolist()
        if experiment_ids is not None:
            wanted = {int(i) for i in experiment_ids}
            ids = [i for i in ids if i in wanted]
        frame = self.episodes(ids, finished_only=True, last_only=True)
        return frame.sort_values(["experiment_id", "run_id"]).reset_index(drop=True)

    def _chunks(self, experiment_ids=None, kinds=None, names=None, finished_only: bool = False,
                last_only: bool = False) -> pd.DataFrame:
        """episode_values rows (run_id, kind, name, first_episode, data) with the run's
        experiment_id and seed. ``last_only``: only each run's last chunk."""
        where = ["1 = 1"]
        params: dict = {}
        if experiment_ids is not None:
            ids = [int(i) for i in experiment_ids]
            where.append(f"r.experiment_id IN ({','.join(map(str, ids)) or 'NULL'})")
        if finished_only:
            where.append("r.status = 'finished'")
        if last_only:
            where.append("v.first_episode = (SELECT MAX(l.first_episode) FROM episode_values l "
                         "WHERE l.run_id = v.run_id AND l.kind = v.kind AND l.name = v.name)")
        for column, wanted in (("kind", kinds), ("name", names)):
            if wanted is not None:
                keys = [f"{column}{i}" for i in range(len(wanted))]
                where.append(f"v.{column} IN ({','.join(':' + k for k in keys) or 'NULL'})")
                params.update(zip(keys, wanted))
        query = ("SELECT v.run_id, v.kind, v.name, v.first_episode, v.data, r.experiment_id, r.seed "
                 "FROM episode_values v JOIN runs r ON r.id = v.run_id WHERE " + " AND ".join(where) +
                 " ORDER BY r.experiment_id, v.run_id, v.kind, v.name, v.first_episode")
        with self.engine.connect() as conn:
            return pd.read_sql_query(text(query), conn, params=params)

    def episode_values(self, experiment_ids=None, kinds=None, names=None,
                       finished_only: bool = False) -> pd.DataFrame:
        """v_episode_values as a DataFrame (experiment_id, run_id, seed, episode, kind, name,
        value): every stored variable, outcome and objective of each episode, long form.

        ``kinds`` / ``names`` keep only those; ``finished_only``: runs marked finished.
        """
        chunks = self._chunks(experiment_ids, kinds, names, finished_only)
        long = _unpack(chunks)
        runs = chunks.drop_duplicates("run_id").set_index("run_id")
        long.insert(0, "experiment_id", runs.experiment_id.reindex(long.run_id).to_numpy(np.int64))
        long.insert(2, "seed", runs.seed.reindex(long.run_id).to_numpy(np.int64))
        return long

    def episodes(self, experiment_ids=None, columns: str = "*", finished_only: bool = False,
                 last_only: bool = False) -> pd.DataFrame:
        """v_episodes as a DataFrame, one row per episode in (experiment, run, episode) order:
        experiment_id, experiment, space, reward_name, agent, run_id, seed, episode, the rod's
        design columns (physics.params.ROD_DESIGN: the spring constant in N/m, the damping ratio;
        the model's value where a key is not set by a variable), height (m), reward, and every
        outcome of the registry (EPISODE_OUTCOME_COLUMNS; NaN where not recorded), pivoted from
        the long form ``episode_values``: an outcome added after the view was frozen is a column
        here too. ``columns``: a comma-separated subset; ``last_only``: each run's last episode.
        Decoded with numpy, one quantity at a time (the view's SQL decodes each value on its own)."""
        exps = self.experiments()
        if experiment_ids is not None:
            exps = exps[exps.id.isin([int(i) for i in experiment_ids])]
        wanted = list(V_EPISODES_COLUMNS) if columns.strip() == "*" else [c.strip() for c in columns.split(",")]
        variables = self.experiment_variables()
        # Which variable (by name) sets each of the rod's design keys in each experiment;
        # experiments stored without variable rows (tests, by hand) have the paper's two,
        # named by the keys themselves.
        rod = {(int(e), t.removeprefix("model.")): n
               for e, t, n in variables[["experiment_id", "target", "name"]].itertuples(index=False)}
        with_rows = set(variables.experiment_id.astype(int))
        for exp_id in set(exps.id.astype(int)) - with_rows:
            for key in ROD_DESIGN:
                rod[(exp_id, key)] = key
        chunks = self._chunks(exps.id.tolist(), finished_only=finished_only, last_only=last_only)
        groups = {key: part for key, part in chunks.groupby(["kind", "name"], sort=False)}
        base = groups.get(("outcome", "max_height"))
        if base is None:
            return pd.DataFrame({c: [] for c in wanted})
        height = _unpack(base)
        runs = base.drop_duplicates("run_id").set_index("run_id")
        frame = pd.DataFrame({
            "experiment_id": runs.experiment_id.reindex(height.run_id).to_numpy(np.int64),
            "run_id": height.run_id.to_numpy(), "seed": runs.seed.reindex(height.run_id).to_numpy(np.int64),
            "episode": height.episode.to_numpy(), "height": height.value.to_numpy()})
        # One integer per (run, episode): each quantity's values are placed by it.
        keys = frame.run_id.to_numpy(np.int64) * 2**32 + frame.episode.to_numpy(np.int64)
        order = np.argsort(keys, kind="stable")

        def placed(part: pd.DataFrame | None) -> np.ndarray:
            values = np.full(len(frame), np.nan)
            if part is None or part.empty:
                return values
            long = _unpack(part)
            theirs = long.run_id.to_numpy(np.int64) * 2**32 + long.episode.to_numpy(np.int64)
            at = np.searchsorted(keys, theirs, sorter=order)
            at = np.clip(at, 0, len(keys) - 1)
            found = keys[order[at]] == theirs
            values[order[at[found]]] = long.value.to_numpy()[found]
            return values

        frame["reward"] = placed(groups.get(("objective", "reward")))
        for name in EPISODE_OUTCOME_COLUMNS:
            frame[name] = placed(groups.get(("outcome", name)))
        by_exp = exps.set_index("id")
        exp_of_row = frame.experiment_id.to_numpy(np.int64)
        for param in ROD_DESIGN:
            values = np.full(len(frame), np.nan)
            for exp_id in np.unique(exp_of_row):
                rows = exp_of_row == exp_id
                name = rod.get((int(exp_id), param))
                part = groups.get(("variable", name)) if name is not None else None
                if part is not None:
                    part = part[part.experiment_id == exp_id]
                if part is not None and not part.empty:
                    values[rows] = placed(part)[rows]
                else:  # not a variable: the model's nominal value
                    nominal = (by_exp.loc[exp_id, "config"] or {}).get("model", {}).get(param)
                    values[rows] = np.nan if nominal is None else float(nominal)
            frame[param] = values
        for source, target in (("name", "experiment"), ("space", "space"), ("reward", "reward_name"),
                               ("agent", "agent")):
            frame[target] = by_exp[source].reindex(frame.experiment_id).to_numpy()
        if last_only:
            frame = frame[frame.groupby("run_id").episode.transform("max") == frame.episode]
        return frame[list(V_EPISODES_COLUMNS)][wanted].reset_index(drop=True)

    def recommended_designs(self, experiment_ids) -> pd.DataFrame:
        """Per run with a recommendation: experiment_id, experiment, seed, the rod's design
        columns (physics.params.ROD_DESIGN: the spring constant in N/m, the damping ratio) and
        height (m) of the recommended design; a rod key that is not a design variable has the
        model's nominal value."""
        ids = [int(i) for i in experiment_ids]
        exps = self.experiments()
        exps = exps[exps.id.isin(ids)]
        in_ids = ",".join(map(str, ids)) or "NULL"
        rod_targets = ", ".join(f"'{target}'" for target in ROD_TARGETS)
        with self.engine.connect() as conn:
            recs = pd.read_sql_query(
                "SELECT r.id AS run_id, r.experiment_id, r.seed, c.height FROM recommendations c "
                f"JOIN runs r ON r.id = c.run_id WHERE r.experiment_id IN ({in_ids}) ORDER BY r.id", conn)
            values = pd.read_sql_query(
                "SELECT d.run_id, v.target, d.value FROM recommendation_designs d JOIN runs r ON r.id = d.run_id "
                "JOIN experiment_variables v ON v.experiment_id = r.experiment_id AND v.name = d.variable "
                f"WHERE r.experiment_id IN ({in_ids}) AND v.target IN ({rod_targets})", conn)
        rows = []
        for rec in recs.itertuples():
            exp = exps[exps.id == rec.experiment_id].iloc[0]
            mine = dict(zip(values[values.run_id == rec.run_id].target, values[values.run_id == rec.run_id].value))
            model = exp.config.get("model", {})
            rows.append({"experiment_id": rec.experiment_id, "experiment": exp["name"], "seed": rec.seed,
                         **{key: mine.get(target, model.get(key)) for key, target in zip(ROD_DESIGN, ROD_TARGETS)},
                         "height": rec.height})
        return pd.DataFrame(rows, columns=["experiment_id", "experiment", "seed", *ROD_DESIGN, "height"])

    # -- sweeps -------------------------------------------------------------

    def find_sweep(self, config_hash: str):
        """(sweep id, spring constants (N/m), damping ratios, heights (m), wall_s) of a stored
        sweep, or None; the three arrays in point order."""
        with self.engine.connect() as conn:
            row = conn.execute(select(Sweep.id, Sweep.wall_s).where(Sweep.config_hash == config_hash)).first()
            if row is None:
                return None
            points = conn.execute(
                select(SweepPoint.stiffness, SweepPoint.damping, SweepPoint.height)
                .where(SweepPoint.sweep_id == row.id).order_by(SweepPoint.point)).all()
        arr = np.array(points, dtype=float).reshape(-1, 3)
        return row.id, arr[:, 0], arr[:, 1], arr[:, 2], row.wall_s

    def write_sweep(self, spec, stiffness, damping, height, wall_s: float) -> int:
        """Store a sweep and all its points in one transaction; returns its id. ``stiffness``,
        ``damping``, ``height``: the points' spring constants (N/m), damping ratios and heights (m).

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
                {"sweep_id": sweep_id, "point": i, STIFFNESS_COLUMN: float(k), DAMPING_COLUMN: float(z),
                 "height": float(h)}
                for i, (k, z, h) in enumerate(zip(stiffness, damping, height))])
        return sweep_id

    def latest_sweep(self, space: str, model: dict | None = None,
                     command: dict | None = None) -> pd.DataFrame | None:
        """Points of the newest, finest sweep of a space (columns: the rod's design keys,
        physics.params.ROD_DESIGN, then height), or None.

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
                select(SweepPoint.stiffness, SweepPoint.damping, SweepPoint.height)
                .where(SweepPoint.sweep_id == chosen).order_by(SweepPoint.point), conn)

    # -- ground truth ---------------------------------------------------------

    def find_truth(self, kind: str, config_hash: str, *, names=None, steps: int | None = None, reward=None):
        """The stored ground truth (a core.truth.GroundTruth) of ``kind`` under this identity, or None.

        ``names``: the problem's variables in order, which order a design (a stored design is a
        mapping read by name: PostgreSQL's JSONB keeps its keys in its own order); a front and a
        joint optimum need them, as a front needs its ``reward`` (its objectives' names,
        directions and reference point) and a trajectory or joint optimum its ``steps`` (control
        periods). A stored truth that does not fit them is a RuntimeFault naming the refresh.
        """
        with self.engine.connect() as conn:
            row = conn.execute(select(OptimumRow).where(OptimumRow.config_hash == config_hash)).first()
            if row is None:
                return None
            if kind == "front":
                points = conn.execute(select(OptimumPoint.point, OptimumPoint.kind, OptimumPoint.name,
                                             OptimumPoint.value).where(OptimumPoint.optimum_id == row.id)).all()
            elif kind in ("trajectory", "joint"):
                points = conn.execute(select(OptimumPoint.point, OptimumPoint.value).where(
                    OptimumPoint.optimum_id == row.id, OptimumPoint.kind == "command",
                    OptimumPoint.name == "accel").order_by(OptimumPoint.point)).all()
                restarts = _restart_points(conn, row.id, fields=4 if kind == "joint" else 2)
        design = row.design if isinstance(row.design, dict) else json.loads(row.design)
        config = row.config if isinstance(row.config, dict) else json.loads(row.config)
        found = dict(kind=kind, config_hash=row.config_hash, identity=config, space=row.space, reward=row.reward,
                     value=row.value, height=row.height, method=row.method, evaluations=row.evaluations,
                     wall_s=row.wall_s)
        if kind == "optimum":
            truth = GroundTruth(**found, design=dict(design))
            return truth if names is None else truth.ordered(names)
        if kind == "front":
            names = tuple(names)
            n = 1 + max((p.point for p in points), default=-1)
            designs, objectives = np.full((n, len(names)), np.nan), np.full((n, len(reward.objectives)), np.nan)
            columns = {("variable", name): (designs, j) for j, name in enumerate(names)}
            columns.update({("objective", name): (objectives, j) for j, name in enumerate(reward.objective_names)})
            for point, kind_, name, value in points:
                if (kind_, name) not in columns:
                    raise RuntimeFault(f"the stored reference front has {kind_} {name!r}, which this problem "
                                       "does not; run `pogo optimum --refresh`")
                target, j = columns[(kind_, name)]
                target[point, j] = value
            if n == 0 or np.isnan(designs).any() or np.isnan(objectives).any():
                raise RuntimeFault("the stored reference front is incomplete; run `pogo optimum --refresh`")
            return GroundTruth(**found, front=Front(names, reward.objective_names, reward.directions,
                                                    tuple(o.reference for o in reward.objectives), designs,
                                                    objectives))
        commands = np.array([value for _, value in points], dtype=float)
        if kind == "trajectory":
            if [point for point, _ in points] != list(range(steps)):
                raise RuntimeFault(f"the stored trajectory optimum has {len(points)} of {steps} commands; "
                                   "run `pogo optimum task=control --refresh`")
            return GroundTruth(**found, design=dict(design), commands=commands, restart_values=restarts[0],
                               restart_heights=restarts[1])
        if [point for point, _ in points] != list(range(steps)) or set(design) != set(names):
            raise RuntimeFault("the stored joint optimum does not fit its problem; run `pogo optimum "
                               "task=control codesign=... --refresh`")
        return GroundTruth(**found, design={name: float(design[name]) for name in names}, commands=commands,
                           restart_values=restarts[0], restart_heights=restarts[1],
                           trajectory_values=restarts[2], trajectory_heights=restarts[3])

    def write_truth(self, truth, *, replace: bool = False) -> bool:
        """Store a ground truth (core.truth.GroundTruth) in one transaction: its optima row, and
        its optimum_points (a front's points: kind ``variable`` and ``objective``; a trajectory's
        or joint optimum's commands: kind ``command``, name ``accel``, m/s^2, and its restarts).

        ``replace``: instead of the stored one (a design optimum's row is updated in place, the
        others' rows deleted and written again). False: another pogo stored one meanwhile (kept).
        """
        kind, label = truth.kind, truth.space.removeprefix("control-")
        what = _TRUTH_WHAT[kind].format(space=truth.space, control=label, reward=truth.reward)
        now = datetime.now(timezone.utc)
        if kind == "optimum":
            fields = dict(design=truth.design, height=truth.height, value=truth.value, method=truth.method,
                          evaluations=truth.evaluations, wall_s=truth.wall_s)
            if replace:
                with writing(self.engine, f"better {what}", "nothing of it was stored; the stored optimum is kept") \
                        as conn:
                    conn.execute(update(OptimumRow).where(OptimumRow.config_hash == truth.config_hash).values(
                        **fields, created_at=now, pogo_version=__version__))
                return True
            with writing(self.engine, what) as conn:
                optimum_id = conn.execute(_insert_or_ignore(conn, OptimumRow, ("config_hash",)).values(
                    space=truth.space, reward=truth.reward, config_hash=truth.config_hash, config=truth.identity,
                    **fields, created_at=now, pogo_version=__version__).returning(OptimumRow.id)).scalar_one_or_none()
            return optimum_id is not None
        design = {} if kind == "front" else dict(truth.design)
        values = dict(space=truth.space, reward=truth.reward, config_hash=truth.config_hash, config=truth.identity,
                      design=design, height=float(truth.height), value=float(truth.value),
                      method=truth.method[:100] if kind == "joint" else truth.method,
                      evaluations=int(truth.evaluations), wall_s=float(truth.wall_s), created_at=now,
                      pogo_version=__version__)
        kept = "; the stored front is kept" if kind == "front" else "; the stored one is kept"
        with writing(self.engine, what, "nothing of it was stored" + (kept if replace else "")) as conn:
            if replace:
                conn.execute(delete(OptimumRow).where(OptimumRow.config_hash == truth.config_hash))
            optimum_id = conn.execute(_insert_or_ignore(conn, OptimumRow, ("config_hash",)).values(**values)
                                      .returning(OptimumRow.id)).scalar_one_or_none()
            if optimum_id is None:  # stored meanwhile by another pogo: that one is kept
                return False
            if kind == "front":
                front = truth.front
                rows = [{"optimum_id": optimum_id, "point": i, "kind": "variable", "name": name, "value": float(v)}
                        for i, point in enumerate(front.designs) for name, v in zip(front.names, point)]
                rows += [{"optimum_id": optimum_id, "point": i, "kind": "objective", "name": name, "value": float(v)}
                         for i, point in enumerate(front.objectives) for name, v in zip(front.objective_names, point)]
            else:
                rows = [{"optimum_id": optimum_id, "point": k, "kind": "command", "name": "accel", "value": float(u)}
                        for k, u in enumerate(truth.commands)] + _restart_rows(optimum_id, truth)
            conn.execute(insert(OptimumPoint), rows)
        return True

    def controller_commands(self, task) -> list[tuple[str, int, np.ndarray]]:
        """(experiment name, seed, commands in m/s^2) of every stored evaluation rollout of a
        controller on ``task`` (the same trajectory-optimum identity)."""
        found = []
        experiments = self.experiments()
        for _, exp in experiments.iterrows():
            config = exp.config if isinstance(exp.config, dict) else json.loads(exp.config)
            if not task_kind(config).controls or is_codesign(config):
                continue  # a co-design run's rollout is on its own final design (codesign_results)
            try:
                if stored_configs.control_task(config).config_hash != task.config_hash:
                    continue
            except (UsageError, KeyError, TypeError, ValueError):
                continue  # a config today's pogo no longer reads is not this task's
            long = self.rollout_values([int(exp.id)])
            commands = long[(long.kind == "period") & (long.name == "command")]
            for seed, rows in commands.groupby("seed"):
                found.append((str(exp["name"]), int(seed), rows.sort_values("index").value.to_numpy()))
        return found

    def codesign_results(self, problem) -> list[tuple[str, int, np.ndarray, np.ndarray]]:
        """(experiment name, seed, final design (d,), final rollout's commands m/s^2) of every stored
        co-design run of ``problem`` (the same joint-optimum identity, any method)."""
        found = []
        variables = self.experiment_variables()
        for _, exp in self.experiments().iterrows():
            config = exp.config if isinstance(exp.config, dict) else json.loads(exp.config)
            if not is_codesign(config):
                continue
            try:
                order = variable_order(variables, exp.id)
                if stored_configs.codesign_problem(config, order).config_hash != problem.config_hash:
                    continue
            except (UsageError, KeyError, TypeError, ValueError):
                continue
            long = self.rollout_values([int(exp.id)])
            commands = long[(long.kind == "period") & (long.name == "command")]
            designs = self.recommendation_frame([int(exp.id)])
            for seed, rows in commands.groupby("seed"):
                mine = designs[designs.seed == seed]
                values = dict(zip(mine.name, mine.value))
                if set(values) >= set(problem.names):
                    found.append((str(exp["name"]), int(seed), np.array([values[n] for n in problem.names]),
                                  rows.sort_values("index").value.to_numpy()))
        return found

    def recommendation_frame(self, experiment_ids) -> pd.DataFrame:
        """recommendation_values of these experiments' finished runs, long form (experiment_id,
        run_id, seed, kind, name, value)."""
        ids = [int(i) for i in experiment_ids]
        with self.engine.connect() as conn:
            return pd.read_sql_query(
                select(Run.experiment_id, RecommendationValue.run_id, Run.seed, RecommendationValue.kind,
                       RecommendationValue.name, RecommendationValue.value)
                .join(Run, Run.id == RecommendationValue.run_id)
                .where(Run.experiment_id.in_(ids), Run.status == "finished")
                .order_by(RecommendationValue.run_id), conn)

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
        """v_design_values of finished runs (experiment_id, run_id, seed, episode, variable,
        target, position, value). ``last_only``: only each run's last episode (its learned design)."""
        long = self.episode_values(experiment_ids, kinds=["variable"], finished_only=True)
        if last_only and not long.empty:
            long = long[long.groupby("run_id").episode.transform("max") == long.episode]
        variables = self.experiment_variables().rename(columns={"name": "variable"})
        frame = long.rename(columns={"name": "variable"}).merge(
            variables[["experiment_id", "variable", "target", "position"]], on=["experiment_id", "variable"])
        return frame[["experiment_id", "run_id", "seed", "episode", "variable", "target", "position", "value"]
                     ].sort_values(["experiment_id", "run_id", "episode", "position"]).reset_index(drop=True)

    def finished_runs(self) -> pd.DataFrame:
        """Finished runs (run_id, experiment_id, seed, wall_s, started_at, finished_at) with their
        recommendation's reward and height (NaN for runs stored before 0.4.0, which made none)."""
        query = ("SELECT r.id AS run_id, r.experiment_id, r.seed, r.wall_s, r.started_at, r.finished_at, "
                 "c.reward AS recommended_reward, c.height AS recommended_height "
                 "FROM runs r LEFT JOIN recommendations c ON c.run_id = r.id "
                 "WHERE r.status = 'finished' ORDER BY r.experiment_id, r.id")
        with self.engine.connect() as conn:
            return pd.read_sql_query(query, conn)

    def reward_traces(self, experiment_ids) -> pd.DataFrame:
        """(run_id, episode, reward) of these experiments' finished runs, in episode order."""
        long = self.episode_values(experiment_ids, kinds=["objective"], names=["reward"], finished_only=True)
        return long[["run_id", "episode", "value"]].rename(columns={"value": "reward"}).sort_values(
            ["run_id", "episode"]).reset_index(drop=True)


def variable_order(variables: pd.DataFrame, experiment_id) -> list[str] | None:
    """An experiment's variable names by position (rows of Store.experiment_variables()), None if it
    stored none: the order of its normalised design, which a JSON mapping's keys need not keep."""
    mine = variables[variables.experiment_id == int(experiment_id)].sort_values("position")
    return list(mine.name) if len(mine) else None
