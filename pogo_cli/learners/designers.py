"""Design learners as the designer of concurrent design (codesign=alternating's ``codesign.designer``).

:func:`search_designs` runs one fresh design learner for a few evaluations of
a caller's objective (a frozen controller's rollout on each design, there):
Optuna's samplers by ask-and-tell, pogo's budget-matched grid, or the paper's
one-step TD3 as the authors' follow-up code used it. The current design is
always evaluated first, so a learner can only improve on it.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np

from pogo_cli.learners import samplers
from pogo_cli.learners.td3 import build_model


def search_designs(settings, space, evaluate, current, evaluations: int, seed: int) -> None:
    """Spend ``evaluations`` calls of ``evaluate(design) -> return`` (designs (d,) in the variables'
    units) with the learner of ``settings`` (a design agent config), ``current`` first."""
    if settings.name == "td3":
        _one_step_td3(settings, space, evaluate, current, evaluations, seed)
    elif settings.name == "grid":
        evaluate(current)
        for design in samplers.grid_designs(space, evaluations - 1, seed) if evaluations > 1 else ():
            evaluate(design)
    else:
        distributions = samplers._distributions(space)
        with warnings.catch_warnings():
            samplers._quiet_optuna()
            study = samplers._new_study(samplers.make_sampler(settings, space, evaluations, seed))
            study.enqueue_trial({name: float(v) for name, v in zip(space.names, current)})
            for _ in range(evaluations):
                trial = study.ask(distributions)
                study.tell(trial, evaluate([trial.params[name] for name in space.names]))


def _one_step_td3(settings, space, evaluate, current, evaluations: int, seed: int) -> None:
    """A fresh one-step TD3 (each episode one design, as the paper's): the current design is
    evaluated first, outside it (its replay holds only its own actions), then TD3 picks the rest."""
    class OneStep(gym.Env):
        def __init__(self):
            self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float32)
            self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(space.dim,), dtype=np.float32)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            return np.zeros(1, dtype=np.float32), {}

        def step(self, action):
            return np.zeros(1, dtype=np.float32), evaluate(space.to_design(action)), True, False, {}

    evaluate(current)
    if evaluations > 1:
        model = build_model(settings.model_copy(update={"buffer_size": evaluations, "init_obs_dim": None}),
                            OneStep(), seed, evaluations - 1)
        model.learn(total_timesteps=evaluations - 1)
