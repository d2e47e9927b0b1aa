"""ControlEnv: the Gymnasium env of the control task, one step per control period.

Action: the actuator's acceleration command, normalised to [-1, 1] (times A),
held for the period and passed through the actuator's limit rule
(physics.actuator). Observation (float32): the rod height x / h and velocity
xdot / sqrt(2 g h) (h = control.height_scale), the actuator's position
mapped from its travel [-travel, 0] to [-1, 1], its velocity / V, and the time
/ horizon; with ``control.observe_design`` also the design's spring constant
and damping ratio normalised to [-1, 1] over the design space (the next
issue's design-conditioned policies).

Each step is one period of the rollout core (physics.rollout.advance_period):
the env carries the episode's state (the rod, the actuator, the outcome
accumulators) from step to step, so a step costs the same at every index, and
the rod's state at the period's end and the outcomes so far are the bits of
``ControlTask.rollout`` (the same kernel). The episode ends (terminated) at the
horizon, or after ``control.landings`` landings; time is observed, so the end
of the horizon is a true end of the episode, not a truncation.

``info`` at the end carries the episode's outcomes (``outcomes``), its return
(``episode_return``, the step rewards summed left to right) and length
(``episode_steps``): the same numbers ``ControlTask.rollout`` gives for the
same actions.
"""

from __future__ import annotations

import math
import operator

import gymnasium as gym
import numpy as np

from pogo_cli.physics import rollout as core
from pogo_cli.physics.outcomes import NAMES
from pogo_cli.tasks.control.task import ControlTask


class ControlEnv(gym.Env):
    """The control task as a Gymnasium env; ``training`` draws the actuator's start as
    ``control.actuator_start_training`` says (evaluation always starts at ``actuator_start``)."""

    metadata = {"render_modes": []}

    def __init__(self, task: ControlTask, *, training: bool = False, design_bounds=None, design_unit=None):
        super().__init__()
        self.task = task
        self.training = bool(training)
        s = task.settings
        self._height_scale = float(s.height_scale)
        self._velocity_scale = math.sqrt(2.0 * task.model.gravity * s.height_scale)
        self._design_obs = np.zeros(0, dtype=np.float32)
        if s.observe_design:
            if design_unit is not None:
                # A co-design space's variables, already normalised to [-1, 1] (pogo_cli.codesign).
                self._design_obs = np.clip(np.asarray(design_unit, dtype=np.float32).ravel(), -1.0, 1.0)
            elif design_bounds is None:
                raise ValueError("control.observe_design needs the design space's bounds")
            else:
                # The rod's two keys (physics.params.ROD_DESIGN), each over its (low, high).
                self._design_obs = np.array([_unit(value, low, high) for value, (low, high)
                                             in zip(task.model.rod_design(), design_bounds)], dtype=np.float32)
        n_obs = 5 + self._design_obs.shape[0]
        # The rod's state is unbounded in principle; finite limits keep the env checkers quiet.
        big = np.finfo(np.float32).max
        low = np.full(n_obs, -big, dtype=np.float32)
        high = np.full(n_obs, big, dtype=np.float32)
        low[2:5] = (-1.0, -1.0, 0.0)
        high[2:5] = (1.0, 1.0, 1.0)
        if self._design_obs.size:
            low[5:], high[5:] = -1.0, 1.0
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._spp = task.samples_per_step
        self._sample_interval = float(task.model.sample_interval)
        # The episode's state (physics.rollout's layout), its segment buffer, the period's
        # samples and the outcome row: allocated once, carried from step to step.
        self._state = np.zeros(core.STATE_SIZE)
        self._segs = core.segment_buffers(task.steps)
        self._window = np.empty((2, self._spp + 1))
        self._row = np.full(len(NAMES), np.nan)
        self._params = task.rollout_params
        self._k = 0
        self._done = True
        self._read_task_constants()

    def _read_task_constants(self) -> None:
        # A step is ~10 us: the task's properties are read once per task, not at every step.
        task = self.task
        self._accel_max = task.accel_max
        self._velocity_max = task.velocity_max
        self._travel = float(task.settings.travel)
        self._horizon = float(task.settings.horizon)
        self._design_values = self._design_obs.tolist()  # float32 values, exact as Python floats

    def set_task(self, task: ControlTask, design_unit=None) -> None:
        """Control another design from the next ``reset`` on (co-design: the same grid and
        settings, another model); ``design_unit``: its observed variables in [-1, 1]."""
        if task.steps != self.task.steps or task.settings != self.task.settings:
            raise ValueError("set_task: the new task must have the same control settings")
        if self._design_obs.size:
            unit = np.clip(np.asarray(design_unit, dtype=np.float32).ravel(), -1.0, 1.0)
            if unit.shape != self._design_obs.shape:
                raise ValueError(f"set_task: {unit.shape[0]} design values for {self._design_obs.shape[0]}")
            self._design_obs = unit
        self.task = task
        self._done = True
        self._read_task_constants()

    @property
    def max_episode_steps(self) -> int:
        """Env steps of a whole episode (the horizon's periods)."""
        return self.task.steps

    def end_episode(self) -> None:
        """Abandon the episode in flight: the next step needs a reset."""
        self._done = True

    def partial_episode(self) -> dict | None:
        """The episode in flight as the final ``info`` would give it had it ended now (its
        outcomes so far, return, steps), or None when none is (a budget that ends mid-episode
        still records what it spent)."""
        if self._done or self._k == 0:
            return None
        row = core.outcome_values(self._state, self._params)
        return {"outcomes": {name: float(v) for name, v in zip(NAMES, row)},
                "episode_return": float(self._state[core.RETURN]), "episode_steps": self._k}

    # -- gymnasium --------------------------------------------------------

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        task = self.task
        start = task.settings.actuator_start
        if self.training and task.settings.actuator_start_training == "uniform":
            start = float(self.np_random.uniform(task.travel_low, 0.0))
        self._params = task.rollout_params
        # Each step was one simulation for the kernels' tiers (physics.jit) before the core: an
        # episode of more than INTERPRETED_DESIGNS steps still runs compiled.
        task.use_compiled_for(task.steps, designs=task.steps)
        core.start_episode(self._state, self._params, float(start), task.steps, 0)
        self._k = 0
        self._done = False
        return self._observation(float(self._state[core.X_END]), float(self._state[core.V_END]), float(start),
                                 0.0), {"actuator_start": start}

    def step(self, action):
        if self._done:
            raise RuntimeError("step() after the episode ended: call reset()")
        task = self.task
        if isinstance(action, np.ndarray) and action.ndim == 1 and action.size:
            a = float(action[0])  # a policy's (1,) array: no numpy call on the way (a step is ~10 us)
        else:
            a = float(np.asarray(action, dtype=np.float64).ravel()[0])
        # np.clip's value, NaN included (a comparison chain: min(max()) costs 0.4 us a call).
        u = (1.0 if a > 1.0 else -1.0 if a < -1.0 else a) * self._accel_max
        state = self._state
        reward = core.advance_period(state, self._params, self._segs, u, self._window, self._row)
        x, xdot, x_a, xdot_a, landings, done, episode_return, failed = _read_info(state.tolist())
        if failed:
            self._done = True
            raise task.failure(state)
        self._k += 1
        info = {"command": u, "x": x, "xdot": xdot, "x_a": x_a, "xdot_a": xdot_a,
                "t": (self._k * self._spp) * self._sample_interval,  # task.step_start(k)
                "landings": int(landings)}
        terminated = bool(done)
        if terminated:
            self._done = True
            info["outcomes"] = {name: float(v) for name, v in zip(NAMES, self._row)}
            info["episode_return"] = episode_return
            info["episode_steps"] = self._k
        return self._observation(x, xdot, x_a, xdot_a), float(reward), terminated, False, info

    # -- helpers ------------------------------------------------------------

    def _observation(self, x: float, xdot: float, x_a: float, xdot_a: float) -> np.ndarray:
        travel = self._travel
        # Clipped before the cast to float32 (so rounding cannot leave the declared bounds): the
        # same values as casting first and clipping after, in one numpy call (a step is ~10 us).
        # min(max(v, lo), hi) as a comparison chain: the same value, NaN and -0.0 included.
        position = 2.0 * (x_a + travel) / travel - 1.0
        position = 1.0 if position > 1.0 else -1.0 if position < -1.0 else position
        velocity = xdot_a / self._velocity_max
        velocity = 1.0 if velocity > 1.0 else -1.0 if velocity < -1.0 else velocity
        time = (self._k * self._spp) * self._sample_interval / self._horizon
        time = 1.0 if time > 1.0 else 0.0 if time < 0.0 else time
        return np.array([x / self._height_scale, xdot / self._velocity_scale, position, velocity, time,
                         *self._design_values], dtype=np.float32)


#: The state entries a step reports (physics.rollout's layout), in the order step() reads them,
#: read from the state's list (one tolist() and eight lookups: cheaper than a fancy index).
_read_info = operator.itemgetter(core.X_END, core.V_END, core.ACT_X, core.ACT_V, core.LANDINGS, core.DONE,
                                 core.RETURN, core.sim.ROD_FAILED)


def _unit(value: float, low: float, high: float) -> float:
    """``value`` mapped from [low, high] to [-1, 1] (0 for an empty interval)."""
    return 0.0 if high <= low else 2.0 * (value - low) / (high - low) - 1.0
