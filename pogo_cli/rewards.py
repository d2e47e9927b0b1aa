"""Named rewards computed from a jump's max height (m)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from pogo_cli.errors import UsageError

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

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> "Reward":
        name = values.get("name")
        if name not in REWARDS:
            raise UsageError(f"reward.name: unknown reward {name!r} (valid: {', '.join(REWARDS)})")
        known = ("name",) if name == "height" else ("name", "target_height")
        for key in values:
            if key not in known:
                raise UsageError(f"reward.{key}: unknown config key for reward {name}")
        if name == "height":
            return cls("height")
        x_s = values.get("target_height")
        if isinstance(x_s, bool) or not isinstance(x_s, (int, float)) or not math.isfinite(x_s) or x_s <= 0:
            raise UsageError(f"reward.target_height: must be a finite number > 0 (m), got {x_s!r}")
        return cls("target", float(x_s))
