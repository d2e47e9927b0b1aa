"""The config model of the control task (the ``control`` section), beside the task it configures
(:class:`pogo_cli.tasks.control.task.ControlSettings` is built from it)."""

from __future__ import annotations

from typing import Any, Literal, Mapping, Optional

from pydantic import Field, ValidationError, field_validator, model_validator

from pogo_cli.core.rewards import CONTROL_ALIASES
from pogo_cli.physics.config import ModelConfig
from pogo_cli.settings import Int, Real, Section, describe, field_adapter, keyed


class ControlConfig(Section):
    """The step-level control task (pogo_cli.tasks.control): a policy drives the actuator every ``dt`` s.

    The actuator's limits A and V are the model's (actuator_max_accel,
    actuator_max_velocity); its travel is x_a in [-travel, 0] m.
    """

    name: str = Field(min_length=1, max_length=100)
    dt: Real = Field(ge=1.0e-4, le=1.0)                 # s, control period
    horizon: Real = Field(gt=0.0, le=100.0)             # s, episode length
    travel: Real = Field(gt=0.0, le=1.0)                # m, the actuator's travel below x_a = 0
    actuator_start: Real = Field(ge=-1.0, le=0.0)       # m, x_a at the (evaluation) start
    actuator_start_training: Literal["fixed", "uniform"]  # uniform: anywhere in the travel
    rod_start: Literal["rest", "static"]                # x = 0, or the static compression -m_t g / k
    landings: Optional[Int] = Field(ge=1, le=1000)      # end after this many landings (None: never)
    reward: Literal["max_height", "step_height", "efficiency", "apex"]  # core.rewards.CONTROL_REWARDS
    height_scale: Real = Field(gt=0.0, le=100.0)        # m, the observation's unit of rod height
    observe_design: bool                                 # append the design's normalised variables
    # Episodes a training steps at once, one kernel call for all (tasks.control.vec_env): how a
    # seed trains, not what it solves, so no ground truth depends on it; part of an experiment's
    # identity above 1 only (experiments stored before it ran one env and keep their hashes).
    n_envs: Int = Field(ge=1, le=4096)
    # Model keys (ModelConfig's names and units) that only the control task applies over
    # ``model`` (co-design too, which builds on it): a preset's physics (control=crawlab's
    # g, A, V, linear spring) never reaches the design task. Left out of every dump, hence
    # of every identity and stored config: PogoConfig.model, already merged for task=control,
    # holds the effective values, as 0.8.0 stored them (hashes unchanged). A stored config
    # never holds it (its model is already the effective one), so one without it reads as {}
    # (_stored_without_model); a composed config always has it (conf/control/*.yaml).
    model: dict[str, Any] = Field(exclude=True)

    @model_validator(mode="before")
    @classmethod
    def _stored_without_model(cls, values: Any) -> Any:
        if isinstance(values, Mapping) and "model" not in values:
            values = {**values, "model": {}}
        if isinstance(values, Mapping) and "n_envs" not in values:
            values = {**values, "n_envs": 1}  # stored before 0.10: one env
        return values

    @field_validator("reward", mode="before")
    @classmethod
    def _old_reward_spelling(cls, value: Any) -> Any:
        # control.reward=height (0.7 to 0.9) is today's step_height: one name, one meaning.
        return CONTROL_ALIASES.get(value, value) if isinstance(value, str) else value

    @field_validator("model", mode="before")
    @classmethod
    def _model_keys(cls, value: Any) -> Any:
        if not isinstance(value, Mapping):
            return value  # the dict type's own error
        checked = {}
        for key, item in value.items():
            if key not in ModelConfig.model_fields:
                raise keyed(str(key), f"not a model key (valid: {', '.join(ModelConfig.model_fields)})")
            try:
                checked[key] = field_adapter(ModelConfig, key).validate_python(item)
            except ValidationError as exc:
                raise keyed(key, describe(exc.errors(include_url=False)[0])) from None
        return checked

    @model_validator(mode="after")
    def _within_travel(self) -> "ControlConfig":
        if self.actuator_start < -self.travel:
            raise keyed("actuator_start", f"{self.actuator_start!r} m is outside the travel "
                                          f"[{-self.travel!r}, 0] m (control.travel)")
        return self
