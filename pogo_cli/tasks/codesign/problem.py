"""The co-design problem: a design space over the model's keys and the control task on each design.

:class:`CodesignProblem` is to concurrent design what ``problem.DesignProblem``
is to the design task: built once from the validated config, one identity,
and :meth:`CodesignProblem.task` is the one way a design becomes something a
controller runs on (every method, the joint optimum, the reports). Designs
are in the variables' own units; the methods search the normalised box
[-1, 1]^d (``design.DesignSpace``'s map). No torch, SQL or Hydra here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from pogo_cli.core.identity import identity_hash
from pogo_cli.core.rewards import Reward
from pogo_cli.core.space import DesignSpace
from pogo_cli.core.task import TaskKind
from pogo_cli.physics.outcomes import Outcomes
from pogo_cli.tasks import TASKS

if TYPE_CHECKING:  # annotations only: the co-design methods' configs sit above the tasks
    from pogo_cli.codesign.config import CodesignConfig
from pogo_cli.tasks.control.task import ControlTask

#: How close (a fraction of a variable's range) a design must be to a bound to sit on it.
ON_BOUND = 1e-3
#: Bounds that are physical limits, not choices of the space: a stroke cannot exceed the actuator's
#: travel, (x_a)max = 0.008 m of Table I (control.travel). Every low bound of 0 is one too (no
#: model or command key is negative).
PHYSICAL_HIGH = {"command.stroke_down": 0.008, "command.stroke_up": 0.008}


def bounds_hit(space: DesignSpace, design) -> list[str]:
    """The bounds of ``space`` that ``design`` (d,) sits on that are not physical limits, e.g.
    ``["stiffness high (11520 N/m)"]`` for a variable named stiffness: an optimum there is the
    optimum of the bounded space, not of the mechanism. A low bound of 0 is the physical one (no
    model key is negative)."""
    hit = []
    for variable, value in zip(space.variables, np.asarray(design, dtype=float).ravel()):
        width = variable.high - variable.low
        if width <= 0.0:
            continue
        for side, bound in (("low", variable.low), ("high", variable.high)):
            if (side == "low" and bound == 0.0) or (side == "high" and bound == PHYSICAL_HIGH.get(variable.target)):
                continue
            if abs(value - bound) <= ON_BOUND * width:
                unit = "" if variable.unit in ("-", "") else f" {variable.unit}"
                hit.append(f"{variable.name} {side} ({bound:g}{unit})")
    return hit


@dataclass(frozen=True)
class CodesignProblem:
    """The space (model keys only), the control task of the model's nominal design, and the method."""

    space: DesignSpace
    base: ControlTask
    method: str
    settings: CodesignConfig = field(repr=False, compare=False)  # the method's codesign section

    @classmethod
    def from_config(cls, cfg) -> "CodesignProblem":
        """From a validated ``schema.PogoConfig`` with ``task=control`` and a codesign method."""
        return cls(DesignSpace.from_config(cfg.space), ControlTask.from_config(cfg), cfg.codesign.name,
                   cfg.codesign)

    @property
    def kind(self) -> TaskKind:
        """Concurrent design's registry entry."""
        return TASKS["codesign"]

    @property
    def identity(self) -> dict:
        """The control task's identity (model, control) with the space it designs over."""
        return {**self.base.identity, "space": self.truth_identity["space"]}

    @property
    def reward(self) -> Reward:
        """The control task's reward, on every design."""
        return self.base.reward

    def evaluate(self, batch) -> Outcomes:
        """Outcomes of (design, command sequence) pairs: each design (d values in the variables'
        units) with its commands (m/s^2 per period) on the control task, one row per pair."""
        rows = [self.task(design).evaluate(commands).values[0] for design, commands in batch]
        return Outcomes(np.array(rows).reshape(len(rows), -1))

    @property
    def dim(self) -> int:
        return self.space.dim

    @property
    def names(self) -> tuple[str, ...]:
        return self.space.names

    @property
    def budget(self) -> int:
        """Simulated env steps per seed."""
        return int(self.settings.steps)

    @property
    def episode_steps(self) -> int:
        """Control periods of one full episode."""
        return self.base.steps

    def design(self, unit) -> np.ndarray:
        """The design (d,) in the variables' units of a normalised point (clipped to [-1, 1])."""
        return self.space.to_design(unit)

    def unit(self, design) -> np.ndarray:
        """The normalised point (d,) of a design."""
        return np.asarray(self.space.to_action(np.asarray(design, dtype=float).reshape(self.dim)), dtype=float)

    def task(self, design) -> ControlTask:
        """The control task on ``design`` (d values in the variables' units)."""
        values = np.asarray(design, dtype=np.float64).reshape(self.dim)
        return self.base.with_model(**{v.key: float(x) for v, x in zip(self.space.variables, values)})

    def bounds_hit(self, design) -> list[str]:
        """The space bounds a design sits on, each named after its variable (:func:`bounds_hit`)."""
        return bounds_hit(self.space, design)

    # -- the joint optimum's identity ----------------------------------------

    @property
    def truth_identity(self) -> dict:
        """What the joint optimum depends on: the space, the model without the designed keys, and
        the control settings an evaluation rollout reads (not the method, not the learner)."""
        model = {k: v for k, v in self.base.identity["model"].items()
                 if k not in {variable.key for variable in self.space.variables}}
        control = self.base.truth_identity["control"]
        space = {"name": self.space.name, "variables": [
            {"name": v.name, "target": v.target, "low": v.low, "high": v.high} for v in self.space.variables]}
        return {"task": "codesign", "space": space, "model": model, "control": control}

    @property
    def config_hash(self) -> str:
        return identity_hash(self.truth_identity)
