"""The control task: ControlEnv's cost per step and per simulated second, and training throughput.

The env's cost per step at early and late step indices (control=pogo's steps
0, 50, 99; control=crawlab's 1, 100, 399 of 400 with landings off) is measured
for today's env, which carries the rollout core's state from step to step, and
for the env of BASELINE_COMMIT, which simulated the whole episode so far again
at every step (its tree exported from git and timed in a process of its own).

Baselines, all measured in this run: the design simulator's one-design call
(``Simulator.simulate``, 1 s simulated) for the env's cost per simulated
second; and, for training, the same SB3 learner with the same settings on an
env of the same spaces whose step costs nothing (``NullEnv``), so the ratio is
what the env adds to a controller's training.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

#: The last commit whose ControlEnv simulated the episode so far again at every step (before the
#: rollout core, issue 26): the baseline of the per-step-index rows.
BASELINE_COMMIT = "6445d10"

#: (preset overrides, step indices) of the per-step-index rows: an episode's early, middle and last
#: steps (0-based), on a short horizon and on control=crawlab's 400 steps with landings off.
STEP_INDEX_CASES = ((("task=control",), (0, 50, 99)),
                    (("task=control", "control=crawlab", "control.landings=null"), (1, 100, 399)))

#: Env steps of each training measurement: learning starts after 500 (TD3's control preset).
TRAIN_STEPS = 1500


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


def step_times(overrides, indices, episodes: int = 3, seed: int = 0) -> dict[int, float]:
    """Median over ``episodes`` episodes of ControlEnv.step's wall time (us) at each step index, a
    small random policy (uniform actions in [-0.5, 0.5]) driving it. Each episode's figure at
    index i is the mean of the steps i-2..i+2 inside the episode: one 10 us step is too short to
    time alone on a shared machine. Uses only the env's public API, so it runs on older trees too."""
    from pogo_cli.physics import jit

    try:  # today's layout
        from pogo_cli.config.loader import load
        from pogo_cli.tasks.control.env import ControlEnv
        from pogo_cli.tasks.control.task import ControlTask
    except ImportError:  # BASELINE_COMMIT's (before the package was laid out as its layers)
        from pogo_cli.config import load
        from pogo_cli.control.env import ControlEnv
        from pogo_cli.control.task import ControlTask

    jit.compile_kernels()
    task = ControlTask.from_config(load(list(overrides)))
    env = ControlEnv(task)
    rng = np.random.default_rng(seed)
    per_episode = []
    for episode in range(episodes + 1):  # the first episode warms the kernels up, untimed
        actions = rng.uniform(-0.5, 0.5, (task.steps, 1))
        env.reset(seed=episode)
        times = np.empty(task.steps)
        for k in range(task.steps):
            start = time.perf_counter()
            _, _, terminated, _, _ = env.step(actions[k])
            times[k] = time.perf_counter() - start
            if terminated:
                break
        if episode:
            per_episode.append([times[max(0, i - 2):min(task.steps, i + 3)].mean() for i in indices]
                               + [times[:k + 1].mean()])
    medians = np.median(np.array(per_episode), axis=0) * 1e6
    # Key -1: the mean over every step of an episode (the steadiest figure of the env's cost).
    return {int(i): float(t) for i, t in zip((*indices, -1), medians)}


def _baseline_step_times() -> list[dict[int, float]] | None:
    """step_times of BASELINE_COMMIT's env (its pogo_cli exported from git into a temporary
    directory, timed in a fresh process); None without the git history."""
    root = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory(prefix="pogo-bench-env-") as tmp:
        try:
            archive = subprocess.run(["git", "archive", BASELINE_COMMIT, "pogo_cli", "conf"], cwd=root,
                                     capture_output=True, check=True).stdout
            subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        except (OSError, subprocess.CalledProcessError):
            return None
        code = ("import json, sys; from benchmarks.bench_control import STEP_INDEX_CASES, step_times; "
                "print(json.dumps([step_times(o, i) for o, i in STEP_INDEX_CASES]))")
        env = {"PYTHONPATH": f"{tmp}:{root}", "PATH": "/usr/bin:/bin", "HOME": tmp}
        out = subprocess.run([sys.executable, "-c", code], cwd=tmp, env=env, capture_output=True, text=True)
        if out.returncode != 0:
            print(out.stderr[-2000:], file=sys.stderr)
            return None
    return [{int(k): v for k, v in case.items()} for case in json.loads(out.stdout.splitlines()[-1])]


def run_step_index() -> dict:
    """The per-step-index rows: today's env against BASELINE_COMMIT's, both measured now."""
    results = {}
    old = _baseline_step_times()
    for n, (overrides, indices) in enumerate(STEP_INDEX_CASES):
        new = step_times(overrides, indices)
        name = "pogo" if len(overrides) == 1 else "crawlab"
        for i in (*indices, -1):
            before = f"{old[n][i]:7.1f} us before ({BASELINE_COMMIT})" if old else "(no baseline)"
            ratio = f", {old[n][i] / new[i]:.0f}x faster" if old else ""
            where = f"at step {i:3d}" if i >= 0 else "per step, mean of the episode"
            print(f"ControlEnv.step {where}, control={name:7s}: {new[i]:7.1f} us now, {before}{ratio}")
            results[f"env_step_{name}_{i}_us"] = new[i]
            if old:
                results[f"env_step_{name}_{i}_baseline_us"] = old[n][i]
    return results


def _train(agent: str, env, steps: int) -> float:
    """Wall time (s) of ``steps`` env steps of the control preset's learner (SB3, one torch thread)."""
    import torch

    from pogo_cli.config.loader import load
    from pogo_cli.learners.controllers import build_controller

    torch.set_num_threads(1)
    settings = load(["task=control", f"agent={agent}"]).agent
    model = build_controller(settings, env, seed=0, total_steps=steps)
    start = time.perf_counter()
    model.learn(total_timesteps=steps)
    return time.perf_counter() - start


def run() -> dict:
    from pogo_cli.config.loader import load
    from pogo_cli.physics import jit
    from pogo_cli.physics.command import CommandParams
    from pogo_cli.physics.params import Design
    from pogo_cli.physics.simulator import Simulator
    from pogo_cli.tasks.control.env import ControlEnv
    from pogo_cli.tasks.control.rollouts import evaluate_sequences
    from pogo_cli.tasks.control.task import ControlTask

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

    results.update(run_step_index())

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
    # ``python -m benchmarks.bench_control steps``: only the per-step-index rows.
    run_step_index() if sys.argv[1:] == ["steps"] else run()
