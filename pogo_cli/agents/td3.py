"""TD3 (stable-baselines3) with the paper's Table I settings (SPEC.md).

Settings validation imports nothing heavy; torch and SB3 are imported only
when a seed is trained, inside the worker.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from typing import Any, Mapping

import numpy as np

from pogo_cli.errors import UsageError
from pogo_cli.results import SeedResult

_ACTION_DIM = 2


def _number(key, value, *, low=None, high=None, low_open=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise UsageError(f"agent.{key}: expected a number, got {value!r}")
    if not math.isfinite(value):
        raise UsageError(f"agent.{key}: must be finite, got {value!r}")
    if low is not None and (value <= low if low_open else value < low):
        raise UsageError(f"agent.{key}: must be {'>' if low_open else '>='} {low}, got {value!r}")
    if high is not None and value > high:
        raise UsageError(f"agent.{key}: must be <= {high}, got {value!r}")
    return float(value)


def _int(key, value, minimum):
    if isinstance(value, bool) or not isinstance(value, int):
        raise UsageError(f"agent.{key}: expected an integer, got {value!r}")
    if value < minimum:
        raise UsageError(f"agent.{key}: must be >= {minimum}, got {value!r}")
    return value


@dataclass(frozen=True)
class Settings:
    """TD3 hyperparameters; every one is explicit (SB3 2.3+ changed several defaults)."""

    learning_rate: float
    learning_starts: int
    batch_size: int
    tau: float
    gamma: float
    train_freq: tuple[int, str]
    gradient_steps: int
    action_noise: float | None  # None, or the sigma of Gaussian action noise
    policy_delay: int
    target_policy_noise: float
    target_noise_clip: float
    buffer_size: int | None  # None: one slot per episode
    net_arch: tuple[int, ...]
    init_obs_dim: int | None  # fan-in the first layers are initialised for; None: PyTorch default

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], episodes: int) -> "Settings":
        names = [f for f in cls.__dataclass_fields__]
        for key in values:
            if key not in names:
                raise UsageError(f"agent.{key}: unknown config key for agent td3")
        for key in names:
            if key not in values:
                raise UsageError(f"agent.{key}: missing (conf/agent/td3.yaml sets every TD3 setting)")
        v = dict(values)
        freq = v["train_freq"]
        if (not isinstance(freq, (list, tuple)) or len(freq) != 2 or isinstance(freq[0], bool)
                or not isinstance(freq[0], int) or freq[0] < 1 or freq[1] not in ("episode", "step")):
            raise UsageError(f"agent.train_freq: expected [N >= 1, episode|step], got {freq!r}")
        gradient_steps = _int("gradient_steps", v["gradient_steps"], -1)
        if gradient_steps == 0:
            raise UsageError("agent.gradient_steps: must be -1 (as many as env steps) or >= 1, got 0")
        noise = v["action_noise"]
        if noise is not None:
            noise = _number("action_noise", noise, low=0.0, low_open=True)
        buffer = v["buffer_size"]
        if buffer is not None:
            buffer = _int("buffer_size", buffer, 1)
            if buffer < episodes:
                raise UsageError(f"agent.buffer_size: must hold every episode (>= {episodes}), got {buffer}")
        arch = v["net_arch"]
        if (not isinstance(arch, (list, tuple)) or not arch
                or any(isinstance(n, bool) or not isinstance(n, int) or n < 1 for n in arch)):
            raise UsageError(f"agent.net_arch: expected a list of positive layer sizes, got {arch!r}")
        init = v["init_obs_dim"]
        if init is not None:
            init = _int("init_obs_dim", init, 1)
        return cls(
            learning_rate=_number("learning_rate", v["learning_rate"], low=0.0, low_open=True),
            learning_starts=_int("learning_starts", v["learning_starts"], 0),
            batch_size=_int("batch_size", v["batch_size"], 1),
            tau=_number("tau", v["tau"], low=0.0, high=1.0, low_open=True),
            gamma=_number("gamma", v["gamma"], low=0.0, high=1.0),
            train_freq=(int(freq[0]), str(freq[1])),
            gradient_steps=gradient_steps,
            action_noise=noise,
            policy_delay=_int("policy_delay", v["policy_delay"], 1),
            target_policy_noise=_number("target_policy_noise", v["target_policy_noise"], low=0.0),
            target_noise_clip=_number("target_noise_clip", v["target_noise_clip"], low=0.0),
            buffer_size=buffer,
            net_arch=tuple(int(n) for n in arch),
            init_obs_dim=init,
        )


def build_model(settings: Settings, env, seed: int, episodes: int):
    """An SB3 TD3 model on ``env`` with these settings, first layers re-initialised if asked."""
    from stable_baselines3 import TD3
    from stable_baselines3.common.noise import NormalActionNoise

    noise = None
    if settings.action_noise is not None:
        noise = NormalActionNoise(np.zeros(_ACTION_DIM), settings.action_noise * np.ones(_ACTION_DIM))
    model = TD3(
        "MlpPolicy", env,
        learning_rate=settings.learning_rate,
        buffer_size=settings.buffer_size or episodes,
        learning_starts=settings.learning_starts,
        batch_size=settings.batch_size,
        tau=settings.tau,
        gamma=settings.gamma,
        train_freq=settings.train_freq,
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
    if settings.init_obs_dim is not None:
        reinit_first_layers(model, settings.init_obs_dim)
    return model


def _first_linear(module):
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
    import torch

    layers = [(_first_linear(model.actor.mu), obs_dim)]
    layers += [(_first_linear(q), obs_dim + _ACTION_DIM) for q in model.critic.q_networks]
    with torch.no_grad():
        for layer, fan_in in layers:
            bound = 1.0 / math.sqrt(fan_in)
            layer.weight.uniform_(-bound, bound)
            layer.bias.uniform_(-bound, bound)
    model.actor_target.load_state_dict(model.actor.state_dict())
    model.critic_target.load_state_dict(model.critic.state_dict())


def _recorder_class():
    from stable_baselines3.common.callbacks import BaseCallback

    class EpisodeRecorder(BaseCallback):
        """Copies each finished episode's design, height, reward and sums into arrays."""

        def __init__(self, episodes: int):
            super().__init__()
            self.n = 0
            self.spring_k = np.empty(episodes)
            self.zeta = np.empty(episodes)
            self.height = np.empty(episodes)
            self.reward = np.empty(episodes)
            self.sums = np.empty((episodes, 4))

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                i = self.n
                self.spring_k[i] = info["spring_k"]
                self.zeta[i] = info["zeta"]
                self.height[i] = info["height"]
                self.reward[i] = info["reward"]
                self.sums[i] = info["sums"]
                self.n += 1
            return True

    return EpisodeRecorder


def train_seed(spec, seed: int) -> SeedResult:
    """Train one TD3 agent for ``spec.episodes`` episodes; one torch thread."""
    import torch

    from pogo_cli.env import make_env

    torch.set_num_threads(1)
    started = datetime.now(timezone.utc)
    t0 = time.perf_counter()
    model = build_model(spec.agent, make_env(spec), seed, spec.episodes)
    recorder = _recorder_class()(spec.episodes)
    model.learn(total_timesteps=spec.episodes, callback=recorder)
    if recorder.n != spec.episodes:
        raise RuntimeError(f"seed {seed}: recorded {recorder.n} of {spec.episodes} episodes")
    wall = time.perf_counter() - t0
    return SeedResult(seed, recorder.spring_k, recorder.zeta, recorder.height, recorder.reward,
                      recorder.sums, started, datetime.now(timezone.utc), wall)
