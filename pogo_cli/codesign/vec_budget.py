"""The co-design budget over N envs stepped by one kernel call (control.n_envs > 1).

:class:`BudgetedVecEnv` is :class:`pogo_cli.codesign.budget.BudgetedEnv` for a
:class:`~pogo_cli.tasks.control.vec_env.ControlVecEnv`: every vector step spends N env steps
from the ledger, and every episode that ends (or is cut by a design switch or the budget's end)
is recorded with the design it ran on. Each env has its own design: a method that draws one per
episode (the distribution) sets ``draw``, called as each env starts an episode, before the
episode's first step; a method with one design for all (alternating, nested) sets
:attr:`design`.

With one env the methods keep :class:`~pogo_cli.codesign.budget.BudgetedEnv` (SB3 wraps it as
before, every stored experiment's results unchanged). The config's rules make every training
chunk a multiple of N, so the ledger ends exactly at the budget (pogo_cli.codesign.config).
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from pogo_cli.codesign.budget import StepLedger


class BudgetedVecEnv(VecEnvWrapper):
    """``venv`` (a ControlVecEnv) spending from ``ledger``, each env on ``design`` until a method
    sets another (:attr:`design`, or ``draw(i) -> (design, task, unit)`` per episode)."""

    def __init__(self, venv, ledger: StepLedger, design):
        super().__init__(venv)
        self.ledger = ledger
        design = np.asarray(design, dtype=float)
        self._designs = [design] * venv.num_envs  # the design of each env's episode in flight
        self.draw = None  # a method's hook: env i's next episode's (design, task, unit)
        self.on_episode = None  # a method's hook, called with (env, final info) of each finished episode
        self._ended: list = [None] * venv.num_envs  # the design of the episode each env just finished
        venv.next_task = self._next_task

    @property
    def design(self):
        return self._designs[0]

    @design.setter
    def design(self, value) -> None:
        """One design for every env from their next episode on (the method also sets the tasks)."""
        value = np.asarray(value, dtype=float)
        self._designs = [value] * self.num_envs

    def _next_task(self, i: int):
        self._ended[i] = self._designs[i]
        if self.draw is None:
            return None
        design, task, unit = self.draw(i)
        self._designs[i] = np.asarray(design, dtype=float)
        return task, unit

    def step_wait(self):
        self.ledger.spend(self.num_envs)
        observations, rewards, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones).tolist():
            # The env started its next episode inside step_wait: the finished one's design is kept.
            self.ledger.record(self._ended[i], infos[i], "train")
            if self.on_episode is not None:
                self.on_episode(i, infos[i])
        return observations, rewards, dones, infos

    def flush(self) -> None:
        """Record every env's episode in flight (cut short)."""
        for i, partial in enumerate(self.venv.partial_episodes()):
            if partial is not None:
                self.ledger.record(self._designs[i], partial, "train")
        self.venv.end_episodes()

    def reset(self):
        self.flush()
        return self.venv.reset()
