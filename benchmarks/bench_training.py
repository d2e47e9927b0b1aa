"""Training pipeline overhead: pogo's whole pipeline against bare TD3, same hyperparameters and backend.

Baseline: TD3 (the default ``agent.backend``, built by pogo's ``build_model``)
with the paper's settings on an environment whose step costs nothing (zero
observation, zero reward), measured in the same run. pogo's figure includes
the simulator, the episode recorder and the database writes. The backends
themselves are compared in ``bench_td3``.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
import tempfile
import time

import gymnasium as gym
import numpy as np

EPISODES = int(os.environ.get("POGO_BENCH_EPISODES", "400"))
SEEDS = (1042, 7671, 163)


class ZeroCostEnv(gym.Env):
    """Same spaces as pogo's DesignEnv; the step does no work."""

    def __init__(self):
        big = np.finfo(np.float32).max
        self.observation_space = gym.spaces.Box(-big, big, shape=(4,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._zero = np.zeros(4, dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._zero, {}

    def step(self, action):
        return self._zero, 0.0, True, False, {}


def _bare_seeds(seeds, episodes):
    """Train bare SB3 TD3 for each seed; returns wall seconds."""
    import torch

    from pogo_cli.experiments.spec import build_run_spec
    from pogo_cli.learners.td3 import build_model

    torch.set_num_threads(1)
    settings = build_run_spec([f"episodes={episodes}"]).agent
    start = time.perf_counter()
    for seed in seeds:
        model = build_model(settings, ZeroCostEnv(), seed, episodes)
        model.learn(total_timesteps=episodes)
    return time.perf_counter() - start


def _bare_worker(seeds, episodes, queue):
    queue.put(_bare_seeds(seeds, episodes))


def _pogo_seeds(seeds_count, n_jobs, episodes):
    from pogo_cli.experiments.orchestrate import run_experiment
    from pogo_cli.experiments.spec import build_run_spec
    from pogo_cli.store import Store

    with tempfile.TemporaryDirectory() as tmp:
        store = Store.open(os.path.join(tmp, "bench.db"))
        spec = build_run_spec([f"episodes={episodes}", f"seeds.count={seeds_count}", f"n_jobs={n_jobs}"])
        start = time.perf_counter()
        run_experiment(spec, store, progress=False)
        wall = time.perf_counter() - start
        store.close()
    return wall


def run() -> dict:
    ctx = mp.get_context("spawn")
    # Warm up both paths in this process (imports, numba's cached kernels): a
    # once-per-process start-up cost is not a per-seed cost.
    _bare_seeds([1], 110)
    _pogo_seeds(1, 1, 110)
    bare = _bare_seeds(SEEDS, EPISODES) / len(SEEDS)
    pogo = _pogo_seeds(len(SEEDS), 1, EPISODES) / len(SEEDS)

    # Two independent bare processes, 3 seeds each, at the same time, against
    # pogo training 6 seeds on n_jobs=2; both walls include process start-up.
    queue = ctx.Queue()
    procs = [ctx.Process(target=_bare_worker, args=(SEEDS, EPISODES, queue)) for _ in range(2)]
    start = time.perf_counter()
    for p in procs:
        p.start()
    for p in procs:
        p.join()
    bare_pair_wall = time.perf_counter() - start
    bare_pair = 2 * len(SEEDS) / bare_pair_wall
    pogo_pair = 2 * len(SEEDS) / _pogo_seeds(2 * len(SEEDS), 2, EPISODES)

    from pogo_cli.experiments.spec import build_run_spec

    backend = build_run_spec([]).agent.backend
    print(f"episodes per seed:                              {EPISODES}")
    print(f"bare TD3 ({backend} backend), zero-cost env, 1 process: {bare:7.2f} s/seed")
    print(f"pogo pipeline (simulate, record, store), n_jobs=1: {pogo:7.2f} s/seed")
    print(f"ratio pogo / bare (limit 1.10):                 {pogo / bare:7.3f}")
    print(f"two bare TD3 processes (wall incl. start-up):   {bare_pair:7.3f} seeds/s")
    print(f"pogo n_jobs=2 (wall incl. worker start-up):     {pogo_pair:7.3f} seeds/s")
    print(f"throughput pogo / two bare processes (>= 0.95): {pogo_pair / bare_pair:7.3f}")
    return {"bare_s": bare, "pogo_s": pogo, "ratio": pogo / bare, "throughput_ratio": pogo_pair / bare_pair}


if __name__ == "__main__":
    sys.exit(run() and 0)
