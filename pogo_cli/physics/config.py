"""The config models of the physics: the monopode (``model``) and its jump command.

Beside the physics they validate, built on pogo_cli.settings (pydantic, below every layer):
every task simulates this model, and the design space (core.space_config) and the control task
(tasks.control.config) check their keys against it. Also the simulator's valid range
(:data:`SPRING_K_MAX`, :data:`ZETA_MAX`) and its cost check (:func:`check_cost`), which the
design space, the commands that take a design (:class:`DesignInput`) and the full config
(pogo_cli.config.schema) apply.
"""

from __future__ import annotations

from pydantic import Field, model_validator

from pogo_cli.errors import UsageError
from pogo_cli.physics.stepping import MAX_CONTACT_STEPS, contact_steps
from pogo_cli.settings import Real, Section, keyed

# -- the simulator's valid range ------------------------------------------------
# Each bound is where the model is still a pogo stick the simulator resolves to
# 1e-8 m against scipy; the contact step is chosen from the stiffness and
# damping (physics.stepping), and the total work per design is capped by
# MAX_CONTACT_STEPS (a cross-field rule: check_cost).

SPRING_K_MAX = 1.0e6  # N/m: 87x the paper's stiffest design
ZETA_MAX = 10.0  # damping ratio: 70x the paper's broad space, far past critical


class ModelConfig(Section):
    """Physical constants of the monopode, its nominal design and the simulation grid.

    Units: kg, m/s^2, N/m^3, m, s; ``spring_k`` (alpha) in N/m, ``zeta`` dimensionless.
    The design space's variables override ``spring_k``, ``zeta`` or any other
    numeric key per design; a key that is not a variable keeps this value.
    """

    spring_k: Real = Field(ge=0.0, le=SPRING_K_MAX)
    zeta: Real = Field(ge=0.0, le=ZETA_MAX)
    rod_mass: Real = Field(ge=0.001, le=1000.0)
    actuator_mass: Real = Field(ge=0.001, le=1000.0)
    gravity: Real = Field(gt=0.0, le=100.0)
    spring_cubic: Real = Field(ge=0.0, le=1.0e10)
    compression_limit: Real = Field(ge=1.0e-4, le=0.1)
    actuator_max_accel: Real = Field(ge=0.001, le=1.0e4)
    actuator_max_velocity: Real = Field(ge=0.001, le=100.0)
    duration: Real = Field(ge=0.001, le=10.0)
    sample_interval: Real = Field(ge=1.0e-5, le=0.1)

    @model_validator(mode="after")
    def _whole_samples(self) -> "ModelConfig":
        steps = self.duration / self.sample_interval
        if abs(steps - round(steps)) > 1e-9 * steps or round(steps) < 1:
            raise keyed("sample_interval",
                        f"must divide model.duration into whole samples, got "
                        f"{self.duration!r} / {self.sample_interval!r}")
        return self


class CommandConfig(Section):
    """The stutter-jump command: strokes in m, pause between the moves in s."""

    stroke_down: Real = Field(ge=0.0, le=1.0)
    stroke_up: Real = Field(ge=0.0, le=1.0)
    pause: Real = Field(ge=0.0, le=10.0)


class DesignInput(Section):
    """One design given on the command line or in a CSV file (N/m, -)."""

    spring_k: Real = Field(ge=0.0, le=SPRING_K_MAX)
    zeta: Real = Field(ge=0.0, le=ZETA_MAX)


def n_samples(model: ModelConfig) -> int:
    """Stored samples per simulation, both ends included (1001 for 1 s at 1 ms)."""
    return int(round(model.duration / model.sample_interval)) + 1


def check_cost(model: ModelConfig, spring_k: float, zeta: float, keys: tuple[str, str]) -> None:
    """Refuse a design (N/m, -) whose simulation would exceed the simulator's step budget.

    The contact step shrinks with stiffness and damping, so the stiffest,
    most damped design of a space bounds the work of all its designs.
    """
    steps = contact_steps(spring_k, zeta, model.rod_mass + model.actuator_mass, model.spring_cubic,
                          model.compression_limit, model.duration, model.sample_interval)
    if steps > MAX_CONTACT_STEPS:
        raise UsageError(
            f"{keys[0]}: {spring_k:g} N/m with zeta {zeta:g} (and this model) needs {steps:,} "
            f"integration steps per design, over the simulator's budget of {MAX_CONTACT_STEPS:,}; "
            f"lower {keys[0]}, {keys[1]}, model.duration or model.spring_cubic")
