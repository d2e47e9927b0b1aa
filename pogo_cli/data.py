"""Python access for notebooks: pogo's results as pandas DataFrames.

    >>> from pogo_cli.data import load_episodes, load_learned_designs
    >>> episodes = load_episodes("results/pogo.db", experiment="narrow-height-td3")
    >>> episodes.groupby("episode").height.mean().plot()

Read-only: nothing here writes to the database.
"""

from __future__ import annotations

import pandas as pd

from pogo_cli.errors import UsageError
from pogo_cli.store import V_EPISODES_COLUMNS, Store

#: load_episodes' columns: the experiment and seed, the design, height and reward, and every
#: outcome of the registry (physics.outcomes; Store.episodes' columns): v_episodes' columns, then
#: any outcome added after that view was frozen (migration 0007).
EPISODE_COLUMNS = list(V_EPISODES_COLUMNS)


def _store(db):
    store = Store.open_existing(db)
    if store is None:
        raise UsageError(f"no pogo database at {db or 'the default path'}; run `pogo run` first")
    return store


def load_episodes(db: str | None = None, experiment: str | None = None) -> pd.DataFrame:
    """Every episode joined with its experiment and seed, one row per episode.

    Columns: experiment_id, experiment (name), space, reward_name, agent,
    run_id, seed, episode (0-based), the rod's design columns (physics.params.ROD_DESIGN: the
    spring constant in N/m, the damping ratio), height (m), reward,
    the four sums sum_x (m), sum_xdot (m/s), sum_xa (m), sum_xadot (m/s), then every other
    outcome of physics.outcomes in its order and unit (UNITS): apex_time (s), energy (J),
    peak_power (W), max_compression (m), command_energy (J), ... (NaN for an episode stored
    without it: before 0.5, or before the outcome was added).
    Every variable of every episode, long form: ``Store.episode_values``.
    ``db``: path or URL (default: $POGO_DB, else results/pogo.db);
    ``experiment``: only that experiment's name.
    """
    store = _store(db)
    try:
        frame = store.episodes()
    finally:
        store.close()
    if experiment is not None:
        frame = frame[frame.experiment == experiment]
    return frame.sort_values(["experiment_id", "seed", "episode"])[EPISODE_COLUMNS].reset_index(drop=True)


def load_learned_designs(db: str | None = None) -> pd.DataFrame:
    """One row per finished design-task run: its last episode's design (N/m, -) and height (m).

    Controllers and co-design runs (``task=control``) are left out: their last episode is a
    training episode, not a learned design (their results: ``pogo report --table controllers``
    and ``--table codesign``). A damaged stored chunk raises RuntimeFault naming its run."""
    store = _store(db)
    try:
        return store.learned_designs()
    finally:
        store.close()
