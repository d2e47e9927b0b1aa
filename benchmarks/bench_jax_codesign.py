"""The co-design methods on the JAX path against SB3's, env steps per second of whole seeds.

Baseline, measured in this run: each method with SB3's PPO (``agent.backend=sb3``; on 10 envs
per kernel call where the method allows it, ``control.n_envs=10 agent.n_steps=100``, else one
env), one seed at a time as a worker trains it. Against it: the same method and settings with
``agent.backend=jax`` on each agent.physics (the numba core through XLA's FFI, the default, and
the XLA mirror), SEEDS seeds vmapped in one call, timed twice in this process: the first
call compiles (or loads pogo's compilation cache), the second is what each later batch of the
same shapes costs. Every figure counts all the seeds' env steps, design evaluations included.
"""

from __future__ import annotations

import time

#: Env steps per seed of each measurement, and seeds of a JAX batch.
STEPS = 20000
SEEDS = 10
METHODS = ("alternating", "distribution", "nested", "as-action")


def _settings(method: str) -> list[str]:
    settings = ["task=control", f"codesign={method}", f"codesign.steps={STEPS}", "agent=ppo"]
    if method != "as-action":  # its design step is an env of its own
        settings += ["control.n_envs=10", "agent.n_steps=100"]
    return settings


def run() -> dict:
    import torch

    from pogo_cli.codesign.trainer import train_seeds
    from pogo_cli.experiments.spec import build_run_spec
    from pogo_cli.physics import jit

    jit.compile_kernels()
    torch.set_num_threads(1)
    results = {}
    for method in METHODS:
        sb3 = build_run_spec(_settings(method))
        start = time.perf_counter()
        train_seeds(sb3, sb3.seeds[:1])
        sb3_rate = STEPS / (time.perf_counter() - start)
        results[f"{method}_sb3_steps_per_s"] = sb3_rate
        print(f"{method:12s} SB3 (baseline) {sb3_rate:7.0f} steps/s one seed")
        for physics in ("numba", "jax"):
            spec = build_run_spec([*_settings(method), "agent.backend=jax", f"agent.physics={physics}"])
            seeds = spec.seeds[:SEEDS]
            walls = []
            for _ in range(2):
                start = time.perf_counter()
                train_seeds(spec, seeds)
                walls.append(time.perf_counter() - start)
            first, warm = (SEEDS * STEPS / wall for wall in walls)
            print(f"{'':12s} JAX on {physics:5s} physics, {SEEDS} seeds vmapped: {first:7.0f} steps/s with the "
                  f"compile ({walls[0]:.0f} s), {warm:7.0f} warm ({walls[1]:.0f} s): {warm / sb3_rate:.2f}x")
            results[f"{method}_jax_{physics}_first_steps_per_s"] = first
            results[f"{method}_jax_{physics}_steps_per_s"] = warm
            results[f"{method}_jax_{physics}_ratio"] = warm / sb3_rate
    return results


if __name__ == "__main__":
    run()
