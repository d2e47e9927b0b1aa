"""The Gymnasium design environment: one episode = one design = one simulated jump."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from pogo_cli.design import DesignSpace
from pogo_cli.physics.params import Design
from pogo_cli.physics.simulator import Simulator
from pogo_cli.rewards import Reward


class DesignEnv(gym.Env):
    """Action: the design space's variables, normalised to [-1, 1]^d.

    ``reset`` returns the zero observation. ``step`` simulates the design for
    1 s, ends the episode (terminated=True, truncated=False) and returns as
    observation the four sums of eq. 4 (``observation="sums"``) or the whole
    4 x n_samples series of x, xdot, x_a, xdot_a (``"series"``, as the
    original code did). ``info`` carries the design (d values in the
    variables' units), the spring constant (N/m) and damping ratio it used,
    the height (m) and the sums.
    """

    metadata = {"render_modes": []}

    def __init__(self, simulator: Simulator, space: DesignSpace, reward: Reward,
                 observation: str = "sums"):
        super().__init__()
        if observation not in ("sums", "series"):
            raise ValueError(f"observation must be 'sums' or 'series', got {observation!r}")
        self.simulator = simulator
        self.space = space
        self.reward_fn = reward
        self.observation = observation
        shape = (4,) if observation == "sums" else (4, simulator.params.n_samples)
        # Unbounded in principle; finite limits keep the env checkers quiet.
        big = np.finfo(np.float32).max
        self.observation_space = gym.spaces.Box(-big, big, shape=shape, dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(space.dim,), dtype=np.float32)
        self._zero = np.zeros(shape, dtype=np.float32)
        targets = [v.target for v in space.variables]
        self._rod_index = tuple(targets.index(t) if t in targets else None
                                for t in ("model.spring_k", "model.zeta"))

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

        The one evaluation every learner uses, so all see the same simulator,
        bounds and reward.
        """
        return self._simulate(np.asarray(design, dtype=float))[0]

    def _simulate(self, design: np.ndarray):
        if self.space.rod_only:
            # One command for every design, built once; only alpha and zeta change.
            simulator = self.simulator
            k, z = self._rod_index
            spring_k = float(design[k]) if k is not None else simulator.params.spring_k
            zeta = float(design[z]) if z is not None else simulator.params.zeta
        else:
            model, command = self.space.apply(self.simulator.params, self.simulator.command_params, design)
            spring_k, zeta = model.spring_k, model.zeta
            simulator = Simulator(model, command, self.simulator.min_substeps)
        jump = simulator.simulate(Design(spring_k, zeta))
        height = jump.max_height
        # The reward goes into info too: SB3's vector env keeps only a float32 copy.
        info = {"design": design, "spring_k": spring_k, "zeta": zeta, "height": height,
                "reward": float(self.reward_fn(height)), "sums": jump.sums}
        return info, jump


def make_env(spec) -> DesignEnv:
    """The environment of a RunSpec."""
    return DesignEnv(Simulator(spec.model, spec.command), spec.space, spec.reward, spec.observation)
