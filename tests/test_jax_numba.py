"""The numba rollout core called from jitted JAX code (physics.jax_numba, agent.physics=numba).

What it must give is the core's own bits: every period's state, reward and outcomes equal to
physics.rollout.advance_envs on the full segment buffers, on the random and targeted command
sequences of tests/test_jax_physics.py (grazing the stop, resting on it, landings, the bottom
of the travel, a flight under way at the horizon's end), with each lane its own design; under
nested vmaps (seeds x envs) as flat; and, through ControlJaxEnv, ControlVecEnv's transitions.
"""

from functools import lru_cache

import numpy as np
import pytest

jax = pytest.importorskip("jax")

import jax.numpy as jnp  # noqa: E402

from pogo_cli.physics import jax_numba, jit  # noqa: E402
from pogo_cli.physics import rollout as core  # noqa: E402
from pogo_cli.physics import simulator as sim  # noqa: E402
from pogo_cli.physics.outcomes import NAMES  # noqa: E402
from tests.test_jax_physics import _flying_at_the_end, _sequences, _targeted, _task  # noqa: E402

PRESETS = [["control=pogo"], ["control=crawlab"]]


@pytest.fixture(scope="module", autouse=True)
def compiled():
    jit.compile_kernels()  # the numba tier for the reference episodes


@lru_cache(maxsize=None)
def _episode(steps: int):
    """Jitted: (params (n, P), commands (n, steps)) -> per period (rewards, dones, rows) and the final
    state, lanes vmapped (each its own params)."""
    def run(params, start, commands):
        state = jax.vmap(lambda p: jax_numba.reset(p, start, steps))(params)

        def period(state, command):
            state, reward, done = jax.vmap(jax_numba.step)(state, params, command)
            return state, (reward, done, jax.vmap(jax_numba.outcomes)(state, params))

        return jax.lax.scan(period, state, commands.T)
    return jax.jit(run)


def _core_episode(params, start, commands):
    """The same through physics.rollout.advance_envs on full segment buffers."""
    n, steps = commands.shape
    states = np.zeros((n, core.STATE_SIZE))
    segs = np.empty((n, *core.segment_buffers(steps).shape))
    windows = np.empty((n, 2, int(params[0, core.P_SPP]) + 1))
    rows = np.full((n, len(NAMES)), np.nan)
    rewards = np.zeros(n)
    for i in range(n):
        core.start_episode(states[i], params[i], start, steps, 0)
    per_period, done = [], []
    for k in range(steps):
        core.advance_envs(states, params, segs, commands[:, k], windows, rows, rewards)
        per_period.append(rewards.copy())
        done.append(states[:, core.DONE] != 0.0)
    return states, np.array(per_period), np.array(done), rows


def _designs(task, n: int, seed: int) -> np.ndarray:
    """n rollout parameter rows: the task's, its spring constant scaled lane by lane in [0.7, 1]."""
    params = np.tile(np.asarray(task.rollout_params), (n, 1))
    params[:, core.P_ALPHA] *= np.random.default_rng(seed).uniform(0.7, 1.0, n)
    return params


def _assert_the_cores_bits(task, commands, params):
    start = float(task.settings.actuator_start)
    final, (rewards, dones, rows) = _episode(task.steps)(jnp.asarray(params), start, jnp.asarray(commands))
    states, core_rewards, core_dones, core_rows = _core_episode(params, start, commands)
    np.testing.assert_array_equal(np.asarray(final.values)[:, :core.STATE_SIZE], states)
    np.testing.assert_array_equal(np.asarray(rewards), core_rewards)
    np.testing.assert_array_equal(np.asarray(dones), core_dones)
    ended = np.asarray(rows)[-1]
    np.testing.assert_array_equal(ended, core_rows)
    assert not np.isnan(ended).any()
    return np.asarray(rows)


@pytest.mark.parametrize("overrides", PRESETS, ids=lambda o: o[0])
def test_every_period_gives_the_cores_bits(overrides):
    task = _task(*overrides)
    commands = np.vstack([_sequences(task, 60, seed=7), *_targeted(task).values()])
    _assert_the_cores_bits(task, commands, _designs(task, commands.shape[0], seed=3))


@pytest.mark.parametrize("overrides", PRESETS, ids=lambda o: o[0])
def test_1000_random_sequences_per_preset_give_the_cores_bits(overrides):
    # Issue 27's agreement test, asked to 1e-9: on the core itself it holds bit for bit.
    task = _task(*overrides)
    commands = _sequences(task, 1000, seed=27)
    _assert_the_cores_bits(task, commands, _designs(task, 1000, seed=28))


@pytest.mark.parametrize("overrides", PRESETS, ids=lambda o: o[0])
def test_a_flight_under_way_at_the_horizons_end_gives_the_cores_bits(overrides):
    task, commands = _flying_at_the_end(overrides)
    rows = _assert_the_cores_bits(task, commands[None, :], np.asarray(task.rollout_params)[None, :])
    assert rows[-1, 0, NAMES.index("max_height")] > 0.0


def test_the_outcomes_so_far_are_the_cores_at_every_period():
    task = _task("control=pogo")
    commands = _sequences(task, 4, seed=11)
    params = _designs(task, 4, seed=5)
    start = float(task.settings.actuator_start)
    _, (_, _, rows) = _episode(task.steps)(jnp.asarray(params), start, jnp.asarray(commands))
    states = np.zeros((4, core.STATE_SIZE))
    segs = np.empty((4, *core.segment_buffers(task.steps).shape))
    window = np.empty((2, task.samples_per_step + 1))
    scratch = np.empty(len(NAMES))
    for i in range(4):
        core.start_episode(states[i], params[i], start, task.steps, 0)
    for k in range(task.steps):
        for i in range(4):
            core.advance_period(states[i], params[i], segs[i], commands[i, k], window, scratch)
            np.testing.assert_array_equal(np.asarray(rows)[k, i], core.outcome_values(states[i], params[i]))


def test_seeds_by_envs_vmapped_give_the_flat_lanes_bits():
    task = _task("control=pogo")
    commands = _sequences(task, 6, seed=2)
    params = _designs(task, 6, seed=9)
    start = float(task.settings.actuator_start)

    @jax.jit
    def nested(params, commands):  # (2 seeds, 3 envs)
        state = jax.vmap(jax.vmap(lambda p: jax_numba.reset(p, start, task.steps)))(params)

        def period(state, command):
            state, reward, _ = jax.vmap(jax.vmap(jax_numba.step))(state, params, command)
            return state, reward
        return jax.lax.scan(period, state, jnp.moveaxis(commands, -1, 0))

    final, rewards = nested(jnp.asarray(params.reshape(2, 3, -1)), jnp.asarray(commands.reshape(2, 3, -1)))
    flat, (flat_rewards, _, _) = _episode(task.steps)(jnp.asarray(params), start, jnp.asarray(commands))
    np.testing.assert_array_equal(np.asarray(final.values).reshape(6, -1), np.asarray(flat.values))
    np.testing.assert_array_equal(np.asarray(rewards).reshape(task.steps, 6), np.asarray(flat_rewards))


def test_a_finished_episode_is_left_as_it_is_with_reward_zero():
    task = _task("control=pogo")
    params = jnp.asarray(task.rollout_params)
    state = jax_numba.reset(params, float(task.settings.actuator_start), 2)
    for command in (1.0, -1.0):
        state, _, done = jax_numba.step(state, params, command * task.accel_max)
    assert bool(done)
    after, reward, done = jax_numba.step(state, params, task.accel_max)
    assert float(reward) == 0.0 and bool(done)
    for a, b in zip(after, state):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_a_period_that_outgrows_the_window_fails_the_lane_as_the_core_fails(monkeypatch):
    # The window holds every segment a period has needed; one too small must fail the lane (reward
    # NaN, done, outcomes NaN) rather than lose a segment. The kernel's Python form reads WINDOW at
    # each call, so a window of none makes the first period outgrow it.
    task = _task("control=pogo")
    params = np.asarray(task.rollout_params)[None, :]
    periods = getattr(jax_numba._periods, "py_func", jax_numba._periods)
    monkeypatch.setattr(jax_numba, "WINDOW", 0)
    values_in = np.zeros((1, jax_numba.VALUES_SIZE))
    core.start_episode(values_in[0, :core.STATE_SIZE], params[0], float(task.settings.actuator_start),
                       task.steps, 0)
    values, window = np.empty_like(values_in), np.empty((1, 4, 0))
    rewards, rows = np.empty(1), np.empty((1, len(NAMES)))
    periods(values_in, np.empty((1, 4, 0)), params, np.array([task.accel_max]), values, window, rewards, rows,
            np.empty((4, task.steps * 6 + 1)), np.empty((2, task.samples_per_step + 1)))
    assert np.isnan(rewards[0]) and np.isnan(rows).all()
    assert values[0, core.DONE] == 1.0 and values[0, sim.ROD_FAILED] == 1.0 and np.isnan(values[0, core.RETURN])


def test_the_jax_env_on_the_core_gives_the_vector_envs_transitions():
    from pogo_cli.tasks.control.jax_env import ControlJaxEnv
    from pogo_cli.tasks.control.vec_env import ControlVecEnv

    task = _task("control=crawlab")  # episodes that end on their landings: auto-resets at other steps
    n, periods = 4, 2 * task.steps + 30
    actions = np.random.default_rng(4).uniform(-1.1, 1.1, (periods, n, 1)).astype(np.float32)
    vec = ControlVecEnv(task, n)
    vec.seed(0)
    observations = [vec.reset()]
    rewards, dones, ended = [], [], []
    for a in actions:
        obs, reward, done, infos = vec.step(a)
        observations.append(obs)
        rewards.append(reward)
        dones.append(done)
        ended.extend([list(info["outcomes"].values()) for info in infos if "outcomes" in info])
    env = ControlJaxEnv(task, training=False, physics="numba")
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    state, obs = jax.vmap(env.reset)(keys)

    @jax.jit
    def run(state, actions):
        def one(state, a):
            state, obs, reward, done, episode = jax.vmap(env.step)(keys, state, a)
            return state, (obs, reward, done, episode.outcomes)
        return jax.lax.scan(one, state, actions)

    _, (jax_obs, jax_rewards, jax_dones, outcomes) = run(state, jnp.asarray(actions))
    np.testing.assert_array_equal(np.asarray(obs), observations[0])
    np.testing.assert_array_equal(np.asarray(jax_obs), np.array(observations[1:]))
    np.testing.assert_array_equal(np.asarray(jax_rewards).astype(np.float32), np.array(rewards))
    np.testing.assert_array_equal(np.asarray(jax_dones), np.array(dones))
    at_done = [np.asarray(outcomes)[t, e] for t, e in np.argwhere(np.array(dones))]
    assert len(at_done) > n  # every env ended at least one episode, some more
    np.testing.assert_array_equal(np.array(at_done), np.array(ended))
