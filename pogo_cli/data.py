"""Python access for notebooks: pogo's results as pandas DataFrames.

    >>> from pogo_cli.data import load_episodes, load_learned_designs
    >>> episodes = load_episodes("results/pogo.db", experiment="narrow-height-td3")
    >>> episodes.groupby("episode").height.mean().plot()

Read-only: nothing here writes to the database.
"""

from __future__ import annotations

import pandas as pd

from pogo_cli.errors import UsageError

EPISODE_COLUMNS = ["experiment_id", "experiment", "space", "reward_name", "agent", "run_id", "seed",
                   "episode", "spring_k", "zeta", "height", "reward", "sum_x", "sum_xdot",
                   "sum_xa", "sum_xadot"]


def _store(db):
    from pogo_cli.store import Store

    store = Store.open_existing(db)
    if store is None:
        raise UsageError(f"no pogo database at {db or 'the default path'}; run `pogo run` first")
    return store


def load_episodes(db: str | None = None, experiment: str | None = None) -> pd.DataFrame:
    """Every episode joined with its experiment and seed, one row per episode.

    Columns: experiment_id, experiment (name), space, reward_name, agent,
    run_id, seed, episode (0-based), spring_k (N/m), zeta, height (m), reward,
    and the four sums sum_x (m), sum_xdot (m/s), sum_xa (m), sum_xadot (m/s).
    ``db``: path or URL (default: $POGO_DB, else results/pogo.db);
    ``experiment``: only that experiment's name.
    """
    from sqlalchemy import text

    store = _store(db)
    query = ("SELECT v.*, e.sum_x, e.sum_xdot, e.sum_xa, e.sum_xadot FROM v_episodes v "
             "JOIN episodes e ON e.run_id = v.run_id AND e.episode = v.episode")
    params = {}
    if experiment is not None:
        query += " WHERE v.experiment = :name"
        params["name"] = experiment
    query += " ORDER BY v.experiment_id, v.seed, v.episode"
    try:
        with store.engine.connect() as conn:
            return pd.read_sql_query(text(query), conn, params=params)[EPISODE_COLUMNS]
    finally:
        store.close()


def load_learned_designs(db: str | None = None) -> pd.DataFrame:
    """One row per finished run: its last episode's design (N/m, -) and height (m)."""
    store = _store(db)
    try:
        return store.learned_designs()
    finally:
        store.close()
