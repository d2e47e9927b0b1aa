"""Named rewards: functions of a simulation's outcomes (pogo_cli.physics.outcomes).

Built from the validated ``reward`` config (pogo_cli.core.reward_config); no validation here.
A reward of one outcome, maximised or minimised, or of several (a Pareto
front), is only a preset in ``conf/reward/``; a reward with a formula of its
own (like ``target``) is a branch in :meth:`Reward._score` and a model in
``core.reward_config.RewardConfig``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

REWARDS = ("height", "target", "efficiency")

#: When a reward is paid: once, on the episode's outcomes, or at every control period.
TERMINAL = "terminal"
PER_STEP = "per-step"


@dataclass(frozen=True)
class RewardName:
    """One name of pogo's reward vocabulary: when it is paid, its unit (of one episode's return),
    the config key that takes it, and what it is. One name means one thing, in every task."""

    name: str
    timing: str  # TERMINAL or PER_STEP
    unit: str
    keys: tuple[str, ...]  # ``reward`` (the design task's section) and/or ``control.reward``
    meaning: str


#: Every reward name pogo accepts. The design task's ``height`` is the max height; the control
#: task's rod height at every period's end is ``step_height`` (0.7 to 0.9 called it ``height``:
#: that spelling is still accepted, :data:`CONTROL_ALIASES`).
VOCABULARY: dict[str, RewardName] = {r.name: r for r in (
    RewardName("height", TERMINAL, "m", ("reward",), "R1, the max height"),
    RewardName("target", TERMINAL, "-", ("reward",), "R2 = 1 / (|R1 - x_s| / x_s + 1), a target height x_s"),
    RewardName("efficiency", TERMINAL, "m/J", ("reward", "control.reward"),
               "the max height per joule of actuator energy (0 for none spent)"),
    RewardName("max_height", TERMINAL, "m", ("control.reward",), "the max height, paid at the last period"),
    RewardName("step_height", PER_STEP, "m summed over periods", ("control.reward",),
               "the rod height at every period's end (a sum of heights, not a height)"),
    RewardName("apex", TERMINAL, "m", ("control.reward",),
               "the max height, or the ballistic apex of the flight the episode ends in"),
)}
#: The control task's rewards (``control.reward``), in the rollout kernel's code order.
CONTROL_REWARDS = ("max_height", "step_height", "efficiency", "apex")
#: Old spellings of ``control.reward``, read as today's name.
CONTROL_ALIASES = {"height": "step_height"}
#: The spelling an identity (an experiment's hash, a trajectory optimum's hash, a default
#: experiment name) keeps: the one every stored experiment was hashed with, so they resume.
IDENTITY_SPELLING = {"step_height": "height"}


def control_reward_unit(name: str) -> str:
    """The unit of a control reward's episode return (and so of its regret)."""
    return VOCABULARY[name].unit


def identity_spelling(name: str) -> str:
    """The spelling of reward ``name`` inside identities (see :data:`IDENTITY_SPELLING`)."""
    return IDENTITY_SPELLING.get(name, name)


@dataclass(frozen=True)
class Objective:
    """One objective of a multi-objective reward: an outcome (its unit), its direction, and the
    coordinate of the hypervolume's reference point on it (a worst acceptable value)."""

    name: str
    outcome: str
    direction: str  # "maximize" or "minimize"
    reference: float


@dataclass(frozen=True)
class Reward:
    """``height``: R1, the max height in m. ``target``: R2 = 1 / (|R1 - x_s| / x_s + 1), x_s in m.
    ``efficiency``: the max height per joule of actuator energy, m/J. A multi-objective reward
    (``objectives`` given, e.g. ``height-energy``) has no single value: each design has one
    value per objective, and learners look for the Pareto front."""

    name: str
    target_height: float | None = None
    objectives: tuple[Objective, ...] = ()
    outcome: str | None = None  # one outcome as the reward (``direction``: maximised or minimised)
    direction: str = "maximize"

    @classmethod
    def from_config(cls, reward) -> "Reward":
        """From a validated ``schema`` reward section."""
        objectives = tuple(Objective(o.name, o.outcome, o.direction, float(o.reference))
                           for o in getattr(reward, "objectives", ()))
        return cls(reward.name, getattr(reward, "target_height", None), objectives,
                   getattr(reward, "outcome", None), getattr(reward, "direction", "maximize"))

    @property
    def multi_objective(self) -> bool:
        return bool(self.objectives)

    @property
    def directions(self) -> tuple[str, ...]:
        """Optuna's study directions: one per objective (``maximize`` for a single reward)."""
        return tuple(o.direction for o in self.objectives) or ("maximize",)

    @property
    def objective_names(self) -> tuple[str, ...]:
        """Names of the stored objectives (``reward`` for a single reward)."""
        return tuple(o.name for o in self.objectives) or ("reward",)

    #: Outcomes each reward reads.
    @property
    def outcomes(self) -> tuple[str, ...]:
        if self.objectives:
            return tuple(o.outcome for o in self.objectives)
        if self.outcome is not None:
            return (self.outcome,)
        return ("max_height", "energy") if self.name == "efficiency" else ("max_height",)

    def objective_values(self, outcomes) -> np.ndarray:
        """(n, m) values of the objectives for every row of ``outcomes`` (their outcomes' units);
        a single reward is one column, its value."""
        if not self.objectives:
            return self.of(outcomes)[:, None]
        return np.column_stack([np.asarray(outcomes[o.outcome], dtype=np.float64) for o in self.objectives])

    def of(self, outcomes) -> np.ndarray:
        """The reward of every row of ``outcomes`` (an Outcomes, or a mapping of name -> array)."""
        self._require_single()
        if self.outcome is not None:
            return self._signed(np.asarray(outcomes[self.outcome], dtype=np.float64))
        height = np.asarray(outcomes["max_height"], dtype=np.float64)
        energy = np.asarray(outcomes["energy"], dtype=np.float64) if self.name == "efficiency" else None
        return np.asarray(self._score(height, energy), dtype=np.float64)

    def value(self, outcomes) -> float:
        """The reward of one design's outcomes (a mapping of name -> value); the same bits as
        :meth:`of`. NaN for a multi-objective reward, which has no single value."""
        if self.objectives:
            return float("nan")
        if self.outcome is not None:
            return float(self._signed(float(outcomes[self.outcome])))
        energy = float(outcomes["energy"]) if self.name == "efficiency" else None
        return float(self._score(float(outcomes["max_height"]), energy))

    def _signed(self, value):
        # Every learner maximises: a minimised outcome's reward is its negative.
        return value + 0.0 if self.direction == "maximize" else -value

    def _require_single(self) -> None:
        if self.objectives:
            raise ValueError(f"reward {self.name} has {len(self.objectives)} objectives "
                             f"({', '.join(self.objective_names)}), not one value")

    def _score(self, height, energy):
        # One formula for a float (an env step, where numpy's overhead would
        # show) and for arrays (a batch): the same IEEE operations either way.
        if self.name == "height":
            return height + 0.0
        if self.name == "target":
            x_s = self.target_height
            return 1.0 / (abs(height - x_s) / x_s + 1.0)
        if self.name == "efficiency":
            # A command that spends no energy lifts nothing: its efficiency is 0, not 0/0.
            if isinstance(height, float):
                return height / energy if energy > 0.0 else 0.0
            return np.divide(height, energy, out=np.zeros_like(height), where=energy > 0.0)
        raise ValueError(f"unknown reward {self.name!r}")

    def __call__(self, height: float) -> float:
        """The reward of a max height (m), for the rewards that read only the height."""
        if self.outcomes != ("max_height",):
            raise ValueError(f"reward {self.name} needs {', '.join(self.outcomes)}, not only the height")
        return self.value({"max_height": height})
