"""The authors' concurrent-design schedule: what one seed of it costs on this machine.

Their settings (docs/study.md, "The learned controller"): control=crawlab, space=crawlab, an SB3
TD3 controller (its defaults: [400, 300] nets, batch 256) trained for 750,000 env steps, and every
1,000 of them a fresh one-step TD3 designer spending 1,000 rollouts of the frozen controller (the
first 100 random), its rollouts beside the budget (codesign.designer_budget=apart). Measured here,
each part on its own, then put together for a seed:

- the controller's training, env steps per second, against ControlEnv's own step (the baseline, in
  this run): the gradient step is the cost;
- one design update as pogo runs it (`choose_design`, the SB3 designer, one rollout after
  another: each of TD3's choices waits for the reward of the one before), against the same
  number of rollouts alone; its rollouts end after two landings, so their length depends on the
  controller: measured on this controller, and bounded by the 400-step horizon.

Times are the process's CPU time (torch on one thread), which another process sharing the two
vCPUs does not inflate as it does the wall time; both are printed for the design update.
"""

from __future__ import annotations

import time

import numpy as np

#: The authors' schedule.
CONTROLLER_STEPS = 750_000
DESIGN_EVERY = 1_000
DESIGNER_EVALUATIONS = 1_000
SEEDS = 5
#: The controller's random start (5 % of its steps): env steps without a gradient step.
AUTHORS_RANDOM_START = 37_500
#: Controller steps measured here (after the random start), and the random start before them.
MEASURED_STEPS = 1_000
RANDOM_START = 500

COMMAND = ["task=control", "control=crawlab", "space=crawlab", "codesign=alternating", "agent=td3",
           "agent@codesign.designer=td3", "codesign.designer.learning_starts=100",
           f"codesign.designer_evaluations={DESIGNER_EVALUATIONS}", f"codesign.design_every={DESIGN_EVERY}",
           "codesign.designer_budget=apart", f"codesign.steps={CONTROLLER_STEPS}",
           f"agent.learning_starts={AUTHORS_RANDOM_START}"]


def run() -> dict:
    import torch

    from pogo_cli.codesign.budget import BudgetedEnv, StepLedger, rollout
    from pogo_cli.codesign.methods import choose_design, control_env
    from pogo_cli.experiments.spec import build_run_spec
    from pogo_cli.learners.controllers import build_controller
    from pogo_cli.physics import jit

    jit.compile_kernels()
    torch.set_num_threads(1)
    spec = build_run_spec(COMMAND)
    problem = spec.task
    design = problem.design(np.zeros(problem.dim))  # the space's centre, where every method starts

    # The baseline: ControlEnv's own step on this design, random actions.
    env = control_env(problem, design, training=True)
    rng = np.random.default_rng(0)
    steps = 0
    start = time.process_time()
    while steps < 20_000:
        env.reset(seed=int(rng.integers(1 << 30)))
        done = False
        while not done:
            _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 1).astype(np.float32))
            done = terminated or truncated
            steps += 1
    env_step_s = (time.process_time() - start) / steps

    # The controller: SB3's TD3 with their settings but a short random start, then measured steps.
    ledger = StepLedger(CONTROLLER_STEPS, problem.dim, ("evaluation",))
    settings = spec.agent.model_copy(update={"learning_starts": RANDOM_START})
    model = build_controller(settings, BudgetedEnv(control_env(problem, design, training=True), ledger, design),
                             seed=0, total_steps=CONTROLLER_STEPS)
    model.learn(total_timesteps=RANDOM_START, reset_num_timesteps=False)
    start = time.process_time()
    model.learn(total_timesteps=MEASURED_STEPS, reset_num_timesteps=False)
    controller_step_s = (time.process_time() - start) / MEASURED_STEPS
    predict = lambda observation: model.predict(observation, deterministic=True)[0]  # noqa: E731

    # One design update, and the same count of rollouts alone (random designs of the space).
    before = ledger.beside
    start, wall = time.process_time(), time.perf_counter()
    choose_design(problem, problem.settings.designer, predict, ledger, design, DESIGNER_EVALUATIONS, seed=0)
    update_s, update_wall_s = time.process_time() - start, time.perf_counter() - wall
    rollout_steps = ledger.beside - before
    mean_length = rollout_steps / DESIGNER_EVALUATIONS
    unit = rng.uniform(-1, 1, (200, problem.dim))
    start = time.process_time()
    alone = sum(rollout(predict, control_env(problem, problem.space.to_design(u), training=False), None,
                        None)["episode_steps"] for u in unit)
    rollout_step_s = (time.process_time() - start) / alone
    designer_s = max(update_s - rollout_steps * rollout_step_s, 0.0)

    updates = CONTROLLER_STEPS // DESIGN_EVERY
    controller_h = ((CONTROLLER_STEPS - AUTHORS_RANDOM_START) * controller_step_s
                    + AUTHORS_RANDOM_START * env_step_s) / 3600
    # At the horizon's length: the step-height reward is summed over the episode, so a controller
    # that jumps well keeps its rollouts going to the horizon (the trajectory optimum uses all of it).
    per_update_s = designer_s + DESIGNER_EVALUATIONS * problem.base.steps * rollout_step_s
    designs_h = updates * per_update_s / 3600
    print(f"ControlEnv.step, crawlab (baseline):        {env_step_s * 1e6:8.1f} us")
    print(f"TD3 controller, one env step + update:      {controller_step_s * 1e3:8.2f} ms "
          f"({controller_step_s / env_step_s:.0f}x; {1 / controller_step_s:.0f} env steps/s)")
    print(f"one design update ({DESIGNER_EVALUATIONS} rollouts, {mean_length:.0f} steps each here): "
          f"{update_s:8.1f} s CPU ({update_wall_s:.1f} s wall)")
    print(f"  a rollout step of the frozen controller:  {rollout_step_s * 1e6:8.1f} us "
          f"({rollout_step_s / env_step_s:.1f}x the env step)")
    print(f"  the designer's own TD3 (the rest):        {designer_s:8.1f} s")
    print(f"one seed: controller {controller_h:.1f} h + {updates} design updates of {problem.base.steps}-step "
          f"rollouts {designs_h:.1f} h = {controller_h + designs_h:.1f} h of one core; "
          f"their {SEEDS} seeds {SEEDS * (controller_h + designs_h):.0f} h")
    return {"env_step_us": env_step_s * 1e6, "controller_step_ms": controller_step_s * 1e3, "update_s": update_s,
            "rollout_mean_steps": mean_length, "rollout_step_us": rollout_step_s * 1e6, "designer_s": designer_s,
            "seed_hours": controller_h + designs_h}


if __name__ == "__main__":
    run()
