"""Step-level controllers on ControlEnv: stable-baselines3's TD3, SAC and PPO (task=control).

One seed trains one learner from the trial seed for ``episodes`` episodes (one
episode = one horizon of control periods, ended early by the landings where the
control preset says so): SB3's ``learn`` runs until the budget's last episode
ends, then stops. Every episode is recorded (its return, every outcome, the
design it ran on, its length in env steps); the final policy is then run
deterministically from the evaluation start, and that rollout (its 1 ms
samples and its commands) is the seed's recommendation.

torch and SB3 are imported only when a seed trains, inside the worker; the
worker never touches the database.
"""

from __future__ import annotations

import time

import numpy as np

from pogo_cli.core.results import SeedResult
from pogo_cli.learners.control_log import SAMPLE_SERIES, ControlEpisodeLog, seed_result  # noqa: F401 (re-exported)
from pogo_cli.learners.td3 import build_model, denormals_flushed


def build_controller(settings, env, seed: int, total_steps: int):
    """The SB3 model of ``settings`` (a TD3, SAC or PPO config) on ``env``, seeded, on the CPU."""
    # SB3 (and torch) only when a seed trains, in the worker: the parent imports this module to
    # check the agent's settings (`pogo config show agent=sac`) and never loads them.
    from stable_baselines3.common.logger import Logger

    if settings.name == "td3":
        # The replay buffer never needs more than the budget's transitions: the same learning.
        model = build_model(settings.model_copy(update={"buffer_size": min(settings.buffer_size or total_steps,
                                                                             total_steps)}),
                            env, seed, total_steps)
        return model
    if settings.name == "sac":
        from stable_baselines3 import SAC  # SB3 only in the worker, as above

        model = SAC("MlpPolicy", env, learning_rate=settings.learning_rate,
                    buffer_size=min(settings.buffer_size, total_steps), learning_starts=settings.learning_starts,
                    batch_size=settings.batch_size, tau=settings.tau, gamma=settings.gamma,
                    train_freq=tuple(settings.train_freq), gradient_steps=settings.gradient_steps,
                    ent_coef=settings.ent_coef, target_entropy=settings.target_entropy,
                    policy_kwargs={"net_arch": list(settings.net_arch)}, seed=seed, device="cpu", verbose=0)
    elif settings.name == "ppo":
        from stable_baselines3 import PPO  # SB3 only in the worker, as above

        arch = list(settings.net_arch)
        model = PPO("MlpPolicy", env, learning_rate=settings.learning_rate, n_steps=settings.n_steps,
                    batch_size=settings.batch_size, n_epochs=settings.n_epochs, gamma=settings.gamma,
                    gae_lambda=settings.gae_lambda, clip_range=settings.clip_range, ent_coef=settings.ent_coef,
                    vf_coef=settings.vf_coef, max_grad_norm=settings.max_grad_norm,
                    policy_kwargs={"net_arch": {"pi": arch, "vf": arch}}, seed=seed, device="cpu", verbose=0)
    else:
        raise ValueError(f"{settings.name} is not a controller learner (td3, sac, ppo)")
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def _recorder_class():
    # SB3 only in the worker (see build_controller).
    from stable_baselines3.common.callbacks import BaseCallback

    class ControlRecorder(BaseCallback):
        """Copies each finished episode into the log; stops ``learn`` once the budget is spent."""

        def __init__(self, log: ControlEpisodeLog):
            super().__init__()
            self.log = log

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                if "episode_return" in info and not self.log.full:
                    self.log.add(info)
            return not self.log.full

    return ControlRecorder


def evaluation_rollout(model, task):
    """The trained policy, deterministic, from the evaluation start: a ``control.task.Rollout``
    (the commands it chose, replayed by ``ControlTask.rollout``: the same simulation)."""
    # The env (gymnasium, 0.15 s) only when a seed trains: the parent imports this module to check settings.
    from pogo_cli.tasks.control.env import ControlEnv

    env = ControlEnv(task, design_bounds=_design_bounds(task))
    observation, _ = env.reset(seed=0)
    commands = []
    while True:
        action, _ = model.predict(observation, deterministic=True)
        observation, _, terminated, truncated, info = env.step(action)
        commands.append(info["command"])
        if terminated or truncated:
            break
    rollout = task.rollout(np.array(commands))
    if rollout.episode_return != info["episode_return"]:
        raise RuntimeError("the evaluation rollout does not replay to its return; please report it")
    return rollout


def _design_bounds(task):
    # A design-conditioned observation (control.observe_design) normalises over the nominal
    # design's own value here: one design, so every component is 0.
    return tuple((value, value) for value in task.model.rod_design())


def seed_batches(spec, seeds) -> list[tuple[int, ...]]:
    """How ``seeds`` train: one batch of all of them vmapped in one process with agent.backend=jax
    (pogo_cli.learners.jax_control), else one seed a job."""
    seeds = tuple(int(s) for s in seeds)
    if getattr(spec.agent, "backend", None) == "jax":
        return [seeds] if seeds else []
    return [(seed,) for seed in seeds]


def train_seeds(spec, seeds) -> list[SeedResult]:
    """Train a batch of :func:`seed_batches`; SeedResults in the order of ``seeds``."""
    if getattr(spec.agent, "backend", None) == "jax":
        # JAX only in the worker that trains (its import and compiles cost seconds).
        from pogo_cli.learners import jax_control

        return jax_control.train_seeds(spec, seeds)
    return [train_seed(spec, seed) for seed in seeds]


def train_seed(spec, seed: int) -> SeedResult:
    """Train one controller for ``spec.episodes`` episodes on the spec's control task; one torch thread."""
    if getattr(spec.agent, "backend", None) == "jax":
        return train_seeds(spec, [seed])[0]
    # torch and the env (gymnasium) only when a seed trains, in the worker (see build_controller).
    import torch

    from pogo_cli.tasks.control.env import ControlEnv
    from pogo_cli.tasks.control.vec_env import ControlVecEnv

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    task = spec.task
    n_envs = task.settings.n_envs
    # One env: SB3 wraps it (DummyVecEnv), as every stored experiment of one env trained. More:
    # one kernel call steps them all; SB3's n_steps and train_freq then count per env.
    env = (ControlEnv(task, training=True, design_bounds=_design_bounds(task)) if n_envs == 1
           else ControlVecEnv(task, n_envs, training=True, design_bounds=_design_bounds(task)))
    total_steps = spec.episodes * task.steps
    model = build_controller(spec.agent, env, seed, total_steps)
    log = ControlEpisodeLog(spec.episodes)
    with denormals_flushed(getattr(spec.agent, "backend", None) == "fused"):
        # The recorder stops learn at the budget's last episode. With n envs the others' episodes
        # then in flight (at most n - 1, and any that end in that same step) are not recorded:
        # the limit only makes room for them.
        model.learn(total_timesteps=total_steps + (n_envs - 1) * task.steps, callback=_recorder_class()(log))
    if not log.full:
        raise RuntimeError(f"seed {seed}: {log.n} of {spec.episodes} episodes in {total_steps} steps")
    rollout = evaluation_rollout(model, task)
    return seed_result(seed, task, log, rollout, time.perf_counter() - t0)
