"""Learning at scale: env steps per second of each backend, and PPO end to end (issue 27).

Measured side by side in one run, on the control task (control=pogo, 100-step episodes):

* env steps per second without a learner, random actions in [-1, 1]: SB3's single env
  (ControlEnv in a DummyVecEnv, as SB3 wraps it), ControlVecEnv with N = 1, 16, 64, 256
  (one kernel call a step), and the JAX env jitted and vmapped over 1,024 and 16,384 envs
  (benchmarks.bench_jax_env);
* PPO end to end (learning included) with the same settings (agent=ppo's: 1,000 steps an
  update, minibatches of 100, 10 epochs): SB3 on one env, SB3 on ControlVecEnv (10 envs of 100
  steps each an update: SB3's n_steps counts per env), and JAX with 10 seeds of one env each
  vmapped in one process (its first call, compiles included, reported apart).

The ratio column is against SB3's single env, measured in the same run.
"""

from __future__ import annotations

import time

import numpy as np

#: PPO's budget per measurement (env steps per seed) and the JAX seeds vmapped.
PPO_STEPS = 20_000
JAX_SEEDS = 10


def _task():
    from pogo_cli.config.loader import load
    from pogo_cli.tasks.control.task import ControlTask

    return ControlTask.from_config(load(["task=control"]))


def _steps_per_s_of(env, n_envs: int, seconds: float = 2.0) -> float:
    rng = np.random.default_rng(0)
    env.seed(0)
    env.reset()
    actions = rng.uniform(-1, 1, size=(64, n_envs, 1)).astype(np.float32)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for a in actions:
            env.step(a)
        steps += len(actions) * n_envs
    return steps / (time.perf_counter() - start)


def env_rates() -> list[tuple[str, float]]:
    from stable_baselines3.common.vec_env import DummyVecEnv

    from pogo_cli.tasks.control.env import ControlEnv
    from pogo_cli.tasks.control.vec_env import ControlVecEnv

    task = _task()
    task.use_compiled_for(10_000, designs=10_000)
    rows = [("SB3 single env (DummyVecEnv of ControlEnv)", _steps_per_s_of(DummyVecEnv([lambda: ControlEnv(task)]), 1))]
    for n in (1, 16, 64, 256):
        rows.append((f"ControlVecEnv, N = {n}", _steps_per_s_of(ControlVecEnv(task, n), n)))
    from benchmarks.bench_jax_env import BATCHES, PHYSICS, _jax_steps_per_s

    for physics, named in PHYSICS.items():
        for n in (10, *BATCHES):
            rate, compile_s = _jax_steps_per_s(task, n, physics)
            rows.append((f"JAX env on {named}, {n:,} envs ({compile_s:.0f} s to compile)", rate))
    return rows


def _sb3_ppo_rate(n_envs: int, n_steps: int) -> float:
    from pogo_cli.experiments.spec import build_run_spec
    from pogo_cli.learners.controllers import train_seed

    overrides = ["task=control", "agent=ppo", f"control.n_envs={n_envs}", f"agent.n_steps={n_steps}",
                 f"episodes={PPO_STEPS // 100}"]
    spec = build_run_spec(overrides)
    start = time.perf_counter()
    train_seed(spec, spec.seeds[0])
    return PPO_STEPS / (time.perf_counter() - start)


def _jax_ppo_rate(physics: str) -> tuple[float, float]:
    from pogo_cli.experiments.spec import build_run_spec
    from pogo_cli.learners.jax_control import train_seeds

    jax = ["task=control", "agent=ppo", "agent.backend=jax", f"agent.physics={physics}", f"seeds.count={JAX_SEEDS}"]
    spec = build_run_spec([*jax, f"episodes={PPO_STEPS // 100}"])
    # A first call of a tenth of the budget pays the compiles (and warms pogo's XLA cache).
    small = build_run_spec([*jax, "episodes=10"])
    start = time.perf_counter()
    train_seeds(small, small.seeds)
    first = time.perf_counter() - start
    start = time.perf_counter()
    train_seeds(spec, spec.seeds)
    wall = time.perf_counter() - start
    return JAX_SEEDS * PPO_STEPS / wall, first


def run() -> None:
    rows = env_rates()
    base = rows[0][1]
    print(f"{'env steps per second, no learner':<48} {'steps/s':>12} {'x SB3 env':>10}")
    for name, rate in rows:
        print(f"{name:<48} {rate:>12,.0f} {rate / base:>10.1f}")
    print()
    single = _sb3_ppo_rate(1, 1000)
    vector = _sb3_ppo_rate(10, 100)
    core_rate, core_compile_s = _jax_ppo_rate("numba")
    mirror_rate, mirror_compile_s = _jax_ppo_rate("jax")
    print(f"{'PPO end to end, ' + f'{PPO_STEPS:,} steps a seed':<60} {'steps/s':>12} {'x SB3':>10}")
    for name, rate in (("SB3, one env", single), ("SB3, ControlVecEnv of 10 (n_steps 100)", vector),
                       (f"JAX on the numba core (FFI), {JAX_SEEDS} seeds vmapped (all seeds' steps)", core_rate),
                       (f"JAX on the XLA mirror, {JAX_SEEDS} seeds vmapped (all seeds' steps)", mirror_rate)):
        print(f"{name:<60} {rate:>12,.0f} {rate / single:>10.1f}")
    print(f"(JAX's first call, compiles included: {core_compile_s:.1f} s on the core, {mirror_compile_s:.1f} s "
          "on the mirror)")


if __name__ == "__main__":
    run()
