"""The Task protocol: what every problem pogo learns on offers, whatever the task.

In the spirit of Ax's ``BenchmarkProblem``: one object per problem, built once from the validated
config, that carries its identity, evaluates a batch into named :class:`~pogo_cli.physics.outcomes.Outcomes`,
judges outcomes with its reward, and is registered once (``pogo_cli.tasks.TASKS``) with what
the rest of pogo needs to know about its kind: which learners it takes, which config sections
it reads, how its budget is counted, where its ground truth and its trainer live, and which
report artefacts apply to it. The CLI, the orchestrator, the store and the reports ask the task
(or its :class:`TaskKind`); no module outside the registry compares a task's name with a string.

Implemented by the design task (``tasks.design.problem.DesignProblem``: a batch of designs under
the fixed stutter command), the control task (``tasks.control.task.ControlTask``: a batch of
command sequences on one design) and concurrent design (``tasks.codesign.problem.CodesignProblem``:
designs, each with the control task on it).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from pogo_cli.core.rewards import Reward
from pogo_cli.core.space import DesignSpace
from pogo_cli.physics.outcomes import Outcomes


@dataclass(frozen=True)
class TaskKind:
    """One registered kind of task, and what pogo's other layers ask of it.

    ``task_class``: ``"module:Class"`` of its :class:`Task`, built with ``from_config(cfg)``
    from a validated config. ``trainer``: the module whose ``train_seed(spec, seed)`` trains one
    seed of an experiment. ``learner_task``: the entry of a learner's ``tasks`` that lets it learn
    this task (``design``: a design per episode; ``control``: a controller on ``ControlEnv``).
    ``truth``: the module of its ground truth, what ``core.truth.stored_or_found`` asks
    (``core.truth.Searches``: ``lookup``, ``reusable``, ``search``, ``settle``).
    ``unused``: top-level config keys the task never reads, each with the message that refuses an
    override of one (it would change the identity and nothing else). ``budget``: the config key that
    sets a seed's budget. ``controls``: whether a controller drives the actuator (the control
    preset's ``control.model`` then sets the physics). ``searches_space``: whether its
    experiments search the design space (else they run on the model's one design).
    """

    name: str
    task_class: str
    trainer: str
    learner_task: str
    truth: str
    label: str  # how messages name it: "task=design", "task=control", "codesign"
    unused: dict[str, str] = field(default_factory=dict)
    budget: str = "episodes"
    controls: bool = False
    searches_space: bool = True
    #: How `pogo run` summarises its experiments: ``designs`` (the learned designs), ``controllers``
    #: (each controller's final rollout) or ``joint`` (final designs with their controller's height).
    summary: str = "designs"


@runtime_checkable
class Task(Protocol):
    """A problem pogo learns on: its identity, a batch evaluation, and its reward."""

    @property
    def kind(self) -> TaskKind:
        """Its registry entry (``pogo_cli.tasks.TASKS``)."""

    @property
    def identity(self) -> dict[str, Any]:
        """The normalised config sections its results depend on."""

    @property
    def config_hash(self) -> str:
        """The identity hash (core.identity) its ground truth is stored under."""

    @property
    def space(self) -> DesignSpace:
        """The design variables an experiment of it stores (the one design of a controller)."""

    def evaluate(self, batch) -> Outcomes:
        """Outcomes (one row per item) of a batch: designs (n, d) in the variables' units for the
        design task and co-design, command sequences (n, steps) in m/s^2 for the control task."""

    def reward(self) -> Reward:
        """The reward that judges its outcomes."""
