"""The Gymnasium design environment: one episode = one design = one simulated jump."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from pogo_cli.tasks.design.problem import DesignProblem


class DesignEnv(gym.Env):
    """Action: the problem's design variables, normalised to [-1, 1]^d.

    ``reset`` returns the zero observation. ``step`` simulates the design for
    1 s, ends the episode (terminated=True, truncated=False) and returns as
    observation the four sums of eq. 4 (``observation="sums"``) or the whole
    4 x n_samples series of x, xdot, x_a, xdot_a (``"series"``, as the
    original code did). ``info`` carries the design (d values in the
    variables' units), the spring constant (N/m) and damping ratio it used,
    the height (m), the reward, the sums and every outcome (``outcomes``); under a
    multi-objective reward the reward is NaN and ``objectives`` holds each objective's value.
    """

    metadata = {"render_modes": []}

    def __init__(self, problem: DesignProblem, observation: str = "sums"):
        super().__init__()
        if observation not in ("sums", "series"):
            raise ValueError(f"observation must be 'sums' or 'series', got {observation!r}")
        self.problem = problem
        self.space = problem.space
        self.observation = observation
        shape = (4,) if observation == "sums" else (4, problem.model.n_samples)
        # Unbounded in principle; finite limits keep the env checkers quiet.
        big = np.finfo(np.float32).max
        self.observation_space = gym.spaces.Box(-big, big, shape=shape, dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(problem.space.dim,), dtype=np.float32)
        self._zero = np.zeros(shape, dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._zero.copy(), {}

    def step(self, action):
        info, jump = self._simulate(self.space.to_design(action))
        if self.observation == "sums":
            obs = info["sums"].astype(np.float32)
        else:
            obs = np.stack([jump.x, jump.xdot, jump.x_a, jump.xdot_a]).astype(np.float32)
        return obs, info["reward"], True, False, info

    def evaluate(self, design) -> dict:
        """Simulate one design (d values in the variables' units): the ``info`` dict ``step`` gives.

        The one evaluation every learner uses, so all see the same problem.
        """
        return self._simulate(np.asarray(design, dtype=float))[0]

    def _simulate(self, design: np.ndarray):
        jump = self.problem.simulate(design)
        outcomes = jump.outcomes
        # The reward goes into info too: SB3's vector env keeps only a float32 copy.
        reward = self.problem.reward
        info = {"design": design, "height": outcomes["max_height"], "reward": reward.value(outcomes),
                "sums": jump.sums, "outcomes": outcomes}
        if reward.multi_objective:  # no single reward (NaN): one value per objective
            info["objectives"] = [outcomes[o.outcome] for o in reward.objectives]
        return info, jump


def make_env(spec) -> DesignEnv:
    """The environment of a RunSpec."""
    return DesignEnv(spec.task, spec.observation)
