"""Named rewards computed from a jump's max height (m).

Built from the validated ``reward`` config (pogo_cli.schema); no validation here.
"""

from __future__ import annotations

from dataclasses import dataclass

REWARDS = ("height", "target")


@dataclass(frozen=True)
class Reward:
    """``height``: R1, the max height in m. ``target``: R2 = 1 / (|R1 - x_s| / x_s + 1), x_s in m."""

    name: str
    target_height: float | None = None

    def __call__(self, height: float) -> float:
        if self.name == "height":
            return float(height)
        x_s = self.target_height
        return 1.0 / (abs(height - x_s) / x_s + 1.0)
