"""Named rewards: functions of a simulation's outcomes (pogo_cli.physics.outcomes).

Built from the validated ``reward`` config (pogo_cli.schema); no validation here.
Adding a reward on a new outcome: a branch in :meth:`Reward.of`, a model in
``schema.RewardConfig`` and a preset in ``conf/reward/``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

REWARDS = ("height", "target", "efficiency")


@dataclass(frozen=True)
class Reward:
    """``height``: R1, the max height in m. ``target``: R2 = 1 / (|R1 - x_s| / x_s + 1), x_s in m.
    ``efficiency``: the max height per joule of actuator energy, m/J."""

    name: str
    target_height: float | None = None

    @classmethod
    def from_config(cls, reward) -> "Reward":
        """From a validated ``schema`` reward section."""
        return cls(reward.name, getattr(reward, "target_height", None))

    #: Outcomes each reward reads.
    @property
    def outcomes(self) -> tuple[str, ...]:
        return ("max_height", "energy") if self.name == "efficiency" else ("max_height",)

    def of(self, outcomes) -> np.ndarray:
        """The reward of every row of ``outcomes`` (an Outcomes, or a mapping of name -> array)."""
        height = np.asarray(outcomes["max_height"], dtype=np.float64)
        energy = np.asarray(outcomes["energy"], dtype=np.float64) if self.name == "efficiency" else None
        return np.asarray(self._score(height, energy), dtype=np.float64)

    def value(self, outcomes) -> float:
        """The reward of one design's outcomes (a mapping of name -> value); the same bits as :meth:`of`."""
        energy = float(outcomes["energy"]) if self.name == "efficiency" else None
        return float(self._score(float(outcomes["max_height"]), energy))

    def _score(self, height, energy):
        # One formula for a float (an env step, where numpy's overhead would
        # show) and for arrays (a batch): the same IEEE operations either way.
        if self.name == "height":
            return height + 0.0
        if self.name == "target":
            x_s = self.target_height
            return 1.0 / (abs(height - x_s) / x_s + 1.0)
        if self.name == "efficiency":
            # A command that spends no energy lifts nothing: its efficiency is 0, not 0/0.
            if isinstance(height, float):
                return height / energy if energy > 0.0 else 0.0
            return np.divide(height, energy, out=np.zeros_like(height), where=energy > 0.0)
        raise ValueError(f"unknown reward {self.name!r}")

    def __call__(self, height: float) -> float:
        """The reward of a max height (m), for the rewards that read only the height."""
        if self.outcomes != ("max_height",):
            raise ValueError(f"reward {self.name} needs {', '.join(self.outcomes)}, not only the height")
        return self.value({"max_height": height})
