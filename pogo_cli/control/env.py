"""ControlEnv: the Gymnasium env of the control task, one step per control period.

Action: the actuator's acceleration command, normalised to [-1, 1] (times A),
held for the period and passed through the actuator's limit rule
(control.actuator). Observation (float32): the rod height x / h and velocity
xdot / sqrt(2 g h) (h = control.height_scale), the actuator's position
mapped from its travel [-travel, 0] to [-1, 1], its velocity / V, and the time
/ horizon; with ``control.observe_design`` also the design's spring constant
and damping ratio normalised to [-1, 1] over the design space (the next
issue's design-conditioned policies).

Each step simulates the episode so far again with the design simulator's
kernel (the rod's state at the period's end and the outcomes so far come out
of the same code as for a whole episode, bit for bit; a period's simulation
costs tens of microseconds). The episode ends (terminated) at the horizon,
or after ``control.landings`` landings; time is observed, so the end of the
horizon is a true end of the episode, not a truncation.

``info`` at the end carries the episode's outcomes (``outcomes``), its return
(``episode_return``, the step rewards summed left to right) and length
(``episode_steps``): the same numbers ``ControlTask.rollout`` gives for the
same actions.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from pogo_cli.control.task import ControlTask
from pogo_cli.physics.outcomes import NAMES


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
                (k_lo, k_hi), (z_lo, z_hi) = design_bounds
                self._design_obs = np.array([_unit(task.model.spring_k, k_lo, k_hi),
                                             _unit(task.model.zeta, z_lo, z_hi)], dtype=np.float32)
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
        self._buffers = task.segment_buffers()
        self._k = 0
        self._n_seg = 0
        self._position = 0.0
        self._velocity = 0.0
        self._x = 0.0
        self._xdot = 0.0
        self._landings = 0
        self._return = 0.0
        self._row = None
        self._done = True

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
        return {"outcomes": {name: float(v) for name, v in zip(NAMES, self._row)},
                "episode_return": self._return, "episode_steps": self._k}

    # -- gymnasium --------------------------------------------------------

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        task = self.task
        start = task.settings.actuator_start
        if self.training and task.settings.actuator_start_training == "uniform":
            start = float(self.np_random.uniform(task.travel_low, 0.0))
        self._k = 0
        self._n_seg = 0
        self._position, self._velocity = start, 0.0
        self._x, self._xdot = task.rod_start
        self._landings = 0
        self._return = 0.0
        self._row = None
        self._done = False
        return self._observation(), {"actuator_start": start}

    def step(self, action):
        if self._done:
            raise RuntimeError("step() after the episode ended: call reset()")
        task = self.task
        u = float(np.clip(np.asarray(action, dtype=np.float64).ravel()[0], -1.0, 1.0)) * task.accel_max
        self._n_seg, self._position, self._velocity = task.advance(
            self._position, self._velocity, u, self._k, self._buffers, self._n_seg)
        xs, vs, row = task.simulate(self._buffers, self._n_seg, self._k + 1)
        self._landings += task.landed(xs, self._k)
        self._k += 1
        self._row = row
        self._x, self._xdot = float(xs[-1]), float(vs[-1])
        landings = task.settings.landings
        terminated = self._k >= task.steps or (landings is not None and self._landings >= landings)
        reward = task.step_reward(self._x, terminated, row, self._xdot)
        self._return += reward  # left to right, as Rollout.episode_return
        info = {"command": u, "x": self._x, "xdot": self._xdot, "x_a": self._position,
                "xdot_a": self._velocity, "t": task.step_start(self._k), "landings": self._landings}
        if terminated:
            self._done = True
            info["outcomes"] = {name: float(v) for name, v in zip(NAMES, row)}
            info["episode_return"] = self._return
            info["episode_steps"] = self._k
        return self._observation(), float(reward), terminated, False, info

    # -- helpers ------------------------------------------------------------

    def _observation(self) -> np.ndarray:
        task = self.task
        travel = task.settings.travel
        state = np.array([self._x / self._height_scale, self._xdot / self._velocity_scale,
                          2.0 * (self._position + travel) / travel - 1.0,
                          self._velocity / task.velocity_max,
                          task.step_start(self._k) / task.settings.horizon], dtype=np.float32)
        # Rounding to float32 must not leave the declared bounds.
        state[2:4] = np.clip(state[2:4], -1.0, 1.0)
        state[4] = min(max(state[4], 0.0), 1.0)
        return np.concatenate([state, self._design_obs]) if self._design_obs.size else state


def _unit(value: float, low: float, high: float) -> float:
    """``value`` mapped from [low, high] to [-1, 1] (0 for an empty interval)."""
    return 0.0 if high <= low else 2.0 * (value - low) / (high - low) - 1.0
