"""Concurrent design: what the equal-budget ledger and each method add to a controller's training.

Baselines, measured in this run: ControlEnv's own step (for the ledger's
wrapper, BudgetedEnv, and the as-action env), and the same controller
learner with the same settings trained for the same env steps on a plain
ControlEnv of the nominal design (for each method: design draws, design
switches, design-evaluation rollouts and fresh controllers are what it adds;
a design-evaluation step costs no gradient step, and PPO does not train on a
rollout cut short, so a method can take less time than its baseline).
"""

from __future__ import annotations

import time

import numpy as np

#: Env steps of each method's measurement (its budget) and of the baseline training.
STEPS = 3000
#: Env steps of the vector-env rows (several PPO updates on 1 env and on 10).
VECTOR_STEPS = 30000


def _best(function, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        best = min(best, time.perf_counter() - start)
    return best


def _episodes(env, actions) -> None:
    for episode in actions:
        env.reset(seed=0)
        for action in episode:
            env.step(action)


def run() -> dict:
    import torch

    from pogo_cli.codesign.budget import BudgetedEnv, StepLedger
    from pogo_cli.codesign.methods import DesignAsActionEnv
    from pogo_cli.experiments.launchers import train_seed
    from pogo_cli.experiments.spec import build_run_spec
    from pogo_cli.learners.controllers import build_controller
    from pogo_cli.physics import jit
    from pogo_cli.tasks.control.env import ControlEnv

    jit.compile_kernels()
    torch.set_num_threads(1)
    spec = build_run_spec(["task=control", "codesign=as-action", f"codesign.steps={STEPS}"])
    problem = spec.task
    task = problem.base
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (5, task.steps, 1)).astype(np.float32)
    wide = rng.uniform(-1, 1, (5, task.steps + 1, 1 + problem.dim)).astype(np.float32)
    bare = ControlEnv(task)
    _episodes(bare, actions)
    bare_s = _best(lambda: _episodes(bare, actions), 3) / actions[:, :, 0].size

    def budgeted():
        ledger = StepLedger(actions[:, :, 0].size, problem.dim)
        _episodes(BudgetedEnv(ControlEnv(task), ledger, [task.model.spring_k, task.model.zeta]), actions)

    ledger_s = _best(budgeted, 3) / actions[:, :, 0].size
    as_action = DesignAsActionEnv(problem)
    as_action_s = _best(lambda: _episodes(as_action, wide), 3) / wide[:, :, 0].size
    print(f"ControlEnv.step (baseline):          {bare_s * 1e6:7.1f} us")
    print(f"through the budget ledger:           {ledger_s * 1e6:7.1f} us ({ledger_s / bare_s:.2f}x)")
    print(f"DesignAsActionEnv.step (101 a run):  {as_action_s * 1e6:7.1f} us ({as_action_s / bare_s:.2f}x)")
    results = {"env_step_us": bare_s * 1e6, "ledger_step_us": ledger_s * 1e6, "as_action_step_us": as_action_s * 1e6}

    from pogo_cli.learners.td3 import denormals_flushed

    baselines = {}
    for agent in ("td3", "ppo"):
        settings = build_run_spec(["task=control", f"agent={agent}"]).agent
        model = build_controller(settings, ControlEnv(task, training=True), seed=0, total_steps=STEPS)
        start = time.perf_counter()
        with denormals_flushed(getattr(settings, "backend", None) == "fused"):  # as a controller seed trains
            model.learn(total_timesteps=STEPS)
        baselines[agent] = time.perf_counter() - start
    extra = {"alternating": ["codesign.design_every=1000", "codesign.designer_evaluations=5"],
             "nested": ["codesign.inner_steps=900"]}
    for method in ("alternating", "distribution", "nested", "as-action"):
        spec = build_run_spec(["task=control", f"codesign={method}", f"codesign.steps={STEPS}",
                               *extra.get(method, [])])
        start = time.perf_counter()
        train_seed(spec, spec.seeds[0])
        wall = time.perf_counter() - start
        base = baselines[spec.agent_name]
        print(f"{method:12s} ({spec.agent_name}), {STEPS} env steps: {wall:6.1f} s, against {base:6.1f} s for "
              f"{spec.agent_name} on one design (baseline): {wall / base:.2f}x")
        results[f"{method}_s"] = wall
        results[f"{method}_ratio"] = wall / base
    # N envs per kernel call (control.n_envs): the distribution's PPO on 10 envs of 100-step
    # rollouts against 1 env of 1000 (the same 1000 transitions an update), the same budget.
    walls = {}
    for n_envs, n_steps in ((1, 1000), (10, 100)):
        spec = build_run_spec(["task=control", "codesign=distribution", f"codesign.steps={VECTOR_STEPS}",
                               f"control.n_envs={n_envs}", f"agent.n_steps={n_steps}"])
        start = time.perf_counter()
        train_seed(spec, spec.seeds[0])
        walls[n_envs] = time.perf_counter() - start
    print(f"distribution (ppo), {VECTOR_STEPS} env steps: {VECTOR_STEPS / walls[1]:7.0f} steps/s on 1 env (baseline), "
          f"{VECTOR_STEPS / walls[10]:7.0f} steps/s on 10 envs in one kernel call: {walls[1] / walls[10]:.2f}x")
    results["distribution_1env_steps_per_s"] = VECTOR_STEPS / walls[1]
    results["distribution_10envs_steps_per_s"] = VECTOR_STEPS / walls[10]
    return results


if __name__ == "__main__":
    run()
