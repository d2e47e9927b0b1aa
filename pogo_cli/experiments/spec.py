"""RunSpec: everything one experiment needs, validated and frozen (no Hydra, no torch)."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from functools import cached_property
from types import SimpleNamespace
from typing import Any, Sequence

import numpy as np

from pogo_cli.config.launchers import LauncherConfig
from pogo_cli.config.loader import check_learner, load, validate
from pogo_cli.config.stored_configs import CODESIGN_BEFORE_0_8, SPACE_ORDER_KEY, upgrade_stored_config
from pogo_cli.core.identity import EXPERIMENT, identity_hash
from pogo_cli.core.rewards import Reward, identity_spelling
from pogo_cli.core.space import DesignSpace
from pogo_cli.core.task import TaskKind
from pogo_cli.errors import UsageError
from pogo_cli.learners import PHYSICS_BEFORE_THE_KEY, reference_backend
from pogo_cli.learners.config import AgentConfig
from pogo_cli.physics.command import CommandParams
from pogo_cli.physics.params import ModelParams
from pogo_cli.tasks import build_task, is_codesign, task_kind
from pogo_cli.tasks.codesign.problem import CodesignProblem
from pogo_cli.tasks.control.task import ControlTask
from pogo_cli.tasks.design.problem import DesignProblem

OBSERVATIONS = ("sums", "series")

#: Keys that do not change what a seed computes, so they are not part of an
#: experiment's identity: rerunning with more seeds or workers, or on a Dask
#: cluster instead of this machine, resumes it.
NON_IDENTITY_KEYS = (("n_jobs",), ("seeds", "count"), ("launcher",))


def trial_seeds(base: int, count: int) -> tuple[int, ...]:
    """The original study's seed list: numpy.random.default_rng(base).integers(0, 10000).

    The first ``count`` distinct values in draw order; for base 70504 and
    count <= 100 that is exactly the original's 100 seeds (all distinct).
    """
    rng = np.random.default_rng(base)
    seeds: list[int] = []
    seen: set[int] = set()
    size = max(count, 100)
    draws = rng.integers(0, 10000, size=size)
    while True:
        for value in draws.tolist():
            if value not in seen:
                seen.add(value)
                seeds.append(value)
                if len(seeds) == count:
                    return tuple(seeds)
        if len(seen) >= 10000:
            raise ValueError("seeds.count cannot exceed 10000 distinct seeds")
        draws = rng.integers(0, 10000, size=size)


def identity_of(config: dict[str, Any]) -> dict[str, Any]:
    """The normalised config without the keys that do not change results (name filled in)."""
    identity = json.loads(json.dumps(config))
    for path in NON_IDENTITY_KEYS:
        node = identity
        for key in path[:-1]:
            node = node.get(key, {})
        node.pop(path[-1], None)
    if not task_kind(identity).controls:
        # The design task simulates the fixed command: the control section never enters its
        # results, and every experiment stored before the key existed was a design one.
        identity.pop("task", None)
        identity.pop("control", None)
    control = identity.get("control")
    if isinstance(control, dict) and control.get("n_envs") == 1:
        # One env is what every experiment stored before the key existed ran: their hashes stay.
        control.pop("n_envs")
    if isinstance(control, dict) and isinstance(control.get("reward"), str):
        control["reward"] = identity_spelling(control["reward"])  # the spelling stored hashes used
    if not is_codesign(identity):
        # No concurrent design: what every experiment stored before 0.8 was (hashes unchanged).
        identity.pop("codesign", None)
    codesign = identity.get("codesign")
    if isinstance(codesign, dict) and codesign.get("designer_budget") == "shared":
        # The designer's rollouts spent from the budget: what every alternating experiment stored
        # before the key existed ran (hashes unchanged).
        codesign.pop("designer_budget")
    return identity


#: Defaults that changed, as (key in agent, the value every experiment stored before the change
#: ran, the release that changed it, the agent settings it applies under): a rerun of an old
#: command starts a new experiment.
CHANGED_AGENT_DEFAULTS = (("backend", "sb3", "0.6", {}),
                          ("physics", "jax", "0.10", {"backend": "jax"}))


def former_default_hashes(spec) -> list[tuple[str, str, str]]:
    """(override, config hash, release) of the experiment ``spec`` was before a default changed:
    the identity with that key at its former value, for each changed default ``spec`` differs in
    and its command line did not set."""
    found = []
    agent = spec.identity.get("agent")
    for key, before, release, applies in CHANGED_AGENT_DEFAULTS:
        if not isinstance(agent, dict) or any(agent.get(k) != v for k, v in applies.items()) \
                or f"agent.{key}" in spec.explicit:
            continue
        if key in agent and agent[key] != before:
            old = {**spec.identity, "agent": {**agent, key: before}}
            found.append((f"agent.{key}={before}", experiment_hash(old), release))
    return found


def canonical_variable_order(variables) -> tuple[str, ...]:
    """Names of ``variables`` (objects with ``name`` and ``target``) in the canonical order:
    model keys, then command keys, each sorted by target.

    Every space pogo ships lists its variables in this order (narrow, broad, spring, codesign),
    and so does every experiment of the release databases: the identity of a space in this
    order has no order key, so experiments stored before the order entered the identity keep
    their hashes.
    """
    return tuple(v.name for v in sorted(variables, key=lambda v: (not v.target.startswith("model."), v.target)))


def experiment_hash(identity: dict[str, Any]) -> str:
    """The identity hash (core.identity, experiment form) of an experiment's identity config.

    ``agent.backend`` is left out when it is the learner's reference backend:
    what every experiment stored before the key existed ran, so their hashes
    stay and they resume (migration 0008_td3_backend). ``agent.physics`` is left
    out where it is what its backend stepped before the key existed (0.10): the
    numba core under SB3, the XLA mirror under JAX.
    """
    agent = identity.get("agent")
    if isinstance(agent, dict) and "backend" in agent and isinstance(agent.get("name"), str) \
            and agent["backend"] == reference_backend(agent["name"]):
        identity = {**identity, "agent": {k: v for k, v in agent.items() if k != "backend"}}
    agent = identity.get("agent")
    if isinstance(agent, dict) and "physics" in agent \
            and agent["physics"] == PHYSICS_BEFORE_THE_KEY.get(agent.get("backend", "sb3")):
        identity = {**identity, "agent": {k: v for k, v in agent.items() if k != "physics"}}
    return identity_hash(identity, EXPERIMENT)



@dataclass(frozen=True)
class RunSpec:
    """A validated experiment: what to train (identity) and how (n_jobs, seed count).

    Built by :func:`from_config` from the validated schema; the domain objects
    (space, reward, model, command) are what workers use.
    """

    name: str
    #: The experiment's task (pogo_cli.tasks): a DesignProblem, a ControlTask or a CodesignProblem.
    task: DesignProblem | ControlTask | CodesignProblem = field(repr=False, compare=False)
    agent_name: str
    agent: AgentConfig  # the agent's validated settings, e.g. learners.config.TD3Config
    observation: str
    episodes: int  # evaluations per seed: ``episodes``, or the learner's smaller cap
    seed_base: int
    seed_count: int
    n_jobs: int
    launcher: LauncherConfig = field(repr=False)
    config_json: str = field(repr=False)  # the normalised config, canonical JSON, name filled in
    #: The keys the command line set (``agent.backend`` of ``agent.backend=jax``): a changed default
    #: the user set explicitly is not worth a note (former_default_hashes).
    explicit: frozenset = field(default=frozenset(), repr=False, compare=False)

    @classmethod
    def from_config(cls, cfg) -> "RunSpec":
        """From a validated ``schema.PogoConfig``."""
        name = cfg.experiment_name
        normalised = cfg.model_dump(mode="json")
        normalised["name"] = name
        task = build_task(cfg)
        return cls(
            name=name,
            task=task,
            agent_name=cfg.agent.name, agent=cfg.agent,
            observation=cfg.env.observation,
            # A co-design seed's budget is env steps; its episodes (what progress counts) follow.
            episodes=cfg.budget if task.kind.budget == "episodes" else max(1, cfg.codesign.steps // task.episode_steps),
            seed_base=cfg.seeds.base, seed_count=cfg.seeds.count, n_jobs=cfg.n_jobs, launcher=cfg.launcher,
            config_json=json.dumps(normalised, sort_keys=True),
        )

    @property
    def kind(self) -> TaskKind:
        """The task's registry entry (pogo_cli.tasks.TASKS)."""
        return self.task.kind

    @property
    def space(self) -> DesignSpace:
        """The design variables its experiment stores (the task's)."""
        return self.task.space

    @property
    def reward(self) -> Reward:
        """The reward that judges its episodes (the task's)."""
        return self.task.reward

    @cached_property
    def model(self) -> ModelParams:
        """The model of its config (for the control task, with the control preset's keys over it)."""
        return ModelParams(**self.config["model"])

    @cached_property
    def command(self) -> CommandParams:
        """The stutter command of its config."""
        return CommandParams(**self.config["command"])

    @property
    def config(self) -> dict[str, Any]:
        return json.loads(self.config_json)

    @cached_property
    def identity(self) -> dict[str, Any]:
        """The normalised config without the keys that do not change results.

        The normalised config sorts its keys, so it has no variable order; the order of the
        action's components is added as ``space_order`` when it is not the canonical one
        (:func:`canonical_variable_order`), so that two orders are two experiments.
        """
        identity = identity_of(self.config)
        if self.space.names != canonical_variable_order(self.space.variables):
            identity[SPACE_ORDER_KEY] = list(self.space.names)
        return identity

    @cached_property
    def config_hash(self) -> str:
        """sha256 of the identity config (canonical JSON)."""
        return experiment_hash(self.identity)

    @cached_property
    def seeds(self) -> tuple[int, ...]:
        return trial_seeds(self.seed_base, self.seed_count)


def stored_identity_hash(stored: dict[str, Any]) -> str | None:
    """The identity hash this pogo gives a stored experiment config, or None if it no longer validates.

    Stored configs are identities (no n_jobs, no seeds.count); those keys are
    filled with placeholders, which the identity drops again.
    """
    config = upgrade_stored_config(stored)
    space = config.get("space")
    if SPACE_ORDER_KEY not in stored and isinstance(space, dict) and all(
            isinstance(v, dict) and isinstance(v.get("target"), str) for k, v in space.items() if k != "name"):
        # No order stored: the canonical one (its identity has no order key).
        variables = [SimpleNamespace(name=k, target=v["target"]) for k, v in space.items() if k != "name"]
        config["space"] = {**({"name": space["name"]} if "name" in space else {}),
                           **{n: space[n] for n in canonical_variable_order(variables)}}
    name = config.get("name")
    config.setdefault("codesign", dict(CODESIGN_BEFORE_0_8))
    config.setdefault("n_jobs", 1)
    config.setdefault("launcher", {"name": "local"})
    if isinstance(config.get("seeds"), dict):
        config["seeds"].setdefault("count", 1)
    try:
        spec = RunSpec.from_config(validate(config))
    except UsageError:
        return None
    if spec.name != name:
        return None
    return spec.config_hash


def spec_from_config(cfg: dict[str, Any]) -> "RunSpec":
    """Validate a composed config into a frozen RunSpec; a UsageError names the bad key."""
    return RunSpec.from_config(validate(cfg))


def build_run_spec(overrides: Sequence[str] = ()) -> "RunSpec":
    """compose + validate (the learner built once): the one call `pogo run` makes before any work starts."""
    cfg = load(overrides)
    check_learner(cfg)
    keys = frozenset(o.split("=", 1)[0].lstrip("+~") for o in overrides if "=" in o)
    return dataclasses.replace(RunSpec.from_config(cfg), explicit=keys)
