"""Learners behind one signature: ``train_seed(spec, seed) -> SeedResult``.

Each agent module provides ``Settings.from_mapping(values, episodes)`` (validated,
frozen, no heavy imports) and ``train_seed``. Agent-specific code stays in its module.
"""

from __future__ import annotations

import importlib
from typing import Any, Mapping

from pogo_cli.errors import UsageError

AGENTS = {"td3": "pogo_cli.agents.td3"}


def _module(name: str):
    return importlib.import_module(AGENTS[name])


def agent_settings(values: Mapping[str, Any], episodes: int) -> tuple[str, Any]:
    """(agent name, its validated settings) from the ``agent`` config group."""
    name = values.get("name")
    if name not in AGENTS:
        raise UsageError(f"agent.name: unknown agent {name!r} (valid: {', '.join(AGENTS)})")
    rest = {k: v for k, v in values.items() if k != "name"}
    return name, _module(name).Settings.from_mapping(rest, episodes=episodes)


def train_seed(spec, seed: int):
    """Train one seed of ``spec`` with its agent; returns a SeedResult (never touches the DB)."""
    return _module(spec.agent_name).train_seed(spec, seed)
