"""The hyperparameter search space of each tunable learner (`pogo tune`), registered here beside the
learners: rl-baselines3-zoo's spaces (``hyperparams_opt.py``), narrowed to values pogo's validation
accepts (a PPO minibatch divides every rollout). Pure data: Optuna is imported by the tuner,
``pogo_cli.experiments.tune``, which hands each :class:`Param` its trial.
"""

from __future__ import annotations

import json
from dataclasses import dataclass


@dataclass(frozen=True)
class Param:
    """One searched setting: ``key`` (dotted, ``agent.learning_rate``) and its distribution:
    ``choice`` (categorical: ``choices``), ``float`` (``low``..``high``, ``log`` scale) or ``int``
    (``low``..``high`` inclusive)."""

    key: str
    kind: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    choices: tuple = ()

    def suggest(self, trial):
        if self.kind == "choice":
            return trial.suggest_categorical(self.key, list(self.choices))
        if self.kind == "int":
            return trial.suggest_int(self.key, int(self.low), int(self.high), log=self.log)
        return trial.suggest_float(self.key, float(self.low), float(self.high), log=self.log)

    def holds(self, value) -> bool:
        """Whether ``value`` is one this distribution can propose (a default to enqueue)."""
        if self.kind == "choice":
            return value in self.choices
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        return self.low <= value <= self.high and (self.kind == "float" or float(value).is_integer())

    def describe(self) -> str:
        if self.kind == "choice":
            return f"choice({', '.join(json.dumps(c) for c in self.choices)})"
        body = f"{'range' if self.kind == 'int' else 'interval'}({self.low:g}, {self.high:g})"
        return f"tag(log, {body})" if self.log else body


def _choice(key: str, *values) -> Param:
    return Param(f"agent.{key}", "choice", choices=tuple(values))


def _float(key: str, low: float, high: float, log: bool = False) -> Param:
    return Param(f"agent.{key}", "float", low, high, log)


def _int(key: str, low: int, high: int) -> Param:
    return Param(f"agent.{key}", "int", low, high)


_GAMMAS = (0.9, 0.95, 0.98, 0.99, 0.995, 0.999)
#: Each tunable learner's search space (rl-zoo's, narrowed): a learner not listed takes --param only.
SEARCH_SPACES: dict[str, tuple[Param, ...]] = {
    "ppo": (_float("learning_rate", 1e-5, 3e-3, log=True), _choice("n_steps", 250, 500, 1000, 2000),
            _choice("batch_size", 50, 125, 250), _int("n_epochs", 3, 20), _choice("gamma", *_GAMMAS),
            _choice("gae_lambda", 0.9, 0.95, 0.98, 1.0), _choice("clip_range", 0.1, 0.2, 0.3),
            _float("ent_coef", 1e-8, 1e-2, log=True)),
    "sac": (_float("learning_rate", 1e-5, 3e-3, log=True), _choice("batch_size", 64, 128, 256, 512),
            _choice("tau", 0.005, 0.01, 0.02), _choice("gamma", *_GAMMAS),
            _choice("learning_starts", 100, 500, 1000)),
    "td3": (_float("learning_rate", 1e-5, 1e-2, log=True), _choice("batch_size", 32, 64, 100, 256),
            _choice("tau", 0.005, 0.01, 0.02), _choice("gamma", *_GAMMAS), _int("policy_delay", 1, 4),
            _float("target_policy_noise", 0.05, 0.5)),
}
