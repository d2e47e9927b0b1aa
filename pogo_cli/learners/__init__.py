"""Learners behind one protocol, each registered once, here.

A learner is a config model (its section of ``pogo_cli.learners.config``'s agent
union, told apart by ``name``), a module with ``train_seed(spec, seed) ->
SeedResult`` (and optionally ``check_settings(settings)``, run at
validation), and the rule for which design counts as what it learned:

- ``last-episode``: the design of its last episode (TD3, as in the paper);
- ``recommendation``: the design it recommends after its budget (a
  sampler's last episode is only its last trial);
- ``rollout``: a controller's final policy, run deterministically from the
  evaluation start (the control task; TD3 too when it trains a controller).

Under a reward of several objectives (``multi_objective`` learners only)
what a learner learned is its front: the non-dominated set of its evaluations.

No learner name appears outside this package: reports and the CLI ask
:func:`learner` (a test checks that the registry and the schema's agent
union name the same learners).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass


@dataclass(frozen=True)
class Learner:
    """One registered learner: its ``name`` (the agent config's), the module that trains it,
    which design counts as learned, and whether the paper's Table I describes its settings."""

    name: str
    module: str
    learned: str  # "last-episode", "recommendation" or "front" (its non-dominated evaluations)
    paper_hyperparameters: bool = False
    multi_objective: bool = False  # whether it can learn a reward of several objectives
    #: Its ``agent.backend`` values, the reference first: what every experiment stored before the
    #: key existed ran (migration 0008), and what other backends are compared against.
    backends: tuple[str, ...] = ()
    #: The tasks it learns: ``design`` (a design per episode) and/or ``control`` (a controller on
    #: ControlEnv, pogo_cli.learners.controllers).
    tasks: tuple[str, ...] = ("design",)


LEARNERS: dict[str, Learner] = {learner.name: learner for learner in (
    Learner("td3", "pogo_cli.learners.td3", "last-episode", paper_hyperparameters=True, backends=("sb3", "fused"),
            tasks=("design", "control")),
    # Controllers only: trained on ControlEnv; what they learned is their policy's rollout.
    Learner("sac", "pogo_cli.learners.controllers", "rollout", backends=("sb3",), tasks=("control",)),
    Learner("ppo", "pogo_cli.learners.controllers", "rollout", backends=("sb3", "jax"), tasks=("control",)),
    # Samplers; those marked multi_objective also take several objectives, and what they
    # learn is then their front.
    *(Learner(name, "pogo_cli.learners.samplers", "recommendation", multi_objective=several)
      for name, several in (("random", True), ("sobol", True), ("grid", True), ("cmaes", False),
                            ("tpe", False), ("gp", False), ("nsga2", True), ("motpe", True))),
)}
#: Module per learner name (kept for callers of 0.4).
AGENTS = {name: learner.module for name, learner in LEARNERS.items()}


def learner(name: str) -> Learner:
    """The registered learner ``name`` (a stored experiment's agent, or a config's)."""
    try:
        return LEARNERS[name]
    except KeyError:
        raise KeyError(f"unknown learner {name!r} (registered: {', '.join(LEARNERS)})") from None


#: What each PPO backend's env stepped before agent.physics existed (0.10): the identity leaves the key
#: out at these values, and a stored config from before reads as them.
PHYSICS_BEFORE_THE_KEY = {"sb3": "numba", "jax": "jax"}


def steps_physics(name: str) -> bool:
    """Whether learner ``name`` has ``agent.physics`` (what its env steps): the learners with a JAX
    backend, whose env may step the numba core or its XLA mirror."""
    found = LEARNERS.get(name)
    return found is not None and "jax" in found.backends


def reference_backend(name: str) -> str | None:
    """The reference ``agent.backend`` of learner ``name`` (None: it has no backends)."""
    found = LEARNERS.get(name)
    return found.backends[0] if found is not None and found.backends else None


_ONE_CMA_RUN = "each design update is one CMA-ES run of codesign.designer_evaluations rollouts, never restarted"
#: Keys of a design learner that codesign=alternating's designer never reads, and why
#: (agents/designers.py: a fresh learner spends exactly designer_evaluations per update).
_UNREAD_BY_DESIGNER = {
    "gp": {"max_evaluations": "each design update spends codesign.designer_evaluations rollouts"},
    "cmaes": {"restart_strategy": _ONE_CMA_RUN, "inc_popsize": _ONE_CMA_RUN},
    "td3": {"buffer_size": "its replay holds the codesign.designer_evaluations designs of one update",
            "init_obs_dim": "its observation is the one-step episode's constant"},
}


def unread_by_designer(name: str) -> dict[str, str]:
    """The agent keys learner ``name`` does not read as codesign=alternating's designer -> why."""
    return dict(_UNREAD_BY_DESIGNER.get(name, {}))


def learns_last_episode(name: str) -> bool:
    """Whether ``name``'s learned design is its last episode (else its recommendation)."""
    return name in LEARNERS and LEARNERS[name].learned == "last-episode"


def train_seed(spec, seed: int):
    """Train one seed of a design-task ``spec`` with its agent's module; returns a SeedResult
    (never touches the DB). The control task's seeds train in pogo_cli.learners.controllers, and
    co-design's in pogo_cli.codesign.trainer: pogo_cli.tasks.TASKS names each kind's trainer."""
    return importlib.import_module(AGENTS[spec.agent_name]).train_seed(spec, seed)


def check_learner(settings) -> None:
    """Build the learner of these (validated) agent settings once, without training, so that a
    setting its library refuses is a UsageError before any work starts.

    Optuna's samplers are constructed (cheap). TD3 is not: building SB3's model
    imports torch, and the schema's ranges and rules already cover its settings.
    """
    check = getattr(importlib.import_module(AGENTS[settings.name]), "check_settings", None)
    if check is not None:
        check(settings)
