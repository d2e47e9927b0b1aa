import warnings

import numpy as np
import pytest

from pogo_cli.experiments.spec import build_run_spec
from pogo_cli.physics.params import Design
from pogo_cli.physics.simulator import Simulator
from pogo_cli.tasks.design.env import make_env

from presets import COMMAND, MODEL


@pytest.fixture(scope="module")
def env():
    return make_env(build_run_spec(["space=broad", "reward=target"]))


def test_gymnasium_and_sb3_checkers_pass_without_warnings(env):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check(make_env(build_run_spec([])), skip_render_check=True)
        sb3_check(make_env(build_run_spec(["space=broad"])), warn=True)


def test_series_observation_passes_the_checkers():
    from gymnasium.utils.env_checker import check_env as gym_check

    env = make_env(build_run_spec(["env.observation=series"]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check(env, skip_render_check=True)
    obs, _, _, _, _ = env.step(np.zeros(2, dtype=np.float32))
    assert obs.shape == (4, 1001)


def test_reset_returns_zeros(env):
    obs, info = env.reset(seed=1)
    assert obs.shape == (4,) and obs.dtype == np.float32
    assert np.all(obs == 0) and info == {}


def test_step_simulates_the_mapped_design_and_ends_the_episode(env):
    env.reset()
    obs, reward, terminated, truncated, info = env.step(np.array([-1.0, 1.0], dtype=np.float32))
    assert terminated is True and truncated is False
    assert tuple(info["design"]) == (576.0, 0.1425)
    jump = Simulator(MODEL, COMMAND).simulate(Design(576.0, 0.1425))
    assert info["height"] == jump.max_height
    np.testing.assert_array_equal(info["sums"], jump.sums)
    np.testing.assert_array_equal(obs, jump.sums.astype(np.float32))
    assert reward == pytest.approx(1.0 / (abs(jump.max_height - 0.1) / 0.1 + 1.0), rel=1e-15)
    assert info["reward"] == reward


def test_action_maps_linearly_and_clips(env):
    space = env.space
    assert space.to_design([0.0, 0.0]) == pytest.approx((5760.0, 0.075), rel=1e-14)
    assert tuple(space.to_design([1.0, -1.0])) == (10944.0, 0.0075)
    assert tuple(space.to_design([3.0, -7.0])) == (10944.0, 0.0075)
    np.testing.assert_allclose(space.to_action(space.to_design([0.3, -0.2])), [0.3, -0.2], atol=1e-12)


def test_height_reward_is_the_height():
    env = make_env(build_run_spec(["reward=height"]))
    env.reset()
    _, reward, _, _, info = env.step(np.array([0.0, 0.0], dtype=np.float32))
    assert reward == info["height"]
