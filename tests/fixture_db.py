"""A small hand-made results database whose tables can be checked by hand."""

from __future__ import annotations

from datetime import datetime, timedelta, timezone

import numpy as np

from pogo_cli.core.results import SeedResult
from pogo_cli.experiments.spec import build_run_spec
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
            store.write_seed(record.id, SeedResult(seed, ("spring_k", "zeta"), np.column_stack([ks, zs]),
                                                   hs, rewards, sums, t0,
                                                   t0 + timedelta(seconds=10), 10.0))
    return store


#: The controller fixture: 2 seeds of PPO on control=pogo, 3 episodes each, and the commands of
#: each seed's evaluation rollout (bang-bang moves of 3 and 4 periods).
CONTROL_EPISODES = 3
CONTROL_COMMANDS = {0: [-63.2] * 3 + [63.2] * 3 + [0.0] * 94,
                    1: [-63.2] * 4 + [63.2] * 4 + [0.0] * 92}


def add_controller(store, *overrides: str) -> None:
    """A hand-made controller experiment (real rollouts of CONTROL_COMMANDS, made-up training
    episodes) and a trajectory optimum above both rollouts (a bang-bang pumping sequence);
    ``overrides`` go to its config (``control.reward=height``)."""
    from pogo_cli.core.results import Recommendation
    from pogo_cli.physics.outcomes import NAMES
    from pogo_cli.tasks.control.truth import trajectory

    # A PPO rollout (n_steps) that fits the 3 episodes of 100 steps: pogo refuses one that never updates.
    spec = build_run_spec(["task=control", "agent=ppo", "agent.n_steps=200", "agent.batch_size=50", "seeds.count=2",
                           f"episodes={CONTROL_EPISODES}", *overrides])
    task = spec.task
    record = store.open_experiment(spec)
    t0 = datetime(2026, 1, 1, tzinfo=timezone.utc)
    n = CONTROL_EPISODES
    for index, seed in enumerate(spec.seeds):
        rollout = task.rollout(CONTROL_COMMANDS[index])
        outcomes = np.tile(rollout.outcome_values, (n, 1))
        outcomes[:, 0] = 0.01 * (1 + np.arange(n)) + 0.001 * index  # training heights 1, 2, 3 cm
        rec = Recommendation(np.array([5760.0, 0.01]), rollout.outcomes["max_height"], rollout.episode_return,
                             rollout.outcomes)
        series = tuple(("sample", name, np.asarray(getattr(rollout, name), dtype=float))
                       for name in ("t", "x", "xdot", "x_a", "xdot_a"))
        series += (("period", "command", rollout.commands), ("period", "reward", rollout.rewards))
        store.write_seed(record.id, SeedResult(
            seed, ("spring_k", "zeta"), np.tile([5760.0, 0.01], (n, 1)), outcomes[:, 0].copy(), outcomes[:, 0].copy(),
            outcomes[:, [NAMES.index(s) for s in ("sum_x", "sum_xdot", "sum_xa", "sum_xadot")]], t0,
            t0 + timedelta(seconds=20 + index), 20.0 + index,
            recommendation=rec, outcomes=outcomes, extra_values=(("episode", "steps", np.full(n, 100.0)),),
            rollout=series))
    pumping = np.array(([-63.2] * 6 + [63.2] * 11 + [-63.2] * 40 + [63.2] * 3 + [-63.2] * 40), dtype=float)
    best = task.rollout(pumping)
    store.write_truth(trajectory(task, pumping, best.episode_return, best.outcomes["max_height"], "hand", 1, 0.1))
