"""Design spaces: bounds on the spring constant (N/m) and damping ratio, and the action mapping."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from pogo_cli.errors import UsageError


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

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> "DesignSpace":
        _only_keys("space", values, ("name", "spring_k", "zeta"))
        name = values.get("name")
        if not isinstance(name, str) or not name:
            raise UsageError(f"space.name: expected a non-empty string, got {name!r}")
        bounds = {}
        for param in ("spring_k", "zeta"):
            spec = values.get(param)
            if not isinstance(spec, Mapping):
                raise UsageError(f"space.{param}: expected low/high bounds, got {spec!r}")
            _only_keys(f"space.{param}", spec, ("low", "high"))
            low = _finite(f"space.{param}.low", spec.get("low"))
            high = _finite(f"space.{param}.high", spec.get("high"))
            if low < 0:
                raise UsageError(f"space.{param}.low: must be >= 0, got {low!r}")
            if low > high:
                raise UsageError(f"space.{param}: low ({low!r}) is greater than high ({high!r})")
            bounds[param] = Bounds(low, high)
        return cls(name, bounds["spring_k"], bounds["zeta"])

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


def _only_keys(prefix: str, values: Mapping[str, Any], known: tuple[str, ...]) -> None:
    for key in values:
        if key not in known:
            raise UsageError(f"{prefix}.{key}: unknown config key (valid: {', '.join(known)})")


def _finite(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise UsageError(f"{key}: expected a number, got {value!r}")
    if not math.isfinite(value):
        raise UsageError(f"{key}: must be finite, got {value!r}")
    return float(value)
