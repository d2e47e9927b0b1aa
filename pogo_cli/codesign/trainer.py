"""How the co-design task's seeds train (pogo_cli.tasks.TASKS names this module its trainer):
with SB3's controllers one seed a job (pogo_cli.codesign.methods), with agent.backend=jax all
the seeds of a call in one vmapped batch (pogo_cli.codesign.jax_methods, the function the
method's registry entry names). Neither imports the other's learner: torch and SB3 load only
for an SB3 seed, JAX only for a JAX batch, each in the worker that trains it."""

from __future__ import annotations

from pogo_cli.codesign import CODESIGN_METHODS
from pogo_cli.core.results import SeedResult


def _jax(spec) -> bool:
    return getattr(spec.agent, "backend", None) == "jax"


def seed_batches(spec, seeds) -> list[tuple[int, ...]]:
    """The jobs ``seeds`` train in: all of them in one with agent.backend=jax, else one seed a job."""
    seeds = tuple(int(s) for s in seeds)
    if _jax(spec):
        return [seeds] if seeds else []
    return [(seed,) for seed in seeds]


def train_seeds(spec, seeds) -> list[SeedResult]:
    """Train a job of :func:`seed_batches`; SeedResults in the order of ``seeds``."""
    if _jax(spec):
        # JAX (seconds to import, more to compile) only in the worker that trains a JAX batch.
        import jax

        from pogo_cli.codesign import jax_methods
        from pogo_cli.learners.jax_control import on_physics_device

        with on_physics_device(jax, spec.agent.physics):
            return getattr(jax_methods, CODESIGN_METHODS[spec.task.method].jax)(spec, list(seeds))
    return [train_seed(spec, seed) for seed in seeds]


def train_seed(spec, seed: int) -> SeedResult:
    """One seed of ``spec``'s co-design method on its budget."""
    if _jax(spec):
        return train_seeds(spec, [seed])[0]
    # The SB3 methods (gymnasium, and torch inside a seed) only for an SB3 seed.
    from pogo_cli.codesign import methods

    return methods.train_seed(spec, seed)
