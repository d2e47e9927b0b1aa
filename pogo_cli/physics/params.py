"""Model parameters of the pogo stick (paper eq. 1-2, Table I) and the simulation grid.

Plain frozen containers: the values come from conf/model/*.yaml (the one source
of defaults) through their config model (pogo_cli.physics.config), which validates them
before any simulation runs. The physics core imports numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from pogo_cli.physics.stepping import substeps

#: The rod's design keys: the ModelParams fields the batch kernel takes per design, in its
#: order (the spring constant alpha in N/m, the damping ratio). Every layer above names the
#: rod's design through these: the store's rod columns (sweep points, the wide episode
#: loader), the 2-D sweeps, the paper's tables and a controller's fixed design.
ROD_DESIGN: tuple[str, str] = ("spring_k", "zeta")
#: Each rod design key's unit, as the space's variables and the tables print it.
ROD_DESIGN_UNITS: dict[str, str] = {"spring_k": "N/m", "zeta": "-"}
#: The config targets of the rod's design keys (``model.<key>``), in ROD_DESIGN's order.
ROD_TARGETS: tuple[str, str] = tuple(f"model.{key}" for key in ROD_DESIGN)  # type: ignore[assignment]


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
    def design(self) -> "Design":
        """The model's own design (the spring constant in N/m, the damping ratio)."""
        return Design(float(self.spring_k), float(self.zeta))

    def with_design(self, design: "Design") -> "ModelParams":
        """This model with ``design`` in place of its own."""
        return replace(self, spring_k=float(design.spring_k), zeta=float(design.zeta))

    @property
    def damping_coefficient(self) -> float:
        """c of the model's own design, in N s/m (:meth:`Design.damping_coefficient`)."""
        return self.design.damping_coefficient(self)

    def substeps(self, minimum: int) -> int:
        """RK4 contact steps per sample for the model's own design (physics.stepping.substeps)."""
        return substeps(float(self.spring_k), self.damping_coefficient, self.total_mass, self.spring_cubic,
                        self.compression_limit, self.sample_interval, minimum)

    @property
    def static_compression(self) -> float:
        """x (m) at which the spring carries the robot's weight, -m_t g / alpha (0 without a spring)."""
        return 0.0 if self.spring_k == 0.0 else -self.total_mass * self.gravity / self.spring_k

    def describe_design(self, spec: str = "!r") -> str:
        """The model's design in one phrase, as errors name it: ``spring_k 5760.0 N/m, zeta 0.01``
        (``spec``: ``!r`` or a format spec such as ``g``)."""
        k, z = (repr(v) if spec == "!r" else format(v, spec) for v in self.rod_design())
        return f"spring_k {k} N/m, zeta {z}"

    def rod_design(self) -> tuple[float, float]:
        """The model's own values of :data:`ROD_DESIGN` (N/m, -)."""
        return tuple(float(getattr(self, key)) for key in ROD_DESIGN)  # type: ignore[return-value]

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
