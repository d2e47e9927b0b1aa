"""What a worker hands back: plain numpy arrays, no database handles."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

import numpy as np


@dataclass(frozen=True)
class SeedResult:
    """All episodes of one trained seed, in episode order.

    ``spring_k`` in N/m, ``zeta`` dimensionless, ``height`` in m, ``reward`` in
    the reward's unit, ``sums`` (n x 4) eq. 4's sums of x (m), xdot (m/s),
    x_a (m), xdot_a (m/s). Times are UTC; ``wall_s`` in s.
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

    @property
    def episodes(self) -> int:
        return int(self.height.shape[0])
