"""RunSpec: everything one experiment needs, validated and frozen (no Hydra, no torch)."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from pogo_cli.design import DesignSpace
from pogo_cli.physics.command import CommandParams
from pogo_cli.physics.params import ModelParams
from pogo_cli.rewards import Reward

OBSERVATIONS = ("sums", "series")

#: Keys that do not change what a seed computes, so they are not part of an
#: experiment's identity: rerunning with more seeds or workers resumes it.
NON_IDENTITY_KEYS = (("n_jobs",), ("seeds", "count"))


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


@dataclass(frozen=True)
class RunSpec:
    """A validated experiment: what to train (identity) and how (n_jobs, seed count)."""

    name: str
    space: DesignSpace
    reward: Reward
    agent_name: str
    agent: Any  # the agent's frozen settings dataclass, e.g. agents.td3.TD3Settings
    model: ModelParams
    command: CommandParams
    observation: str
    episodes: int
    seed_base: int
    seed_count: int
    n_jobs: int
    config_json: str = field(repr=False)  # the resolved config, canonical JSON

    @property
    def config(self) -> dict[str, Any]:
        return json.loads(self.config_json)

    @cached_property
    def identity(self) -> dict[str, Any]:
        """The resolved config without the keys that do not change results."""
        config = self.config
        for path in NON_IDENTITY_KEYS:
            node = config
            for key in path[:-1]:
                node = node.get(key, {})
            node.pop(path[-1], None)
        return config

    @cached_property
    def config_hash(self) -> str:
        """sha256 of the identity config (canonical JSON)."""
        text = json.dumps(self.identity, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    @cached_property
    def seeds(self) -> tuple[int, ...]:
        return trial_seeds(self.seed_base, self.seed_count)
