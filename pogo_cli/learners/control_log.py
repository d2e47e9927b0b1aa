"""What a trained controller hands back, whatever trained it (SB3 in pogo_cli.learners.controllers,
JAX in pogo_cli.learners.jax_control): its episode log and its SeedResult."""

from __future__ import annotations

from datetime import datetime, timezone

import numpy as np

from pogo_cli.core.results import Recommendation, SeedResult
from pogo_cli.physics.outcomes import NAMES as OUTCOME_NAMES
from pogo_cli.physics.params import ROD_DESIGN

#: The rollout series a seed stores: per 1 ms sample, and per control period.
SAMPLE_SERIES = ("t", "x", "xdot", "x_a", "xdot_a")
PERIOD_SERIES = ("command", "reward")


class ControlEpisodeLog:
    """Every finished episode of a seed: return, outcomes, length in env steps."""

    def __init__(self, episodes: int):
        self.n = 0
        self.returns = np.empty(episodes)
        self.steps = np.empty(episodes)
        self.outcomes = np.empty((episodes, len(OUTCOME_NAMES)))
        self.started_at = datetime.now(timezone.utc)

    @property
    def budget(self) -> int:
        return self.returns.shape[0]

    @property
    def full(self) -> bool:
        return self.n >= self.budget

    def add(self, info: dict) -> None:
        if self.full:
            raise RuntimeError(f"a controller ran more than its budget of {self.budget} episodes")
        self.returns[self.n] = info["episode_return"]
        self.steps[self.n] = info["episode_steps"]
        self.outcomes[self.n] = [info["outcomes"][name] for name in OUTCOME_NAMES]
        self.n += 1



def seed_result(seed: int, task, log: ControlEpisodeLog, rollout, wall_s: float,
                backend_outcomes: dict[str, float] | None = None) -> SeedResult:
    """A trained controller's SeedResult: its episodes (``log``) on the task's one design, and
    its evaluation ``rollout`` (a control.task.Rollout, the numba core's) as the recommendation;
    ``backend_outcomes``: that rollout's outcomes as another backend simulated it (stored beside)."""
    design = np.array(task.model.rod_design())  # the control task's one design: the rod's
    n = log.budget
    outcomes = rollout.outcomes
    recommendation = Recommendation(design, outcomes["max_height"], rollout.episode_return, outcomes,
                                    backend_outcomes=backend_outcomes)
    series = tuple(("sample", name, np.asarray(getattr(rollout, name), dtype=float)) for name in SAMPLE_SERIES)
    series += (("period", "command", rollout.commands.astype(float)), ("period", "reward", rollout.rewards))
    return SeedResult(seed, ROD_DESIGN, np.tile(design, (n, 1)),
                      log.outcomes[:, OUTCOME_NAMES.index("max_height")].copy(),
                      log.returns, log.outcomes[:, [OUTCOME_NAMES.index(s) for s in
                                                    ("sum_x", "sum_xdot", "sum_xa", "sum_xadot")]].copy(),
                      log.started_at, datetime.now(timezone.utc), wall_s,
                      recommendation=recommendation, outcomes=log.outcomes,
                      extra_values=(("episode", "steps", log.steps),), rollout=series)
