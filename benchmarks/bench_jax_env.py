"""The JAX control env: env steps per second, jitted and vmapped, beside numba's env.

On each agent.physics: the numba core called through XLA's FFI (physics.jax_numba) and its XLA
mirror (physics.jax_rollout). The JAX step (one 10 ms control period of control=pogo) is jitted with a
lax.scan over STEPS_PER_CALL periods, vmapped over 1,024 and 16,384 envs
driven by random commands (uniform in [-A, A], drawn inside the jitted call,
as a PureJaxRL rollout does); the compile time is reported apart. Baseline,
measured in the same run: the numba rollout core's single-env period step
(physics.rollout.advance_period, the kernel ControlEnv.step runs).
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks.timing import best_of

#: Batch sizes (envs) of the vmapped rows.
BATCHES = (1024, 16384)
#: agent.physics values measured, and how a row names each.
PHYSICS = {"numba": "the numba core (FFI)", "jax": "the XLA mirror"}
#: Periods per jitted call: a rollout's length in a PureJaxRL-style learner.
STEPS_PER_CALL = 20


def _numba_steps_per_s(task) -> float:
    """Periods per second of the numba core's single-env step over whole episodes of random commands."""
    from pogo_cli.physics import rollout as core

    params = np.asarray(task.rollout_params)
    rng = np.random.default_rng(0)
    commands = rng.uniform(-1.0, 1.0, (5, task.steps)) * task.accel_max
    state = np.empty(core.STATE_SIZE)
    segs = core.segment_buffers(task.steps)
    window = np.empty((2, task.samples_per_step + 1))
    row = np.empty(10)

    def episodes():
        for sequence in commands:
            core.start_episode(state, params, float(task.settings.actuator_start), task.steps, 0)
            for command in sequence:
                core.advance_period(state, params, segs, command, window, row)

    episodes()
    return commands.size / best_of(episodes, 3)


def _jax_steps_per_s(task, n: int, physics: str = "jax") -> tuple[float, float]:
    """(steps per second, compile and first call s) of the JAX env jitted and vmapped over ``n``
    envs, on agent.physics ``physics`` (the XLA mirror, or the numba core through XLA's FFI)."""
    import jax
    import jax.numpy as jnp

    from pogo_cli.tasks.control.jax_env import physics_module

    jax_rollout = physics_module(physics)

    params = jnp.asarray(task.rollout_params)

    def period(states, key):
        commands = jax.random.uniform(key, (n,), jnp.float64, -1.0, 1.0) * task.accel_max
        states, rewards, _ = jax.vmap(jax_rollout.step, in_axes=(0, None, 0))(states, params, commands)
        return states, rewards.sum()

    def rollout(states, key):
        # A PureJaxRL env resets its finished lanes; here the horizon (100 periods) outlasts the calls.
        return jax.lax.scan(period, states, jax.random.split(key, STEPS_PER_CALL))

    start = float(task.settings.actuator_start)
    states = jax.vmap(lambda _: jax_rollout.reset(params, start, task.steps))(jnp.arange(n))
    compiled = jax.jit(rollout)
    began = time.perf_counter()
    states, rewards = compiled(states, jax.random.PRNGKey(0))
    jax.block_until_ready(rewards)
    compile_s = time.perf_counter() - began
    keys = iter(jax.random.split(jax.random.PRNGKey(1), 3))
    # Each timed call runs periods 20-39 of the 100 from the same states (no reset inside).
    seconds = best_of(lambda: jax.block_until_ready(compiled(states, next(keys))), 3)
    return n * STEPS_PER_CALL / seconds, compile_s


def run() -> dict:
    from pogo_cli.config.loader import load
    from pogo_cli.physics import jit
    from pogo_cli.tasks.control.task import ControlTask

    jit.compile_kernels()
    task = ControlTask.from_config(load(["task=control"]))
    numba_rate = _numba_steps_per_s(task)
    print(f"numba core, one env (baseline):          {numba_rate:12,.0f} steps/s")
    results = {"numba_steps_per_s": numba_rate}
    for physics in PHYSICS:
        for n in BATCHES:
            rate, compile_s = _jax_steps_per_s(task, n, physics)
            print(f"JAX env on {PHYSICS[physics]:<18}, vmap over {n:6d} envs: {rate:12,.0f} steps/s "
                  f"({rate / numba_rate:.2f}x numba's one env; compile and first call {compile_s:.1f} s)")
            results[f"jax_{physics}_{n}_steps_per_s"] = rate
            results[f"jax_{physics}_{n}_compile_s"] = compile_s
    return results


if __name__ == "__main__":
    run()
