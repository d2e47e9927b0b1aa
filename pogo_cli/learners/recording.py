"""Episode recording shared by every learner: one row per evaluated design, in evaluation order."""

from __future__ import annotations

from datetime import datetime, timezone

import numpy as np

from pogo_cli.core.results import Recommendation, SeedResult
from pogo_cli.physics.outcomes import NAMES as OUTCOME_NAMES


class EpisodeLog:
    """Preallocated arrays for ``episodes`` evaluations of ``dim`` design variables.

    ``add`` takes the ``info`` dict of :meth:`pogo_cli.tasks.design.env.DesignEnv.evaluate`
    (or of ``step``); ``result`` checks that exactly the budget was spent.
    """

    def __init__(self, episodes: int, dim: int, objectives: tuple[str, ...] = ()):
        self.n = 0
        self.objective_names = objectives  # a multi-objective reward's; () for one reward
        self.objectives = np.empty((episodes, len(objectives)))
        self.design = np.empty((episodes, dim))
        self.height = np.empty(episodes)
        self.reward = np.empty(episodes)
        self.sums = np.empty((episodes, 4))
        self.outcomes = np.empty((episodes, len(OUTCOME_NAMES)))  # physics.outcomes' order
        self.started_at = datetime.now(timezone.utc)

    @property
    def budget(self) -> int:
        return self.height.shape[0]

    def add(self, info: dict) -> None:
        i = self.n
        if i >= self.budget:
            raise RuntimeError(f"a learner evaluated more than its budget of {self.budget} designs")
        self.design[i] = info["design"]
        self.height[i] = info["height"]
        self.reward[i] = info["reward"]
        self.sums[i] = info["sums"]
        outcomes = info["outcomes"]
        self.outcomes[i] = [outcomes[name] for name in OUTCOME_NAMES]
        if self.objective_names:
            self.objectives[i] = info["objectives"]
        self.n += 1

    def best(self) -> int:
        """Index of the best evaluation so far (the first of equal rewards)."""
        return int(np.argmax(self.reward[: self.n]))

    def result(self, seed: int, variables: tuple[str, ...], wall_s: float,
               recommendation: Recommendation | None) -> SeedResult:
        if self.n != self.budget:
            raise RuntimeError(f"seed {seed}: recorded {self.n} of {self.budget} episodes")
        return SeedResult(seed, variables, self.design, self.height, self.reward, self.sums,
                          self.started_at, datetime.now(timezone.utc), wall_s, recommendation=recommendation,
                          outcomes=self.outcomes,
                          objectives=tuple((name, self.objectives[:, j].copy())
                                           for j, name in enumerate(self.objective_names)) or None)


def recommend(env, design) -> Recommendation:
    """Evaluate a learner's recommended design (not part of its budget): its design, height,
    reward and every outcome."""
    info = env.evaluate(design)
    outcomes = {name: float(info["outcomes"][name]) for name in OUTCOME_NAMES}
    return Recommendation(np.asarray(info["design"], dtype=float), float(info["height"]),
                          float(info["reward"]), outcomes)
