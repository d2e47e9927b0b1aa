"""Each learner's own cost per evaluation, beside the simulation it asks for (one core).

Baseline, measured in the same run: the bare evaluation of the same designs
(``DesignEnv.evaluate``, the simulator and the reward) with no learner at
all. A learner's overhead per evaluation is its seed's wall time per
evaluation minus the baseline's; the ratio is its whole cost per evaluation
over the bare evaluation's. Budgets are the configs' (1000 designs, GP 100);
POGO_BENCH_EVALUATIONS overrides the 1000.
"""

from __future__ import annotations

import os
import time

import numpy as np

EVALUATIONS = int(os.environ.get("POGO_BENCH_EVALUATIONS", "1000"))
LEARNERS = ("random", "sobol", "grid", "cmaes", "tpe", "gp", "td3")
SPACES = ("narrow", "codesign")
SEED = 1042


def _bare_per_evaluation(spec, designs: np.ndarray) -> float:
    from pogo_cli.tasks.design.env import make_env

    env = make_env(spec)
    env.evaluate(designs[0])  # compiled kernels loaded once, as in a learner's seed
    start = time.perf_counter()
    for design in designs:
        env.evaluate(design)
    return (time.perf_counter() - start) / len(designs)


def run() -> None:
    import torch

    from pogo_cli.experiments.launchers import train_seed
    from pogo_cli.experiments.spec import build_run_spec

    torch.set_num_threads(1)
    print(f"{'space':<9} {'learner':<7} {'evaluations':>11} {'s/seed':>8} {'us/eval':>9} "
          f"{'bare us/eval':>12} {'overhead us/eval':>16} {'ratio':>8}")
    for space in SPACES:
        for learner in LEARNERS:
            spec = build_run_spec([f"space={space}", f"agent={learner}", f"episodes={EVALUATIONS}"])
            train_seed(spec, SEED + 1)  # warm: imports and compiled kernels
            start = time.perf_counter()
            result = train_seed(spec, SEED)
            wall = time.perf_counter() - start
            per_eval = wall / result.episodes
            bare = _bare_per_evaluation(spec, result.design)
            print(f"{space:<9} {learner:<7} {result.episodes:>11} {wall:>8.2f} {per_eval * 1e6:>9.0f} "
                  f"{bare * 1e6:>12.0f} {(per_eval - bare) * 1e6:>16.0f} {per_eval / bare:>7.0f}x",
                  flush=True)
