"""ControlVecEnv (issue 27): N envs in one kernel call give the transitions of N single ControlEnvs
in SB3's DummyVecEnv with the same seed, bit for bit, auto-reset and terminal_observation included."""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from pogo_cli.config.loader import load
from pogo_cli.tasks.control.env import ControlEnv
from pogo_cli.tasks.control.task import ControlTask
from pogo_cli.tasks.control.vec_env import ControlVecEnv


def _task(*overrides):
    return ControlTask.from_config(load(["task=control", *overrides]))


def _single_envs(task, n, seed, **kwargs):
    env = DummyVecEnv([lambda: ControlEnv(task, **kwargs) for _ in range(n)])
    env.seed(seed)
    return env


def _actions(rng, n, steps):
    # Uniform commands with a share beyond the bounds, NaN-free (a NaN command fails the episode).
    return rng.uniform(-1.3, 1.3, size=(steps, n, 1)).astype(np.float32)


@pytest.mark.parametrize("preset, training", [("pogo", False), ("pogo", True), ("crawlab", True)])
def test_n_envs_step_as_n_single_envs_bit_for_bit(preset, training):
    task = _task(f"control={preset}")
    n, seed = 5, 1234
    steps = task.steps * 2 + 37  # every env through at least two auto-resets
    single = _single_envs(task, n, seed, training=training)
    vector = ControlVecEnv(task, n, training=training)
    vector.seed(seed)
    np.testing.assert_array_equal(vector.reset(), single.reset())
    ends = 0
    for actions in _actions(np.random.default_rng(7), n, steps):
        obs_v, rew_v, done_v, info_v = vector.step(actions)
        obs_s, rew_s, done_s, info_s = single.step(actions)
        np.testing.assert_array_equal(obs_v, obs_s)
        assert rew_v.dtype == rew_s.dtype == np.float32
        np.testing.assert_array_equal(rew_v, rew_s)
        np.testing.assert_array_equal(done_v, done_s)
        for i in np.flatnonzero(done_s):
            ends += 1
            np.testing.assert_array_equal(info_v[i]["terminal_observation"], info_s[i]["terminal_observation"])
            for key in ("episode_return", "episode_steps", "TimeLimit.truncated"):
                assert info_v[i][key] == info_s[i][key], key
            assert info_v[i]["outcomes"].keys() == info_s[i]["outcomes"].keys()
            np.testing.assert_array_equal(list(info_v[i]["outcomes"].values()),
                                          list(info_s[i]["outcomes"].values()))
    assert ends >= 2 * n


def test_crawlab_episodes_end_at_their_landings_at_different_steps():
    # Landings end episodes early, each at its own step: the envs' resets fall out of step.
    task = _task("control=crawlab")
    vector = ControlVecEnv(task, 4, training=True)
    vector.seed(3)
    vector.reset()
    lengths = set()
    rng = np.random.default_rng(11)
    for _ in range(3 * task.steps):
        _, _, dones, infos = vector.step(rng.uniform(-1, 1, size=(4, 1)))
        lengths.update(infos[i]["episode_steps"] for i in np.flatnonzero(dones))
    assert len(lengths) > 1 and max(lengths) <= task.steps


def test_one_env_is_the_single_env():
    task = _task()
    vector, single = ControlVecEnv(task, 1), _single_envs(task, 1, 5)
    vector.seed(5)
    np.testing.assert_array_equal(vector.reset(), single.reset())
    for actions in _actions(np.random.default_rng(1), 1, task.steps):
        for a, b in zip(vector.step(actions)[:3], single.step(actions)[:3]):
            np.testing.assert_array_equal(a, b)


def test_each_env_can_control_its_own_design():
    task = _task()
    other = task.with_model(spring_k=9000.0)
    vector = ControlVecEnv(task, 2)
    vector.set_tasks([task, other])
    vector.reset()
    actions = np.full((2, 1), 0.5, dtype=np.float32)
    for _ in range(task.steps):
        _, _, dones, infos = vector.step(actions)
    assert dones.all()
    heights = [infos[i]["outcomes"]["max_height"] for i in range(2)]
    commands = np.full(task.steps, 0.5 * task.accel_max)
    assert heights == [task.rollout(commands).outcomes["max_height"], other.rollout(commands).outcomes["max_height"]]


def test_partial_episodes_report_what_was_spent():
    task = _task()
    vector = ControlVecEnv(task, 3)
    vector.seed(0)
    vector.reset()
    assert vector.partial_episodes() == [None, None, None]
    for _ in range(7):
        vector.step(np.zeros((3, 1), dtype=np.float32))
    found = vector.partial_episodes()
    assert [f["episode_steps"] for f in found] == [7, 7, 7]
    replay = task.rollout(np.zeros(7))
    assert found[0]["outcomes"]["max_height"] == replay.outcomes["max_height"]


def test_zero_envs_is_refused():
    with pytest.raises(ValueError, match="n_envs must be at least 1"):
        ControlVecEnv(_task(), 0)


def test_one_env_keeps_every_hash_and_more_envs_make_another_experiment_of_the_same_task():
    from pogo_cli.experiments.spec import build_run_spec

    base = build_run_spec(["task=control"])
    same = build_run_spec(["task=control", "control.n_envs=1"])
    vector = build_run_spec(["task=control", "control.n_envs=8"])
    assert same.config_hash == base.config_hash
    assert "n_envs" not in base.identity["control"] and vector.identity["control"]["n_envs"] == 8
    assert vector.config_hash != base.config_hash
    # How a seed trains is not the task: the trajectory optimum is the same one.
    assert vector.task.config_hash == base.task.config_hash


def test_n_envs_is_checked():
    from pogo_cli.errors import UsageError
    from pogo_cli.experiments.spec import build_run_spec

    with pytest.raises(UsageError, match="control.n_envs"):
        build_run_spec(["task=control", "control.n_envs=0"])


def test_a_ppo_seed_trains_on_the_vector_env_and_records_its_budget_of_episodes():
    from pogo_cli.experiments.spec import build_run_spec
    from pogo_cli.learners import train_seed

    spec = build_run_spec(["task=control", "agent=ppo", "control.n_envs=4", "episodes=10", "agent.n_steps=50",
                           "agent.batch_size=50", "agent.n_epochs=1"])
    result = train_seed(spec, spec.seeds[0])
    assert result.episodes == 10
    steps = dict((name, values) for kind, name, values in result.extra_values)["steps"]
    assert steps.tolist() == [100.0] * 10
    assert np.all(np.isfinite(result.height)) and result.recommendation is not None
