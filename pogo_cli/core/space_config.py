"""The config model of a design space (the ``space`` section), beside the space it builds
(:class:`pogo_cli.core.space.DesignSpace`, which validates nothing itself).

A variable is a numeric key of ``model`` or ``command`` (physics.config) with bounds inside
that key's own range; :func:`check_space_cost` refuses a space whose worst corner would exceed
the simulator's step budget.
"""

from __future__ import annotations

from pydantic import ConfigDict, Field, ValidationError, model_validator

from pogo_cli.physics.config import CommandConfig, ModelConfig, check_cost
from pogo_cli.physics.params import ROD_DESIGN, ROD_DESIGN_UNITS, ROD_TARGETS
from pogo_cli.settings import Real, Section, describe, field_adapter, keyed, message

#: Keys of ``model`` that are not design parameters: they define the
#: simulation grid (and so the observation's size), not the robot.
NOT_DESIGNABLE = ("model.duration", "model.sample_interval")


class VariableConfig(Section):
    """One design variable: a numeric key of ``model`` or ``command`` and its bounds (in its unit)."""

    target: str = Field(pattern=r"^(model|command)\.[a-z_]+$")
    low: Real
    high: Real
    unit: str = Field(max_length=20)

    @model_validator(mode="after")
    def _bounds(self) -> "VariableConfig":
        if self.target in NOT_DESIGNABLE:
            raise keyed("target", f"{self.target} sets the simulation grid, not the design; choose a "
                                  f"key of model or command ({', '.join(designable_targets())})")
        section, _, key = self.target.partition(".")
        model = {"model": ModelConfig, "command": CommandConfig}[section]
        if key not in model.model_fields:
            raise keyed("target", f"unknown target {self.target!r} (valid: "
                                  f"{', '.join(designable_targets())})")
        if self.low > self.high:
            raise message(f"low ({self.low!r}) is greater than high ({self.high!r})")
        if self.low == self.high:
            raise message(f"low and high are both {self.low!r}: an empty range; drop the variable "
                          f"and set {self.target} instead")
        # The bounds must lie in the target's own accepted range.
        adapter = field_adapter(model, key)
        for end in ("low", "high"):
            try:
                adapter.validate_python(getattr(self, end))
            except ValidationError as exc:
                raise keyed(end, describe(exc.errors(include_url=False)[0])
                            + f" (the range of {self.target})") from None
        return self


def designable_targets() -> list[str]:
    """Every key a design variable may set."""
    return [f"{section}.{key}" for section, model in (("model", ModelConfig), ("command", CommandConfig))
            for key in model.model_fields if f"{section}.{key}" not in NOT_DESIGNABLE]


class SpaceConfig(Section):
    """A named set of design variables, each keyed by its name: ``space.<name>.low/high``.

    The variables' order (as in the YAML, then as added) is the order of the
    action's components.
    """

    model_config = ConfigDict(extra="allow", frozen=True, strict=True, allow_inf_nan=False)
    __pydantic_extra__: dict[str, VariableConfig]

    name: str = Field(min_length=1, max_length=100)

    @model_validator(mode="after")
    def _variables(self) -> "SpaceConfig":
        variables = self.variables
        if not variables:
            stiffness_key, stiffness_target = ROD_DESIGN[0], ROD_TARGETS[0]
            raise message("no design variables (give at least one, e.g. "
                          f"space.{stiffness_key}={{target:{stiffness_target},low:0,"
                          f"high:11520,unit:{ROD_DESIGN_UNITS[stiffness_key]}}})")
        seen: dict[str, str] = {}
        for name, variable in variables.items():
            if not name.isidentifier():
                raise keyed(name, "a variable name must be an identifier (letters, digits, _)")
            if variable.target in seen:
                raise keyed(name, f"sets {variable.target} like space.{seen[variable.target]}; "
                                  "each key can be one variable only")
            seen[variable.target] = name
        return self

    @property
    def variables(self) -> dict[str, VariableConfig]:
        return dict(self.__pydantic_extra__ or {})


def check_space_cost(model: ModelConfig, space: SpaceConfig) -> None:
    """The stiffest, most damped design of a space (its worst corner) must fit the step budget."""
    worst = {key: getattr(model, key) for key in ROD_DESIGN}
    keys = dict(zip(ROD_DESIGN, ROD_TARGETS))  # each rod design key's name in a message
    values = model.model_dump()
    for name, variable in space.variables.items():
        section, _, key = variable.target.partition(".")
        if section == "model":
            values[key] = variable.high if key != "rod_mass" and key != "actuator_mass" else variable.low
            if key in worst:
                worst[key] = variable.high
                keys[key] = f"space.{name}.high"
    worst_model = ModelConfig.model_construct(**values)
    check_cost(worst_model, *(worst[key] for key in ROD_DESIGN), keys=tuple(keys[key] for key in ROD_DESIGN))
