"""Model parameters of the pogo stick (paper eq. 1-2, Table I) and the simulation grid.

The physics core imports numpy only; presets come in as plain mappings (from
Hydra YAML or a test) and are validated here, so a bad value is reported by
its key before any simulation runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Mapping

from pogo_cli.errors import UsageError


@dataclass(frozen=True)
class ModelParams:
    """Physical constants of the monopode and the simulation grid.

    Units: masses in kg, gravity in m/s^2, ``spring_cubic`` (beta) in N/m^3,
    ``compression_limit`` in m (the stop sits at x = -compression_limit),
    actuator limits in m/s^2 and m/s, times in s.
    """

    rod_mass: float = 0.175
    actuator_mass: float = 1.003
    gravity: float = 2.70756  # 0.276 * 9.81, the inclined rig
    spring_cubic: float = 1.0e8
    compression_limit: float = 0.008
    actuator_max_accel: float = 63.2
    actuator_max_velocity: float = 2.0
    duration: float = 1.0
    sample_interval: float = 0.001

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise UsageError(f"model.{f.name}: expected a number, got {value!r}")
            if not math.isfinite(value):
                raise UsageError(f"model.{f.name}: must be finite, got {value!r}")
            if f.name == "spring_cubic":
                if value < 0:
                    raise UsageError(f"model.{f.name}: must be >= 0, got {value!r}")
            elif value <= 0:
                raise UsageError(f"model.{f.name}: must be > 0, got {value!r}")
        steps = self.duration / self.sample_interval
        if abs(steps - round(steps)) > 1e-9 * steps:
            raise UsageError(
                "model.sample_interval: must divide model.duration into whole samples, "
                f"got {self.duration!r} / {self.sample_interval!r}"
            )

    @property
    def total_mass(self) -> float:
        """m_t = m_l + m_a in kg."""
        return self.rod_mass + self.actuator_mass

    @property
    def n_samples(self) -> int:
        """Number of stored samples, both ends included (1001 for 1 s at 1 ms)."""
        return int(round(self.duration / self.sample_interval)) + 1

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> "ModelParams":
        """Build from a preset mapping; unknown keys are an error naming the key."""
        known = {f.name for f in fields(cls)}
        for key in values:
            if key not in known:
                raise UsageError(
                    f"model.{key}: unknown key (valid: {', '.join(sorted(known))})"
                )
        return cls(**{k: _as_number(f"model.{k}", v) for k, v in values.items()})


def _as_number(key: str, value: Any) -> Any:
    # YAML gives ints for values like "2"; keep bool and str out so they fail loudly.
    if isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            raise UsageError(f"{key}: expected a number, got {value!r}") from None
    return value


@dataclass(frozen=True)
class Design:
    """One design: spring constant alpha in N/m and damping ratio zeta (dimensionless)."""

    spring_k: float
    zeta: float

    def __post_init__(self) -> None:
        for name in ("spring_k", "zeta"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise UsageError(f"{name}: expected a number, got {value!r}")
            if not math.isfinite(value):
                raise UsageError(f"{name}: must be finite, got {value!r}")
            if value < 0:
                raise UsageError(f"{name}: must be >= 0, got {value!r}")

    def damping_coefficient(self, params: ModelParams) -> float:
        """c = 2 zeta omega_n m_t = 2 zeta sqrt(alpha m_t), in N s/m."""
        return 2.0 * self.zeta * math.sqrt(self.spring_k * params.total_mass)
