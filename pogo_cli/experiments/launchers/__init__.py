"""Launchers: "train these seeds, yield their results as they finish" (docs/architecture.md).

``local`` runs seeds on loky worker processes of this machine, ``dask`` as
futures on a Dask distributed cluster. Both yield SeedResults (or, for a
seed whose task a launcher gave up on, a SeedFailure) to the parent process,
which stays the only database writer.
"""

from __future__ import annotations

import importlib
from typing import Iterable, Iterator

from pogo_cli.tasks import trainer

LAUNCHERS = {"local": "pogo_cli.experiments.launchers.local", "dask": "pogo_cli.experiments.launchers.dask"}


def train_seed(spec, seed: int):
    """Train one seed of ``spec`` on this process (a worker's job): its task kind names the module
    that trains it (pogo_cli.tasks.TASKS). Never touches the database."""
    return trainer(spec.kind).train_seed(spec, seed)


def seed_batches(spec, seeds: Iterable[int]) -> list[tuple[int, ...]]:
    """The jobs ``seeds`` train in: a trainer that trains many seeds in one process (PPO on JAX,
    vmapped) says how it groups them (``seed_batches``); otherwise one seed a job."""
    grouping = getattr(trainer(spec.kind), "seed_batches", None)
    seeds = list(seeds)
    return grouping(spec, seeds) if grouping is not None else [(seed,) for seed in seeds]


def train_batch(spec, seeds) -> list:
    """Train one job of :func:`seed_batches` on this process; SeedResults in the order of ``seeds``.
    Each is stored on its own by the parent, so a batch resumes seed by seed."""
    module = trainer(spec.kind)
    batch = getattr(module, "train_seeds", None)
    if batch is not None:
        return batch(spec, seeds)
    return [module.train_seed(spec, seed) for seed in seeds]


def run_seeds(spec, seeds: Iterable[int]) -> Iterator:
    """Train ``seeds`` of ``spec`` with its launcher; yields SeedResult / SeedFailure as they finish."""
    return importlib.import_module(LAUNCHERS[spec.launcher.name]).run_seeds(spec, seeds)


def preflight(specs) -> None:
    """Check, before anything is created, that each launcher of ``specs`` can run them.

    ``dask``: its scheduler answers within ``launcher.connect_timeout_s`` (a
    one-line RuntimeFault if not). ``local`` needs nothing.
    """
    for name in sorted({spec.launcher.name for spec in specs}):
        check = getattr(importlib.import_module(LAUNCHERS[name]), "preflight", None)
        if check is not None:
            check([spec for spec in specs if spec.launcher.name == name])
