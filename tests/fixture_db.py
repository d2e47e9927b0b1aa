"""A small hand-made results database whose tables can be checked by hand."""

from __future__ import annotations

from datetime import datetime, timedelta, timezone

import numpy as np

from pogo_cli.config import build_run_spec
from pogo_cli.results import SeedResult
from pogo_cli.store import Store

EPISODES = 5
# (space, reward) -> last-episode (spring_k, zeta, height) of each of the 3 seeds
LAST = {
    ("narrow", "height"): [(3600.0, 0.0, 0.116), (3620.0, 0.001, 0.1165), (3640.0, 0.002, 0.117)],
    ("narrow", "target"): [(7000.0, 0.004, 0.099), (8000.0, 0.005, 0.100), (9000.0, 0.006, 0.101)],
    ("broad", "height"): [(3500.0, 0.0075, 0.1135), (3560.0, 0.0075, 0.1134), (3620.0, 0.0076, 0.1133)],
}


def build(path) -> Store:
    store = Store.open(str(path))
    t0 = datetime(2026, 1, 1, tzinfo=timezone.utc)
    for (space, reward), last in LAST.items():
        spec = build_run_spec([f"space={space}", f"reward={reward}", "seeds.count=3",
                               f"episodes={EPISODES}"])
        record = store.open_experiment(spec)
        for seed, (k, z, h) in zip(spec.seeds, last):
            steps = np.arange(EPISODES)[::-1]  # 4, 3, 2, 1, 0 episodes before the last
            ks = k - 100.0 * steps
            zs = z + 0.0 * steps
            hs = h - 0.001 * steps
            rewards = np.array([spec.reward(x) for x in hs])
            sums = np.column_stack([hs * 500, hs * 400, np.full(EPISODES, -0.719), np.full(EPISODES, 0.007)])
            store.write_seed(record.id, SeedResult(seed, ks, zs, hs, rewards, sums, t0,
                                                   t0 + timedelta(seconds=10), 10.0))
    return store
