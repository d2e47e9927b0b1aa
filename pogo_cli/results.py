"""What a worker hands back: plain numpy arrays, no database handles."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

import numpy as np


@dataclass(frozen=True)
class Recommendation:
    """The design a learner recommends at the end of its budget (d values in the
    variables' units), with its height (m) and reward (the reward's unit)."""

    design: np.ndarray
    height: float
    reward: float


@dataclass(frozen=True)
class SeedResult:
    """All episodes of one trained seed, in episode order.

    ``design`` (n x d) holds each episode's design variables, in the order and
    units of ``variables``; ``spring_k`` (N/m) and ``zeta`` are the values the
    simulation used (a variable, or the model's nominal value). ``height`` in
    m, ``reward`` in the reward's unit, ``sums`` (n x 4) eq. 4's sums of x
    (m), xdot (m/s), x_a (m), xdot_a (m/s). Times are UTC; ``wall_s`` in s.
    """

    seed: int
    spring_k: np.ndarray
    zeta: np.ndarray
    height: np.ndarray
    reward: np.ndarray
    sums: np.ndarray
    started_at: datetime
    finished_at: datetime
    wall_s: float
    variables: tuple[str, ...] = ("spring_k", "zeta")
    design: np.ndarray | None = None  # (n, d); None: the columns spring_k, zeta
    recommendation: Recommendation | None = None
    outcomes: np.ndarray | None = None  # (n, len(physics.outcomes.NAMES)): every outcome per episode

    def design_matrix(self) -> np.ndarray:
        """(n, d) values of ``variables``."""
        if self.design is not None:
            return self.design
        return np.column_stack([self.spring_k, self.zeta])

    @property
    def episodes(self) -> int:
        return int(self.height.shape[0])


@dataclass(frozen=True)
class SeedFailure:
    """A seed a launcher gave up on (e.g. Dask's KilledWorker); ``reason`` is one line."""

    seed: int
    reason: str
