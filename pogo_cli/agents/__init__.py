"""Learners behind one signature: ``train_seed(spec, seed) -> SeedResult``.

Each agent's settings are validated by the config schema (pogo_cli.schema);
each agent module provides ``train_seed``. Agent-specific code stays in its module.
"""

from __future__ import annotations

import importlib

AGENTS = {"td3": "pogo_cli.agents.td3",
          **{name: "pogo_cli.agents.samplers"
             for name in ("random", "sobol", "grid", "cmaes", "tpe", "gp")}}


def train_seed(spec, seed: int):
    """Train one seed of ``spec`` with its agent; returns a SeedResult (never touches the DB)."""
    return importlib.import_module(AGENTS[spec.agent_name]).train_seed(spec, seed)


def check_learner(settings) -> None:
    """Build the learner of these (validated) agent settings once, without training, so that a
    setting its library refuses is a UsageError before any work starts.

    Optuna's samplers are constructed (cheap). TD3 is not: building SB3's model
    imports torch, and the schema's ranges and rules already cover its settings.
    """
    check = getattr(importlib.import_module(AGENTS[settings.name]), "check_settings", None)
    if check is not None:
        check(settings)
