"""TD3 (stable-baselines3) with the paper's Table I settings (docs/study.md).

The settings are the validated ``agent`` config (``pogo_cli.learners.config.TD3Config``);
torch and SB3 are imported only when a seed is trained, inside the worker.
"""

from __future__ import annotations

import contextlib
import math
import time

import numpy as np

from pogo_cli.core.results import SeedResult
from pogo_cli.learners.recording import EpisodeLog, recommend


def model_class(backend: str):
    """The TD3 class of ``agent.backend``: SB3's own (``sb3``) or its fused-update subclass (``fused``)."""
    if backend == "sb3":
        # torch and SB3 only when a seed trains, in the worker: the parent imports this module to
        # check the agent's settings (`pogo config show`) and never loads them.
        from stable_baselines3 import TD3

        return TD3
    if backend == "fused":
        from pogo_cli.learners.fused_td3 import FusedTD3  # torch and SB3: as above

        return FusedTD3
    raise ValueError(f"unknown TD3 backend {backend!r} (known: sb3, fused)")


def build_model(settings, env, seed: int, episodes: int):
    """A TD3 model of ``settings.backend`` on ``env`` with these settings (a TD3Config), first
    layers re-initialised if asked (the same rule for every backend).

    The model gets a logger with no outputs: without one, every ``learn()``
    configures SB3's default logger, which creates an empty SB3-<timestamp>
    folder in the temp directory per seed.
    """
    # torch and SB3 only when a seed trains, in the worker (see model_class).
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.noise import NormalActionNoise

    TD3 = model_class(settings.backend)

    noise = None
    action_dim = env.action_space.shape[0]
    if settings.action_noise is not None:
        noise = NormalActionNoise(np.zeros(action_dim), settings.action_noise * np.ones(action_dim))
    model = TD3(
        "MlpPolicy", env,
        learning_rate=settings.learning_rate,
        buffer_size=settings.buffer_size or episodes,
        learning_starts=settings.learning_starts,
        batch_size=settings.batch_size,
        tau=settings.tau,
        gamma=settings.gamma,
        train_freq=tuple(settings.train_freq),
        gradient_steps=settings.gradient_steps,
        action_noise=noise,
        policy_delay=settings.policy_delay,
        target_policy_noise=settings.target_policy_noise,
        target_noise_clip=settings.target_noise_clip,
        policy_kwargs={"net_arch": list(settings.net_arch)},
        seed=seed,
        device="cpu",
        verbose=0,
    )
    model.set_logger(Logger(folder=None, output_formats=[]))
    if settings.init_obs_dim is not None:
        reinit_first_layers(model, settings.init_obs_dim)
    return model


def _first_linear(module):
    # torch and SB3 only when a seed trains, in the worker (see model_class).
    import torch.nn as nn

    return next(m for m in module.modules() if isinstance(m, nn.Linear))


def reinit_first_layers(model, obs_dim: int) -> None:
    """Initialise the first Linear layers as PyTorch would for an ``obs_dim``-input observation.

    PyTorch draws a Linear layer's weights and biases from uniform(+-1/sqrt(fan_in)).
    The original code fed the whole 4 x 1001 series (fan_in 4004, + 2 action
    inputs in the critics); its zero reset observation never reaches the
    outputs, so the only lasting effect was this much smaller initial scale.
    The target networks get copies, as SB3 does at construction.
    """
    # torch and SB3 only when a seed trains, in the worker (see model_class).
    import torch

    layers = [(_first_linear(model.actor.mu), obs_dim)]
    action_dim = model.action_space.shape[0]
    layers += [(_first_linear(q), obs_dim + action_dim) for q in model.critic.q_networks]
    with torch.no_grad():
        for layer, fan_in in layers:
            bound = 1.0 / math.sqrt(fan_in)
            layer.weight.uniform_(-bound, bound)
            layer.bias.uniform_(-bound, bound)
    model.actor_target.load_state_dict(model.actor.state_dict())
    model.critic_target.load_state_dict(model.critic.state_dict())


def _recorder_class():
    # torch and SB3 only when a seed trains, in the worker (see model_class).
    from stable_baselines3.common.callbacks import BaseCallback

    class EpisodeRecorder(BaseCallback):
        """Copies each finished episode into the shared :class:`EpisodeLog`."""

        def __init__(self, log: EpisodeLog):
            super().__init__()
            self.log = log

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                self.log.add(info)
            return True

    return EpisodeRecorder


def recommended_action(model, env) -> np.ndarray:
    """The deterministic actor's action (noise off) for the reset observation, in [-1, 1]^d."""
    observation, _ = env.reset()
    action, _ = model.predict(observation, deterministic=True)
    return np.asarray(action, dtype=float)


@contextlib.contextmanager
def denormals_flushed(flush: bool):
    """Flush subnormal floats to zero in torch's CPU kernels while training (the fused backend).

    Adam's moment estimates of dead ReLU units decay by beta each step into the
    subnormal range (below 1.2e-38), where this CPU's float arithmetic is many
    times slower: after a few hundred updates they made one fused update 40 %
    slower. Flushed, they are zero, which changes no update by more than 1e-38.
    The flag is per process; it is set back afterwards, so that an SB3-backend
    seed trained later in the same process computes exactly as SB3 does.
    """
    # torch and SB3 only when a seed trains, in the worker (see model_class).
    import torch

    if not flush:
        yield
        return
    torch.set_flush_denormal(True)
    try:
        yield
    finally:
        torch.set_flush_denormal(False)


def train_seed(spec, seed: int) -> SeedResult:
    """Train one TD3 agent for ``spec.episodes`` episodes (learning_starts included); one torch thread.

    Its recommendation is the trained actor's design with noise off,
    simulated once more after the budget.
    """
    # torch, SB3 and the env (gymnasium) only when a seed trains, in the worker (see model_class).
    import torch

    from pogo_cli.tasks.design.env import make_env

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    env = make_env(spec)
    model = build_model(spec.agent, env, seed, spec.episodes)
    log = EpisodeLog(spec.episodes, spec.space.dim)
    with denormals_flushed(spec.agent.backend == "fused"):
        model.learn(total_timesteps=spec.episodes, callback=_recorder_class()(log))
    design = spec.space.to_design(recommended_action(model, env))
    recommendation = recommend(env, design)
    return log.result(seed, spec.space.names, time.perf_counter() - t0, recommendation)
