"""What a worker hands back: plain numpy arrays, no database handles."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

import numpy as np

from pogo_cli.physics.outcomes import NAMES


@dataclass(frozen=True)
class Recommendation:
    """The design a learner recommends at the end of its budget (d values in the
    variables' units), with its height (m) and reward (the reward's unit)."""

    design: np.ndarray
    height: float
    reward: float
    outcomes: dict[str, float] | None = None  # every outcome of the design (physics.outcomes.UNITS)
    #: The same outcomes as another physics backend simulated them (agent.backend=jax: the JAX
    #: mirror's figures of the rollout the numba core judged), stored as kind ``backend_outcome``.
    backend_outcomes: dict[str, float] | None = None

    def stored_values(self, result: "SeedResult") -> list[tuple[str, str, float]]:
        """(kind, name, value) rows of recommendation_values: its variables (named as
        ``result``'s), outcomes (its height alone where none were recorded) and reward."""
        rows = [("variable", name, float(v)) for name, v in zip(result.variables, self.design)]
        outcomes = self.outcomes if self.outcomes is not None else {"max_height": self.height}
        rows += [("outcome", name, float(v)) for name, v in outcomes.items()]
        rows += [("backend_outcome", name, float(v)) for name, v in (self.backend_outcomes or {}).items()]
        rows.append(("objective", "reward", float(self.reward)))
        return rows


@dataclass(frozen=True)
class SeedResult:
    """All episodes of one trained seed, in episode order.

    ``design`` (n x d) holds each episode's design variables, in the order and
    units of ``variables`` (the space's names; a design a variable does not set keeps the
    model's value, which the experiment's config holds). ``height`` in
    m, ``reward`` in the reward's unit, ``sums`` (n x 4) eq. 4's sums of x
    (m), xdot (m/s), x_a (m), xdot_a (m/s). Times are UTC; ``wall_s`` in s.
    """

    seed: int
    variables: tuple[str, ...]
    design: np.ndarray  # (n, d)
    height: np.ndarray
    reward: np.ndarray
    sums: np.ndarray
    started_at: datetime
    finished_at: datetime
    wall_s: float
    recommendation: Recommendation | None = None
    outcomes: np.ndarray | None = None  # (n, len(physics.outcomes.NAMES)): every outcome per episode
    #: A multi-objective reward's objectives, (name, values) each; None: one objective, ``reward``.
    objectives: tuple[tuple[str, np.ndarray], ...] | None = None
    #: Other per-episode values, (kind, name, values): a controller's episode length
    #: (``episode``, ``steps``, env steps).
    extra_values: tuple[tuple[str, str, np.ndarray], ...] = ()
    #: A controller's evaluation rollout, (kind, name, values): ``sample`` series at the 1 ms
    #: samples (t s, x m, xdot m/s, x_a m, xdot_a m/s), ``period`` series per control period
    #: (command m/s^2, reward). Stored in rollout_values.
    rollout: tuple[tuple[str, str, np.ndarray], ...] = ()

    def stored_values(self) -> list[tuple[str, str, np.ndarray]]:
        """(kind, name, values per episode) of everything stored of its episodes: every
        variable, every outcome (only the height and the sums where none were recorded)
        and every objective."""
        rows = [("variable", name, self.design[:, j]) for j, name in enumerate(self.variables)]
        if self.outcomes is not None:
            rows += [("outcome", name, self.outcomes[:, j]) for j, name in enumerate(NAMES)]
        else:
            rows.append(("outcome", "max_height", self.height))
            rows += [("outcome", name, self.sums[:, j])
                     for j, name in enumerate(("sum_x", "sum_xdot", "sum_xa", "sum_xadot"))]
        objectives = self.objectives if self.objectives is not None else (("reward", self.reward),)
        rows += [("objective", name, values) for name, values in objectives]
        rows += list(self.extra_values)
        return rows

    @property
    def episodes(self) -> int:
        return int(self.height.shape[0])


@dataclass(frozen=True)
class SeedFailure:
    """A seed a launcher gave up on (e.g. Dask's KilledWorker); ``reason`` is one line."""

    seed: int
    reason: str
