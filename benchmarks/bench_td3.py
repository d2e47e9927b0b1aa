"""TD3 backends: one update and one 1000-episode seed against SB3's own TD3, measured in the same run.

Table I's settings ([400, 300] nets, batch 100, policy delay 2), one torch
thread. Baseline: stable-baselines3's ``TD3.train`` (``agent.backend=sb3``).
Candidates, each timed after 400 episodes of learning (when the networks' dead
units have filled Adam's moments with subnormal numbers):

- ``fused``: pogo's fused update (pogo_cli/learners/fused_td3.py);
- ``torch.compile``: SB3's update (autograd, fused Adam) compiled by inductor;
  the compile time is a per-process cost, printed apart;
- SBX (``sbx-rl``, TD3 in JAX), when it is installed (it is not a dependency:
  ``pip install sbx-rl==0.28.0`` beside pogo to measure it).

Then whole seeds through pogo's ``train_seed`` (simulator, recorder and all):
sb3 against fused, 1000 episodes each. Goals: update <= 3.5 ms, seed <= 3.5 s.
"""

from __future__ import annotations

import importlib.util
import os
import statistics
import time

import numpy as np

UPDATES = int(os.environ.get("POGO_BENCH_UPDATES", "300"))
SEEDS = (1042, 7671, 163)


def _warm_model(backend: str, seed: int = 1):
    from pogo_cli.experiments.spec import build_run_spec
    from pogo_cli.learners.td3 import build_model
    from pogo_cli.tasks.design.env import make_env

    spec = build_run_spec(["episodes=1000", f"agent.backend={backend}"])
    model = build_model(spec.agent, make_env(spec), seed, spec.episodes)
    model.learn(total_timesteps=400)
    return model


def _per_update(train_once, updates: int = UPDATES) -> float:
    """Median over three blocks of ``updates`` calls, in s per call."""
    blocks = []
    for _ in range(3):
        start = time.perf_counter()
        for _ in range(updates):
            train_once()
        blocks.append((time.perf_counter() - start) / updates)
    return statistics.median(blocks)


def _sb3_update() -> float:
    model = _warm_model("sb3")
    return _per_update(lambda: model.train(gradient_steps=1, batch_size=100))


def _fused_update() -> float:
    from pogo_cli.learners.td3 import denormals_flushed

    model = _warm_model("fused")
    with denormals_flushed(True):
        return _per_update(lambda: model.train(gradient_steps=1, batch_size=100))


def _compiled_update() -> tuple[float, float]:
    """SB3's update as one function (autograd, fused Adam), compiled: (compile s, s per update)."""
    import torch
    import torch.nn.functional as F

    model = _warm_model("sb3")
    for module in (model.actor, model.critic):
        module.optimizer = torch.optim.Adam(module.parameters(), lr=1e-3, fused=True)
    step = {"n": 0}

    def update(obs, actions, rewards, actor_turn: bool):
        q1, q2 = model.critic(obs, actions)
        critic_loss = F.mse_loss(q1, rewards) + F.mse_loss(q2, rewards)
        model.critic.optimizer.zero_grad()
        critic_loss.backward()
        model.critic.optimizer.step()
        if actor_turn:
            actor_loss = -model.critic.q1_forward(obs, model.actor(obs)).mean()
            model.actor.optimizer.zero_grad()
            actor_loss.backward()
            model.actor.optimizer.step()

    compiled = torch.compile(update)

    def once():
        step["n"] += 1
        data = model.replay_buffer.sample(100)
        compiled(data.observations, data.actions, data.rewards, step["n"] % 2 == 0)

    start = time.perf_counter()
    once()
    once()  # both branches compiled
    compile_s = time.perf_counter() - start
    return compile_s, _per_update(once)


def _seed_walls(backend: str) -> float:
    from pogo_cli.experiments.spec import build_run_spec
    from pogo_cli.learners.td3 import train_seed

    spec = build_run_spec(["episodes=1000", f"agent.backend={backend}"])
    train_seed(spec, 5)  # once-per-process start-up is not a per-seed cost
    walls = []
    for seed in SEEDS:
        start = time.perf_counter()
        train_seed(spec, seed)
        walls.append(time.perf_counter() - start)
    return statistics.median(walls)


def _sbx_update() -> float | None:
    if importlib.util.find_spec("sbx") is None:
        return None
    from sbx import TD3

    from benchmarks.bench_training import ZeroCostEnv

    model = TD3("MlpPolicy", ZeroCostEnv(), learning_rate=1e-3, buffer_size=1000, learning_starts=100,
                batch_size=100, tau=0.005, gamma=0.99, train_freq=(1, "episode"), gradient_steps=-1,
                policy_delay=2, target_policy_noise=0.2, target_noise_clip=0.5,
                policy_kwargs={"net_arch": [400, 300]}, seed=1, verbose=0)
    model.learn(400)
    return _per_update(lambda: model.train(gradient_steps=1, batch_size=100))


def run() -> dict:
    import torch

    torch.set_num_threads(1)
    np.random.seed(0)
    sb3 = _sb3_update()
    fused = _fused_update()
    compile_s, compiled = _compiled_update()
    sbx = _sbx_update()
    print(f"one update, SB3 TD3.train (baseline):         {sb3 * 1e3:7.3f} ms")
    print(f"one update, fused (goal <= 3.5 ms):           {fused * 1e3:7.3f} ms   ratio {fused / sb3:6.3f}")
    print(f"one update, torch.compile of SB3's update:    {compiled * 1e3:7.3f} ms   ratio {compiled / sb3:6.3f}"
          f"   (compile {compile_s:.1f} s per process)")
    if sbx is None:
        print("one update, SBX (JAX):                        not installed (pip install sbx-rl==0.28.0)")
    else:
        print(f"one update, SBX (JAX):                        {sbx * 1e3:7.3f} ms   ratio {sbx / sb3:6.3f}")
    seed_sb3 = _seed_walls("sb3")
    seed_fused = _seed_walls("fused")
    print(f"1000-episode seed, sb3 backend (baseline):    {seed_sb3:7.2f} s")
    print(f"1000-episode seed, fused (goal <= 3.5 s):     {seed_fused:7.2f} s    ratio {seed_fused / seed_sb3:6.3f}")
    return {"sb3_update_s": sb3, "fused_update_s": fused, "compiled_update_s": compiled,
            "compile_s": compile_s, "sbx_update_s": sbx, "seed_sb3_s": seed_sb3, "seed_fused_s": seed_fused}


if __name__ == "__main__":
    run()
