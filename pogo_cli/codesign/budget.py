"""The equal budget of the co-design methods: every simulated env step is counted, once.

A :class:`StepLedger` is a seed's account: training steps (every ``step`` of
the env a learner trains on, a design-choosing step included) and the steps
of every design-evaluation rollout are spent from it, and each episode
(finished, or cut by the budget or a design change) is recorded with the
design it ran on. Spending past the budget raises: no method can overrun it.
The final measurement (the final controller on the final design, the number
the report judges) is not a learning step and is not spent.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from pogo_cli.physics.outcomes import NAMES

#: Phase codes stored per episode (``episode``, ``phase``): what the steps were spent on.
PHASES = {"train": 0, "evaluation": 1}


class BudgetExceeded(RuntimeError):
    """A method tried to simulate more env steps than its budget (a bug in the method)."""


class StepLedger:
    """Env steps spent of ``budget``, and every episode they made (its design (d,), outcomes,
    return, steps, phase).

    ``apart``: phases whose steps are recorded beside the budget rather than spent from it
    (``codesign.designer_budget=apart``: the authors' schedule, where the design learner's
    rollouts do not come out of the controller's steps); they are counted in :attr:`beside`.
    """

    def __init__(self, budget: int, dim: int, apart: tuple[str, ...] = ()):
        self.budget = int(budget)
        self.dim = int(dim)
        self.apart = frozenset(apart)
        self.spent = 0
        #: Env steps of the ``apart`` phases: simulated, recorded, not spent from the budget.
        self.beside = 0
        self._designs: list[np.ndarray] = []
        self._outcomes: list[np.ndarray] = []
        self._returns: list[float] = []
        self._steps: list[int] = []
        self._phases: list[int] = []
        self._ends: list[int] = []
        self._currents: list[np.ndarray] = []
        #: The method's current design estimate (d,), read at each record (what its figure plots).
        self.current = None

    @property
    def remaining(self) -> int:
        return self.budget - self.spent

    def spend(self, steps: int = 1, phase: str = "train") -> None:
        if steps < 0:
            raise ValueError("steps must be >= 0")
        if phase in self.apart:
            self.beside += steps
            return
        if self.spent + steps > self.budget:
            raise BudgetExceeded(f"{self.spent + steps} env steps of a budget of {self.budget}")
        self.spent += steps

    def record(self, design, info: dict, phase: str) -> None:
        """One episode: ``info`` as ControlEnv's final one (outcomes, episode_return, episode_steps)."""
        self._designs.append(np.asarray(design, dtype=float).reshape(self.dim).copy())
        self._outcomes.append(np.array([info["outcomes"][name] for name in NAMES], dtype=float))
        self._returns.append(float(info["episode_return"]))
        self._steps.append(int(info["episode_steps"]))
        self._phases.append(PHASES[phase])
        self._ends.append(self.spent)
        current = design if self.current is None else self.current()
        self._currents.append(np.asarray(current, dtype=float).reshape(self.dim).copy())

    @property
    def episodes(self) -> int:
        return len(self._returns)

    def arrays(self) -> dict[str, np.ndarray]:
        """designs (n, d), outcomes (n, len(NAMES)), returns, steps, phases and ends (the ledger's
        count of spent steps when each episode was recorded)."""
        n = self.episodes
        return {"designs": np.array(self._designs, dtype=float).reshape(n, self.dim),
                "outcomes": np.array(self._outcomes, dtype=float).reshape(n, len(NAMES)),
                "returns": np.array(self._returns, dtype=float), "steps": np.array(self._steps, dtype=float),
                "phases": np.array(self._phases, dtype=float), "ends": np.array(self._ends, dtype=float),
                "currents": np.array(self._currents, dtype=float).reshape(n, self.dim)}


class BudgetedEnv(gym.Wrapper):
    """A training env whose every ``step`` is spent from the ledger and whose episodes are
    recorded with ``design`` (set by the method); ``reset`` first records an episode the
    method cut short (a design change, the budget's end)."""

    def __init__(self, env, ledger: StepLedger, design):
        super().__init__(env)
        self.ledger = ledger
        self.design = np.asarray(design, dtype=float)
        self.on_reset = None  # a method's hook, called before each reset (e.g. to draw a design)
        self.on_episode = None  # a method's hook, called with each finished episode's final info

    def _design(self):
        # An env that chooses its own design (as-action) says which; else the method set it.
        chosen = getattr(self.env.unwrapped, "current_design", None)
        return self.design if chosen is None else chosen

    def step(self, action):
        self.ledger.spend(1)
        observation, reward, terminated, truncated, info = self.env.step(action)
        if terminated or truncated:
            self.ledger.record(self._design(), info, "train")
            if self.on_episode is not None:
                self.on_episode(info)
        return observation, reward, terminated, truncated, info

    def flush(self) -> None:
        """Record the episode in flight (cut short), if any."""
        env = self.env.unwrapped
        partial = env.partial_episode()
        if partial is not None:
            self.ledger.record(self._design(), partial, "train")
            env.end_episode()  # recorded: a later flush must not record it again

    def reset(self, **kwargs):
        self.flush()
        if self.on_reset is not None:
            self.on_reset()
        return self.env.reset(**kwargs)


def rollout(predict, env, ledger: StepLedger | None, design, *, phase: str = "evaluation") -> dict:
    """One deterministic episode of ``predict`` (observation -> action) on ``env`` from its evaluation
    start: the final ``info`` plus ``commands`` (m/s^2). With a ledger, its steps are spent (it must
    hold a whole episode) and the episode recorded."""
    steps = env.unwrapped.max_episode_steps
    if ledger is not None and phase not in ledger.apart and ledger.remaining < steps:
        raise BudgetExceeded(f"a {steps}-step evaluation with {ledger.remaining} env steps left")
    observation, _ = env.reset(seed=0)
    commands = []
    while True:
        observation, _, terminated, truncated, info = env.step(predict(observation))
        if "command" in info:
            commands.append(info["command"])
        if terminated or truncated:
            break
    if ledger is not None:
        ledger.spend(info["episode_steps"], phase)
        ledger.record(getattr(env.unwrapped, "current_design", None) if design is None else design, info, phase)
    return {**info, "commands": np.array(commands, dtype=float)}


def stop_at(ledger: StepLedger, limit: int):
    """An SB3 callback that ends ``learn`` once the ledger has spent ``limit`` steps (on-policy
    learners collect whole rollouts otherwise)."""
    # SB3 (and torch, 2 s) only for an on-policy learner's callback: the ledger and envs here
    # are used without it (tests, benchmarks).
    from stable_baselines3.common.callbacks import BaseCallback

    class StopAtSteps(BaseCallback):
        def _on_step(self) -> bool:
            return ledger.spent < limit

    return StopAtSteps()
