"""The config models of the concurrent-design methods (the ``codesign`` section), beside the
methods (:data:`pogo_cli.codesign.CODESIGN_METHODS`; their training is pogo_cli.codesign.methods).

Each method checks its own rules on the whole config (``check``) and says how many env steps a
controller trains in it (``controller_budget``, ``longest_rollout``), for the cross-task rules of
pogo_cli.config.schema. ``codesign=none`` (:class:`NoCodesign`) is no concurrent design: the control
task on one design, or the design task.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any, Literal, Mapping, Optional, Union

from pydantic import Field, model_validator

from pogo_cli.errors import UsageError
from pogo_cli.learners import LEARNERS
from pogo_cli.learners.config import AGENT_NAMES, AgentConfig
from pogo_cli.settings import Int, Real, Section, keyed
from pogo_cli.tasks import TASKS

if TYPE_CHECKING:  # annotations only: the whole config sits above the co-design methods
    from pogo_cli.config.schema import PogoConfig


def alternating_training_chunks(steps: int, design_every: int, update_cost: int) -> list[int]:
    """The controller's training chunks (env steps) of codesign=alternating, in order, as
    pogo_cli.codesign.methods.train_alternating spends ``steps``: ``design_every`` steps of
    training, then a design update of ``update_cost`` steps, until no update fits with training
    after it; the rest is training."""
    chunks, remaining = [], steps
    while remaining > 0:
        chunks.append(min(design_every, remaining))
        remaining -= chunks[-1]
        if remaining <= update_cost:
            if remaining > 0:
                chunks.append(remaining)
            break
        remaining -= update_cost
    return chunks


class NoCodesign(Section):
    """No concurrent design: a controller on the model's one design (task=control), or the design task."""

    name: Literal["none"]

    def controller_budget(self, cfg: "PogoConfig", steps: int) -> tuple[int, int, str, str]:
        """(a controller's training steps, its longest uninterrupted chunk, where they come from,
        how to raise them) for the controller-update check: here ``episodes`` whole episodes."""
        budget = cfg.budget * steps
        return budget, budget, f"the budget of {budget} env steps (episodes={cfg.budget} x {steps} steps)", \
            "raise episodes"

    def longest_rollout(self, chunk: int, n_envs: int = 1) -> int:
        """The longest PPO rollout (env steps, all envs) that fits a training chunk: SB3 collects a
        whole rollout past the control task's budget."""
        return chunk


class _CodesignMethod(Section):
    """What every concurrent-design method shares: its budget of simulated env steps per seed
    (every env step of training and every step of a design-evaluation rollout counts)."""

    steps: Int = Field(ge=1, le=100_000_000)

    @property
    def spends_rollouts(self) -> bool:
        """Whether design-evaluation rollouts are spent from ``steps`` (nested's candidates,
        alternating's designer unless its rollouts are apart)."""
        return False

    def check(self, cfg: "PogoConfig", steps: int) -> None:
        """The method's own rules on a config whose episodes take ``steps`` env steps."""

    def controller_budget(self, cfg: "PogoConfig", steps: int) -> tuple[int, int, str, str]:
        """As :meth:`NoCodesign.controller_budget`: here the whole ``codesign.steps``."""
        return self.steps, self.steps, f"the budget of codesign.steps={self.steps} env steps", "raise codesign.steps"

    def longest_rollout(self, chunk: int, n_envs: int = 1) -> int:
        """A co-design ledger stops a rollout at its chunk's last (vector) step, before the rollout
        is stored: one step of every env short of the chunk."""
        return chunk - n_envs


class AlternatingCodesign(_CodesignMethod):
    """The authors' follow-up loop (docs/study.md): a controller trains on the current design; every
    ``design_every`` of its env steps a fresh design learner (``designer``, any of pogo's design
    learners) spends ``designer_evaluations`` deterministic rollouts of the frozen controller
    choosing the next design."""

    name: Literal["alternating"]
    design_every: Int = Field(ge=1, le=100_000_000)
    # The current design is evaluated first: one evaluation could only keep it.
    designer_evaluations: Int = Field(ge=2, le=1_000_000)
    designer: AgentConfig
    #: shared: the designer's rollouts are spent from ``steps`` (one budget for everything, as every
    #: method); apart: ``steps`` are the controller's alone, and the designer's rollouts are
    #: recorded beside them (the authors' schedule: 750 updates of 1,000 rollouts beside 750,000
    #: controller steps).
    designer_budget: Literal["shared", "apart"]

    @model_validator(mode="before")
    @classmethod
    def _stored_before_designer_budget(cls, data: Any) -> Any:
        # An alternating config stored before 0.10 spent its designer's rollouts from its budget.
        if isinstance(data, Mapping) and "designer_budget" not in data:
            return {**data, "designer_budget": "shared"}
        return data

    @model_validator(mode="before")
    @classmethod
    def _design_learner(cls, data: Any) -> Any:
        # Before the designer's own keys are checked: `codesign.designer.name=ppo` on a design
        # learner's keys would otherwise report PPO's first missing key.
        designer = data.get("designer") if isinstance(data, Mapping) else None
        name = designer.get("name") if isinstance(designer, Mapping) else None
        designs = TASKS["design"].learner_task  # what a learner of designs says it learns
        if isinstance(name, str) and name in LEARNERS and designs not in LEARNERS[name].tasks:
            able = ", ".join(n for n in AGENT_NAMES if designs in LEARNERS[n].tasks)
            raise keyed("designer.name", f"{name} trains controllers, not designs; use one of {able}")
        return data

    @property
    def spends_rollouts(self) -> bool:
        return self.designer_budget == "shared"

    @property
    def update_cost(self) -> int:
        """Env steps a design update spends from ``steps``: none when its rollouts are apart."""
        return 0 if self.designer_budget == "apart" else self.designer_evaluations

    def check(self, cfg: "PogoConfig", steps: int) -> None:
        c = self
        if c.designer_budget == "apart":
            if c.design_every >= c.steps:
                raise UsageError(f"codesign.design_every: {c.design_every} controller steps leave no design "
                                 f"update in codesign.steps ({c.steps})")
            self._check_designer_starts()
            return
        if c.designer_evaluations * steps >= c.steps:
            raise UsageError(f"codesign.designer_evaluations: {c.designer_evaluations} rollouts of "
                             f"{steps} steps leave no training in codesign.steps ({c.steps})")
        if c.steps - min(c.design_every, c.steps) <= c.designer_evaluations * steps:
            raise UsageError(f"codesign.design_every: {c.design_every} training steps, then "
                             f"{c.designer_evaluations} rollouts of {steps} steps, leave no room in codesign.steps "
                             f"({c.steps}) for a design update with training after it")
        self._check_designer_starts()

    def _check_designer_starts(self) -> None:
        c = self
        starts = getattr(c.designer, "learning_starts", None)  # TD3's random designs per update
        if starts is not None and starts >= c.designer_evaluations - 1:
            raise UsageError(f"codesign.designer.learning_starts: {starts} random designs "
                             f"of the {c.designer_evaluations - 1} TD3 chooses per update leave it nothing to "
                             f"learn; set it below {c.designer_evaluations - 1}")

    def controller_budget(self, cfg: "PogoConfig", steps: int) -> tuple[int, int, str, str]:
        chunks = alternating_training_chunks(self.steps, self.design_every, self.update_cost * steps)
        budget, chunk = sum(chunks), max(chunks)
        where = (f"the controller's {budget} training steps of codesign.steps={self.steps} "
                 f"(in chunks of at most {chunk}: codesign.design_every)")
        return budget, chunk, where, "raise codesign.steps or codesign.design_every"


class DistributionCodesign(_CodesignMethod):
    """Schaff et al. 2019: a Gaussian over the normalised design, one design sampled per episode,
    one design-conditioned policy; every ``update_episodes`` episodes the mean and log-std take a
    score-function gradient step of the episode returns (normalised over the batch)."""

    name: Literal["distribution"]
    update_episodes: Int = Field(ge=2, le=1_000_000)
    learning_rate: Real = Field(gt=0.0, le=10.0)     # per normalised unit and return std
    init_std: Real = Field(gt=0.0, le=10.0)          # normalised design units ([-1, 1] is 2 wide)
    min_std: Real = Field(gt=0.0, le=10.0)

    @model_validator(mode="after")
    def _std_order(self) -> "DistributionCodesign":
        if self.min_std > self.init_std:
            raise keyed("min_std", f"must be <= init_std ({self.init_std!r}), got {self.min_std!r}")
        return self

    def check(self, cfg: "PogoConfig", steps: int) -> None:
        if not cfg.control.observe_design:
            raise UsageError("control.observe_design: codesign=distribution trains one design-conditioned policy; "
                             "it must observe the design (true)")


class NestedCodesign(_CodesignMethod):
    """The classical baseline: an outer CMA-ES over the normalised design; each candidate gets a
    fresh controller trained for ``inner_steps`` env steps, judged by one deterministic rollout."""

    name: Literal["nested"]
    inner_steps: Int = Field(ge=1, le=100_000_000)
    popsize: Optional[Int] = Field(ge=2, le=10_000)  # None: 4 + floor(3 ln d)
    sigma0: Real = Field(gt=0.0, le=10.0)             # normalised design units

    @property
    def spends_rollouts(self) -> bool:
        return True  # each candidate is judged by a rollout from the budget

    def check(self, cfg: "PogoConfig", steps: int) -> None:
        if self.inner_steps + steps > self.steps:
            raise UsageError(f"codesign.inner_steps: {self.inner_steps} training steps and one "
                             f"{steps}-step evaluation exceed codesign.steps ({self.steps})")

    def controller_budget(self, cfg: "PogoConfig", steps: int) -> tuple[int, int, str, str]:
        where = f"each candidate's codesign.inner_steps={self.inner_steps} training steps"
        return self.inner_steps, self.inner_steps, where, "raise codesign.inner_steps"


class AsActionCodesign(_CodesignMethod):
    """Hardware as action: each episode's first env step chooses the design (the policy's action,
    normalised), then the same policy controls it; the design step counts as an env step."""

    name: Literal["as-action"]


#: Concurrent-design methods behind the ``codesign`` group (pogo_cli.codesign), told apart by ``name``.
CodesignConfig = Annotated[Union[NoCodesign, AlternatingCodesign, DistributionCodesign, NestedCodesign,
                                 AsActionCodesign], Field(discriminator="name")]
