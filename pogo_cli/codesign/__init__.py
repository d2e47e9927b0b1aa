"""Concurrent design: the mechanism and its controller learned together (``codesign=...``).

The problem (a space over model keys, the control task on each design) and its joint ground
truth are a task, ``pogo_cli.tasks.codesign``. Here are the methods that learn it, each
registered once in :data:`CODESIGN_METHODS`: ``budget``: the equal budget of simulated env
steps; ``methods``: alternating, distribution, nested, as-action. No SQL here; torch only
inside a seed.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CodesignMethod:
    """One concurrent-design method: its ``name`` (the ``codesign`` config's), the function of
    pogo_cli.codesign.methods that trains one seed of it (``train(spec, seed, ledger) -> (design,
    predict, info)``), whether its final design is the policy's own first action
    (``policy_designs``: the design is not handed to the final rollout, the policy picks it), and
    whether its controller can train on N envs per kernel call (``vectorised``, control.n_envs), and
    the function of pogo_cli.codesign.jax_methods that trains a batch of its seeds with JAX PPO
    controllers (``jax``: agent=ppo agent.backend=jax; None where the method has no JAX path yet)."""

    name: str
    train: str
    policy_designs: bool = False
    vectorised: bool = True
    jax: str | None = None


CODESIGN_METHODS: dict[str, CodesignMethod] = {method.name: method for method in (
    CodesignMethod("alternating", "train_alternating", jax="train_alternating"),
    CodesignMethod("distribution", "train_distribution", jax="train_distribution"),
    CodesignMethod("nested", "train_nested", jax="train_nested"),
    CodesignMethod("as-action", "train_as_action", policy_designs=True, vectorised=False, jax="train_as_action"),
)}
METHOD_NAMES = tuple(CODESIGN_METHODS)
