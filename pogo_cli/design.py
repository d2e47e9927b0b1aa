"""Design spaces: bounds on the spring constant (N/m) and damping ratio, and the action mapping.

Built from the validated ``space`` config (pogo_cli.schema); no validation here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Bounds:
    low: float
    high: float


@dataclass(frozen=True)
class DesignSpace:
    """A box of designs: ``spring_k`` bounds in N/m, ``zeta`` bounds dimensionless."""

    name: str
    spring_k: Bounds
    zeta: Bounds

    def to_design(self, action) -> tuple[float, float]:
        """Map a normalised action in [-1, 1]^2 to (spring_k in N/m, zeta); clipped to the box."""
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0)
        k = self.spring_k.low + 0.5 * (a[0] + 1.0) * (self.spring_k.high - self.spring_k.low)
        z = self.zeta.low + 0.5 * (a[1] + 1.0) * (self.zeta.high - self.zeta.low)
        return float(k), float(z)

    def to_action(self, spring_k: float, zeta: float) -> np.ndarray:
        """Inverse of :meth:`to_design` (a degenerate bound maps to 0)."""
        def norm(value, b):
            span = b.high - b.low
            return 0.0 if span == 0 else 2.0 * (value - b.low) / span - 1.0
        return np.array([norm(spring_k, self.spring_k), norm(zeta, self.zeta)])

    def grid(self, resolution: int) -> tuple[np.ndarray, np.ndarray]:
        """A resolution x resolution grid over the box, as 1-d axes (N/m, dimensionless)."""
        return (np.linspace(self.spring_k.low, self.spring_k.high, resolution),
                np.linspace(self.zeta.low, self.zeta.high, resolution))
