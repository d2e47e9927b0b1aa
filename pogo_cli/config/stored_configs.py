"""Stored experiment configs: read back in this release's format, validated, and turned into tasks.

A results database keeps each experiment's normalised config as JSON. Older releases stored
older formats; :func:`upgrade_stored_config` converts them (no migration rewrites a stored
config), and :func:`design_problem`, :func:`control_task` and :func:`codesign_problem` give the
task a stored experiment ran. They live here, above the tasks, because turning a JSON mapping
back into a task means validating it with the whole config schema.
"""

from __future__ import annotations

import json
from typing import Any

from pogo_cli.config import schema
from pogo_cli.config.errors import validate_reward, validate_section
from pogo_cli.core.rewards import Reward
from pogo_cli.core.space import DesignSpace
from pogo_cli.core.space_config import SpaceConfig
from pogo_cli.learners import PHYSICS_BEFORE_THE_KEY, reference_backend, steps_physics
from pogo_cli.physics.command import CommandParams
from pogo_cli.physics.config import CommandConfig, ModelConfig
from pogo_cli.physics.params import ROD_DESIGN, ROD_DESIGN_UNITS, ROD_TARGETS, ModelParams
from pogo_cli.tasks.codesign.problem import CodesignProblem
from pogo_cli.tasks.control.task import ControlTask
from pogo_cli.tasks.design.problem import DesignProblem

#: The identity key of a space's variable order, present only when the order is not canonical.
SPACE_ORDER_KEY = "space_order"

#: The control section given to experiments stored before it existed (0.6 and older; all of
#: them design experiments, which never read it): conf/control/pogo.yaml as 0.7 ships it.
CONTROL_BEFORE_0_7 = {"name": "pogo", "dt": 0.01, "horizon": 1.0, "travel": 0.008, "actuator_start": 0.0,
                      "actuator_start_training": "fixed", "rod_start": "rest", "landings": None,
                      "reward": "max_height", "height_scale": 0.1, "observe_design": False}


#: The codesign section of experiments stored before it existed (0.7 and older): none. Their
#: stored configs keep no key (no migration); readers fill it in, and no identity includes it.
CODESIGN_BEFORE_0_8 = {"name": "none"}


#: Targets and units of the two variables of releases before 0.3.0 (the rod's design keys,
#: physics.params.ROD_DESIGN), whose spaces held only bounds.
_LEGACY_VARIABLES = {key: (target, ROD_DESIGN_UNITS[key]) for key, target in zip(ROD_DESIGN, ROD_TARGETS)}
#: The nominal design the presets give since 0.3.0 (the model's spring constant, 5760 N/m, and
#: damping ratio, 0.01).
_LEGACY_NOMINAL = dict(zip(ROD_DESIGN, (5760.0, 0.01)))


def upgrade_stored_config(stored: dict[str, Any]) -> dict[str, Any]:
    """A stored config in this release's format (a copy; older formats are converted).

    0.1.0 and 0.2.0 spaces were ``{name, <key>: {low, high}}`` for each of the rod's design
    keys (physics.params.ROD_DESIGN) and the model had no nominal design; both variables were always designed,
    so the nominal values never entered a result.
    """
    config = json.loads(json.dumps(stored))
    space = config.get("space")
    order = config.pop(SPACE_ORDER_KEY, None) if isinstance(config, dict) else None
    if isinstance(space, dict) and isinstance(order, list) and set(order) == set(space) - {"name"}:
        # The stored JSON has no key order (sorted, or JSONB): the action order is put back.
        space = config["space"] = {**({"name": space["name"]} if "name" in space else {}),
                                   **{name: space[name] for name in order}}
    if isinstance(space, dict):
        for name, (target, unit) in _LEGACY_VARIABLES.items():
            variable = space.get(name)
            if isinstance(variable, dict) and "target" not in variable:
                space[name] = {"target": target, "low": variable.get("low"),
                               "high": variable.get("high"), "unit": unit}
    model = config.get("model")
    if isinstance(model, dict):
        for key, value in _LEGACY_NOMINAL.items():
            model.setdefault(key, value)
    if isinstance(config, dict) and "agent" in config and "task" not in config:
        # An experiment stored before 0.7 (migration 0009_control_task): every one designed.
        config["task"] = "design"
        config.setdefault("control", dict(CONTROL_BEFORE_0_7))
    agent = config.get("agent")
    if isinstance(agent, dict) and isinstance(agent.get("name"), str):
        backend = reference_backend(agent["name"])
        if backend is not None:  # before 0.6 every learner with backends ran its reference one
            agent.setdefault("backend", backend)
        if steps_physics(agent["name"]):  # before 0.10 SB3 stepped the numba core, the JAX backend its XLA mirror
            agent.setdefault("physics", PHYSICS_BEFORE_THE_KEY[agent.get("backend", "sb3")])
    return config



def validated(config: dict[str, Any]) -> "schema.PogoConfig":
    """A stored experiment config validated as today's schema (placeholders for the keys an
    identity leaves out: n_jobs, seeds.count, the launcher)."""
    config = upgrade_stored_config(config)
    config.setdefault("codesign", dict(CODESIGN_BEFORE_0_8))
    config.setdefault("n_jobs", 1)
    config.setdefault("launcher", {"name": "local"})
    if isinstance(config.get("seeds"), dict):
        config["seeds"].setdefault("count", 1)
    return schema.validate(config)


def design_problem(config: dict[str, Any]) -> DesignProblem:
    """The design problem of a stored experiment's (normalised) config: its space, model, command
    and reward (only those sections are read, so a sweep's config gives one too)."""
    config = upgrade_stored_config(config)
    sections = {"space": SpaceConfig, "model": ModelConfig, "command": CommandConfig}
    valid = {key: validate_section(model, config[key], key) for key, model in sections.items()}
    reward = validate_reward(config["reward"])
    return DesignProblem(DesignSpace.from_config(valid["space"]), ModelParams(**valid["model"].model_dump()),
                         CommandParams(**valid["command"].model_dump()), Reward.from_config(reward),
                         {**{k: v.model_dump(mode="json") for k, v in valid.items()},
                          "reward": reward.model_dump(mode="json")})


def control_task(config: dict[str, Any]) -> ControlTask:
    """The control task of a stored control (or co-design) experiment's config."""
    return ControlTask.from_config(validated(config))


def codesign_problem(config: dict[str, Any], order=None) -> CodesignProblem:
    """The co-design problem of a stored co-design experiment's config.

    ``order``: the variables' names in the experiment's order (its experiment_variables
    positions). A JSON mapping's keys need not come back in the order they were stored
    (PostgreSQL's JSONB sorts them), and the order is the normalised design's.
    """
    problem = CodesignProblem.from_config(validated(config))
    if order is not None and list(order) != list(problem.names):
        by_name = {v.name: v for v in problem.space.variables}
        space = DesignSpace(problem.space.name, tuple(by_name[name] for name in order))
        problem = CodesignProblem(space, problem.base, problem.method, problem.settings)
    return problem
