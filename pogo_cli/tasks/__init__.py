"""The tasks pogo learns on, each registered once, here.

``design``: the paper's task, a design per episode under the fixed stutter command
(tasks.design). ``control``: a controller drives the actuator of one design every control period
(tasks.control). ``codesign``: the design and its controller learned together, the control task
on every design of a space (tasks.codesign; the methods that learn it are pogo_cli.codesign's).

:func:`task_kind` tells a config's (or a stored experiment's) task; :func:`build_task` builds its
:class:`~pogo_cli.core.task.Task`. No task name is compared with a string outside this module
(tests/test_registries.py): everything else asks the :class:`~pogo_cli.core.task.TaskKind`.
Modules are named, not imported, so that reading the registry imports no task (start-up time).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import Any

from pogo_cli.core.task import Task, TaskKind
from pogo_cli.physics.params import ROD_TARGETS

#: Why the control task never reads a section (also co-design's, where it applies).
_CONTROL_UNUSED = {"space": f"not used by task=control (its design is {ROD_TARGETS[0]} and {ROD_TARGETS[1]})",
                   "reward": "not used by task=control (its reward is control.reward)",
                   "env": "not used by task=control (its env is ControlEnv (control.*))"}

TASKS: dict[str, TaskKind] = {kind.name: kind for kind in (
    TaskKind("design", "pogo_cli.tasks.design.problem:DesignProblem", trainer="pogo_cli.learners",
             learner_task="design", truth="pogo_cli.tasks.design.truth", label="task=design"),
    TaskKind("control", "pogo_cli.tasks.control.task:ControlTask", trainer="pogo_cli.learners.controllers",
             learner_task="control", truth="pogo_cli.tasks.control.truth", label="task=control",
             unused=dict(_CONTROL_UNUSED), controls=True, searches_space=False, summary="controllers"),
    TaskKind("codesign", "pogo_cli.tasks.codesign.problem:CodesignProblem", trainer="pogo_cli.codesign.trainer",
             learner_task="control", truth="pogo_cli.tasks.codesign.truth", label="codesign",
             unused={"reward": _CONTROL_UNUSED["reward"], "env": _CONTROL_UNUSED["env"],
                     "episodes": "not used by codesign (its budget is codesign.steps, in env steps)"},
             budget="codesign.steps", controls=True, summary="joint"),
)}

#: The ``codesign`` section of a config without concurrent design.
NO_CODESIGN = "none"


def _get(config: Any, key: str, default: Any) -> Any:
    if isinstance(config, Mapping):
        return config.get(key, default)
    return getattr(config, key, default)


def task_name(config: Any) -> str:
    """The registered task of a config: a validated ``PogoConfig``, a composed or stored config
    mapping (stored configs of releases before 0.7 have no ``task``: the design task; before 0.8
    no ``codesign``: none)."""
    codesign = _get(config, "codesign", None)
    method = _get(codesign, "name", NO_CODESIGN) if codesign is not None else NO_CODESIGN
    if method != NO_CODESIGN:
        return "codesign"
    name = _get(config, "task", "design")
    return name if name in TASKS else "design"


def task_kind(config: Any) -> TaskKind:
    """The :class:`TaskKind` of a config (see :func:`task_name`)."""
    return TASKS[task_name(config)]


def is_codesign(config: Any) -> bool:
    """Whether a config learns a design and its controller together (a co-design method)."""
    return task_name(config) == "codesign"


def build_task(config) -> Task:
    """The task of a validated config (``PogoConfig``), built once."""
    module, _, name = task_kind(config).task_class.partition(":")
    return getattr(importlib.import_module(module), name).from_config(config)


def trainer(kind: TaskKind):
    """The module that trains one seed of an experiment of this kind (``train_seed(spec, seed)``)."""
    return importlib.import_module(kind.trainer)
