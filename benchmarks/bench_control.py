"""The control task: ControlEnv's cost per step and per simulated second, and training throughput.

Baselines, all measured in this run: the design simulator's one-design call
(``Simulator.simulate``, 1 s simulated) for the env's cost per simulated
second; and, for training, the same SB3 learner with the same settings on an
env of the same spaces whose step costs nothing (``NullEnv``), so the ratio is
what the env adds to a controller's training.
"""

from __future__ import annotations

import time

import numpy as np

#: Env steps of each training measurement: learning starts after 500 (TD3's control preset).
TRAIN_STEPS = 1500  # overridden by the smoke test


def _null_env_class():
    import gymnasium as gym

    class NullEnv(gym.Env):
        """ControlEnv's spaces and episode length; a step costs nothing."""

        def __init__(self, template, steps: int):
            super().__init__()
            self.observation_space = template.observation_space
            self.action_space = template.action_space
            self._steps = steps
            self._k = 0
            self._obs = np.zeros(self.observation_space.shape, dtype=np.float32)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            self._k = 0
            return self._obs, {}

        def step(self, action):
            self._k += 1
            return self._obs, 0.0, self._k >= self._steps, False, {}

    return NullEnv


def _best(function, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        best = min(best, time.perf_counter() - start)
    return best


def _train(agent: str, env, steps: int) -> float:
    """Wall time (s) of ``steps`` env steps of the control preset's learner (SB3, one torch thread)."""
    import torch

    from pogo_cli.learners.controllers import build_controller
    from pogo_cli.config.loader import load

    torch.set_num_threads(1)
    settings = load(["task=control", f"agent={agent}"]).agent
    model = build_controller(settings, env, seed=0, total_steps=steps)
    start = time.perf_counter()
    model.learn(total_timesteps=steps)
    return time.perf_counter() - start


def run() -> dict:
    from pogo_cli.config.loader import load
    from pogo_cli.control.env import ControlEnv
    from pogo_cli.control.rollouts import evaluate_sequences
    from pogo_cli.control.task import ControlTask
    from pogo_cli.physics import jit
    from pogo_cli.physics.command import CommandParams
    from pogo_cli.physics.params import Design
    from pogo_cli.physics.simulator import Simulator

    jit.compile_kernels()
    cfg = load(["task=control"])
    task = ControlTask.from_config(cfg)
    sim = Simulator(task.model, CommandParams(**cfg.command.model_dump()))
    design = Design(5760.0, 0.01)
    sim.simulate(design)
    simulate_s = _best(lambda: [sim.simulate(design) for _ in range(200)], 5) / 200

    env = ControlEnv(task)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (5, task.steps, 1)).astype(np.float32)

    def episodes():
        for episode in actions:
            env.reset(seed=0)
            for action in episode:
                env.step(action)

    episodes()
    step_s = _best(episodes, 3) / (5 * task.steps)
    seconds_per_episode = task.steps * task.settings.dt
    env_per_simulated_s = step_s * task.steps / seconds_per_episode
    commands = rng.uniform(-1, 1, (2000, task.steps)) * task.accel_max
    evaluate_sequences(task, commands[:10])
    batch_s = _best(lambda: evaluate_sequences(task, commands), 3) / 2000
    rollout_s = _best(lambda: [task.rollout(c) for c in commands[:200]], 3) / 200

    print(f"design simulator, one design (baseline), 1 s simulated: {simulate_s * 1e6:8.1f} us")
    print(f"ControlEnv.step, one 10 ms period:                   {step_s * 1e6:8.1f} us "
          f"({env_per_simulated_s * 1e6:.0f} us per simulated second: "
          f"{env_per_simulated_s / simulate_s:.1f}x the design simulator)")
    print(f"ControlTask.rollout, one 1 s episode (one call):     {rollout_s * 1e6:8.1f} us "
          f"({rollout_s / simulate_s:.1f}x the design simulator)")
    print(f"batch rollouts (the trajectory optimum's), per 1 s:  {batch_s * 1e6:8.1f} us "
          f"({batch_s / simulate_s:.2f}x the design simulator, on all threads)")
    results = {"simulate_us": simulate_s * 1e6, "env_step_us": step_s * 1e6,
               "env_per_simulated_s_us": env_per_simulated_s * 1e6, "rollout_us": rollout_s * 1e6,
               "batch_rollout_us": batch_s * 1e6}

    null = _null_env_class()(env, task.steps)
    for agent in ("td3", "sac", "ppo"):
        bare = _train(agent, null, TRAIN_STEPS)
        real = _train(agent, ControlEnv(task, training=True), TRAIN_STEPS)
        print(f"{agent} training, {TRAIN_STEPS} steps: {TRAIN_STEPS / real:7.0f} steps/s on ControlEnv, "
              f"{TRAIN_STEPS / bare:7.0f} on a free env (baseline): {real / bare:.2f}x its time")
        results[f"{agent}_steps_per_s"] = TRAIN_STEPS / real
        results[f"{agent}_null_steps_per_s"] = TRAIN_STEPS / bare
    return results


if __name__ == "__main__":
    run()
