"""Many open-loop rollouts in one kernel call: what the trajectory optimum searches with.

:func:`evaluate_sequences` runs, for every row of a command matrix, the rollout
core's episode (physics.rollout: the limit rule, the rod, the landings, the
step rewards summed left to right), in parallel, and gives each row's return
and outcomes: the bits ``ControlTask.rollout`` and ``ControlEnv`` give, since
all three run the same kernel (tests/test_control_truth.py,
tests/test_rollout_core.py).
"""

from __future__ import annotations

import numpy as np

from pogo_cli.physics import jit
from pogo_cli.physics import rollout as core
from pogo_cli.physics import simulator as sim
from pogo_cli.physics.outcomes import NAMES
from pogo_cli.physics.rollout import REWARD_CODES, ballistic_apex  # noqa: F401  (one table, one apex)

#: Designs (here: rollouts) a batch runs on the calling thread below this size.
SERIAL_BATCH = sim.SERIAL_BATCH


def evaluate_sequences(task, commands) -> tuple[np.ndarray, np.ndarray]:
    """(returns, outcome rows) of command sequences ((n, steps) m/s^2, clipped to [-A, A]) from the
    evaluation start: what ``task.rollout(row).episode_return`` and ``.outcome_values`` give
    (NaN for a sequence whose simulation failed)."""
    commands = np.clip(np.ascontiguousarray(commands, dtype=np.float64), -task.accel_max, task.accel_max)
    if commands.ndim != 2 or commands.shape[1] != task.steps:
        raise ValueError(f"commands must be (n, {task.steps}), got {commands.shape}")
    n = commands.shape[0]
    parallel = jit.use_for(n, n * task.n_sub * task.steps * task.samples_per_step) and n > SERIAL_BATCH
    returns = np.empty(n)
    rows = np.empty((n, len(NAMES)))
    kernel = core.rollout_batch if parallel else core.rollout_batch_serial
    kernel(task.rollout_params, commands, float(task.settings.actuator_start), returns, rows,
           sim.parallel_threads() if parallel else 1)
    return returns, rows
