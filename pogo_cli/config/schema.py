"""The one config schema (pydantic v2): the whole config of one experiment, composed of the
components' own sections, and the rules across them.

Each section's model lives beside its component and is re-exported here (a test may import
any of them from this module; product code imports them from their homes):

- ``model``, ``command``: pogo_cli.physics.config (the simulator's range and step budget);
- ``space``: pogo_cli.core.space_config; ``reward``: pogo_cli.core.reward_config;
- ``control``: pogo_cli.tasks.control.config; ``agent``: pogo_cli.learners.config;
- ``codesign``: pogo_cli.codesign.config; ``launcher``: pogo_cli.config.launchers;
- ``seeds``, ``env``: here.

What they share (strict types, ranges, no defaults: the ``conf/`` YAML is the only source) is
pogo_cli.settings's. :class:`PogoConfig` adds what no one section can check: the space's
cost on the model, a learner that takes the task, the co-design and control budgets, the replay
memory, a usable experiment name.

:func:`validate` turns a composed config (a plain mapping) into a frozen
:class:`PogoConfig`; a failure is a :class:`~pogo_cli.errors.UsageError`
with one line naming the dotted key (pogo_cli.config.errors). ``PogoConfig.model_dump()`` is the
normalised config: ``episodes=3.0`` and ``episodes=3``, or ``11520`` and
``11520.0`` for a float key, dump identically, so they hash identically.
"""

from __future__ import annotations

import unicodedata
from typing import Any, Literal, Mapping, Optional

from pydantic import Field, ValidationError, model_validator

from pogo_cli.codesign import CODESIGN_METHODS
from pogo_cli.codesign.config import (
    AlternatingCodesign,
    AsActionCodesign,
    CodesignConfig,
    DistributionCodesign,
    NestedCodesign,
    NoCodesign,
    alternating_training_chunks,
)
from pogo_cli.config.errors import format_error, validate_design, validate_reward, validate_section
from pogo_cli.config.launchers import (
    DASK_ADDRESS,
    DaskLauncher,
    LauncherConfig,
    LocalLauncher,
    dask_address_problem,
)
from pogo_cli.core.reward_config import (
    NONNEGATIVE_OUTCOMES,
    EfficiencyReward,
    HeightReward,
    ObjectiveConfig,
    OutcomeReward,
    ParetoReward,
    RewardConfig,
    RewardName,
    TargetReward,
    reward_kind,
)
from pogo_cli.core.rewards import identity_spelling
from pogo_cli.core.space_config import (
    NOT_DESIGNABLE,
    SpaceConfig,
    VariableConfig,
    check_space_cost,
    designable_targets,
)
from pogo_cli.errors import UsageError
from pogo_cli.learners import learner
from pogo_cli.learners.config import (
    AGENT_NAMES,
    AgentConfig,
    CmaEsConfig,
    GPConfig,
    GridConfig,
    MOTPEConfig,
    NSGA2Config,
    PPOConfig,
    RandomConfig,
    SACConfig,
    SobolConfig,
    TD3Config,
    TPEConfig,
)
from pogo_cli.physics.config import (
    SPRING_K_MAX,
    ZETA_MAX,
    CommandConfig,
    DesignInput,
    ModelConfig,
    check_cost,
    n_samples,
)
from pogo_cli.physics.params import ROD_DESIGN, ROD_TARGETS, ModelParams
from pogo_cli.settings import Int, Real, Section
from pogo_cli.tasks import is_codesign, task_kind
from pogo_cli.tasks.control.config import ControlConfig
from pogo_cli.tasks.control.task import ControlSettings, check_settings

#: This module's own names and those re-exported from the sections' homes.
__all__ = [
    "AGENT_NAMES", "DASK_ADDRESS", "MAX_REPLAY_BYTES", "NONNEGATIVE_OUTCOMES", "NOT_DESIGNABLE",
    "SPRING_K_MAX", "ZETA_MAX",
    "AgentConfig", "AlternatingCodesign", "AsActionCodesign", "CmaEsConfig", "CodesignConfig",
    "CommandConfig", "ControlConfig", "DaskLauncher", "DesignInput", "DistributionCodesign",
    "EfficiencyReward", "EnvConfig", "GPConfig", "GridConfig", "HeightReward", "Int", "LauncherConfig",
    "LocalLauncher", "MOTPEConfig", "ModelConfig", "NSGA2Config", "NestedCodesign", "NoCodesign",
    "ObjectiveConfig", "OutcomeReward", "PPOConfig", "ParetoReward", "PogoConfig", "RandomConfig",
    "Real", "RewardConfig", "RewardName", "SACConfig", "SeedsConfig", "SobolConfig", "SpaceConfig",
    "TD3Config", "TPEConfig", "TargetReward", "VariableConfig",
    "alternating_training_chunks", "check_cost", "check_space_cost", "dask_address_problem",
    "designable_targets", "format_error", "n_samples", "reward_kind", "validate", "validate_design",
    "validate_reward", "validate_section",
    "_Section",
]

_Section = Section  # the shared base's 0.x name (tests walk a config's sections by it)


class SeedsConfig(Section):
    count: Int = Field(ge=1, le=10_000)
    base: Int = Field(ge=0, le=2**63 - 1)


class EnvConfig(Section):
    observation: Literal["sums", "series"]


#: Replay memory pogo lets one seed use (bytes): the `series` observation
#: stores 2 x 4 x n_samples float32 per episode.
MAX_REPLAY_BYTES = 4 * 2**30


def _unsafe_file_name(name: str) -> bool:
    """Whether ``name`` has a path separator, or a control, invisible-format or undecodable character."""
    return any(c in "/\\" or unicodedata.category(c) in ("Cc", "Cf", "Cs") for c in name)


class PogoConfig(Section):
    """The whole resolved config of one experiment."""

    name: Optional[str] = Field(min_length=1, max_length=200)
    seeds: SeedsConfig
    episodes: Int = Field(ge=1, le=1_000_000)
    n_jobs: Int = Field(ge=1, le=1024)
    env: EnvConfig
    task: Literal["design", "control"]
    control: ControlConfig
    codesign: CodesignConfig
    model: ModelConfig
    command: CommandConfig
    space: SpaceConfig
    reward: RewardConfig
    agent: AgentConfig
    launcher: LauncherConfig

    @model_validator(mode="before")
    @classmethod
    def _control_physics(cls, data: Any) -> Any:
        # task=control: control.model's keys win over model's (docs/results/control.md, "Presets");
        # the design task never reads them. Merged before validation, so every check and
        # every dump of a control experiment sees the model its episodes simulate.
        if isinstance(data, Mapping) and task_kind(data).controls:
            control, model = data.get("control"), data.get("model")
            if isinstance(control, Mapping) and isinstance(model, Mapping) \
                    and isinstance(control.get("model"), Mapping):
                preset = {k: v for k, v in control["model"].items() if k in ModelConfig.model_fields}
                data = {**data, "model": {**model, **preset}}
        return data

    @property
    def control_model(self) -> ModelConfig:
        """The model the control task simulates: ``model`` with ``control.model`` over it
        (``model`` itself for task=control, where they are already merged)."""
        if not self.control.model or task_kind(self).controls:
            return self.model
        return ModelConfig.model_validate({**self.model.model_dump(), **self.control.model})

    @model_validator(mode="after")
    def _cross_field(self) -> "PogoConfig":
        check_space_cost(self.model, self.space)
        if self.name is not None and not self.name.strip():
            raise UsageError(f"name: expected a non-empty string, got {self.name!r}")
        if self.name is not None and _unsafe_file_name(self.name):  # reports name files after it
            raise UsageError(f"name: must be usable in a file name (no /, \\ or control "
                             f"characters), got {self.name!r}")
        kind = task_kind(self)
        if is_codesign(self):
            self._check_codesign()
        tasks = learner(self.agent.name).tasks
        if kind.learner_task not in tasks:
            able = ", ".join(n for n in AGENT_NAMES if kind.learner_task in learner(n).tasks)
            what = "trains a controller" if tasks == ("control",) else "searches designs"
            raise UsageError(f"agent: {self.agent.name} {what} (task={'|'.join(tasks)}); task={self.task} "
                             f"takes agent={able}")
        if kind.controls:

            check_settings(ModelParams(**self.model.model_dump()), ControlSettings.from_config(self.control))
            self._check_controller_updates()
        elif isinstance(self.agent, TD3Config):
            self._check_replay()
        return self

    def _check_codesign(self) -> None:
        """A co-design method needs the control task, a space of model keys, and a budget of at
        least one episode; the space's worst corner must fit the control horizon's step budget."""
        method = self.codesign.name
        if not task_kind({"task": self.task}).controls:
            raise UsageError(f"codesign: {method} learns a controller with the design; add task=control")
        for name, variable in self.space.variables.items():
            if not variable.target.startswith("model."):
                raise UsageError(f"space.{name}: sets {variable.target}, a command key; codesign={method} "
                                 "designs the model (its controller replaces the command): use a space of "
                                 "model keys, e.g. space=narrow")
        settings = ControlSettings.from_config(self.control)
        steps = int(round(settings.horizon / settings.dt))
        if self.codesign.steps < steps:
            raise UsageError(f"codesign.steps: {self.codesign.steps} env steps is less than one episode "
                             f"({steps} steps of control.horizon)")
        worst = self.model.model_dump()
        keys = dict(zip(ROD_DESIGN, ROD_TARGETS))  # each rod design key's name in a message
        for name, variable in self.space.variables.items():
            key = variable.target.partition(".")[2]
            worst[key] = variable.low if key in ("rod_mass", "actuator_mass") else variable.high
            if key in keys:
                keys[key] = f"space.{name}.high"
        # The stiffest, most damped corner bounds every candidate's work over control.horizon.
        check_settings(ModelParams(**worst), settings, keys=tuple(keys[key] for key in ROD_DESIGN))
        if self.control.n_envs != 1:
            self._check_codesign_envs(steps)
        if getattr(self.agent, "backend", None) == "jax":
            self._check_codesign_jax()
        self.codesign.check(self, steps)
        train_freq = getattr(self.agent, "train_freq", None)
        if train_freq is not None and tuple(train_freq) != (1, "step"):
            raise UsageError(f"agent.train_freq: codesign counts its budget per env step, and {self.agent.name} "
                             f"collecting {list(train_freq)} would overrun it; use [1, step]")

    def _check_codesign_jax(self) -> None:
        """agent.backend=jax: the method has a JAX path, and the space designs the rod only (its
        parameters are built inside the jitted loop: pogo_cli.tasks.codesign.jax_design)."""
        method = self.codesign.name
        if CODESIGN_METHODS[method].jax is None:
            able = ", ".join(name for name, m in CODESIGN_METHODS.items() if m.jax is not None)
            raise UsageError(f"agent.backend: codesign={method} trains its controller with stable-baselines3; "
                             f"set agent.backend=sb3 (the JAX path is for task=control and codesign={able})")
        for name, variable in self.space.variables.items():
            if variable.target.partition(".")[2] not in ROD_DESIGN:
                raise UsageError(f"space.{name}: sets {variable.target}, and the JAX path designs the rod only "
                                 f"({', '.join(ROD_DESIGN)}); set agent.backend=sb3 or use a space of those keys")

    def _check_codesign_envs(self, steps: int) -> None:
        """N envs per kernel call (control.n_envs) spend N env steps at a time: every training chunk
        and every design-evaluation rollout must be a multiple of N for the ledger to end exactly
        at the budget (pogo_cli.codesign.vec_budget)."""
        n, c, method = self.control.n_envs, self.codesign, self.codesign.name
        if not CODESIGN_METHODS[method].vectorised:
            raise UsageError(f"control.n_envs: codesign={method}'s design step is an env of its own; set "
                             "control.n_envs=1")
        chunks = [(f"codesign.steps = {c.steps}", c.steps)]
        chunks += [(f"codesign.{key} = {getattr(c, key)}", getattr(c, key)) for key in ("design_every", "inner_steps")
                   if hasattr(c, key)]
        if c.spends_rollouts:
            if self.control.landings is not None:
                raise UsageError(f"control.n_envs: codesign={method} spends its design-evaluation rollouts from "
                                 f"the budget, and control.landings={self.control.landings} ends them at any "
                                 "step; set control.n_envs=1 or control.landings=null")
            chunks.append((f"an episode's {steps} steps (control.horizon)", steps))
        for what, value in chunks:
            if value % n:
                raise UsageError(f"control.n_envs: {n} envs spend {n} env steps at a time, and {what} is not a "
                                 f"multiple of {n}")

    def _check_controller_updates(self) -> None:
        """A controller must make at least one update in its budget, or SB3 trains nothing and says
        nothing: an off-policy learner (SAC, TD3) updates only after ``learning_starts`` env steps,
        PPO only once a whole rollout of ``n_steps`` is collected (and a co-design method stops a
        rollout its training chunk cuts short, so there it needs a chunk longer than ``n_steps``)."""
        starts, rollout = getattr(self.agent, "learning_starts", None), getattr(self.agent, "n_steps", None)
        if starts is None and rollout is None:
            return
        steps = int(round(self.control.horizon / self.control.dt))
        name = self.agent.name
        budget, chunk, where, fix = self.codesign.controller_budget(self, steps)
        if starts is not None and starts >= budget:
            raise UsageError(f"agent.learning_starts: {starts} random steps fill {where}, so {name} never "
                             f"updates; set it below {budget} or {fix}")
        # In the control task SB3 collects a whole rollout past the budget; a co-design ledger
        # stops it at the chunk's last step, before the rollout is stored: one step short.
        n_envs = self.control.n_envs
        longest = self.codesign.longest_rollout(chunk, n_envs)
        if rollout is not None and rollout * n_envs > longest:
            size = f"{rollout} steps" if n_envs == 1 else f"{rollout} steps x {n_envs} envs"
            raise UsageError(f"agent.n_steps: a rollout of {size} does not fit in {where}, so "
                             f"{name} never updates; set it to at most {longest // n_envs} or {fix}")

    def check_learner_objectives(self) -> None:
        """A reward of several objectives needs a learner that takes them (checked where a run
        or a config is shown, not by the commands that only evaluate designs)."""
        several = isinstance(self.reward, ParetoReward)
        if several and not learner(self.agent.name).multi_objective:
            names = ", ".join(o.name for o in self.reward.objectives)
            able = ", ".join(n for n in AGENT_NAMES if learner(n).multi_objective)
            raise UsageError(f"agent: {self.agent.name} learns one reward, and reward={self.reward.name} has "
                             f"{len(self.reward.objectives)} objectives ({names}); use agent={able}")

    @property
    def budget(self) -> int:
        """Evaluations (episodes) each seed spends: ``episodes``, or a learner's smaller cap."""
        cap = getattr(self.agent, "max_evaluations", None)
        return self.episodes if cap is None else min(self.episodes, cap)

    def _check_replay(self) -> None:
        if self.agent.buffer_size is not None and self.agent.buffer_size < self.episodes:
            raise UsageError(f"agent.buffer_size: must hold every episode (>= {self.episodes}), "
                             f"got {self.agent.buffer_size}")
        obs = 4 if self.env.observation == "sums" else 4 * n_samples(self.model)
        replay = (self.agent.buffer_size or self.episodes) * (2 * obs + 2 + 2) * 4
        if replay > MAX_REPLAY_BYTES:
            raise UsageError(
                f"episodes: a replay buffer of {replay / 2**30:.1f} GiB for the {self.env.observation} "
                f"observation exceeds {MAX_REPLAY_BYTES // 2**30} GiB; use fewer episodes or "
                "env.observation=sums")

    @property
    def experiment_name(self) -> str:
        """``name``, or ``<space>-<reward>-<agent>`` when it is null (``control-<control>-<its
        reward>-<agent>`` for the control task)."""
        if self.name:
            return self.name
        if is_codesign(self):
            return f"codesign-{self.codesign.name}-{self.space.name}-{self.control.name}-{self.agent.name}"
        if task_kind(self).controls:
            reward = identity_spelling(self.control.reward)  # the name stored experiments were given
            return f"control-{self.control.name}-{reward}-{self.agent.name}"
        return f"{self.space.name}-{self.reward.name}-{self.agent.name}"


def validate(config: Mapping[str, Any]) -> PogoConfig:
    """The validated, frozen config; a UsageError names the first bad key."""
    if not isinstance(config, Mapping):
        raise UsageError(f"expected a mapping of config keys, got {config!r}")
    try:
        return PogoConfig.model_validate(dict(config))
    except ValidationError as exc:
        raise UsageError(format_error(exc, config)) from None
