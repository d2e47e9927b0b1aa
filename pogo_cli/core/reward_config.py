"""The config models of the rewards (the ``reward`` section), beside the rewards they build
(:class:`pogo_cli.core.rewards.Reward`, which validates nothing itself).

The paper's rewards (``height``, ``target``) and ``efficiency`` are told by their name; any other
reward by its keys (:func:`reward_kind`): one outcome maximised or minimised
(:class:`OutcomeReward`), or several objectives at once (:class:`ParetoReward`).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, Mapping, Union

from pydantic import BaseModel, BeforeValidator, Discriminator, Field, Tag, model_validator

from pogo_cli.physics.outcomes import NAMES as OUTCOME_NAMES
from pogo_cli.physics.outcomes import NONNEGATIVE_NAMES as OUTCOME_NONNEGATIVE
from pogo_cli.physics.outcomes import UNITS
from pogo_cli.settings import Real, Section, keyed


class HeightReward(Section):
    """R1: the max height in m."""

    name: Literal["height"]


class TargetReward(Section):
    """R2 = 1 / (|R1 - x_s| / x_s + 1), x_s in m."""

    name: Literal["target"]
    target_height: Real = Field(gt=0.0, le=100.0)


class EfficiencyReward(Section):
    """Max height per joule of actuator energy (m/J), from the simulation's outcomes."""

    name: Literal["efficiency"]


class ObjectiveConfig(Section):
    """One objective of a multi-objective reward: an outcome, its direction, and the hypervolume
    reference point's coordinate on it, in the outcome's unit (a worst acceptable value:
    below every point of interest for a maximised outcome, above it for a minimised one)."""

    name: Annotated[str, Field(min_length=1, max_length=50, pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")]
    outcome: Literal[OUTCOME_NAMES]
    direction: Literal["maximize", "minimize"]
    reference: Real


def _refuse_named_reward(name: str) -> None:
    # height, target and efficiency are the rewards of those names: another reward taking
    # one would look like it in every table and experiment name.
    if name in ("height", "target", "efficiency"):
        raise keyed("name", f"{name!r} is the name of pogo's own {name} reward; give this reward a name of its own")


#: A preset's own reward name: it names experiments and figure files.
RewardName = Annotated[str, Field(min_length=1, max_length=50, pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")]


class OutcomeReward(Section):
    """One outcome as the reward, maximised or minimised (a minimised outcome's reward is its
    negative, since every learner maximises). A new reward on an outcome is only a preset."""

    name: RewardName
    outcome: Literal[OUTCOME_NAMES]
    direction: Literal["maximize", "minimize"]

    @model_validator(mode="after")
    def _own_name(self) -> "OutcomeReward":
        _refuse_named_reward(self.name)
        return self


#: Outcomes that are never negative (a time, a compression, a max or an integral of an absolute value):
#: the registry's (physics.outcomes).
NONNEGATIVE_OUTCOMES = OUTCOME_NONNEGATIVE


class ParetoReward(Section):
    """Several objectives at once (e.g. height maximised, energy minimised): learners look
    for the Pareto front, and the report measures it by hypervolume and IGD+."""

    name: RewardName
    objectives: Annotated[tuple[ObjectiveConfig, ...],
                          BeforeValidator(lambda v: tuple(v) if isinstance(v, list) else v),
                          Field(min_length=2, max_length=8)]

    @model_validator(mode="after")
    def _distinct(self) -> "ParetoReward":
        _refuse_named_reward(self.name)
        for key in ("name", "outcome"):
            values = [getattr(o, key) for o in self.objectives]
            repeated = sorted({v for v in values if values.count(v) > 1})
            if repeated:
                raise keyed("objectives", f"each objective needs its own {key}; {repeated[0]!r} is repeated")
        for i, o in enumerate(self.objectives):
            # The hypervolume counts only points strictly better than the reference on every
            # objective: below the least value an outcome can take, no design ever is.
            if o.direction == "minimize" and o.outcome in NONNEGATIVE_OUTCOMES and o.reference <= 0.0:
                unit = UNITS[o.outcome]
                raise keyed(f"objectives.{i}.reference",
                            f"{o.reference!r} {unit}: {o.outcome} is never below 0 {unit}, so no design is better "
                            f"than this reference and every hypervolume would be 0; give the worst {o.outcome} "
                            f"worth counting (above 0 {unit})")
        return self


#: The paper's rewards and efficiency, by name; any other reward is told by its keys.
_NAMED_REWARDS = ("height", "target", "efficiency")


def reward_kind(section: Any) -> str | None:
    """Which reward model a ``reward`` section is: a named one (its name), ``objectives``
    (several) or ``outcome`` (one outcome, maximised or minimised)."""
    if isinstance(section, BaseModel):
        section = section.model_dump()
    if not isinstance(section, Mapping):
        return None
    if "objectives" in section:
        return "objectives"
    if "outcome" in section:
        return "outcome"
    name = section.get("name")
    return name if isinstance(name, str) else None


#: The ``reward`` section: one of these, told apart by :func:`reward_kind`.
RewardConfig = Annotated[Union[Annotated[HeightReward, Tag("height")], Annotated[TargetReward, Tag("target")],
                               Annotated[EfficiencyReward, Tag("efficiency")], Annotated[OutcomeReward, Tag("outcome")],
                               Annotated[ParetoReward, Tag("objectives")]],
                         Discriminator(reward_kind)]
