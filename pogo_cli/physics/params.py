"""Model parameters of the pogo stick (paper eq. 1-2, Table I) and the simulation grid.

Plain frozen containers: the values come from conf/model/*.yaml (the one source
of defaults) through their config model (pogo_cli.core.physics_config), which validates them
before any simulation runs. The physics core imports numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class ModelParams:
    """Physical constants of the monopode and the simulation grid.

    Units: ``spring_k`` (alpha, the nominal design) in N/m, ``zeta``
    dimensionless, masses in kg, gravity in m/s^2, ``spring_cubic`` (beta) in
    N/m^3, ``compression_limit`` in m (the stop sits at x = -compression_limit),
    actuator limits in m/s^2 and m/s, times in s.
    """

    spring_k: float
    zeta: float
    rod_mass: float
    actuator_mass: float
    gravity: float
    spring_cubic: float
    compression_limit: float
    actuator_max_accel: float
    actuator_max_velocity: float
    duration: float
    sample_interval: float

    @property
    def total_mass(self) -> float:
        """m_t = m_l + m_a in kg."""
        return self.rod_mass + self.actuator_mass

    @property
    def n_samples(self) -> int:
        """Number of stored samples, both ends included (1001 for 1 s at 1 ms)."""
        return int(round(self.duration / self.sample_interval)) + 1


@dataclass(frozen=True)
class Design:
    """One design: spring constant alpha in N/m and damping ratio zeta (dimensionless)."""

    spring_k: float
    zeta: float

    def damping_coefficient(self, params: ModelParams) -> float:
        """c = 2 zeta omega_n m_t = 2 zeta sqrt(alpha m_t), in N s/m."""
        return 2.0 * self.zeta * math.sqrt(self.spring_k * params.total_mass)
