"""The control task's env in JAX (agent.backend=jax): ControlEnv's observation, action and
auto-reset over the rollout core, as pure functions: the core itself through XLA's FFI (physics.jax_numba) or its JAX
mirror (physics.jax_rollout).

Implements pogo_cli.learners.jax_ppo.JaxEnv: ``reset(key)`` and ``step(key, state, action)``,
jittable and vmappable. The observation is ControlEnv's, computed from the same state entries
with the same operations (float64, then float32); the action is ControlEnv's (clipped to
[-1, 1], times A); a training start is drawn uniformly in the travel where the preset says
so, from the step's key. A done step returns the next episode's first state and observation,
and the finished episode's record (:class:`Episode`).
"""

from __future__ import annotations

import copy
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from pogo_cli.physics import jax_rollout
from pogo_cli.tasks.control.task import ControlTask

#: agent.physics: what the env steps. ``numba``: the rollout core itself, called from the jitted
#: code through XLA's FFI (CPU only; the numba env's transitions bit for bit); ``jax``: its XLA
#: mirror, jitted with the learner (any device; agrees with the core to rounding).
PHYSICS = ("numba", "jax")


def physics_module(name: str):
    """The module of reset/step/outcomes that agent.physics ``name`` steps (see PHYSICS)."""
    if name == "jax":
        return jax_rollout
    if name == "numba":
        # numba and the FFI handlers only where the env steps them (a process on the mirror never compiles them).
        from pogo_cli.physics import jax_numba

        return jax_numba
    raise ValueError(f"agent.physics must be one of {', '.join(PHYSICS)}, got {name!r}")


class Episode(NamedTuple):
    """What a finished episode records: its outcomes (physics.outcomes.NAMES' order and units),
    return (the reward's unit) and length (env steps)."""

    outcomes: jax.Array
    episode_return: jax.Array
    steps: jax.Array


class ControlJaxEnv:
    """``task``'s episodes (a ControlTask) as a JAX env; ``training`` draws the actuator's start as
    ``control.actuator_start_training`` says; ``design_obs`` (d,) in [-1, 1] is appended to every
    observation (control.observe_design); ``physics`` what it steps (PHYSICS)."""

    def __init__(self, task: ControlTask, *, training: bool = False, design_obs=None, physics: str):
        s = task.settings
        self.task = task
        self.physics_name = physics
        self.physics = physics_module(physics)
        self.params = jnp.asarray(task.rollout_params)
        self.steps = int(task.steps)
        self._height_scale = float(s.height_scale)
        self._velocity_scale = math.sqrt(2.0 * task.model.gravity * s.height_scale)
        self._travel = float(s.travel)
        self._velocity_max = float(task.velocity_max)
        self._accel_max = float(task.accel_max)
        self._period_s = float(task.samples_per_step * task.model.sample_interval)
        self._spp = int(task.samples_per_step)
        self._sample_interval = float(task.model.sample_interval)
        self._horizon = float(s.horizon)
        self._start = float(s.actuator_start)
        self._travel_low = float(task.travel_low)
        self._uniform_start = bool(training) and s.actuator_start_training == "uniform"
        self._design_obs = jnp.asarray(np.zeros(0) if design_obs is None else np.asarray(design_obs, np.float32),
                                       jnp.float32)
        self.observation_size = 5 + int(self._design_obs.shape[0])

    def with_params(self, params) -> "ControlJaxEnv":
        """This env on another design: ``params`` is that design's task.rollout_params (a traced
        array under jit and vmap, so one compiled env serves every design of a space). The
        observation and the action do not depend on the design (the actuator and the scales are
        the space's), so only the physics' parameters change."""
        env = copy.copy(self)
        env.params = params
        return env

    def reset(self, key):
        start = jax.random.uniform(key, (), jnp.float64, self._travel_low, 0.0) if self._uniform_start \
            else jnp.asarray(self._start, jnp.float64)
        state = self.physics.reset(self.params, start, self.steps)
        return state, self.observation(state)

    def step(self, key, state, action):
        after, reward, done, episode = self.advance(state, action)
        fresh, fresh_obs = self.reset(key)
        next_state, obs = self.continue_or_restart(done, after, fresh, fresh_obs)
        return next_state, obs, reward, done, episode

    def advance(self, state, action):
        """One period of ``action`` (1,) in [-1, 1], no reset: (the state after it, the reward,
        whether the episode ended, the episode's record so far (:class:`Episode`))."""
        a = jnp.asarray(action, jnp.float32)[0].astype(jnp.float64)
        # jnp.clip keeps NaN, as ControlEnv's comparison chain does.
        command = jnp.clip(a, -1.0, 1.0) * self._accel_max
        after, reward, done = self.physics.step(state, self.params, command)
        episode = Episode(self.physics.outcomes(after, self.params), after.episode_return, after.period)
        return after, reward, done, episode

    def continue_or_restart(self, done, after, fresh, fresh_obs):
        """(state, observation): the next episode's first (``fresh``) where ``done``, else ``after``'s."""
        next_state = jax.tree_util.tree_map(lambda new, old: jnp.where(done, new, old), fresh, after)
        return next_state, jnp.where(done, fresh_obs, self.observation(after))

    def observation(self, state) -> jax.Array:
        """ControlEnv._observation of ``state`` (float32, (observation_size,))."""
        # Behind a barrier, XLA cannot fold the constants into the products (2 (x + T) / T - 1 became
        # (x + T) * 40 - 1, an ulp off ControlEnv's value, and a float32 ulp in 1 of 3,000 observations).
        travel, velocity_max, horizon, height_scale, velocity_scale = jax.lax.optimization_barrier(
            tuple(jnp.asarray(c, jnp.float64) for c in (self._travel, self._velocity_max, self._horizon,
                                                         self._height_scale, self._velocity_scale)))
        position = jnp.clip(2.0 * (state.act_x + travel) / travel - 1.0, -1.0, 1.0)
        velocity = jnp.clip(state.act_v / velocity_max, -1.0, 1.0)
        time = jnp.clip((state.period * self._spp) * self._sample_interval / horizon, 0.0, 1.0)
        rod = jnp.stack([state.x_end / height_scale, state.v_end / velocity_scale, position, velocity,
                         time]).astype(jnp.float32)
        return jnp.concatenate([rod, self._design_obs])
