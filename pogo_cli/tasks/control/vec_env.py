"""ControlVecEnv: N control episodes stepped by one kernel call, with SB3's VecEnv semantics.

One ``step`` advances every env by one control period in one call of the rollout core
(physics.rollout.advance_envs), then builds the N observations with a few numpy operations.
An env whose episode ends is reset at once (auto-reset): its ``infos[i]`` carries the
episode's ``outcomes``, ``episode_return`` and ``episode_steps`` as ControlEnv's final
``info`` does, and its last observation as ``terminal_observation``; the returned
observation is the new episode's first, as SB3's DummyVecEnv gives it.

Env i is seeded with ``seed + i`` (VecEnv.seed), and draws its training starts from its own
generator, so N envs give the transitions of N single ControlEnvs in a DummyVecEnv with the
same seed, bit for bit: observations, rewards (float32, as DummyVecEnv stores them), dones and
the final infos (tests/test_vec_env.py). What a single env's info also reports at every step
(the command, the rod's and the actuator's state) is left out here: it is the observation's
content, and building N dicts of it per step would cost more than the physics.
"""

from __future__ import annotations

import numpy as np
from gymnasium.utils import seeding
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from pogo_cli.physics import rollout as core
from pogo_cli.physics.outcomes import NAMES
from pogo_cli.tasks.control.env import ControlEnv
from pogo_cli.tasks.control.task import ControlTask


class ControlVecEnv(VecEnv):
    """``n_envs`` episodes of ``task`` (a ControlTask), as ControlEnv(task, training=...,
    design_bounds=...) each; ``design_units`` (n_envs, d) gives each env its own observed
    design (co-design; with ``tasks`` its own ControlTask too, :meth:`set_tasks`)."""

    def __init__(self, task: ControlTask, n_envs: int, *, training: bool = False, design_bounds=None,
                 design_units=None):
        if n_envs < 1:
            raise ValueError(f"n_envs must be at least 1, got {n_envs}")
        units = [None] * n_envs if design_units is None else list(design_units)
        # One ControlEnv per env holds its observation constants and spaces; stepping is here.
        self._envs = [ControlEnv(task, training=training, design_bounds=design_bounds, design_unit=unit)
                      for unit in units]
        first = self._envs[0]
        super().__init__(n_envs, first.observation_space, first.action_space)
        self.training = bool(training)
        steps = task.steps
        self._states = np.zeros((n_envs, core.STATE_SIZE))
        self._segs = np.empty((n_envs, *core.segment_buffers(steps).shape))
        self._windows = np.empty((n_envs, 2, task.samples_per_step + 1))
        self._rows = np.full((n_envs, len(NAMES)), np.nan)
        self._rewards = np.zeros(n_envs)
        self._commands = np.zeros(n_envs)
        self._k = np.zeros(n_envs, dtype=np.int64)
        self._rngs: list[np.random.Generator | None] = [None] * n_envs
        self._actions = np.zeros((n_envs, 1), dtype=np.float32)
        #: Envs whose episode in flight was recorded cut (end_episodes): none until their next start.
        self._cut = np.zeros(n_envs, dtype=bool)
        #: A co-design method's hook: called with env i as each of its episodes starts, it may return
        #: (task, design_unit) for that episode (a design drawn per episode), or None to keep env i's.
        self.next_task = None
        self._set_tasks([task] * n_envs)

    # -- the tasks --------------------------------------------------------------

    def _set_tasks(self, tasks) -> None:
        self.tasks = list(tasks)
        self._params = np.stack([t.rollout_params for t in self.tasks])
        first = self.tasks[0]
        self._accel_max = np.array([t.accel_max for t in self.tasks])
        self._velocity_max = np.array([t.velocity_max for t in self.tasks])
        self._travel = float(first.settings.travel)
        self._horizon = float(first.settings.horizon)
        self._spp = first.samples_per_step
        self._sample_interval = float(first.model.sample_interval)
        self._height_scale = float(first.settings.height_scale)
        self._velocity_scale = np.array([env._velocity_scale for env in self._envs])
        self._design_obs = np.stack([env._design_obs for env in self._envs])

    def set_tasks(self, tasks, design_units=None) -> None:
        """Each env controls its own design from its next reset on (co-design), as
        ControlEnv.set_task; the settings must be the first task's."""
        units = [None] * self.num_envs if design_units is None else list(design_units)
        for env, task, unit in zip(self._envs, tasks, units):
            env.set_task(task, unit)
        self._set_tasks(tasks)

    def _set_env_task(self, i: int, task: ControlTask, design_unit=None) -> None:
        """Env i on ``task`` (the settings must be the first task's) from its next start."""
        env = self._envs[i]
        env.set_task(task, design_unit)
        self.tasks[i] = task
        self._params[i] = task.rollout_params
        self._accel_max[i] = task.accel_max
        self._velocity_max[i] = task.velocity_max
        self._velocity_scale[i] = env._velocity_scale
        self._design_obs[i] = env._design_obs

    # -- VecEnv -------------------------------------------------------------------

    def reset(self):
        for i in range(self.num_envs):
            if self._seeds[i] is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(self._seeds[i])
            self._start(i)
        self._reset_seeds()
        self._reset_options()
        return self._observations(np.arange(self.num_envs))

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float32).reshape(self.num_envs, -1)

    def step_wait(self):
        # As ControlEnv.step: the float32 action as a float, clipped to [-1, 1], NaN kept, times A.
        a = self._actions[:, 0].astype(np.float64)
        u = np.where(a > 1.0, 1.0, np.where(a < -1.0, -1.0, a)) * self._accel_max
        self._commands[:] = u
        states = self._states
        core.advance_envs(states, self._params, self._segs, self._commands, self._windows, self._rows,
                          self._rewards)
        failed = np.flatnonzero(states[:, core.sim.ROD_FAILED] != 0.0)
        if failed.size:
            raise self.tasks[failed[0]].failure(states[failed[0]])
        self._k += 1
        everyone = np.arange(self.num_envs)
        observations = self._observations(everyone)
        rewards = self._rewards.astype(np.float32)
        dones = states[:, core.DONE] != 0.0
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(dones).tolist():
            infos[i] = {"TimeLimit.truncated": False, "terminal_observation": observations[i].copy(),
                        "outcomes": dict(zip(NAMES, self._rows[i].tolist())),
                        "episode_return": float(states[i, core.RETURN]), "episode_steps": int(self._k[i])}
            self._start(i)
            observations[i] = self._observations(np.array([i]))[0]
        return observations, rewards, dones, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices=None) -> list:
        return [getattr(self._envs[i], attr_name) for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        for i in self._get_indices(indices):
            setattr(self._envs[i], attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        return [getattr(self._envs[i], method_name)(*method_args, **method_kwargs) for i in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    # -- episodes -------------------------------------------------------------

    def partial_episodes(self) -> list[dict | None]:
        """Each env's episode in flight as its final info would give it had it ended now (as
        ControlEnv.partial_episode), or None for an env that has not stepped since its reset."""
        found: list[dict | None] = []
        for i in range(self.num_envs):
            if self._k[i] == 0 or self._cut[i]:
                found.append(None)
                continue
            row = core.outcome_values(self._states[i], self._params[i])
            found.append({"outcomes": dict(zip(NAMES, row.tolist())),
                          "episode_return": float(self._states[i, core.RETURN]), "episode_steps": int(self._k[i])})
        return found

    def end_episodes(self) -> None:
        """The episodes in flight were recorded cut: :meth:`partial_episodes` gives None for them
        until each env starts its next."""
        self._cut[:] = True

    def _start(self, i: int) -> None:
        if self.next_task is not None:
            chosen = self.next_task(i)
            if chosen is not None:
                self._set_env_task(i, *chosen)
        self._cut[i] = False
        task = self.tasks[i]
        start = task.settings.actuator_start
        if self.training and task.settings.actuator_start_training == "uniform":
            start = float(self._rngs[i].uniform(task.travel_low, 0.0))
        # Every env step is one simulation for the kernels' tiers, as ControlEnv counts it.
        task.use_compiled_for(task.steps, designs=task.steps)
        core.start_episode(self._states[i], self._params[i], float(start), task.steps, 0)
        self._k[i] = 0

    def _observations(self, which: np.ndarray) -> np.ndarray:
        """ControlEnv._observation of envs ``which``, as float32 rows: the same operations in
        the same order, elementwise, so the same bits."""
        states = self._states[which]
        x, xdot = states[:, core.X_END], states[:, core.V_END]
        x_a, xdot_a = states[:, core.ACT_X], states[:, core.ACT_V]
        travel = self._travel
        position = 2.0 * (x_a + travel) / travel - 1.0
        position = np.where(position > 1.0, 1.0, np.where(position < -1.0, -1.0, position))
        velocity = xdot_a / self._velocity_max[which]
        velocity = np.where(velocity > 1.0, 1.0, np.where(velocity < -1.0, -1.0, velocity))
        time = (self._k[which] * self._spp) * self._sample_interval / self._horizon
        time = np.where(time > 1.0, 1.0, np.where(time < 0.0, 0.0, time))
        columns = np.column_stack([x / self._height_scale, xdot / self._velocity_scale[which], position, velocity,
                                   time, self._design_obs[which].astype(np.float64)])
        return columns.astype(np.float32)
